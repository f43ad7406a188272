"""Every closed form of the paper (Eqs. 1-6, 8, 9) against the mpmath reference."""

import itertools

import jax
import jax.numpy as jnp
import mpmath as mp
import numpy as np
import pytest

import granjax
from tests.support import reference

# Relative tolerance per dtype: float64 from the core issue; float32 likewise (~80 ulp).
RTOL = {np.float64: 1e-14, np.float32: 1e-5}
DTYPES = [np.float64, np.float32]



def restitutions(dtype):
    """e over [0, 1), down to a few ulp below the elastic limit of ``dtype``."""
    ulp = np.finfo(dtype).eps
    return [0.0, 1e-8, 0.1, 1 / 3, 0.5, 0.9, 0.95, 0.999, 1 - 2.0**-20, 1 - 64 * ulp, 1 - ulp / 2]


def concentrations(dtype):
    """nu over (0, nu_max), down to a few ulp below nu_max = 0.74 in ``dtype``."""
    nu_max = float(dtype(0.74))
    near = [float(np.nextafter(dtype(nu_max), dtype(0))), nu_max * (1 - 64 * float(np.finfo(dtype).eps))]
    return [1e-3, 0.1, 0.375, 0.4, 0.555, 0.56, 0.7, 0.739, 0.7399] + near


def assert_close(actual, expected, rtol, what):
    actual = np.asarray(actual, dtype=np.float64)
    expected = np.asarray(expected, dtype=np.float64)
    exact_zero = expected == 0
    error = np.abs(actual - expected) / np.where(exact_zero, 1.0, np.abs(expected))
    error = np.where(exact_zero & (actual != 0), np.inf, error)
    worst = int(np.argmax(error))
    assert error[worst] <= rtol, f"{what}: relative error {error[worst]:.3g} > {rtol:g} at index {worst}"


def as_dtype(values, dtype):
    """The values rounded to dtype, and the same numbers as float64 for the reference."""
    rounded = np.asarray(values, dtype=dtype)
    return jnp.asarray(rounded), rounded.astype(np.float64)


@pytest.mark.parametrize("dtype", DTYPES)
def test_stress_ratio(dtype):
    e, e64 = as_dtype(restitutions(dtype) + [1.0, *(1.0 - 1e-3 * k for k in range(1, 20))], dtype)
    mu = granjax.stress_ratio(e)
    assert mu.dtype == dtype
    assert_close(mu, [reference.stress_ratio(x) for x in e64], RTOL[dtype], "mu(e)")


def test_stress_ratio_landmarks():
    """The paper's limits: mu(e = 0) (macro-viscous) and mu(e = eps = 0.95) (grain inertia)."""
    assert granjax.stress_ratio(0.0) == pytest.approx(0.8195340350, abs=1e-10)
    assert granjax.stress_ratio(0.95) == pytest.approx(0.2177356300, abs=1e-10)
    assert granjax.stress_ratio(1.0) == 0.0


@pytest.mark.parametrize("dtype", DTYPES)
def test_linear_concentration_near_random_close_packing(dtype):
    nu, nu64 = as_dtype(concentrations(dtype), dtype)
    nu_max = dtype(0.74)
    lam = granjax.linear_concentration(nu, nu_max)
    assert lam.dtype == dtype
    assert_close(lam, [reference.linear_concentration(x, float(nu_max)) for x in nu64], RTOL[dtype], "lambda")


def test_linear_concentration_textbook_form_would_fail():
    """The corner the rearrangement exists for: the textbook form loses digits near nu_max."""
    nu = 0.74 * (1 - 1e-12)
    textbook = 1 / ((0.74 / nu) ** (1 / 3) - 1)
    exact = float(reference.linear_concentration(nu))
    assert abs(textbook / exact - 1) > 1e-6
    assert float(granjax.linear_concentration(nu)) == pytest.approx(exact, rel=1e-14)


@pytest.mark.parametrize("dtype", DTYPES)
def test_granular_temperature(dtype):
    points = list(itertools.product(restitutions(dtype), [1e-4, 0.0013], [0.5, 40.0]))
    (e, d, rate), (e64, d64, rate64) = zip(*(as_dtype(c, dtype) for c in zip(*points)))
    T = granjax.granular_temperature(e, d, rate)
    assert T.dtype == dtype
    expected = [reference.granular_temperature(*p) for p in zip(e64, d64, rate64)]
    assert_close(T, expected, RTOL[dtype], "T")


