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


def write_labels_csv(path, labels, eps=0.9, seed=0, points=(3, 10), noise=0.02):
    """Write a file of ``labels`` series, each of 3-10 points (``points``) at one concentration, with its own a
    (log-uniform in [1, 5]) and the shared ``eps``, times log-normal noise, with mu_err; return {label: a}.

    Each label's N spread over [100, 3e4], above its onset N0 and down to where mu depends on a: each label's a
    is determined by its points."""
    rng = np.random.default_rng(seed)
    lines = ["N,mu,nu,mu_err,series"]
    truth = {}
    for label in range(labels):
        name = f"run{label:04d}"
        a = float(np.exp(rng.uniform(0.0, np.log(5.0))))
        nu = float(rng.uniform(0.4, 0.6))
        count = int(rng.integers(points[0], points[1] + 1))
        N = np.geomspace(100.0, 3e4, count) * rng.lognormal(0.0, 0.1, count)
        mu = np.asarray(granjax.mu(N, eps, a, nu)) * rng.lognormal(0.0, noise, count)
        truth[name] = a
        lines += [f"{n!r},{m!r},{nu!r},{noise * m!r},{name}" for n, m in zip(N.tolist(), mu.tolist())]
    path.write_text("\n".join(lines) + "\n")
    return truth
