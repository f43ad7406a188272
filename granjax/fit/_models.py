"""The models a fit can fit: the paper's closure, the exponential law and any closure of granjax.mu, with each
model's parameters (name, range, scan range) and, for the paper's, the onset N0 where chi^2 has its kinks."""

from __future__ import annotations

import dataclasses
import math

import jax.numpy as jnp
import numpy as np

from .._bagnold import linear_concentration_from, linear_concentration_on_host
from .._closures import function_label, length_names, restitution_law, unit_length
from .._inverse import mu as stress_ratio_at
from ._errors import FitError
from ._transform import Transform

__all__ = ["A_PARAMETER", "BARNOCKI_DAVIS", "EPS_PARAMETER", "EXPONENTIAL", "MODELS", "ClosureStressRatio", "Model",
           "ModelParameter", "closure_model"]


@dataclasses.dataclass(frozen=True)
class ModelParameter:
    """One parameter of a model: its name, its range, and where the global scan looks for it.

    ``scan`` is the range (natural units) of the global scan's grid; the polish may leave it.
    ``closed`` says which ends of (low, high) the physics allows the parameter to take (eps = 1,
    the elastic limit): the optimizer works inside the open range, and an optimum that runs to
    a closed end is a constrained optimum there (`granjax.fit._bound`); one that runs to an open
    end is not an optimum.
    """

    name: str
    low: float
    high: float
    scan: tuple[float, float]
    closed: tuple[bool, bool] = (False, False)

    @property
    def transform(self) -> Transform:
        return Transform(self.low, self.high)

    @property
    def typical(self) -> float:
        """Where a fit starts by default: `TYPICAL` for eps and a, else the middle of the scan (geometric where it can)."""
        if self.name in TYPICAL:
            return TYPICAL[self.name]
        low, high = self.scan
        return math.sqrt(low * high) if low > 0 else 0.5 * (low + high)


TYPICAL = {"eps": 0.9, "a": 1.0}
"""eps and a where a fit starts by default: a dissipative but not extreme dry restitution, a = 1."""


@dataclasses.dataclass(frozen=True)
class Model:
    """A closure of the paper's chain: its parameters, and mu(N) at given parameter arrays.

    ``stress_ratio(N, nu, nu_max, **parameters)`` is traced; each parameter is a scalar or an
    array of the points' shape. ``onset``, for a model whose e is clamped to 0 below an onset
    N0 (as Eq. 9's is), gives on the host, per point, the value of one parameter at which
    that point sits on its onset, the others given: ``onset(name, N, nu, nu_max, xp=np, **others)``
    (``xp`` jax.numpy in traced code), NaN where there is none. chi^2 has a kink there; the profile likelihood looks at them.
    """

    name: str
    parameters: tuple[ModelParameter, ...]
    stress_ratio: object
    onset: object = None

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(parameter.name for parameter in self.parameters)

    def parameter(self, name) -> ModelParameter:
        return next(parameter for parameter in self.parameters if parameter.name == name)


def _barnocki_davis(N, nu, nu_max, eps, a):
    return stress_ratio_at(N, eps, a, nu, nu_max)


MACRO_VISCOUS_H = math.sqrt(15 / (1 - math.pi / 26))
"""h(0) = (15 / (2 J(0)))^(1/2) with J(0) = 1/2 - pi/52, Eq. (3): Eq. (9) at e = 0 is N0 = a lambda^(1/2) (1 + eps) h(0) / eps."""


def _barnocki_davis_onset(name, N, nu, nu_max, eps=None, a=None, xp=np):
    # N = N0 = a lambda^(1/2) (1 + eps) h(0) / eps, solved for the parameter asked for.
    concentration = linear_concentration_on_host(nu, nu_max) if xp is np else linear_concentration_from(nu, nu_max)
    scale = xp.sqrt(concentration) * MACRO_VISCOUS_H
    if name == "a":
        return N * eps / (scale * (1 + eps))
    c = a * scale
    with np.errstate(divide="ignore", invalid="ignore"):
        return xp.where(N > 2 * c, c / (N - c), np.nan)


EPS_PARAMETER = ModelParameter("eps", 0.0, 1.0, (0.01, 1 - 1e-6), closed=(False, True))


A_PARAMETER = ModelParameter("a", 0.0, math.inf, (1e-3, 1e3))


