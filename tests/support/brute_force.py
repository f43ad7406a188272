"""Brute-force references for the fit: the global minimum of chi^2 and profile-likelihood ends.

They share only the model's residuals with granjax.fit (`Problem.residuals`, the function
the fit's kernel differentiates, itself tested against mpmath; evaluated here without the
Jacobian, which a brute force has no use for): the search is dense grids and scipy's
optimizers, with none of the fit's scan, line search, Levenberg-Marquardt, march or Newton
iteration. Everything is in the unconstrained coordinates z of the problem.
"""

import copy
import functools

import jax
import jax.numpy as jnp
import numpy as np
from scipy.optimize import brentq, minimize, minimize_scalar

from granjax.fit import residuals
from tests.support import reference

CHUNK = 1024
"""Rows of z per call; fewer are padded to a power of two, so that a few programs serve every call."""


@functools.cache
def _chi2_program(structure):
    def program(Z, points, real):
        r = jax.vmap(lambda z: residuals(structure, z, points))(Z)
        return jnp.sum(jnp.where(real, r * r, 0.0), axis=1)

    return jax.jit(program)


def chi2(problem, Z):
    """chi^2 at each row of Z (inf where it is not finite), over the data's points (the padding is left out)."""
    Z = np.atleast_2d(np.asarray(Z, np.float64))
    program = _chi2_program(problem.structure)
    points = problem.points.padded(problem.size)
    real = np.arange(problem.size) < len(problem.points)
    values = []
    for start in range(0, len(Z), CHUNK):
        block = Z[start:start + CHUNK]
        rows = 1 << (len(block) - 1).bit_length()
        padded = np.concatenate([block, np.repeat(block[-1:], rows - len(block), axis=0)])
        values.append(np.asarray(program(padded, points, real))[:len(block)])
    values = np.concatenate(values)
    return np.where(np.isfinite(values), values, np.inf)


def global_minimum(problem, per_axis=150, polish=10):
    """(chi2, z) of the lowest of Nelder-Mead polishes from the best points of a dense grid (two parameters)."""
    ranges = problem.scan_ranges()
    axes = [np.linspace(low - 1, high + 1, per_axis) for low, high in ranges]
    grid = np.array(np.meshgrid(*axes, indexing="ij")).reshape(len(axes), -1).T
    values = chi2(problem, grid)
    best = []
    for index in np.argsort(values)[: 4 * polish : 4]:
        solution = minimize(lambda z: float(chi2(problem, z)[0]), grid[index], method="Nelder-Mead",
                            options={"xatol": 1e-12, "fatol": 1e-15, "maxiter": 5000})
        best.append((float(solution.fun), solution.x))
    return min(best, key=lambda pair: pair[0])


def widened(problem, rows=256):
    """The same problem, evaluated 256 rows at a time (the brute force asks for thousands at once)."""
    wide = copy.copy(problem)
    wide.rows = rows
    return wide


@functools.lru_cache(maxsize=8)
def _onset_scales(N, nu, nu_max):
    """Per point, N / (lambda^(1/2) h(0)), from the mpmath reference: Eq. (9) at e = 0 is N0 = a (1 + eps) / eps
    times lambda^(1/2) h(0), so a point sits at its onset where a (1 + eps) / eps equals this."""
    h0 = reference.mp.sqrt(15 * (1 + 0) / (2 * reference.J(0)))
    return np.array([float(n / (reference.mp.sqrt(reference.linear_concentration(v, nu_max)) * h0))
                     for n, v in zip(N, nu)])


def _onsets(problem, index, x):
    """Where along the free coordinate each data point sits on its onset N0 (z units), from the reference."""
    data = problem.data
    free = 1 - index
    fixed = float(problem.transforms[index].to_natural(np.array(x)))
    scale = _onset_scales(tuple(data.N), tuple(data.nu), data.nu_max)
    with np.errstate(divide="ignore", invalid="ignore"):
        if problem.names[free] == "a":  # a = scale eps / (1 + eps)
            onsets = scale * fixed / (1 + fixed)
        else:  # (1 + eps) / eps = scale / a
            onsets = 1 / (scale / fixed - 1)
    transform = problem.transforms[free]
    onsets = onsets[(onsets > transform.low) & (onsets < transform.high)]
    return transform.to_unconstrained(onsets)


