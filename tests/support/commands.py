"""The commands of fits/, run as a user runs them: in a process of their own, or here, through their ``main``.

A new process imports JAX and compiles its programs anew (seconds each); most of what a
test asks of a command (its messages, its files, its exit status) does not depend on that,
so `in_process` runs the command's own ``run`` under ``_cli.main``, the function its
``__main__`` block calls, with this process's compiled programs. `in_a_process` keeps
the few checks that need a process: the exit status as the shell sees it, what a fresh
process imports, what it prints and nothing more.
"""

import contextlib
import dataclasses
import importlib
import io
import os
import pathlib
import subprocess
import sys
import warnings

ROOT = pathlib.Path(__file__).resolve().parents[2]
FITS = ROOT / "fits"


@dataclasses.dataclass(frozen=True)
class Completed:
    """What a command left: its exit status and what it printed (the fields of subprocess.CompletedProcess)."""

    returncode: int
    stdout: str
    stderr: str


def script(name):
    """The module of fits/``name``.py, imported as its ``__main__`` block would run it (fits/ on sys.path)."""
    if str(FITS) not in sys.path:
        sys.path.insert(0, str(FITS))
    return importlib.import_module(name)


def in_process(name, arguments) -> Completed:
    """Run fits/``name``.py with ``arguments`` here: ``_cli.main(run, prog)``, stdout and stderr captured.

    ``--no-cache`` is added: this process already uses the session's compilation cache
    (tests/conftest.py), which the command must not replace.
    """
    module = script(name)
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr), warnings.catch_warnings():
        try:
            code = script("_cli").main(lambda: module.run([*map(str, arguments), "--no-cache"]), f"{name}.py")
        except SystemExit as stop:  # argparse's --help
            code = stop.code
    return Completed(code, stdout.getvalue(), stderr.getvalue())


def in_a_process(name, arguments, environment=None, timeout=600) -> subprocess.CompletedProcess:
    """Run ``python fits/name.py arguments`` in a new process (the session's compilation cache by default)."""
    return subprocess.run([sys.executable, str(FITS / f"{name}.py"), *map(str, arguments)], capture_output=True,
                          text=True, env=os.environ if environment is None else environment, cwd=ROOT,
                          timeout=timeout)
