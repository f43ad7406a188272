"""The inverse of Eq. (9), e(N), and mu(N) against the reference, over the whole promised range.

Targets (core issue): float64, mu to a relative 1e-14 and |e - e_ref| <= 1e-14 |e_ref| + 4e-15;
float32, 1e-5 and 1e-5 |e_ref| + 4e-6. The grid visits the three hard corners: nu -> nu_max
(lambda cancels), e -> eps = 1 (1 - e^2 cancels) and e -> eps generally (eps - e cancels).
"""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import granjax
from tests.support import grids

TARGET = {  # (relative tolerance of mu, relative and absolute tolerance of e)
    np.float64: (1e-14, 1e-14, 4e-15),
    np.float32: (1e-5, 1e-5, 4e-6),
}


@functools.cache
def grid_with_reference(dtype):
    points = grids.inverse_grid(dtype)
    e_ref, mu_ref = grids.reference_inverse(points, float(dtype(0.74)))
    return points, e_ref, mu_ref


def e_excess(e, e_ref, dtype):
    """|e - e_ref| over its allowed error; <= 1 passes."""
    _, rel, floor = TARGET[dtype]
    return np.abs(np.asarray(e, np.float64) - e_ref) / (rel * np.abs(e_ref) + floor)


def mu_excess(mu, mu_ref, dtype):
    return np.abs(np.asarray(mu, np.float64) - mu_ref) / (TARGET[dtype][0] * mu_ref)


def describe(points, index):
    N, eps, a, nu = points[index]
    return f"N={N!r}, eps={eps!r}, a={a!r}, nu={nu!r}"


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_restitution_and_mu_match_the_reference(dtype):
    points, e_ref, mu_ref = grid_with_reference(dtype)
    columns = [jnp.asarray(c) for c in points.T]
    e = jax.jit(granjax.restitution)(*columns, dtype(0.74))
    mu = jax.jit(granjax.mu)(*columns, dtype(0.74))
    assert e.dtype == mu.dtype == dtype
    assert np.all((e >= 0) & (e <= columns[1])), "e outside [0, eps]"
    excess = e_excess(e, e_ref, dtype)
    worst = int(np.argmax(excess))
    assert excess[worst] <= 1, f"e off by {excess[worst]:.3g} x its target at {describe(points, worst)}"
    excess = mu_excess(mu, mu_ref, dtype)
    worst = int(np.argmax(excess))
    assert excess[worst] <= 1, f"mu off by {excess[worst]:.3g} x its target at {describe(points, worst)}"


def test_the_grid_visits_the_hard_corners():
    points, e_ref, _ = grid_with_reference(np.float64)
    N, eps, a, nu = points.T
    gap = eps - e_ref
    assert np.any((eps == 1.0) & (gap < 1e-20)), "e -> eps = 1"
    assert np.any((eps < 1.0) & (gap < 1e-12 * eps)), "e -> eps < 1"
    assert np.any(nu >= 0.7399), "nu -> nu_max"
    assert np.any(np.abs(N / np.array([grids.onset(*p[1:]) for p in points]) - 1) <= 1.1e-12), "N -> N0"


