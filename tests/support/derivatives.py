"""Derivatives of a scalar function of several scalars against finite differences, to second order, batched.

`directional` checks what ``jax.test_util.check_grads(f, point, order=2, modes=("fwd", "rev"))``
checks, at many points in one compiled program: check_grads differentiates an already
compiled function eagerly, and each of its dozen transformations is a compilation of its
own, paid again for every function (10-30 s apiece here). Along two random directions u and
v (the same for every point, seeded), with check_grads' own step and tolerances:

- first order: the forward-mode and the reverse-mode derivative along u, each against a
  difference of f;
- second order: u^T H v four ways (forward over forward, reverse over forward, forward over
  reverse, reverse over reverse), each against a difference along v of the forward-mode
  derivative along u.

The differences are one order better than check_grads' central one: Richardson's
extrapolation of the central differences at steps h and h/2, error O(h^4) rather than
O(h^2). Along another direction than check_grads' own, its plain difference at h = 1e-4 is
off by 8e-5 relative at one of the smooth points (d2 e at N = 2e3, eps = 0.99, a = 20), an
error a test of the derivatives must not blame on them. The points must lie more than a few
steps from every bound of the domain. Every comparison is kept per point, so that a failure
names its point.
"""

import jax
import jax.numpy as jnp
import numpy as np

STEP = 1e-4
"""check_grads' finite-difference step (its default ``eps``)."""
_SHIFTS = STEP * np.array([1.0, -1.0, 0.5, -0.5])
TOLERANCE = 1e-5
"""check_grads' default absolute and relative tolerance in float64."""
MODES = ("forward over forward", "reverse over forward", "forward over reverse", "reverse over reverse")


def directional(f, points, seed=0):
    """Directional derivatives of ``f(*point)`` at every row of ``points`` (P, n), by every mode and by differences.

    **Returns:** a dict of (P,) float64 arrays: "first" {"forward", "reverse", "difference"} and
    "second" {each of `MODES`, "difference"}.
    """
    points = jnp.asarray(points, jnp.float64)
    u, v = (jnp.asarray(d) for d in np.random.default_rng(seed).standard_normal((2, points.shape[1])))

    def at(x):
        def value(x):
            return f(*x)

        def forward(x):
            return jax.jvp(value, (x,), (u,))[1]

        def reverse(x):
            return jnp.vdot(jax.grad(value)(x), u)

        return {
            "first": {"forward": forward(x), "reverse": reverse(x), "difference": _difference(value, x, u)},
            "second": {
                "forward over forward": jax.jvp(forward, (x,), (v,))[1],
                "reverse over forward": jnp.vdot(jax.grad(forward)(x), v),
                "forward over reverse": jax.jvp(reverse, (x,), (v,))[1],
                "reverse over reverse": jnp.vdot(jax.grad(reverse)(x), v),
                "difference": _difference(forward, x, v),
            },
        }

    return jax.tree.map(np.asarray, jax.jit(jax.vmap(at))(points))


def _difference(g, x, direction):
    """d g(x + t direction)/dt at t = 0: central differences at STEP and STEP/2, extrapolated (Richardson).

    The four shifted points go through one vmapped copy of ``g``, not four, for the compiler's sake.
    """
    at = jax.vmap(g)(x[None, :] + jnp.asarray(_SHIFTS)[:, None] * direction[None, :])
    coarse = (at[0] - at[1]) / (2 * STEP)
    fine = (at[2] - at[3]) / STEP
    return (4 * fine - coarse) / 3


def assert_second_order(derivatives, index, label=""):
    """Every mode at point ``index`` of `directional`'s result agrees with the differences, as check_grads asks."""
    first, second = derivatives["first"], derivatives["second"]
    for mode in ("forward", "reverse"):
        np.testing.assert_allclose(first[mode][index], first["difference"][index], rtol=TOLERANCE, atol=TOLERANCE,
                                   err_msg=f"{label}: first derivative, {mode} mode")
    for mode in MODES:
        np.testing.assert_allclose(second[mode][index], second["difference"][index], rtol=TOLERANCE,
                                   atol=TOLERANCE, err_msg=f"{label}: second derivative, {mode}")
