"""Profile-likelihood intervals, as lmfit's conf_interval sets them, found so that every end is right.

The profile of a parameter is chi^2 minimised over all the others with that one held,
P(x) = min chi^2 - chi^2_min as a function of its unconstrained coordinate x. An interval
at a confidence level ends where P first crosses the level's threshold on each side of
the optimum: Delta chi^2 = the chi^2_1 quantile with absolute sigma, and lmfit's F-test,
Delta chi^2 = chi^2_min F_(1, n-k)(level) / (n - k), with unit weights.

How the ends are found:
1. March. From the optimum, step outwards on each side by `FINE_STEP` standard errors out
   to `FINE_RANGE` of them, then in steps growing by `GROWTH`, evaluating P and its slope
   at each, until P is above every threshold (and a margin) or the coordinate has gone
   `REACH` beyond the optimum (the parameter is then at its bound: eps within 1e-17 of 0 or
   1, a beyond a factor e^40). The first march point at or above a threshold brackets that
   level's crossing; where the slope turns from rising to falling between two points, the
   maximum between them is found and checked too, so that an excursion above a threshold
   narrower than a step is not missed. A level whose threshold the profile never reaches
   has no end on that side: None, "bound". The end is the first crossing: where the profile
   falls below a threshold again further out, the region is not connected, and a note
   says so.
2. Bracket and refine. A safeguarded Newton iteration (the profile's slope is exact, by
   the envelope theorem: 2 r^T dr/dx at the inner minimum) with regula falsi and bisection
   as fall-backs shrinks each bracket until the end is known to `X_TOLERANCE` in x.
3. The inner minimum. For two parameters the free one is scanned coarsely over its whole
   range and finely around the coarse scan's best points, so that P is the global minimum
   over it even where the N0 clamp makes chi^2 multimodal; then a bracketed minimisation
   that is robust to chi^2's kinks refines it. With more parameters the inner problem is
   solved by Levenberg-Marquardt from the optimum and from the previous march point.
With more than `MANY_POINTS` points and a covariance, the profile is first checked for being
nearly quadratic, P(x) ~ (x - x_best)^2 / sigma_x^2: at each end the covariance predicts (the
other coordinates on its valley, then one Gauss-Newton step to their minimum), P
and its slope must agree with a quadratic about the optimum, P'(x) (x - x_best) = 2 P, and with
one curvature at both levels of a side, each within `QUADRATIC`. Where they do, a cubic through
the optimum with P's value and slope there gives each end, and it is kept where P there is
within `END_TOLERANCE` of its threshold, with the others at their minimum to that tolerance:
16 to 24 evaluations in all, where the march takes hundreds. Anything else (a check that fails,
a lower chi^2) runs the march.
A P that is not finite is never read as a bound: that end is None and a note says why.
A P below zero means a lower chi^2 than the fit's: `profile_intervals` returns that point,
and the fit restarts from it.
"""

from __future__ import annotations

import statistics

import numpy as np

from ._optimize import LARGEST_STEP, ROUNDING, Polished, normal_equations
from ._result import Status

__all__ = ["LEVELS", "delta_chi2_threshold", "minimum_on_a_kink", "minimum_on_kinks", "profile", "profile_intervals"]

LEVELS = {"68.27%": 0.6826894921370859, "95%": 0.95}
"""Confidence levels of the profile-likelihood intervals (one standard deviation, and 95 %)."""
FINE_STEP = 0.35
FINE_RANGE = 6.0
"""The march steps by `FINE_STEP` standard errors out to `FINE_RANGE` of them, then grows by `GROWTH`."""
LARGE_STEP = 0.5
MANY_POINTS = 4096
"""Beyond this many points the march steps by `LARGE_STEP` and the inner problem is not scanned."""
GROWTH = 1.5
REACH = 40.0
"""How far, in the unconstrained coordinate, the march goes before the parameter counts as at its bound."""
X_TOLERANCE = 1e-11
"""Each end is refined until its bracket is this narrow in x (relative to 1 + |x|)."""
F_TOLERANCE = 1e-10
"""... or until P is this close to its threshold, relative to the threshold."""
INNER_SCAN = 12
"""Points of the free parameter's scan in an inner minimisation (two parameters), besides the kinks ..."""
KINKS = 16
"""... of which it takes the nearest to the warm start."""
REFINED = 3
"""The inner minimisation refines this many of its lowest candidates, `TRY_STEPS` steps each,
and the best of them to the end."""
TRY_STEPS = 6
QUADRATIC = 0.1
"""The check that a profile of many points is nearly quadratic: P and its slope at the quadratic's ends
within this fraction of the quadratic's own (module docstring) ..."""
END_TOLERANCE = 1e-4
"""... and an end found from there kept where P is within this fraction of its threshold (the end is then
within 1e-4 standard errors of the crossing: P rises by 2 P dt / t), ..."""
QUADRATIC_ROUNDS = 2
"""... within this many evaluations of the ends after the check."""


def delta_chi2_threshold(level: float, n_points: int, chi2_min: float, absolute_sigma: bool,
                         n_parameters: int = 2) -> float:
    """The rise of chi^2 that bounds a profile-likelihood interval at ``level``, as lmfit sets it.

    With absolute sigma, the chi^2_1 quantile (the square of the normal quantile at
    (1 + level)/2). With unit weights, chi2_min F_(1, dof)(level) / dof, dof = n_points -
    n_parameters, with the F quantile from `jax.scipy.special.betainc`.
    """
    if absolute_sigma:
        return statistics.NormalDist().inv_cdf((1 + level) / 2) ** 2
    dof = n_points - n_parameters
    return chi2_min * _f_one_quantile(level, dof) / dof


