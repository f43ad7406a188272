"""The log posterior density in the sampler's coordinates w, built on the fit's own `Problem`.

With Gaussian errors mu_err (absolute weights) the likelihood is exp(-chi^2/2), chi^2 the sum
of the fit's weighted residuals r_i = (mu(N_i; theta) - mu_i)/sigma_i. The sampler moves in w,
where each parameter's prior support within its range is the real line: a scaled logistic
onto a bounded one (Stan's transform of a parameter with both bounds), the fit's own
`granjax.fit.Transform` onto a half line or the whole range (logit for eps, log for a, where
the prior has no bound of its own there). So the density carries the Jacobian of theta(w):

    ln p(w | data) = -chi^2(theta(w))/2 + sum_j ln pi_j(theta_j(w)) + sum_j ln |d theta_j / d w_j|

up to a constant. A prior's bound is then never met: where the data leave a parameter to its
prior (a log-uniform a that the points do not determine), the density falls smoothly to zero
at the bound in w, where in the fit's coordinates it would step down to -inf, and NUTS
diverges on such a step. The model is evaluated at z = the fit's coordinates of theta(w) (the same
numbers where the two transforms agree: eps under its default uniform prior). Where the
model cannot be evaluated the density is -inf.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import jax.numpy as jnp
import numpy as np

from ..fit import Transform
from ._prior import PosteriorError, resolve

__all__ = ["LogDensity", "log_density"]


@dataclasses.dataclass(frozen=True, eq=False)
class LogDensity:
    """ln p(z | data) of one `granjax.fit.Problem` under one prior per free parameter.

    ``density(w)`` is traced (jit, grad, vmap); ``density(w, points)`` evaluates the same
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

    @functools.cached_property
    def transforms(self) -> tuple:
        """Per free parameter, the map of w onto its prior's support within its range (module docstring)."""
        return tuple(Transform(max(float(prior.support[0]), fitted.low), min(float(prior.support[1]), fitted.high))
                     for prior, fitted in zip(self.priors, self.problem.transforms))

    def natural(self, W, xp=np):
        """theta at w (the last axis holds the parameters)."""
        return xp.stack([transform.to_natural(W[..., j], xp) for j, transform in enumerate(self.transforms)], -1)

    def fitted(self, W, xp=np):
        """The fit's coordinates z at w (the last axis holds the parameters), for its kernel and its curves."""
        return xp.stack([W[..., j] if sampled == fitted else fitted.to_unconstrained(sampled.to_natural(W[..., j], xp),
                                                                                      xp)
                         for j, (sampled, fitted) in enumerate(zip(self.transforms, self.problem.transforms))], -1)

    def sampled(self, Z):
        """w at the fit's coordinates z, on the host (the inverse of `fitted`)."""
        Z = np.asarray(Z, np.float64)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            return np.stack([Z[..., j] if sampled == fitted else sampled.to_unconstrained(fitted.to_natural(Z[..., j]))
                             for j, (sampled, fitted) in enumerate(zip(self.transforms, self.problem.transforms))], -1)

    def _prior_terms(self, W, xp):
        """sum_j ln pi_j(theta_j(w)) + ln |d theta_j / d w_j|."""
        return sum(prior.log_density(transform.to_natural(W[..., j], xp), xp) + transform.log_derivative(W[..., j], xp)
                   for j, (prior, transform) in enumerate(zip(self.priors, self.transforms)))

    def __call__(self, w, points=None):
        r = self.problem.residuals(self.fitted(w, jnp), points)
        value = -0.5 * (r @ r) + self._prior_terms(w, jnp)
        return jnp.where(jnp.isfinite(value), value, -jnp.inf)

    def on_host(self, W) -> np.ndarray:
        """ln p at each row of the (m, k) array ``W``, on the host (float64, -inf where not finite)."""
        W = np.atleast_2d(np.asarray(W, np.float64))
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            r, _ = self.problem.evaluate(self.fitted(W))
            value = -0.5 * np.sum(r * r, axis=1) + self._prior_terms(W, np)
        return np.where(np.isfinite(value), value, -math.inf)


def log_density(problem, priors=None) -> LogDensity:
    """The log posterior density of ``problem``'s free parameters in the sampler's coordinates w.

    **Arguments:** a `granjax.fit.Problem` whose data have ``mu_err``; ``priors``, {name:
    prior} by model or free parameter name (default `granjax.posterior.DEFAULT_PRIORS`, see
    `granjax.posterior.resolve`).

    **Returns:** a `LogDensity`: ``density(w)`` is ln p(w | data) up to a constant, traced.

    **Raises:** `PosteriorError` for data without ``mu_err`` (unit weights give no likelihood:
    the scale of the errors would be one more unknown) or a bad prior.
    """
    if not problem.absolute_sigma:
        raise PosteriorError(f"{problem.data.path}: no mu_err column; the posterior needs the measurement error "
                             "of each mu (one standard deviation, > 0), from which its likelihood is built")
    return LogDensity(problem, resolve(problem, priors))
