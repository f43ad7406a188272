"""How fast the fit is: cold start of the command line, a warm 40-point fit, and scaling to 1e6 points.

    python -m benchmarks.fit_speed [--quick]

1. Cold: wall time of `python fits/fit_bagnold.py --no-plot` on the default data in a new
   process, first with an empty persistent compilation cache and then with the cache it
   left, set against the bare cost of starting Python, importing JAX and running one
   jitted operation (measured in the same way, in the same run).
2. Warm: a 40-point fit in a process that has fitted once already (compiled).
3. Scaling: fit time against the number of points for granjax (optax L-BFGS on the
   implicit derivatives; compile time reported apart) and for the scipy script a user
   would otherwise write (least_squares with a brentq loop for e(N), tests/scipy_fit.py,
   its default tolerances), on synthetic data at eps = 0.95, a = 5.
Writes benchmarks/results/fit_speed.{md,json,png}.
"""

import argparse
import json
import os
import pathlib
import statistics
import subprocess
import sys
import tempfile
import time

from benchmarks import _common
import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import granjax  # noqa: E402
from tests.support import scipy_fit  # noqa: E402
from granjax import data, fit  # noqa: E402

BARE = ("import jax; jax.config.update('jax_enable_x64', True); import jax.numpy as jnp; "
        "jax.jit(lambda x: x + 1)(jnp.ones(3)).block_until_ready()")


def wall(command, environment, repeats):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        subprocess.run(command, check=True, capture_output=True, env=environment)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def cold_start(repeats):
    script = str(_common.ROOT / "fits" / "fit_bagnold.py")
    with tempfile.TemporaryDirectory() as scratch:
        out = os.path.join(scratch, "out")
        bare = wall([sys.executable, "-c", BARE], dict(os.environ), repeats)
        empty = []
        for k in range(repeats):  # a new, empty cache each time
            environment = dict(os.environ, GRANJAX_CACHE_DIR=os.path.join(scratch, f"cache{k}"))
            empty.append(wall([sys.executable, script, "--no-plot", "--out", out], environment, 1))
        environment = dict(os.environ, GRANJAX_CACHE_DIR=os.path.join(scratch, "cache0"))
        cached = wall([sys.executable, script, "--no-plot", "--out", out], environment, repeats)
        timings = json.loads(pathlib.Path(out, "fit.json").read_text())["timings"]
    return {"bare_python_jax_one_jit": bare, "fit_empty_cache": statistics.median(empty), "fit_cached": cached,
            "beyond_bare_empty_cache": statistics.median(empty) - bare, "beyond_bare_cached": cached - bare,
            "cached_run_breakdown": timings}


def synthetic(n, seed=0):
    rng = np.random.default_rng(seed)
    nu = rng.choice([0.375, 0.45, 0.555], n)
    N = 10 ** rng.uniform(1, 4, n)
    mu = np.asarray(granjax.mu(N, 0.95, 5.0, nu)) * rng.lognormal(0.0, 0.05, n)
    return data.BagnoldData(N=N, mu=mu, nu=nu, mu_err=0.05 * mu, series=np.full(n, ""), fluid=np.full(n, ""),
                            source=np.full(n, ""), line=np.arange(n), path="synthetic (benchmark)",
                            comments=("synthetic",), metadata={"synthetic": "true"}, synthetic=True)


def granjax_fit(dataset):
    start = time.perf_counter()
    result = fit.fit(dataset, intervals=False)
    first = time.perf_counter() - start
    start = time.perf_counter()
    result = fit.fit(dataset, intervals=False)
    return {"seconds": time.perf_counter() - start, "first_call_seconds": first,
            "compile_seconds": max(first - (time.perf_counter() - start), 0.0), "iterations": result.iterations,
            "converged": result.converged, "eps": result.eps, "a": result.a}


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
    args = parser.parse_args()
    sizes = [40, 400] if args.quick else [40, 400, 4_000, 40_000, 100_000, 400_000, 1_000_000]
    scipy_sizes = [40] if args.quick else [40, 400, 4_000, 100_000]
    results = {"machine": _common.machine()}
    results["cold"] = cold_start(1 if args.quick else 3)

    default = data.load(_common.ROOT / "data" / "synthetic_bagnold.csv")
    fit.fit(default)
    start = time.perf_counter()
    warm = fit.fit(default)
    results["warm_40_points"] = {"total_seconds": time.perf_counter() - start, **warm.timings}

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
    cold, warm = results["cold"], results["warm_40_points"]
    lines = [f"Measured on: {results['machine']}", "",
             "| cold start (new process, median) | seconds |", "|---|---|",
             f"| python + import jax + one jitted op (bare) | {cold['bare_python_jax_one_jit']:.2f} |",
             f"| fit_bagnold.py --no-plot, empty compilation cache | {cold['fit_empty_cache']:.2f} "
             f"(bare + {cold['beyond_bare_empty_cache']:.2f}) |",
             f"| fit_bagnold.py --no-plot, cache from a previous run | {cold['fit_cached']:.2f} "
             f"(bare + {cold['beyond_bare_cached']:.2f}) |", "",
             f"Warm 40-point fit (compiled): optimizer loop {1e3 * warm['fit']:.1f} ms, with profile intervals "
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
