"""Figures of a fit: the paper's Fig. 2 redrawn, convergence against wall time, sensitivities.

Reads results only; never reaches back into the numerics beyond evaluating the model on
a plotting grid. Uses matplotlib's object API with the Agg canvas, so it needs no display
and changes no global matplotlib state.
"""

from __future__ import annotations

import numpy as np

from . import mu as stress_ratio_at
from . import stress_ratio
from .data import BagnoldData

PAPER = {"eps": 0.95, "a": 5.0, "nu": (0.40, 0.56)}
"""The theory lines of the paper's Fig. 2."""
MACRO_VISCOUS_LIMIT, GRAIN_INERTIA_LIMIT = 40.0, 450.0
"""Bagnold's regimes as Hunt et al. (2002) quote them: N < 40 and N > 450."""
MARKERS = ["s", "o", "^", "D", "v", "P", "X"]


def _figure(width=6.4, height=4.8, ncols=1):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(figure)
    return figure, figure.subplots(1, ncols)


def _shade_regimes(axis):
    axis.axvspan(axis.get_xlim()[0], MACRO_VISCOUS_LIMIT, color="tab:blue", alpha=0.08, lw=0,
                 label=f"macro-viscous regime, N < {MACRO_VISCOUS_LIMIT:g}")
    axis.axvspan(GRAIN_INERTIA_LIMIT, axis.get_xlim()[1], color="tab:red", alpha=0.08, lw=0,
                 label=f"grain-inertia regime, N > {GRAIN_INERTIA_LIMIT:g}")


def _marker_of(nu_values):
    return {nu: MARKERS[k % len(MARKERS)] for k, nu in enumerate(np.unique(nu_values))}


def figure2(data: BagnoldData, result, path) -> None:
    """The paper's Fig. 2 with the fit: mu against N, data, fitted and paper curves, limits, regimes.

    Symbols follow the paper: one marker per concentration (squares for the lowest, circles
    for the next), open for water and filled for any other fluid (the paper's mixture).
    """
    figure, axis = _figure(10.5, 5.2)
    N_grid = np.geomspace(min(1.0, data.N.min() / 3), max(1e5, data.N.max() * 3), 400)
    axis.set_xscale("log")
    axis.set_xlim(N_grid[0], N_grid[-1])
    markers = _marker_of(data.nu)
    for series in dict.fromkeys(zip(data.series, data.fluid, data.nu)):
        label, fluid, nu = series
        where = (data.series == label) & (data.fluid == fluid) & (data.nu == nu)
        filled = fluid not in ("", "water")
        axis.errorbar(
            data.N[where], data.mu[where], yerr=None if data.mu_err is None else data.mu_err[where],
            fmt=markers[nu], color="k", mfc="k" if filled else "white", ms=6, lw=0.8, capsize=2,
            label=f"{label or 'data'} ({fluid or 'fluid not given'}, nu = {nu:g})",
        )
    colours = {nu: f"C{k}" for k, nu in enumerate(np.unique(data.nu))}
    for nu, colour in colours.items():
        axis.plot(N_grid, np.asarray(stress_ratio_at(N_grid, result.eps, result.a, nu, data.nu_max)), color=colour,
                  lw=1.8, label=f"fit: eps = {result.eps:.4g}, a = {result.a:.4g}, nu = {nu:g}")
    for nu, style in zip(PAPER["nu"], ("--", "-")):
        axis.plot(N_grid, np.asarray(stress_ratio_at(N_grid, PAPER["eps"], PAPER["a"], nu)), "k", ls=style, lw=0.9,
                  alpha=0.6, label=f"paper: eps = {PAPER['eps']}, a = {PAPER['a']:g}, nu = {nu:.2f}")
    axis.axhline(float(stress_ratio(0.0)), color="k", ls="-.", lw=0.9, label="e = 0, Eq. (6)")
    axis.axhline(float(stress_ratio(result.eps)), color="k", ls=":", lw=1.2, label="e = eps (fit), Eq. (6)")
    _shade_regimes(axis)
    axis.set_xlabel("Bagnold number N (Eq. 8), dimensionless")
    axis.set_ylabel("stress ratio mu = s/p, dimensionless")
    title = "Fig. 2 of the seed paper, redrawn with the fit"
    if data.synthetic:
        title = "SYNTHETIC DATA (not measurements) - " + title
    axis.set_title(title, fontsize=10)
    axis.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    axis.set_ylim(0, 1.05)
    figure.savefig(path, dpi=150)


