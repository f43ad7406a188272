"""Figures of a fit: the paper's Fig. 2 redrawn, the fit's error against run time, the sensitivities.

Reads results only (a `FitResult`, `Sensitivities` and `Curve` arrays): the numbers drawn
are computed before, by ``granjax.fit``. Uses matplotlib's object API with the Agg canvas,
so it needs no display and changes no global matplotlib state. Every figure of synthetic
data says so across its axes.
"""

from __future__ import annotations

import pathlib

import numpy as np

__all__ = ["comparison", "convergence", "corner", "figure2", "predictive", "sensitivities"]

MACRO_VISCOUS_LIMIT, GRAIN_INERTIA_LIMIT = 40.0, 450.0
"""Bagnold's regimes as Hunt et al. (2002) quote them: N < 40 and N > 450."""
MARKERS = ["s", "o", "^", "D", "v", "P", "X"]
SYMBOLS = {"eps": r"\varepsilon", "a": "a", "nu": r"\nu", "mu": r"\mu"}
DPI = 110
PNG = {"compress_level": 1}
"""Fast PNG compression: the files are a third larger, and written in a third of the time."""
"""How parameter names are typeset (mathtext)."""


def symbol(name: str) -> str:
    """The mathtext of a parameter name: eps -> varepsilon, a[water] -> a_{water}."""
    base, _, label = name.partition("[")
    text = SYMBOLS.get(base, base.replace("_", r"\_"))
    return text + (r"_{\mathrm{" + label.rstrip("]").replace(" ", r"\ ") + "}}" if label else "")


def _figure(width, height, ncols=1, **margins):
    """A figure with fixed margins (inches): matplotlib's automatic layouts cost a second per figure."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(width, height))
    FigureCanvasAgg(figure)
    inches = {"left": 0.8, "right": 0.25, "bottom": 0.6, "top": 0.45, "wspace": 0.75} | margins
    figure.subplots_adjust(left=inches["left"] / width, right=1 - inches["right"] / width,
                           bottom=inches["bottom"] / height, top=1 - inches["top"] / height,
                           wspace=inches["wspace"] / ((width - inches["left"] - inches["right"]) / ncols))
    return figure, figure.subplots(1, ncols, squeeze=False)[0]


_SUPERSCRIPT = str.maketrans("-0123456789", "\u207b\u2070\u00b9\u00b2\u00b3\u2074\u2075\u2076\u2077\u2078\u2079")


def _power_of_ten(value, _):
    """10 to a power, with a Unicode superscript: the look of matplotlib's log labels without their mathtext
    (which parses every tick label, the larger part of drawing these figures)."""
    if value <= 0:
        return ""
    exponent = np.log10(value)
    if abs(exponent - round(exponent)) > 1e-9:
        return ""
    return "10" + str(int(round(exponent))).translate(_SUPERSCRIPT)


def _logarithmic(axis, which="x"):
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    target = axis.xaxis if which == "x" else axis.yaxis
    (axis.set_xscale if which == "x" else axis.set_yscale)("log")
    target.set_major_locator(LogLocator(base=10, numticks=12))
    target.set_major_formatter(FuncFormatter(_power_of_ten))
    target.set_minor_locator(LogLocator(base=10, subs=(2.0, 5.0), numticks=12))
    target.set_minor_formatter(NullFormatter())


def _mark_synthetic(axis, fontsize=30):
    axis.text(0.5, 0.5, "SYNTHETIC DATA", transform=axis.transAxes, ha="center", va="center", rotation=25,
              fontsize=fontsize, color="0.5", alpha=0.18, zorder=0, fontweight="bold")


def _shade_regimes(axis, labels=True):
    low, high = axis.get_xlim()
    axis.axvspan(low, MACRO_VISCOUS_LIMIT, color="tab:blue", alpha=0.07, lw=0,
                 label=f"macro-viscous regime, $N$ < {MACRO_VISCOUS_LIMIT:g}" if labels else None)
    axis.axvspan(GRAIN_INERTIA_LIMIT, high, color="tab:red", alpha=0.07, lw=0,
                 label=f"grain-inertia regime, $N$ > {GRAIN_INERTIA_LIMIT:g}" if labels else None)
    axis.set_xlim(low, high)


def _colours(concentrations):
    return {nu: f"C{k}" for k, nu in enumerate(np.unique(np.asarray(concentrations, np.float64)).tolist())}


def _symbols(concentrations):
    """Per concentration, its colour and its marker: the same in every figure."""
    colours = _colours(concentrations)
    return colours, {nu: MARKERS[k % len(MARKERS)] for k, nu in enumerate(colours)}


def _labels(labels):
    return "".join(f", {value}" for value in labels.values())


def _line_styles(curves):
    """One line style per set of labels of a per-label fit; water's dashed, like its open symbols."""
    label_sets = sorted(dict.fromkeys(tuple(curve.labels.values()) for curve in curves),
                        key=lambda labels: ("water" not in labels, labels))
    return dict(zip(label_sets, ("--", "-", ":", "-.") * len(label_sets) if len(label_sets) > 1 else ("-",)))


