"""The inverse of Eq. (9), e(N), and the stress ratio mu(N) = mu(e(N)), with implicit derivatives.

The derivative of the root is a design decision, not a by-product of the iteration:
`solve_fluctuation_factor` is never differentiated. `_fluctuation_factor` carries a custom
JVP from the implicit-function theorem instead. At the root f(h; theta) = 0 of
`residual`, with theta = (N, eps, a, nu, nu_max),

    dh = -(df/dtheta . dtheta) / (df/dh).

Both partial derivatives are forward-mode derivatives of the closed form f evaluated at
the root returned by `_fluctuation_factor` itself, so the rule is differentiable again:
reverse mode (JAX transposes the linear rule), Hessians and any nesting of jacfwd and
jacrev work, each at the cost of a few evaluations of f and never through the iterations.
The gap eps - e = beta(theta) h and everything after it are ordinary closed forms.

Macro-viscous region, N <= N0 = N(e = 0). Eq. (9) has no root with e >= 0 there and e is
clamped to 0 (the paper's dot-dashed line), so h = h(0) and e, mu are constants with
exactly zero derivatives in every argument. At the kink N = N0 itself the clamped branch
is taken: the derivative returned there is the one-sided derivative from below, zero.
In that region the closed forms are evaluated at a stand-in point (N = 1) so that no
inf or NaN of the unselected branch reaches reverse-mode cotangents (the double-where
pattern).
"""

import jax
import jax.numpy as jnp

from ._domain import NU_MAX, domain_arrays, in_domain
from ._kinetic import stress_ratio_from
from ._stable import root_of_gap_sum
from ._solver import (
    gap_per_fluctuation_factor,
    macroviscous,
    macroviscous_fluctuation_factor,
    residual,
    solve_fluctuation_factor,
)


@jax.custom_jvp
def _fluctuation_factor(N, eps, a, nu, nu_max):
    """h = d shear_rate / T^(1/2) at the root of Eq. (9); float arrays of one shape and dtype."""
    return solve_fluctuation_factor(N, eps, a, nu, nu_max)


@_fluctuation_factor.defjvp
def _fluctuation_factor_jvp(primals, tangents):
    N, eps, a, nu, nu_max = primals
    h = _fluctuation_factor(*primals)
    clamped = macroviscous(N, eps, a, nu, nu_max)
    # Where e is clamped, differentiate f at a harmless stand-in (N = 1, h = h(0)/2): its
    # partial derivatives are discarded, and must not be inf or NaN (N = 0 is allowed).
    h_unclamped = jnp.where(clamped, macroviscous_fluctuation_factor(eps) / 2, h)
    unclamped = (jnp.where(clamped, jnp.ones_like(N), N), eps, a, nu, nu_max)

    def residual_in_parameters(*parameters):
        return residual(h_unclamped, *parameters)

    _, df_parameters = jax.jvp(residual_in_parameters, unclamped, tangents)
    _, df_dh = jax.jvp(lambda h: residual(h, *unclamped), (h_unclamped,), (jnp.ones_like(h),))
    dh = jnp.where(clamped, jnp.zeros_like(h), -df_parameters / df_dh)
    valid = in_domain(N=N, eps=eps, a=a, nu=nu, nu_max=nu_max)
    return h, jnp.where(valid, dh, jnp.full_like(dh, jnp.nan))


def _restitution_and_complement(N, eps, a, nu, nu_max):
    """(e, 1 - e, (1 - e)^(1/2)), all formed from the gap eps - e = beta h, never from each other."""
    N, eps, a, nu, nu_max = domain_arrays(N=N, eps=eps, a=a, nu=nu, nu_max=nu_max)
    clamped = macroviscous(N, eps, a, nu, nu_max)
    h = _fluctuation_factor(N, eps, a, nu, nu_max)
    beta = gap_per_fluctuation_factor(jnp.where(clamped, jnp.ones_like(N), N), eps, a, nu, nu_max)
    delta = beta * h
    # Just above N0 the rounded gap can exceed eps by an ulp; e = 0 is then the answer.
    at_zero = clamped | (delta >= eps)
    e = jnp.where(at_zero, jnp.zeros_like(eps), eps - delta)
    one_minus_e = jnp.where(at_zero, jnp.ones_like(eps), (1 - eps) + delta)
    # For eps = 1, 1 - e = beta h underflows beyond N ~ 1e154 while its root does not.
    root_one_minus_e = jnp.where(at_zero, jnp.ones_like(eps), root_of_gap_sum(1 - eps, beta, h))
    return e, one_minus_e, root_one_minus_e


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
    e, _, _ = _restitution_and_complement(N, eps, a, nu, nu_max)
    return e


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
    return stress_ratio_from(*_restitution_and_complement(N, eps, a, nu, nu_max))
