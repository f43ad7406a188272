"""Shared by the benchmarks: where results go, timing, the machine."""

import os
import pathlib
import platform
import statistics
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"


def seconds(function, *args, repeats=9):
    """Best wall time of ``function(*args)`` after one warm-up call, with block_until_ready."""
    import jax

    jax.block_until_ready(function(*args))
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(function(*args))
        best = min(best, time.perf_counter() - start)
    return best


def ratio(numerator, denominator, *args, rounds=15):
    """Median over interleaved rounds of time(numerator) / time(denominator), each after warm-up.

    This host's speed drifts by tens of percent from second to second; timing the two in
    turn and taking the median of the per-round ratios cancels most of the drift.
    """
    import jax

    def once(function):
        start = time.perf_counter()
        jax.block_until_ready(function(*args))
        return time.perf_counter() - start

    once(numerator), once(denominator)
    return statistics.median(once(numerator) / once(denominator) for _ in range(rounds))


def machine():
    """One line that says what the numbers were measured on."""
    import jax

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as info:
            cpu = next(line.split(":", 1)[1].strip() for line in info if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return (f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, jax {jax.__version__} "
            f"on {jax.devices()[0].platform}")


BARE = ("import jax; jax.config.update('jax_enable_x64', True); import jax.numpy as jnp; "
        "jax.jit(lambda x: x + 1)(jnp.ones(3)).block_until_ready()")
"""The bare cost of a JAX program: python, import jax, one jitted operation."""


def wall(command, environment):
    """Wall time of a command run to completion (it must succeed)."""
    import subprocess

    start = time.perf_counter()
    subprocess.run(command, check=True, capture_output=True, env=environment, cwd=ROOT)
    return time.perf_counter() - start


def cold_and_warm(script, result_file, rounds):
    """A command from a new process: medians of the bare start, and of the command with an empty and a warm cache.

    ``script`` is the command line without ``--out``; ``result_file`` the JSON it writes
    there, whose numbers (all but "timings") must be the same from a cold and a warm run.
    Rounds interleave the three, so that this host's drift falls on all of them alike.

    **Returns:** {"rounds", "seconds", "median", "cold_beyond_bare", "warm_beyond_bare",
    "cold_and_warm_give_the_same_numbers", "cold_timings", "warm_timings"}.
    """
    import json
    import sys
    import tempfile

    with tempfile.TemporaryDirectory() as scratch:
        scratch = pathlib.Path(scratch)
        warm_cache = dict(os.environ, GRANJAX_CACHE_DIR=str(scratch / "warm"))
        wall([*script, "--out", str(scratch / "first")], warm_cache)
        times = {"bare": [], "cold": [], "warm": []}
        for k in range(rounds):
            times["bare"].append(wall([sys.executable, "-c", BARE], dict(os.environ)))
            empty = dict(os.environ, GRANJAX_CACHE_DIR=str(scratch / f"cold{k}"))
            times["cold"].append(wall([*script, "--out", str(scratch / "cold")], empty))
            times["warm"].append(wall([*script, "--out", str(scratch / "warm-out")], warm_cache))
        records = [json.loads((scratch / name / result_file).read_text()) for name in ("cold", "warm-out")]
        timings = [record.pop("timings") for record in records]
        same = records[0] == records[1]
    median = {key: statistics.median(values) for key, values in times.items()}
    return {"rounds": rounds, "seconds": times, "median": median,
            "cold_beyond_bare": median["cold"] - median["bare"], "warm_beyond_bare": median["warm"] - median["bare"],
            "cold_and_warm_give_the_same_numbers": same, "cold_timings": timings[0], "warm_timings": timings[1]}

