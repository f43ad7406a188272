"""Sensitivities of mu to the parameters, at the data and along curves of N, from the fit's Jacobian.

d mu/d theta comes from the same kernel as the fit (forward-mode derivatives through the
implicit inverse of Eq. 9), in natural units. At the data points it is the fit's own
Jacobian; along a grid of N it is the kernel evaluated there, which also gives the model's
curves for the figures. Everything is returned as arrays.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ._problem import Points
from ._scan import SCAN_POINTS

__all__ = ["Curve", "Sensitivities", "along", "curves", "label_groups", "sensitivities"]


@dataclasses.dataclass(frozen=True)
class Curve:
    """mu(N) and d mu/d theta (columns in the order of ``names``) at one concentration and set of labels."""

    nu: float
    labels: dict
    N: np.ndarray
    mu: np.ndarray
    dmu: np.ndarray


@dataclasses.dataclass(frozen=True)
class Sensitivities:
    """d mu/d theta at the fitted parameters: at every data point, and along each curve."""

    names: tuple
    N: np.ndarray
    nu: np.ndarray
    mu: np.ndarray
    dmu: np.ndarray
    curves: tuple

    def of(self, name) -> np.ndarray:
        """The column of d mu/d ``name`` at the data points."""
        return self.dmu[:, self.names.index(name)]


def curves(problem, values, N, groups=None) -> tuple:
    """mu(N) and d mu/d theta along ``N`` at the fitted ``values``, one `Curve` per concentration and labels.

    **Arguments:** the fit's `Problem`; ``values`` {name: value} of its free parameters; ``N``
    a 1-D grid; ``groups``: the (nu, labels) pairs to draw, by default every distinct one in
    the data, ``labels`` mapping each per-label parameter to its label.
    """
    if groups is None:
        groups = label_groups(problem)
    z = problem.unconstrained([values[name] for name in problem.names])
    scale = problem.derivative(z)
    N = np.asarray(N, np.float64)
    if not groups:
        return ()
    # Every curve in one evaluation: `along` packs them into as few kernel calls as their points fill.
    count = len(N)
    mu, dmu_dz = along(problem, z[None], np.tile(N, len(groups)), np.repeat([nu for nu, _ in groups], count),
                       [labels for _, labels in groups], repeat=count)
    # On a bound to the last digit (eps = 1 exactly, a fit that stopped there) d theta/dz is 0, and d mu/d theta is
    # not finite: NaN, as the fit's own Jacobian there, whose problems say so.
    with np.errstate(divide="ignore", invalid="ignore"):
        return tuple(Curve(float(nu), dict(labels), N, mu[0, k * count:(k + 1) * count],
                           dmu_dz[0, k * count:(k + 1) * count] / scale[None, :])
                     for k, (nu, labels) in enumerate(groups))


def along(problem, Z, N, nu, labels, repeat=None):
    """mu along the grid ``N`` at concentration ``nu`` and ``labels``, and d mu/dz, for each row of ``Z``.

    Through the fit's kernel, with mu = 0 and unit weights (its residuals are then mu itself),
    in chunks of the smallest compiled length the fit has (that of its scan's subset, `SCAN_POINTS`
    points): a kernel compiled for a million points would cost as much for each chunk of a grid.
    ``nu`` is a number or an array of N's shape. ``labels`` is one mapping {parameter: label}, or,
    with ``repeat``, a list of them, each for ``repeat`` consecutive points of N.

    **Returns:** arrays (m, len(N)) and (m, len(N), k).
    """
    N = np.asarray(N, np.float64)
    nu = np.broadcast_to(np.asarray(nu, np.float64), N.shape)
    evaluator = problem.spread(SCAN_POINTS)
    size = evaluator.size
    labels = [labels] if repeat is None else labels
    repeat = len(N) if repeat is None else repeat
    index = tuple(np.repeat([_label_index(problem, name, each) for each in labels], repeat).astype(np.int32)
                  for name in problem.per)
    mu, dmu = [], []
    for start in range(0, len(N), size):
        part = slice(start, start + size)
        count = len(N[part])
        points = Points(N[part], nu[part], np.zeros(count), np.ones(count),
                        tuple(group[part] for group in index))
        r, J = evaluator.evaluate(Z, points)
        mu.append(r)
        dmu.append(J)
    return np.concatenate(mu, axis=1), np.concatenate(dmu, axis=1)


def _label_index(problem, name, labels):
    """The index of ``labels[name]`` among the fit's labels of per-label parameter ``name``; ValueError if absent."""
    if name not in (labels or {}):
        raise ValueError(f"{name} is fitted per label of {problem.per[name]!r}: give labels={{{name!r}: ...}}, one "
                         f"of {', '.join(map(repr, problem.labels[name]))}")
    if labels[name] not in problem.labels[name]:
        raise ValueError(f"labels: {name} has no fitted value for {labels[name]!r}; the fit's labels are "
                         f"{', '.join(map(repr, problem.labels[name]))}")
    return problem.labels[name].index(labels[name])


def label_groups(problem):
    """The distinct (nu, {per-label parameter: label}) of the data's points, in the order they first appear."""
    data = problem.data
    keys = [data.nu] + [getattr(data, column) for column in problem.per.values()]
    # Each point's key as one integer (its columns' codes combined), so that a million points take no Python loop.
    uniques, codes = zip(*(np.unique(key, return_inverse=True) for key in keys))
    _, first = np.unique(np.ravel_multi_index(codes, [len(u) for u in uniques]), return_index=True)
    return [(float(data.nu[row]), {name: str(getattr(data, column)[row]) for name, column in problem.per.items()})
            for row in np.sort(first)]


def sensitivities(result, N=None, points_per_curve: int = 200) -> Sensitivities:
    """d mu/d theta at the fitted parameters, at every data point and along a fine N grid.

    **Arguments:** a `FitResult`; ``N``, the grid (default: ``points_per_curve`` points over
    the data's N range widened by a factor 3 each way). The curves are drawn at each
    concentration (and set of per-parameter labels) in the data.
    """
    problem = result.search.problem
    data = problem.data
    sigma = 1 / problem.points.inverse_sigma
    mu = data.mu - result.residuals * sigma
    dmu = result.search.jacobian * sigma[:, None]
    grid = np.geomspace(data.N.min() / 3, data.N.max() * 3, points_per_curve) if N is None else N
    return Sensitivities(problem.names, data.N, data.nu, mu, dmu, curves(problem, result.values, grid))
