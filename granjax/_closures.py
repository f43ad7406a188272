"""Closures beyond the paper's: other restitution laws and a correlation length, with the same exact inverse.

The paper closes its chain with two simplifications that it names itself: the
Barnocki-Davis law, Eq. (7), for how the fluid lowers the restitution coefficient, and a
correlation length L = d in the energy balance, Eq. (4). Here both are arguments.

With L in place of d in Eq. (4), the balance gives T = 2 J d L shear_rate^2 / (15 (1 - e^2)),
and Eq. (8) with this T, and St = rho_p d T^(1/2) / eta (the constant absorbed in a, as in
the paper), reads

    N = lambda^(1/2) St h(e) (d/L)^(1/2),   h(e) = [15 (1 - e^2) / (2 J(e))]^(1/2),
    mu = mu_Eq6(e) (d/L)^(1/2),

where e = e(St) is the restitution law. With L = d and the Barnocki-Davis law this is
Eq. (9) and Eq. (6); that default is computed by the paper's own solver
(``granjax._solver``), bit for bit.

The laws (`LAWS`), each giving e and 1 - e from St without cancellation:
- ``"barnocki-davis"``, Eq. (7): eps - e = a (1 + eps) / St, e clamped to 0 below the onset;
- ``"exponential"`` (Legendre, Daniel and Guiraud 2005, Phys. Fluids 17, 097105):
  e = eps exp(-a/St). N rises from 0 to infinity on (0, eps); there is no clamp, and
  e -> 0 smoothly as N -> 0. With u = a/St, 1 - e = (1 - eps) - eps expm1(-u), exact as
  e -> eps = 1;
- a function of the user's own, ``law(St, eps, ...)`` returning e (see `restitution_law`).

The inverse. For every closure the unknown is the one the paper's solver uses
(``granjax._solver``), here H = h(e) (d/L)^(1/2) = N / (lambda^(1/2) St), bounded by
0 < H <= h(0) because h falls with e and L/d >= 1. With s = lambda^(1/2) / N, so that
1/St = s H, the law gives e, 1 - e and (1 - e)/H from H, and the root of

    f(H) = H - ((1 - e)/H) g(e) / (L/d),   g(e) = h(e)^2 / (1 - e),

is H^2 = (1 - e) g / (L/d), which is the closure's N(St) = N. Writing (1 - e)/H in closed
form ((1 - eps)/H + a (1 + eps) s for Eq. 7) keeps f exact where 1 - e underflows
(eps = 1, N -> infinity), as the paper's solver does. f(h(0)) >= 0 and f < 0 as H -> 0:
Newton steps run inside that bracket, bisecting where a step leaves it, until a step is
below `CONVERGED_STEP` relative. The iteration is never differentiated: the root carries
the implicit-function rule dH = -(df/dtheta) dtheta / (df/dH), and e, 1 - e and mu follow
from H by ordinary derivatives of the law. So every closure gets the same jit, vmap,
grad, jacfwd, jacrev and hessian as the paper's model. At the root
(1 - e)^(1/2) (d/L)^(1/2) = H / g^(1/2), so mu = M(e) H / g^(1/2) (M = mu_Eq6 / (1 - e)^(1/2))
never forms the vanishing 1 - e either.

Conditioning. e = eps exp(-u), u = a/St, turns a relative error of u into u times that
error in e: the condition number of e(N) is u, which reaches 708 where e is the smallest
normal number. No evaluation in float64 from N does better than a few ulp of u times u;
the iteration reaches that bound (tests/test_closures.py). mu, which depends on e only
through smooth factors, keeps the full relative precision.
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
import math
from collections.abc import Callable, Mapping

import jax
import jax.numpy as jnp
import numpy as np

from ._bagnold import linear_concentration_from
from ._domain import check_parameters, guarded, poison, real_arguments
from ._kinetic import fluctuation_factor_squared_per_gap, stress_ratio_per_root_gap
from ._stable import quotient

__all__ = [
    "CONVERGED_STEP",
    "LAWS",
    "NEWTON_STEPS",
    "UNDERFLOW",
    "check_closure",
    "closure_values",
    "evaluate",
    "function_label",
    "length_names",
    "restitution_law",
    "RestitutionLaw",
    "unit_length",
]

NEWTON_STEPS = {jnp.dtype("float64"): 4, jnp.dtype("float32"): 3}
"""Newton steps of the built-in laws with L = d, by dtype: the fewest that reach full precision
from their starts over the whole domain (400 000 random points, and the corners of the tests)."""
MAX_NEWTON_STEPS = 60
"""A cap on the iteration; Newton from the built-in laws' starts takes a handful of steps."""
CONVERGED_STEP = 2.0**10
"""Stop after a Newton step below this many machine epsilons of H: the next would be below rounding."""


