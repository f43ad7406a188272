"""An optimum on a physical bound of a parameter (eps = 1, the elastic limit): a constrained optimum, checked as one.

The optimizer works in unconstrained coordinates (`granjax.fit.Transform`), where eps = 1 is
z = +inf: a fit whose optimum is the elastic limit runs towards it and ends within
`BOUND_MARGIN` of it. Where that end is one the physics allows (`ModelParameter.closed`), the
end is a candidate constrained optimum, with theta_b on its bound and the others free. It is
one when the Karush-Kuhn-Tucker conditions hold (Nocedal & Wright 2006, Numerical
Optimization, Theorem 12.1):

- the projected gradient vanishes: the fit with theta_b held on its bound (`fix`, a `Problem`
  of one parameter fewer, fitted by `granjax.fit.fit` with its scan and safeguards)
  converges, so d chi^2 / d theta_j = 0 for every other j (where no other is free, the held
  fit is the model evaluated on the bound, and this holds trivially);
- the multiplier has the right sign: chi^2 rises into the range, d chi^2 / d theta_b <= 0 at
  an upper bound (>= 0 at a lower one). The slope g is taken at the bound from the fit's own
  Jacobian (d chi^2/d theta = 2 J^T r). A slope of the wrong sign whose Gauss-Newton step
  into the range, g / (2 F_bb), is below the fit's tolerance in standard errors
  (sqrt(s^2 / F_bb), F_bb = J_b^T J_b and s^2 = 1 with mu_err, chi^2/dof without) is zero to
  that tolerance.

Where both hold, the result is the held fit's, with theta_b in ``bound``: the others' standard
errors are those with theta_b held; their profile-likelihood intervals minimise chi^2 over
theta_b too, free within its range (`_others`); and theta_b's profile-likelihood interval
is one-sided, from where its profile P(theta_b) (chi^2 minimised over the others,
`granjax.fit.profile`) has risen by the level's threshold (``granjax.fit._statistics``) up to
the bound, closed by ``scipy.optimize.toms748``. ``dof`` and the information criteria count
theta_b among the parameters estimated. Where the slope has the wrong sign, the optimum is
inside the range and the fit did not reach it: the result stays one not to trust, and says so.
"""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
from scipy.optimize import toms748

from ._optimize import Polished
from ._problem import Problem
from ._profile import profile, profile_intervals, unresolved
from ._result import (BOUND_MARGIN, CRITERIA_NOTES, Identifiability, Status, bounds_reached, build, criteria_notes,
                      physical_bound)
from ._statistics import LEVELS, delta_chi2_threshold, statistics

__all__ = ["settle_on_bound"]

INSIDE = 1e-12
"""How far inside its bound (a fraction of the range, or of the scale on a log scale) the slope there is taken:
far enough for the transform to hold its digits, near enough that the slope is the bound's."""
MARCH = 0.25
"""The one-sided profile's first step, in standard errors of theta_b; each next step doubles."""