def test_granular_temperature_grows_without_bound_at_the_elastic_limit():
    assert granjax.granular_temperature(1.0, 0.0013, 10.0) == np.inf


@pytest.mark.parametrize("dtype", DTYPES)
def test_pressure_and_shear_stress(dtype):
    points = list(itertools.product(restitutions(dtype), [0.4, 0.56], [1.0, 3.7], [1e-6, 0.02], [1000.0]))
    columns = list(zip(*points))
    (e, nu, g0, T, rho), (e64, nu64, g064, T64, rho64) = zip(*(as_dtype(c, dtype) for c in columns))
    p = granjax.pressure(e, nu, g0, T, rho)
    s = granjax.shear_stress(e, nu, g0, T, rho, jnp.asarray(dtype(0.0013)), jnp.asarray(dtype(25.0)))
    assert p.dtype == s.dtype == dtype
    assert_close(p, [reference.pressure(*q) for q in zip(e64, nu64, g064, T64, rho64)], RTOL[dtype], "p")
    d, rate = float(dtype(0.0013)), float(dtype(25.0))
    expected = [reference.shear_stress(*q, d, rate) for q in zip(e64, nu64, g064, T64, rho64)]
    assert_close(s, expected, RTOL[dtype], "s")


def test_stress_ratio_is_the_ratio_of_the_stresses_at_the_temperature_of_eq5():
    """Eqs. (1), (2) and (5) combine to Eq. (6), whatever g0 is."""
    e = jnp.linspace(0.0, 0.99, 12)
    d, rate, nu, rho = 0.0013, 30.0, 0.5, 1000.0
    T = granjax.granular_temperature(e, d, rate)
    for g0 in (1.0, 7.3):
        ratio = granjax.shear_stress(e, nu, g0, T, rho, d, rate) / granjax.pressure(e, nu, g0, T, rho)
        np.testing.assert_allclose(ratio, granjax.stress_ratio(e), rtol=1e-14)


@pytest.mark.parametrize("dtype", DTYPES)
def test_flow_bagnold_number(dtype):
    points = list(itertools.product([0.375, 0.555, 0.7399], [1000.0], [0.0013], [0.3, 80.0], [0.001, 0.007]))
    columns = [as_dtype(c, dtype) for c in zip(*points)]
    arrays, floats = zip(*columns)
    N = granjax.flow_bagnold_number(*arrays, dtype(0.74))
    assert N.dtype == dtype
    nu_max = float(dtype(0.74))
    assert_close(N, [reference.flow_bagnold_number(*q, nu_max) for q in zip(*floats)], RTOL[dtype], "N (Eq. 8)")


@pytest.mark.parametrize("dtype", DTYPES)
def test_bagnold_number(dtype):
    points = [
        (e, eps, a, nu)
        for eps, a, nu in itertools.product([1e-6, 0.5, 0.95, 1.0], [1e-3, 5.0, 1e3], [1e-3, 0.4, 0.7399])
        for e in [0.0, eps / 3, eps * (1 - 1e-3), eps * (1 - 1e-6)]
    ]
    arrays, floats = zip(*(as_dtype(c, dtype) for c in zip(*points)))
    N = granjax.bagnold_number(*arrays, dtype(0.74))
    assert N.dtype == dtype
    nu_max = float(dtype(0.74))
    expected = [reference.bagnold_number(*q, nu_max) for q in zip(*floats)]
    assert_close(N, expected, RTOL[dtype], "N (Eq. 9)")


def test_onset_landmarks():
    """N0 = N(e = 0) for eps = 0.95, a = 5, at the concentrations of the paper's Fig. 2."""
    assert float(granjax.bagnold_number(0.0, 0.95, 5.0, 0.40)) == pytest.approx(88.85936842, abs=1e-8)
    assert float(granjax.bagnold_number(0.0, 0.95, 5.0, 0.56)) == pytest.approx(135.8648045, abs=1e-7)


def test_bagnold_number_is_infinite_at_the_dry_limit():
    assert granjax.bagnold_number(0.95, 0.95, 5.0, 0.4) == np.inf
    assert granjax.bagnold_number(1.0, 1.0, 5.0, 0.4) == np.inf
    assert np.all(np.isfinite(jax.grad(granjax.bagnold_number)(0.5, 1.0, 5.0, 0.4)))


