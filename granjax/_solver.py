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
h^2 = (1 - eps + beta h) g(eps), whose positive root q(g(eps)) (the hint of the core
issue, written in h) is the start. J increases and 1 + e lies in [1, 1 + eps] on
[0, eps], so g(eps)/(1 + eps) <= g(e) <= g(0), and the root lies between q at those two
values. As q(g) grows more slowly than g (like g^(1/2) where 1 - eps dominates, like g
where beta h does), q(k g) <= k q(g) for k >= 1 and q(k g) >= k q(g) for k <= 1: so
[q(g(eps))/(1 + eps), q(g(eps)) g(0)/g(eps)], intersected with h <= h(0) and
delta <= eps, brackets the root, at the cost of one division. The bracket is known
before any iteration and is widened by far more than its rounding.

Iteration. Every point runs the same number of Newton steps (`NEWTON_STEPS`), so the
cost is fixed and vmap never waits on a slow point. A step that leaves the bracket is
replaced by bisection, and the bracket shrinks with the sign of f at each iterate.

Two parameters. f depends on (N, eps, a, nu, nu_max) only through beta and eps, and so
does the onset of the macro-viscous clamp (N <= N0 is beta h(0) >= eps). The root is a
function h(beta, eps) of two arguments: the solver and its implicit derivative see only
those, and the linear concentration (with its cube root) is evaluated once, outside.
"""

import jax
import jax.numpy as jnp

from ._kinetic import fluctuation_factor_squared_per_gap
from ._stable import quotient

__all__ = [
    "NEWTON_STEPS",
    "macroviscous",
    "macroviscous_fluctuation_factor",
    "residual",
    "solve_fluctuation_factor",
]

NEWTON_STEPS = {jnp.dtype("float64"): 4, jnp.dtype("float32"): 3}
"""Newton steps by dtype: the fewest that reach full precision (benchmarks/work_precision.py)."""


def residual(h, beta, eps):
    """f(h) = h - ((1 - eps)/h + beta) g(eps - beta h): zero at the root of Eq. (9).

    (1 - eps + beta h) g / h, written so that beta h is never divided by h: f stays right
    where beta h underflows (eps = 1, N beyond ~1e154; XLA on CPU flushes subnormals to
    zero), and `quotient` keeps h^2 out of its derivative. Of the equivalent residuals
    this one is the closest to linear in h (module docstring). A closed form,
    differentiable in h, beta and eps (the implicit rule differentiates it).
    """
    delta = beta * h
    one_minus_e = (1 - eps) + delta
    return h - (quotient(1 - eps, h) + beta) * fluctuation_factor_squared_per_gap(eps - delta, one_minus_e)


def macroviscous_fluctuation_factor(eps):
    """h(0) = (15 / (2 J(0)))^(1/2), the value of h wherever e is clamped to 0."""
    return jnp.sqrt(fluctuation_factor_squared_per_gap(jnp.zeros_like(eps), jnp.ones_like(eps)))


def macroviscous(beta, eps):
    """True where N <= N0 = N(e = 0): there e < 0 would solve Eq. (9), and e is clamped to 0.

    N <= N0 = A (1 + eps) h(0) / eps is beta h(0) >= eps; beta = inf (N = 0) is clamped too.
    """
    return beta * macroviscous_fluctuation_factor(eps) >= eps


def _quadratic_root(beta, one_minus_eps, g):
    """Positive root of h^2 = (1 - eps + beta h) g, free of overflow and underflow."""
    beta_g = beta * g
    return 0.5 * (beta_g + jnp.hypot(beta_g, 2 * jnp.sqrt(one_minus_eps * g)))


def solve_fluctuation_factor(beta, eps, newton_steps=None):
    """h at the root of Eq. (9) for given beta and eps, without derivatives; h(0) where clamped.

    **Arguments:** float arrays of one dtype and shape; ``newton_steps`` overrides
    `NEWTON_STEPS` (for the benchmarks). NaN in, NaN out.
    """
    if newton_steps is None:
        newton_steps = NEWTON_STEPS.get(jnp.dtype(beta.dtype), max(NEWTON_STEPS.values()))
    h_at_zero = macroviscous_fluctuation_factor(eps)
    one_minus_eps = 1 - eps
    g_at_eps = fluctuation_factor_squared_per_gap(eps, one_minus_eps)
    start = _quadratic_root(beta, one_minus_eps, g_at_eps)
    # The root of the quadratic grows more slowly than g (between g^(1/2) and g), so scaling
    # the start by the bounds' ratios to g(eps) brackets the root (module docstring). The
    # bounds are exact in real arithmetic: widen them by far more than their rounding.
    margin = jnp.sqrt(jnp.finfo(beta.dtype).eps)
    low = start / (1 + eps) * (1 - margin)
    high = jnp.minimum(start * (h_at_zero**2 / g_at_eps), jnp.minimum(h_at_zero, eps / beta)) * (1 + margin)

    def f(h):
        return residual(h, beta, eps)

    def newton_step(_, state):
        h, low, high = state
        value, slope = jax.jvp(f, (h,), (jnp.ones_like(h),))
        low = jnp.where(value < 0, h, low)
        high = jnp.where(value > 0, h, high)
        newton = h - value / slope
        inside = (newton >= low) & (newton <= high)
        return jnp.where(inside, newton, 0.5 * (low + high)), low, high

    h, _, _ = jax.lax.fori_loop(0, newton_steps, newton_step, (start, low, high), unroll=True)
    return jnp.where(macroviscous(beta, eps), h_at_zero, h)
