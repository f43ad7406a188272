"""`fit`: data -> problem -> global scan -> polish -> result -> profile intervals, with its safeguards."""

from __future__ import annotations

import dataclasses
import time
import warnings
from collections.abc import Mapping

import jax
import numpy as np

from .._domain import check_parameters
from ..data import as_data
from ._errors import FitError
from ._models import BARNOCKI_DAVIS, TYPICAL
from ._optimize import MAX_ITERATIONS, TOLERANCE, grid_minima, polish, prepare, scan
from ._problem import Problem
from ._profile import LEVELS, delta_chi2_threshold, minimum_on_a_kink, minimum_on_kinks, profile_intervals
from ._result import LocalMinimum, Status, build

__all__ = ["DEFAULT_START", "SCAN_POINTS", "fit"]

DEFAULT_START = (TYPICAL["eps"], TYPICAL["a"])
"""Start (eps, a) when none is given: a dissipative but not extreme dry restitution, a = 1."""
SCAN_POINTS = 1024
"""Beyond this many data points the global scan and the first polish use an evenly spread subset."""
SUBSET_TOLERANCE = 1e-3
"""How closely (in standard errors) the first polish, on the subset, locates its optima."""
SUBSET_ITERATIONS = 10
"""At most this many L-BFGS steps on the subset: where its chi^2 has a kink at the optimum (a point on its onset N0)
the polish cannot meet the tolerance there and would wait out its patience; all the points take it on."""
RESTARTS = 3
"""How many times a profile that finds a lower chi^2 may restart the fit."""


