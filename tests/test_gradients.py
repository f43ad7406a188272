"""Derivatives of the inverse e(N) and of mu(N): implicit, exact, and finite at the stiff end."""

import functools

import jax
import jax.numpy as jnp
import mpmath as mp
import numpy as np
import pytest

import granjax
from tests.support import derivatives, reference

ARGNUMS = (0, 1, 2, 3, 4)  # N, eps, a, nu, nu_max: every float argument
FUNCTIONS = {"restitution": granjax.restitution, "mu": granjax.mu}

# (N, eps, a, nu, nu_max), away from the kink at N0 and at least 1e-3 from every bound,
# so that the finite differences of the second-order check (step 1e-4) stay inside the domain.
SMOOTH_POINTS = [
    (500.0, 0.95, 5.0, 0.4, 0.74),
    (3.0e4, 0.5, 0.1, 0.7, 0.74),
    (2.0e3, 0.99, 20.0, 0.2, 0.74),
    (1.0e8, 0.8, 1.0, 0.56, 0.7),
]
# The stiff end: e -> eps, eps = 1, nu -> nu_max.
STIFF_POINTS = [
    (1e15, 1.0, 5.0, 0.4, 0.74),
    (1e12, 1 - 1e-12, 5.0, 0.4, 0.74),
    (1e15, 1.0, 1e-3, 0.7399, 0.74),
    (1e10, 0.95, 1e3, 0.7399, 0.74),
]


@functools.cache
def _directional(name):
    return derivatives.directional(FUNCTIONS[name], SMOOTH_POINTS)


@pytest.mark.parametrize("name", FUNCTIONS)
@pytest.mark.parametrize("point", SMOOTH_POINTS)
def test_second_order_derivatives_match_finite_differences(name, point):
    """check_grads' order-2 checks in both modes, every point of a function in one program."""
    derivatives.assert_second_order(_directional(name), SMOOTH_POINTS.index(point), f"{name} at {point}")


def _sine_with_second_derivative(sign):
    """sin(x) whose first derivative, cos, is right and whose second is ``sign`` sin(x) (right for -1)."""
    @jax.custom_jvp
    def cosine(x):
        return jnp.cos(x)

    cosine.defjvp(lambda primals, tangents: (jnp.cos(primals[0]), sign * jnp.sin(primals[0]) * tangents[0]))

    @jax.custom_jvp
    def sine(x):
        return jnp.sin(x)

    sine.defjvp(lambda primals, tangents: (jnp.sin(primals[0]), cosine(primals[0]) * tangents[0]))
    return lambda x, y: sine(x) * y


def test_the_second_order_check_catches_a_wrong_second_derivative():
    points = [(0.7, 1.3), (2.0, -0.4)]
    right = derivatives.directional(_sine_with_second_derivative(-1.0), points)
    wrong = derivatives.directional(_sine_with_second_derivative(+1.0), points)
    for index in range(len(points)):
        derivatives.assert_second_order(right, index)
        with pytest.raises(AssertionError, match="second derivative"):
            derivatives.assert_second_order(wrong, index)


@pytest.mark.parametrize("name", FUNCTIONS)
@pytest.mark.parametrize("point", SMOOTH_POINTS + STIFF_POINTS)
def test_jacfwd_equals_jacrev(name, point):
    forward = jax.jacfwd(FUNCTIONS[name], argnums=ARGNUMS)(*point)
    reverse = jax.jacrev(FUNCTIONS[name], argnums=ARGNUMS)(*point)
    np.testing.assert_allclose(forward, reverse, rtol=1e-14, atol=0)


def _reference_derivatives(N, eps, a, nu, nu_max, quantity):
    """d(e or mu) / d(N, eps, a, nu, nu_max) of the reference, by mpmath's high-precision differences."""
    point = [mp.mpf(x) for x in (N, eps, a, nu, nu_max)]
    component = 0 if quantity == "restitution" else 1

    def e_of(k):
        def f(x):
            args = list(point)
            args[k] = x
            return reference.inverse(*args)[component]

        return f

    # One-sided where the argument sits on a bound of its domain (eps = 1).
    derivatives = []
    for k in range(5):
        direction = -1 if (k == 1 and point[1] == 1) else 0
        derivatives.append(float(mp.diff(e_of(k), point[k], direction=direction)))
    return np.array(derivatives)


@pytest.mark.parametrize(
    "point",
    [*SMOOTH_POINTS, (1e12, 1 - 1e-12, 5.0, 0.4, 0.74), (1e10, 0.95, 1e3, 0.7399, 0.74), (1e9, 1.0, 5.0, 0.4, 0.74)],
)
def test_implicit_derivative_matches_high_precision_finite_differences(point):
    for name in FUNCTIONS:
        expected = _reference_derivatives(*point, quantity=name)
        actual = np.array(jax.grad(FUNCTIONS[name], argnums=ARGNUMS)(*point))
        np.testing.assert_allclose(actual, expected, rtol=1e-12, atol=0, err_msg=name)


def test_mu_derivative_is_the_chain_rule_through_e():
    point = (2.0e3, 0.9, 5.0, 0.4, 0.74)
    e = granjax.restitution(*point)
    de = jnp.array(jax.grad(granjax.restitution, argnums=ARGNUMS)(*point))
    dmu_de = jax.grad(granjax.stress_ratio)(e)
    np.testing.assert_allclose(jax.grad(granjax.mu, argnums=ARGNUMS)(*point), dmu_de * de, rtol=1e-13)