def _f_one_quantile(level, dof):
    """Quantile of F(1, dof): F/(F + dof) is Beta(1/2, dof/2), so invert I_x(1/2, dof/2) = level."""
    import jax.numpy as jnp
    from jax.scipy.special import betainc

    # Bisection on the monotone I_x(1/2, dof/2), vectorised: each pass brackets the root 4096
    # times finer, so that 6 passes reach the float64 resolution of x.
    low, high = 0.0, 1.0
    for _ in range(6):
        x = np.linspace(low, high, 4097)
        below = np.asarray(betainc(0.5, dof / 2, jnp.asarray(x))) < level
        k = int(np.count_nonzero(below))
        low, high = x[max(k - 1, 0)], x[min(k, len(x) - 1)]
    x = 0.5 * (low + high)
    return dof * x / (1 - x)


def profile(result, name, values):
    """The profile of one parameter: chi^2 minimised over the others, at each of ``values``.

    **Arguments:** a `FitResult`, the parameter's name, and values of it (natural units).

    **Returns:** chi^2 at each value, an array (subtract ``result.chi2`` for Delta chi^2).
    """
    problem = result.search.problem
    index = problem.names.index(name)
    best = problem.unconstrained([result.values[n] for n in problem.names])
    x = problem.transforms[index].to_unconstrained(np.asarray(values, np.float64))
    _, chi2, _ = _inner_minimum(problem, best, np.full(len(x), index), x, np.repeat(best[None], len(x), 0))
    return chi2


def _inner_minimum(problem, best, index, x, warm):
    """Per row: chi^2 minimised over every coordinate but ``index``, held at ``x``; (Z, chi2, slope in x).

    With two parameters, chi^2 along the free one is smooth but for kinks where a data point
    crosses its onset N0, and a minimum can sit on a kink or inside a piece between two.
    The candidates are a scan of the whole range (`INNER_SCAN` points), the kinks (the
    model's ``onset``; the `KINKS` nearest the warm start), the warm start and the optimum's
    value. Between each two neighbouring candidates chi^2 is smooth; `_brackets` ranks the
    brackets that hold a minimum, and the best few are refined by `minimize_along_one`
    (robust on a kink), the lowest result being the minimum. With more parameters,
    Levenberg-Marquardt from the better of the warm start and the optimum.
    """
    m, k = len(x), problem.k
    rows = np.arange(m)
    starts = np.stack([warm, np.repeat(best[None], m, 0)], axis=1)
    starts[rows, :, index] = x[:, None]
    many = len(problem.points) > MANY_POINTS
    if k != 2 or many:
        r, _ = problem.evaluate(starts.reshape(-1, k))
        chi2 = np.sum(r * r, axis=1).reshape(m, -1)
        chosen = starts[rows, np.argmin(np.where(np.isfinite(chi2), chi2, np.inf), axis=1)]
        if k != 2:
            Z, chi2, r, J = minimize_with_one_fixed(problem, chosen, index)
        else:
            # So many points make the inner problem one smooth valley: no scan, no kinks.
            free = 1 - index
            y = chosen[rows, free]
            width = 1e-3 * (1 + np.abs(y))
            Z, chi2, r, J = minimize_along_one(problem, chosen, free, y - width, y + width)
    else:
        free = 1 - index
        ranges = np.array([problem.scan_ranges()[j] for j in free])
        values = [starts[rows, :, free], np.linspace(ranges[:, 0] - 2, ranges[:, 1] + 2, INNER_SCAN, axis=1)]
        kinks = problem.kinks(starts[:, 1], free)
        if kinks is not None:
            near = starts[rows, 0, free][:, None]
            kinks = np.where(np.isfinite(kinks), kinks, near)
            kinks = kinks[rows[:, None], np.argsort(np.abs(kinks - near), axis=1)[:, :KINKS]]
            # A hair to each side of a kink, so that every candidate's slope is that of its own
            # smooth piece (at the kink itself the derivative is one-sided, from the clamped side).
            hair = 1e-9 * (1 + np.abs(kinks))
            values += [kinks - hair, kinks + hair]
        values = _distinct(np.concatenate(values, axis=1))  # (m, c), sorted
        candidates = np.repeat(starts[:, 1:2], values.shape[1], 1)
        candidates[rows[:, None], np.arange(values.shape[1]), free[:, None]] = values
        r, J = problem.evaluate(candidates.reshape(-1, k))
        chi2 = np.sum(r * r, axis=1).reshape(m, -1)
        slope = 2 * np.einsum("mn,mn->m", r, J[np.arange(len(r)), :, np.repeat(free, values.shape[1])])
        start, low, high = _brackets(values, np.where(np.isfinite(chi2), chi2, np.inf), slope.reshape(m, -1))
        tries = start.shape[1]
        chosen = np.repeat(starts[:, 1:2], tries, 1)
        chosen[rows[:, None], np.arange(tries), free[:, None]] = start
        # A few steps for every bracket, then the best of each row to the end.
        Z, chi2, _, _ = minimize_along_one(problem, chosen.reshape(-1, k), np.repeat(free, tries), low.ravel(),
                                           high.ravel(), iterations=TRY_STEPS)
        pick = np.argmin(chi2.reshape(m, tries), axis=1) + rows * tries
        Z, chi2, r, J = minimize_along_one(problem, Z[pick], free, low.ravel()[pick], high.ravel()[pick])
    slope = 2 * np.einsum("mn,mn->m", r, J[rows, :, index])
    return Z, chi2, slope


