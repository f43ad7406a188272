"""Parameter grids spanning the ranges the core issue promises, with their corners."""

import itertools

import numpy as np

from tests.support import reference

EPS = [1e-6, 1e-3, 0.1, 0.5, 0.95, 1 - 1e-6, 1 - 2.0**-52, 1.0]
A = [1e-3, 0.1, 5.0, 1e3]
NU = [1e-3, 0.1, 0.4, 0.56, 0.7, 0.7399]
ABOVE_ONSET = [1e-12, 1e-8, 1e-4, 1e-2]
N_MAX = 1e15


def onset(eps, a, nu, nu_max=reference.NU_MAX):
    """N0 = N(e = 0), in high precision, as a float."""
    return float(reference.bagnold_number(0, eps, a, nu, nu_max))


def inverse_grid(dtype=np.float64, eps_values=EPS, a_values=A, nu_values=NU, per_decade=None):
    """Points (N, eps, a, nu) from just above N0 up to 1e15, rounded to ``dtype``."""
    points = []
    for eps, a, nu in itertools.product(eps_values, a_values, nu_values):
        eps, a, nu = (float(dtype(x)) for x in (eps, a, nu))
        N0 = onset(eps, a, nu, float(dtype(reference.NU_MAX)))
        Ns = [N0 * (1 + x) for x in ABOVE_ONSET]
        if N0 < N_MAX:
            Ns += list(np.geomspace(N0 * 1.1, N_MAX, 6))
        points += [(N, eps, a, nu) for N in Ns]
    return np.array(points, dtype=dtype)


def reference_inverse(points, nu_max=reference.NU_MAX):
    """(e, mu) from the mpmath reference at exactly the given float inputs, as float64."""
    e, mu = [], []
    for N, eps, a, nu in points.astype(np.float64):
        e_ref, mu_ref, _ = reference.inverse(N, eps, a, nu, nu_max)
        e.append(float(e_ref))
        mu.append(float(mu_ref))
    return np.array(e), np.array(mu)


def round_trip_tolerance(e, eps, a, nu, e_rtol, e_atol, dtype):
    """Allowed |N(e(N))/N - 1|: an error in e within its target, times d ln N/de, plus rounding.

    The round trip goes through the float e, so it can be no better than the conditioning
    of N on e allows: d ln N/de ~ 1/(eps - e) becomes huge as e -> eps.
    """
    import jax
    import jax.numpy as jnp

    import granjax

    def log_N(e, eps, a, nu):
        return jnp.log(granjax.bagnold_number(e, eps, a, nu))

    slope = jax.vmap(jax.grad(log_N))(*jnp.broadcast_arrays(e, eps, a, nu))
    ulp = np.finfo(dtype).eps
    e_error = e_rtol * np.abs(e) + e_atol + ulp * np.abs(e)
    return np.abs(np.asarray(slope)) * e_error + 16 * ulp