@dataclasses.dataclass(frozen=True)
class RestitutionLaw:
    """A restitution law e(St), written for the solver: e, 1 - e and (1 - e)/H from H.

    ``state(H, s, eps, **parameters)`` returns (e, 1 - e, (1 - e)/H) at 1/St = s H (module
    docstring); e may fall to or below 0 at small St, where it is clamped to 0 (the
    macro-viscous limit, as Eq. 9's is). ``start(s, eps, **parameters)`` is where the
    Newton iteration starts, inside (0, h(0)].
    """

    name: str
    state: Callable
    parameters: tuple
    start: Callable = None
    at_rest: Callable = None
    """``at_rest(s, eps, root_length, **parameters)``: (where e is 0 to the last bit, at the root, given
    (L/d)^(1/2) at e = 0; an s of a regular point to stand in there). There every derivative is
    exactly 0, and the solve runs at the stand-in (double where): at N -> 0, s = lambda^(1/2)/N
    and its derivative overflow, and inf times a zero slope would be NaN."""
    optional: tuple = ()
    """Further parameters the law takes but need not be given: those with a default, such as the
    ones a `functools.partial` binds by keyword."""

    def arguments(self, named):
        """The law's parameters out of ``named``: every required one, and the optional ones given."""
        return {name: named[name] for name in (*self.parameters, *self.optional) if name in named}


def _quadratic_start(beta, eps):
    """The root of H^2 = (1 - eps + beta H) g(eps), the paper's solver's start (``granjax._solver``)."""
    one_minus_eps = 1 - eps
    g = fluctuation_factor_squared_per_gap(eps, one_minus_eps)
    beta_g = beta * g
    return 0.5 * (beta_g + jnp.hypot(beta_g, 2 * jnp.sqrt(one_minus_eps * g)))


def _macroviscous_h(eps):
    return jnp.sqrt(fluctuation_factor_squared_per_gap(jnp.zeros_like(eps), jnp.ones_like(eps)))


def _barnocki_davis_state(H, s, eps, a):
    rate = a * (1 + eps) * s  # (eps - e) / H
    delta = rate * H
    return eps - delta, (1 - eps) + delta, quotient(1 - eps, H) + rate


def _barnocki_davis_start(s, eps, a):
    return _quadratic_start(a * (1 + eps) * s, eps)


def _barnocki_davis_at_rest(s, eps, root_length, a):
    # Clamped exactly where H = h(0) (d/L)^(1/2), the clamped root, gives eps - e >= eps.
    scale = a * (1 + eps) * _macroviscous_h(eps) / root_length
    return scale * s >= eps, 0.5 * eps / scale


SERIES_BELOW = 0.125
"""u below which (1 - e^-u)/u is its Taylor series (12 terms: the first left out is below 3e-19 relative)."""
_SERIES = tuple((-1) ** k / math.factorial(k + 1) for k in range(12))


