"""Profile-likelihood intervals, as lmfit's ``conf_interval`` finds them: scipy's root finder on a 1-D profile.

The profile of a parameter is chi^2 minimised over all the others with that one held,
P(x) = min chi^2 - chi^2_min, a function of its unconstrained coordinate x. An interval at a
confidence level ends where P first crosses the level's threshold (``granjax.fit._statistics``)
on each side of the optimum.

- The inner minimum is the fit's own minimizer (``granjax.fit._optimize.minimize``, the
  coordinate held). At each point of the march it starts from the previous point's minimum
  and from the optimum, each moved to the held value along the profile's tangent and alone,
  and, since the N0 clamp can make chi^2 multimodal along the others, from the deepest points
  of the global scan (``granjax.fit._scan``, on the fit's subset of `SCAN_POINTS` points) with
  the coordinate held; it is probed past the creases beside it (`CREASE_STEPS`), and taken on
  by Nelder-Mead where it stalls (``granjax.fit._optimize.past_the_stall``). Beyond
  `SEARCHED_POINTS` points the inner problem is one smooth valley, and the previous point's
  minimum alone starts it. Inside a bracket it starts from the previous
  evaluation's minimum and from every distinct minimum found at the bracket's two ends: a valley
  that is the lowest somewhere inside is one of these (beyond `SEARCHED_POINTS` points, from the
  inside end's: a try far out can leave the previous evaluation's minimum on a plateau, a -> 0).
- The march: from the optimum, outwards on each side by `FINE_STEP` standard errors out to
  `FINE_RANGE` of them, then in steps growing by `GROWTH`, until P is above every threshold
  (and a margin, to see a region that is not connected) or the coordinate has gone `REACH`
  beyond the optimum (the parameter is at its bound: eps within 1e-17 of 0 or 1, a beyond a
  factor e^40). The first march point above a threshold brackets that level's crossing; a
  level whose threshold the profile never reaches has no end on that side (None), or, where that
  side's end is one the physics allows (eps = 1, `ModelParameter.closed`), ends there. Where the
  profile falls below a threshold again further out, the region is not connected, and a note
  says so.
- Each bracket is closed by ``scipy.optimize.toms748`` on the host, to `X_TOLERANCE` in x, on
  the signed root sign(P) |P|^(1/2) - threshold^(1/2): where the profile is quadratic it is
  linear in x, and the root finder's interpolation lands on the end in a step or two. Inside
  a bracket the inner minimum is followed from its ends' minima, and can leave one valley for
  another: toms748 then closes on that jump. So, up to `SEARCHED_POINTS` points, the inner
  minimum is searched afresh at each root; where P there is below the threshold, the march
  goes on from it, searched at each step, and toms748 closes the bracket it then finds.

A P that is not finite is never read as a bound: that end is None and a note says why. A P
below zero means a lower chi^2 than the fit's: `profile_intervals` returns that point, and
the fit goes on from it. An end left open towards a bound the physics does not have, where P
out there is as low as at the optimum, means that the optimum is that edge
(`runs_to_the_edge`): the fit then has no optimum to trust.

Beyond `SCAN_POINTS` points, with a dense Jacobian (at most `SEPARABLE_POLISH` coordinates),
chi^2 is one smooth valley and its profile nearly quadratic: there each end is first solved
for directly (`_joint_end`), as Venzon & Moolgavkar (1988, Appl. Statist. 37, 87) do. The end
is the point z where the other coordinates' gradient of chi^2 vanishes (the inner minimum) and
chi^2 - chi^2_min equals the threshold: k equations in k unknowns, solved by
``scipy.optimize.root`` (MINPACK's Levenberg-Marquardt) from the quadratic prediction, with
the Gauss-Newton Jacobian of that system. Each step costs one kernel call, where the march and
toms748 cost an inner minimisation of several. An end is taken only where the system's
residual vanishes (the gradient and the excess below `JOINT_RESIDUAL`) on the side searched and
near the prediction, and, up to `SEARCHED_POINTS` points, where the inner search finds no lower
minimum; otherwise that search marches as above.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import root, toms748

from .._domain import format_value
from ._errors import FitError
from ._optimize import SEARCHED_POINTS, SEPARABLE_POLISH, TOLERANCE, minimize, past_the_stall
from ._result import Status, physical_bound
from ._scan import RELABEL_PASSES, SCAN_POINTS, relabelled, scan
from ._statistics import LEVELS, delta_chi2_threshold

__all__ = ["RESOLUTION", "profile", "profile_intervals", "runs_to_the_edge", "tangent_rises", "unresolved"]

FINE_STEP = 0.35
FINE_RANGE = 6.0
"""The march steps by `FINE_STEP` standard errors out to `FINE_RANGE` of them, then grows by `GROWTH`."""
LARGE_STEP = 1.0
"""The march's step beyond `SCAN_POINTS` points, where the profile is smooth and near quadratic."""
GROWTH = 1.5
REACH = 40.0
"""How far, in the unconstrained coordinate, the march goes before the parameter counts as at its bound."""
X_TOLERANCE = 1e-10
"""toms748's tolerance on each end, in x (relative to 1 + |x|)."""
JOINT_RESIDUAL = 1e-6
"""`_joint_end` accepts an end where the others' gradient of chi^2 (per standard error) and chi^2's excess over
the threshold, both in units of s^2, are below this: the end is then within about this many standard errors of
the exact one."""
INNER_CANDIDATES = 256
INNER_SEEDS = 4
"""The inner minimum starts, besides the warm start and the optimum, from this many of the deepest points of a
scan of `INNER_CANDIDATES` points with the coordinate held."""

