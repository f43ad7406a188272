"""`fit`: data -> problem -> global scan -> polish -> result -> profile intervals, with its safeguards."""

from __future__ import annotations

import dataclasses
import time
import warnings
from collections.abc import Mapping

import jax
import numpy as np

from .._domain import format_value
from ..data import as_data
from ._errors import FitError
from ._models import BARNOCKI_DAVIS, TYPICAL
from ._optimize import MAX_ITERATIONS, SEEDS, TOLERANCE, polish, prepare, threshold_95
from ._problem import Problem
from ._profile import TANGENT, profile_intervals, runs_to_the_edge, tangent_rises, unresolved
from ._bound import settle_on_bound
from ._result import Identifiability, LocalMinimum, Status, build, heading_out
from ._scan import RELABEL_PASSES, SCAN_POINTS, relabelled, scan

__all__ = ["DEFAULT_START", "fit"]

DEFAULT_START = (TYPICAL["eps"], TYPICAL["a"])
"""Start (eps, a) when none is given: a dissipative but not extreme dry restitution, a = 1."""


def fit(data, optimizer: str = "lbfgs", start=None, max_iterations: int | None = None,
        tolerance: float = TOLERANCE, learning_rate: float = 0.05, intervals: bool = True, *,
        model=BARNOCKI_DAVIS, fix=None, per=None, columns=None, units=None, ignore=None):
    """Fit the model's parameters (eps and a for the paper's) to a data set by weighted least squares.

    The search is global: a scan of chi^2 over the parameters' ranges (``granjax.fit._scan``),
    then optax's L-BFGS from the start and from the scan's deepest local minima, with the
    active set where one stalls on a kink (``granjax.fit._optimize``). The result is the
    lowest chi^2 they reach; other optima within the 95 % threshold are listed in
    ``local_minima``. Profile-likelihood intervals follow (``granjax.fit._profile``); a
    profile that finds a lower chi^2 than the fit's is a finding: the polish goes on from
    there, the intervals are profiled again, and a note says so.

    The fit runs in float64 and refuses to run without it: call
    ``jax.config.update("jax_enable_x64", True)`` first (float32 cannot resolve a chi^2
    minimum to the tolerance of a fit).

    **Arguments:**
    - ``data``: a `granjax.data.BagnoldData`, a pandas DataFrame, a path to a CSV file or a
      mapping of column arrays, validated by `granjax.data.as_data`.
    - ``optimizer``: ``"lbfgs"`` (optax's L-BFGS with its zoom line search) or
      ``"adam"`` (optax's Adam, step ``learning_rate`` halved every 1000 steps).
    - ``start``: the model's parameter values to start from, in the order of its free
      parameters (eps, a for the paper's model); default `DEFAULT_START`.
    - ``max_iterations``: default `granjax.fit.MAX_ITERATIONS` of the optimizer.
    - ``tolerance``: the convergence test, in standard errors.
    - ``intervals``: compute the profile-likelihood intervals.
    - ``model``, ``fix``, ``per``: the closure (a `Model`, or its name in `MODELS`), parameters held fixed
      {name: value}, and parameters fitted per label {name: column} (see `granjax.fit.Problem`).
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
    problem = Problem(data, model=model, fix=fix, per=per).require_free()
    start = _start(problem, start)
    start_z = problem.unconstrained(start)
    timer = time.perf_counter()
    problem.compile()
    problem.spread(SCAN_POINTS).compile()
    prepare(problem, optimizer, learning_rate)
    timings = {"compile": time.perf_counter() - timer}
    timer = time.perf_counter()
    r, _ = problem.evaluate(start_z[None])
    with np.errstate(over="ignore", invalid="ignore"):
        squares = r[0] * r[0]
        total = squares.sum()
    if not np.isfinite(total):
        raise FitError(_not_finite(problem, start, squares))
    seeds = scan(problem, start_z, SEEDS)
    timings["scan"] = time.perf_counter() - timer
    arguments = dict(optimizer=optimizer, max_iterations=max_iterations, tolerance=tolerance,
                     learning_rate=learning_rate)
    timer = time.perf_counter()
    ranked = _ranked(polish(problem, seeds, **arguments))
    # Labels left in a valley of their own that is not their deepest, at the shared values found: moved, and
    # polished again; each pass lowers chi^2, so this ends.
    for _ in range(RELABEL_PASSES):
        moved = relabelled(problem, ranked[0].z) if np.isfinite(ranked[0].chi2) else None
        if moved is None:
            break
        ranked = _ranked(polish(problem, moved[None], **arguments) + ranked)
    timings["fit"] = time.perf_counter() - timer
    notes = []
    result = _result(problem, ranked, optimizer, tolerance, start, timings, notes)

    if intervals:
        timer = time.perf_counter()
        while result.converged and result.std is not None and unresolved(result) is None:
            found, interval_notes, lower = profile_intervals(result, names=_profiled(problem))
            if lower is None:
                note = profile_note(result)
                result = result.with_intervals(found, interval_notes + ([note] if note else []),
                                               edges=runs_to_the_edge(result, found))
                break
            # The profile reached a lower chi^2 than the fit's: the polish goes on from there. Each pass lowers
            # chi^2 by more than the profile's resolution, so this ends.
            chi2_before = result.chi2
            [end] = polish(problem, lower[None], **arguments)
            ranked = [end] + [other for other in ranked if not np.allclose(other.z, end.z, rtol=1e-6, atol=1e-6)]
            notes.append(f"the profile likelihood found chi^2 lower than the fit's (by {chi2_before - end.chi2:.3g}): "
                         "the fit went on from there")
            result = _result(problem, ranked, optimizer, tolerance, start, timings, notes)
        why = unresolved(result) if result.converged and result.std is not None else None
        if why:
            result = result.with_intervals(None, [why])
        result = result.with_timings(intervals=time.perf_counter() - timer)
    else:
        result = result.unprofiled()
    # A fit that stalled beyond the scan on its way to a physical bound may have its optimum there: with exact data
    # and unit weights, chi^2 and its standard errors shrink together towards eps = 1, and no step reaches it.
    heading = heading_out(problem, ranked[0]) if result.status in (Status.STALLED, Status.MAX_ITERATIONS) else []
    if (result.identifiability is Identifiability.ON_BOUND and result.status is not Status.NONFINITE) or heading:
        given = dict(zip(problem.names, start))
        result = settle_on_bound(result, lambda bound: fit(
            data, optimizer, given, max_iterations, tolerance, learning_rate, intervals, model=model,
            fix={**problem.fixed, **bound}, per=per), intervals, heading)
    if not result.converged:
        reason = next((problem for problem in result.problems if "max_iterations" in problem), result.status.message)
        warnings.warn(f"the {optimizer} fit did not converge: {reason} (likely cause: {result.cause})",
                      RuntimeWarning, stacklevel=2)
    elif not result.trusted:
        warnings.warn(f"the fit gives no result to trust: {result.message} (likely cause: {result.cause})",
                      RuntimeWarning, stacklevel=2)
    return result


PROFILED_LABELS = 10
"""Per-label copies get profile intervals up to this many labels of their parameter; beyond, their standard errors.

