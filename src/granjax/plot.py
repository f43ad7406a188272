"""Figures of a fit: the paper's Fig. 2 redrawn, the fit's error against run time, the sensitivities.

Reads results only (a `FitResult`, `Sensitivities` and `Curve` arrays): the numbers drawn
are computed before, by ``granjax.fit``. Uses matplotlib's object API with the Agg canvas,
so it needs no display and changes no global matplotlib state. Every figure of synthetic
data says so across its axes.
"""

from __future__ import annotations

import numpy as np

__all__ = ["comparison", "convergence", "figure2", "render", "sensitivities"]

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


def _mark_synthetic(axis):
    axis.text(0.5, 0.5, "SYNTHETIC DATA", transform=axis.transAxes, ha="center", va="center", rotation=25,
              fontsize=30, color="0.5", alpha=0.18, zorder=0, fontweight="bold")


def _shade_regimes(axis, labels=True):
    low, high = axis.get_xlim()
    axis.axvspan(low, MACRO_VISCOUS_LIMIT, color="tab:blue", alpha=0.07, lw=0,
                 label=f"macro-viscous regime, $N$ < {MACRO_VISCOUS_LIMIT:g}" if labels else None)
    axis.axvspan(GRAIN_INERTIA_LIMIT, high, color="tab:red", alpha=0.07, lw=0,
                 label=f"grain-inertia regime, $N$ > {GRAIN_INERTIA_LIMIT:g}" if labels else None)
    axis.set_xlim(low, high)


def _colours(concentrations):
    return {nu: f"C{k}" for k, nu in enumerate(sorted(set(float(x) for x in concentrations)))}


def _labels(labels):
    return "".join(f", {value}" for value in labels.values())


def _line_styles(curves):
    """One line style per set of labels of a per-label fit; water's dashed, like its open symbols."""
    label_sets = sorted(dict.fromkeys(tuple(curve.labels.values()) for curve in curves),
                        key=lambda labels: ("water" not in labels, labels))
    return dict(zip(label_sets, ("--", "-", ":", "-.") * len(label_sets) if len(label_sets) > 1 else ("-",)))


def figure2(data, values, curves, paper, limits, path) -> None:
    """The paper's Fig. 2 with the fit: mu against N, data, fitted and paper curves, limits, regimes.

    Symbols follow the paper: one marker per concentration (squares for the lowest, circles
    for the next), open for water and filled for any other fluid (the paper's mixture), in
    the colour of their concentration's fitted curve. The paper's lines (eps = 0.95, a = 5)
    are drawn broad and grey beneath the fit's, so that both show where they coincide.

    **Arguments:** the `BagnoldData`; the fitted ``values`` {name: value}; the fit's `Curve`s;
    ``paper``, the curves of the paper's parameters; ``limits``, {label: mu} for the
    horizontal lines; the file to write.
    """
    figure, (axis,) = _figure(10.3, 5.4, right=3.1)
    N = np.concatenate([curve.N for curve in curves])
    _logarithmic(axis)
    axis.set_xlim(N.min(), N.max())
    colours = _colours(data.nu)
    markers = {nu: MARKERS[k % len(MARKERS)] for k, nu in enumerate(colours)}
    for curve, style in zip(paper, ("--", "-.", ":")):
        axis.plot(curve.N, curve.mu, color="0.55", ls=style, lw=3.2, alpha=0.55, zorder=1,
                  label=rf"paper: $\varepsilon$ = 0.95, $a$ = 5, $\nu$ = {curve.nu:.2f}")
    styles = _line_styles(curves)
    for curve in curves:
        shown = []
        for name, value in values.items():
            base, _, label = name.partition("[")
            if not label or label[:-1] == curve.labels.get(base):
                shown.append(rf"${symbol(base)}$ = {value:.4g}")
        where = ", ".join(curve.labels.values())
        axis.plot(curve.N, curve.mu, color=colours[curve.nu], lw=1.6, zorder=3,
                  ls=styles[tuple(curve.labels.values())],
                  label=rf"fit, $\nu$ = {curve.nu:g}{', ' + where if where else ''}: {', '.join(shown)}")
    for series in dict.fromkeys(zip(data.series, data.fluid, data.nu.tolist())):
        label, fluid, nu = series
        where = (data.series == label) & (data.fluid == fluid) & (data.nu == nu)
        filled = fluid not in ("", "water")
        axis.errorbar(
            data.N[where], data.mu[where], yerr=None if data.mu_err is None else data.mu_err[where],
            fmt=markers[nu], color=colours[nu], mfc=colours[nu] if filled else "white", ms=6, lw=0.8, capsize=2,
            zorder=4, label=rf"{label or 'data'} ({fluid or 'fluid not given'}, $\nu$ = {nu:g})",
        )
    for (text, value), style in zip(limits.items(), ("-.", ":")):
        axis.axhline(value, color="k", ls=style, lw=0.9, label=f"{text}, Eq. (6)")
    _shade_regimes(axis)
    axis.set_xlabel(r"Bagnold number $N$, Eq. (8)")
    axis.set_ylabel(r"stress ratio $\mu = s/p$")
    title = "Fig. 2 of the seed paper, redrawn with the fit"
    if data.synthetic:
        title = "SYNTHETIC DATA (not measurements): " + title
        _mark_synthetic(axis)
    axis.set_title(title, fontsize=10)
    axis.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    axis.set_ylim(0, 1.05)
    figure.savefig(path, dpi=DPI, pil_kwargs=PNG)


