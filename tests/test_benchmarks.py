"""The benchmarks' smoke runs: they execute, and their tables say what they measured."""

import json
import pathlib
import subprocess
import sys

import jax.numpy as jnp
import numpy as np

from granjax._solver import NEWTON_STEPS

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_work_precision_quick(tmp_path):
    completed = subprocess.run(
        [sys.executable, "-m", "benchmarks.work_precision", "--quick", "--out", str(tmp_path)], cwd=ROOT,
        capture_output=True, text=True, timeout=900,
    )
    assert completed.returncode == 0, completed.stderr[-3000:]
    results = json.loads((tmp_path / "work_precision_quick.json").read_text())
    assert (tmp_path / "work_precision_quick.png").stat().st_size > 10_000
    steps = NEWTON_STEPS[jnp.dtype("float64")]
    methods = {row["method"] for row in results["solve"]}
    assert {f"granjax, {steps} Newton steps", "scipy brentq loop", "bisection on e, 60 steps"} <= methods
    default = next(row for row in results["solve"]
                   if row["method"] == f"granjax, {steps} Newton steps" and row["dtype"] == "float64")
    # The solver's default in float64 (NEWTON_STEPS) meets the core issue's targets on this set too.
    assert default["max_gap"] < 1e-14 and default["max_abs_e"] < 4e-15
    # The exponential law at its default steps (4 in float64, 3 in float32): mu's and eps - e's targets; e's
    # relative error within its conditioning bound, 4 u ulp, u = ln(eps/e) <= -ln(tiny) where e is a normal float.
    for dtype, steps, target in (("float64", 4, 1e-14), ("float32", 3, 1e-5)):
        row = next(row for row in results["solve"]
                   if row["method"] == f"exponential law, granjax, {steps} Newton steps" and row["dtype"] == dtype)
        assert row["law"] == "exponential" and row["max_gap"] < target, row
        info = jnp.finfo(dtype)
        assert row["max_e"] < 4 * -np.log(float(info.tiny)) * float(info.eps), row
    assert results["throughput"]["exponential"]["points_per_second"] > 0
    implicit = next(row for row in results["derivatives"] if row["method"].startswith("implicit"))
    assert implicit["nonfinite"] == 0 and max(implicit["max_eps"], implicit["max_a"]) < 1e-13
    assert "Measured on:" in (tmp_path / "work_precision_quick.md").read_text()