Each profiled coordinate costs a march and a root search of inner fits over all k coordinates, so profiling
every copy grows as labels^2. The shared parameters, which every point informs, are always profiled; a copy,
informed by its own label's few points, has its standard error, and a note says so (`profile_note`)."""


def _profiled(problem):
    """The free parameters whose profile intervals are computed (`PROFILED_LABELS`)."""
    return [name for name, base in zip(problem.names, problem.bases)
            if base not in problem.per or len(problem.labels[base]) <= PROFILED_LABELS]


QUADRATIC = (0.5, 2.0)
"""A copy's rise along its profile tangent (`tangent_rises`) within these fractions of the quadratic's leaves its
standard error within a factor sqrt(2) of what chi^2 allows there; outside, a note names the copy."""


def profile_note(result):
    """The note on the per-label copies left without profile intervals, naming those whose chi^2 is not quadratic
    within two standard errors (`tangent_rises`); None where every parameter has intervals."""
    problem = result.search.problem
    left = sorted({base for base in problem.per if len(problem.labels[base]) > PROFILED_LABELS})
    if not left:
        return None
    note = (f"{', '.join(left)} per label ({', '.join(str(len(problem.labels[b])) for b in left)} labels, more than "
            f"{PROFILED_LABELS}): the copies have standard errors from the curvature and no profile intervals; "
            "the shared parameters' intervals are profiled")
    copies = [name for name, base in zip(problem.names, problem.bases) if base in left]
    rises = tangent_rises(result, copies)
    off = [(name, high, low) for name, high, low in zip(copies, *rises)
           if not all(QUADRATIC[0] <= rise <= QUADRATIC[1] for rise in (high, low))]
    if off:
        shown = ", ".join(f"{name} ({high:.2g}, {low:.2g})" for name, high, low in off[:12])
        more = f" and {len(off) - 12} more" if len(off) > 12 else ""
        note += (f". For {len(off)} of the {len(copies)} copies chi^2 is not quadratic within {TANGENT:g} standard "
                 f"errors, and their standard errors misstate what the data allow: {shown}{more} (chi^2's rise "
                 f"{TANGENT:g} standard errors out along the profile's tangent, high side and low side, as a fraction "
                 "of the quadratic's; below 1 the data allow more; a point near its onset N0 most often). Fit such "
                 f"labels in groups of at most {PROFILED_LABELS} for their profile intervals")
    return note