def convergence(history, fit, path, synthetic=False) -> None:
    """The fit's error against wall time: excess chi^2, and the estimated distance to the optimum.

    **Arguments:** the polish's ``history`` of the winning seed ({"seconds", "chi2",
    "distance"}); ``fit`` = {"chi2", "tolerance", "optimizer", "iterations", "scan"} (the
    optimum's chi^2, the convergence test, the optimizer, its iterations and the seconds of
    the global scan before the polish); the file to write.
    """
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
    colours = _colours(data.nu)
    markers = {nu: MARKERS[k % len(MARKERS)] for k, nu in enumerate(colours)}
    styles = _line_styles(sensitivity.curves)
    for curve in sensitivity.curves:
        clamped = np.all(curve.dmu == 0, axis=1)
        for k, axis in enumerate(axes):
            axis.plot(*_broken_at_the_onset(curve.N, curve.dmu[:, k], clamped), color=colours[curve.nu], lw=1.5,
                      ls=styles[tuple(curve.labels.values())],
                      label=rf"$\nu$ = {curve.nu:g}{_labels(curve.labels)}")
    for nu in colours:
        where = np.isclose(sensitivity.nu, nu)
        for k, axis in enumerate(axes):
            axis.plot(sensitivity.N[where], sensitivity.dmu[where, k], markers[nu], color=colours[nu], mfc="white",
                      ms=5, ls="none", label=rf"data points, $\nu$ = {nu:g}")
    for name, axis in zip(names, axes):
        _logarithmic(axis)
        axis.axhline(0.0, color="k", lw=0.6)
        axis.set_xlabel(r"Bagnold number $N$")
        axis.set_ylabel(rf"$\partial\mu / \partial {symbol(name)}$")
        _shade_regimes(axis, labels=False)
        axis.legend(fontsize=7)
        if data.synthetic:
            _mark_synthetic(axis)
    synthetic = "SYNTHETIC DATA: " if data.synthetic else ""
    figure.suptitle(f"{synthetic}sensitivity of the stress ratio to the parameters at the fit\n(forward-mode "
                    "derivatives through the implicit inverse e(N); shaded: Bagnold's regimes)", fontsize=9)
    figure.savefig(path, dpi=DPI, pil_kwargs=PNG)


MODEL_STYLES = ("-", "--", ":", "-.", (0, (5, 1, 1, 1)), (0, (1, 3)))
RESIDUAL_MARKERS = ("o", "s", "^", "v", "D", "P")


