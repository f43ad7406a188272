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
