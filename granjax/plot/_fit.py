"""Figures of a fit: the paper's Fig. 2 redrawn with its residuals, the fit's error against run time, the
sensitivities, and several models side by side.

Reads results only (a `FitResult`, `Sensitivities`, `Curve` and `Prediction` arrays): the
numbers drawn are computed before, by ``granjax.fit``. Symbols, legends and titles follow
``_style`` (colour: concentration; marker: fluid; user text literal; the data file named).
"""

from __future__ import annotations

import textwrap

import numpy as np
from matplotlib import patheffects
from matplotlib.legend_handler import HandlerTuple
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from .._domain import format_value
from .._domain import shown as shown_value
from ._style import (BAND_Z, DPI, LEGEND_ENTRIES, PNG, N_axis, Symbols, canvas, data_points, data_title, legend,
                     logarithmic, mark_synthetic, mu_range, residual_panel, shade_regimes, short, shown, symbol,
                     thinned, title_lines, untrusted, with_fallback_fonts)

__all__ = ["comparison", "convergence", "figure2", "sensitivities"]

PAPER_STYLES = ((0, (6, 2)), (0, (1, 1.3)), (0, (4, 1.5, 1, 1.5, 1, 1.5)))
"""The paper's lines: black, thin, on top, in dash patterns that no fitted curve or limit uses."""
LIMIT_STYLES = ("-.", (0, (10, 3)))
"""mu's limits e = 0 (the paper's dot-dashed line) and e = eps: grey, so that they read as references."""
LINE_STYLES = ("-", (0, (1.5, 1.5)), ":")
"""The curves of a per-label fit, one style per set of labels, while there are at most this many sets: short dashes,
as matplotlib scales a pattern by the curves' width, would otherwise be the paper's long ones."""
FIT_KEY = "0.55"
"""The colour of a fitted curve's legend entry: grey, apart from the paper's black (the curves take nu's colour)."""
SHOWN_VALUES = 6
"""The legend's title lists up to this many fitted values; beyond, per-label parameters are counted, not listed."""
MAX_PANELS = 4
"""The sensitivities figure draws at most this many parameters' panels (points.csv holds every derivative)."""


def _figure(width, height, rows=1, ncols=1, ratios=None, **margins):
    """A figure with fixed margins (inches): matplotlib's layout engines draw a figure once more to measure it."""
    figure = canvas(width, height)
    inches = {"left": 0.8, "right": 0.25, "bottom": 0.6, "top": 0.45, "wspace": 0.75, "hspace": 0.08} | margins
    figure.subplots_adjust(left=inches["left"] / width, right=1 - inches["right"] / width,
                           bottom=inches["bottom"] / height, top=1 - inches["top"] / height,
                           wspace=inches["wspace"] / ((width - inches["left"] - inches["right"]) / ncols),
                           hspace=inches["hspace"])
    axes = figure.subplots(rows, ncols, squeeze=False, sharex="col",
                           gridspec_kw=None if ratios is None else {"height_ratios": ratios})
    return figure, axes


def _line_styles(curves):
    """{labels: line style} of a fit's curves, and the legend's entries for them (line, label)."""
    label_sets = list(dict.fromkeys(tuple(curve.labels.items()) for curve in curves))
    if len(label_sets) == 1:
        return {label_sets[0]: "-"}, [(Line2D([], [], color=FIT_KEY, lw=1.6), "fit")]
    if len(label_sets) <= len(LINE_STYLES):
        styles = dict(zip(label_sets, LINE_STYLES))
        return styles, [(Line2D([], [], color=FIT_KEY, lw=1.6, ls=style),
                         "fit, " + ", ".join(f"{name} of {label or '(no label)'}" for name, label in labels))
                        for labels, style in styles.items()]
    names = ", ".join(dict.fromkeys(name for labels in label_sets for name, _ in labels))
    return dict.fromkeys(label_sets, "-"), [(Line2D([], [], color=FIT_KEY, lw=1.6),
                                             f"fit: a curve per \u03bd and label of {names} "
                                             f"({len(label_sets)} labels), in its data's marker")]