def settle_on_bound(result, refit, intervals=True, heading=()):
    """``result`` checked as a constrained optimum on the physical bounds it reached (module docstring).

    **Arguments:** the `FitResult` of a fit that ended on a bound; ``refit(fix)``, the same fit with the
    extra fixed values ``fix`` {name: value}; whether to compute intervals; and ``heading``, the (index, end)
    of the bounds that a fit which stopped short was moving towards (`granjax.fit._result.heading_out`),
    tried where it reached none: the bound is then the optimum only if its chi^2 is not above the stop's.

    **Returns:** the held fit's `FitResult` with the bound parameters in ``bound`` where the optimum is one;
    else ``result``, with a problem saying why not where the slope has the wrong sign.
    """
    problem = result.search.problem
    theta = np.array([result.values[name] for name in problem.names])
    reached = bounds_reached(problem, theta) or list(heading)
    shared = [(j, end) for j, end in reached if problem.names[j] == problem.bases[j]]
    if not reached or len(shared) < len(reached) or not all(physical_bound(problem, j, end) for j, end in reached):
        return result
    bound = {problem.names[j]: (problem.transforms[j].low, problem.transforms[j].high)[end] for j, end in reached}
    if len(bound) == problem.k:
        held = _nothing_free(result, bound, intervals)
    else:
        with warnings.catch_warnings():
            # The held fit's own warnings speak of a fit the user did not ask for; its status comes back in the result.
            warnings.simplefilter("ignore", RuntimeWarning)
            held = refit(bound)
    if not held.converged:
        return result
    if not result.converged and held.chi2 > result.chi2 + problem.chi2_rounding(result.residuals):
        return result
    n, k = result.n_points, problem.k
    s2 = 1.0 if result.absolute_sigma else (held.chi2 / (n - k) if n > k else math.nan)
    z = _inside(problem, held, bound, reached)
    r, J_z = problem.evaluate(z[None])
    J = J_z[0] / problem.derivative(z)[None, :]
    gradient = 2 * J.T @ r[0]
    slopes, notes = {}, []
    for j, end in reached:
        name = problem.names[j]
        curvature = float(J[:, j] @ J[:, j])
        # Into the range is down from a high end, up from a low one: chi^2 must not fall that way.
        falls_inside = float(gradient[j]) * (1 if end == 1 else -1)
        distance = falls_inside / (2 * math.sqrt(curvature * s2)) if curvature > 0 else math.inf
        if not distance <= result.search.tolerance:
            if result.converged and result.chi2 <= held.chi2:
                return _inside_the_bound(result, name, bound[name], float(gradient[j]))
            why = (f"{name} ends on its physical bound {bound[name]:g}, but chi^2 falls into the range from "
                            f"there (d chi2/d {name} = {gradient[j]:.3g}, a step of {distance:.3g} standard errors): "
                            "the optimum lies inside, and the fit did not reach it")
            return dataclasses.replace(result, problems=result.problems + (why,))
        slopes[name] = (float(gradient[j]), math.sqrt(s2 / curvature) if curvature > 0 else math.inf, end)
    one_sided = {}
    if intervals and held.intervals is not None:
        for name, (slope, std, end) in slopes.items():
            found, note = _one_sided(result, held, name, bound[name], end, std)
            if found is None:
                return dataclasses.replace(result, problems=result.problems + (note,))
            one_sided[name] = found
            notes += [note] if note else []
        found, note = _others(result, held, bound)
        if found is None:
            return dataclasses.replace(result, problems=result.problems + (note,))
        one_sided.update(found)
        notes += note
    notes.append(_note(slopes, bound, others=len(bound) < problem.k, intervals=bool(one_sided)))
    return _at_bound(result, held, bound, one_sided, notes)


def _nothing_free(result, bound, intervals):
    """The held fit where every free parameter is on its bound: no parameter is left, and its result is the model
    there, with the search's own history."""
    problem = result.search.problem
    held = Problem(problem.data, model=problem.model, fix={**problem.fixed, **bound}, per=problem.per)
    r, J = held.evaluate(np.zeros((1, 0)))
    chi2 = float(r[0] @ r[0])
    ended = Polished(np.zeros(0), chi2, r[0], J[0], result.search.iterations,
                     Status.CONVERGED if math.isfinite(chi2) else Status.NONFINITE, 0.0, result.search.history)
    built = build(held, ended, optimizer=result.search.optimizer, tolerance=result.search.tolerance, start=(),
                  local_minima=(), history=result.search.history, timings=result.search.timings)
    if not intervals:
        return built
    # The bound parameter's profile is the one to resolve: its thresholds count it.
    why = unresolved(dataclasses.replace(result, chi2=built.chi2, residuals=built.residuals))
    return built.with_intervals(None, [why]) if why else built.with_intervals({})


