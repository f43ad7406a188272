"""The log posterior density in the fit's unconstrained coordinates z, built on the fit's own `Problem`.

With Gaussian errors mu_err (absolute weights) the likelihood is exp(-chi^2/2), chi^2 the sum
of the fit's weighted residuals r_i = (mu(N_i; theta) - mu_i)/sigma_i. The sampler moves in z,
where each parameter's range is the real line (`granjax.fit.Transform`: logit for eps, log for
a), so the density carries the Jacobian of theta(z):

    ln p(z | data) = -chi^2(theta(z))/2 + sum_j ln pi_j(theta_j(z)) + sum_j ln |d theta_j / d z_j|

up to a constant. For the default prior that is, in (logit eps, ln a): -chi^2/2 + ln[eps (1 - eps)]
on the prior's box, -inf outside it. Where the model cannot be evaluated the density is -inf.
"""

from __future__ import annotations

import dataclasses
import math

import jax.numpy as jnp
import numpy as np

from ._prior import PosteriorError, resolve

__all__ = ["LogDensity", "log_density"]


@dataclasses.dataclass(frozen=True, eq=False)
class LogDensity:
    """ln p(z | data) of one `granjax.fit.Problem` under one prior per free parameter.

    ``density(z)`` is traced (jit, grad, vmap); ``density(z, points)`` evaluates the same
    density at other points of the data's shape, which is how one compiled sampler serves
    every data set of that shape. ``on_host(Z)`` evaluates a batch on the host through the
    fit's compiled kernel. ``key`` is what the density depends on besides the points: the
    problem's structure and the priors.
    """

    problem: object
    priors: tuple

    @property
    def key(self):
        return (self.problem.structure, self.priors)

    @property
    def names(self) -> tuple:
        return self.problem.names

    def __call__(self, z, points=None):
        r = self.problem.residuals(z, points)
        value = -0.5 * (r @ r)
        for j, (prior, transform) in enumerate(zip(self.priors, self.problem.transforms)):
            value = value + prior.log_density(transform.to_natural(z[j], jnp), jnp) + transform.log_derivative(z[j], jnp)
        return jnp.where(jnp.isfinite(value), value, -jnp.inf)

    def on_host(self, Z) -> np.ndarray:
        """ln p at each row of the (m, k) array ``Z``, on the host (float64, -inf where not finite)."""
        Z = np.atleast_2d(np.asarray(Z, np.float64))
        r, _ = self.problem.evaluate(Z)
        value = -0.5 * np.sum(r * r, axis=1)
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            for j in range(Z.shape[1]):
                value = value + self._host_term(j, Z[:, j])
        return np.where(np.isfinite(value), value, -math.inf)

    def _host_term(self, j, z):
        """ln pi_j(theta_j(z)) + ln |d theta_j / d z| on the host: coordinate j's prior and Jacobian terms."""
        prior, transform = self.priors[j], self.problem.transforms[j]
        return prior.log_density(transform.to_natural(z, np), np) + transform.log_derivative(z, np)


def log_density(problem, priors=None) -> LogDensity:
    """The log posterior density of ``problem``'s free parameters in its unconstrained coordinates.

    **Arguments:** a `granjax.fit.Problem` whose data have ``mu_err``; ``priors``, {name:
    prior} by model or free parameter name (default `granjax.posterior.DEFAULT_PRIORS`, see
    `granjax.posterior.resolve`).

    **Returns:** a `LogDensity`: ``density(z)`` is ln p(z | data) up to a constant, traced.

    **Raises:** `PosteriorError` for data without ``mu_err`` (unit weights give no likelihood:
    the scale of the errors would be one more unknown) or a bad prior.
    """
    if not problem.absolute_sigma:
        raise PosteriorError(f"{problem.data.path}: no mu_err column; the posterior needs the measurement error "
                             "of each mu (one standard deviation, > 0), from which its likelihood is built")
    return LogDensity(problem, resolve(problem, priors))
