"""granjax.fit._stored: a compiled program kept on disk is loaded by a later process, bit for bit, and never trusted blindly."""

import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]

PROGRAM = """
import sys
import jax
import numpy as np

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_compilation_cache_dir", sys.argv[1])
import granjax
from granjax.fit import _stored

mode, options = sys.argv[2], ({"xla_backend_optimization_level": 0} if sys.argv[3] == "quick" else None)


def stress_ratio(N):
    if mode == "load":
        raise AssertionError("traced: the stored program was not loaded")
    return granjax.mu(N, 0.93, 4.0, 0.5)


arguments = (jax.ShapeDtypeStruct((5,), np.float64),)
program = _stored.compiled("test-mu", stress_ratio, arguments, ("granjax.mu at eps 0.93, a 4, nu 0.5",), options)
N = np.array([0.0, 1.0, 50.0, 3e3, 1e300])
print(np.asarray(program(N)).tobytes().hex())
print(np.asarray(granjax.mu(N, 0.93, 4.0, 0.5)).tobytes().hex())
"""


def run(cache, mode, options="default"):
    completed = subprocess.run([sys.executable, "-c", PROGRAM, str(cache), mode, options], capture_output=True,
                               text=True, cwd=ROOT, env=dict(os.environ, PYTHONDONTWRITEBYTECODE="1"))
    return completed


def stored(cache):
    return sorted((cache / "granjax-compiled").glob("test-mu-*.xla"))


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    cache = tmp_path_factory.mktemp("stored")
    first = run(cache, "compile")
    assert first.returncode == 0, first.stderr
    return cache, first.stdout.split()


def test_a_later_process_loads_the_program_without_tracing_and_gets_the_same_bits(cache):
    folder, (first_values, eager) = cache
    assert stored(folder), "nothing was stored"
    later = run(folder, "load")
    assert later.returncode == 0, later.stderr
    values, _ = later.stdout.split()
    assert values == first_values
    # The program computes mu itself: its values are those of granjax.mu, up to XLA's own choices (fusion).
    np.testing.assert_allclose(np.frombuffer(bytes.fromhex(values)), np.frombuffer(bytes.fromhex(eager)),
                               rtol=4e-16, atol=0)


def test_other_compiler_options_are_another_program(cache):
    folder, _ = cache
    quick = run(folder, "load", "quick")
    assert quick.returncode != 0 and "traced" in quick.stderr, "a program compiled with other options was loaded"
    assert run(folder, "compile", "quick").returncode == 0
    assert len(stored(folder)) == 2


def test_a_damaged_file_costs_only_the_compilation_and_is_replaced(tmp_path):
    assert run(tmp_path, "compile").returncode == 0
    [path] = stored(tmp_path)
    good = path.read_bytes()
    path.write_bytes(good[: len(good) // 2])
    traced = run(tmp_path, "load")
    assert traced.returncode != 0 and "traced" in traced.stderr, "a damaged program was used"
    again = run(tmp_path, "compile")
    assert again.returncode == 0, again.stderr
    assert run(tmp_path, "load").returncode == 0, "the damaged file was not replaced by a good one"