@pytest.mark.parametrize("name", FUNCTIONS)
def test_exact_zero_derivatives_where_clamped(name):
    f = FUNCTIONS[name]
    N0 = float(granjax.bagnold_number(0.0, 0.95, 5.0, 0.4))
    # N = N0: the derivative from below is returned. eps = 1e-160: N0 ~ 1/eps, whose slope 1/eps^2 overflows.
    for N, eps in ((0.0, 0.95), (1.0, 0.95), (0.5 * N0, 0.95), (N0, 0.95), (1e4, 1e-160)):
        point = (N, eps, 5.0, 0.4, 0.74)
        for derivative in (jax.jacfwd, jax.jacrev):
            gradient = derivative(f, argnums=ARGNUMS)(*point)
            assert all(g == 0.0 for g in gradient), (N, derivative.__name__, gradient)
        hessian = np.array(jax.hessian(f, argnums=ARGNUMS)(*point))
        assert np.all(hessian == 0.0)


@pytest.mark.parametrize("law", ["barnocki-davis", "exponential"])
# Beyond N^2's overflow (float64 1.3e154, float32 1.8e19), the derivative itself still a normal number.
@pytest.mark.parametrize("dtype, N, a", [(jnp.float64, 1e160, 1e150), (jnp.float64, 1e250, 1e240),
                                         (jnp.float32, 3e20, 3e10), (jnp.float32, 3e25, 3e15)])
def test_the_derivative_in_N_beyond_where_N_squared_overflows_follows_the_scaling_in_a_over_N(law, dtype, N, a):
    """mu depends on N and a through a/N alone (beta = A (1 + eps)/N; the exponential law's a/St as well), so
    dmu/dN(N, a) = (1/s) dmu/dN(N/s, a/s) exactly: held against the same derivative 1e150 (float32: 1e10) times
    nearer 1, where N^2 is an ordinary number. -a (1 + eps)/N^2 itself overflows to 0 there."""
    scale = 1e150 if dtype == jnp.float64 else 1e10
    def slope(N, a):
        return jax.grad(lambda N: granjax.mu(N, dtype(0.95), dtype(a), dtype(0.4), law=law))(dtype(N))
    far, near = slope(N, a), slope(N / scale, a / scale)
    assert far.dtype == dtype and near < 0
    np.testing.assert_allclose(float(far) * scale, float(near), rtol=8 * float(jnp.finfo(dtype).eps))


def test_derivative_jumps_at_the_kink_from_zero_to_the_branch():
    N0 = float(granjax.bagnold_number(0.0, 0.95, 5.0, 0.4))
    below = jax.grad(granjax.restitution)(N0, 0.95, 5.0, 0.4)
    above = jax.grad(granjax.restitution)(N0 * (1 + 1e-9), 0.95, 5.0, 0.4)
    # de/dN on the branch at e = 0 is 1/(dN/de) = 1/(N0 d ln N/de).
    slope = jax.grad(lambda e: jnp.log(granjax.bagnold_number(e, 0.95, 5.0, 0.4)))(0.0)
    assert below == 0.0
    assert float(above) == pytest.approx(float(1 / (N0 * slope)), rel=1e-6)


@pytest.mark.parametrize("name", FUNCTIONS)
@pytest.mark.parametrize("point", STIFF_POINTS)
def test_finite_hessians_at_the_stiff_end(name, point):
    hessian = np.array(jax.hessian(FUNCTIONS[name], argnums=ARGNUMS)(*point))
    assert np.all(np.isfinite(hessian)), hessian


@pytest.mark.parametrize("point", [(5.0e3, 0.9, 5.0, 0.4, 0.74), (1e9, 1 - 1e-6, 5.0, 0.7, 0.74)])
def test_hessian_matches_high_precision_second_differences(point):
    """Second derivatives in (eps, a) of mu against mpmath's differences of the reference."""
    N, eps, a, nu, nu_max = point
    hessian = np.array(jax.hessian(granjax.mu, argnums=(1, 2))(*point))

    def mu_of(eps, a):
        return reference.mu(N, eps, a, nu, nu_max)

    at = (mp.mpf(eps), mp.mpf(a))
    expected = np.array([
        [float(mp.diff(mu_of, at, (2, 0))), float(mp.diff(mu_of, at, (1, 1)))],
        [float(mp.diff(mu_of, at, (1, 1))), float(mp.diff(mu_of, at, (0, 2)))],
    ])
    np.testing.assert_allclose(hessian, expected, rtol=1e-11, atol=0)


@pytest.mark.parametrize("name", FUNCTIONS)
def test_no_nan_leaks_through_the_branches_under_vmap(name):
    """A batch mixing clamped, unclamped and stiff points has finite gradients everywhere."""
    N = jnp.array([0.0, 10.0, 88.0, 89.0, 1e3, 1e15])
    eps = jnp.array([0.95, 0.95, 0.95, 0.95, 1.0, 1.0])

    def total(eps):
        return jnp.sum(FUNCTIONS[name](N, eps, 5.0, 0.4))

    gradient = jax.grad(total)(eps)
    assert np.all(np.isfinite(gradient))
    assert np.all(gradient[:3] == 0.0)
