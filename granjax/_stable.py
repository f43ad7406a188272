"""Two elementary forms whose textbook derivatives fail in floating point at the stiff end.

As e -> eps = 1 at large N, the fluctuation factor h and the gap beta h become so small
that h^2 underflows (XLA on CPU flushes subnormals to zero), while h, beta and the answers
themselves are still ordinary numbers. Autodiff of x/y forms x/y^2, and of sqrt(c + beta h)
forms 1/sqrt(.) of an underflowed sum: both give 0/0. These rules give the same values
with derivatives free of any square of a small number.
"""

import jax
import jax.numpy as jnp

__all__ = [
    "quotient",
    "root_of_gap_sum",
]


@jax.custom_jvp
def quotient(x, y):
    """x / y, with the derivative (dx - (x/y) dy) / y instead of dx/y - x dy/y^2."""
    return x / y


@quotient.defjvp
def _quotient_jvp(primals, tangents):
    x, y = primals
    dx, dy = tangents
    ratio = quotient(x, y)
    return ratio, quotient(dx - ratio * dy, y)


@jax.custom_jvp
def root_of_gap_sum(c, beta, h):
    """(c + beta h)^(1/2) for c, beta, h >= 0, exact where beta h underflows and c = 0.

    Used for (1 - e)^(1/2) = (1 - eps + beta h)^(1/2): for eps = 1 (c = 0) it is
    beta^(1/2) h^(1/2), whose factors do not underflow when their product does. The
    derivative (dc + h dbeta + beta dh) / (2 root) is formed the same way, so that the
    one-sided derivative in eps at eps = 1 stays finite and right.
    """
    elastic = c == 0
    return jnp.where(elastic, jnp.sqrt(beta) * jnp.sqrt(h), jnp.sqrt(jnp.where(elastic, jnp.ones_like(c), c + beta * h)))


@root_of_gap_sum.defjvp
def _root_of_gap_sum_jvp(primals, tangents):
    c, beta, h = primals
    dc, dbeta, dh = tangents
    root = root_of_gap_sum(c, beta, h)
    return root, quotient(dc + h * dbeta + beta * dh, 2 * root)