CURVE_EDGE = [patheffects.Stroke(linewidth=3.2, foreground="white"), patheffects.Normal()]
"""The fitted curves' white edge in figure2."""
CURVE_MARKS = 30
"""Where the line styles cannot tell a fit's curves apart (more label sets than `LINE_STYLES`), each carries its
data's marker every this many of its points (of the figure's 300) over its data's span of N, each curve's marks a
few points on from the last's, so that marks of curves that run together do not fall on one another."""


def _curve_marks(curve, data, per, symbols, k):
    """The keyword arguments that put its data's marker along a per-label ``curve`` (`CURVE_MARKS`): the marker of
    the one fluid of the points of its labels; none where those points hold several fluids, or no points."""
    mine = np.ones(len(data.N), bool)
    for name, label in curve.labels.items():
        mine &= np.asarray(getattr(data, per[name])) == label
    mine &= np.asarray(data.nu) == curve.nu
    fluids = np.unique(np.asarray(data.fluid)[mine])
    if len(fluids) != 1:
        return {}
    shape, filled = symbols.marker(fluids[0])
    colour = symbols.colour(curve.nu)
    # Smaller than the data's, and only over its data's span of N: a mark where there are no data reads as one.
    span = np.flatnonzero((curve.N >= data.N[mine].min()) & (curve.N <= data.N[mine].max()))
    marks = span[3 * k % CURVE_MARKS::CURVE_MARKS]
    return {"marker": shape, "ms": 3.5, "mec": colour, "mfc": colour if filled else "white",
            "markevery": marks.tolist()} if len(marks) else {}


def _fitted_values(result):
    """The legend title's lines of fitted values: every value while few, else the shared ones and a count."""
    # As many digits as the standard error needs: 1 - 8e-11 +/- 2e-10 is not 1.
    std = result.std or {}
    fitted = {name: shown_value(value, std.get(name), least=4) for name, value in result.values.items()}
    values = [*(f"{symbol(name)} = {value}" for name, value in fitted.items()),
              *(f"{symbol(name)} = {format_value(value)} (fixed)" for name, value in result.fixed.items())]
    if len(values) > SHOWN_VALUES:
        values = [*(f"{symbol(name)} = {value}" for name, value in fitted.items() if "[" not in name),
                  *(f"{symbol(name)} = {format_value(value)} (fixed)" for name, value in result.fixed.items()),
                  *(f"{symbol(name)}: {sum(key.startswith(name + '[') for key in result.values)} values, one per "
                    f"label of {column} (fit.json)" for name, column in result.per.items())]
    return "\n".join(values)


