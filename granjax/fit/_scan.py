"""The global scan: where the polish starts, so that it finds the deepest of chi^2's valleys.

chi^2 is neither smooth nor unimodal: below the onset N0 of Eq. (9) the model is clamped to
e = 0, so a point's residual is flat on one side of the parameter values where it unclamps
and a local optimizer can settle in a valley that is not the deepest. No library scans a
bounded box for the basins of a least-squares problem, so the scan is this module's:
chi^2 on a grid over the free parameters' scan ranges (`SCAN_CANDIDATES` points in the
unconstrained coordinates z, per-label copies tied together), through the batched kernel;
the grid's local minima (no higher than their neighbours along every axis,
`grid_minima`) in order of chi^2 are the seeds, after the user's start.

Per-label parameters of one column add seeds the joint grid cannot reach
(`separable_seeds`): every label's points depend only on the shared parameters and that
label's own copies, so on a grid that gives all copies one value, each label's part of
chi^2 is a table over the shared values and its own, and the shared values' profile is the
sum over the labels of each table's minimum over its own values. Each of that profile's
local minima, every label at its own best, is a seed.

A valley of chi^2 can lie between two neighbouring onsets, or beside one, narrower than any
grid. So each free coordinate a hair to either side of every point's onset is a candidate too
(`_beside_the_kinks`): with a coordinate held (the profile likelihood's inner problem), all of
them compete with the grid's minima; else, for one or two coordinates and few points
(`KINK_BUDGET`), along every line of the grid, and the lowest `KINK_SEEDS` are seeds beside
the grid's.

With more than `SCAN_POINTS` points the scan evaluates an evenly spread subset of them: the
seeds only have to fall in the right basins, and the polish runs on all the points.
"""

from __future__ import annotations

import itertools

import numpy as np

from ._kinks import kinks
from ._problem import layout

__all__ = ["RELABEL_PASSES", "SCAN_CANDIDATES", "SCAN_POINTS", "SEPARABLE_OWN", "grid_minima", "relabelled", "scan",
           "separable_seeds"]

SCAN_CANDIDATES = 1024
"""Grid points of the global scan (32 x 32 for two parameters)."""
SEPARABLE_OWN = 256
"""Points of a per-label scan along each label's own parameters (`separable_seeds`)."""
SCAN_POINTS = 1024
"""Beyond this many data points the scan evaluates an evenly spread subset of this many."""
SEPARABLE_BUDGET = 2**23
"""Rows x points of the per-label scan's table at most, down to 32 shared cells (`separable_seeds`)."""


def grid_minima(chi2):
    """Where chi^2 on a grid (one axis per coordinate) is no higher than its neighbours along every axis."""
    padded = np.pad(chi2, 1, constant_values=np.inf)
    interior = tuple(slice(1, -1) for _ in range(chi2.ndim))
    lowest = np.ones(chi2.shape, bool)
    for axis in range(chi2.ndim):
        for shift in (-1, 1):
            lowest &= chi2 <= np.roll(padded, shift, axis=axis)[interior]
    return lowest