def fit(data, optimizer: str = "lbfgs", start=None, max_iterations: int | None = None,
        tolerance: float = TOLERANCE, learning_rate: float = 0.05, intervals: bool = True, *,
        model=BARNOCKI_DAVIS, fix=None, per=None, columns=None, units=None, ignore=None):
    """Fit the model's parameters (eps and a for the paper's) to a data set by weighted least squares.

    The search is global (``granjax.fit._optimize``): a scan of chi^2 over the parameters'
    ranges, then optax from the start and from the scan's deepest local minima. The result
    is the lowest chi^2 they reach; other optima within the 95 % threshold are listed in
    ``local_minima``. Profile-likelihood intervals follow (``granjax.fit._profile``); a
    profile that finds a lower chi^2 restarts the fit from there, and a note says so.

    The fit runs in float64 and refuses to run without it: call
    ``jax.config.update("jax_enable_x64", True)`` first (float32 cannot resolve a chi^2
    minimum to the tolerance of a fit).

    **Arguments:**
    - ``data``: a `granjax.data.BagnoldData`, a pandas DataFrame, a path to a CSV file or a
      mapping of column arrays, validated by `granjax.data.as_data`.
    - ``optimizer``: ``"lbfgs"`` (optax's L-BFGS direction with a batched line search) or
      ``"adam"`` (optax's Adam, step ``learning_rate`` halved every 1000 steps).
    - ``start``: the model's parameter values to start from, in the order of its free
      parameters (eps, a for the paper's model); default `DEFAULT_START`.
    - ``max_iterations``: default `granjax.fit.MAX_ITERATIONS` of the optimizer.
    - ``tolerance``: the convergence test, in standard errors.
    - ``intervals``: compute the profile-likelihood intervals.
    - ``model``, ``fix``, ``per``: the closure, parameters held fixed {name: value}, and
      parameters fitted per label {name: column} (see `granjax.fit.Problem`).
    - ``columns``, ``units``, ``ignore``: for data from a file or a data frame, as `granjax.data.load`
      takes them.

    **Returns:** a `FitResult`. A fit that ends without converging warns (RuntimeWarning);
    ``result.trusted`` says whether it can be trusted (``status`` and ``identifiability`` say why not).

    **Raises:** `granjax.data.DataError` for bad data, TypeError for data of another kind;
    `FitError` for an invalid optimizer, start, fix or per, for a start where
    chi^2 is not finite, or when float64 is off.
    """
    data = as_data(data, columns=columns, units=units, ignore=ignore)
    if not jax.config.jax_enable_x64:
        raise FitError("granjax.fit needs float64: call jax.config.update('jax_enable_x64', True) "
                       "before any JAX computation")
    if optimizer not in MAX_ITERATIONS:
        raise FitError(f"optimizer must be one of {', '.join(MAX_ITERATIONS)}, not {optimizer!r}")
    problem = Problem(data, model=model, fix=fix, per=per)
    start = _start(problem, start)
    start_z = problem.unconstrained(start)
    seeds_problem = problem if len(data) <= SCAN_POINTS else Problem(_spread_subset(data, SCAN_POINTS),
                                                                     model=model, fix=fix, per=per)
    timer = time.perf_counter()
    problem.compile()
    if seeds_problem is not problem:
        seeds_problem.compile()
    prepare(optimizer, learning_rate, problem.k)
    timings = {"compile": time.perf_counter() - timer}
    timer = time.perf_counter()
    r, _ = problem.evaluate(start_z[None])
    if not np.isfinite(r).all():
        raise FitError(f"chi^2 is not finite at the start {_describe(problem, start)}")
    seeds = scan(seeds_problem, start_z)
    timings["scan"] = time.perf_counter() - timer
    arguments = dict(optimizer=optimizer, max_iterations=max_iterations, tolerance=tolerance,
                     learning_rate=learning_rate)

    timer = time.perf_counter()
    if seeds_problem is problem:
        ends = polish(problem, seeds, **arguments)
    else:
        # The subset only has to tell the basins apart: its optima to SUBSET_TOLERANCE standard
        # errors (chi^2 within 1e-6 of theirs); the polish on all the points takes them the rest of the way.
        subset = {"tolerance": max(tolerance, SUBSET_TOLERANCE)}
        if optimizer == "lbfgs":
            subset["max_iterations"] = min(SUBSET_ITERATIONS, MAX_ITERATIONS[optimizer] if max_iterations is None
                                           else max_iterations)
        ends = polish(seeds_problem, seeds, **{**arguments, **subset})
        # On all the points, the subset's best and whatever the subset cannot tell from it.
        ranked = _ranked(ends)
        threshold = delta_chi2_threshold(LEVELS["95%"], len(seeds_problem.points), ranked[0].chi2,
                                         problem.absolute_sigma, problem.k)
        close = [end.z for end in ranked if end.chi2 - ranked[0].chi2 <= threshold]
        ends = polish(problem, np.array(close), **arguments)
    ranked = _ranked(_rescued(problem, ends, tolerance))
    ranked = _ranked(ranked + _rescued(problem, _nearby_minima(problem, ranked[0], **arguments), tolerance))
    timings["fit"] = time.perf_counter() - timer
    notes = []
    result = _result(problem, ranked, optimizer, tolerance, start, timings, notes)

    if intervals:
        timer = time.perf_counter()
        for _ in range(RESTARTS + 1):
            if not (result.converged and result.std is not None and _resolvable(result)):
                break
            found, interval_notes, lower = profile_intervals(result)
            if lower is None:
                result = result.with_intervals(found, interval_notes)
                break
            chi2_before = result.chi2
            ranked = _ranked(polish(problem, lower[None], **arguments) + ranked)
            notes.append(f"the profile likelihood found chi^2 lower than the fit's (by "
                         f"{chi2_before - ranked[0].chi2:.3g}): the fit restarted from there")
            result = _result(problem, ranked, optimizer, tolerance, start, timings, notes)
        if result.converged and result.std is not None and not _resolvable(result):
            result = result.with_intervals(None, ["with unit weights and chi^2 at its floor, the profile cannot "
                                                  "resolve intervals; the standard errors stand"])
        result = result.with_timings(intervals=time.perf_counter() - timer)
    if not result.converged:
        reason = next((problem for problem in result.problems if "max_iterations" in problem), result.status.message)
        warnings.warn(f"the {optimizer} fit did not converge: {reason} (likely cause: {result.status.cause})",
                      RuntimeWarning, stacklevel=2)
    elif not result.trusted:
        warnings.warn(f"the fit gives no result to trust: {result.message} (likely cause: {result.cause})",
                      RuntimeWarning, stacklevel=2)
    return result


def _rescued(problem, ends, tolerance):
    """The ends, those that stalled near the lowest polished onto the kink of chi^2 they stalled at.

    First the active-set step (`minimum_on_kinks`, any number of parameters); for two parameters,
    where it finds nothing, the golden section along the profile (`minimum_on_a_kink`).

    Only an end that could be the optimum or a reported local minimum is worth it: one within
    twice the 95 % threshold of the lowest chi^2 reached.
    """
    if not ends:
        return ends
    lowest = min(end.chi2 for end in ends)
    threshold = _threshold_95(problem, lowest)
    return [(minimum_on_kinks(problem, end, tolerance) or minimum_on_a_kink(problem, end) or end)
            if end.status is Status.STALLED and end.chi2 - lowest <= 2 * threshold else end for end in ends]


NEARBY = 16
"""Points per coordinate of the scan around the optimum that looks for other optima near it."""