SHOWN_POINTS = 2000
"""At most this many data points are drawn: of more, an evenly spread subset, and the figure says so (a million
error bars take over a minute to draw and show nothing that a few thousand do not)."""


def _shown(n):
    """Which of n points are drawn: all, or `SHOWN_POINTS` spread evenly through the data's order."""
    mask = np.zeros(n, bool)
    mask[np.unique(np.linspace(0, n - 1, min(n, SHOWN_POINTS)).round().astype(int))] = True
    return mask


def _say_if_thinned(axis, n):
    if n > SHOWN_POINTS:
        axis.text(0.01, 0.01, f"{SHOWN_POINTS:,} of the {n:,} data points shown, spread evenly",
                  transform=axis.transAxes, fontsize=7, va="bottom")


def _sets(data):
    """The distinct (series, fluid, nu) of the data, in the order each first appears; by NumPy, not a Python loop
    over the points (a million of them took a second)."""
    columns = [np.unique(column, return_inverse=True) for column in (data.series, data.fluid, data.nu)]
    code = np.ravel_multi_index([inverse.ravel() for _, inverse in columns], [len(values) for values, _ in columns])
    first = np.sort(np.unique(code, return_index=True)[1])
    return [(str(data.series[i]), str(data.fluid[i]), float(data.nu[i])) for i in first]


def _data_points(axis, data, colours, markers, ms=6):
    """The data with their error bars, one marker per concentration, open for water and filled otherwise.

    Each set is labelled once by what tells it apart, its fluid and concentration; a series
    name is added only where several series share both.
    """
    shown = _shown(len(data.N))
    sets = _sets(data)
    shared = {}
    for _, fluid, nu in sets:
        shared[fluid, nu] = shared.get((fluid, nu), 0) + 1
    for label, fluid, nu in sets:
        where = (data.series == label) & (data.fluid == fluid) & (data.nu == nu) & shown
        filled = fluid not in ("", "water")
        name = rf"{fluid or 'data'}, $\nu$ = {nu:g}" + (f" ({label})" if shared[fluid, nu] > 1 and label else "")
        axis.errorbar(
            data.N[where], data.mu[where], yerr=None if data.mu_err is None else data.mu_err[where],
            fmt=markers[nu], color=colours[nu], mfc=colours[nu] if filled else "white", ms=ms, lw=0.8, capsize=2,
            zorder=4, label=name,
        )
    _say_if_thinned(axis, len(data.N))


BUNDLED = pathlib.Path(__file__).resolve().parents[1] / "data" / "synthetic_bagnold.csv"
"""The bundled data set, whose Fig. 2 is the paper's redrawn; any other set's figures are titled by its file."""


def _data_title(data) -> str:
    """What a figure's title calls the data: the paper's Fig. 2 for the bundled set, the user's file otherwise."""
    try:
        bundled = bool(data.path) and pathlib.Path(data.path).resolve() == BUNDLED
    except OSError:
        bundled = False
    if bundled:
        return "Fig. 2 of the seed paper, redrawn with the fit"
    name = pathlib.Path(data.path).name if data.path else "data given as arrays"
    return f"{name} ({len(data.N)} points): the fit, with the seed paper's Fig. 2 lines"


PAPER_STYLES = ((0, (6, 2)), (0, (1, 1.3)), (0, (4, 1.5, 1, 1.5, 1, 1.5)))
"""The paper's lines: black, thin, on top, in dash patterns that no fitted curve or limit uses."""
LIMIT_STYLES = ("-.", (0, (10, 3)))
"""mu's limits e = 0 (the paper's dot-dashed line) and e = eps: grey, so that they read as references."""
BAND_Z = 1.959963984540054
"""The fitted curves' band: +- this many standard errors, 95 % for a normal error."""