BARNOCKI_DAVIS = Model(
    "barnocki-davis",
    (
        EPS_PARAMETER,
        A_PARAMETER,
    ),
    _barnocki_davis,
    _barnocki_davis_onset,
)
"""The seed paper's model: Eq. (7), eps - e = a (1 + eps)/St, through Eqs. (6) and (9)."""


@dataclasses.dataclass(frozen=True)
class ClosureStressRatio:
    """mu(N) for one closure of `granjax.mu` (``law``, ``correlation_length``): a Model's ``stress_ratio``.

    A dataclass rather than a nested function, so that two models of the same closure are
    equal and share one compiled kernel in a process.
    """

    law: object
    correlation_length: object = None
    takes_a: bool = True

    @property
    def users(self) -> bool:
        """Whether the law or the correlation length is a user's function, which `granjax.check_closure` should vet."""
        return not isinstance(self.law, str) or self.correlation_length is not None

    def __call__(self, N, nu, nu_max, eps, a=None, **parameters):
        if not self.takes_a:
            a = jnp.ones_like(eps)  # the positional a of granjax.mu, which this closure ignores
        return stress_ratio_at(N, eps, a, nu, nu_max, law=self.law, correlation_length=self.correlation_length,
                               parameters=parameters or None)


def closure_model(law, correlation_length=None, parameters=(), name=None) -> Model:
    """A fittable `Model` for any closure that `granjax.mu` takes: a restitution law and a correlation length.

    **Arguments:**
    - ``law``: ``"barnocki-davis"``, ``"exponential"`` or a function ``law(St, eps, ...)``
      (`granjax.restitution`);
    - ``correlation_length``: None (L = d) or a function ``L(e, nu, ...)`` giving L/d >= 1;
    - ``parameters``: a `ModelParameter` (name, open range, scan range) for every parameter
      of the law and of the correlation length other than eps, a and nu;
    - ``name``: the model's name in results and comparisons (default: the law's name, with
      the correlation length's).

    eps is always a parameter; so is a, where the law or the correlation length takes it
    without a default. A parameter with a default (one that ``functools.partial`` binds by
    keyword) keeps it, unless a ModelParameter is given for it. The model has an onset (chi^2's kinks) only for the
    paper's law with L = d, Eq. 9's clamp.

    **Raises:** `FitError` for a parameter missing, unused or given twice.
    """
    try:
        law_object = restitution_law(law)
        length = unit_length if correlation_length is None else correlation_length
        if not callable(length):
            raise TypeError(f"correlation_length must be a function L(e, nu, ...), not {type(length).__name__}")
        required, optional = length_names(length)
        needed = list(dict.fromkeys([*law_object.parameters, *required]))
        # A parameter with a default (one a functools.partial binds by keyword) is fitted only if asked for.
        allowed = list(dict.fromkeys([*needed, *law_object.optional, *optional]))
    except (TypeError, ValueError) as error:
        raise FitError(str(error)) from None
    given = [p.name for p in parameters]
    takes_a = "a" in needed
    extra = [n for n in allowed if n not in ("a", "nu", "eps")]
    for problem, names in (("given twice", {n for n in given if given.count(n) > 1}),
                           ("not arguments of the law or the correlation length",
                            set(given) - set(extra)),
                           ("needed: give a ModelParameter(name, low, high, scan) for each",
                            set(n for n in needed if n in extra) - set(given))):
        if names:
            raise FitError(f"closure_model parameters {', '.join(sorted(names))}: {problem}")
    ordered = (EPS_PARAMETER, *((A_PARAMETER,) if takes_a else ()),
               *sorted(parameters, key=lambda p: extra.index(p.name)))
    if name is None:
        name = law_object.name + ("" if correlation_length is None else
                                  f"+{function_label(correlation_length)}")
    # The paper's law with L = d is Eq. 9 itself: its onset N0 is known, and with it chi^2's kinks.
    paper = law_object is restitution_law("barnocki-davis") and correlation_length is None
    return Model(name, ordered, ClosureStressRatio(law, correlation_length, takes_a),
                 _barnocki_davis_onset if paper else None)


EXPONENTIAL = closure_model("exponential")
"""e = eps exp(-a/St) (Legendre, Daniel and Guiraud 2005) through Eqs. (6) and (8): smooth, no onset."""


MODELS = {model.name: model for model in (BARNOCKI_DAVIS, EXPONENTIAL)}
"""The built-in models by name (the command lines' ``--law``)."""
