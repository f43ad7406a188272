"""Test-wide settings: float64 on, strict dtype and rank promotion, one compilation cache for the session.

Strict promotion makes silent float32/float64 mixing and accidental broadcasting fail
here rather than in users' hands; granjax promotes explicitly and must run under it.

The suite's time is compiling, so every process of a session shares one JAX persistent
compilation cache: this one, pytest-xdist's workers, and the commands, the notebook and
the benchmarks that tests start (they inherit the environment: ``GRANJAX_CACHE_DIR`` for
the commands in fits/, ``JAX_COMPILATION_CACHE_DIR`` for any other JAX process). A cache
given in the environment is used as it is; otherwise the first process makes a temporary
one and removes it at its exit.
"""

import atexit
import os
import shutil
import tempfile

import jax

if "GRANJAX_CACHE_DIR" not in os.environ:
    _made = tempfile.mkdtemp(prefix="granjax-test-cache-")
    atexit.register(shutil.rmtree, _made, ignore_errors=True)
    os.environ["GRANJAX_CACHE_DIR"] = _made
CACHE = os.environ["GRANJAX_CACHE_DIR"]
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", CACHE)
# Processes the tests start (the notebook's kernel, the benchmarks) keep every program too, as this one does.
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_dtype_promotion", "strict")
jax.config.update("jax_numpy_rank_promotion", "raise")
jax.config.update("jax_compilation_cache_dir", CACHE)
# Every program is kept, however quick to compile: the thousands of eager operations' programs that the
# derivative tests compile one by one serve the other worker and the processes tests start (a suite run: 26 MB;
# 482 s against 544 s with a threshold of 0.1 s, one run each on the same host).
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