def _distinct(values):
    """Each row's distinct values, sorted, padded with its last to a common length."""
    rows = [np.unique(row) for row in values]
    size = max(len(row) for row in rows)
    return np.array([np.pad(row, (0, size - len(row)), mode="edge") for row in rows])


def _brackets(values, chi2, slope):
    """Per row, the `REFINED` brackets most likely to hold the lowest minimum: (starts, lows, highs).

    Between neighbouring candidates y_i < y_(i+1) chi^2 is smooth, and a minimum lies inside
    where the slope turns from falling to rising (slope_i < 0 < slope_(i+1)); a minimum sits
    on a candidate lower than both its neighbours (a kink's corner, or a scan point beside a
    minimum). Each bracket is ranked by the lowest value of the cubic Hermite interpolant
    through its ends' values and slopes, and starts from its lower end.
    """
    m, c = values.shape
    rows = np.arange(m)[:, None]
    left, right = np.arange(c - 1), np.arange(1, c)
    width = values[:, right] - values[:, left]
    t = np.linspace(0.0, 1.0, 17)[None, None, :]
    f0, f1 = chi2[:, left, None], chi2[:, right, None]
    d0, d1 = (slope[:, left] * width)[..., None], (slope[:, right] * width)[..., None]
    with np.errstate(invalid="ignore", over="ignore"):
        hermite = ((2 * t**3 - 3 * t**2 + 1) * f0 + (t**3 - 2 * t**2 + t) * d0 + (-2 * t**3 + 3 * t**2) * f1
                   + (t**3 - t**2) * d1).min(axis=2)
    turning = (slope[:, left] < 0) & (slope[:, right] > 0) & (width > 0)
    # A candidate lower than its neighbours: the bracket reaches from one to the other. (Padding
    # repeats a row's last value: those repeats are no candidates.)
    repeat = np.concatenate([np.zeros((m, 1), bool), values[:, 1:] == values[:, :-1]], axis=1)
    chi2 = np.where(repeat, np.inf, chi2)
    padded = np.pad(chi2, ((0, 0), (1, 1)), constant_values=np.inf)
    lowest = (chi2 <= padded[:, :-2]) & (chi2 <= padded[:, 2:]) & np.isfinite(chi2)
    score = np.concatenate([np.where(turning, np.minimum(hermite, np.minimum(f0[..., 0], f1[..., 0])), np.inf),
                            np.where(lowest, chi2, np.inf)], axis=1)
    score = np.where(np.isfinite(score), score, np.inf)
    order = np.argsort(score, axis=1)[:, :REFINED]
    # Rows with fewer brackets than `REFINED` repeat their best (the same answer, twice).
    order = np.where(np.isfinite(np.take_along_axis(score, order, 1)), order, order[:, :1])
    is_piece = order < c - 1
    piece, point = np.minimum(order, c - 2), np.clip(order - (c - 1), 0, c - 1)
    start = np.where(is_piece, np.where(f0[rows, piece, 0] <= f1[rows, piece, 0], values[rows, piece],
                                        values[rows, piece + 1]), values[rows, point])
    low = np.where(is_piece, values[rows, piece], values[rows, np.maximum(point - 1, 0)])
    high = np.where(is_piece, values[rows, piece + 1], values[rows, np.minimum(point + 1, c - 1)])
    return start, low, high


