"""The inverse of Eq. (9), e(N), and the stress ratio mu(N) = mu(e(N)), with implicit derivatives.

The derivative of the root is a design decision, not a by-product of the iteration:
`solve_fluctuation_factor` is never differentiated. The root h(beta, eps) of `residual`
depends on two arguments only (see ``granjax._solver``), and so do e, 1 - e, eps - e and
mu. At f(h; beta, eps) = 0 the implicit-function theorem gives

    dh = h_beta dbeta + h_eps deps,   h_beta = -f_beta / f_h,   h_eps = -f_eps / f_h,

and every quantity q at the root has dq = q_beta dbeta + q_eps deps. `_branch` carries this
rule as a custom JVP whose two coefficients per quantity are closed forms evaluated once,
from g(e), g'(e), M(e) and M'(e) (the smooth parts of Eqs. 3, 5 and 6 and their
derivatives). A Jacobian in k directions (jacfwd in (eps, a), as in a fit) then costs the
coefficients once and k products, not k passes through the closed forms. The coefficients
are themselves differentiable (h inside them is `_fluctuation_factor`, which carries the
same implicit rule for h alone), so reverse mode, Hessians and any nesting of jacfwd and
jacrev work, never through the iterations. Everything outside the root, beta =
A (1 + eps)/N with all of N, a, nu and nu_max, is an ordinary closed form that JAX
differentiates as it stands.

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
from ._closures import evaluate
from ._domain import NU_MAX, elementwise
from ._kinetic import fluctuation_factor_squared_per_gap, stress_ratio_per_root_gap
from ._solver import macroviscous, macroviscous_fluctuation_factor, solve_fluctuation_factor
from ._stable import quotient, root_of_gap_sum

__all__ = ["mu", "restitution"]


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
    h_beta, h_eps = _root_slopes(h, beta, eps)
    dbeta, deps = tangents
    return h, h_beta * dbeta + h_eps * deps


def _with_slope(function, e, one_minus_e):
    """(F(e), dF/de) of a closed form F(e, 1 - e), by one forward-mode derivative along e."""
    return jax.jvp(function, (e, one_minus_e), (jnp.ones_like(e), -jnp.ones_like(e)))


def _root_slopes(h, beta, eps):
    """(h_beta, h_eps) = -(f_beta, f_eps) / f_h at the root h; zero where e is clamped.

    With p = (1 - eps)/h + beta (so that p h = 1 - e) and f = h - p g(eps - beta h):
    f_h = 1 + (1 - eps) g / h^2 + p beta g', f_beta = p h g' - g, f_eps = g / h - p g'.
    In the clamped region they are evaluated at h(0)/2 (double where).
    """
    clamped = macroviscous(beta, eps)
    h = jnp.where(clamped, macroviscous_fluctuation_factor(eps) / 2, h)
    delta = beta * h
    g, g_slope = _with_slope(fluctuation_factor_squared_per_gap, eps - delta, (1 - eps) + delta)
    per_h = quotient(1 - eps, h)
    p = per_h + beta
    f_h = 1 + quotient(per_h * g, h) + p * beta * g_slope
    f_beta = p * h * g_slope - g
    f_eps = quotient(g, h) - p * g_slope
    zero = jnp.zeros_like(h)
    return jnp.where(clamped, zero, -f_beta / f_h), jnp.where(clamped, zero, -f_eps / f_h)


def _at_root(h, beta, eps):
    """(e, 1 - e, (1 - e)^(1/2), eps - e, mu) at the fluctuation factor h, all from the gap beta h.

    They are never formed from each other: that is what keeps mu accurate as e -> eps.
    For eps = 1, 1 - e = beta h underflows beyond N ~ 1e154 while its root does not.
    """
    delta = beta * h
    e = eps - delta
    one_minus_e = (1 - eps) + delta
    root = root_of_gap_sum(1 - eps, beta, h)
    return e, one_minus_e, root, delta, stress_ratio_per_root_gap(e, one_minus_e) * root


@functools.partial(jax.custom_jvp, nondiff_argnums=(2,))
def _branch(beta, eps, newton_steps=None):
    """`_at_root` at the root of Eq. (9), with the implicit derivative as one rule (module docstring)."""
    return _at_root(solve_fluctuation_factor(beta, eps, newton_steps), beta, eps)


@_branch.defjvp
def _branch_jvp(newton_steps, primals, tangents):
    beta, eps = primals
    dbeta, deps = tangents
    h = _fluctuation_factor(beta, eps, newton_steps)
    e, one_minus_e, root, _, _ = outputs = _at_root(h, beta, eps)
    h_beta, h_eps = _root_slopes(h, beta, eps)
    # delta = beta h; e = eps - delta; 1 - e = 1 - eps + delta; mu = M(e) (1 - e)^(1/2).
    delta_beta, delta_eps = h + beta * h_beta, beta * h_eps
    e_beta, e_eps = -delta_beta, 1 - delta_eps
    M, M_slope = _with_slope(stress_ratio_per_root_gap, e, one_minus_e)
    # dmu/de = M' (1 - e)^(1/2) - M / (2 (1 - e)^(1/2)); the quotient keeps (1 - e) out of
    # the second derivative, where it underflows at the elastic end.
    mu_slope = M_slope * root - quotient(M, 2 * root)

    def along(of_beta, of_eps):
        return of_beta * dbeta + of_eps * deps

    tangents_out = (
        along(e_beta, e_eps),
        along(delta_beta, delta_eps - 1),
        quotient(along(delta_beta, delta_eps - 1), 2 * root),
        along(delta_beta, delta_eps),
        along(mu_slope * e_beta, mu_slope * e_eps),
    )
    return outputs, tangents_out


def restitution_and_complement(N, eps, a, nu, nu_max, newton_steps=None, implicit=True):
    """(e, 1 - e, (1 - e)^(1/2), eps - e, mu) at the root of Eq. (9), e clamped to 0 below N0.

    Arguments are float arrays of one dtype and shape, inside their domains (`elementwise`
    checks them). ``newton_steps`` and ``implicit=False`` (autodiff through the iterations
    instead of the implicit rule) exist for benchmarks/work_precision.py.
    """
    scale = amplitude(a, nu, nu_max) * (1 + eps)
    h_at_zero = macroviscous_fluctuation_factor(eps)
    # N0 in exactly the rounding of bagnold_number(0, ...), so that e(N0) = 0.
    onset = scale * h_at_zero / eps
    clamped = N <= onset
    # beta = A (1 + eps) / N, with N0 standing in where clamped (N = 0 is allowed): double where. The stand-in's
    # slope is held (its 1/eps^2 overflows below eps ~ 1e-154, and that branch's derivatives are zero anyway), and
    # the quotient's slope -beta/N is taken as such: -A (1 + eps)/N^2 would overflow to 0 beyond N ~ 1e154.
    beta = quotient(scale, jnp.where(clamped, jax.lax.stop_gradient(onset), N))
    if implicit:
        e, one_minus_e, root, delta, mu = _branch(beta, eps, newton_steps)
    else:
        e, one_minus_e, root, delta, mu = _at_root(solve_fluctuation_factor(beta, eps, newton_steps), beta, eps)
    # Just above N0 the rounded gap can exceed eps by an ulp; e = 0 is then the answer.
    at_zero = clamped | (delta >= eps)
    zero, one = jnp.zeros_like(eps), jnp.ones_like(eps)
    mu_at_zero = stress_ratio_per_root_gap(zero, one)
    return (jnp.where(at_zero, zero, e), jnp.where(at_zero, one, one_minus_e), jnp.where(at_zero, one, root),
            jnp.where(at_zero, eps, delta), jnp.where(at_zero, mu_at_zero, mu))


@elementwise
def _paper_restitution(N, eps, a, nu, nu_max=NU_MAX):
    """e(N) of the paper's closures, Eqs. (7) and (9): `restitution` with its defaults (documented there)."""
    return restitution_and_complement(N, eps, a, nu, nu_max)[0]