def _others(result, held, bound):
    """({name: {level: (low, high)}} of the other parameters, notes), or (None, why) where their profile finds a
    chi^2 below the bound's.

    Their profiles minimise chi^2 over the bound parameters too, free within their range: held on the
    bound instead, the intervals would be conditional on it, narrower than the data allow, and would
    cover the truth less often than their level says. The unconstrained problem's profile does this:
    its inner minimum runs to the bound where the bound is lowest, and comes inside where that is.
    """
    problem = result.search.problem
    names = list(held.names)
    index = [problem.names.index(name) for name in names]
    # The march steps by the held fit's standard errors (unit steps where it has none); the bound parameters'
    # entries are never used.
    covariance = None
    if held.covariance is not None:
        covariance = np.eye(problem.k)
        covariance[np.ix_(index, index)] = held.covariance
    at_bound = dataclasses.replace(result, values={**result.values, **held.values}, chi2=held.chi2,
                                   covariance=covariance)
    found, notes, lower = profile_intervals(at_bound, names=names)
    if lower is not None:
        theta = problem.natural(lower)
        where = ", ".join(f"{name} = {value:.6g}" for name, value in zip(problem.names, theta))
        return None, (f"the profile of the other parameters finds chi^2 lower inside the range ({where}) than on the "
                      "bound: the optimum lies inside, and the fit did not reach it")
    return found, notes


def _inside(problem, held, bound, reached):
    """z of the held optimum, with each bound parameter `INSIDE` its bound."""
    theta = []
    for j, name in enumerate(problem.names):
        if name not in bound:
            theta.append(held.values[name])
            continue
        transform, end = problem.transforms[j], dict(reached)[j]
        span = transform.high - transform.low if math.isfinite(transform.high - transform.low) else 1.0
        theta.append(bound[name] - INSIDE * span if end == 1 else bound[name] + INSIDE * span)
    return problem.unconstrained(theta)


def _one_sided(result, held, name, value, end, std):
    """({level: (low, high)} of ``name``'s one-sided interval, note), or (None, why) where the profile finds a
    chi^2 below the bound's (module docstring)."""
    problem = result.search.problem
    transform = problem.transforms[problem.names.index(name)]
    inward = -1.0 if end == 1 else 1.0
    reach = (transform.high - transform.low) if math.isfinite(transform.high - transform.low) else math.inf
    thresholds = {level: delta_chi2_threshold(p, result.n_points, held.chi2, result.absolute_sigma, problem.k)
                  for level, p in LEVELS.items()}
    step = MARCH * (std if math.isfinite(std) and std > 0 else 0.01 * min(reach, 1.0))
    # The slope at the bound may be singular (chi^2 going as sqrt(1 - eps)), so the step from the curvature there
    # can be far too small: the march doubles out to the far end of the range, in one batch of inner fits.
    last = reach * (1 - 1e-9) if math.isfinite(reach) else step * 2.0 ** 60
    offsets = np.minimum(step * 2.0 ** np.arange(int(math.ceil(math.log2(last / step))) + 1), last)
    inside = dataclasses.replace(result, values={**result.values, name: value + inward * offsets[0]})
    rise = profile(inside, name, value + inward * offsets) - held.chi2
    if np.nanmin(rise) < -1e-6 * min(thresholds.values()):
        at = value + inward * offsets[int(np.nanargmin(rise))]
        return None, (f"the profile of {name} finds chi^2 lower inside the range ({name} = {at:.6g}, by "
                      f"{-np.nanmin(rise):.3g}) than on its bound {value:g}: the optimum lies inside, and the fit "
                      "did not reach it")
    found, notes = {}, []
    for level, threshold in thresholds.items():
        above = np.flatnonzero(rise >= threshold)
        if not len(above):
            found[level] = (None, value) if end == 1 else (value, None)
            notes.append(f"the {level} profile of {name} stays below its threshold out to "
                         f"{value + inward * offsets[-1]:.6g}: that end of its interval is not known")
            continue
        outside = offsets[above[0]]
        inner = offsets[above[0] - 1] if above[0] > 0 else 0.0

        def excess(t, threshold=threshold):
            if t == 0:  # on the bound itself, where P = 0 by construction (z would be infinite)
                return -threshold
            return float(profile(inside, name, [value + inward * t])[0] - held.chi2 - threshold)

        t = toms748(excess, inner, outside, xtol=1e-10 * max(std, 1e-12), rtol=4 * np.finfo(float).eps)
        found[level] = (float(value + inward * t), value) if end == 1 else (value, float(value + inward * t))
    return found, "; ".join(notes)