CREASE_STEPS = (0.01, 0.03, 0.1, 0.3, 1.0)
"""An inner minimum is probed this many conditional standard errors (1/|dr/dz_o|) to either side along each other
coordinate o: a concave crease of chi^2, where a point crosses its onset N0, can hold a shallow local minimum a
fraction of a standard error beside the inner one, and a local method stays in it."""
CREASE_PASSES = 4
"""At most this many polishes past a crease per inner minimum: each lowers chi^2, and a bound ends it."""


def _past_a_crease(problem, z, r, J, held):
    """The lowest of the probes (`CREASE_STEPS`) beside the inner minimum z (coordinate ``held`` kept) where it is
    lower than z by more than the ends' precision and chi^2's rounding, or None."""
    if len(problem.points) > SEARCHED_POINTS or problem.k > SEPARABLE_POLISH or not np.isfinite(r @ r):
        return None
    norms = np.sqrt(np.einsum("nk,nk->k", J, J))
    steps = np.concatenate([CREASE_STEPS, np.negative(CREASE_STEPS)])
    probes = np.array([z + step / norms[o] * np.eye(problem.k)[o] for o in range(problem.k)
                       if o != held and norms[o] > 0 for step in steps])
    if not len(probes):
        return None
    residuals, _ = problem.evaluate(probes)
    chi2 = np.sum(residuals * residuals, axis=1)
    lowest = int(np.argmin(np.where(np.isfinite(chi2), chi2, np.inf)))
    # A shallower one moves no end by more than the ends' own precision (`JOINT_RESIDUAL`, in units of s^2).
    unit = 1.0 if problem.absolute_sigma else r @ r / max(len(problem.points) - problem.k, 1)
    return probes[lowest] if chi2[lowest] < r @ r - max(problem.chi2_rounding(r), JOINT_RESIDUAL * unit) else None


class _Lower(Exception):
    """The profile reached a chi^2 below the fit's, at ``z``."""

    def __init__(self, z):
        super().__init__()
        self.z = z