def profile_intervals(result, levels=LEVELS):
    """Profile-likelihood intervals of every free parameter at each level (module docstring).

    **Returns:** (intervals, notes, lower): ``intervals[name][level]`` = (low, high) in
    natural units, an end None where the profile does not cross before the bound; notes on
    ends that could not be found and on regions that are not connected; and ``lower``, None
    or the unconstrained point where the profile found a lower chi^2 than the fit's.
    """
    problem = result.search.problem
    names, k = problem.names, problem.k
    best = problem.unconstrained([result.values[n] for n in names])
    chi2_min = result.chi2
    thresholds = np.array([delta_chi2_threshold(level, result.n_points, chi2_min, result.absolute_sigma, k)
                           for level in levels.values()])
    # Where the standard errors are undefined (unit weights with chi^2 = 0), fall back to unit steps.
    std_z = np.ones(k)
    if result.covariance is not None:
        std_z = np.sqrt(np.diag(result.covariance)) / np.abs(problem.derivative(best))
    searches = [(j, side) for j in range(k) for side in (-1.0, 1.0)]
    index = np.array([j for j, _ in searches])
    side = np.array([s for _, s in searches])
    lower_limit = -1e-6 * thresholds.min()
    if len(problem.points) > MANY_POINTS and result.covariance is not None:
        derivative = problem.derivative(best)
        ends = _quadratic_ends(problem, best, result.covariance / np.outer(derivative, derivative), thresholds,
                               chi2_min, searches)
        if ends is not None:
            return _intervals(problem, levels, searches, ends), [], None
    # With many points the profile is smooth and near quadratic: coarser steps see all of it.
    step = FINE_STEP if len(problem.points) <= MANY_POINTS else LARGE_STEP

    def name_at(s, x):
        j = index[s]
        return f"{names[j]} = {problem.transforms[j].to_natural(x):.6g}"

    # 1. March outwards: P, and dP/dt along the march (t the distance from the optimum).
    brackets = {}  # (search, level) -> (x_in, P_in, x_out, P_out)
    previous = [(best[j], 0.0, 0.0) for j in index]
    warm = np.repeat(best[None], len(searches), 0)
    offset = np.zeros(len(searches))
    active = np.ones(len(searches), bool)
    notes, disconnected = [], set()
    while active.any():
        live = np.flatnonzero(active)
        fine = offset[live] < FINE_RANGE * std_z[index[live]]
        offset[live] = np.where(fine, offset[live] + step * std_z[index[live]],
                                np.maximum(offset[live] * GROWTH, FINE_RANGE * std_z[index[live]]))
        x = best[index[live]] + side[live] * offset[live]
        Z, chi2, slope = _inner_minimum(problem, best, index[live], x, warm[live])
        delta, rising = chi2 - chi2_min, side[live] * slope
        for position, s in enumerate(live):
            if delta[position] < lower_limit:
                return None, notes, Z[position]
            if not np.isfinite(delta[position]):
                notes.append(f"the profile is not finite at {name_at(s, x[position])}: "
                             "the interval ends beyond it are not known")
                active[s] = False
                continue
            x_before, delta_before, rising_before = previous[s]
            peak = None
            if rising_before > 0 > rising[position]:
                # A maximum between two march points might rise above a threshold unseen.
                peak = _peak(problem, best, index[s], side[s], x_before, x[position], warm[s], chi2_min)
            for level in range(len(thresholds)):
                if (s, level) in brackets:
                    if delta[position] < thresholds[level] and (s, level) not in disconnected:
                        disconnected.add((s, level))
                        notes.append(f"the {list(levels)[level]} region is not connected: beyond its end the "
                                     f"profile falls below the threshold again at {name_at(s, x[position])}")
                    continue
                if delta[position] >= thresholds[level]:
                    out = (x[position], delta[position])
                    if peak is not None and peak[1] >= thresholds[level]:
                        out = peak
                    brackets[(s, level)] = (x_before, delta_before, *out)
                elif peak is not None and peak[1] >= thresholds[level]:
                    brackets[(s, level)] = (x_before, delta_before, *peak)
            previous[s] = (x[position], delta[position], rising[position])
            warm[s] = Z[position]
            crossed = all((s, level) in brackets for level in range(len(thresholds)))
            if crossed and (delta[position] >= 1.25 * thresholds.max() or offset[s] > FINE_RANGE * std_z[index[s]]):
                active[s] = False  # past every threshold (and a margin, to see a region that is not connected)
            elif offset[s] >= REACH:
                active[s] = False

    # 2. Refine every bracketed crossing together.
    keys = sorted(brackets)
    ends = {}
    if keys:
        ends = dict(zip(keys, _refine(problem, best, keys, brackets, index, thresholds, chi2_min)))
    return _intervals(problem, levels, searches, ends), notes, None


def _intervals(problem, levels, searches, ends):
    """{name: {level: (low, high)}} in natural units from the ends {(search, level): x}; None where there is none."""
    intervals = {}
    for j, name in enumerate(problem.names):
        intervals[name] = {}
        for level_index, level in enumerate(levels):
            pair = []
            for s, (jj, _) in enumerate(searches):
                if jj != j:
                    continue
                x = ends.get((s, level_index))
                pair.append(None if x is None else float(problem.transforms[j].to_natural(x)))
            intervals[name][level] = tuple(pair)
    return intervals


def _quadratic_ends(problem, best, covariance, thresholds, chi2_min, searches):
    """Every end by Newton from the quadratic's, where the profile is checked to be nearly quadratic (module
    docstring); None where a check fails. ``covariance`` is in the unconstrained coordinates."""
    keys = [(s, level) for s in range(len(searches)) for level in range(len(thresholds))]
    index = np.array([searches[s][0] for s, _ in keys])
    side = np.array([searches[s][1] for s, _ in keys])
    threshold = thresholds[[level for _, level in keys]]
    # On the quadratic's valley the others follow the held coordinate linearly.
    valley = covariance[:, index].T / covariance[index, index][:, None]
    t = np.sqrt(threshold * covariance[index, index])  # distance from the optimum, in the held coordinate
    Z, P, slope, _ = _gauss_newton_profile(problem, best + (side * t)[:, None] * valley, index, chi2_min)
    rising = side * slope
    # Nearly quadratic: P = c t^2 says slope t / (2 P) = 1, and the same c at every level of a side.
    curvature = (P / t**2).reshape(len(searches), len(thresholds))
    spread = np.ptp(curvature, axis=1) / np.min(curvature, axis=1)
    if not (np.all(P > 0) and np.all(np.abs(rising * t / (2 * P) - 1) <= QUADRATIC) and np.all(spread <= QUADRATIC)):
        return None
    for _ in range(QUADRATIC_ROUNDS):
        # P = a t^2 + b t^3, with P's value and slope where it was evaluated, then its crossing (by Newton, on the
        # host): the cubic term carries the rest of the profile's small departure from the quadratic.
        a, b = (3 * P - rising * t) / t**2, (rising * t - 2 * P) / t**3
        u = t * np.sqrt(threshold / P)
        for _ in range(8):
            u = u - (a * u**2 + b * u**3 - threshold) / (2 * a * u + 3 * b * u**2)
        Z, P, slope, decrease = _gauss_newton_profile(problem, Z + (side * (u - t))[:, None] * valley, index,
                                                      chi2_min)
        t, rising = u, side * slope
        if np.all(np.abs(P - threshold) <= END_TOLERANCE * threshold) and np.all(decrease <= END_TOLERANCE * threshold):
            return dict(zip(keys, (best[index] + side * t).tolist()))
    return None


