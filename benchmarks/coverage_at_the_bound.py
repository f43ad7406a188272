"""Coverage of the profile-likelihood intervals near eps = 1, counting every replicate.

    python -m benchmarks.coverage_at_the_bound [--replicates 300] [--eps 0.995 1] [--seed 2026]

Each replicate is 30 points made at (eps, a = 3) with 2 % Gaussian noise and absolute weights,
fitted by granjax.fit.fit. A replicate covers a parameter at a level when the fit exits 0 (a
result to trust, inside the range or on the physical bound eps = 1) and the truth lies in its
interval; every other replicate counts as a miss, so that a fit that gives up near the bound
lowers the coverage rather than drop out of it.

Beside granjax's coverage stands that of the exact likelihood ratio at the truth, computed by
brute force without granjax.fit: chi^2 minimised over eps in (0, 1] on a grid of ln(1 - eps)
refined by bounded Brent (and eps = 1 itself), then over a by bounded Brent, against the
same chi^2_1 threshold. The two columns agree when the intervals are the profile's own; where
both fall short of the level, the shortfall is the likelihood ratio's, not the code's.
Writes benchmarks/results/coverage_at_the_bound.md.
"""

from benchmarks import _common  # noqa: F401
import jax

jax.config.update("jax_enable_x64", True)

import argparse  # noqa: E402
import pathlib  # noqa: E402
import warnings  # noqa: E402

import numpy as np  # noqa: E402
import scipy.optimize  # noqa: E402
import scipy.stats  # noqa: E402

import granjax  # noqa: E402
from granjax import data, fit  # noqa: E402

N = np.geomspace(30, 3e4, 30)
NU = np.tile([0.4, 0.5, 0.6], 10)
A = 3.0
A_RANGE = (2.5, 3.5)
LOG_GAP = np.linspace(-40.0, -0.01, 161)
"""The grid of ln(1 - eps) the brute force starts from: 1 - eps from e^-40 (below float64's resolution of eps
near 1) to e^-0.01 (eps = 0.01)."""

_mu = jax.jit(lambda eps, a: granjax.mu(N, eps, a, NU))


def covered(interval, truth):
    low, high = interval
    return low is not None and high is not None and low <= truth <= high


class BruteForce:
    """chi^2 of one replicate, minimised without granjax.fit."""

    def __init__(self, mu, sigma):
        self.mu, self.sigma = mu, sigma

    def chi2(self, eps, a):
        return float(np.sum(((np.asarray(_mu(eps, a)) - self.mu) / self.sigma) ** 2))

    def over_eps(self, a):
        values = [self.chi2(1.0 - np.exp(t), a) for t in LOG_GAP]
        best = int(np.nanargmin(values))
        bracket = (LOG_GAP[max(best - 1, 0)], LOG_GAP[min(best + 1, len(LOG_GAP) - 1)])
        refined = scipy.optimize.minimize_scalar(lambda t: self.chi2(1.0 - np.exp(t), a), bounds=bracket,
                                                 method="bounded", options={"xatol": 1e-10})
        return min(refined.fun, np.nanmin(values), self.chi2(1.0, a))

    def over_a(self, eps):
        return scipy.optimize.minimize_scalar(lambda a: self.chi2(eps, a), bounds=A_RANGE, method="bounded",
                                              options={"xatol": 1e-10}).fun

    def minimum(self):
        return scipy.optimize.minimize_scalar(self.over_eps, bounds=A_RANGE, method="bounded",
                                              options={"xatol": 1e-10}).fun


def replicates(eps, count, seed):
    """granjax's hits and the exact likelihood ratio's, and the rows of the table, for ``count`` sets at ``eps``."""
    truth = {"eps": eps, "a": A}
    mu_true = np.asarray(granjax.mu(N, eps, A, NU))
    rng = np.random.default_rng(seed)
    thresholds = {level: float(scipy.stats.chi2.ppf(float(level.rstrip("%")) / 100, 1)) for level in fit.LEVELS}
    hits = {(name, level, source): 0 for name in truth for level in fit.LEVELS for source in ("granjax", "exact")}
    outcomes, rows = {}, []
    for index in range(count):
        mu = mu_true * (1 + 0.02 * rng.standard_normal(len(N)))
        dataset = data.BagnoldData.from_arrays(N=N, mu=mu, nu=NU, mu_err=0.02 * mu_true, name=f"replicate {index}")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            result = fit.fit(dataset)
        outcome = ("at bound" if result.bound else "inside") if result.trusted else result.message
        outcomes[outcome] = outcomes.get(outcome, 0) + 1
        brute = BruteForce(mu, 0.02 * mu_true)
        minimum = brute.minimum()
        ratio = {"eps": brute.over_a(eps) - minimum, "a": brute.over_eps(A) - minimum}
        for name in truth:
            for level in fit.LEVELS:
                hits[(name, level, "granjax")] += bool(result.trusted and result.intervals is not None
                                                       and covered(result.intervals[name][level], truth[name]))
                hits[(name, level, "exact")] += bool(ratio[name] <= thresholds[level])
        rows.append(f"| {eps:g} | {index} | {outcome} | {result['eps']:.8g} | {result['a']:.6g} | "
                    f"{result.chi2:.6g} | {minimum:.6g} | {ratio['eps']:.4g} | {ratio['a']:.4g} |")
        print(rows[-1], flush=True)
    return hits, outcomes, rows


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--replicates", type=int, default=300)
    parser.add_argument("--eps", type=float, nargs="+", default=[0.995, 1.0])
    parser.add_argument("--seed", type=int, default=2026)
    args = parser.parse_args()
    runs = {eps: replicates(eps, args.replicates, args.seed) for eps in args.eps}
    standard_error = {level: np.sqrt(p * (1 - p) / args.replicates)
                      for level, p in ((level, float(level.rstrip("%")) / 100) for level in fit.LEVELS)}
    lines = ["# Coverage of the intervals near eps = 1", "",
             f"{args.replicates} replicates of 30 points at each eps, a = {A:g}, 2 % noise, absolute weights, seed "
             f"{args.seed}; every replicate counted (one not to trust is a miss). 'exact': the likelihood ratio "
             "at the truth by brute force, without granjax.fit, against the same threshold.", "",
             "| eps made at | parameter | level | granjax | exact likelihood ratio | binomial standard error |",
             "|---|---|---|---|---|---|"]
    for eps, (hits, _, _) in runs.items():
        for name in ("eps", "a"):
            for level in fit.LEVELS:
                lines.append(f"| {eps:g} | {name} | {level} | {hits[(name, level, 'granjax')] / args.replicates:.3f} "
                             f"| {hits[(name, level, 'exact')] / args.replicates:.3f} | {standard_error[level]:.3f} |")
    lines += ["", "| eps made at | outcome | replicates |", "|---|---|---|"]
    lines += [f"| {eps:g} | {key} | {value} |" for eps, (_, outcomes, _) in runs.items()
              for key, value in outcomes.items()]
    lines += ["", "| eps made at | replicate | outcome | eps | a | chi2 | brute-force minimum | "
              "ratio at true eps | ratio at true a |", "|---|---|---|---|---|---|---|---|---|"]
    lines += [row for _, (_, _, rows) in runs.items() for row in rows]
    out = pathlib.Path(__file__).parent / "results" / "coverage_at_the_bound.md"
    out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines[:20]))


if __name__ == "__main__":
    main()