def figure2(data, result, sensitivity, path, paper=(), limits=None, bands=()) -> None:
    """The paper's Fig. 2 with the fit: mu against N, data, fitted curves with their 95 % band, paper lines, limits.

    Symbols follow the paper: one marker per concentration (squares for the lowest, circles
    for the next), open for water and filled for any other fluid (the paper's mixture), in
    the colour of their concentration's fitted curve. Around each fitted curve, its 95 %
    band (mu +- 1.96 standard errors, the delta method, `granjax.fit.prediction`). The
    paper's lines (eps = 0.95, a = 5) are drawn thin and black on top, each in a dash
    pattern of its own, so that they show where they lie on a fitted curve.

    **Arguments:** the `BagnoldData`; the `FitResult`; its `Sensitivities` (whose curves are
    drawn); the file to write; ``paper``, `Curve`s of the paper's parameters; ``limits``,
    {label: mu} for horizontal lines; ``bands``, a `granjax.fit.Prediction` per curve (in
    the order of the curves; none where the fit has no covariance).
    """
    import textwrap

    from matplotlib.patches import Patch

    values, curves, limits = result.values, sensitivity.curves, limits or {}
    title = ("SYNTHETIC DATA (not measurements): " if data.synthetic else "") + _data_title(data)
    # The axes are 6.4 in wide, some 88 characters of the title's size: a longer title (a long file name) wraps,
    # and the top margin grows by a line for each line it adds, rather than the title running off the figure.
    title = textwrap.fill(title, 88)
    figure, (axis,) = _figure(10.3, 5.4, right=3.1, top=0.45 + 0.17 * title.count("\n"))
    N = np.concatenate([curve.N for curve in curves])
    _logarithmic(axis)
    axis.set_xlim(N.min(), N.max())
    colours, markers = _symbols(data.nu)
    styles = _line_styles(curves)
    # Every fitted value once, in the legend's title; the curves are told apart by concentration and labels.
    fitted = [*(rf"${symbol(name)}$ = {value:.4g}" for name, value in values.items()),
              *(rf"${symbol(name)}$ = {value:.4g} (fixed)" for name, value in result.fixed.items())]
    # Two values a line: a wrap by characters would count mathtext's markup.
    shared = ",\n     ".join(", ".join(fitted[k:k + 2]) for k in range(0, len(fitted), 2))
    for curve in curves:
        where = ", ".join(curve.labels.values())
        axis.plot(curve.N, curve.mu, color=colours[curve.nu], lw=1.6, zorder=3,
                  ls=styles[tuple(curve.labels.values())],
                  label=rf"fit, $\nu$ = {curve.nu:g}{', ' + where if where else ''}")
    for curve, band in zip(curves, bands):
        low, high = band.band(BAND_Z)
        axis.fill_between(curve.N, low, high, color=colours[curve.nu], alpha=0.3, lw=0, zorder=2)
    _data_points(axis, data, colours, markers)
    for curve, style in zip(paper, PAPER_STYLES):
        axis.plot(curve.N, curve.mu, color="k", ls=style, lw=1.0, zorder=6,
                  label=rf"paper, $\nu$ = {curve.nu:.2f}")
    for (text, value), style in zip(limits.items(), LIMIT_STYLES):
        axis.axhline(value, color="0.45", ls=style, lw=0.9, zorder=1, label=f"{text}, Eq. (6)")
    _shade_regimes(axis)
    axis.set_xlabel(r"Bagnold number $N$, Eq. (8)")
    axis.set_ylabel(r"stress ratio $\mu = s/p$")
    if data.synthetic:
        _mark_synthetic(axis)
    axis.set_title(title, fontsize=10)
    handles, labels = axis.get_legend_handles_labels()
    if any(True for _ in bands):
        handles.append(Patch(color="0.5", alpha=0.3, lw=0))
        labels.append("95 % band of each fit\n(delta method, fit's covariance)")
    paper_note = r"paper: $\varepsilon$ = 0.95, $a$ = 5" if paper else None
    title_lines = [f"fit: {shared}" if shared else "fit", paper_note]
    axis.legend(handles, labels, fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0),
                title="\n".join(filter(None, title_lines)), title_fontsize=7, alignment="left")
    axis.set_ylim(0, 1.05)
    figure.savefig(path, dpi=DPI, pil_kwargs=PNG)