def _nearby_minima(problem, best, **arguments):
    """Other optima within a few standard errors of ``best``, found by a fine scan around it and polished.

    Optima that lie within the 95 % likelihood region lie within a few standard errors of
    the best, closer together than the global scan's grid can tell apart (the N0 clamp
    makes such neighbours common in data near the onset). A grid of `NEARBY` points per
    coordinate over +-4 standard errors finds their basins.
    """
    if best.status is not Status.CONVERGED or len(problem.points) > SCAN_POINTS:
        return []
    H = best.J.T @ best.J
    try:
        std = np.sqrt(np.diag(np.linalg.inv(H)))
    except np.linalg.LinAlgError:
        return []
    if not np.all(np.isfinite(std)):
        return []
    count = max(3, int(round((NEARBY**2) ** (1 / problem.k)))) if problem.k > 2 else NEARBY
    axes = [z + 4 * s * np.linspace(-1, 1, count) for z, s in zip(best.z, std)]
    grid = np.array(np.meshgrid(*axes, indexing="ij")).reshape(problem.k, -1).T
    r, _ = problem.evaluate(grid)
    chi2 = np.sum(r * r, axis=1)
    chi2 = np.where(np.isfinite(chi2), chi2, np.inf).reshape((count,) * problem.k)
    lowest = grid_minima(chi2)
    threshold = _threshold_95(problem, best.chi2)
    seeds = [grid[index] for index in np.flatnonzero(lowest.ravel())
             if chi2.flat[index] - best.chi2 <= 2 * threshold and not np.allclose(grid[index], best.z, atol=1e-12)]
    return polish(problem, np.array(seeds), **arguments) if seeds else []


def _result(problem, ranked, optimizer, tolerance, start, timings, notes):
    best = ranked[0]
    threshold = _threshold_95(problem, best.chi2)
    minima = [LocalMinimum(dict(zip(problem.names, problem.natural(end.z).tolist())), end.chi2, end.chi2 - best.chi2)
              for end in ranked[1:] if end.status is Status.CONVERGED and end.chi2 - best.chi2 <= threshold]
    result = build(problem, best, optimizer=optimizer, tolerance=tolerance, start=start, local_minima=minima,
                   history=best.history, timings=timings, notes=notes)
    if best.status is Status.MAX_ITERATIONS:
        result = dataclasses.replace(result, problems=result.problems + (
            f"stopped after max_iterations = {best.iterations}",))
    return result


def _threshold_95(problem, chi2):
    """The 95 % rise of chi^2 above ``chi2``; 0 with unit weights and no degrees of freedom, where it is undefined."""
    if not problem.absolute_sigma and len(problem.points) <= problem.k:
        return 0.0
    return delta_chi2_threshold(LEVELS["95%"], len(problem.points), chi2, problem.absolute_sigma, problem.k)


def _ranked(ends):
    """The polished ends, converged first, then by chi^2, repeats (the same optimum reached twice) dropped."""
    order = sorted(ends, key=lambda end: (end.status is not Status.CONVERGED, end.chi2))
    kept = []
    for end in order:
        if not any(np.allclose(end.z, other.z, rtol=1e-6, atol=1e-6) for other in kept):
            kept.append(end)
    return kept


def _resolvable(result):
    """False for data fitted to rounding with unit weights: the profile's thresholds are then below chi^2's rounding."""
    return result.absolute_sigma or result.chi2 > result.search.problem.chi2_floor


def _start(problem, start):
    """The start as the free parameters' values, checked against their ranges.

    ``start`` is a sequence in the order of the free parameters, or a mapping from a
    model parameter's name (each of its per-label copies starts there) or a free
    parameter's own name (``"a[water]"``) to a value; names it leaves out take defaults.
    """
    given = {}
    if isinstance(start, Mapping):
        known = set(problem.names) | set(problem.bases) | set(problem.fixed)
        unknown = sorted(set(start) - known)
        if unknown:
            raise FitError(f"start: unknown parameter(s) {', '.join(unknown)}; the free parameters are "
                           f"{', '.join(problem.names)}")
        given, start = dict(start), None
    if start is None:
        start = [given.get(name, given.get(base)) if name in given or base in given
                 else problem.model.parameter(base).typical for name, base in zip(problem.names, problem.bases)]
    start = tuple(float(x) for x in start)
    if len(start) != problem.k:
        raise FitError(f"start must give {problem.k} numbers ({', '.join(problem.names)}); got {len(start)}")
    for name, base, value, transform in zip(problem.names, problem.bases, start, problem.transforms):
        if base in ("eps", "a"):
            try:
                check_parameters(**{base: value})
            except ValueError as error:
                raise FitError(f"invalid start: {error}") from None
        if not (transform.low < value < transform.high):
            raise FitError(f"invalid start: {name} = {value!r} must lie inside ({transform.low:g}, "
                           f"{transform.high:g}) to start a fit")
    return start


def _describe(problem, values):
    return ", ".join(f"{name} = {value:g}" for name, value in zip(problem.names, values))


def _spread_subset(data, size):
    """``size`` points spread evenly through the data set (the order of the file)."""
    take = np.unique(np.linspace(0, len(data) - 1, size).round().astype(int))
    arrays = {field: getattr(data, field)[take] for field in ("N", "mu", "nu", "series", "fluid", "source", "line")}
    if data.mu_err is not None:
        arrays["mu_err"] = data.mu_err[take]
    return dataclasses.replace(data, **arrays)