def _result(problem, ranked, optimizer, tolerance, start, timings, notes):
    best = ranked[0]
    threshold = threshold_95(problem, best.chi2)
    # One within chi^2's rounding of the best is the best itself, reached twice (a hair apart in z near eps = 1).
    rounding = problem.chi2_rounding(best.r)
    minima = [LocalMinimum(dict(zip(problem.names, problem.natural(end.z).tolist())), end.chi2, end.chi2 - best.chi2)
              for end in ranked[1:] if end.status is Status.CONVERGED and rounding < end.chi2 - best.chi2 <= threshold]
    result = build(problem, best, optimizer=optimizer, tolerance=tolerance, start=start, local_minima=minima,
                   history=best.history, timings=timings, notes=notes)
    if best.status is Status.MAX_ITERATIONS:
        result = dataclasses.replace(result, problems=result.problems + (
            f"stopped after max_iterations = {best.iterations}",))
    return result


def _ranked(ends):
    """The polished ends, converged first, then by chi^2, repeats (the same optimum reached twice) dropped."""
    order = sorted(ends, key=lambda end: (end.status is not Status.CONVERGED, end.chi2))
    kept = []
    for end in order:
        if not any(np.allclose(end.z, other.z, rtol=1e-6, atol=1e-6) for other in kept):
            kept.append(end)
    return kept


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
    for name, value, transform in zip(problem.names, start, problem.transforms):
        # The open range: a fit reaches a closed end (eps = 1) from inside, where its coordinate is finite.
        if not (transform.low < value < transform.high):
            raise FitError(f"invalid start: {name} = {format_value(value)} must lie inside ({transform.low:g}, "
                           f"{transform.high:g}) to start a fit")
    return start


def _not_finite(problem, start, squares):
    """Which rows make chi^2 not finite at the start: those whose r^2 is not finite, or, where only the sum
    overflows, those whose r^2 alone exceeds float64's largest number over the number of points."""
    rows = np.flatnonzero(~np.isfinite(squares))
    if not len(rows):
        rows = np.flatnonzero(squares > np.finfo(np.float64).max / len(squares))
    data = problem.data
    shown = "; ".join(f"line {data.line[row]} (N = {data.N[row]:g}, mu = {data.mu[row]:g}"
                      + ("" if data.mu_err is None else f", mu_err = {data.mu_err[row]:g}") + ")" for row in rows[:5])
    more = f" and {len(rows) - 5} more" if len(rows) > 5 else ""
    return (f"chi^2 is not finite at the start {_describe(problem, start)}: in {data.path}, {shown}{more} make "
            "((mu_model - mu)/sigma)^2 overflow float64 or cannot be evaluated; mu is a stress ratio, of order 1")


def _describe(problem, values):
    return ", ".join(f"{name} = {value:g}" for name, value in zip(problem.names, values))
