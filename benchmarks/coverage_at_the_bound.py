"""Coverage of the profile-likelihood intervals near eps = 1, counting every replicate.

    python -m benchmarks.coverage_at_the_bound [--replicates 100] [--eps 0.995] [--seed 2026]

Each replicate is 30 points made at (eps, a = 3) with 2 % Gaussian noise and absolute weights,
fitted by granjax.fit.fit. A replicate covers a parameter at a level when the fit exits 0 (a
result to trust, inside the range or on the physical bound eps = 1) and the truth lies in its
interval; every other replicate counts as a miss, so that a fit that gives up near the bound
lowers the coverage rather than drop out of it. Writes benchmarks/results/coverage_at_the_bound.md.
"""

from benchmarks import _common  # noqa: F401
import jax

jax.config.update("jax_enable_x64", True)

import argparse  # noqa: E402
import pathlib  # noqa: E402
import warnings  # noqa: E402

import numpy as np  # noqa: E402

import granjax  # noqa: E402
from granjax import data, fit  # noqa: E402

N = np.geomspace(30, 3e4, 30)
NU = np.tile([0.4, 0.5, 0.6], 10)
A = 3.0


def covered(interval, truth):
    low, high = interval
    return low is not None and high is not None and low <= truth <= high


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--replicates", type=int, default=100)
    parser.add_argument("--eps", type=float, default=0.995)
    parser.add_argument("--seed", type=int, default=2026)
    args = parser.parse_args()
    truth = {"eps": args.eps, "a": A}
    mu_true = np.asarray(granjax.mu(N, args.eps, A, NU))
    rng = np.random.default_rng(args.seed)
    hits = {(name, level): 0 for name in truth for level in fit.LEVELS}
    outcomes = {}
    rows = []
    for index in range(args.replicates):
        mu = mu_true * (1 + 0.02 * rng.standard_normal(len(N)))
        dataset = data.BagnoldData.from_arrays(N=N, mu=mu, nu=NU, mu_err=0.02 * mu_true, name=f"replicate {index}")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            result = fit.fit(dataset)
        outcome = ("at bound" if result.bound else "inside") if result.trusted else result.message
        outcomes[outcome] = outcomes.get(outcome, 0) + 1
        for name in truth:
            for level in fit.LEVELS:
                hits[(name, level)] += bool(result.trusted and result.intervals is not None
                                            and covered(result.intervals[name][level], truth[name]))
        rows.append(f"| {index} | {outcome} | {result['eps']:.8g} | {result['a']:.6g} | {result.chi2:.6g} |")
        print(rows[-1], flush=True)
    lines = ["# Coverage of the intervals near eps = 1", "",
             f"{args.replicates} replicates of 30 points at eps = {args.eps:g}, a = {A:g}, 2 % noise, absolute "
             f"weights, seed {args.seed}; every replicate counted (one not to trust is a miss).", "",
             "| parameter | level | coverage |", "|---|---|---|",
             *(f"| {name} | {level} | {count / args.replicates:.3f} |" for (name, level), count in hits.items()),
             "", "| outcome | replicates |", "|---|---|", *(f"| {key} | {value} |" for key, value in outcomes.items()),
             "", "| replicate | outcome | eps | a | chi2 |", "|---|---|---|---|---|", *rows]
    out = pathlib.Path(__file__).parent / "results" / "coverage_at_the_bound.md"
    out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines[:12]))


if __name__ == "__main__":
    main()