def comparison(data, models, path) -> None:
    """Several models fitted to the same data: the data with each model's curves, and each model's residuals.

    **Arguments:** the `BagnoldData`; ``models``, one dict per model {"name", "curves" (its
    `Curve`s), "residuals" (r_i = (mu_model - mu_i) / sigma_i at the data points, in data
    order), "aic", "best" (bool)}; the file to write. One line style per model, one colour
    per concentration; the data's symbols as in Fig. 2 (open for water).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    width, height = 10.3, 7.2
    figure = Figure(figsize=(width, height))
    FigureCanvasAgg(figure)
    figure.subplots_adjust(left=0.8 / width, right=1 - 3.3 / width, bottom=0.6 / height, top=1 - 0.45 / height,
                           hspace=0.08)
    top, bottom = figure.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": (2.2, 1)})
    N = np.concatenate([curve.N for model in models for curve in model["curves"]])
    _logarithmic(top)
    top.set_xlim(N.min(), N.max())
    colours = _colours(data.nu)
    markers = {nu: MARKERS[k % len(MARKERS)] for k, nu in enumerate(colours)}
    for model, style in zip(models, MODEL_STYLES * len(models)):
        aic = "" if model["aic"] is None else f", AIC = {model['aic']:.2f}"
        for k, curve in enumerate(model["curves"]):
            top.plot(curve.N, curve.mu, color=colours[curve.nu], ls=style, lw=2.2 if model["best"] else 1.2,
                     zorder=3, label=f"{model['name']}{aic}{' (best)' if model['best'] else ''}" if k == 0 else None)
    for series in dict.fromkeys(zip(data.series, data.fluid, data.nu.tolist())):
        label, fluid, nu = series
        where = (data.series == label) & (data.fluid == fluid) & (data.nu == nu)
        filled = fluid not in ("", "water")
        top.errorbar(data.N[where], data.mu[where], yerr=None if data.mu_err is None else data.mu_err[where],
                     fmt=markers[nu], color=colours[nu], mfc=colours[nu] if filled else "white", ms=5, lw=0.8,
                     capsize=2, zorder=4, label=rf"{label or 'data'} ({fluid or 'fluid not given'}, $\nu$ = {nu:g})")
    top.set_ylabel(r"stress ratio $\mu = s/p$")
    top.set_ylim(0, 1.05)
    top.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0),
               title="lines: models (colour: $\\nu$)", title_fontsize=7)
    # Each model's residuals a little apart along N, so that none hides another's.
    spread = np.exp(0.035 * (np.arange(len(models)) - (len(models) - 1) / 2))
    for model, shift, marker in zip(models, spread, RESIDUAL_MARKERS * len(models)):
        bottom.plot(data.N * shift, model["residuals"], marker=marker, ls="none", ms=4, mfc="none",
                    label=model["name"])
    for level, style in ((0, "-"), (-2, ":"), (2, ":")):
        bottom.axhline(level, color="0.4", lw=0.8, ls=style)
    bottom.set_xlabel(r"Bagnold number $N$, Eq. (8)")
    bottom.set_ylabel("(model - data) / $\\sigma$" if data.mu_err is not None else "model - data")
    bottom.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), title="residuals (dotted: $\\pm 2$)",
                  title_fontsize=7)
    title = "models fitted to the same data"
    if data.synthetic:
        title = "SYNTHETIC DATA (not measurements): " + title
        _mark_synthetic(top)
        _mark_synthetic(bottom)
    top.set_title(title, fontsize=10)
    figure.savefig(path, dpi=DPI, pil_kwargs=PNG)


def render(name, arguments) -> str:
    """Draw the figure ``name`` (one of `__all__`'s figures) with ``arguments``; returns its path as a string."""
    {"figure2": figure2, "convergence": convergence, "sensitivities": sensitivities,
     "comparison": comparison}[name](**arguments)
    return str(arguments["path"])