def _gauss_newton_profile(problem, Z, index, chi2_min):
    """Per row, one Gauss-Newton step of every coordinate but ``index`` towards chi^2's minimum over them.

    **Returns:** (Z after the step, P = chi^2 - chi2_min there as the Gauss-Newton model has it, P's slope in
    the held coordinate by the envelope theorem, the fall of chi^2 the step makes).
    """
    m, k = Z.shape
    rows = np.arange(m)
    r, J = problem.evaluate(Z)
    free = np.ones((m, k), bool)
    free[rows, index] = False
    # The held coordinate's row and column of J^T J become the identity's and its gradient 0, so that one
    # batched solve steps the others alone.
    g, H = normal_equations(r, J * free[:, None, :])
    H = H + np.eye(k)[None] * (~free)[:, :, None]
    with np.errstate(all="ignore"):
        step = -np.linalg.solve(H, g[:, :, None])[..., 0]
    decrease = -np.einsum("mk,mk->m", g, step)
    moved = r + np.einsum("mnk,mk->mn", J, step)
    slope = 2 * np.einsum("mn,mn->m", moved, J[rows, :, index])
    P = np.sum(r * r, axis=1) - decrease - chi2_min
    ok = np.isfinite(P) & np.isfinite(slope) & np.all(np.isfinite(step), axis=1)
    return Z + step, np.where(ok, P, np.nan), np.where(ok, slope, np.nan), np.where(ok, decrease, np.inf)


def _peak(problem, best, index, side, x_low, x_high, warm, chi2_min, iterations=40):
    """(x, P) at the profile's maximum between two march points, by bisection on the sign of its slope."""
    low, high = x_low, x_high
    x, delta = x_high, None
    for _ in range(iterations):
        x = 0.5 * (low + high)
        _, chi2, slope = _inner_minimum(problem, best, np.array([index]), np.array([x]), warm[None])
        delta = chi2[0]
        if side * slope[0] > 0:
            low = x
        else:
            high = x
        if abs(high - low) <= X_TOLERANCE * (1 + abs(x)):
            break
    return x, delta - chi2_min


def _refine(problem, best, keys, brackets, index, thresholds, chi2_min, iterations=60):
    """The crossings of P(x) = threshold inside their brackets, by safeguarded Newton (module docstring).

    Each stops when its bracket is `X_TOLERANCE` narrow or P is within `F_TOLERANCE` of its
    threshold (Newton then has nothing left to move).
    """
    x_in = np.array([brackets[key][0] for key in keys])
    f_in = np.array([brackets[key][1] - thresholds[key[1]] for key in keys])
    x_out = np.array([brackets[key][2] for key in keys])
    f_out = np.array([brackets[key][3] - thresholds[key[1]] for key in keys])
    rows = np.array([index[key[0]] for key in keys])
    threshold = np.array([thresholds[key[1]] for key in keys])
    warm = np.repeat(best[None], len(keys), 0)
    # Start at the regula falsi point of the bracket.
    x = x_in - f_in * (x_out - x_in) / (f_out - f_in)
    open_ = np.ones(len(keys), bool)
    for _ in range(iterations):
        open_ &= np.abs(x_out - x_in) > X_TOLERANCE * (1 + np.abs(x))
        if not open_.any():
            break
        live = np.flatnonzero(open_)
        Z, chi2, slope = _inner_minimum(problem, best, rows[live], x[live], warm[live])
        warm[live] = Z
        f = chi2 - chi2_min - threshold[live]
        inside = f < 0
        x_in[live], f_in[live] = np.where(inside, x[live], x_in[live]), np.where(inside, f, f_in[live])
        x_out[live], f_out[live] = np.where(~inside, x[live], x_out[live]), np.where(~inside, f, f_out[live])
        found = np.abs(f) <= F_TOLERANCE * threshold[live]
        x_in[live[found]] = x_out[live[found]] = x[live[found]]
        f_in[live[found]] = f_out[live[found]] = f[found]
        with np.errstate(divide="ignore", invalid="ignore"):
            newton = x[live] - f / np.where(slope != 0, slope, np.nan)
        low, high = np.minimum(x_in[live], x_out[live]), np.maximum(x_in[live], x_out[live])
        width = high - low
        # Newton where it lands inside the bracket; else regula falsi; else bisection.
        with np.errstate(divide="ignore", invalid="ignore"):
            falsi = x_in[live] - f_in[live] * (x_out[live] - x_in[live]) / (f_out[live] - f_in[live])
        good_newton = np.isfinite(newton) & (newton > low) & (newton < high)
        good_falsi = np.isfinite(falsi) & (falsi > low + 0.05 * width) & (falsi < high - 0.05 * width)
        x[live] = np.where(good_newton, newton, np.where(good_falsi, falsi, 0.5 * (low + high)))
    # The end is the bracket's side closest to the crossing.
    return [float(a if abs(fa) <= abs(fb) else b) for a, fa, b, fb in zip(x_in, f_in, x_out, f_out)]


