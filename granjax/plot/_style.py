"""What every figure shares: its canvas, log axes, the symbols of the data, legends, titles, and literal text.

A user's text (a label, a file or column name) may hold any of matplotlib's mathtext
specials (``$ % # _ ^ \\ { }``). Every artist that shows one is made with
``parse_math=False``, and the symbols around it are Unicode (ε, ν, μ), so that the text is
drawn exactly as written. Only the axes' own labels and the tick labels use mathtext.
"""

from __future__ import annotations

import functools
import os
import textwrap

import numpy as np
from matplotlib import colormaps, font_manager, rc_context, rcParams
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.cm import ScalarMappable
from matplotlib.colors import ListedColormap, Normalize
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import LogFormatterSciNotation, LogLocator

__all__ = ["BAND_Z", "DPI", "GRAIN_INERTIA_LIMIT", "MACRO_VISCOUS_LIMIT", "PNG", "SHOWN_POINTS", "Symbols",
           "N_axis", "canvas", "data_points", "data_title", "legend", "logarithmic", "mark_synthetic", "mu_range",
           "residual_panel", "say_if_thinned", "shade_regimes", "short", "shown", "symbol", "thinned", "title_lines",
           "untrusted", "with_fallback_fonts"]

MACRO_VISCOUS_LIMIT, GRAIN_INERTIA_LIMIT = 40.0, 450.0
"""Bagnold's regimes as Hunt et al. (2002) quote them: N < 40 and N > 450."""
BAND_Z = 1.959963984540054
"""The fitted curves' band: +- this many standard errors, 95 % for a normal error (every fit figure's band)."""
DPI = 110
PNG = {"compress_level": 1}
"""Pillow's fastest PNG compression: a figure is written at once, in a somewhat larger file."""
SHAPES = ("o", "s", "^", "D", "v", "P")
"""The data's marker shapes, one per pair of fluids (open, then filled)."""
SHARED_SHAPE = "x"
"""The one marker of the fluids beyond the ``2 len(SHAPES)`` that the data name first: where more fluids than that
share a figure, the first ``2 len(SHAPES) - 1`` keep a marker of their own and the rest share this one (which has
no fill, so no fluid's marker could be mistaken for it)."""
MAX_COLOURS = 6
"""Up to this many concentrations each have a colour of their own and a legend entry; more share a colour map and
a colour bar."""
MAX_FLUIDS = 3
"""The fluids a legend names one by one at least; more where the legend has room (`LEGEND_ENTRIES`)."""
LEGEND_ENTRIES = 12
"""The most entries of one legend: beyond, the fluids that do not fit share one entry."""
LEGEND_WIDTH = 36
"""Characters a legend line holds at its font size in the space beside the axes; a longer label wraps, and is cut
after two lines."""
SHOWN_POINTS = 2000
"""At most this many data points are drawn: of more, an evenly spread subset, and the figure says so (a million
error bars take over a minute to draw and show nothing that a few thousand do not)."""
DRAWN_N = (1e-250, 1e250)
"""The N axis ends within these: matplotlib's log locator overflows on an axis that ends within a few decades of
float64's largest (or smallest) value: its ticks
run a step beyond the axis, and a step spans up to a tenth of the range. Data beyond them are left out of the figure, which says so."""
GREEK = {"eps": "\u03b5", "nu": "\u03bd", "mu": "\u03bc"}


def symbol(name: str) -> str:
    """A parameter name as a figure shows it, in Unicode: eps -> ε, a[Glycerin 30%] -> a[Glycerin 30%]."""
    base, bracket, label = name.partition("[")
    return GREEK.get(base, base) + bracket + label


FALLBACK_FONTS = ("Noto Sans CJK JP", "Noto Sans CJK SC", "Source Han Sans JP", "Source Han Sans SC",
                  "WenQuanYi Zen Hei", "Droid Sans Fallback", "Hiragino Sans", "Yu Gothic", "Microsoft YaHei",
                  "Malgun Gothic", "Arial Unicode MS")
"""Fonts a figure falls back on, those of them installed, for the characters its own font lacks (a lab's label in
Chinese, Japanese or Korean): matplotlib takes each character from the first font of the family list that has it."""