@elementwise
def _paper_mu(N, eps, a, nu, nu_max=NU_MAX):
    """mu(N) of the paper's closures, Eqs. (6), (7) and (9): `mu` with its defaults (documented there)."""
    return restitution_and_complement(N, eps, a, nu, nu_max)[4]


CLOSURE_ARGUMENTS = """
    - ``law`` (keyword only): the restitution law e(St), ``"barnocki-davis"`` (default, the
      paper's Eq. 7: eps - e = a (1 + eps)/St, with Eq. 9 exactly), ``"exponential"``
      (e = eps exp(-a/St), Legendre et al. 2005: no onset, e -> 0 smoothly as N -> 0), or a
      function ``law(St, eps, ...)`` returning e (conditions: `granjax.check_closure`).
    - ``correlation_length`` (keyword only): a function ``L(e, nu, ...)`` giving L/d >= 1,
      the correlation length of the energy balance, Eq. (4), in diameters; default L = d,
      the paper's. N then carries a factor (d/L)^(1/2), and so does mu.
    - ``parameters`` (keyword only): {name: value} of the further parameters the law or the
      correlation length take by name (beyond ``St, eps`` and ``e, nu``; ``a`` and ``nu``
      are passed for them); arrays broadcast like the other arguments and are not
      range-checked.
"""


