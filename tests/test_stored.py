"""granjax.fit._stored: a compiled program kept on disk is loaded by a later process, bit for bit.

A damaged file, or a program that JAX's own cache served, is compiled again rather than trusted.
"""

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
if sys.argv[4] == "jax-cache":  # JAX's own persistent cache keeps every program too (as the command lines set it)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
import granjax
from granjax.fit import _stored

mode, options = sys.argv[2], ({"xla_backend_optimization_level": 0} if sys.argv[3] == "quick" else None)


def stress_ratio(N):
    if mode == "load":
        raise AssertionError("traced: the stored program was not loaded")
    if mode == "fresh":
        print("traced", file=sys.stderr)
    return granjax.mu(N, 0.93, 4.0, 0.5)


arguments = (jax.ShapeDtypeStruct((5,), np.float64),)
program = _stored.compiled("test-mu", stress_ratio, arguments, ("granjax.mu at eps 0.93, a 4, nu 0.5",), options)
N = np.array([0.0, 1.0, 50.0, 3e3, 1e300])
print(np.asarray(program(N)).tobytes().hex())
print(np.asarray(granjax.mu(N, 0.93, 4.0, 0.5)).tobytes().hex())
"""


def run(cache, mode, options="default", jax_cache="jax-cache"):
    completed = subprocess.run([sys.executable, "-c", PROGRAM, str(cache), mode, options, jax_cache],
                               capture_output=True,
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
    first = run(tmp_path, "compile", jax_cache="granjax-store-only")
    assert first.returncode == 0, first.stderr
    [path] = stored(tmp_path)
    good = path.read_bytes()
    path.write_bytes(good[: len(good) // 2])
    traced = run(tmp_path, "load", jax_cache="granjax-store-only")
    assert traced.returncode != 0 and "traced" in traced.stderr, "a damaged program was used"
    again = run(tmp_path, "compile", jax_cache="granjax-store-only")
    assert again.returncode == 0, again.stderr
    assert again.stdout.split()[0] == first.stdout.split()[0]
    assert run(tmp_path, "load", jax_cache="granjax-store-only").returncode == 0, "the damaged file was not replaced"


def test_a_program_that_jaxs_own_cache_serves_is_never_stored_broken(tmp_path):
    """The store lost but JAX's persistent cache kept: the program it serves runs, and no broken copy of it is stored.

    jaxlib 0.10 serializes an executable that its persistent cache loaded without the machine code; a
    later process that ran such a copy failed with "Function ... not found".
    """
    first = run(tmp_path, "compile")
    assert first.returncode == 0, first.stderr
    for path in stored(tmp_path):
        path.unlink()
    for _ in range(2):
        again = run(tmp_path, "fresh")
        assert again.returncode == 0, again.stderr
        assert again.stdout.split()[0] == first.stdout.split()[0]
    assert not stored(tmp_path), "an executable served by JAX's cache was stored"


def test_after_lowering_runs_its_work_once_when_the_program_is_lowered_or_at_the_end():
    import jax

    from granjax.fit import _stored

    calls = []
    with _stored.after_lowering(lambda: calls.append("then")):
        _stored.compiled("test-after-lowering", lambda x: (calls.append("traced"), x + 1)[1],
                         (jax.ShapeDtypeStruct((3,), np.float64),), ("x + 1",))
        calls.append("compiled")
    # Traced unless a store (JAX_COMPILATION_CACHE_DIR set around the tests) held it already.
    assert calls[-2:] == ["then", "compiled"] and calls.count("then") == 1
    calls.clear()
    with _stored.after_lowering(lambda: calls.append("then")):
        calls.append("nothing compiled")
    assert calls == ["nothing compiled", "then"]