def test_paper_fig2_values():
    """The paper's parameters: the onset of the grain-inertia branch and its two limits."""
    N0 = granjax.bagnold_number(0.0, 0.95, 5.0, 0.40)
    assert granjax.restitution(N0, 0.95, 5.0, 0.40) == 0.0
    assert granjax.mu(N0, 0.95, 5.0, 0.40) == pytest.approx(0.8195340350, abs=1e-10)
    assert granjax.mu(1e15, 0.95, 5.0, 0.40) == pytest.approx(0.2177356300, abs=1e-10)


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_round_trip_from_N(dtype):
    """bagnold_number(restitution(N)) = N, to within the conditioning of N on the rounded e."""
    points, _, _ = grid_with_reference(dtype)
    N, eps, a, nu = (jnp.asarray(c) for c in points.T)
    above = np.asarray(N > granjax.bagnold_number(jnp.zeros_like(N), eps, a, nu))
    e = granjax.restitution(N, eps, a, nu)
    N_again = granjax.bagnold_number(e, eps, a, nu)
    _, rel, floor = TARGET[dtype]
    allowed = grids.round_trip_tolerance(e, eps, a, nu, rel, floor, dtype)
    # Where the rounded e reaches eps, N is infinite: the float e carries no more information.
    finite = np.asarray(e < eps) & above
    error = np.abs(np.asarray(N_again / N) - 1)
    bad = np.flatnonzero(finite & ~(error <= allowed))
    assert bad.size == 0, f"{bad.size} points, e.g. {describe(points, bad[0])}: {error[bad[0]]:.3g} > {allowed[bad[0]]:.3g}"
    assert np.all(np.isinf(np.asarray(N_again)[above & ~finite]))


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_round_trip_from_e(dtype):
    """restitution(bagnold_number(e)) = e, for e over [0, eps)."""
    eps = jnp.asarray(np.array([1e-6, 0.3, 0.95, 1 - 1e-6, 1.0], dtype)[:, None])
    fraction = jnp.asarray(np.array([0.0, 1e-9, 0.1, 0.5, 0.9, 0.999, 1 - 1e-6], dtype)[None, :])
    eps, fraction = jnp.broadcast_arrays(eps, fraction)
    e = eps * fraction
    for a, nu in [(5.0, 0.4), (1e-3, 0.7399), (1e3, 1e-3)]:
        a, nu = dtype(a), dtype(nu)
        e_again = granjax.restitution(granjax.bagnold_number(e, eps, a, nu), eps, a, nu)
        # N carries a few ulp; de/d ln N = 1/(d ln N/de) turns them into an error in e.
        slope = jax.vmap(jax.grad(lambda e, eps: jnp.log(granjax.bagnold_number(e, eps, a, nu))))(
            e.ravel(), eps.ravel()
        ).reshape(e.shape)
        _, rel, floor = TARGET[dtype]
        allowed = rel * np.abs(e) + floor + 16 * np.finfo(dtype).eps / np.abs(slope)
        assert np.all(np.abs(e_again - e) <= allowed), (a, nu)


def test_clamped_below_onset():
    N0 = float(granjax.bagnold_number(0.0, 0.95, 5.0, 0.4))
    N = jnp.array([0.0, 1e-300, 1.0, N0 * (1 - 1e-15), N0])
    np.testing.assert_array_equal(granjax.restitution(N, 0.95, 5.0, 0.4), 0.0)
    np.testing.assert_array_equal(granjax.mu(N, 0.95, 5.0, 0.4), granjax.stress_ratio(0.0))


def test_monotone_across_the_onset():
    N0 = float(granjax.bagnold_number(0.0, 0.95, 5.0, 0.4))
    N = jnp.asarray(N0 * np.array([0.5, 1 - 1e-12, 1.0, 1 + 1e-14, 1 + 1e-12, 1 + 1e-9, 1.5, 1e3]))
    e = np.asarray(granjax.restitution(N, 0.95, 5.0, 0.4))
    assert np.all(np.diff(e) >= 0)
    assert e[3] < 1e-13


def test_broadcasting_like_a_ufunc():
    N = jnp.geomspace(10.0, 1e6, 7)[:, None]
    eps = jnp.array([0.5, 0.95, 1.0])[None, :]
    mu = granjax.mu(N, eps, 5.0, 0.4)
    assert mu.shape == (7, 3)
    for j in range(3):
        np.testing.assert_array_equal(mu[:, j], granjax.mu(N[:, 0], eps[0, j], 5.0, 0.4))


def test_jit_and_vmap_agree_with_eager():
    N = jnp.geomspace(10.0, 1e12, 9)
    eager = granjax.mu(N, 0.9, 5.0, 0.5)
    np.testing.assert_array_equal(jax.jit(granjax.mu)(N, 0.9, 5.0, 0.5), eager)
    batched = jax.vmap(granjax.mu, in_axes=(0, None, None, None))(N, 0.9, 5.0, 0.5)
    np.testing.assert_allclose(batched, eager, rtol=1e-15)
    over_eps = jax.vmap(granjax.restitution, in_axes=(None, 0, None, None))(1e4, jnp.array([0.3, 0.95, 1.0]), 5.0, 0.4)
    np.testing.assert_allclose(over_eps, [granjax.restitution(1e4, x, 5.0, 0.4) for x in (0.3, 0.95, 1.0)], rtol=1e-15)


def test_float32_stays_float32_and_mixing_promotes():
    f32 = jnp.float32
    assert granjax.mu(f32(500.0), f32(0.95), f32(5.0), f32(0.4)).dtype == jnp.float32
    assert granjax.mu(f32(500.0), 0.95, 5.0, 0.4).dtype == jnp.float32  # Python scalars are weak
    assert granjax.mu(f32(500.0), jnp.float64(0.95), 5.0, 0.4).dtype == jnp.float64
    assert granjax.restitution(500, 0.95, 5, 0.4).dtype == jnp.float64  # integers -> default float