@with_fallback_fonts
def figure2(data, result, sensitivity, path, paper=(), limits=None, bands=()) -> None:
    """The paper's Fig. 2 with the fit: mu against N (data, fitted curves with their 95 % band, paper lines,
    limits) and, below, the residuals (mu - mu_model)/sigma at the data, as lmfit's ``plot_fit`` draws them.

    Symbols follow `Symbols`: the colour of a concentration (its data and its fitted curve),
    the marker of a fluid (the first open, the next filled, ...). Around each fitted curve,
    its 95 % band (mu +- 1.96 standard errors, the delta method, `granjax.fit.prediction`).
    The paper's lines (eps = 0.95, a = 5) are drawn thin and black on top, each in a dash
    pattern of its own, so that they show where they lie on a fitted curve.

    **Arguments:** the `BagnoldData`; the `FitResult`; its `Sensitivities` (whose curves are
    drawn); the file to write; ``paper``, `Curve`s of the paper's parameters; ``limits``,
    {label: mu} for horizontal lines, each named on its line; ``bands``, a `granjax.fit.Prediction` per curve (in
    the order of the curves; none where the fit has no covariance).
    """
    curves, limits = sensitivity.curves, limits or {}
    title, lines = title_lines(f"{untrusted(result)}{data_title(data)}: the fit, with the seed paper's Fig. 2 lines",
                               6.4, 10)
    width, height = 10.3, 6.8 + 0.17 * lines
    figure, ((axis,), (below,)) = _figure(width, height, rows=2, ratios=(3, 1), right=3.3, top=0.25 + 0.17 * lines,
                                          left=0.9)
    N = np.concatenate([curve.N for curve in curves])
    N_axis(axis, N, data.N)
    symbols = Symbols(data)
    styles, style_keys = _line_styles(curves)
    marked = len(styles) > len(LINE_STYLES)
    for k, curve in enumerate(curves):
        # Above the data, edged in white: two thousand points of the curve's own colour, with their error bars,
        # would hide it beneath them or blend with it.
        axis.plot(curve.N, curve.mu, color=symbols.colour(curve.nu), lw=1.6, zorder=5,
                  ls=styles[tuple(curve.labels.items())], path_effects=CURVE_EDGE,
                  **(_curve_marks(curve, data, result.per, symbols, k) if marked else {}))
    for curve, band in zip(curves, bands):
        low, high = band.band(BAND_Z)
        axis.fill_between(curve.N, low, high, color=symbols.colour(curve.nu), alpha=0.3, lw=0, zorder=2)
    data_points(axis, data, symbols)
    colour_handles, colour_labels = symbols.colour_keys()
    # On a physical bound the band is that of the others with the bound ones held there: none if nothing is free.
    held = ", ".join(f"{symbol(name)} held at {value:g}" for name, value in result.bound.items())
    band = f"95 % band of the fit (delta method; {held})" if held else "95 % band of the fit (delta method)"
    band_keys = [(Patch(color="0.5", alpha=0.3, lw=0), band)] if len(bands) else []
    paper_keys = [(Line2D([], [], color="k", ls=style, lw=1.0), f"paper (\u03b5 = 0.95, a = 5), \u03bd = {nu:.2f}")
                  for nu, style in zip((curve.nu for curve in paper), PAPER_STYLES)]
    for curve, style in zip(paper, PAPER_STYLES):
        axis.plot(curve.N, curve.mu, color="k", ls=style, lw=1.0, zorder=6)
    others = [*zip(colour_handles, colour_labels), *style_keys, *band_keys, *paper_keys]
    handles, labels = symbols.fluid_keys(beside=len(others))
    shaded = ""
    if len(labels) + len(others) > LEGEND_ENTRIES:
        # The legend's room is the data's: past it the band is named in the legend's title, and the paper's lines
        # share one entry, their dashes side by side in the order of their concentrations.
        shaded = "".join(f"\nshaded: {label}" for _, label in band_keys)
        if len(paper_keys) > 1:
            paper_keys = [(tuple(line for line, _ in paper_keys), "paper (\u03b5 = 0.95, a = 5), \u03bd = "
                           + ", ".join(f"{curve.nu:.2f}" for curve in paper) + " (dashes in that order)")]
        others = [*zip(colour_handles, colour_labels), *style_keys, *paper_keys]
        handles, labels = symbols.fluid_keys(beside=len(others))
    handles += [handle for handle, _ in others]
    labels += [label for _, label in others]
    # Where the two limits lie close (eps near 0: mu(eps) near mu(0)), the curves run along both at the left.
    close = bool(limits) and max(limits.values()) - min(limits.values()) < 0.1 * max(limits.values())
    for (text, value), style in zip(limits.items(), LIMIT_STYLES):
        axis.axhline(value, color="0.45", ls=style, lw=0.9, zorder=1)
        # Named on the line where no curve runs along it (the curves leave the upper limit for the lower as N
        # grows): the upper at the right, the lower at the left; the legend's room is left to the fluids. Limits
        # close together are both named at the right, the upper above its line and the lower below its own.
        upper = value >= max(limits.values())
        right, above = upper or close, upper or not close
        axis.annotate(f"{text}, Eq. (6)", (0.99 if right else 0.01, value), xycoords=axis.get_yaxis_transform(),
                      xytext=(0, 1.5 if above else -3), textcoords="offset points", ha="right" if right else "left",
                      va="bottom" if above else "top", color="0.35", fontsize=7, parse_math=False, zorder=1)
    shade_regimes(axis)
    axis.set_ylabel(r"stress ratio $\mu = s/p$")
    mu_range(axis, data)
    if data.synthetic:
        mark_synthetic(axis)
    axis.set_title(title, fontsize=10, parse_math=False)
    legend(axis, handles, labels, title="fit: " + _fitted_values(result) + shaded, fontsize=7, loc="upper left",
           bbox_to_anchor=(1.02, 1.0), title_fontsize=7, alignment="left",
           handler_map={tuple: HandlerTuple(ndivide=None)})
    residual_panel(below, data, result.residuals, symbols, result.absolute_sigma)
    shade_regimes(below, labels=False)
    below.set_xlabel(r"Bagnold number $N$, Eq. (8)")
    symbols.colour_bar(figure, below)
    figure.savefig(path, dpi=DPI, pil_kwargs=PNG)