def convergence(result, path, synthetic=False) -> None:
    """The fit's error against wall time: excess chi^2, and the estimated distance to the optimum.

    **Arguments:** the `FitResult` (the polish's history of the winning seed, in
    ``result.search``, against the optimum's chi^2); the file to write; whether the data are
    synthetic.
    """
    search = result.search
    history = search.history
    fit = {"chi2": result.chi2, "tolerance": search.tolerance, "optimizer": search.optimizer,
           "iterations": search.iterations, "scan": search.timings["scan"]}
    seconds = np.maximum(np.asarray(history["seconds"]), 1e-6)
    chi2 = np.asarray(history["chi2"])
    # Below these floors the differences are rounding: chi^2 carries ~16 digits.
    excess = np.maximum((chi2 - fit["chi2"]) / max(fit["chi2"], 1e-300), 1e-16)
    distance = np.maximum(np.asarray(history["distance"]), 1e-12)
    figure, (loss_axis, distance_axis) = _figure(10.0, 4.3, ncols=2, left=0.9, wspace=1.0)
    loss_axis.plot(seconds, excess, "C0.-", ms=4, label=f"{fit['optimizer']}, {fit['iterations']} iterations")
    distance_axis.plot(seconds, distance, "C0.-", ms=4, label=fit["optimizer"])
    distance_axis.axhline(fit["tolerance"], color="k", ls=":", lw=0.9, label="tolerance")
    loss_axis.set_ylabel(r"$(\chi^2 - \chi^2_{\min}) / \chi^2_{\min}$ (floor $10^{-16}$)")
    distance_axis.set_ylabel("distance to the optimum, standard errors")
    for axis in (loss_axis, distance_axis):
        _logarithmic(axis, "x")
        _logarithmic(axis, "y")
        axis.set_xlabel("wall time since the polish began, s")
        axis.legend(fontsize=8)
        axis.grid(True, which="major", alpha=0.3)
        if synthetic:
            _mark_synthetic(axis)
    title = f"Error of the fit against run time (after a global scan of {1e3 * fit['scan']:.0f} ms; compilation excluded)"
    figure.suptitle(("SYNTHETIC DATA: " if synthetic else "") + title, fontsize=10)
    figure.savefig(path, dpi=DPI, pil_kwargs=PNG)


def _broken_at_the_onset(N, values, clamped):
    """The curve with a gap where it passes from clamped (e = 0) to the grain-inertia branch: a jump, not a line."""
    change = np.flatnonzero(clamped[1:] != clamped[:-1]) + 1
    return np.insert(N, change, np.nan), np.insert(values, change, np.nan)


def sensitivities(sensitivity, data, path) -> None:
    """d mu/d theta at the fitted parameters against N, one panel per parameter: curves per nu, and the data points.

    Below the onset N0 of Eq. (9) mu is clamped and every derivative is exactly zero; the
    jump to the grain-inertia branch is drawn as a jump.
    """
    names = sensitivity.names
    figure, axes = _figure(4.8 * len(names) + 0.6, 4.5, ncols=len(names), left=0.9, wspace=1.0, top=0.65)
    colours, markers = _symbols(data.nu)
    styles = _line_styles(sensitivity.curves)
    for curve in sensitivity.curves:
        clamped = np.all(curve.dmu == 0, axis=1)
        for k, axis in enumerate(axes):
            axis.plot(*_broken_at_the_onset(curve.N, curve.dmu[:, k], clamped), color=colours[curve.nu], lw=1.5,
                      ls=styles[tuple(curve.labels.values())],
                      label=rf"$\nu$ = {curve.nu:g}{_labels(curve.labels)}")
    shown = _shown(len(sensitivity.N))
    for nu in colours:
        where = np.isclose(sensitivity.nu, nu) & shown
        for k, axis in enumerate(axes):
            axis.plot(sensitivity.N[where], sensitivity.dmu[where, k], markers[nu], color=colours[nu], mfc="white",
                      ms=5, ls="none", label=rf"data points, $\nu$ = {nu:g}")
    for name, axis in zip(names, axes):
        _logarithmic(axis)
        axis.axhline(0.0, color="k", lw=0.6)
        axis.set_xlabel(r"Bagnold number $N$")
        axis.set_ylabel(rf"$\partial\mu / \partial {symbol(name)}$")
        _shade_regimes(axis, labels=False)
        _say_if_thinned(axis, len(sensitivity.N))
        axis.legend(fontsize=7)
        if data.synthetic:
            _mark_synthetic(axis)
    synthetic = "SYNTHETIC DATA: " if data.synthetic else ""
    figure.suptitle(f"{synthetic}sensitivity of the stress ratio to the parameters at the fit\n(forward-mode "
                    "derivatives through the implicit inverse e(N); shaded: Bagnold's regimes)", fontsize=9)
    figure.savefig(path, dpi=DPI, pil_kwargs=PNG)