def _lost_per_u(u):
    """(1 - e^-u)/u for 0 <= u < 1, to the last bit and differentiable to any order in both modes.

    Below `SERIES_BELOW` the Taylor series: a quotient by u, however written, has a reverse-
    mode second derivative with 1/u^2 in it, which overflows once u^2 underflows (u < 1e-19
    in float32, where e rounds to eps and the law lives on 1 - e alone).
    """
    small = u < SERIES_BELOW
    x = jnp.where(small, u, jnp.zeros_like(u))
    series = jnp.full_like(u, _SERIES[-1])
    for coefficient in _SERIES[-2::-1]:
        series = series * x + coefficient
    safe = jnp.where(small, jnp.ones_like(u), u)
    return jnp.where(small, series, -jnp.expm1(-safe) / safe)


def _exponential_state(H, s, eps, a):
    rate = a * s  # u / H, u = a / St
    u = rate * H
    e = eps * jnp.exp(-u)
    lost = -jnp.expm1(-u)  # 1 - e/eps
    near_eps = u < 1
    # Near e = eps: 1 - e from 1 - eps and e^-u, and (1 - e)/H = (1 - eps)/H + eps (u/H) (1 - e^-u)/u,
    # exact where u underflows but u/H does not. Elsewhere (e < 0.37 eps): 1 - e itself, exact
    # there, so that the derivatives of 1 - e are those of e, with no -1 + 1.
    ratio = _lost_per_u(jnp.where(near_eps, u, jnp.zeros_like(u)))
    gap = jnp.where(near_eps, (1 - eps) + eps * lost, 1 - e)
    gap_per_H = jnp.where(near_eps, quotient(1 - eps, H) + eps * rate * ratio, quotient(1 - e, H))
    return e, gap, gap_per_H


def _exponential_start(s, eps, a):
    # 1 - e^-u <= u: the start is the quadratic with e frozen at eps, as for Eq. (7).
    return _quadratic_start(eps * a * s, eps)


UNDERFLOW = 800.0
"""u = a/St beyond which e = eps exp(-u) is 0 in every floating type (exp(-745) is float64's last subnormal)."""


def _exponential_at_rest(s, eps, root_length, a):
    # Where e underflows, H = h(0) (d/L)^(1/2) to the last bit, and so u = a s H.
    scale = a * _macroviscous_h(eps) / root_length
    return scale * s > UNDERFLOW, 1 / scale


LAWS = {
    "barnocki-davis": RestitutionLaw("barnocki-davis", _barnocki_davis_state, ("a",), _barnocki_davis_start,
                                     _barnocki_davis_at_rest),
    "exponential": RestitutionLaw("exponential", _exponential_state, ("a",), _exponential_start,
                                  _exponential_at_rest),
}
"""The built-in restitution laws by name."""


def function_label(function):
    inner = function.func if isinstance(function, functools.partial) else function
    return getattr(inner, "__name__", repr(function))


def _parameter_names(function, skip, what):
    """(required, optional) names of the parameters of ``function`` after its first ``skip``.

    Optional are those with a default: a `functools.partial` that binds a parameter by keyword
    leaves it in the signature with the bound value as its default, and one that binds it by
    position removes it, so that both are read as what they are.
    """
    label = function_label(function)
    try:
        signature = inspect.signature(function)
    except (TypeError, ValueError):
        raise TypeError(f"{what} {label} must be a Python function whose arguments can be read") from None
    parameters = list(signature.parameters.values())
    if any(p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD) for p in parameters):
        raise TypeError(f"{what} {label} must name its parameters; *args and **kwargs are not supported")
    if len(parameters) < skip or any(p.kind is p.KEYWORD_ONLY for p in parameters[:skip]):
        raise TypeError(f"{what} {label} must take at least {skip} positional arguments")
    rest = parameters[skip:]
    return (tuple(p.name for p in rest if p.default is p.empty),
            tuple(p.name for p in rest if p.default is not p.empty))


@functools.cache
def _user_law(function):
    required, optional = _parameter_names(function, 2, "law")

    def state(H, s, eps, **parameters):
        e = function(1 / (s * H), eps, **parameters)
        gap = 1 - e
        return e, gap, gap / H

    return RestitutionLaw(function_label(function), state, required, optional=optional)