GOLDEN = (np.sqrt(5) - 1) / 2
SAME_CHI2 = 1e-10
"""chi^2 values within this (relative to 1 + chi^2) of each other are one minimum located twice: a kink
located to 1e-10 in z moves chi^2 by 1e-10 of its slope there."""
def minimum_on_kinks(problem, end, tolerance, iterations=40):
    """The active-set step at a stalled end: chi^2 minimised on the kink surface it stalled on, and tested there.

    At a stall, the points at their onset (`Problem.at_onset`) define the surface: each holds
    one coordinate z_j at the value that keeps its point i at N0, a function of the others
    (`Problem.kinks`). chi^2 is smooth on that surface, so Levenberg-Marquardt on the remaining
    coordinates finds its minimum there, with the Jacobian of the surface by central
    differences. The optimality test is the multipliers' signs: the one-sided slopes of chi^2
    along z_j, into the clamped side (z_j up) and into the other (z_j down), must both be
    non-negative, to within the slope that moves the optimum by ``tolerance`` standard errors.
    A constraint whose multiplier has the wrong sign is dropped, and the surface of the rest is
    solved again (the active-set method).

    **Returns:** a `Polished`, CONVERGED with ``kink`` True, or None where there is no point at
    its onset or no surface passes the test (the stall is then not at a minimum on a kink).
    """
    active = problem.at_onset(end.z)
    z = end.z.copy()
    while active:
        z, chi2, r, J = _minimize_on_surface(problem, z, active, tolerance, iterations)
        if not np.isfinite(chi2):
            return None
        wrong = _wrong_multipliers(problem, z, J, active, tolerance)
        if not wrong:
            # Confirmed without the surface too: no point a hair away in any coordinate is lower.
            hair = 1e-8 * (1 + np.abs(z))
            probes = np.concatenate([z + np.diag(hair), z - np.diag(hair)])
            rp, _ = problem.evaluate(probes)
            if np.all(np.sum(rp * rp, axis=1) >= chi2 - SAME_CHI2 * (1 + chi2)) and \
                    chi2 <= end.chi2 + SAME_CHI2 * (1 + end.chi2):
                return Polished(z, chi2, r, J, end.iterations, Status.CONVERGED, 0.0, end.history, kink=True)
            return None
        active = {j: i for j, i in active.items() if j not in wrong}
    return None


def _on_surface(problem, y, active):
    """z with every active coordinate j set where its point i sits at its onset, given the others (rows of y)."""
    Z = np.array(y, np.float64, ndmin=2)
    for j, i in active.items():
        Z[:, j] = problem.kinks(Z, np.full(len(Z), j))[:, i]
    return Z


def _minimize_on_surface(problem, z, active, tolerance, iterations):
    """Levenberg-Marquardt on the coordinates that are not active, z held on the kink surface."""
    free = np.array([j for j in range(problem.k) if j not in active])
    dampings = np.array([0.0, 1e-3, 1e-1, 10.0])
    z = _on_surface(problem, z, active)[0]
    r, J = problem.evaluate(z[None])
    r, J, chi2 = r[0], J[0], float(r[0] @ r[0])
    for _ in range(iterations):
        if not len(free):
            break
        # dz/dy on the surface, y the free coordinates: the identity on them, central differences for the rest.
        h = 1e-6 * (1 + np.abs(z[free]))
        plus, minus = (np.repeat(z[None], len(free), axis=0) for _ in range(2))
        plus[np.arange(len(free)), free] += h
        minus[np.arange(len(free)), free] -= h
        D = ((_on_surface(problem, plus, active) - _on_surface(problem, minus, active)) / (2 * h)[:, None]).T
        Jy = J @ D
        g, H = Jy.T @ r, Jy.T @ Jy
        scale = np.sqrt(np.maximum(np.diag(H), 1e-300))
        steps = []
        for damping in dampings:
            try:
                steps.append(-np.linalg.solve(H / np.outer(scale, scale) + damping * np.eye(len(free)),
                                              g / scale) / scale)
            except np.linalg.LinAlgError:
                steps.append(np.zeros(len(free)))
        candidates = np.repeat(z[None], len(steps), axis=0)
        candidates[:, free] += np.clip(np.array(steps), -LARGEST_STEP, LARGEST_STEP)
        candidates = _on_surface(problem, candidates, active)
        rc, Jc = problem.evaluate(candidates)
        values = np.sum(rc * rc, axis=1)
        values = np.where(np.isfinite(values), values, np.inf)
        best = int(np.argmin(values))
        # The Gauss-Newton step in standard errors of the surface's coordinates: converged below the tolerance.
        undamped = steps[0] * scale
        if not values[best] < chi2:
            break
        z, r, J, chi2 = candidates[best], rc[best], Jc[best], float(values[best])
        if np.all(np.isfinite(undamped)) and np.linalg.norm(undamped) <= tolerance:
            break
    return z, chi2, r, J


def _wrong_multipliers(problem, z, J, active, tolerance):
    """The active coordinates along which chi^2 falls on one side of the kink: their multipliers have the wrong sign.

    The slopes 2 r^T dr/dz_j a hair into each side, from the kernel's Jacobian there. A slope
    that would move the optimum by less than ``tolerance`` standard errors counts as zero.
    """
    wrong = []
    for j in active:
        hair = 1e-7 * (1 + abs(z[j]))
        sides = np.repeat(z[None], 2, axis=0)
        sides[0, j] += hair
        sides[1, j] -= hair
        r, Js = problem.evaluate(sides)
        slopes = 2 * np.einsum("sn,sn->s", r, Js[:, :, j])
        allowed = 2 * tolerance * np.sqrt(J[:, j] @ J[:, j])
        # Into the clamped side the slope must rise; into the other, chi^2 must rise as z_j falls.
        if slopes[0] < -allowed or -slopes[1] < -allowed or not np.all(np.isfinite(slopes)):
            wrong.append(j)
    return wrong