def comparison(data, models, path) -> None:
    """Several models fitted to the same data: one column per model, its curves over the data above, its residuals
    below.

    Colour means concentration everywhere (curves, data, residuals), and the data's symbols
    are those of Fig. 2 (open for water). Each column's title names the model, its AIC and
    its difference from the best; all columns share their axes, so that they compare at a glance.

    **Arguments:** the `BagnoldData`; ``models``, one dict per model {"name", "curves" (its
    `Curve`s), "residuals" (r_i = (mu_model - mu_i) / sigma_i at the data points, in data
    order), "aic", "best" (bool), optionally "tied" (bool: AIC cannot tell it from the
    best)}; the file to write.
    """
    import textwrap

    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    count = len(models)
    panel, left, right, gap = 3.0, 0.8, 2.2, 0.45  # the gap keeps one panel's last tick label off the next's first
    width, height = left + count * panel + (count - 1) * gap + right, 6.4
    figure = Figure(figsize=(width, height))
    FigureCanvasAgg(figure)
    figure.subplots_adjust(left=left / width, right=1 - right / width, bottom=0.6 / height, top=1 - 0.95 / height,
                           hspace=0.08, wspace=gap / panel)
    axes = figure.subplots(2, count, sharex=True, sharey="row", squeeze=False,
                           gridspec_kw={"height_ratios": (2.2, 1)})
    N = np.concatenate([curve.N for model in models for curve in model["curves"]])
    colours, markers = _symbols(data.nu)
    aics = [model["aic"] for model in models if model["aic"] is not None and model["best"]]
    best_aic = aics[0] if aics else None
    shown = _shown(len(data.N))
    for model, (top, bottom) in zip(models, axes.T):
        _logarithmic(top)
        top.set_xlim(N.min(), N.max())
        styles = _line_styles(model["curves"])
        for curve in model["curves"]:
            where = ", ".join(curve.labels.values())
            top.plot(curve.N, curve.mu, color=colours[curve.nu], ls=styles[tuple(curve.labels.values())], lw=1.4,
                     zorder=3, label=rf"model, $\nu$ = {curve.nu:g}{', ' + where if where else ''}")
        _data_points(top, data, colours, markers, ms=4)
        top.set_ylim(0, 1.05)
        for nu in colours:
            where = np.isclose(data.nu, nu) & shown
            bottom.plot(data.N[where], model["residuals"][where], markers[nu], color=colours[nu], mfc="none", ms=4,
                        ls="none")
        for level, style in ((0, "-"), (-2, ":"), (2, ":")):
            bottom.axhline(level, color="0.4", lw=0.8, ls=style)
        bottom.set_xlabel(r"Bagnold number $N$")
        aic = "" if model["aic"] is None else f"AIC = {model['aic']:.2f}"
        if model["aic"] is not None and best_aic is not None:
            aic += " (best)" if model["best"] else f", dAIC = {model['aic'] - best_aic:.2f}"
            aic += ": AIC cannot tell it from the best" if model.get("tied") else ""
        top.set_title(textwrap.fill(model["name"], 34) + ("\n" + textwrap.fill(aic, 40) if aic else ""),
                      fontsize=8, fontweight="bold" if model["best"] else "normal")
        if data.synthetic:
            _mark_synthetic(top, fontsize=14)
            _mark_synthetic(bottom, fontsize=9)
    axes[0, 0].set_ylabel(r"stress ratio $\mu = s/p$")
    axes[1, 0].set_ylabel("(model - data) / $\\sigma$" if data.mu_err is not None else "model - data")
    axes[0, -1].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.04, 1.0),
                       title="colour: concentration $\\nu$\nline styles: labels of a per-label fit",
                       title_fontsize=7)
    axes[1, -1].text(1.04, 1.0, "residuals at the data,\nsymbols as above;\ndotted: $\\pm 2$", fontsize=7,
                     transform=axes[1, -1].transAxes, va="top")
    title = "models fitted to the same data, one column each"
    if data.synthetic:
        title = "SYNTHETIC DATA (not measurements): " + title
    figure.suptitle(title, fontsize=10, y=1 - 0.12 / height, va="top")
    figure.savefig(path, dpi=DPI, pil_kwargs=PNG)


