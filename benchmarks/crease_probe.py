"""What the profile's inner search buys: the intervals with it and without it, on sets full of onsets.

    python -m benchmarks.crease_probe [--sizes 1000 10000 100000] [--seeds 4]

Each set is drawn at random (eps in (0.5, 0.99), a in (1, 20), 2-5 % noise, absolute weights, nu in
(0.4, 0.6)) with N only up to 300, so that most points lie near their onset N0: chi^2 is full of creases,
and can hold a second valley along the other parameter. Each is fitted twice: with the profile's inner
search (granjax.fit._profile.SEARCHED_POINTS: the subset's scan with the coordinate held, the probe past
a crease) at every size, and without it. The table gives, per size, the sets that were trusted without
the search and not with it (an interval end held in the wrong valley: the profile, searched, does not
cross), the largest difference of an interval end where both are trusted, in standard errors, and the
time of a fit with its intervals both ways. Writes benchmarks/results/crease_probe.md.
"""

from benchmarks import _common  # noqa: F401
import jax

jax.config.update("jax_enable_x64", True)

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402

import numpy as np  # noqa: E402

import granjax  # noqa: E402
from granjax import fit  # noqa: E402
from granjax.fit import _profile  # noqa: E402


def draw(seed, n):
    rng = np.random.default_rng(seed)
    eps, a, noise = rng.uniform(0.5, 0.99), rng.uniform(1.0, 20.0), rng.uniform(0.02, 0.05)
    N = np.exp(rng.uniform(np.log(10.0), np.log(300.0), n))
    nu = rng.uniform(0.4, 0.6, n)
    mu = np.asarray(granjax.mu(N, eps, a, nu))
    return {"N": N, "mu": mu + noise * mu * rng.standard_normal(n), "nu": nu, "mu_err": noise * mu}


def fitted(dataset, limit):
    _profile.SEARCHED_POINTS = limit
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        start = time.perf_counter()
        result = fit.fit(dataset)
    return result, time.perf_counter() - start


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[1000, 10_000, 100_000])
    parser.add_argument("--seeds", type=int, default=4)
    arguments = parser.parse_args()
    default = _profile.SEARCHED_POINTS
    stored = _common.RESULTS / "crease_probe.json"
    # Sizes measured before (another --sizes, other seeds) are kept; a size measured again is replaced.
    rows = {row[0]: row for row in json.loads(stored.read_text())["rows"]} if stored.exists() else {}
    for n in arguments.sizes:
        worst, lost, seconds = 0.0, 0, {"with": 0.0, "without": 0.0}
        for seed in range(arguments.seeds):
            dataset = draw(seed, n)
            if seed == 0:
                fitted(dataset, np.inf)  # compiles for this size
            searched, seconds_with = fitted(dataset, np.inf)
            plain, seconds_without = fitted(dataset, 0)
            seconds["with"] += seconds_with / arguments.seeds
            seconds["without"] += seconds_without / arguments.seeds
            lost += plain.trusted and not searched.trusted
            if searched.trusted and plain.trusted:
                for name, std in searched.std.items():
                    for level, ends in searched.intervals[name].items():
                        for end, other in zip(ends, plain.intervals[name][level]):
                            if end is not None and other is not None:
                                worst = max(worst, abs(end - other) / std)
        rows[n] = (n, arguments.seeds, lost, worst, seconds["with"], seconds["without"])
        print(f"n = {n}: {lost} of {arguments.seeds} trusted only without the search; largest difference of an end "
              f"{worst:.2g} standard errors; fit {seconds['with']:.2f} s with the search, {seconds['without']:.2f} s "
              "without", flush=True)
    stored.write_text(json.dumps({"machine": _common.machine(), "rows": sorted(rows.values())}, indent=1))
    lines = ["# The profile's inner search: intervals with it and without it", "",
             "Sets with N from 10 to 300 only (most points near their onset), seeds 0, 1, ... per size; the fit "
             f"searches up to SEARCHED_POINTS = {default:,} points.", "",
             "| points | sets | trusted only without the search | largest difference of an end (both trusted), "
             "standard errors | fit with intervals, with the search, s | without, s |", "|---|---|---|---|---|---|"]
    lines += [f"| {n:,} | {seeds} | {lost} | {worst:.2g} | {with_:.2f} | {without:.2f} |"
              for n, seeds, lost, worst, with_, without in sorted(rows.values())]
    lines += ["", f"Measured on: {_common.machine()}", ""]
    (_common.RESULTS / "crease_probe.md").write_text("\n".join(lines))


if __name__ == "__main__":
    main()
