"""The fitted curve mu(N) and its standard error by the delta method (lmfit's ``eval_uncertainty``).

To first order in the parameters, var mu(N) = g^T C g, with g = d mu/d theta the exact
Jacobian of mu in the free parameters at the optimum (forward mode through the implicit
inverse of Eq. 9, from the fit's own kernel, `granjax.fit._sensitivity.along`) and C the
fit's covariance (absolute with ``mu_err``, scaled by the reduced chi^2 otherwise).

The first order is what it is: below the onset N0 mu is clamped (e = 0) and g = 0, so the
band there is zero width, although N0 itself moves with the parameters; and at N near N0,
where mu has a kink, the linearisation fails. Elsewhere it holds while the standard errors
are small against the scale on which mu bends.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .._domain import check_parameters
from ._errors import FitError
from ._sensitivity import Curve, along
from ._statistics import NORMAL_95

__all__ = ["Prediction", "predicted", "prediction"]


@dataclasses.dataclass(frozen=True)
class Prediction:
    """mu(N) at the fit, its delta-method standard error, and d mu/d theta (columns in the order of ``names``).

    ``std`` is None where the fit has no covariance (a singular J^T W J, or unit weights
    with no degrees of freedom). `band` gives the curve +- a multiple of ``std``.
    """

    names: tuple
    N: np.ndarray
    nu: np.ndarray
    labels: dict
    mu: np.ndarray
    std: np.ndarray | None
    jacobian: np.ndarray

    def band(self, z: float = NORMAL_95):
        """(low, high) = mu -+ z std; the default z gives a 95 % band of a normal error."""
        if self.std is None:
            raise ValueError("the fit has no covariance, so its curve has no standard error")
        return self.mu - z * self.std, self.mu + z * self.std


def prediction(result, N, nu, labels=None) -> Prediction:
    """mu(N, nu) at the fitted parameters and its standard error sqrt(g^T C g) (module docstring).

    **Arguments:**
    - ``result``: a `FitResult`; its model, fixed values and per-label parameters are used as
      fitted (a fixed parameter has no column in g and adds no uncertainty).
    - ``N``: Bagnold numbers, a 1-D array (or a number); ``nu``: the concentration, a number or
      an array of N's shape.
    - ``labels``: {parameter: label} for each parameter fitted per label (``result.per``), e.g.
      {"a": "water"}: the curve of that label's values.

    **Returns:** a `Prediction`, arrays along N.

    **Raises:** `FitError` (a ValueError) for a missing or unknown label, an N that is not 1-D or is empty, a nu of
    another shape than N's, or a value outside its range (N in [0, inf), nu in (0, nu_max)).
    """
    problem = result.search.problem
    labels = dict(labels or {})
    unknown = sorted(set(labels) - set(problem.per))
    if unknown:
        raise FitError(f"labels: {', '.join(unknown)} is not fitted per label (per-label parameters: "
                         f"{', '.join(problem.per) or 'none'})")
    N, nu_given = np.asarray(N, np.float64), np.asarray(nu, np.float64)
    if N.ndim > 1 or nu_given.ndim and nu_given.shape != np.atleast_1d(N).shape:
        raise FitError(f"prediction: N must be a number or a 1-D array, and nu a number or an array of N's shape; got "
                       f"N of shape {N.shape} and nu of shape {nu_given.shape} (N.ravel() makes a 1-D array)")
    N = np.atleast_1d(N)
    if N.size == 0:
        raise FitError("prediction: N holds no values")
    try:
        check_parameters(N=N, nu=nu_given, nu_max=result.nu_max)
    except ValueError as error:
        raise FitError(f"prediction: {error}") from None
    z = problem.unconstrained([result.values[name] for name in problem.names])
    mu, dmu_dz = along(problem, z[None], N, nu, labels)
    nu = np.broadcast_to(np.asarray(nu, np.float64), N.shape).copy()
    with np.errstate(divide="ignore", invalid="ignore"):  # NaN on a bound to the last digit, as `curves` gives
        return predicted(result, Curve(nu, labels, N, mu[0], dmu_dz[0] / problem.derivative(z)[None, :]))


def predicted(result, curve) -> Prediction:
    """The `Prediction` along a `Curve` of `granjax.fit.curves` at the fit's values: its mu and g, no new evaluation."""
    std = None
    if result.covariance is not None:
        # g^T C g per point; clipped at 0 against rounding where g is 0 (below N0).
        std = np.sqrt(np.maximum(np.einsum("ni,ij,nj->n", curve.dmu, result.covariance, curve.dmu), 0.0))
    nu = np.broadcast_to(np.asarray(curve.nu, np.float64), curve.N.shape).copy()
    return Prediction(result.search.problem.names, curve.N, nu, dict(curve.labels), curve.mu, std, curve.dmu)