def restitution_law(law) -> RestitutionLaw:
    """The law named ``law`` (`LAWS`), or a user's function ``law(St, eps, ...)`` made one.

    A user's law returns e as a jnp function of the Stokes number St (an array), eps and its
    own named parameters (``a`` among them, or any others, passed by name through the
    public functions' ``parameters``). For the inverse to exist and be unique:
    - e(St) is increasing where e > 0 (values e <= 0 are clamped to 0), and e < eps;
    - e -> 0 or below as St -> 0;
    - with the correlation length, N(St) = lambda^(1/2) St h(e) (d/L)^(1/2) is strictly
      increasing, from 0 to infinity.
    `granjax.check_closure` tests these on a grid. 1 - e is formed as 1 - e, so near
    e -> eps = 1 a user's law keeps the digits that 1 - e keeps.
    """
    if isinstance(law, RestitutionLaw):
        return law
    if isinstance(law, str):
        try:
            return LAWS[law]
        except KeyError:
            raise ValueError(f"law = {law!r}: unknown; give one of {', '.join(map(repr, LAWS))} or a function "
                             "law(St, eps, ...) returning e") from None
    if callable(law):
        return _user_law(law)
    raise TypeError(f"law must be a name ({', '.join(map(repr, LAWS))}) or a function law(St, eps, ...), "
                    f"not {type(law).__name__}")


@functools.cache
def _correlation_length_names(function):
    return _parameter_names(function, 2, "correlation_length")


def unit_length(e, nu):
    return jnp.ones_like(e)


def length_names(length):
    """(required, optional) parameter names of a correlation length, as `_parameter_names`."""
    return ((), ()) if length is unit_length else _correlation_length_names(length)


def _length_of(length, e, named):
    """L/d at e, the correlation length given its parameters out of ``named`` (nu among them)."""
    required, optional = length_names(length)
    return length(e, named["nu"], **{name: named[name] for name in (*required, *optional) if name in named})


def _trusted(law, length):
    """Whether a closure meets its conditions by construction: a built-in law with L = d."""
    return law in LAWS.values() and length is unit_length


def _usable_length(L):
    return jnp.isfinite(L) & (L >= 1)


ABOVE_EPS = 8
"""How many ulp a user's law's e may exceed eps by and still count as e <= eps: its own rounding."""


def _state(H, s, eps, law, length, named, with_validity=False):
    """(e, 1 - e, (1 - e)/H, L/d) at H, e clamped to 0 where the law gives e <= 0.

    A user's closure may break its conditions at H: e above eps (or NaN), L/d NaN or below 1.
    There the state is replaced by the clamped one, e = 0 with L/d = 1 (a double where): the
    solve and the implicit rule then see finite numbers only, so that no NaN of a broken point
    reaches a reverse-mode cotangent of the others; with ``with_validity``, a sixth value says
    where the state is the closure's own, and the public functions give NaN elsewhere. e <= 0 is
    not a fault: it is the law's macro-viscous limit.
    """
    e, gap, gap_per_H = law.state(H, s, eps, **law.arguments(named))
    clamped = e <= 0
    valid = None
    if not _trusted(law, length):
        valid = e <= eps * (1 + ABOVE_EPS * jnp.finfo(eps.dtype).eps)  # False for NaN
        clamped = clamped | ~valid
        # Within its rounding above eps, e is eps: a 1 - e short of 1 - eps (below 0 at eps = 1) is no state.
        over = valid & (e > eps)
        e, gap, gap_per_H = (jnp.where(over, at_eps, x) for x, at_eps in
                             ((e, eps * jnp.ones_like(e)), (gap, (1 - eps) * jnp.ones_like(gap)),
                              (gap_per_H, quotient((1 - eps) * jnp.ones_like(H), H))))
    e = jnp.where(clamped, jnp.zeros_like(e), e)
    gap = jnp.where(clamped, jnp.ones_like(gap), gap)
    gap_per_H = jnp.where(clamped, quotient(jnp.ones_like(H), H), gap_per_H)
    L = _length_of(length, e, named)
    if valid is not None:
        usable = _usable_length(L)
        valid = valid & usable
        e, gap, gap_per_H = (jnp.where(usable, x, stand_in) for x, stand_in in
                             ((e, jnp.zeros_like(e)), (gap, jnp.ones_like(gap)),
                              (gap_per_H, quotient(jnp.ones_like(H), H))))
        L = jnp.where(usable, L, jnp.ones_like(L))
    if with_validity:
        return e, gap, gap_per_H, L, jnp.ones(jnp.shape(e), bool) if valid is None else valid
    return e, gap, gap_per_H, L