def _inner(problem, best, index, x, warm, valleys=None, tangents=None):
    """Per row: chi^2 minimised over every coordinate but ``index[row]``, held at ``x[row]``: (Z, chi2, the
    distinct minima reached). From ``warm[row]`` and ``valleys[row]`` (minima found nearby) where these are
    given; else from ``warm[row]``, the optimum and the deepest points of a scan with the coordinate held.

    ``tangents[j]`` (default: the unit vector e_j) is the profile's direction at the optimum in z, dz/dz_j
    (`tangent_rises`): the warm start and the optimum move along it to the held value, where the inner
    minimum lies to first order."""
    search = valleys is None
    tangents = np.eye(problem.k) if tangents is None else tangents
    starts, rows = [], []
    for row, (j, value) in enumerate(zip(index, x)):
        # Far from the optimum its tangent can point into another valley: the warm start also moves alone.
        # On a closed end (eps = 1, z = inf) no tangent leads there: the starts keep their other coordinates.
        moved = [z + (value - z[j]) * along if np.isfinite(value) else z for z in [warm[row]] + ([best] if search
                 else []) for along in [tangents[j]] + [np.eye(problem.k)[j]] * search]
        candidates = moved + ([] if search else list(valleys[row]))
        if search and len(problem.points) <= SEARCHED_POINTS:
            found = list(scan(problem.spread(SCAN_POINTS), best, INNER_SEEDS + 1, hold=(j, value),
                              candidates=INNER_CANDIDATES)[1:])
            if found and len(problem.points) > SCAN_POINTS:
                # Found on the subset: polished on every point only where already lower there than the warm starts.
                r, _ = problem.evaluate(np.array(moved + found))
                chi2 = np.sum(r * r, axis=1)
                chi2 = np.where(np.isfinite(chi2), chi2, np.inf)
                found = [z for z, at in zip(found, chi2[len(moved):]) if at < np.min(chi2[:len(moved)])]
            candidates += found
        for z in candidates:
            z = np.array(z, np.float64)
            z[j] = value
            starts.append(z)
            rows.append(row)
    starts, rows = np.array(starts), np.array(rows)
    held = np.full(starts.shape, np.nan)
    held[np.arange(len(starts)), np.asarray(index)[rows]] = np.asarray(x)[rows]
    ends = minimize(problem, starts, held=held)
    chi2 = np.array([end.chi2 if np.isfinite(end.chi2) else np.inf for end in ends])
    pick = [np.flatnonzero(rows == row)[np.argmin(chi2[rows == row])] for row in range(len(index))]
    for row, position in enumerate(pick):
        # Past a crease beside the minimum, if one holds it: polished again from the probe that is lower.
        kept = held[position][None]
        for _ in range(CREASE_PASSES):
            beside = _past_a_crease(problem, ends[position].z, ends[position].r, ends[position].J, index[row])
            if beside is None:
                break
            ends.append(minimize(problem, beside[None], held=kept)[0])
            rows = np.append(rows, row)
            if not ends[-1].chi2 < ends[position].chi2:
                break
            position = pick[row] = len(ends) - 1
        # With the shared values held the labels are independent: a label's copies left in a valley of its own
        # that is not its deepest (beside a crease, where no probe above reaches) move to it (`relabelled`).
        for _ in range(RELABEL_PASSES if problem.per else 0):
            moved = relabelled(problem, ends[position].z) if np.isfinite(ends[position].chi2) else None
            if moved is None:
                break
            moved[index[row]] = x[row]
            ends.append(minimize(problem, moved[None], held=kept)[0])
            rows = np.append(rows, row)
            if not ends[-1].chi2 < ends[position].chi2:
                break
            position = pick[row] = len(ends) - 1
        if ends[position].status is Status.STALLED:
            ends.append(past_the_stall(problem, ends[position], TOLERANCE, kept[0]))
            rows = np.append(rows, row)
            if ends[-1].chi2 < ends[position].chi2:
                pick[row] = len(ends) - 1
    chi2 = np.array([end.chi2 if np.isfinite(end.chi2) else np.inf for end in ends])
    Z, lowest = np.array([ends[position].z for position in pick]), chi2[pick]
    minima = [[] for _ in index]
    for end, row in zip(ends, rows):
        if np.isfinite(end.chi2) and not any(np.allclose(end.z, z, rtol=1e-6, atol=1e-6) for z in minima[row]):
            minima[row].append(end.z)
    return Z, lowest, minima


def profile(result, name, values):
    """The profile of one parameter: chi^2 minimised over the others, at each of ``values``.

    **Arguments:** a `FitResult`, the parameter's name (one of ``result.names``), and values of it (natural units:
    a number or a 1-D array, inside the parameter's range, a closed end such as eps = 1 included).

    **Returns:** chi^2 at each value, an array (a float for a number; subtract ``result.chi2`` for Delta chi^2).

    **Raises:** `FitError` for a name that is not a free parameter of the fit, or a value outside its range.
    """
    problem = result.search.problem
    if name not in problem.names:
        held = " (held: it is fixed or on its bound in this fit)" * (name in {**problem.fixed, **result.bound})
        raise FitError(f"profile: {name!r} is not a free parameter of the fit{held}; the free parameters are "
                       f"{', '.join(problem.names)}")
    index = problem.names.index(name)
    values = np.asarray(values, np.float64)
    parameter, transform = problem.model.parameter(problem.bases[index]), problem.transforms[index]
    low, high = transform.low, transform.high
    inside = (values >= low if parameter.closed[0] else values > low) & (values <= high if parameter.closed[1]
                                                                        else values < high)
    if values.ndim > 1 or not np.all(inside):
        raise FitError(f"profile: the values of {name} must be a number or a 1-D array inside its range "
                       f"{'[' if parameter.closed[0] else '('}{low:g}, {high:g}{']' if parameter.closed[1] else ')'}"
                       + (f"; got shape {values.shape}" if values.ndim > 1 else
                          f"; got {format_value(values.ravel()[~inside.ravel()][0])}"))
    best = problem.unconstrained([result.values[n] for n in problem.names])
    x = transform.to_unconstrained(np.atleast_1d(values))
    _, chi2, _ = _inner(problem, best, np.full(len(x), index), x, np.repeat(best[None], len(x), 0))
    return float(chi2[0]) if values.ndim == 0 else chi2


