"""The kinks of chi^2: where a data point sits at its onset N0 of Eq. (9), and what that does to a fit.

Below its onset N0 = a lambda^(1/2) (1 + eps) h(0) / eps (Eq. 9 at e = 0) a point's e is
clamped to 0 and its mu does not depend on the parameters; above it, it does. So a point's
residual is continuous but its derivative jumps on the surface of parameter space where
the point sits at its onset, and chi^2 has a crease (a kink) there. An optimum can lie on
one: its gradient does not vanish, and a quasi-Newton method stalls beside it.

Geometry, in the unconstrained coordinates z:
- along coordinate j, point i sits at its onset where z_j = kink_ij(z_others), from the
  model's ``onset`` (`kinks`); a point is at its onset at z where that lies within
  `AT_ONSET` of z_j (`at_onset`, `points_at_onset`);
- the kink surface of an active set {j: i} is z_j = kink_ij(z_others) for each pair:
  `on_surface` puts the optimizer's point on it, so that chi^2 restricted to the surface is
  smooth and the same minimizer minimises it (``granjax.fit._optimize``);
- at an optimum on a kink the Jacobian has two sides (`sides_of_the_kink`): clamped, the
  points at their onset contribute zero rows; unclamped, their one-sided derivatives.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from ._problem import layout, natural, parameter_values

__all__ = ["AT_ONSET", "at_onset", "kink_note", "kinks", "on_surface", "points_at_onset", "sides_of_the_kink"]

AT_ONSET = 1e-6
"""A point sits at its onset where its onset lies within this (in z) of the coordinate's value: an optimizer
that stalls on a kink is that close to it, while the data's N lie orders of magnitude further apart."""
KINK_HAIR = 1e-7
"""How far (relative to 1 + |z_j|) into each side of a kink its Jacobian is taken: far past the rounding of
the onset, close enough that the smooth rows do not move."""


def kinks(problem, Z, free) -> np.ndarray | None:
    """Per row of Z, where along coordinate ``free[row]`` each data point sits on its onset N0 (z units).

    **Returns:** an (m, n) array, NaN where a point has no onset inside the coordinate's range; None for a
    model without an onset.
    """
    structure, points = problem.structure, problem.points
    if structure.model.onset is None:
        return None
    theta = problem.natural(Z)
    out = np.full((len(Z), len(points)), np.nan)
    for row, j in enumerate(free):
        base = structure.bases[j]
        others = parameter_values(structure, theta[row], points.groups, np)
        del others[base]
        onset = structure.model.onset(base, points.N, points.nu, structure.nu_max, **others)
        if base in structure.per:  # only the points of this coordinate's label depend on it
            label = problem.labels[base].index(problem.names[j][len(base) + 1:-1])
            onset = np.where(points.groups[structure.per.index(base)] == label, onset, np.nan)
        transform = structure.transforms[j]
        inside = (onset > transform.low) & (onset < transform.high)
        with np.errstate(divide="ignore", invalid="ignore"):
            out[row] = np.where(inside, transform.to_unconstrained(np.where(inside, onset, 0.5)), np.nan)
    return out


def _gaps_to_onset(problem, z):
    """(kinks, |kinks - z_j|), each (k, n), NaN where a point has no onset along a coordinate; (None, None)
    for a model without an onset."""
    found = kinks(problem, np.repeat(np.asarray(z, np.float64)[None], problem.k, axis=0), np.arange(problem.k))
    if found is None:
        return None, None
    with np.errstate(invalid="ignore"):
        return found, np.abs(found - np.asarray(z)[:, None])


def at_onset(problem, z, within=AT_ONSET, free=None) -> dict:
    """{coordinate j: point i}: one point at its onset per coordinate at z, each point under one coordinate.

    A point at its onset sits on one surface, met along every coordinate its onset depends on: it is
    one constraint, held by the coordinate that the fewest points depend on (a label's own a rather
    than the shared eps), so that the other coordinates stay free to move on the surface. With ``free``
    (a mask of the coordinates; all by default) only those free to move carry a constraint.
    """
    found_kinks, gaps = _gaps_to_onset(problem, z)
    if found_kinks is None:
        return {}
    found = {}
    reach = np.sum(np.isfinite(found_kinks), axis=1)
    for j in np.argsort(reach, kind="stable"):
        if (free is None or free[j]) and np.any(np.isfinite(gaps[j])):
            i = int(np.nanargmin(gaps[j]))
            if gaps[j, i] <= within and i not in found.values():
                found[int(j)] = i
    return dict(sorted(found.items()))