def _residual(H, s, eps, named, law, length):
    """F(H) = ln(H (L/d) / (((1 - e)/H) g(e))): zero at the root, and nearly linear in ln H.

    One logarithm of one quotient, so that F carries a few ulp near the root; (1 - e)/H
    rather than 1 - e, so that nothing underflows (module docstring).
    """
    e, gap, gap_per_H, L = _state(H, s, eps, law, length, named)
    return jnp.log(H * L / (gap_per_H * fluctuation_factor_squared_per_gap(e, gap)))


def _solve(s, eps, named, law, length, steps=None):
    """H at the root of F: Newton steps in ln H inside the bracket (0, h(0)] (module docstring).

    The update H <- H exp(-F / (dF/d ln H)) keeps H itself, with its full relative
    precision, as the iterate. ``steps`` fixes the number of steps (unrolled); by
    default the iteration stops when a step falls below `CONVERGED_STEP` for every point.
    """
    h_at_zero = jnp.sqrt(fluctuation_factor_squared_per_gap(jnp.zeros_like(eps), jnp.ones_like(eps)))
    shape = jnp.broadcast_shapes(s.shape, eps.shape, *(jnp.shape(v) for v in named.values()))
    high = jnp.broadcast_to(h_at_zero, shape)
    if law.start is None:
        start = 0.5 * high
    else:
        start = jnp.minimum(law.start(s, eps, **law.arguments(named)), high)
        start = jnp.where(start > 0, start, 0.5 * high)
    start = jnp.broadcast_to(start, shape)
    tolerance = CONVERGED_STEP * jnp.finfo(s.dtype).eps

    def F(H):
        return _residual(H, s, eps, named, law, length)

    def step(state):
        H, low, high, _, count = state
        value, slope = jax.jvp(F, (H,), (H,))  # slope = dF / d ln H
        low = jnp.where(value < 0, H, low)
        high = jnp.where(value > 0, H, high)
        change = -value / slope
        newton = H * jnp.exp(change)
        inside = jnp.isfinite(newton) & (newton >= low) & (newton <= high)
        at_root = value == 0
        fallback = jnp.where(low > 0, jnp.sqrt(low * high), 0.5 * high)
        new = jnp.where(at_root, H, jnp.where(inside, newton, fallback))
        done = (inside & (jnp.abs(change) <= tolerance)) | at_root
        return new, low, high, done, count + 1

    state = (start, jnp.zeros(shape, s.dtype), high, jnp.zeros(shape, bool), 0)
    if steps is not None:
        return jax.lax.fori_loop(0, steps, lambda _, state: step(state), state, unroll=True)[0]

    def running(state):
        return jnp.any(~state[3]) & (state[4] < MAX_NEWTON_STEPS)

    return jax.lax.while_loop(running, step, state)[0]


@functools.partial(jax.custom_jvp, nondiff_argnums=(0, 1))
def _root(law, length, s, eps, named):
    # A built-in law with L = d reaches full precision in a fixed number of steps from its
    # start (benchmarks/work_precision.py), so it runs those, unrolled: a loop that waits
    # for the slowest point costs several times more on CPU. Anything of a user's runs to
    # convergence.
    steps = None
    if law in LAWS.values() and length is unit_length:
        steps = NEWTON_STEPS.get(jnp.dtype(s.dtype), max(NEWTON_STEPS.values()))
    return _solve(s, eps, named, law, length, steps)