def minimum_on_a_kink(problem, end, iterations=60):
    """A stalled optimizer's end polished to the minimum it stalled near, where chi^2 has a kink.

    Where a data point sits at its onset N0, chi^2 has a crease, and a minimum can lie on
    it: there the gradient does not vanish and a quasi-Newton method stalls. Minimising the
    profile of the first parameter (a golden-section search over it, each value's inner
    minimum taken robustly, kinks and all, by `_inner_minimum`) finds that minimum; a probe
    in eight directions around it then confirms that no point nearby is lower.

    **Returns:** a `Polished`, CONVERGED where the probe confirms it (``kink`` True where a point sits at
    its onset there: the minimum the stall was near may be smooth); or
    None where the search does not apply (not two parameters) or finds no minimum there.
    """

    if problem.k != 2:
        return None
    H = end.J.T @ end.J
    with np.errstate(all="ignore"):
        spread = 4 * np.sqrt(np.abs(np.diag(np.linalg.pinv(H))))
    spread = np.where(np.isfinite(spread) & (spread > 0), spread, 0.1)
    index = np.array([0])
    low, high = end.z[0] - spread[0], end.z[0] + spread[0]
    warm = end.z[None].copy()

    def value(x):
        Z, chi2, _ = _inner_minimum(problem, end.z, index, np.array([x]), warm)
        warm[:] = Z
        return float(chi2[0]), Z[0]

    a, b = high - GOLDEN * (high - low), low + GOLDEN * (high - low)
    (fa, za), (fb, zb) = value(a), value(b)
    for _ in range(iterations):
        if abs(high - low) <= 1e-10 * (1 + abs(a)):
            break
        if fa <= fb:
            high, b, fb, zb = b, a, fa, za
            a = high - GOLDEN * (high - low)
            fa, za = value(a)
        else:
            low, a, fa, za = a, b, fb, zb
            b = low + GOLDEN * (high - low)
            fb, zb = value(b)
    z = za if fa <= fb else zb
    hair = 1e-8 * (1 + np.abs(z))
    directions = np.array([[1, 0], [-1, 0], [0, 1], [0, -1], [1, 1], [1, -1], [-1, 1], [-1, -1]], float)
    r, J = problem.evaluate(np.concatenate([z[None], z + hair * directions]))
    chi2 = np.sum(r * r, axis=1)
    # The golden section locates the kink to ~1e-10 in z, so its chi^2 may lie a rounding above the stalled
    # end's (5e-12 at chi^2 = 70 was seen) at the same minimum: what is asked is that it found no worse a point.
    if not (np.isfinite(chi2[0]) and chi2[0] <= end.chi2 + SAME_CHI2 * (1 + end.chi2)
            and np.all(chi2[1:] >= chi2[0])):
        return None
    # The golden section also ends on a smooth minimum, where the stall near a kink was short of it: only a
    # point at its onset makes a kink (one-series sets 1, 2 and 23 of seed 2026 end 0.17 to 0.21 in z from any).
    return Polished(z, float(chi2[0]), r[0], J[0], end.iterations, Status.CONVERGED, end.distance, end.history,
                    kink=bool(problem.at_onset(z)))


ALONG_TOLERANCE = 1e-10
"""`minimize_along_one` stops when the minimum is known to this (relative to 1 + |z|): chi^2 is then
exact to ~1e-10 of its slope on a kink, and far better on a smooth minimum, below what the profile's
ends (to 1e-6) need."""



def minimize_with_one_fixed(problem, Z, fixed, iterations=30):
    """chi^2 minimised over all coordinates of z but one, row by row: the inner problem of a profile.

    Levenberg-Marquardt on the free coordinates, several damping values tried at once in one
    batched kernel call per iteration, each row stopping when its Gauss-Newton step is below
    rounding or its chi^2 stops falling.

    **Arguments:** ``Z`` (m, k) starts; ``fixed`` (m,) the index of each row's fixed coordinate.

    **Returns:** (Z, chi2, r, J) at the rows' minima.
    """
    dampings = np.array([0.0, 1e-2, 1.0])
    Z = np.array(Z, np.float64)
    m, k = Z.shape
    free = np.ones((m, k), bool)
    free[np.arange(m), fixed] = False
    r, J = problem.evaluate(Z)
    active = np.ones(m, bool)
    for _ in range(iterations):
        chi2 = np.sum(r * r, axis=1)
        rows = np.flatnonzero(active & np.isfinite(chi2))
        if not len(rows):
            break
        # The fixed coordinate's row and column of J^T J become the identity's, its gradient 0:
        # one batched solve then gives every row's step with that coordinate held.
        Jf = J[rows] * free[rows][:, None, :]
        g, H = normal_equations(r[rows], Jf)
        diagonal = np.einsum("mkk->mk", H)
        identity = np.eye(k)[None] * (~free[rows])[:, :, None]
        systems = H[:, None] + dampings[None, :, None, None] * (diagonal[:, None, :, None] * np.eye(k))
        systems = systems + identity[:, None] + 1e-300 * np.eye(k)
        with np.errstate(all="ignore"):
            steps = -np.linalg.solve(systems, np.repeat(g[:, None, :, None], len(dampings), 1))[..., 0]
        steps = np.where(np.isfinite(steps), np.clip(steps, -LARGEST_STEP, LARGEST_STEP), 0.0)
        trials = (Z[rows][:, None, :] + steps).reshape(-1, k)
        r_trial, J_trial = problem.evaluate(trials)
        chi2_trial = np.sum(r_trial * r_trial, axis=1).reshape(len(rows), len(dampings))
        chi2_trial = np.where(np.isfinite(chi2_trial), chi2_trial, np.inf)
        best = np.argmin(chi2_trial, axis=1)
        flat = np.arange(len(rows)) * len(dampings) + best
        lower = chi2_trial[np.arange(len(rows)), best] < chi2[rows]
        moved = rows[lower]
        Z[moved], r[moved], J[moved] = trials[flat[lower]], r_trial[flat[lower]], J_trial[flat[lower]]
        step = steps[np.arange(len(rows)), best]
        at_rounding = np.all(np.abs(step) <= ROUNDING * (1 + np.abs(Z[rows])), axis=1)
        active[rows[~lower | at_rounding]] = False
    return Z, np.sum(r * r, axis=1), r, J