def points_at_onset(problem, z, within=AT_ONSET) -> dict:
    """{point i: coordinate j} for every data point at its onset at z, along the coordinate where it lies nearest.

    Unlike `at_onset`, which names one point per constraint, this names every point whose Jacobian row is
    one-sided there: points of equal N / N0 (the same place in a series of each concentration) share one
    kink surface, and all of them sit at their onset together.
    """
    _, gaps = _gaps_to_onset(problem, z)
    if gaps is None:
        return {}
    gaps = np.where(np.isfinite(gaps), gaps, np.inf)
    nearest = np.argmin(gaps, axis=0)
    return {int(i): int(nearest[i]) for i in np.flatnonzero(gaps[nearest, np.arange(gaps.shape[1])] <= within)}


def on_surface(structure, z, constrained, points, xp=jnp):
    """z with every constrained coordinate j (``constrained[j]`` = point i >= 0) set where point i sits at its
    onset, given the other coordinates; coordinates with ``constrained[j] < 0`` are left as they are. Traced
    (``xp`` jax.numpy) in the optimizer's step, on the host (NumPy) for its stopping test; z may hold a batch of
    points along its leading axes.

    The constraints are applied in the order of the model's parameters, each from the values the ones before it
    set.
    """
    if structure.model.onset is None:
        return z
    # Per parameter, all its copies at once: a point's onset along its own label's copy depends on the other
    # parameters only, so the copies of one parameter do not depend on one another.
    for base, transform, start, count in layout(structure):
        span = slice(start, start + count)
        i = xp.maximum(constrained[span], 0)
        others = parameter_values(structure, natural(structure, z, xp), [group[i] for group in points.groups], xp)
        del others[base]
        onset = structure.model.onset(base, points.N[i], points.nu[i], structure.nu_max, xp=xp, **others)
        with np.errstate(divide="ignore", invalid="ignore"):
            moved = xp.where(constrained[span] >= 0, transform.to_unconstrained(onset, xp), z[..., span])
        z = xp.concatenate([z[..., :start], moved, z[..., start + count:]], axis=-1)
    return z


def sides_of_the_kink(problem, z, J, at_onset_points):
    """The Jacobian (natural units) on each side of the kinks at z: (clamped, unclamped); ``at_onset_points``
    is {point i: coordinate j} (`points_at_onset`).

    Clamped, a point at its onset has e = 0 and mu constant: its row is zero. Unclamped, its row is the
    one-sided derivative from the grain-inertia side, taken `KINK_HAIR` into that side along the coordinate
    where its onset lies nearest (whichever of the two hairs gives the point a nonzero row). The kernel's own
    J at the kink is either, point by point, by the rounding of where each sits.
    """
    clamped, unclamped = J.copy(), J.copy()
    points, coordinates = (np.array(list(column)) for column in (at_onset_points.keys(), at_onset_points.values()))
    hair = KINK_HAIR * (1 + np.abs(z[coordinates]))
    sides = np.repeat(z[None], 2 * len(points), axis=0)
    rows = np.arange(len(points))
    sides[2 * rows, coordinates] += hair
    sides[2 * rows + 1, coordinates] -= hair
    _, J_sides = problem.evaluate(sides)
    candidates = J_sides[np.arange(2 * len(points)), np.repeat(points, 2)]
    candidates = candidates.reshape(len(points), 2, -1) / problem.derivative(z)[None, None, :]
    clamped[points] = 0.0
    unclamped[points] = candidates[rows, np.argmax(np.sum(np.abs(candidates), axis=2), axis=1)]
    return clamped, unclamped


def kink_note(problem, clamped, unclamped, at_onset_points):
    """What the note says of a kink optimum's standard errors, with how much smaller the other side's are."""
    text = (f"the optimum lies on a kink of chi^2, where {len(at_onset_points)} data point(s) sit at their onset N0: "
            "it was located on the kink (the points at their onset held there, the signs of the multipliers tested). "
            "chi^2 has a different curvature on each side of a kink, and rises linearly off it on both: the standard "
            "errors are the clamped side's (the points at their onset contributing nothing), the larger of the two "
            "sides', so that they do not understate the side where the likelihood reaches further")
    try:
        ratio = np.sqrt(np.diag(np.linalg.inv(unclamped.T @ unclamped)) / np.diag(np.linalg.inv(clamped.T @ clamped)))
    except np.linalg.LinAlgError:
        ratio = np.full(problem.k, np.nan)
    if np.all(np.isfinite(ratio)):
        smallest = int(np.argmin(ratio))
        text += (f"; on the other side (the points unclamped) they are smaller, by up to {1 - ratio[smallest]:.0%} "
                 f"({problem.names[smallest]})")
    return text + "; the profile intervals follow chi^2 on each side and are not approximate"