STAGE_NAMES = {"least_squares": "scipy least_squares (trf)", "lbfgs": "optax L-BFGS", "adam": "optax Adam",
               "gauss_newton": "a last Gauss-Newton step"}
"""How convergence.png's legend names each stage of the polish (``history["stage"]``)."""


@with_fallback_fonts
def convergence(result, path, data=None) -> None:
    """The fit's error against wall time: excess chi^2, and the estimated distance to the optimum, a series per
    stage of the polish (`STAGE_NAMES`).

    **Arguments:** the `FitResult` (the polish's history of the winning seed, in
    ``result.search``, against the optimum's chi^2); the file to write; the `BagnoldData`
    the title names (default: the fit's own).
    """
    search = result.search
    data = search.problem.data if data is None else data
    history = search.history
    seconds = np.maximum(np.asarray(history["seconds"]), 1e-6)
    chi2 = np.asarray(history["chi2"])
    # Below these floors the differences are rounding: chi^2 carries ~16 digits.
    with np.errstate(invalid="ignore"):
        excess = np.maximum((chi2 - result.chi2) / max(result.chi2, 1e-300), 1e-16)
        distance = np.maximum(np.asarray(history["distance"]), 1e-12)
    # Where J^T W J is singular the distance is inf, and a NaN chi^2 has no excess: such iterates are not drawn.
    excess, distance = (np.where(np.isfinite(values), values, np.nan) for values in (excess, distance))
    title, lines = title_lines(f"{untrusted(result)}{data_title(data)}: error of the fit against run time (after a "
                               f"global scan of {1e3 * search.timings['scan']:.0f} ms; compilation excluded)", 9.0, 10)
    figure, ((loss_axis, distance_axis),) = _figure(10.0, 4.1 + 0.17 * lines, ncols=2, left=0.9, wspace=1.0,
                                                   top=0.3 + 0.17 * lines)
    # One time axis: a stage with no distance estimated would otherwise leave the panels' times apart.
    distance_axis.sharex(loss_axis)
    for axis in (loss_axis, distance_axis):  # log before the points: a single point's limits are then a decade
        logarithmic(axis, "x")
        logarithmic(axis, "y")
    # Each stage of the polish its own series: scipy's trust region first where it moves the rows (many points,
    # per-label copies), then the optimizer's iterations from where it stopped.
    stages = np.asarray(history.get("stage", [search.optimizer] * len(seconds)), dtype=object)
    for colour, stage in enumerate(dict.fromkeys(stages.tolist())):
        at = stages == stage
        named = STAGE_NAMES.get(stage, stage)
        count, unit = (int(at.sum()), "evaluation") if stage == "least_squares" else (search.iterations, "iteration")
        count = "" if stage == "gauss_newton" else f", {count} {unit}{'' if count == 1 else 's'}"
        loss_axis.plot(seconds[at], excess[at], f"C{colour}.-", ms=4, label=f"{named}{count}")
        if np.isfinite(distance[at]).any():  # scipy's trust region on a sparse Jacobian estimates none
            distance_axis.plot(seconds[at], distance[at], f"C{colour}.-", ms=4, label=named)
    distance_axis.axhline(search.tolerance, color="k", ls=":", lw=0.9, label="tolerance")
    if result.bound and not result.names:
        # Nothing is free on the bound: the search ran towards it, and the optimum there has no distance to close.
        bound = ", ".join(f"{symbol(name)} = {value:g}" for name, value in result.bound.items())
        distance_axis.text(0.5, 0.2, f"the search ran towards the physical bound {bound}, where no parameter is "
                           "left free: the optimum is the model there", transform=distance_axis.transAxes,
                           ha="center", fontsize=7, wrap=True, parse_math=False)
    loss_axis.set_ylabel(r"$(\chi^2 - \chi^2_{\min}) / \chi^2_{\min}$ (floor $10^{-16}$)")
    distance_axis.set_ylabel("distance to the optimum, standard errors")
    for axis, values, floor in ((loss_axis, excess, 1e-16), (distance_axis, distance, 1e-12)):
        if not np.isfinite(values).any():
            # y not from the tolerance's line alone, a single value, whose limits would coincide; x as matplotlib
            # widens one time, by a decade, where the other panel draws it.
            axis.set_autoscaley_on(False)
            axis.set_xlim(*axis.xaxis.get_major_locator().nonsingular(seconds.min(), seconds.max()))
            axis.set_ylim(floor, 1.0)
            axis.text(0.5, 0.5, "not finite at any iterate", transform=axis.transAxes, ha="center", fontsize=9)
        axis.set_xlabel("wall time since the polish began, s")
        legend(axis, *axis.get_legend_handles_labels(), fontsize=8)
        axis.grid(True, which="major", alpha=0.3)
        if data.synthetic:
            mark_synthetic(axis)
    figure.suptitle(title, fontsize=10, parse_math=False, y=1 - 0.1 / figure.get_figheight(), va="top")
    figure.savefig(path, dpi=DPI, pil_kwargs=PNG)