def _is_paper(law, correlation_length, parameters):
    return isinstance(law, str) and law == "barnocki-davis" and correlation_length is None and not parameters


def _paper_arguments(N, eps, a, nu, nu_max):
    # The default nu_max is left out, so that jit folds it into the program as a constant.
    return (N, eps, a, nu) if nu_max is NU_MAX else (N, eps, a, nu, nu_max)


def restitution(N, eps, a, nu, nu_max=NU_MAX, *, law="barnocki-davis", correlation_length=None, parameters=None):
    """Coefficient of restitution e at Bagnold number N: the root of Eq. (9) on [0, eps).

    N(e) of Eq. (9) rises monotonically from N0 = N(e = 0) to infinity as e -> eps, so the
    root is unique for N > N0. For N <= N0 there is no root with e >= 0 and e = 0 is
    returned (the macro-viscous limit), with zero derivatives in every argument; at
    N = N0 exactly, the derivative from below (zero) is returned. Solved by a
    safeguarded Newton iteration of fixed cost (``granjax._solver``) and differentiated
    implicitly (``granjax._inverse``): jit, vmap, grad, jacfwd, jacrev and hessian all
    apply, in every argument. Other closures (``law``, ``correlation_length``) are solved
    and differentiated the same way, by ``granjax._closures``.

    **Arguments:**
    - ``N``: Bagnold number, Eq. (8), dimensionless, finite and >= 0.
    - ``eps``: dry coefficient of restitution, in (0, 1].
    - ``a``: proportionality constant of Eq. (7), > 0.
    - ``nu``: solid volume concentration, in (0, nu_max).
    - ``nu_max``: maximum packing concentration, in (0, 1]; 0.74 for rigid spheres.
    {closures}
    **Returns:** e in [0, eps], broadcast over the arguments in their common float dtype;
    NaN (value and derivatives) where an argument is out of range.
    """
    if _is_paper(law, correlation_length, parameters):
        return _paper_restitution(*_paper_arguments(N, eps, a, nu, nu_max))
    return evaluate(0, N, eps, a, nu, nu_max, law, correlation_length, parameters)


def mu(N, eps, a, nu, nu_max=NU_MAX, *, law="barnocki-davis", correlation_length=None, parameters=None):
    """Stress ratio at Bagnold number N: mu(e(N)), Eq. (6) at the root of Eq. (9).

    Formed from eps - e and 1 - eps rather than from e, so that mu stays accurate to the
    last digits as e -> eps = 1, where mu -> 0 and 1 - e^2 would cancel. mu falls from
    mu(0) = 0.81953... for N <= N0 to mu(eps) as N -> infinity. With a correlation length,
    mu = mu_Eq6(e) (d/L)^(1/2).

    **Arguments:** as for `restitution`:
    - ``N``, ``eps``, ``a``, ``nu``, ``nu_max``;
    {closures}
    **Returns:** mu, dimensionless, broadcast over the arguments in their common float
    dtype; NaN (value and derivatives) where an argument is out of range.
    """
    if _is_paper(law, correlation_length, parameters):
        return _paper_mu(*_paper_arguments(N, eps, a, nu, nu_max))
    return evaluate(1, N, eps, a, nu, nu_max, law, correlation_length, parameters)


for _public in (restitution, mu):
    if _public.__doc__:  # None under python -OO
        _public.__doc__ = _public.__doc__.replace("    {closures}\n", CLOSURE_ARGUMENTS.lstrip("\n"))
