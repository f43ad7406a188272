"""The posterior of the curve mu(N): its median and central band at each concentration, from the draws.

Each of a set of draws (evenly spaced through all chains) gives a curve mu(N; theta) through
the fit's compiled kernel; the band at each N is the spread of those curves. This is the
posterior predictive of the model's mean stress ratio; the measurement noise is not added,
since mu_err is known only at the data points.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..fit._sensitivity import along, label_groups

__all__ = ["DRAWS", "Band", "predictive"]

DRAWS = 400
"""Curves per band: the 5 % and 95 % quantiles of 400 draws are known to about 0.01 of the band's width."""


@dataclasses.dataclass(frozen=True)
class Band:
    """mu(N)'s posterior median and central band (``level``, e.g. 0.9: from the 5 % to the 95 % quantile).

    ``labels`` maps each per-label parameter to its label here, ``columns`` to the data column
    the labels are read from.
    """

    nu: float
    labels: dict
    columns: dict
    N: np.ndarray
    median: np.ndarray
    low: np.ndarray
    high: np.ndarray
    level: float

    def to_dict(self) -> dict:
        """The band as JSON values: nu, labels, level, and N, median, low and high as lists."""
        return {"nu": self.nu, "labels": self.labels, "level": self.level,
                **{name: getattr(self, name).tolist() for name in ("N", "median", "low", "high")}}


def predictive(posterior, N, groups=None, level: float = 0.9, draws: int = DRAWS) -> tuple:
    """The posterior median and ``level`` band of mu along ``N``, one `Band` per concentration and labels.

    **Arguments:** a `Posterior`; ``N``, a 1-D grid; ``groups``, the (nu, labels) pairs to draw
    (default: every distinct one in the data, ``labels`` mapping each per-label parameter to
    its label); ``level`` in (0, 1); ``draws``, how many of the posterior's draws make the
    curves.

    **Returns:** a tuple of `Band`.
    """
    if not 0 < level < 1:
        raise ValueError(f"level must lie in (0, 1), not {level!r}")
    problem = posterior.problem
    flat = posterior.unconstrained.reshape(-1, len(posterior.names))
    take = np.unique(np.linspace(0, len(flat) - 1, min(draws, len(flat))).round().astype(int))
    Z = flat[take]
    N = np.asarray(N, np.float64)
    tails = [(1 - level) / 2, 0.5, (1 + level) / 2]
    bands = []
    for nu, labels in (label_groups(problem) if groups is None else groups):
        low, median, high = np.quantile(along(problem, Z, N, nu, labels)[0], tails, axis=0)
        bands.append(Band(float(nu), dict(labels), dict(problem.per), N, median, low, high, level))
    return tuple(bands)


def _groups(problem):
    """Each distinct (nu, {per-label parameter: label}) of the data, in the order the data first give it."""
    data = problem.data
    rows = zip(data.nu.tolist(), *(getattr(data, column).tolist() for column in problem.per.values()))
    return [(row[0], dict(zip(problem.per, row[1:]))) for row in dict.fromkeys(rows)]