def _broken_at_the_onset(N, values, clamped):
    """The curve with a gap where it passes from clamped (e = 0) to the grain-inertia branch: a jump, not a line."""
    change = np.flatnonzero(clamped[1:] != clamped[:-1]) + 1
    return np.insert(N, change, np.nan), np.insert(values, change, np.nan)


COLOUR_BAR = 1.0
"""Inches that a colour bar of the concentrations takes right of a panel, with its ticks and label."""


@with_fallback_fonts
def sensitivities(sensitivity, data, path, result=None) -> None:
    """d mu/d theta at the fitted parameters against N, one panel per parameter (the first `MAX_PANELS`): curves
    per concentration (and labels), and the data points with their fluid's marker; the title says so where the
    fit (``result``, if given) gives no result to trust.

    Below the onset N0 of Eq. (9) mu is clamped and every derivative is exactly zero; the
    jump to the grain-inertia branch is drawn as a jump.
    """
    names = sensitivity.names[:MAX_PANELS]
    title = (f"{untrusted(result)}{data_title(data)}: sensitivity of the stress ratio to the parameters at the fit "
             "(forward-mode derivatives through the implicit inverse e(N); shaded: Bagnold's regimes)")
    if len(sensitivity.names) > MAX_PANELS:
        title += f"; the first {MAX_PANELS} of {len(sensitivity.names)} parameters, every one in points.csv"
    # Said once, above the panels: inside one it would lie over the points whose derivative is zero.
    title += f"; {thinned(len(sensitivity.N))}" if thinned(len(sensitivity.N)) else ""
    if not names:
        title, lines = title_lines(f"{untrusted(result)}{data_title(data)}: sensitivity of the stress ratio to the "
                                   "parameters at the fit", 7.5, 9)
        figure, ((axis,),) = _figure(8.0, 1.2 + 0.16 * lines, top=0.25 + 0.16 * lines)
        axis.set_axis_off()
        held = ", ".join([f"{name} = {value:g} on its physical bound" for name, value in result.bound.items()]
                         + [f"{name} = {value:g} fixed" for name, value in result.fixed.items()]) if result else ""
        axis.text(0.5, 0.5, f"no parameter is free at the fit ({held or 'each is fixed or on its physical bound'}): no "
                  "sensitivity to draw", ha="center", va="center", fontsize=9, parse_math=False)
        figure.suptitle(title, fontsize=9, parse_math=False, y=1 - 0.08 / figure.get_figheight(), va="top")
        figure.savefig(path, dpi=DPI, pil_kwargs=PNG)
        return
    panel, symbols = 4.0, Symbols(data)
    # The legend sits right of the last panel, beyond its colour bar where there is one (`COLOUR_BAR` inches).
    right = 3.3 + (COLOUR_BAR if symbols.mapped else 0.0)
    width = 0.9 + len(names) * panel + (len(names) - 1) * 1.0 + right
    title, lines = title_lines(title, width - 1, 9)
    figure, (axes,) = _figure(width, 4.1 + 0.16 * lines, ncols=len(names), left=0.9, wspace=1.0, right=right,
                              top=0.25 + 0.16 * lines)
    # The axes' range is set before anything is drawn: autoscaling to a point near float64's largest value overflows.
    N = np.concatenate([sensitivity.N, *(curve.N for curve in sensitivity.curves)])
    for axis in axes:
        N_axis(axis, N, sensitivity.N)
    styles, style_keys = _line_styles(sensitivity.curves)
    for curve in sensitivity.curves:
        clamped = np.all(curve.dmu == 0, axis=1)
        for k, axis in enumerate(axes):
            axis.plot(*_broken_at_the_onset(curve.N, curve.dmu[:, k], clamped), color=symbols.colour(curve.nu),
                      lw=1.5, ls=styles[tuple(curve.labels.items())])
    chosen = shown(len(sensitivity.N))
    for fluid in symbols.fluids:
        for nu in np.unique(sensitivity.nu[chosen & (data.fluid == fluid)]).tolist():
            points = chosen & (data.fluid == fluid) & (sensitivity.nu == nu)
            for k, axis in enumerate(axes):
                axis.plot(sensitivity.N[points], sensitivity.dmu[points, k], ls="none", zorder=4,
                          **symbols.style(fluid, nu, 5))
    for name, axis in zip(names, axes):
        axis.axhline(0.0, color="k", lw=0.6)
        axis.set_xlabel(r"Bagnold number $N$")
        axis.set_ylabel(short(f"\u2202\u03bc / \u2202{symbol(name)}", 30), parse_math=False)
        shade_regimes(axis, labels=False)
        if data.synthetic:
            mark_synthetic(axis)
    handles, labels = symbols.colour_keys("curves and points")
    fluid_handles, fluid_labels = symbols.fluid_keys("at the data points", beside=len(labels) + len(style_keys))
    handles += [*(line for line, _ in style_keys), *fluid_handles]
    labels += [*(label for _, label in style_keys), *fluid_labels]
    symbols.colour_bar(figure, axes[-1])
    legend(axes[-1], handles, labels, fontsize=7, loc="upper left",
           bbox_to_anchor=(1.03 + (COLOUR_BAR / panel if symbols.mapped else 0.0), 1.0))
    figure.suptitle(title, fontsize=9, parse_math=False, y=1 - 0.08 / figure.get_figheight(), va="top")
    figure.savefig(path, dpi=DPI, pil_kwargs=PNG)