def _balance(H, s, eps, named, law, length):
    """G(H) = H (L/d) / g(e) - (1 - e)/H: zero at the same root as `_residual`, for the implicit rule.

    A difference, not a logarithm: the derivatives of ln((1 - e)/H) are relative ones, which
    at eps = 1 grow like 1/(1 - e), and their squares, in second derivatives, pass float32's
    range long before the derivatives of G or of mu do.
    """
    e, gap, gap_per_H, L = _state(H, s, eps, law, length, named)
    return H * L / fluctuation_factor_squared_per_gap(e, gap) - gap_per_H


@_root.defjvp
def _root_jvp(law, length, primals, tangents):
    s, eps, named = primals
    H = _root(law, length, s, eps, named)
    _, slope = jax.jvp(lambda H: _balance(H, s, eps, named, law, length), (H,), (jnp.ones_like(H),))
    _, change = jax.jvp(lambda *theta: _balance(H, *theta, law, length), primals, tangents)
    return H, -change / slope


def closure_values(N, eps, nu, nu_max, named, law, length):
    """(e, mu, valid) at N for a restitution law and a correlation length; float arrays inside their domains.

    ``named`` holds the closures' parameters by name (``a`` and any a user's closures
    take). N = 0 is the limit St -> 0, where e is 0; so is, for a built-in law, every N
    where e is 0 to the last bit (`RestitutionLaw.at_rest`), with exactly zero derivatives.
    ``valid`` is False where a user's closure breaks its own conditions at the root (`_state`)
    or L/d at e = 0 is NaN or below 1: e and mu there are stand-ins, not values of the model.
    """
    named = dict(named, nu=nu)
    zero, one = jnp.zeros_like(eps), jnp.ones_like(eps)
    length_at_rest = _length_of(length, zero, named)
    usable_at_rest = _usable_length(length_at_rest)
    root_length = jnp.sqrt(jnp.where(usable_at_rest, length_at_rest, jnp.ones_like(length_at_rest)))
    root_lambda = jnp.sqrt(linear_concentration_from(nu, nu_max))
    at_rest = N == 0
    stand_in = None
    if law.at_rest is not None:
        # Decided on values only, then N itself replaced where at rest: s = lambda^(1/2)/N and its
        # slope -s/N overflow there, and a selected-away infinite slope is NaN in reverse mode.
        held = jax.lax.stop_gradient
        s_value = held(root_lambda) / jnp.where(at_rest, jnp.zeros_like(N), held(N))
        resting, stand_in = law.at_rest(s_value, held(eps), held(root_length),
                                        **{name: held(value) for name, value in law.arguments(named).items()})
        at_rest = at_rest | resting
    # Its slope -s/N by the quotient's rule: -lambda^(1/2)/N^2 would overflow to 0 beyond N ~ 1e154.
    s = quotient(root_lambda, jnp.where(at_rest, jnp.ones_like(N), N))
    if stand_in is not None:
        s = jnp.where(at_rest, stand_in, s)
    H = _root(law, length, s, eps, named)
    e, gap, _, _, valid = _state(H, s, eps, law, length, named, with_validity=True)
    mu = stress_ratio_per_root_gap(e, gap) * H / jnp.sqrt(fluctuation_factor_squared_per_gap(e, gap))
    mu_at_rest = stress_ratio_per_root_gap(zero, one) / root_length
    # At rest the root was solved at a stand-in point: there only L/d at e = 0 is the model's.
    valid = usable_at_rest & (at_rest | valid)
    return jnp.where(at_rest, zero, e), jnp.where(at_rest, mu_at_rest, mu), valid


