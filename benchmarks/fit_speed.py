"""How fast the fit is: the main job's cold and warm start, a warm 40-point fit, and scaling to 1e6 points.

    python -m benchmarks.fit_speed [--quick] [--rounds 5]

1. The main job: wall time of the default command `python fits/fit_bagnold.py` (figures
   included) in a new process, with an empty persistent compilation cache ("cold") and with
   the cache an earlier run left ("warm"), against the bare cost of starting Python,
   importing JAX and running one jitted operation. The three are timed in turn, round after
   round, and the medians reported (this host's speed drifts from second to second). The
   cold and the warm run's fit.json must agree in every number but the timings.
2. Warm: a 40-point fit in a process that has fitted once already (compiled).
3. Scaling: fit time against the number of points for granjax (compile time reported
   apart) and for the scipy script a user would otherwise write (least_squares with a
   brentq loop for e(N), tests/support/scipy_fit.py, its default tolerances), on
   synthetic data at eps = 0.95, a = 5.
Writes benchmarks/results/fit_speed.{md,json,png}.
"""

import argparse
import json
import statistics
import sys
import time

from benchmarks import _common
import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import granjax  # noqa: E402
from tests.support import scipy_fit  # noqa: E402
from granjax import data, fit  # noqa: E402

def main_job(rounds):
    """Medians of the bare start, and of the default command with an empty and with a warm cache."""
    job = _common.cold_and_warm([sys.executable, str(_common.ROOT / "fits" / "fit_bagnold.py")], "fit.json", rounds)
    job["warm_run_breakdown"] = job["warm_timings"]
    return job


def synthetic(n, seed=0):
    rng = np.random.default_rng(seed)
    nu = rng.choice([0.375, 0.45, 0.555], n)
    N = 10 ** rng.uniform(1, 4, n)
    mu = np.asarray(granjax.mu(N, 0.95, 5.0, nu)) * rng.lognormal(0.0, 0.05, n)
    return data.BagnoldData.from_arrays(N=N, mu=mu, nu=nu, mu_err=0.05 * mu, name="synthetic (benchmark)",
                                        synthetic=True)


def granjax_fit(dataset, repeats=3):
    """A warm fit (after a first, compiling one): the median of ``repeats`` runs, as this host's speed drifts."""
    first = fit.fit(dataset, intervals=False)
    seconds = []
    for _ in range(repeats):
        start = time.perf_counter()
        result = fit.fit(dataset, intervals=False)
        seconds.append(time.perf_counter() - start)
    return {"seconds": statistics.median(seconds), "compile_seconds": first.search.timings["compile"],
            "iterations": result.search.iterations, "converged": result.converged, "eps": result["eps"], "a": result["a"]}


def scipy_least_squares(dataset):
    from scipy.optimize import least_squares

    def residuals(params):
        return (scipy_fit.mu(dataset.N, params[0], params[1], dataset.nu) - dataset.mu) / dataset.mu_err

    start = time.perf_counter()
    solution = least_squares(residuals, fit.DEFAULT_START, bounds=([1e-12, 1e-12], [1.0, np.inf]))
    return {"seconds": time.perf_counter() - start, "evaluations": int(solution.nfev), "eps": float(solution.x[0]),
            "a": float(solution.x[1])}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    sizes = [40, 400] if args.quick else [40, 400, 4_000, 40_000, 100_000, 400_000, 1_000_000]
    scipy_sizes = [40] if args.quick else [40, 400, 4_000, 100_000]
    results = {"machine": _common.machine()}
    results["main_job"] = main_job(1 if args.quick else args.rounds)
    print(json.dumps(results["main_job"]["median"]), flush=True)

    default = data.load(_common.ROOT / "data" / "synthetic_bagnold.csv")
    fit.fit(default)
    start = time.perf_counter()
    warm = fit.fit(default)
    results["warm_40_points"] = {"total_seconds": time.perf_counter() - start, **warm.search.timings}

    results["scaling"] = []
    for n in sizes:
        dataset = synthetic(n)
        row = {"points": n, "granjax": granjax_fit(dataset)}
        if n in scipy_sizes:
            row["scipy"] = scipy_least_squares(dataset)
            row["speedup"] = row["scipy"]["seconds"] / row["granjax"]["seconds"]
        results["scaling"].append(row)
        print(json.dumps(row), flush=True)

    report = render(results)
    print(report)
    if not args.quick:
        _common.RESULTS.mkdir(parents=True, exist_ok=True)
        (_common.RESULTS / "fit_speed.md").write_text(report)
        (_common.RESULTS / "fit_speed.json").write_text(json.dumps(results, indent=1) + "\n")
        figure(results, _common.RESULTS / "fit_speed.png")


def render(results):
    job, warm = results["main_job"], results["warm_40_points"]
    median = job["median"]
    lines = [f"Measured on: {results['machine']}", "",
             f"The default command `python fits/fit_bagnold.py` (figures included), new process, median of "
             f"{job['rounds']} interleaved rounds:", "",
             "| run | seconds | beyond bare |", "|---|---|---|",
             f"| python + import jax + one jitted op (bare) | {median['bare']:.2f} | |",
             f"| empty compilation cache (cold) | {median['cold']:.2f} | {job['cold_beyond_bare']:.2f} |",
             f"| cache from a previous run (warm) | {median['warm']:.2f} | {job['warm_beyond_bare']:.2f} |", "",
             f"Cold and warm runs give the same numbers (fit.json but its timings): "
             f"{'yes' if job['cold_and_warm_give_the_same_numbers'] else 'NO'}.", "",
             "Where a warm run's time goes (s): " + ", ".join(f"{key} {value:.3f}"
                                                         for key, value in job["warm_run_breakdown"].items()), "",
             f"Warm 40-point fit (compiled, in process): global scan {1e3 * warm['scan']:.1f} ms, polish "
             f"{1e3 * warm['fit']:.1f} ms, profile intervals {1e3 * warm['intervals']:.0f} ms; "
             f"{1e3 * warm['total_seconds']:.0f} ms in all.", "",
             "| points | granjax fit, s | granjax iterations | granjax compile, s | scipy least_squares + brentq, s "
             "| scipy evaluations | speed-up |", "|---|---|---|---|---|---|---|"]
    for row in results["scaling"]:
        g = row["granjax"]
        s = row.get("scipy")
        scipy_cells = f"{s['seconds']:.3g} | {s['evaluations']} | {row['speedup']:.3g}x" if s else "- | - | -"
        lines.append(f"| {row['points']:,} | {g['seconds']:.3g} | {g['iterations']} | {g['compile_seconds']:.2f} | "
                     f"{scipy_cells} |")
    return "\n".join(lines) + "\n"


def figure(results, path):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.4, 4.4), layout="constrained")
    FigureCanvasAgg(fig)
    axis = fig.subplots()
    rows = results["scaling"]
    axis.loglog([r["points"] for r in rows], [r["granjax"]["seconds"] for r in rows], "o-", label="granjax (optax L-BFGS, implicit derivatives)")
    with_scipy = [r for r in rows if "scipy" in r]
    axis.loglog([r["points"] for r in with_scipy], [r["scipy"]["seconds"] for r in with_scipy], "s-",
                label="scipy least_squares + brentq loop")
    axis.set_xlabel("data points")
    axis.set_ylabel("fit time, s (compilation excluded)")
    axis.set_title(results["machine"], fontsize=7)
    axis.legend(fontsize=8)
    axis.grid(True, alpha=0.3)
    fig.savefig(path, dpi=140)


if __name__ == "__main__":
    main()
