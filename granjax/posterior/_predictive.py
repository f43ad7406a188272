"""The posterior of the curve mu(N): its median and central band at each concentration, from the draws.

Each of a set of draws (evenly spaced through all chains) gives a curve mu(N; theta) through
the fit's compiled kernel; the band at each N is the spread of those curves. This is the
posterior predictive of the model's mean stress ratio; the measurement noise is not added,
since mu_err is known only at the data points.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .._domain import check_parameters
from ..fit._sensitivity import along, label_groups
from ._prior import PosteriorError

__all__ = ["DRAWS", "Band", "predictive", "residuals"]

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
    Z = _spread(posterior, draws)
    N = np.asarray(N, np.float64)
    if N.ndim != 1 or N.size == 0:
        raise PosteriorError(f"predictive: N must be a 1-D grid of numbers; got shape {N.shape}")
    try:
        check_parameters(N=N)
    except ValueError as error:
        raise PosteriorError(f"predictive: {error}") from None
    for nu, labels in groups or []:
        try:
            check_parameters(nu=nu, nu_max=problem.nu_max)
        except ValueError as error:
            raise PosteriorError(f"predictive: groups: {error}") from None
        unknown = sorted(set(labels) - set(problem.per))
        if unknown:
            raise PosteriorError(f"predictive: groups: {', '.join(unknown)} is not fitted per label (per-label "
                                 f"parameters: {', '.join(problem.per) or 'none'})")
    tails = [(1 - level) / 2, 0.5, (1 + level) / 2]
    bands = []
    for nu, labels in (label_groups(problem) if groups is None else groups):
        low, median, high = np.quantile(along(problem, Z, N, nu, labels)[0], tails, axis=0)
        bands.append(Band(float(nu), dict(labels), dict(problem.per), N, median, low, high, level))
    return tuple(bands)



def residuals(posterior, points=None, draws: int = DRAWS) -> np.ndarray:
    """(mu - median)/mu_err at the data's points, the median that of mu over ``draws`` of the posterior's draws at
    each point itself: read off a grid's curve, it would be wrong between grid points far apart (data over many
    decades of N). At the points of the mask ``points`` (default: all), NaN at the others."""
    problem = posterior.problem
    data = problem.data
    Z = _spread(posterior, draws)
    chosen = np.ones(len(data.N), bool) if points is None else np.asarray(points, bool)
    out = np.full(len(data.N), np.nan)
    for nu, labels in label_groups(problem):
        mine = chosen & (data.nu == nu)
        for name, label in labels.items():
            mine &= getattr(data, problem.per[name]) == label
        if mine.any():
            median = np.median(along(problem, Z, data.N[mine], nu, labels)[0], axis=0)
            out[mine] = (data.mu[mine] - median) / data.mu_err[mine]
    return out


def _spread(posterior, draws):
    """``draws`` of the posterior's draws (unconstrained), evenly spaced through all chains."""
    if isinstance(draws, bool) or not isinstance(draws, (int, np.integer)) or draws < 1:
        raise PosteriorError(f"draws must be an integer >= 1, not {draws!r}")
    flat = posterior.unconstrained.reshape(-1, len(posterior.names))
    return flat[np.unique(np.linspace(0, len(flat) - 1, min(draws, len(flat))).round().astype(int))]