@functools.cache
def _closure_function(law, length, output):
    def formula(N, eps, a, nu, nu_max, **parameters):
        e, mu, valid = closure_values(N, eps, nu, nu_max, dict(parameters, a=a), law, length)
        value = (e, mu)[output]
        return poison(jnp.broadcast_to(valid, value.shape), value, (N, eps, a, nu, nu_max, *parameters.values()))

    def public(N, eps, a, nu, nu_max, parameters):
        return guarded(formula, dict(N=N, eps=eps, a=a, nu=nu, nu_max=nu_max, **parameters))

    return jax.jit(public)


def evaluate(output, N, eps, a, nu, nu_max, law, correlation_length, parameters):
    """The public functions' closure path: ``output`` 0 for e, 1 for mu."""
    law = restitution_law(law)
    if correlation_length is None:
        length = unit_length
    elif callable(correlation_length):
        length = correlation_length
    else:
        raise TypeError("correlation_length must be a function L(e, nu, ...) giving L/d >= 1, "
                        f"not {type(correlation_length).__name__}")
    parameters = dict(parameters or {})
    if not isinstance(parameters, Mapping):
        raise TypeError("parameters must be a mapping {name: value}")
    required, optional = length_names(length)
    needed = set(law.parameters) | set(required)
    accepted = needed | set(law.optional) | set(optional)
    reserved = sorted(set(parameters) & {"N", "eps", "a", "nu", "nu_max"})
    if reserved:
        raise TypeError(f"parameters: {', '.join(reserved)} are arguments of their own; pass them as such")
    missing = sorted(needed - set(parameters) - {"a", "nu"})
    if missing:
        raise TypeError(f"the closure needs parameter(s) {', '.join(missing)}: pass parameters="
                        f"{{{', '.join(repr(name) + ': ...' for name in missing)}}}")
    unused = sorted(set(parameters) - accepted)
    if unused:
        raise TypeError(f"parameters: {', '.join(unused)} are not arguments of the law or the correlation length")
    real_arguments(dict(N=N, eps=eps, a=a, nu=nu, nu_max=nu_max, **parameters))
    try:
        return _closure_function(law, length, output)(N, eps, a, nu, nu_max, parameters)
    except (jax.errors.TracerArrayConversionError, jax.errors.ConcretizationTypeError):
        traceable(law, length, {"a": a, "nu": nu, **parameters})  # names the law or the length, where it is theirs
        raise



def traceable(law, length, named):
    """TypeError where the law (a `RestitutionLaw`) or the correlation length cannot be traced by JAX: a function
    of NumPy's (np.exp) runs on numbers, but the solve and its derivatives run it inside jit."""
    cast = {name: jnp.asarray(value, jnp.result_type(float)) for name, value in named.items()}
    probe = jnp.ones(2, jnp.result_type(float))
    for what, function in (("law", lambda x: law.state(x, x, x, **law.arguments(cast))),
                           ("correlation_length", lambda x: _length_of(length, x, cast))):
        try:
            jax.eval_shape(function, probe)
        except (jax.errors.TracerArrayConversionError, jax.errors.ConcretizationTypeError) as error:
            raise TypeError(f"the {what} cannot be traced by JAX ({type(error).__name__}): write it with jax.numpy "
                            "(jnp.exp, not np.exp) and without Python branches on its arguments") from None