def convergence(results: dict, path) -> None:
    """Relative excess chi^2 and the distance to the optimum (in standard errors) against wall time.

    ``results`` maps an optimizer's name to its `FitResult`; the optimum and its covariance
    are those of the result with the lowest chi^2.
    """
    best = min(results.values(), key=lambda r: r.chi2)
    figure, (loss_axis, distance_axis) = _figure(10.0, 4.2, ncols=2)
    inverse = np.linalg.inv(np.asarray(best.covariance)) if best.covariance is not None else np.eye(2)
    # Below these floors the differences are rounding: chi^2 carries ~16 digits.
    chi2_floor, distance_floor = 1e-16, 1e-12
    for k, (name, result) in enumerate(results.items()):
        history = result.history
        seconds = np.maximum(np.asarray(history["seconds"]), 1e-6)
        excess = np.maximum((np.asarray(history["chi2"]) - best.chi2) / best.chi2, chi2_floor)
        offset = np.stack([np.asarray(history["eps"]) - best.eps, np.asarray(history["a"]) - best.a], axis=1)
        distance = np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", offset, inverse, offset), distance_floor**2))
        loss_axis.loglog(seconds, excess, f"C{k}.-", ms=3, label=f"{name} ({result.iterations} iterations)")
        distance_axis.loglog(seconds, distance, f"C{k}.-", ms=3, label=name)
    loss_axis.set_xlabel("wall time since the first iteration, s")
    loss_axis.set_ylabel("(chi^2 - chi^2_min) / chi^2_min (floor 1e-16)")
    distance_axis.set_xlabel("wall time since the first iteration, s")
    distance_axis.set_ylabel("distance to the optimum, standard errors (floor 1e-12)")
    for axis in (loss_axis, distance_axis):
        axis.legend(fontsize=8)
        axis.grid(True, which="major", alpha=0.3)
    figure.suptitle("Error of the fit against run time (compilation excluded)", fontsize=10)
    figure.savefig(path, dpi=150)


def sensitivities(sensitivity: dict, data: BagnoldData, path) -> None:
    """d mu/d eps and d mu/d a at the fitted parameters against N: curves per nu, and the data points."""
    figure, axes = _figure(10.0, 4.2, ncols=2)
    markers = _marker_of(data.nu)
    points = sensitivity["points"]
    for k, (nu, curve) in enumerate(sensitivity["curves"].items()):
        for axis, key in zip(axes, ("dmu_deps", "dmu_da")):
            axis.plot(curve["N"], curve[key], f"C{k}", lw=1.5, label=f"nu = {nu}")
            where = np.isclose(points["nu"], float(nu))
            axis.plot(np.asarray(points["N"])[where], np.asarray(points[key])[where], markers[float(nu)],
                      color=f"C{k}", mfc="white", ms=5, ls="none", label=f"data points, nu = {nu}")
    for axis, name in zip(axes, ("d mu / d eps", "d mu / d a")):
        axis.set_xscale("log")
        axis.axhline(0.0, color="k", lw=0.6)
        axis.set_xlabel("Bagnold number N, dimensionless")
        axis.set_ylabel(f"{name}, dimensionless" if "eps" in name else f"{name}, dimensionless per unit a")
        _shade_regimes(axis)
        axis.legend(fontsize=7)
    synthetic = "SYNTHETIC DATA - " if data.synthetic else ""
    figure.suptitle(f"{synthetic}Sensitivity of mu to the parameters at the fit (from jacfwd)", fontsize=10)
    figure.savefig(path, dpi=150)