def with_fallback_fonts(draw):
    """``draw``, a figure function, with the installed `FALLBACK_FONTS` behind the font family, for its call only."""
    @functools.wraps(draw)
    def drawn(*args, **kwargs):
        installed = {entry.name for entry in font_manager.fontManager.ttflist}
        with rc_context({"font.family": [*rcParams["font.family"], *(font for font in FALLBACK_FONTS
                                                                      if font in installed)]}):
            return draw(*args, **kwargs)
    return drawn


def canvas(width, height):
    """A figure of ``width`` x ``height`` inches on an Agg canvas of its own."""
    figure = Figure(figsize=(width, height))
    FigureCanvasAgg(figure)
    return figure


def logarithmic(axis, which="x"):
    """A log axis with matplotlib's own locators and its 10^k labels; the minor ticks (2 and 5 x 10^k) labelled
    where the axis spans under a decade, so that it holds no 10^k to label."""
    target = axis.xaxis if which == "x" else axis.yaxis
    (axis.set_xscale if which == "x" else axis.set_yscale)("log")
    target.set_major_locator(LogLocator(base=10, numticks=12))
    target.set_major_formatter(LogFormatterSciNotation())
    target.set_minor_locator(LogLocator(base=10, subs=(2.0, 5.0), numticks=12))
    target.set_minor_formatter(LogFormatterSciNotation(labelOnlyBase=False, minor_thresholds=(1, 1)))


def N_axis(axis, N, data_N=()):
    """A log axis of the Bagnold number over the values ``N`` (curves and data), within `DRAWN_N`; a note where
    some of the data's ``data_N`` lie beyond it."""
    logarithmic(axis)
    N = np.asarray(N, np.float64)
    N = N[np.isfinite(N) & (N > 0)]
    axis.set_xlim(max(N.min(), DRAWN_N[0]), min(N.max(), DRAWN_N[1]))
    beyond = int(np.sum((np.asarray(data_N) < DRAWN_N[0]) | (np.asarray(data_N) > DRAWN_N[1])))
    if beyond:
        axis.text(0.99, 0.01, f"{beyond:,} data point{'s' if beyond > 1 else ''} outside N = {DRAWN_N[0]:g} to "
                  f"{DRAWN_N[1]:g} not drawn", transform=axis.transAxes, fontsize=7, ha="right", va="bottom")


def mark_synthetic(axis, fontsize=30):
    axis.text(0.5, 0.5, "SYNTHETIC DATA", transform=axis.transAxes, ha="center", va="center", rotation=25,
              fontsize=fontsize, color="0.5", alpha=0.18, zorder=0, fontweight="bold")


def shade_regimes(axis, labels=True):
    """Bagnold's two regimes shaded, named (``labels``) at the top of the axes rather than in a legend."""
    low, high = axis.get_xlim()
    axis.axvspan(low, MACRO_VISCOUS_LIMIT, color="tab:blue", alpha=0.07, lw=0)
    axis.axvspan(GRAIN_INERTIA_LIMIT, high, color="tab:red", alpha=0.07, lw=0)
    axis.set_xlim(low, high)
    if labels:
        for (start, end), text, colour in (((low, MACRO_VISCOUS_LIMIT), f"macro-viscous\nN < {MACRO_VISCOUS_LIMIT:g}",
                                            "tab:blue"),
                                           ((GRAIN_INERTIA_LIMIT, high), f"grain-inertia\nN > {GRAIN_INERTIA_LIMIT:g}",
                                            "tab:red")):
            if end > start:
                axis.text(np.sqrt(start) * np.sqrt(end), 0.985, text, transform=axis.get_xaxis_transform(), ha="center",
                          va="top", fontsize=7, color=colour, zorder=1)


def data_title(data) -> str:
    """What a title calls the data: the file's name and its number of points, SYNTHETIC first where the data's own
    flag says so."""
    name = os.path.basename(data.path) if data.path else "data given as arrays"
    text = f"{name} ({len(data.N):,} points)"
    return ("SYNTHETIC DATA (not measurements): " if data.synthetic else "") + text


def untrusted(result) -> str:
    """A title's opening words where the fit gives no result to trust, with the reason, or where its chi^2 is
    improbable under mu_err (`granjax.fit.FitResult.misfit`, a finding about the model); else ""."""
    if result is None:
        return ""
    if not result.trusted:
        return f"NO RESULT TO TRUST ({result.message}). "
    return f"MISFIT: {result.misfit}. " if result.misfit else ""