INTERVAL_SHADES = {"68.27%": 0.42, "95%": 0.18}
"""Opacity of each profile-likelihood interval's band in the corner plot."""


def _highest_density_levels(x, y, bins, masses):
    """A lightly smoothed histogram of (x, y) and, per mass, the count above which its fullest bins hold that
    share of the draws (the highest-density regions, as corner plots draw them)."""
    counts, x_edges, y_edges = np.histogram2d(x, y, bins=bins)
    for axis in (0, 1):  # a [1, 2, 1] / 4 pass along each axis takes off the histogram's bin-to-bin noise
        padded = np.moveaxis(np.pad(np.moveaxis(counts, axis, 0), ((1, 1), (0, 0))), 0, axis)
        counts = (np.take(padded, range(counts.shape[axis]), axis=axis)
                  + 2 * np.take(padded, range(1, counts.shape[axis] + 1), axis=axis)
                  + np.take(padded, range(2, counts.shape[axis] + 2), axis=axis)) / 4
    ordered = np.sort(counts.ravel())[::-1]
    held = np.cumsum(ordered) / ordered.sum()
    levels = [ordered[min(np.searchsorted(held, mass), len(ordered) - 1)] for mass in masses]
    return counts, x_edges, y_edges, levels


def _spans_decades(values):
    return values.min() > 0 and values.max() / values.min() > 10