TANGENT = 2.0
"""How far out along its profile's tangent, in standard errors, `tangent_rises` takes chi^2."""


def tangent_rises(result, names):
    """chi^2's rise `TANGENT` standard errors out along each parameter's profile tangent, as a fraction of the
    quadratic's: a check of a standard error where no profile is computed.

    Where chi^2 is quadratic, its minimum over the others with theta_j held at theta_j + d lies
    at theta + d C e_j / C_jj (C the covariance), and chi^2 rises there by s^2 d^2 / C_jj (s^2 = 1
    with mu_err, the reduced chi^2 without): t^2 s^2 at d = t sqrt(C_jj). A rise of 1 on both
    sides is the quadratic's; far from 1, the curvature misstates what the data allow (a point
    near its onset N0, where chi^2 has a kink, most often). The rise is an upper bound of the
    profile's there, which minimises over the others.

    **Returns:** a (2, len(names)) array: the rises on the high side, then on the low side; inf where the
    step leaves a parameter's range or chi^2 is not finite there.
    """
    problem = result.search.problem
    index = [result.names.index(name) for name in names]
    theta = np.array([result.values[name] for name in result.names])
    tangents = result.covariance[:, index] / np.sqrt(np.diag(result.covariance)[index])
    rows = theta + TANGENT * np.concatenate([tangents.T, -tangents.T])
    scale = 1.0 if result.absolute_sigma else result.reduced_chi2
    with np.errstate(all="ignore"):
        r, _ = problem.evaluate(problem.unconstrained(rows), dense=False)
        rise = ((r * r).sum(axis=1) - result.chi2) / (scale * TANGENT ** 2)
    return np.where(np.isfinite(rise), rise, np.inf).reshape(2, len(names))


def _joint_end(problem, best, chi2_min, threshold, j, side, std_z, tangent, unit):
    """The end of coordinate j's profile on ``side`` at ``threshold``, by the joint system of the module
    docstring, in u = (z - best) / std_z: F(u) = (J_o^T r for o != j, chi^2 - chi^2_min - threshold) / s^2,
    whose Gauss-Newton Jacobian is (J_o^T J, 2 J^T r) / s^2, J in u and s^2 = ``unit`` (1 with mu_err, the
    reduced chi^2 with unit weights), so that F is in standard errors whatever the errors' scale. It starts
    from the quadratic prediction u = side (threshold / s^2)^(1/2) (std_z_j / std_z) tangent.

    **Returns:** the end's z_j, or None where the solve leaves the side or the prediction's neighbourhood
    (a factor 4), or does not reach a root.
    """
    others = np.arange(problem.k) != j

    def system(u):
        r, J = problem.evaluate((best + u * std_z)[None])
        r, J = r[0], J[0] * std_z
        gradient = J.T @ r
        return (np.append(gradient[others], r @ r - chi2_min - threshold) / unit,
                np.vstack([(J.T @ J)[others], 2 * gradient]) / unit)

    predicted = side * np.sqrt(threshold / unit) * std_z[j] * tangent / std_z
    with np.errstate(all="ignore"):
        # MINPACK's step test at 1e-6 of u, not 1.5e-8: the step after the one that brings F below 1e-6 lands
        # near 1e-10 (the system converges quadratically), and the solve stops there, a kernel call sooner.
        found = root(system, predicted, jac=True, method="lm", options={"xtol": 1e-6})
    ratio = found.x[j] / predicted[j]
    if not (np.all(np.isfinite(found.fun)) and np.all(np.abs(found.fun) <= JOINT_RESIDUAL) and 0.25 < ratio < 4):
        return None
    # An end whose inner minimum is not the lowest (another valley, a crease beside it) is the march's to find.
    end = best + found.x * std_z
    if len(problem.points) <= SEARCHED_POINTS:
        r, _ = problem.evaluate(end[None])
        _, lowest, _ = _inner(problem, best, [j], [end[j]], end[None])
        if lowest[0] < r[0] @ r[0] - JOINT_RESIDUAL * unit:
            return None
    return end[j]


