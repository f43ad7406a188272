"""Random data sets whose optimum often lies on a kink of chi^2: points from below to above the onset N0.

Drawn from an ``np.random.Generator``, so that a seed and a position in the sequence name a set.
"""

import numpy as np

import granjax
from granjax import data


def one_series(rng):
    """Two concentrations, 10 points each from 0.3 to 20 N0, 2-8 % noise, absolute weights; no per-label parameter."""
    eps, a = rng.uniform(0.6, 0.98), 10 ** rng.uniform(-0.5, 1.5)
    noise = rng.uniform(0.02, 0.08)
    concentrations = rng.choice([0.3, 0.45, 0.6], 2, replace=False)
    N = np.concatenate([np.geomspace(float(granjax.bagnold_number(0.0, eps, a, nu)) * 0.3,
                                     float(granjax.bagnold_number(0.0, eps, a, nu)) * 20, 10) for nu in concentrations])
    nu = np.repeat(concentrations, 10)
    mu = np.asarray(granjax.mu(N, eps, a, nu)) * rng.lognormal(0, noise, len(N))
    return data.BagnoldData.from_arrays(N=N, mu=mu, nu=nu, mu_err=noise * mu), {}


def per_fluid(rng, fluids=(2, 4)):
    """``fluids`` (a range, both ends included; 2-4) with their own a and a shared eps, 8 points each from 0.3 to
    30 N0; per = {"a": "fluid"}."""
    fluids = int(rng.integers(fluids[0], fluids[1] + 1))
    eps = rng.uniform(0.6, 0.98)
    noise = rng.uniform(0.02, 0.08)
    N, nu, mu, fluid = [], [], [], []
    for f in range(fluids):
        a = 10 ** rng.uniform(-0.5, 1.7)
        c = float(rng.choice([0.3, 0.45, 0.6]))
        onset = float(granjax.bagnold_number(0.0, eps, a, c))
        n = np.geomspace(onset * 0.3, onset * 30, 8)
        N.append(n)
        nu.append(np.full(8, c))
        mu.append(np.asarray(granjax.mu(n, eps, a, c)) * rng.lognormal(0, noise, 8))
        fluid += [f"fluid{f}"] * 8
    N, nu, mu = (np.concatenate(x) for x in (N, nu, mu))
    return data.BagnoldData.from_arrays(N=N, mu=mu, nu=nu, mu_err=noise * mu, fluid=np.array(fluid)), {"a": "fluid"}