def title_lines(text, width_inches, fontsize):
    """``text`` wrapped to the width (a long file name is broken too), and its number of lines."""
    wrapped = textwrap.fill(text, max(20, int(width_inches * 130 / fontsize)))
    return wrapped, wrapped.count("\n") + 1


def short(text, width=LEGEND_WIDTH):
    """``text`` wrapped to ``width`` characters and cut to two lines: a lab's long label in a legend or on an axis."""
    lines = textwrap.wrap(text, width) or [""]
    return "\n".join(lines[:2]) + ("\u2026" if len(lines) > 2 else "")


def legend(holder, handles, labels, title=None, **options):
    """A legend whose labels and title are drawn literally, each label wrapped and cut to two lines, each line of
    the title wrapped (a fitted value ends it, and stays)."""
    title = None if title is None else "\n".join(textwrap.fill(line, LEGEND_WIDTH + 8) for line in title.split("\n"))
    made = holder.legend(handles, [short(label) for label in labels], title=title, **options)
    for text in (*made.get_texts(), made.get_title()):
        text.set_parse_math(False)
    return made


def mu_range(axis, data):
    """mu's axis from 0 to just above 1, or to the data's largest mu with its error bar where that is above: no
    point is left out unsaid (a mu in %, say)."""
    top = np.max(data.mu if data.mu_err is None else data.mu + data.mu_err, initial=0.0)
    axis.set_ylim(0, max(1.05, 1.05 * float(top)))


def shown(n):
    """Which of n points are drawn: all, or `SHOWN_POINTS` spread evenly through the data's order."""
    mask = np.zeros(n, bool)
    mask[np.unique(np.linspace(0, n - 1, min(n, SHOWN_POINTS)).round().astype(int))] = True
    return mask


def thinned(n) -> str:
    """What a figure of n data points says of those it leaves out (`shown`): "" where it draws them all."""
    return f"{SHOWN_POINTS:,} of the {n:,} data points shown, spread evenly" if n > SHOWN_POINTS else ""


def say_if_thinned(axis, n):
    if n > SHOWN_POINTS:
        axis.text(0.01, 0.01, thinned(n), transform=axis.transAxes, fontsize=7, va="bottom")


def _in_order(values):
    """The distinct values in the order each first appears (by NumPy: a million points take no Python loop)."""
    distinct, first = np.unique(values, return_index=True)
    return distinct[np.argsort(first)].tolist()