@with_fallback_fonts
def comparison(data, models, path) -> None:
    """Several models fitted to the same data: one column per model, its curves over the data above, its residuals
    (mu - mu_model)/sigma below.

    Colour means concentration everywhere (curves, data, residuals), and the data's markers
    are those of `figure2`. Each column's title names the model, its AICc and its difference
    from the best; all columns share their axes, so that they compare at a glance.

    **Arguments:** the `BagnoldData`; ``models``, one dict per model {"name", "curves" (its
    `Curve`s), "residuals" (r_i = (mu_i - mu_model) / sigma_i at the data points, in data
    order, `FitResult.residuals`), "aicc", "best" (bool), optionally "tied" (bool: AICc cannot
    tell it from the best)}; the file to write.
    """
    count = len(models)
    panel, left, right, gap = 3.0, 0.9, 3.0, 0.45  # the gap keeps one panel's last tick label off the next's first
    width = left + count * panel + (count - 1) * gap + right
    title, lines = title_lines(f"{data_title(data)}: models fitted to the same data, one column each", width - 1, 10)
    height = 6.4 + 0.17 * lines
    figure = canvas(width, height)
    figure.subplots_adjust(left=left / width, right=1 - right / width, bottom=0.6 / height,
                           top=1 - (0.8 + 0.17 * lines) / height, hspace=0.08, wspace=gap / panel)
    axes = figure.subplots(2, count, sharex=True, sharey="row", squeeze=False, gridspec_kw={"height_ratios": (2.2, 1)})
    N = np.concatenate([curve.N for model in models for curve in model["curves"]])
    symbols = Symbols(data)
    aiccs = [model["aicc"] for model in models if model["aicc"] is not None and model["best"]]
    best_aicc = aiccs[0] if aiccs else None
    keys = []
    for model, (top, bottom) in zip(models, axes.T):
        N_axis(top, N, data.N)
        styles, style_keys = _line_styles(model["curves"])
        keys = keys if len(keys) >= len(style_keys) else style_keys
        for curve in model["curves"]:
            top.plot(curve.N, curve.mu, color=symbols.colour(curve.nu), ls=styles[tuple(curve.labels.items())],
                     lw=1.4, zorder=3)
        data_points(top, data, symbols, ms=4)
        mu_range(top, data)
        residual_panel(bottom, data, np.asarray(model["residuals"]), symbols, data.mu_err is not None)
        bottom.set_xlabel(r"Bagnold number $N$")
        aic = "" if model["aicc"] is None else f"AICc = {model['aicc']:.2f}"
        if model["aicc"] is not None and best_aicc is not None:
            aic += " (best)" if model["best"] else f", dAICc = {model['aicc'] - best_aicc:.2f}"
            aic += ": AICc cannot tell it from the best" if model.get("tied") else ""
        top.set_title(textwrap.fill(model["name"], 34) + ("\n" + textwrap.fill(aic, 40) if aic else ""),
                      fontsize=8, fontweight="bold" if model["best"] else "normal", parse_math=False)
        if data.synthetic:
            mark_synthetic(top, fontsize=14)
            mark_synthetic(bottom, fontsize=9)
    for axis in axes[1, 1:]:
        axis.set_ylabel("")
    axes[0, 0].set_ylabel(r"stress ratio $\mu = s/p$")
    colours = symbols.colour_keys("data and model")
    handles, labels = symbols.fluid_keys(beside=len(colours[1]) + len(keys))
    handles += [*colours[0], *(line for line, _ in keys)]
    labels += [*colours[1], *(label.replace("fit", "model", 1) for _, label in keys)]
    legend(axes[0, -1], handles, labels, fontsize=7, loc="upper left", bbox_to_anchor=(1.04, 1.0))
    symbols.colour_bar(figure, axes[1, -1])
    figure.suptitle(title, fontsize=10, y=1 - 0.12 / height, va="top", parse_math=False)
    figure.savefig(path, dpi=DPI, pil_kwargs=PNG)
