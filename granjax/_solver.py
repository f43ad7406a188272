"""The root of Eq. (9): a safeguarded Newton iteration of fixed cost on a bounded unknown.

Eq. (9) cannot be inverted in closed form, and e itself is a poor unknown: as e -> eps
the gap delta = eps - e cancels. The iteration solves instead for

    h = [15 (1 - e^2) / (2 J(e))]^(1/2) = d shear_rate / T^(1/2),

the dimensionless inverse fluctuation velocity of Eq. (5). With beta = A (1 + eps) / N
and A = a lambda^(1/2), Eq. (9) reads delta = beta h, and h^2 = (1 - e) g(e) with
g(e) = 15 (1 + e) / (2 J(e)) becomes

    f(h) = h - (1 - eps + beta h) g(eps - beta h) / h = 0.

Three properties make h the right unknown:
- It is bounded: h falls from h(0) = 4.13 at e = 0 to h(eps), which is 0 for eps = 1.
- delta = beta h inherits the relative precision of h, since beta is a closed form; so
  eps - e is accurate to a few ulp even where it is 1e-300, and so is 1 - e = 1 - eps + delta.
- f is rational in h: the iteration needs no exp or log, only products and quotients.
  Of the equivalent residuals (h^2 - (1 - e) g, its logarithm, h - ((1 - e) g)^(1/2)) this
  one is the closest to linear, and Newton on it converges fastest over the whole range.

Start and bracket. Freezing g at e = eps turns f into the quadratic
h^2 = (1 - eps + beta h) g(eps), whose positive root (the hint of the core issue, written
in h) is the start. J increases and 1 + e lies in [1, 1 + eps] on [0, eps], so
g(eps)/(1 + eps) <= g(e) <= g(0); the same quadratic at those two values brackets the
root (h grows with g), and h <= h(0) and delta <= eps bound it too. The bracket is known
before any iteration and is widened by far more than its rounding.

Iteration. Every point runs the same number of Newton steps (`NEWTON_STEPS`), so the
cost is fixed and vmap never waits on a slow point. A step that leaves the bracket is
replaced by bisection, and the bracket shrinks with the sign of f at each iterate.
"""

import jax
import jax.numpy as jnp

from ._bagnold import amplitude
from ._domain import in_domain
from ._kinetic import fluctuation_factor_squared_per_gap
from ._stable import quotient

NEWTON_STEPS = {jnp.dtype("float64"): 4, jnp.dtype("float32"): 3}
"""Newton steps by dtype: the fewest that reach full precision (benchmarks/work_precision.py)."""


def gap_per_fluctuation_factor(N, eps, a, nu, nu_max):
    """beta = A (1 + eps) / N = (eps - e) / h, by Eq. (9)."""
    return amplitude(a, nu, nu_max) * (1 + eps) / N


def residual(h, N, eps, a, nu, nu_max):
    """f(h) = h - (1 - eps + beta h) g(eps - beta h) / h: zero at the root of Eq. (9).

    A closed form, differentiable in h and in every parameter (used by the implicit rule).
    Of the equivalent forms, this one is the closest to linear in h over the whole range:
    h - beta g for eps = 1, and nearly so near e = 0 (see the module docstring).
    """
    return _residual_at(h, gap_per_fluctuation_factor(N, eps, a, nu, nu_max), eps)


def _residual_at(h, beta, eps):
    # (1 - e) g / h written as ((1 - eps)/h + beta) g: the same number, but beta h is never
    # divided by h, so f stays right where beta h underflows (eps = 1, N beyond ~1e154;
    # XLA on CPU flushes subnormals to zero). `quotient` keeps h^2 out of the derivative.
    delta = beta * h
    one_minus_e = (1 - eps) + delta
    return h - (quotient(1 - eps, h) + beta) * fluctuation_factor_squared_per_gap(eps - delta, one_minus_e)


def macroviscous_fluctuation_factor(eps):
    """h(0) = (15 / (2 J(0)))^(1/2), the value of h wherever e is clamped to 0."""
    return jnp.sqrt(fluctuation_factor_squared_per_gap(jnp.zeros_like(eps), jnp.ones_like(eps)))


def macroviscous(N, eps, a, nu, nu_max):
    """True where N <= N0 = N(e = 0) of Eq. (9): there e < 0 would solve it, and e is clamped to 0."""
    N0 = amplitude(a, nu, nu_max) * (1 + eps) * macroviscous_fluctuation_factor(eps) / eps
    return N <= N0


def _quadratic_root(beta, one_minus_eps, g):
    """Positive root of h^2 = (1 - eps + beta h) g, free of overflow and underflow."""
    beta_g = beta * g
    return 0.5 * (beta_g + jnp.hypot(beta_g, 2 * jnp.sqrt(one_minus_eps * g)))


def solve_fluctuation_factor(N, eps, a, nu, nu_max, newton_steps=None):
    """h at the root of Eq. (9), without derivatives; h(0) where N <= N0.

    **Arguments:** float arrays of one dtype and shape; ``newton_steps`` overrides
    `NEWTON_STEPS` (for the benchmarks).

    **Returns:** h, with NaN where any argument is out of its domain.
    """
    if newton_steps is None:
        newton_steps = NEWTON_STEPS.get(jnp.dtype(N.dtype), max(NEWTON_STEPS.values()))
    clamped = macroviscous(N, eps, a, nu, nu_max)
    h_at_zero = macroviscous_fluctuation_factor(eps)
    one_minus_eps = 1 - eps
    beta = gap_per_fluctuation_factor(N, eps, a, nu, nu_max)
    g_at_eps = fluctuation_factor_squared_per_gap(eps, one_minus_eps)
    margin = jnp.sqrt(jnp.finfo(N.dtype).eps)
    low = _quadratic_root(beta, one_minus_eps, g_at_eps / (1 + eps)) * (1 - margin)
    high = jnp.minimum(_quadratic_root(beta, one_minus_eps, h_at_zero**2), jnp.minimum(h_at_zero, eps / beta))
    high = high * (1 + margin)
    h = jnp.clip(_quadratic_root(beta, one_minus_eps, g_at_eps), low, high)

    def f(h):
        return _residual_at(h, beta, eps)

    def newton_step(_, state):
        h, low, high = state
        value, slope = jax.jvp(f, (h,), (jnp.ones_like(h),))
        low = jnp.where(value < 0, h, low)
        high = jnp.where(value > 0, h, high)
        newton = h - value / slope
        inside = (newton >= low) & (newton <= high)
        return jnp.where(inside, newton, 0.5 * (low + high)), low, high

    h, _, _ = jax.lax.fori_loop(0, newton_steps, newton_step, (h, low, high))
    h = jnp.where(clamped, h_at_zero, h)
    valid = in_domain(N=N, eps=eps, a=a, nu=nu, nu_max=nu_max)
    return jnp.where(valid, h, jnp.full_like(h, jnp.nan))