def scan(problem, start_z, seeds, hold=None, candidates=SCAN_CANDIDATES):
    """The polish's seeds: ``start_z`` first, then the grid's deepest local minima of chi^2 (module docstring).

    **Arguments:** the `Problem`; the start in z; how many seeds at most; ``hold``, None or (j, x):
    coordinate j held at x (the profile likelihood's inner problem); the grid's size.

    **Returns:** an (m, k) array of seeds in z, m <= ``seeds``.
    """
    problem = problem.spread(SCAN_POINTS)
    held_base = None if hold is None else problem.bases[hold[0]]
    bases = [base for base in dict.fromkeys(problem.bases)
             if not (base == held_base and problem.bases.count(base) == 1)]
    ranges = dict(zip(problem.bases, problem.scan_ranges()))
    count = max(2, int(candidates ** (1 / len(bases)))) if bases else 1
    axes = [np.linspace(*ranges[base], count) for base in bases]
    grid = np.array(list(itertools.product(*axes))) if bases else np.zeros((1, 0))
    candidates = np.repeat(np.asarray(start_z, np.float64)[None], len(grid), axis=0)
    for j, base in enumerate(problem.bases):
        if base in bases:
            candidates[:, j] = grid[:, bases.index(base)]
    beside = np.zeros((0, problem.k))
    if hold is not None:
        candidates[:, hold[0]] = hold[1]
        beside = _beside_the_kinks(problem, np.asarray(start_z, np.float64), hold)
    elif not problem.per and problem.k <= 2:
        # Along each line of the grid (the whole axis, for one coordinate), the other coordinate beside each kink.
        lines = [(j, x) for j, axis in enumerate(axes) for x in axis] if problem.k == 2 else [None]
        if 2 * len(lines) * len(problem.points) ** 2 <= KINK_BUDGET:
            beside = np.concatenate([_beside_the_kinks(problem, np.asarray(start_z, np.float64), line)
                                     for line in lines])
    r, _ = problem.evaluate(np.concatenate([candidates, beside]), dense=False)
    chi2 = np.sum(r * r, axis=1)
    chi2 = np.where(np.isfinite(chi2), chi2, np.inf)
    lowest = grid_minima(chi2[:len(candidates)].reshape((count,) * len(bases))).ravel()
    order = [index for index in np.argsort(chi2[:len(candidates)]) if lowest[index] and np.isfinite(chi2[index])]
    # Beside the kinks: every candidate where a coordinate is held (the profile's few), the lowest few otherwise.
    kinked = [index for index in len(candidates) + np.argsort(chi2[len(candidates):]) if np.isfinite(chi2[index])]
    candidates = np.concatenate([candidates, beside])
    found = [np.asarray(start_z, np.float64)]
    if hold is None:
        found += separable_seeds(problem, bases, ranges)[: seeds // 2]
        kinked = kinked[:KINK_SEEDS]
    else:
        order = sorted(order + kinked, key=lambda index: chi2[index])
        kinked = []
    found += [candidates[index] for index in order[: seeds - len(found) - len(kinked)] + kinked]
    return np.array(found)


KINK_SEEDS = 2
"""Seeds of the polish from beside the points' onsets (`_beside_the_kinks`), after the grid's."""
KINK_BUDGET = 2**21
"""Candidates x points beside the kinks at most, on every line of the grid; beyond (above 128 points for two
coordinates), none: the kernel would spend more on them than on the polish."""


def _beside_the_kinks(problem, z, hold=None):
    """z with one free coordinate a hair to either side of a point's onset, for every point and free coordinate
    (all, or all but ``hold`` = (j, x), coordinate j held at x).

    Along a coordinate, a valley of chi^2 can lie between two neighbouring onsets, or beside one, narrower than
    any grid (a tenth of a standard error in ln a, for a few points near N0): each side of each kink is a
    candidate, so that the valley beside it is seen.
    """
    free = [j for j in range(problem.k) if hold is None or j != hold[0]]
    z = z.copy()
    if hold is not None:
        z[hold[0]] = hold[1]
    onsets = kinks(problem, np.repeat(z[None], len(free), axis=0), free)
    if onsets is None:
        return np.zeros((0, problem.k))
    rows = []
    for position, j in enumerate(free):
        at = onsets[position][np.isfinite(onsets[position])]
        for x in np.concatenate([at - 1e-9 * (1 + np.abs(at)), at + 1e-9 * (1 + np.abs(at))]):
            rows.append(z.copy())
            rows[-1][j] = x
    return np.array(rows).reshape(-1, problem.k)


def separable_seeds(problem, bases, ranges):
    """Seeds in which every label's parameters take their own best values, the shared ones shared (module
    docstring); none where the per-label parameters are not all of one column.

    The own axes are finer (`SEPARABLE_OWN` points) than the joint grid's, as chi^2 of one label can have
    minima a tenth of a unit of ln a apart, on either side of a point's onset.
    """
    per, own_grid = _per_label(problem, bases, ranges)
    if not per:
        return []
    shared_bases = [base for base in bases if base not in per]
    # The table costs shared cells x own cells x points: on many points, fewer shared cells (the polish
    # locates the shared values; the labels' own minima are what the grid must not miss).
    cells = min(SCAN_CANDIDATES, max(32, SEPARABLE_BUDGET // (len(own_grid) * len(problem.points))))
    shared_count = max(2, int(cells ** (1 / len(shared_bases)))) if shared_bases else 1
    shared_axes = [np.linspace(*ranges[base], shared_count) for base in shared_bases]
    shared_grid = np.array(list(itertools.product(*shared_axes))) if shared_bases else np.zeros((1, 0))
    # Rows: every shared cell with every own cell, the labels' copies all at the own cell's values.
    natural = {base: np.repeat(shared_grid[:, i], len(own_grid)) for i, base in enumerate(shared_bases)}
    natural.update({base: np.tile(own_grid[:, i], len(shared_grid)) for i, base in enumerate(per)})
    candidates = np.stack([natural[base] for base in problem.bases], axis=1)
    # Each label's part of chi^2, (shared cells, own cells, labels).
    tables = by_label(problem, per, problem.chi2_terms(candidates)).reshape(len(shared_grid), len(own_grid), -1)
    best = np.argmin(tables, axis=1).T
    profile = np.min(tables, axis=1).sum(axis=1)
    lowest = grid_minima(profile.reshape((shared_count,) * len(shared_bases))).ravel() if shared_bases \
        else np.ones(1, bool)
    seeds = []
    for cell in np.argsort(profile):
        if not (lowest[cell] and np.isfinite(profile[cell])):
            continue
        z = np.empty(problem.k)
        for base, _, start, count in layout(problem.structure):
            if base in per:  # the copies are in the order of the labels
                z[start:start + count] = own_grid[best[:, cell], per.index(base)]
            else:
                z[start] = shared_grid[cell, shared_bases.index(base)]
        seeds.append(z)
    return seeds


def _per_label(problem, bases, ranges, size=SEPARABLE_OWN):
    """The per-label parameters among ``bases`` and the grid of their own values (``size`` points over the
    scan ``ranges``); ([], None) where there are none, or they are not all of one column."""
    per = [base for base in bases if base in problem.per]
    if not per or len({problem.per[base] for base in per}) != 1:
        return [], None
    own_count = max(2, int(size ** (1 / len(per))))
    return per, np.array(list(itertools.product(*[np.linspace(*ranges[base], own_count) for base in per])))


def by_label(problem, per, squares):
    """Each label's part of chi^2, (rows, labels), from the points' squared residuals (rows, points): inf for a
    label where one of its points' squares is (a sum by a matrix product would make that inf x 0 = NaN for the
    other labels too)."""
    groups = problem.points.groups[list(problem.per).index(per[0])]
    one_hot = (groups[:, None] == np.arange(len(problem.labels[per[0]]))[None, :]).astype(np.float64)
    finite = np.isfinite(squares)
    if finite.all():
        return squares @ one_hot
    return np.where((~finite).astype(np.float64) @ one_hot > 0, np.inf, np.where(finite, squares, 0.0) @ one_hot)


RELABEL_PASSES = 5
"""At most this many rounds of `relabelled` after a polish: each lowers chi^2, so this ends."""
RELABEL_BUDGET = 2**20
"""Rows x points of `relabelled`'s table at most (one call of ``Problem.chi2_terms``)."""
RELABEL_OWN, RELABEL_BUDGET_ONE = 1024, 2**18
"""`relabelled`'s grid points along one per-label parameter at most, and its rows x points at most there: a label
of a few points has valleys between the creases where its points cross their onsets as narrow as a hundredth of a
unit of ln a, and the table of many labels' points, evaluated at every inner minimum of a profile, would cost more
than the profile's polish."""
REFINED_CELLS, REFINED_POINTS = 4, 9
"""`relabelled` looks again around each label's `REFINED_CELLS` lowest points of its grid, on a grid of
`REFINED_POINTS` points across two cells along each per-label parameter."""


def relabelled(problem, z, spread=1e-6):
    """z with the copies of every label whose own part of chi^2, the shared values held at z's, is lower at
    another point of the per-label grid than at z by more than ``spread``; None where none is.

    With the shared values held the labels are independent: each label's part of chi^2 over its own values is
    one small table, and a label whose polish ended in a valley that is not its deepest one is seen in it (the
    shared values the polish found are not those of the grid that seeded it). The grid has up to `RELABEL_OWN`
    points along one per-label parameter (`SEPARABLE_OWN` along each of two), as far as `RELABEL_BUDGET_ONE`
    (`RELABEL_BUDGET`) allows, and at least `SEPARABLE_OWN` in all: a label's deepest valley can be narrower than
    a cell of the seeds' grid.
    Where a label's points cross their onsets close together its chi^2 is creased into valleys narrower than a
    cell even along one parameter: around each label's lowest points of the grid a finer one looks again
    (`REFINED_CELLS`, `REFINED_POINTS`).
    """
    budget, most = (RELABEL_BUDGET_ONE, RELABEL_OWN) if len(problem.per) == 1 else (RELABEL_BUDGET, SEPARABLE_OWN ** 2)
    size = min(most, max(SEPARABLE_OWN, budget // len(problem.points)))
    per, own_grid = _per_label(problem, dict.fromkeys(problem.bases), dict(zip(problem.bases, problem.scan_ranges())),
                               size)
    if not per:
        return None
    z = np.asarray(z, np.float64)
    labels = len(problem.labels[per[0]])
    coarse = _squares(problem, per, z, own_grid)
    # The finer rows give each label values of its own, (rows, labels, per): the labels are independent.
    finer = _finer(own_grid, per, labels, coarse)
    own = np.concatenate([np.repeat(own_grid[:, None, :], labels, axis=1), finer])
    tables = np.concatenate([coarse, _squares(problem, per, z, finer)[1:]])
    best = np.argmin(tables[1:], axis=0)
    lower = tables[1:][best, np.arange(labels)] < tables[0] - spread * (1 + tables[0])
    if not lower.any():
        return None
    moved = z.copy()
    for base, _, start, count in layout(problem.structure):
        if base in per:
            moved[start:start + count] = np.where(lower, own[best, np.arange(labels), per.index(base)],
                                                  moved[start:start + count])
    return moved


def _squares(problem, per, z, own):
    """Each label's part of chi^2 at z, then with its copies at each row of ``own``: (1 + rows, labels). ``own``
    is (rows, per) values shared by every label, or (rows, labels, per) values of each label's own."""
    own = np.asarray(own)
    labels = len(problem.labels[per[0]])
    own = np.repeat(own[:, None, :], labels, axis=1) if own.ndim == 2 else own
    candidates = np.repeat(z[None], len(own) + 1, axis=0)
    for base, _, start, count in layout(problem.structure):
        if base in per:
            candidates[1:, start:start + count] = own[:, :, per.index(base)]
    with np.errstate(over="ignore", invalid="ignore"):
        return by_label(problem, per, problem.chi2_terms(candidates))


def _finer(own_grid, per, labels, tables):
    """For each label, a grid of `REFINED_POINTS` points along each per-label parameter across the two cells
    beside each of its `REFINED_CELLS` lowest points in ``tables`` (its part of chi^2 on ``own_grid``, with the
    row of the start first): (rows, labels, per)."""
    spacing = np.array([np.ptp(own_grid[:, i]) / max(len(np.unique(own_grid[:, i])) - 1, 1) for i in range(len(per))])
    steps = np.array(list(itertools.product(*[np.linspace(-1, 1, REFINED_POINTS)] * len(per)))) * spacing
    lowest = np.argsort(tables[1:], axis=0)[:REFINED_CELLS]  # (cells, labels)
    around = own_grid[lowest]  # (cells, labels, per)
    return (around[:, None, :, :] + steps[None, :, None, :]).reshape(-1, labels, len(per))
