"""README.md's Python examples run as printed, and the output it shows is the output they give."""

import pathlib
import re
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
BLOCKS = re.findall(r"```(\w*)\n(.*?)```", README, flags=re.S)


PYTHON = [k for k, (language, _) in enumerate(BLOCKS) if language == "python"]


@pytest.fixture(scope="module")
def runs():
    """Each Python block of README.md run once, in a new process, by its index in BLOCKS."""
    return {k: subprocess.run([sys.executable, "-c", BLOCKS[k][1]], capture_output=True, text=True, cwd=ROOT,
                              timeout=600) for k in PYTHON}


def test_every_python_example_runs_without_a_traceback(runs):
    assert len(runs) >= 2
    for completed in runs.values():
        assert completed.returncode == 0 and "Traceback" not in completed.stderr, completed.stderr


def test_the_usage_example_prints_what_the_readme_shows(runs):
    completed, shown = runs[PYTHON[0]], BLOCKS[PYTHON[0] + 1][1]
    assert completed.stdout == shown, completed.stdout