def corner(names, draws, path, intervals=None, estimate=None, synthetic=False, title="") -> None:
    """The posterior's marginals (diagonal) and joint densities (below it), with the profile-likelihood intervals.

    Diagonal: each parameter's histogram, its 5 and 95 % quantiles (dotted), its median, and its
    profile-likelihood intervals as bands (darker 68.27 %, lighter 95 %; an open end runs to
    the panel's edge). Below: the regions that hold 68.27 % and 95 % of the draws, and the
    fit's optimum (+). On the diagonal the posterior median is drawn in red dashes over the
    optimum's broader black line (marked by a triangle above the panel), so that both show
    where they coincide. A parameter whose draws span more than a decade is drawn on a log axis.

    **Arguments:** the parameters' ``names`` (k); ``draws``, an (n, k) array in natural units;
    the file; ``intervals``, {name: {level: (low, high)}} of the profile likelihood (an end
    None where it reaches the bound); ``estimate``, {name: value}, the fit's optimum;
    ``synthetic``; a ``title``.
    """
    import textwrap

    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch
    from matplotlib.ticker import MaxNLocator

    draws = np.asarray(draws, np.float64).reshape(len(draws), -1)
    k = len(names)
    panel, left, bottom, top, gap = 2.4, 0.85, 0.65, 0.75, 0.12
    legend = 2.7 if k == 1 else 0.0  # one parameter: the legend beside its panel, else above the diagonal
    grid = k * panel + (k - 1) * gap
    width, height = left + grid + 0.25 + legend, bottom + grid + top
    figure = Figure(figsize=(width, height))
    FigureCanvasAgg(figure)
    figure.subplots_adjust(left=left / width, right=(left + grid) / width, bottom=bottom / height,
                           top=1 - top / height, wspace=gap / panel, hspace=gap / panel)
    axes = figure.subplots(k, k, squeeze=False)
    logarithmic = [_spans_decades(draws[:, j]) for j in range(k)]
    ranges = []
    for j in range(k):
        low, high = np.quantile(draws[:, j], [0.0005, 0.9995])
        if logarithmic[j]:
            low, high = low / 1.3, high * 1.3
        else:
            low, high = low - 0.08 * (high - low), high + 0.08 * (high - low)
        ranges.append((low, high))

    def edges(j, count):
        low, high = ranges[j]
        return np.geomspace(low, high, count + 1) if logarithmic[j] else np.linspace(low, high, count + 1)

    def centres(e, j):
        return np.sqrt(e[1:] * e[:-1]) if logarithmic[j] else (e[1:] + e[:-1]) / 2

    for i in range(k):
        for j in range(k):
            axis = axes[i, j]
            if j > i:
                axis.set_axis_off()
                continue
            if logarithmic[j]:
                _logarithmic(axis, "x")
            else:
                axis.xaxis.set_major_locator(MaxNLocator(4))
            axis.set_xlim(*ranges[j])
            if i == j:
                values = draws[:, j]
                axis.hist(values, bins=edges(j, 40), histtype="stepfilled", color="C0", alpha=0.35)
                axis.hist(values, bins=edges(j, 40), histtype="step", color="C0", lw=1.0)
                low_q, median, high_q = np.quantile(values, [0.05, 0.5, 0.95])
                for q in (low_q, high_q):
                    axis.axvline(q, color="C0", ls=":", lw=1.3)
                # The median and the optimum often coincide: red dashes on top of a broader black line show both.
                axis.axvline(median, color="C3", ls=(0, (3, 2)), lw=1.3, zorder=5)
                for level, alpha in INTERVAL_SHADES.items():
                    low, high = (intervals or {}).get(names[j], {}).get(level, (None, None))
                    if low is not None or high is not None:
                        axis.axvspan(ranges[j][0] if low is None else low, ranges[j][1] if high is None else high,
                                     color="C1", alpha=alpha, lw=0, zorder=0)
                if estimate and names[j] in estimate:
                    axis.axvline(estimate[names[j]], color="k", lw=2.4, zorder=4)
                    axis.plot(estimate[names[j]], 1.0, "v", color="k", ms=7, transform=axis.get_xaxis_transform(),
                              clip_on=False, zorder=6)
                axis.set_yticks([])
            else:
                if logarithmic[i]:
                    _logarithmic(axis, "y")
                else:
                    axis.yaxis.set_major_locator(MaxNLocator(4))
                axis.set_ylim(*ranges[i])
                counts, x_edges, y_edges, levels = _highest_density_levels(
                    draws[:, j], draws[:, i], (edges(j, 30), edges(i, 30)), (0.9545, 0.6827))
                shown = draws[np.linspace(0, len(draws) - 1, min(len(draws), 1500)).astype(int)]
                axis.plot(shown[:, j], shown[:, i], ".", color="C0", ms=1.2, alpha=0.3, zorder=1)
                levels = sorted(set(levels))
                if counts.max() > levels[0]:
                    for level in levels:  # the two regions overlap: the inner one shows darker
                        axis.contourf(centres(x_edges, j), centres(y_edges, i), counts.T, levels=[level, counts.max()],
                                      colors=["C0"], alpha=0.22, zorder=2)
                    axis.contour(centres(x_edges, j), centres(y_edges, i), counts.T, levels=levels, colors=["C0"],
                                 linewidths=1.0, zorder=3)
                if estimate and names[i] in estimate and names[j] in estimate:
                    axis.plot(estimate[names[j]], estimate[names[i]], "+", color="k", ms=11, mew=1.6, zorder=4)
            if synthetic:
                _mark_synthetic(axis, fontsize=13)
            if i == k - 1:
                axis.set_xlabel(f"${symbol(names[j])}$")
            else:
                axis.set_xticklabels([])
            if j == 0 and i > 0:
                axis.set_ylabel(f"${symbol(names[i])}$")
            elif j > 0:
                axis.set_yticklabels([])
            axis.tick_params(labelsize=8)
    handles = [Patch(color="C0", alpha=0.35, label="posterior (NUTS draws);\ndotted: 5 and 95 % quantiles"),
               Line2D([], [], color="C3", ls=(0, (3, 2)), lw=1.3, label="posterior median"),
               Patch(color="C1", alpha=INTERVAL_SHADES["68.27%"], label="profile likelihood,\n68.27 % interval"),
               Patch(color="C1", alpha=INTERVAL_SHADES["95%"], label="profile likelihood,\n95 % interval")]
    if k > 1:
        handles.append(Patch(color="C0", alpha=0.3, label="regions holding 68.27 %\nand 95 % of the draws"))
    if estimate:
        handles.append(Line2D([], [], color="k", lw=2.4, marker="v", ms=7,
                              label="the fit's optimum\n(broad line, triangle, +)"))
    if k > 1:
        axes[0, k - 1].legend(handles=handles, loc="upper right", fontsize=8, frameon=False, borderaxespad=0)
    else:
        figure.legend(handles=handles, loc="upper left", fontsize=8, frameon=False,
                      bbox_to_anchor=((left + grid + 0.2) / width, 1 - top / height))
    text = ("SYNTHETIC DATA: " if synthetic else "") + (title or "posterior and profile likelihood")
    figure.suptitle(textwrap.fill(text, int(width * 11)), fontsize=9, y=1 - 0.1 / height, va="top")
    figure.savefig(path, dpi=DPI, pil_kwargs=PNG)


