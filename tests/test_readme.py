"""README.md's Python examples run as printed, and the output it shows is the output they give."""

import pathlib
import re
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
BLOCKS = re.findall(r"```(\w*)\n(.*?)```", README, flags=re.S)


def _run(code):
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=600)


def test_every_python_example_runs_without_a_traceback():
    examples = [code for language, code in BLOCKS if language == "python"]
    assert len(examples) >= 2
    for code in examples:
        completed = _run(code)
        assert completed.returncode == 0 and "Traceback" not in completed.stderr, completed.stderr


def test_the_usage_example_prints_what_the_readme_shows():
    index = next(k for k, (language, _) in enumerate(BLOCKS) if language == "python")
    code, shown = BLOCKS[index][1], BLOCKS[index + 1][1]
    completed = _run(code)
    assert completed.stdout == shown, completed.stdout
