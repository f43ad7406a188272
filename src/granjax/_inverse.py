"""The inverse of Eq. (9), e(N), and the stress ratio mu(N) = mu(e(N)), with implicit derivatives.

The derivative of the root is a design decision, not a by-product of the iteration:
`solve_fluctuation_factor` is never differentiated. `_fluctuation_factor` carries a custom
JVP from the implicit-function theorem instead. The root h(beta, eps) of `residual`
depends on two arguments only (see ``granjax._solver``), and at f(h; beta, eps) = 0

    dh = -(df/dbeta dbeta + df/deps deps) / (df/dh).

The partial derivatives are forward-mode derivatives of the closed form f, evaluated at
the root returned by `_fluctuation_factor` itself, so the rule is differentiable again:
reverse mode (JAX transposes the linear rule), Hessians and any nesting of jacfwd and
jacrev work, at the cost of a few evaluations of f and never through the iterations.
Everything else, beta = A (1 + eps)/N with all of N, a, nu and nu_max, and the gap
eps - e = beta h, is an ordinary closed form that JAX differentiates as it stands.

Macro-viscous region, N <= N0 = N(e = 0). Eq. (9) has no root with e >= 0 there and e is
clamped to 0 (the paper's dot-dashed line), so h = h(0) and e, mu are constants with
exactly zero derivatives in every argument. At the kink N = N0 itself the clamped branch
is taken: the derivative returned there is the one-sided derivative from below, zero.
In that region the closed forms are evaluated at stand-in points (N = N0, h = h(0)/2) so
that no inf or NaN of the unselected branch reaches reverse-mode cotangents (the
double-where pattern).
"""

import functools

import jax
import jax.numpy as jnp

from ._bagnold import amplitude
from ._domain import NU_MAX, domain_arrays
from ._kinetic import stress_ratio_from
from ._stable import root_of_gap_sum
from ._solver import (
    macroviscous,
    macroviscous_fluctuation_factor,
    residual,
    solve_fluctuation_factor,
)


@functools.partial(jax.custom_jvp, nondiff_argnums=(2,))
def _fluctuation_factor(beta, eps, newton_steps=None):
    """h = d shear_rate / T^(1/2) at the root of Eq. (9); float arrays of one shape and dtype.

    ``newton_steps`` overrides the solver's default (for benchmarks of error against cost).
    """
    return solve_fluctuation_factor(beta, eps, newton_steps)


@_fluctuation_factor.defjvp
def _fluctuation_factor_jvp(newton_steps, primals, tangents):
    beta, eps = primals
    h = _fluctuation_factor(beta, eps, newton_steps)
    clamped = macroviscous(beta, eps)
    h_unclamped = jnp.where(clamped, macroviscous_fluctuation_factor(eps) / 2, h)
    _, df_parameters = jax.jvp(lambda beta, eps: residual(h_unclamped, beta, eps), primals, tangents)
    _, df_dh = jax.jvp(lambda h: residual(h, beta, eps), (h_unclamped,), (jnp.ones_like(h),))
    return h, jnp.where(clamped, jnp.zeros_like(h), -df_parameters / df_dh)


def restitution_and_complement(N, eps, a, nu, nu_max, newton_steps=None, implicit=True):
    """(e, 1 - e, (1 - e)^(1/2), eps - e) at the root of Eq. (9), all formed from the gap eps - e = beta h.

    They are never formed from each other: that is what keeps mu accurate as e -> eps.
    ``newton_steps`` and ``implicit=False`` (autodiff through the iterations instead of the
    implicit rule) exist for benchmarks/work_precision.py.
    """
    N, eps, a, nu, nu_max = domain_arrays(N=N, eps=eps, a=a, nu=nu, nu_max=nu_max)
    scale = amplitude(a, nu, nu_max) * (1 + eps)
    h_at_zero = macroviscous_fluctuation_factor(eps)
    # N0 in exactly the rounding of bagnold_number(0, ...), so that e(N0) = 0.
    onset = scale * h_at_zero / eps
    clamped = N <= onset
    # beta = A (1 + eps) / N, with N0 standing in where clamped (N = 0 is allowed): double where.
    beta = scale / jnp.where(clamped, onset, N)
    solve = _fluctuation_factor if implicit else solve_fluctuation_factor
    h = solve(beta, eps, newton_steps)
    delta = beta * h
    # Just above N0 the rounded gap can exceed eps by an ulp; e = 0 is then the answer.
    at_zero = clamped | (delta >= eps)
    e = jnp.where(at_zero, jnp.zeros_like(eps), eps - delta)
    one_minus_e = jnp.where(at_zero, jnp.ones_like(eps), (1 - eps) + delta)
    # For eps = 1, 1 - e = beta h underflows beyond N ~ 1e154 while its root does not.
    root_one_minus_e = jnp.where(at_zero, jnp.ones_like(eps), root_of_gap_sum(1 - eps, beta, h))
    return e, one_minus_e, root_one_minus_e, jnp.where(at_zero, eps, delta)


@jax.jit
def restitution(N, eps, a, nu, nu_max=NU_MAX):
    """Coefficient of restitution e at Bagnold number N: the root of Eq. (9) on [0, eps).

    N(e) of Eq. (9) rises monotonically from N0 = N(e = 0) to infinity as e -> eps, so the
    root is unique for N > N0. For N <= N0 there is no root with e >= 0 and e = 0 is
    returned (the macro-viscous limit), with zero derivatives in every argument; at
    N = N0 exactly, the derivative from below (zero) is returned. Solved by a
    safeguarded Newton iteration of fixed cost (``granjax._solver``) and differentiated
    implicitly (``granjax._inverse``): jit, vmap, grad, jacfwd, jacrev and hessian all
    apply, in every argument.

    **Arguments:**
    - ``N``: Bagnold number, Eq. (8), dimensionless, finite and >= 0.
    - ``eps``: dry coefficient of restitution, in (0, 1].
    - ``a``: proportionality constant of Eq. (7), > 0.
    - ``nu``: solid volume concentration, in (0, nu_max).
    - ``nu_max``: maximum packing concentration, in (0, 1]; 0.74 for rigid spheres.

    **Returns:** e in [0, eps], broadcast over the arguments in their common float dtype;
    NaN (value and derivatives) where an argument is out of range.
    """
    return restitution_and_complement(N, eps, a, nu, nu_max)[0]


@jax.jit
def mu(N, eps, a, nu, nu_max=NU_MAX):
    """Stress ratio at Bagnold number N: mu(e(N)), Eq. (6) at the root of Eq. (9).

    Formed from eps - e and 1 - eps rather than from e, so that mu stays accurate to the
    last digits as e -> eps = 1, where mu -> 0 and 1 - e^2 would cancel. mu falls from
    mu(0) = 0.81953... for N <= N0 to mu(eps) as N -> infinity.

    **Arguments:** as for `restitution`.

    **Returns:** mu, dimensionless, broadcast over the arguments in their common float
    dtype; NaN (value and derivatives) where an argument is out of range.
    """
    return stress_ratio_from(*restitution_and_complement(N, eps, a, nu, nu_max)[:3])