def _inside_the_bound(result, name, value, slope):
    """The unconstrained fit's own optimum, where it lies within `BOUND_MARGIN` of a physical bound but inside:
    identifiable, with its intervals closed at the bound where its profile reaches it."""
    problem = result.search.problem
    j = problem.names.index(name)
    intervals = result.intervals
    if intervals is not None and name in intervals:
        end = 1 if value == problem.transforms[j].high else 0
        closed = {level: tuple(value if (side == end and x is None) else x for side, x in enumerate(ends))
                  for level, ends in intervals[name].items()}
        intervals = {**intervals, name: closed}
    problems = tuple(line for line in result.problems if not line.startswith(f"{name} = "))
    note = (f"{name} = {result.values[name]:.10g} lies within {BOUND_MARGIN:g} of its physical bound {value:g} but "
            f"inside: chi^2 falls from the bound into the range (d chi2/d {name} = {slope:.3g} there), so this "
            "optimum stands; an interval that reaches the bound ends there")
    identifiability = Identifiability.IDENTIFIABLE if not problems else result.identifiability
    return dataclasses.replace(result, intervals=intervals, problems=problems, notes=result.notes + (note,),
                               identifiability=identifiability)


def _note(slopes, bound, others, intervals):
    parts = [f"{name} = {bound[name]:g} (d chi2/d {name} = {slope:.3g} there)" for name, (slope, _, _) in slopes.items()]
    held = ("the other parameters' standard errors are those with it held there" + (
            ", their intervals profile it within its range" if intervals else "") if others
            else "no other parameter is free")
    own = ", and its own intervals are one-sided" if intervals else ""
    return ("the optimum lies on a physical bound, " + ", ".join(parts) + ": a constrained optimum, chi^2 rising "
            f"into the range; {held}{own}")


def _at_bound(result, held, bound, one_sided, notes):
    """The held fit's result, with the bound parameters' values, one-sided intervals, and every statistic that
    counts parameters counting them."""
    n, k = result.n_points, len(held.names) + len(bound)
    fitted = statistics(held.chi2, n, k, result.absolute_sigma, held.search.problem.chi2_floor)
    # The held fit's notes on an undefined criterion count the parameters without the bound ones: these replace them.
    stale = (CRITERIA_NOTES[0], *criteria_notes({"aic": 0.0, "aicc": None}, n, len(held.names), result.absolute_sigma))
    notes = [*criteria_notes(fitted, n, k, result.absolute_sigma), *notes]
    dof = fitted["dof"]
    covariance, std = held.covariance, held.std
    if covariance is not None and not result.absolute_sigma:
        # The held fit scales by chi^2 / (n - k + len(bound)); the reduced chi^2 reported counts the bound ones too.
        if dof > 0:
            covariance = covariance * (n - len(held.names)) / dof
            std = {name: float(math.sqrt(covariance[i, i])) for i, name in enumerate(held.names)}
        else:
            covariance = std = None
    intervals = None if held.intervals is None else {**held.intervals, **one_sided}
    identifiability = (Identifiability.AT_BOUND if held.identifiability is Identifiability.IDENTIFIABLE
                       else held.identifiability)
    return dataclasses.replace(
        held, values={**held.values, **bound}, std=std, covariance=covariance, intervals=intervals, **fitted,
        identifiability=identifiability, notes=tuple(note for note in held.notes if note not in stale) + (*notes,),
        fixed=dict(result.fixed), start=result.start, start_names=result.start_names, bound=dict(bound))