def profile_intervals(result, levels=LEVELS, names=None):
    """Profile-likelihood intervals of the free parameters ``names`` (default: all) at each level (module docstring).

    **Returns:** (intervals, notes, lower): ``intervals[name][level]`` = (low, high) in natural units, an
    end None where the profile does not cross before the bound; notes on ends that could not be found and
    on regions that are not connected; and ``lower``, None or the point (z) where the profile found a lower
    chi^2 than the fit's.
    """
    problem = result.search.problem
    profiled = problem.names if names is None else names
    names, k = problem.names, problem.k
    best = problem.unconstrained([result.values[n] for n in names])
    chi2_min = result.chi2
    thresholds = np.array([delta_chi2_threshold(level, result.n_points, chi2_min, result.absolute_sigma, k)
                           for level in levels.values()])
    # A chi^2 below the fit's by less than its rounding is the same minimum, not a lower one.
    lower_limit = -max(1e-6 * thresholds.min(), problem.chi2_rounding(result.residuals))
    # Where the standard errors are undefined (unit weights with chi^2 = 0), unit steps.
    std_z, tangents = np.ones(k), np.eye(k)
    if result.covariance is not None:
        with np.errstate(divide="ignore", invalid="ignore"):
            # At eps = 1 to the last digit d theta/dz is 0: that coordinate's standard error in z is infinite,
            # and its tangent the unit vector.
            derivative = problem.derivative(best)
            covariance_z = result.covariance / np.outer(derivative, derivative)
            std_z = np.sqrt(np.diag(covariance_z))
            along = (covariance_z / np.diag(covariance_z)[None, :]).T
        finite = np.all(np.isfinite(along), axis=1)
        tangents[finite] = along[finite]
    searches = [(names.index(name), side) for name in profiled for side in (-1.0, 1.0)]
    index = np.array([j for j, _ in searches], dtype=int)
    side = np.array([s for _, s in searches])
    # The march's unit per search: the move in z of one standard error in theta on that side, where it is smaller
    # than the standard error in z. Near a bound (eps within 1e-11 of 1) the transform bends within a standard
    # error, and a step of the latter would leap to the far end of the range.
    unit_z = std_z[index].copy()
    if result.covariance is not None:
        theta, std = problem.natural(best), np.sqrt(np.diag(result.covariance))
        for s, (j, sign) in enumerate(searches):
            transform, moved = problem.transforms[j], theta[j] + sign * std[j]
            if transform.low < moved < transform.high:
                unit_z[s] = min(unit_z[s], abs(float(transform.to_unconstrained(moved)) - best[j]))

    # Beyond `SCAN_POINTS` points the joint system first, and larger steps; beyond `SEARCHED_POINTS` the inner
    # problem is one smooth valley: the warm start alone.
    smooth_valley = len(problem.points) > SCAN_POINTS
    searched = len(problem.points) <= SEARCHED_POINTS

    def P(s, t, warm, valleys):
        # In a smooth valley the bracket's inside minimum is the one other start: a try far out can leave the warm
        # start on a plateau (a -> 0, where mu no longer depends on a) that the next try cannot leave.
        # valleys None: the inner minimum searched (`_inner`).
        known = None if valleys is None else [valleys[:1] if smooth_valley and not searched else valleys]
        Z, chi2, _ = _inner(problem, best, [index[s]], [best[index[s]] + side[s] * t], warm[None], known, tangents)
        if chi2[0] - chi2_min < lower_limit:
            raise _Lower(Z[0])
        return chi2[0] - chi2_min, Z[0]

    def name_at(s, t):
        j = index[s]
        return f"{names[j]} = {problem.transforms[j].to_natural(best[j] + side[s] * t):.6g}"

    ends = {}  # (search, level) -> the end, in z
    if smooth_valley and k <= SEPARABLE_POLISH and result.covariance is not None and np.all(np.isfinite(std_z)):
        unit = 1.0 if result.absolute_sigma else result.reduced_chi2
        for s, level in np.ndindex(len(searches), len(thresholds)):
            end = _joint_end(problem, best, chi2_min, thresholds[level], index[s], side[s], std_z, tangents[index[s]],
                             unit)
            if end is not None:
                ends[(s, level)] = end
    step = LARGE_STEP if smooth_valley else FINE_STEP

    def further(t, unit):
        # The march's next point out, ``unit`` the move in z of one standard error.
        return np.where(t < FINE_RANGE * unit, t + step * unit, np.maximum(t * GROWTH, FINE_RANGE * unit))

    brackets = {}  # (search, level) -> (t inside, t outside, warm start, the minima at both ends)
    marched = {(s, 0.0): 0.0 for s in range(len(searches))}  # (search, t) -> P: toms748 asks for its bracket's ends
    notes, disconnected = [], set()
    try:
        # 1. March outwards, every search together.
        previous = np.zeros(len(searches))
        warm = np.repeat(best[None], len(searches), 0)
        valleys = [[best] for _ in searches]
        offset = np.zeros(len(searches))
        # A search whose every end the joint system found does not march.
        active = np.array([any((s, level) not in ends for level in range(len(thresholds)))
                           for s in range(len(searches))])
        while active.any():
            live = np.flatnonzero(active)
            scale = unit_z[live]
            offset[live] = further(offset[live], scale)
            Z, chi2, minima = _inner(problem, best, index[live], best[index[live]] + side[live] * offset[live],
                                     warm[live], None if searched else [[] for _ in live], tangents)
            delta = chi2 - chi2_min
            for position, s in enumerate(live):
                if delta[position] < lower_limit:
                    raise _Lower(Z[position])
                if not np.isfinite(delta[position]):
                    notes.append(f"the profile is not finite at {name_at(s, offset[s])}: "
                                 "the interval ends beyond it are not known")
                    active[s] = False
                    continue
                for level, threshold in enumerate(thresholds):
                    if (s, level) not in brackets:
                        if delta[position] >= threshold:
                            brackets[(s, level)] = (previous[s], offset[s], warm[s].copy(),
                                                    valleys[s] + minima[position])
                    elif delta[position] < threshold and (s, level) not in disconnected:
                        disconnected.add((s, level))
                        notes.append(f"the {list(levels)[level]} region is not connected: beyond its end the "
                                     f"profile falls below the threshold again at {name_at(s, offset[s])}")
                previous[s], warm[s], valleys[s] = offset[s], Z[position], minima[position]
                marched[(s, offset[s])] = delta[position]
                crossed = all((s, level) in brackets for level in range(len(thresholds)))
                if (crossed and (delta[position] >= 1.25 * thresholds.max() or offset[s] > FINE_RANGE * unit_z[s])
                        or offset[s] >= REACH):
                    active[s] = False

        # 2. Close every bracket with toms748.
        for (s, level), (inside, outside, start, known) in sorted(brackets.items(), key=lambda item: item[0]):
            if (s, level) in ends:
                continue
            warm_start, known = [start], list(known)

            def excess(t, s=s, level=level, known=known):
                if (s, t) in marched:
                    value = marched[(s, t)]
                else:
                    value, warm_start[0] = P(s, t, warm_start[0], known)
                # The signed root of P is linear in x where the profile is quadratic: toms748's interpolation
                # then lands on the end in a step or two.
                return np.sign(value) * np.sqrt(abs(value)) - np.sqrt(thresholds[level])

            scale = 1 + abs(best[index[s]])
            while True:
                t = toms748(excess, inside, outside, xtol=X_TOLERANCE * scale, rtol=4 * np.finfo(float).eps) \
                    if inside < outside else outside
                if not searched:
                    break
                # The inner minimum followed from the bracket's ends can leave one valley for another inside it, and
                # toms748 then closes on the jump: searched afresh at the root, P decides. Below the threshold there,
                # the march goes on from it, searched at each step, and toms748 closes the bracket it then finds.
                value, z = P(s, t, warm_start[0], None)
                if value >= thresholds[level] - max(1e-6 * thresholds[level], problem.chi2_rounding(result.residuals)):
                    break
                while value < thresholds[level] and t < REACH:
                    marched[(s, t)], inside, warm_start[0] = value, t, z
                    known.append(z)
                    t = float(further(t, unit_z[s]))
                    value, z = P(s, t, z, None)
                if value < thresholds[level]:
                    t, offset[s] = None, max(offset[s], t)  # past REACH: a physical bound closes it (below)
                    break
                marched[(s, t)], outside = value, t
                known.append(z)
            if t is not None:
                ends[(s, level)] = best[index[s]] + side[s] * t
        # A profile below a threshold out to a bound the physics allows (eps = 1) ends there: the interval is
        # closed by the bound, as it is for an optimum on it (`granjax.fit._bound`).
        for s, (j, sign) in enumerate(searches):
            if offset[s] >= REACH and physical_bound(problem, j, int(sign > 0)):
                for level in range(len(thresholds)):
                    ends.setdefault((s, level), sign * np.inf)
    except _Lower as found:
        return None, notes, found.z
    intervals = {}
    for name in profiled:
        j = names.index(name)
        intervals[name] = {}
        for level_index, level in enumerate(levels):
            pair = []
            for s, (jj, _) in enumerate(searches):
                if jj == j:
                    x = ends.get((s, level_index))
                    pair.append(None if x is None else float(problem.transforms[j].to_natural(x)))
            intervals[name][level] = tuple(pair)
    return intervals, notes, None