def minimize_along_one(problem, Z, free, low, high, iterations=100):
    """chi^2 minimised along one coordinate per row, inside a bracket: robust where chi^2 has a kink.

    chi^2 is continuous but has a kink wherever a data point's N crosses its onset N0
    (Eq. 9): there a one-sided derivative jumps, and a minimum can sit on the kink itself,
    where Gauss-Newton steps overshoot back and forth for ever. This keeps a bracket
    [low, high] around the minimum and the lowest point found, shrinks the bracket with the
    sign of the derivative there, and steps by Gauss-Newton where that lands well inside the
    bracket, by bisection otherwise: it converges to the minimum, smooth or on a kink.

    **Arguments:** ``Z`` (m, k) points, ``free`` (m,) the coordinate to move in each row,
    ``low``, ``high`` (m,) brackets of that coordinate, widened in the downhill direction
    where the minimum lies beyond them.

    **Returns:** (Z, chi2, r, J) at the minima.
    """
    Z = np.array(Z, np.float64)
    m = len(Z)
    rows = np.arange(m)
    low, high = np.array(low, np.float64), np.array(high, np.float64)
    # With the start, two probes a hair to either side: a start no higher than both is a
    # minimum already (a kink's corner, typically, which bisection would take 30 steps to close).
    probes = np.repeat(Z[None], 3, 0)
    hair = np.sqrt(ALONG_TOLERANCE) * 1e-4 * (1 + np.abs(Z[rows, free]))
    probes[1, rows, free] += hair
    probes[2, rows, free] -= hair
    r_all, J_all = problem.evaluate(probes.reshape(-1, Z.shape[1]))
    r, J = r_all[:m], J_all[:m]
    chi2_all = np.sum(r_all * r_all, axis=1).reshape(3, m)
    chi2_all = np.where(np.isfinite(chi2_all), chi2_all, np.inf)
    chi2 = chi2_all[0]
    active = np.isfinite(chi2) & ~((chi2_all[1] >= chi2) & (chi2_all[2] >= chi2))
    last_step = np.full(m, np.inf)
    for _ in range(iterations):
        y = Z[rows, free]
        column = J[rows, :, free]
        slope = np.einsum("mn,mn->m", r, column)  # half the derivative of chi^2
        curvature = np.einsum("mn,mn->m", column, column)
        # A minimum beyond the bracket (the lowest point on its edge, going down outwards): widen it there.
        width = high - low
        edge = ROUNDING * (1 + np.abs(y))
        high = np.where((slope < 0) & (y >= high - edge), y + 2 * width, high)
        low = np.where((slope > 0) & (y <= low + edge), y - 2 * width, low)
        low = np.where(slope < 0, np.maximum(low, y), low)
        high = np.where(slope > 0, np.minimum(high, y), high)
        with np.errstate(divide="ignore", invalid="ignore"):
            newton = y - slope / curvature
        width = high - low
        # Newton's step where it stays in the bracket and at least halves the step before it (it
        # is converging); bisection otherwise, which at worst halves the bracket each time.
        inside = np.isfinite(newton) & (newton > low) & (newton < high) & (np.abs(newton - y) <= 0.5 * last_step)
        proposal = np.where(inside, newton, 0.5 * (low + high))
        last_step = np.where(inside, np.abs(newton - y), 0.5 * width)
        # Done when the bracket is closed, the slope vanishes, or Newton's step from the lowest
        # point is rounding (a smooth minimum; on a kink Newton overshoots and the bracket closes).
        tolerance = ALONG_TOLERANCE * (1 + np.abs(y))
        active &= (width > tolerance) & (slope != 0) & ~(np.abs(newton - y) <= tolerance)
        live = np.flatnonzero(active)
        if not len(live):
            break
        trial = Z[live].copy()
        trial[np.arange(len(live)), free[live]] = proposal[live]
        r_trial, J_trial = problem.evaluate(trial)
        chi2_trial = np.sum(r_trial * r_trial, axis=1)
        better = np.isfinite(chi2_trial) & (chi2_trial < chi2[live])
        # A short Newton step that does not lower chi^2 is at chi^2's rounding: the minimum is
        # found. (A long one overshot across a kink; bisection takes over.)
        short = np.abs(proposal[live] - Z[live, free[live]]) <= np.sqrt(ALONG_TOLERANCE) * (1 + np.abs(y[live]))
        active[live[~better & inside[live] & short]] = False
        moved = live[better]
        Z[moved], r[moved], J[moved], chi2[moved] = trial[better], r_trial[better], J_trial[better], chi2_trial[better]
        # A higher trial bounds the minimum on its side of the lowest point.
        worse = live[~better]
        above = proposal[worse] > Z[worse, free[worse]]
        high[worse[above]] = proposal[worse[above]]
        low[worse[~above]] = proposal[worse[~above]]
    return Z, chi2, r, J