def profile_value(problem, index, x, inner=200, window=None):
    """min over the other coordinate of chi^2 with coordinate ``index`` at x.

    Candidates: a grid over the whole range; a fine grid of 500 points within 1 of the best
    of those; every point's onset N0 (from the mpmath reference) with points a hair to each
    side and grids between neighbouring onsets, where chi^2 has kinks and narrow valleys;
    then nested grids across the cells of the five lowest.
    ``window`` = (low, high) skips all that and polishes inside that range of the other
    coordinate (for data so many that the inner problem is one smooth valley).
    """
    other = 1 - index

    def at(ys):
        Z = np.zeros((len(np.atleast_1d(ys)), 2))
        Z[:, index], Z[:, other] = x, ys
        return chi2(problem, Z)

    if window is not None:
        solution = minimize_scalar(lambda y: float(at([y])[0]), bounds=window, method="bounded",
                                   options={"xatol": 1e-11})
        return float(solution.fun)
    low, high = problem.scan_ranges()[other]
    coarse = np.linspace(low - 2, high + 2, inner)
    best = coarse[int(np.argmin(at(coarse)))]
    kinks = _onsets(problem, index, x)
    hair = 1e-9 * (1 + np.abs(kinks))
    between = [np.linspace(p, q, 12)[1:-1] for p, q in zip(np.sort(kinks)[:-1], np.sort(kinks)[1:])]
    grid = np.unique(np.concatenate([coarse, np.linspace(best - 1, best + 1, 500), kinks - hair, kinks, kinks + hair,
                                     *between]))
    values = at(grid)
    # Refine the five lowest cells by nested grids, all at once: 64 points across each cell, then
    # 64 across the best two neighbours of each, three times: 1e-5 of a cell, to the last digits.
    cells = [(grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]) for k in np.argsort(values)[:5]]
    best_value = float(values.min())
    for _ in range(3):
        fine = np.concatenate([np.linspace(left, right, 64) for left, right in cells])
        found = at(fine).reshape(len(cells), 64)
        best_value = min(best_value, float(found.min()))
        spans = fine.reshape(len(cells), 64)
        cells = [(row[max(k - 1, 0)], row[min(k + 1, 63)]) for row, k in zip(spans, np.argmin(found, axis=1))]
    return best_value


def profile_end(problem, z_best, chi2_min, std_z, index, side, threshold, reach=40.0, fine=60, coarse=30):
    """The first crossing of the profile with the threshold, outward from the optimum on one side; None if none.

    A fine grid of steps of std/10 out to 6 std, then a geometric one out to ``reach``; the
    first grid point above the threshold brackets the crossing, which brentq then finds.
    """
    offsets = np.concatenate([np.linspace(0.1, 6, fine) * std_z[index],
                              np.geomspace(6 * std_z[index], reach, coarse)[1:]])
    previous = 0.0
    for offset in offsets:
        x = z_best[index] + side * offset
        if profile_value(problem, index, x) - chi2_min >= threshold:
            def excess(t):
                return profile_value(problem, index, z_best[index] + side * t) - chi2_min - threshold

            return z_best[index] + side * brentq(excess, previous, offset, xtol=1e-12, rtol=1e-14)
        previous = offset
    return None


def per_label_minimum(problem, per_axis=300, polish=4):
    """(chi2, z) of the global minimum of a problem whose only per-label parameter is a, eps shared.

    chi^2 is a sum over labels, each term depending on eps and that label's a only. So on a
    dense grid of (z_eps, z_a) per label (each label's points alone), the profile over eps is
    the sum of the labels' minima over a at each z_eps; Nelder-Mead in all coordinates then
    polishes from the `polish` lowest grid points of that profile that are local minima.
    """
    assert set(problem.per) == {"a"} and problem.bases.count("eps") == 1 and set(problem.bases) == {"eps", "a"}
    from granjax.fit import Problem

    column = problem.per["a"]
    labels = problem.labels["a"]
    e = problem.bases.index("eps")
    (low_e, high_e), (low_a, high_a) = [problem.scan_ranges()[problem.bases.index(name)] for name in ("eps", "a")]
    u = np.linspace(low_e - 1, high_e + 1, per_axis)
    v = np.linspace(low_a - 1, high_a + 1, per_axis)
    U, V = (x.ravel() for x in np.meshgrid(u, v, indexing="ij"))
    profile, best_v = np.zeros(per_axis), []
    for label in labels:
        keep = getattr(problem.data, column) == label
        subset = _subset(problem.data, keep)
        sub = widened(Problem(subset, model=problem.model, fix=problem.fixed))
        table = chi2(sub, np.stack([U, V], axis=1)).reshape(per_axis, per_axis)
        profile += table.min(axis=1)
        best_v.append(v[np.argmin(table, axis=1)])
    interior = np.r_[True, profile[1:] <= profile[:-1]] & np.r_[profile[:-1] <= profile[1:], True]
    order = [i for i in np.argsort(profile) if interior[i]][:polish]
    results = []
    for i in order:
        z0 = np.empty(problem.k)
        z0[e] = u[i]
        for slot, label in enumerate(labels):
            z0[problem.names.index(f"a[{label}]")] = best_v[slot][i]
        solution = minimize(lambda z: float(chi2(problem, z)[0]), z0, method="Nelder-Mead",
                            options={"xatol": 1e-11, "fatol": 1e-14, "maxiter": 20000, "maxfev": 20000,
                                     "adaptive": True})
        results.append((float(solution.fun), solution.x))
    return min(results, key=lambda pair: pair[0])


def _subset(dataset, keep):
    import dataclasses

    arrays = {field: getattr(dataset, field)[keep] for field in ("N", "mu", "nu", "series", "fluid", "source", "line")}
    if dataset.mu_err is not None:
        arrays["mu_err"] = dataset.mu_err[keep]
    return dataclasses.replace(dataset, **arrays)
