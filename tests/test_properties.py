"""Hypothesis: e(N) is monotone, lies in [0, eps], and inverts Eq. (9), anywhere in the domain."""

import jax.numpy as jnp
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

import granjax
from tests.support import grids


def log_uniform(low, high):
    return st.floats(np.log10(low), np.log10(high)).map(lambda x: 10.0**x)


eps_values = st.one_of(st.just(1.0), log_uniform(1e-6, 1.0), st.floats(1.0, 16.0).map(lambda x: 1 - 10.0**-x))
a_values = log_uniform(1e-3, 1e3)
nu_values = st.one_of(st.floats(1e-3, 0.7399), st.floats(1.0, 4.0).map(lambda x: 0.74 - 10.0**-x))
# N as N0 times a factor above or below 1, and up to 1e15.
log_factor = st.one_of(st.floats(-3.0, 15.0), st.floats(-12.0, -1.0).map(lambda x: np.log10(1 + 10.0**x)))


@settings(max_examples=300, deadline=None)
@given(eps=eps_values, a=a_values, nu=nu_values, first=log_factor, second=log_factor)
def test_monotone_bounded_and_inverting(eps, a, nu, first, second):
    N0 = float(granjax.bagnold_number(0.0, eps, a, nu))
    N = jnp.asarray(np.minimum(N0 * 10.0 ** np.sort([first, second]), 1e15))
    e = granjax.restitution(N, eps, a, nu)

    assert np.all(np.isfinite(e))
    # Monotone up to the accuracy promised for each value (XLA's vectorised code can round
    # an element differently by its position, so equal N may differ by an ulp).
    assert e[0] <= e[1] + 2 * (1e-14 * e[1] + 4e-15), "e(N) must not decrease"
    # As floats, e reaches eps once eps - e < ulp(eps)/2; the gap itself never vanishes.
    assert np.all((0 <= e) & (e <= eps))
    N_float = np.asarray(N)
    assert np.all(e[N_float <= N0] == 0), "clamped to 0 below the onset"
    assert np.all(e[N_float > N0 * (1 + 1e-12)] > 0), "positive above the onset"

    above = np.asarray(N) > N0 * (1 + 1e-15)
    N_again = np.asarray(granjax.bagnold_number(e, eps, a, nu))
    allowed = grids.round_trip_tolerance(e, eps, a, nu, 1e-14, 4e-15, np.float64)
    resolved = above & (np.asarray(e) < eps)
    assert np.all(np.abs(N_again[resolved] / np.asarray(N)[resolved] - 1) <= allowed[resolved])
