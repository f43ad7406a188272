"""The fit against brute force on fresh random sets: one series near the onset, and a per fluid (2-4 fluids).

    python -m benchmarks.kink_battery [--sets N] [--seed S] [--fluids 2-4]

Each set is drawn at random (eps, a per fluid, 2-8 % noise, N from below to above the onset N0, absolute
weights), fitted by granjax.fit.fit, and held against an independent brute-force optimum
(tests/support/brute_force.py: dense grids and Nelder-Mead, none of the fit's optimizer). A set counts
as right when the fit exits 0 (trusted) at the brute force's chi^2 to 1e-7 relative (or below it).
Writes benchmarks/results/kink_battery.md (with --fluids other than 2-4, the per-fluid sets alone, to
kink_battery_5_fluids.md for --fluids 5: six parameters, eps and five a).
"""

from benchmarks import _common  # noqa: F401
import jax

jax.config.update("jax_enable_x64", True)

import argparse  # noqa: E402
import pathlib  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402

import numpy as np  # noqa: E402

from granjax import fit  # noqa: E402
from tests.support import brute_force  # noqa: E402
from tests.support.random_sets import one_series, per_fluid  # noqa: E402

RELATIVE = 1e-7


def held(dataset, per):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        result = fit.fit(dataset, per=per or None, intervals=False)
    problem = brute_force.widened(result.search.problem)
    reference = brute_force.per_label_minimum(problem) if per else brute_force.global_minimum(problem)[0:1]
    chi2 = reference[0]
    right = result.trusted and result.chi2 <= chi2 * (1 + RELATIVE)
    return right, result, chi2


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--sets", type=int, default=20)
    parser.add_argument("--seed", type=int, default=2026)
    parser.add_argument("--fluids", default="2-4", help="how many fluids a per-fluid set has, a range (default 2-4)")
    args = parser.parse_args()
    low, _, high = args.fluids.partition("-")
    fluids = (int(low), int(high or low))
    span = f"{fluids[0]}" if fluids[0] == fluids[1] else f"{fluids[0]}-{fluids[1]}"
    lines = ["# Fit against brute force on random sets", "",
             f"{args.sets} sets per kind, seed {args.seed}, {span} fluids a per-fluid set; "
             "right = exit 0 at the brute-force chi^2 (1e-7 relative).",
             "", "| kind | set | k | status | fit chi2 | brute chi2 | right | note |", "|---|---|---|---|---|---|---|---|"]
    counts = {}
    kinds = (("one series", one_series), ("per fluid", lambda rng: per_fluid(rng, fluids)))
    if fluids != (2, 4):  # the one-series sets are the same whatever --fluids says
        kinds = kinds[1:]
    out_name = "kink_battery.md" if fluids == (2, 4) else f"kink_battery_{span}_fluids.md"
    for kind, draw in kinds:
        rng = np.random.default_rng(args.seed)
        right_count = 0
        for index in range(args.sets):
            dataset, per = draw(rng)
            timer = time.perf_counter()
            right, result, chi2 = held(dataset, per)
            right_count += right
            note = "kink" if any("kink" in n for n in result.notes) else ""
            lines.append(f"| {kind} | {index} | {result.search.problem.k} | {result.status.value} | {result.chi2:.10g} "
                         f"| {chi2:.10g} | {'yes' if right else 'NO'} | {note} {time.perf_counter() - timer:.1f} s |")
            print(lines[-1], flush=True)
        counts[kind] = right_count
    lines += ["", *(f"- {kind}: {count} of {args.sets} right" for kind, count in counts.items())]
    out = pathlib.Path(__file__).parent / "results" / out_name
    out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines[-2:]))


if __name__ == "__main__":
    main()
