"""Priors on the model's parameters, in natural units, and the rule that gives each free parameter its own.

The default prior is the issue's: eps uniform on (0, 1), and ln a uniform on
[ln 1e-3, ln 1e3] (a log-uniform a: no preferred scale over six decades). A parameter of
another closure with no default of its own gets the same kind of prior from its range: uniform
on a bounded range, log-uniform over its scan range on a half line. Every prior here is proper,
so the posterior is proper whatever the data leave undetermined (an a that only a bound limits,
say: the profile likelihood then has no interval, the posterior still has quantiles).

A prior is any object with ``log_density(theta, xp)`` (traced with ``xp = jax.numpy``, on the
host with NumPy; -inf outside its support), ``support`` (low, high) and ``describe()`` (a dict
for the record). `Uniform`, `LogUniform` and `Normal` are such objects; they are frozen and
hashable, so that equal priors share one compiled sampler.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping

import numpy as np

__all__ = ["DEFAULT_PRIORS", "LogUniform", "Normal", "PosteriorError", "Uniform", "default_prior", "resolve"]


class PosteriorError(ValueError):
    """A posterior that cannot be set up: a bad prior, sampler setting or data set."""


@dataclasses.dataclass(frozen=True)
class Uniform:
    """theta uniform on [low, high]: density 1/(high - low) there, zero outside."""

    low: float
    high: float

    def __post_init__(self):
        _check_bounds(self, self.low, self.high)

    @property
    def support(self) -> tuple[float, float]:
        return (self.low, self.high)

    def log_density(self, theta, xp=np):
        inside = (theta >= self.low) & (theta <= self.high)
        return xp.where(inside, -math.log(self.high - self.low), -math.inf)

    def describe(self) -> dict:
        return {"distribution": "uniform", "low": self.low, "high": self.high}


@dataclasses.dataclass(frozen=True)
class LogUniform:
    """ln theta uniform on [ln low, ln high] (0 < low < high): density 1/(theta ln(high/low)) there."""

    low: float
    high: float

    def __post_init__(self):
        _check_bounds(self, self.low, self.high)
        if not self.low > 0:
            raise PosteriorError(f"LogUniform needs 0 < low, not low = {self.low!r}")

    @property
    def support(self) -> tuple[float, float]:
        return (self.low, self.high)

    def log_density(self, theta, xp=np):
        inside = (theta >= self.low) & (theta <= self.high)
        # The log of a placeholder outside, so that no NaN reaches the gradient through the unused branch.
        return xp.where(inside, -xp.log(xp.where(inside, theta, 1.0)) - math.log(math.log(self.high / self.low)),
                        -math.inf)

    def describe(self) -> dict:
        return {"distribution": "log-uniform", "low": self.low, "high": self.high}


@dataclasses.dataclass(frozen=True)
class Normal:
    """theta normal with mean ``mean`` and standard deviation ``std``, cut to the parameter's range.

    The cut changes the normalisation only, which the posterior does not depend on.
    """

    mean: float
    std: float

    def __post_init__(self):
        if not (math.isfinite(self.mean) and math.isfinite(self.std) and self.std > 0):
            raise PosteriorError(f"Normal needs a finite mean and std > 0, not ({self.mean!r}, {self.std!r})")

    @property
    def support(self) -> tuple[float, float]:
        return (-math.inf, math.inf)

    def log_density(self, theta, xp=np):
        return -0.5 * ((theta - self.mean) / self.std) ** 2 - math.log(self.std * math.sqrt(2 * math.pi))

    def describe(self) -> dict:
        return {"distribution": "normal", "mean": self.mean, "std": self.std}


def _check_bounds(prior, low, high):
    if not (isinstance(low, (int, float)) and isinstance(high, (int, float))
            and math.isfinite(low) and math.isfinite(high) and low < high):
        raise PosteriorError(f"{type(prior).__name__} needs finite low < high, not ({low!r}, {high!r})")


DEFAULT_PRIORS = {"eps": Uniform(0.0, 1.0), "a": LogUniform(1e-3, 1e3)}
"""The default priors of the paper's parameters: eps uniform on (0, 1), ln a uniform on [ln 1e-3, ln 1e3]."""


def default_prior(parameter) -> object:
    """The prior of a model parameter (a `granjax.fit.ModelParameter`) when none is given.

    `DEFAULT_PRIORS` by name; otherwise uniform on a bounded range, and log-uniform over the
    scan range (the range the fit's global scan searches) on a half line (low, inf) with
    low = 0.
    """
    if parameter.name in DEFAULT_PRIORS:
        return DEFAULT_PRIORS[parameter.name]
    if math.isfinite(parameter.low) and math.isfinite(parameter.high):
        return Uniform(parameter.low, parameter.high)
    if parameter.low == 0 and math.isinf(parameter.high):
        return LogUniform(*parameter.scan)
    raise PosteriorError(f"no default prior for {parameter.name} on ({parameter.low:g}, {parameter.high:g}): "
                         "give one in priors")


def resolve(problem, priors: Mapping | None = None) -> tuple:
    """One prior per free parameter of ``problem``, in the order of ``problem.names``.

    **Arguments:** the `granjax.fit.Problem`; ``priors``, {name: prior} by model parameter
    (``"a"``: every per-label copy of a gets it) or by free parameter (``"a[water]"``: that
    copy alone, before the parameter's); the others take `default_prior`.

    **Returns:** a tuple of priors.

    **Raises:** `PosteriorError` for a name that is not a free parameter, or a prior with no
    mass inside the parameter's range.
    """
    if priors is not None and not isinstance(priors, Mapping):
        raise PosteriorError(f"priors must be a mapping {{name: prior}}, e.g. {{'a': granjax.posterior.LogUniform(1.0, "
                             f"100.0)}}; got {type(priors).__name__}")
    priors = dict(priors or {})
    known = set(problem.names) | set(problem.bases)
    unknown = sorted(set(priors) - known)
    if unknown:
        fixed = [name for name in unknown if name in problem.fixed]
        why = f" ({', '.join(fixed)} fixed)" if fixed else ""
        raise PosteriorError(f"priors: {', '.join(unknown)} not a free parameter{why}; the free parameters are "
                             f"{', '.join(problem.names)}")
    chosen = []
    for name, base, transform in zip(problem.names, problem.bases, problem.transforms):
        prior = priors.get(name, priors.get(base)) or default_prior(problem.model.parameter(base))
        for method in ("log_density", "describe"):
            if not callable(getattr(prior, method, None)):
                raise PosteriorError(f"priors: the prior of {name} has no {method}() (see granjax.posterior.Uniform)")
        try:
            low, high = (float(end) for end in prior.support)
        except (AttributeError, TypeError, ValueError):
            raise PosteriorError(f"priors: the prior of {name} has no support (low, high) (see "
                                 "granjax.posterior.Uniform)") from None
        if not (low < transform.high and high > transform.low):
            raise PosteriorError(f"priors: the prior of {name} on [{low:g}, {high:g}] has no mass inside the "
                                 f"range ({transform.low:g}, {transform.high:g}) of {name}")
        chosen.append(prior)
    return tuple(chosen)