class Symbols:
    """The data's symbols, the same in every figure: colour means concentration, the marker means the fluid.

    Fluids take markers in the order the data first name them: the first open circles, the
    next filled circles, then open and filled squares, triangles, ... . Of more fluids than
    these markers serve, the last ones share `SHARED_SHAPE`, so that no two markers that
    mean different fluids look alike. Up to `MAX_COLOURS`
    concentrations take the colours C0, C1, ...; more take viridis along nu, shown by a
    colour bar (`colour_bar`).
    """

    def __init__(self, data):
        self.concentrations = sorted(float(nu) for nu in np.unique(np.asarray(data.nu, np.float64)))
        self.fluids = [str(fluid) for fluid in _in_order(data.fluid)]
        own = 2 * len(SHAPES)
        self.distinct = self.fluids if len(self.fluids) <= own else self.fluids[:own - 1]
        self.mapped = len(self.concentrations) > MAX_COLOURS
        self.norm = Normalize(self.concentrations[0], self.concentrations[-1])
        self.cmap = ListedColormap(colormaps["viridis"](np.linspace(0.0, 0.85, 256)))  # no pale yellow on white

    def colour(self, nu):
        if self.mapped:
            return self.cmap(self.norm(float(nu)))
        nu = float(nu)
        return f"C{self.concentrations.index(nu)}" if nu in self.concentrations else "0.3"

    def marker(self, fluid):
        """(shape, filled) of a fluid's points."""
        if str(fluid) not in self.distinct:
            return SHARED_SHAPE, False
        k = self.distinct.index(str(fluid))
        return SHAPES[k // 2], k % 2 == 1

    def style(self, fluid, nu, ms):
        """The keyword arguments of a fluid's points at a concentration."""
        shape, filled = self.marker(fluid)
        colour = self.colour(nu)
        return {"marker": shape, "color": colour, "mec": colour, "mfc": colour if filled else "white", "ms": ms}

    def fluid_keys(self, what="data", beside=0):
        """(handles, labels) for the fluids, each "``what``, fluid": one each as far as a legend of ``beside``
        other entries has room (`LEGEND_ENTRIES`, and `MAX_FLUIDS` at least), then one naming the rest: with
        their marker where they are the fluids that share `SHARED_SHAPE`, unmarked where some have their own."""
        handles, labels = [], []
        room = max(MAX_FLUIDS + 1, LEGEND_ENTRIES - beside)
        listed = self.fluids if len(self.fluids) <= room else self.fluids[:room - 1]
        for fluid in listed:
            shape, filled = self.marker(fluid)
            handles.append(Line2D([], [], ls="none", marker=shape, color="0.3", mfc="0.3" if filled else "white",
                                  ms=6))
            labels.append(f"{what}, {fluid}" if fluid else what)
        rest = len(self.fluids) - len(listed)
        if rest:
            shared = listed == self.distinct
            handles.append(Line2D([], [], ls="none", marker=SHARED_SHAPE if shared else "None", color="0.3", ms=6))
            labels.append(f"and {rest} more fluids: {', '.join(self.fluids[len(listed):])}")
        return handles, labels

    def colour_keys(self, what="data and fit"):
        """(handles, labels) for the concentrations: one each, or none where a colour bar shows them."""
        if self.mapped:
            return [], []
        return ([Line2D([], [], color=self.colour(nu), lw=2) for nu in self.concentrations],
                [f"\u03bd = {nu:g} ({what})" for nu in self.concentrations])

    def colour_bar(self, figure, axis):
        """Where the concentrations share a colour map: its colour bar, in a narrow strip right of ``axis``."""
        if not self.mapped:
            return
        strip = axis.inset_axes([1.03, 0.0, 0.025, 1.0])
        bar = figure.colorbar(ScalarMappable(self.norm, self.cmap), cax=strip)
        bar.set_label("concentration \u03bd", fontsize=7)
        bar.ax.tick_params(labelsize=7)


def residual_panel(axis, data, residuals, symbols, absolute, model=r"\mu_\mathrm{model}"):
    """The residuals (mu - mu_model)/sigma at the data, as lmfit's ``plot_fit`` draws them (mu - mu_model with
    unit weights, ``absolute`` False), in the data's symbols, with dotted +-2; ``model`` names the model in TeX.
    A point whose residual is NaN (no model drawn there) is left out."""
    chosen = shown(len(data.N))
    for fluid in symbols.fluids:
        for nu in np.unique(data.nu[chosen & (data.fluid == fluid)]).tolist():
            points = chosen & (data.fluid == fluid) & (data.nu == nu)
            axis.plot(data.N[points], residuals[points], ls="none", zorder=4, **symbols.style(fluid, nu, 4))
    axis.axhline(0.0, color="0.3", lw=0.8)
    if absolute:
        for level in (-2, 2):
            axis.axhline(level, color="0.4", lw=0.8, ls=":")
        # The +-2 lines inside the frame, not on it, where every residual is smaller.
        low, high = axis.get_ylim()
        axis.set_ylim(min(low, -2.5), max(high, 2.5))
    axis.set_ylabel(f"$(\\mu - {model})/\\sigma$\ndotted: $\\pm 2$" if absolute else f"$\\mu - {model}$", fontsize=8)


def data_points(axis, data, symbols, ms=6, where=None):
    """The data with their error bars (those of ``where``, default the shown subset), by `Symbols`."""
    chosen = shown(len(data.N)) if where is None else where
    for fluid in symbols.fluids:
        for nu in np.unique(data.nu[chosen & (data.fluid == fluid)]).tolist():
            points = chosen & (data.fluid == fluid) & (data.nu == nu)
            axis.errorbar(data.N[points], data.mu[points], yerr=None if data.mu_err is None else data.mu_err[points],
                          ls="none", lw=0.8, capsize=2, zorder=4, **symbols.style(fluid, nu, ms))
    say_if_thinned(axis, len(data.N))