def predictive(data, bands, path, title="") -> None:
    """The paper's Fig. 2 with the posterior: data, and the posterior median and central band of mu(N).

    Above, mu against N as in Fig. 2; in the middle, the data relative to the median at each
    concentration, with the band; below, the band alone on its own scale, where it shows
    however narrow it is. Markers as in `figure2` (one per concentration, open for water,
    filled for any other fluid).

    **Arguments:** the `BagnoldData`; ``bands``, one per concentration (and labels), each with
    ``nu``, ``labels`` {parameter: label}, ``columns`` {parameter: the data column of its
    labels}, ``N``, ``median``, ``low``, ``high`` and ``level`` (arrays along N;
    `granjax.posterior.Band`); the file; a ``title``.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    width, height = 10.3, 8.2
    figure = Figure(figsize=(width, height))
    FigureCanvasAgg(figure)
    figure.subplots_adjust(left=0.8 / width, right=1 - 3.1 / width, bottom=0.6 / height, top=1 - 0.45 / height,
                           hspace=0.1)
    axis, relative, width_axis = figure.subplots(3, 1, sharex=True, gridspec_kw={"height_ratios": [3, 1.5, 1.1]})
    N = np.concatenate([band.N for band in bands])
    _logarithmic(axis)
    axis.set_xlim(N.min(), N.max())
    colours, markers = _symbols(data.nu)
    styles = _line_styles(bands)
    shown = _shown(len(data.N))
    for band in bands:
        where = ", ".join(band.labels.values())
        colour, style = colours.get(band.nu, "0.3"), styles[tuple(band.labels.values())]
        group = rf"$\nu$ = {band.nu:g}{', ' + where if where else ''}"
        lower, upper = 100 * (band.low / band.median - 1), 100 * (band.high / band.median - 1)
        axis.fill_between(band.N, band.low, band.high, color=colour, alpha=0.35, lw=0, zorder=2,
                          label=f"{100 * band.level:g} % band, {group}")
        axis.plot(band.N, band.median, color=colour, lw=1.5, ls=style, zorder=3, label=f"posterior median, {group}")
        for panel in (relative, width_axis):
            panel.fill_between(band.N, lower, upper, color=colour, alpha=0.3, lw=0, zorder=2)
            panel.plot(band.N, lower, band.N, upper, color=colour, lw=0.8, ls=style, zorder=3)
        points = np.isclose(data.nu, band.nu) & shown
        for name, label in band.labels.items():
            points &= getattr(data, band.columns[name]) == label
        for fluid in dict.fromkeys(data.fluid[points].tolist()):
            chosen = points & (data.fluid == fluid)
            median = np.interp(np.log(data.N[chosen]), np.log(band.N), band.median)
            error = None if data.mu_err is None else 100 * data.mu_err[chosen] / median
            relative.errorbar(data.N[chosen], 100 * (data.mu[chosen] / median - 1), yerr=error, fmt=markers[band.nu],
                              color=colour, mfc=colour if fluid not in ("", "water") else "white", ms=4, lw=0.7,
                              capsize=1.5, zorder=4)
    _data_points(axis, data, colours, markers)
    for panel in (axis, relative, width_axis):
        _shade_regimes(panel, labels=panel is axis)
    for panel in (relative, width_axis):
        panel.axhline(0.0, color="k", lw=0.6)
    width_axis.set_xlabel(r"Bagnold number $N$, Eq. (8)")
    relative.set_ylabel("data relative to the\nposterior median, %", fontsize=8)
    width_axis.set_ylabel("the band alone,\n% of the median", fontsize=8)
    axis.set_ylabel(r"stress ratio $\mu = s/p$")
    text = title or "Fig. 2 of the seed paper with the posterior of mu(N)"
    if data.synthetic:
        text = "SYNTHETIC DATA: " + text
        _mark_synthetic(axis)
        _mark_synthetic(relative, fontsize=14)
    axis.set_title(text, fontsize=10)
    axis.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    axis.set_ylim(0, 1.05)
    figure.savefig(path, dpi=DPI, pil_kwargs=PNG)
