"""Synthetic data sets at chosen parameters, for the fit tests (written as CSV, loaded as a user would)."""

import numpy as np

import granjax


def write_csv(path, eps, a, concentrations, N_range=(10.0, 1e4), per_series=12, noise=0.05, seed=0,
              with_errors=True):
    """Write mu(N) at (eps, a) times log-normal noise to ``path``; return the path."""
    rng = np.random.default_rng(seed)
    lines = ["# synthetic: true", f"# test data at eps = {eps}, a = {a}, seed {seed}"]
    lines.append("N,mu,nu,mu_err,series" if with_errors else "N,mu,nu,series")
    for nu in concentrations:
        N = np.geomspace(*N_range, per_series)
        mu = np.asarray(granjax.mu(N, eps, a, nu)) * rng.lognormal(0.0, noise, per_series)
        for n, m in zip(N, mu):
            row = [repr(float(n)), repr(float(m)), repr(nu)]
            if with_errors:
                row.append(repr(float(noise * m)))
            lines.append(",".join(row + [f"nu{nu}"]))
    path.write_text("\n".join(lines) + "\n")
    return path