def check_closure(law, correlation_length=None, parameters=None, *, eps=1.0, a=1.0, nu=0.4, nu_max=0.74,
                  stokes=(1e-8, 1e12), points=2001) -> None:
    """Check, on a grid of Stokes numbers, the conditions a closure must meet for its inverse.

    For concrete parameter values (scalars), on ``points`` Stokes numbers spread
    geometrically over ``stokes``: the law's e is finite and at most eps, non-decreasing
    where it is positive, and at most 1e-3 eps at the smallest St (so that e -> 0 as
    N -> 0); L/d is finite and >= 1 over e in [0, eps]; and N(St) = lambda^(1/2) St h(e)
    (d/L)^(1/2) rises strictly. A grid can miss what happens between its points, so this
    can prove a closure wrong, not right.

    **Arguments:** ``law``, ``correlation_length``, ``parameters`` as for `granjax.mu`;
    ``eps``, ``a``, ``nu``, ``nu_max``: the point of parameter space to check at.

    **Raises:** ValueError naming the condition that fails and the St (or e) where it does, or the argument out
    of its range; TypeError for a law or correlation length that JAX cannot trace (NumPy's functions).
    """
    law_object = restitution_law(law)
    length = unit_length if correlation_length is None else correlation_length
    check_parameters(eps=eps, a=a, nu=nu, nu_max=nu_max)
    if isinstance(points, bool) or not isinstance(points, (int, np.integer)) or points < 2:
        raise ValueError(f"points = {points!r}: give an integer >= 2")
    if not (len(stokes) == 2 and 0 < stokes[0] < stokes[1] < math.inf):
        raise ValueError(f"stokes = {stokes!r}: give (low, high) with 0 < low < high < inf")
    named = {"a": a, "nu": nu, **(parameters or {})}
    traceable(law_object, length, named)
    St = np.geomspace(*stokes, points)
    St_array = jnp.asarray(St)
    dtype = St_array.dtype
    cast = {name: jnp.asarray(value, dtype) for name, value in named.items()}
    eps_array = jnp.asarray(eps, dtype)
    e, gap, _ = law_object.state(jnp.ones_like(St_array), 1 / St_array, eps_array, **law_object.arguments(cast))
    e = np.asarray(e, np.float64)
    label = f"law {law_object.name}"
    where = f"(eps = {eps:g}, a = {a:g}, nu = {nu:g}{''.join(f', {k} = {v:g}' for k, v in (parameters or {}).items())})"
    bad = np.flatnonzero(~np.isfinite(e))
    if bad.size:
        raise ValueError(f"{label}: e is not finite at St = {St[bad[0]]:.3g} {where}")
    bad = np.flatnonzero(e > eps * (1 + 1e-12))
    if bad.size:
        raise ValueError(f"{label}: e = {e[bad[0]]:.6g} exceeds eps at St = {St[bad[0]]:.3g} {where}")
    positive = e > 0
    falls = np.flatnonzero(positive[1:] & (np.diff(e) < -1e-12 * np.abs(e[1:])))
    if falls.size:
        raise ValueError(f"{label}: e falls as St rises, between St = {St[falls[0]]:.3g} and "
                         f"{St[falls[0] + 1]:.3g} {where}; a restitution law must increase with St")
    if e[0] > 1e-3 * eps:
        raise ValueError(f"{label}: e = {e[0]:.3g} at St = {St[0]:.3g}, not near 0: e must fall to 0 as "
                         f"St -> 0 {where}")
    clamped = np.maximum(e, 0)
    grid_e = jnp.asarray(np.linspace(0, eps, 101), dtype)
    L = np.asarray(_length_of(length, grid_e, cast), np.float64)
    bad = np.flatnonzero(~(np.isfinite(L) & (L >= 1)))
    if bad.size:
        raise ValueError(f"correlation length: L/d = {L[bad[0]]:.6g} at e = {float(grid_e[bad[0]]):.6g} "
                         f"{where}; it must be finite and >= 1")
    e_j = jnp.asarray(clamped, dtype)
    gap_j = jnp.where(e_j > 0, jnp.asarray(np.where(e > 0, np.asarray(gap, np.float64), 1.0), dtype), 1.0)
    L_at = _length_of(length, e_j, cast)
    lam = linear_concentration_from(jnp.asarray(nu, dtype), jnp.asarray(nu_max, dtype))
    N = np.asarray(jnp.sqrt(lam * gap_j * fluctuation_factor_squared_per_gap(e_j, gap_j) / L_at) * St_array,
                   np.float64)
    bad = np.flatnonzero(~(np.diff(N) > 0))
    if bad.size:
        raise ValueError(f"closure: N(St) does not rise between St = {St[bad[0]]:.3g} and {St[bad[0] + 1]:.3g} "
                         f"{where}: N = lambda^(1/2) St h(e) (d/L)^(1/2) must increase with St for the "
                         "inverse to be unique")