RESOLUTION = 1e-3
"""The profile is resolved where chi^2's rounding at the optimum is below this fraction of its smallest threshold."""


def runs_to_the_edge(result, intervals):
    """A line for each parameter whose ``intervals`` (`profile_intervals`) stay open (an end None) towards a bound
    the physics does not have (a -> 0 or a -> infinity), where the profile `REACH` beyond the optimum in z, out that
    way, is within `RESOLUTION` of the smallest threshold: chi^2 is as low at that edge as at the optimum, and the
    parameter has no optimum inside its range. A log-scaled parameter shows this: towards a -> 0, mu stops depending
    on a, the gradient in z = log a vanishes, and the polish converges wherever it comes to rest (a = 1e-7, say)."""
    problem = result.search.problem
    best = problem.unconstrained([result.values[name] for name in problem.names])
    level = RESOLUTION * min(delta_chi2_threshold(level, result.n_points, result.chi2, result.absolute_sigma, problem.k)
                             for level in LEVELS.values())
    lines = []
    for name, levels in (intervals or {}).items():
        j = problem.names.index(name)
        transform = problem.transforms[j]
        for end, sign in ((0, -1.0), (1, 1.0)):
            if all(ends[end] is not None for ends in levels.values()) or physical_bound(problem, j, end):
                continue
            far = best[j] + sign * REACH
            _, chi2, _ = _inner(problem, best, [j], [far], best[None])
            if chi2[0] - result.chi2 <= level:
                lines.append(f"{name} = {result.values[name]:.6g}: chi^2 is as low (within {level:.2g}) at {name} = "
                             f"{float(transform.to_natural(far)):.3g}, out towards the edge of its range "
                             f"({transform.low:g}, {transform.high:g}), a bound the physics does not have: the data "
                             f"push {name} to that edge, where the model has no optimum")
    return lines


def unresolved(result):
    """Why the profile cannot resolve intervals at this optimum, or None where it can: chi^2's rounding there
    (`Problem.chi2_rounding`) must lie below `RESOLUTION` of the profile's smallest threshold. Not so for data
    fitted to rounding with unit weights, nor where mu_err is so much smaller than the misfit that chi^2's
    rounding passes 1."""
    problem = result.search.problem
    if not result.absolute_sigma and result.chi2 <= problem.chi2_floor:
        return ("with unit weights and chi^2 at its floor, the profile cannot resolve intervals; the standard errors "
                "stand")
    rounding = problem.chi2_rounding(result.residuals)
    smallest = min(delta_chi2_threshold(level, result.n_points, result.chi2, result.absolute_sigma, problem.k)
                   for level in LEVELS.values())
    if rounding < RESOLUTION * smallest:
        return None
    return (f"chi^2 = {result.chi2:.4g} carries a rounding of about {rounding:.2g}, not far enough below the "
            f"profile's threshold {smallest:.3g} for the profile to resolve intervals (mu_err is very much smaller "
            "than the misfit); the standard errors stand")