def test_reference_is_independent_of_precision():
    """The reference itself: the same value at 60 and 80 digits."""
    args = (1e9, 1.0, 1e-3, 0.7399)
    at_60 = reference.gap(*args)
    with mp.workdps(80):
        at_80 = reference.gap(*args)
    assert abs(at_60 / at_80 - 1) < mp.mpf(10) ** -40


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("jitted", [False, True], ids=["eager", "jit"])
def test_linear_concentration_down_to_the_smallest_normal_concentration(dtype, jitted):
    """lambda ~ (nu/nu_max)^(1/3) as nu -> 0, to the smallest normal float, with a finite derivative."""
    tiny = float(np.finfo(dtype).tiny)
    exponents = np.linspace(np.log10(tiny), -1, 40)
    nu, nu64 = as_dtype(np.concatenate([[tiny, 2 * tiny], 10.0**exponents[1:]]), dtype)
    nu_max = dtype(0.74)
    function = jax.jit(granjax.linear_concentration) if jitted else granjax.linear_concentration
    expected = [reference.linear_concentration(x, float(nu_max)) for x in nu64]
    assert_close(function(nu, nu_max), expected, RTOL[dtype], "lambda at tiny nu")
    slope = jax.vmap(jax.grad(granjax.linear_concentration), in_axes=(0, None))
    slope = (jax.jit(slope) if jitted else slope)(nu, nu_max)
    # d lambda/d nu = (1/3) q / nu / (q - 1)^2 with q = (nu_max/nu)^(1/3), in high precision.
    q = [(mp.mpf(float(nu_max)) / mp.mpf(x)) ** (mp.mpf(1) / 3) for x in nu64]
    expected_slope = [qk / (3 * mp.mpf(x)) / (qk - 1) ** 2 for qk, x in zip(q, nu64)]
    assert np.all(np.isfinite(np.asarray(slope)))
    assert_close(slope, expected_slope, RTOL[dtype], "d lambda/d nu at tiny nu")


HALF = [jnp.float16, jnp.bfloat16]


@pytest.mark.parametrize("dtype", HALF, ids=["float16", "bfloat16"])
@pytest.mark.parametrize("name", ["mu", "restitution", "linear_concentration", "bagnold_number",
                                  "flow_bagnold_number", "stress_ratio", "pressure"])
def test_half_precision_is_computed_in_float32_and_returned_in_its_own_dtype(dtype, name):
    arguments = {
        "mu": dict(N=[300.0, 2e3, 5e4], eps=0.9, a=5.0, nu=0.5),
        "restitution": dict(N=[300.0, 2e3, 5e4], eps=0.9, a=5.0, nu=0.5),
        "linear_concentration": dict(nu=[1e-3, 0.3, 0.7]),
        "bagnold_number": dict(e=[0.0, 0.3, 0.8], eps=0.9, a=5.0, nu=0.5),
        "flow_bagnold_number": dict(nu=[0.375, 0.555, 0.7], rho_p=1000.0, d=1.3e-3, shear_rate=40.0, viscosity=1e-3),
        "stress_ratio": dict(e=[0.0, 0.5, 0.95]),
        "pressure": dict(e=[0.0, 0.5, 0.95], nu=0.5, g0=3.0, T=0.01, rho_p=1000.0),
    }[name]
    function = getattr(granjax, name)
    half = {key: jnp.asarray(value, dtype) for key, value in arguments.items()}
    single = {key: value.astype(jnp.float32) for key, value in half.items()}  # the same numbers
    result = function(**half)
    assert result.dtype == dtype
    expected = np.asarray(function(**single), np.float64)
    ulp = float(jnp.finfo(dtype).eps)
    np.testing.assert_allclose(np.asarray(result, np.float64), expected, rtol=2 * ulp, atol=0)


def test_the_derivatives_at_the_dry_limit_are_infinite_never_a_finite_slope():
    """At e = eps, N = inf: dN/de = +inf and dN/deps is not finite, in forward and reverse mode."""
    for e, eps in [(0.95, 0.95), (1.0, 1.0), (0.3, 0.3)]:
        point = (e, eps, 5.0, 0.4)
        assert granjax.bagnold_number(*point) == np.inf
        for derivative in (jax.jacfwd, jax.jacrev):
            d_e, d_eps = derivative(granjax.bagnold_number, argnums=(0, 1))(*point)
            assert d_e == np.inf, (point, derivative.__name__, d_e)
            assert not np.isfinite(d_eps), (point, derivative.__name__, d_eps)
        assert jax.grad(granjax.bagnold_number)(*point) == np.inf
    # Just below the limit the derivative is large and finite, and N still rises with e.
    assert 0 < jax.grad(granjax.bagnold_number)(0.95 - 1e-9, 0.95, 5.0, 0.4) < np.inf
