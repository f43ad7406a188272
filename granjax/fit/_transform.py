"""Each parameter's open interval mapped onto the real line, where the optimizer works."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

__all__ = ["Transform"]


@dataclasses.dataclass(frozen=True)
class Transform:
    """The map of a parameter's open interval (low, high) onto the real line, its inverse and derivative.

    (0, 1) and any finite (low, high): a scaled logistic, z = logit((theta - low)/(high - low)).
    (low, inf): z = ln(theta - low). (-inf, inf): the identity. The functions take ``xp``,
    NumPy on the host and jax.numpy in traced code, so that both use the same formulas.
    """

    low: float
    high: float

    def to_natural(self, z, xp=np):
        if math.isfinite(self.low) and math.isfinite(self.high):
            with np.errstate(over="ignore"):  # exp(-z) = inf below float64's range is theta = low, as it should be
                return self.low + (self.high - self.low) / (1 + xp.exp(-z))
        if math.isfinite(self.low):
            return self.low + xp.exp(z)
        if math.isfinite(self.high):
            return self.high - xp.exp(-z)
        return z

    def to_unconstrained(self, theta, xp=np):
        if math.isfinite(self.low) and math.isfinite(self.high):
            fraction = (theta - self.low) / (self.high - self.low)
            # log1p keeps its digits as theta -> high (eps -> 1); the ends themselves map to -inf and +inf.
            with np.errstate(divide="ignore"):
                return xp.log(fraction) - xp.log1p(-fraction)
        if math.isfinite(self.low):
            return xp.log(theta - self.low)
        if math.isfinite(self.high):
            return -xp.log(self.high - theta)
        return theta

    def derivative(self, z, xp=np):
        """d theta / dz."""
        if math.isfinite(self.low) and math.isfinite(self.high):
            logistic = 1 / (1 + xp.exp(-z))
            return (self.high - self.low) * logistic * (1 - logistic)
        if math.isfinite(self.low):
            return xp.exp(z)
        if math.isfinite(self.high):
            return xp.exp(-z)
        return xp.ones_like(z)

    def log_derivative(self, z, xp=np):
        """ln(d theta / dz), formed without underflow: the Jacobian term of a density in z."""
        if math.isfinite(self.low) and math.isfinite(self.high):
            # ln[(high - low) s (1 - s)] with s the logistic of z, as two softplus terms.
            return math.log(self.high - self.low) - xp.logaddexp(0.0, -z) - xp.logaddexp(0.0, z)
        if math.isfinite(self.low):
            return z
        if math.isfinite(self.high):
            return -z
        return xp.zeros_like(z)
