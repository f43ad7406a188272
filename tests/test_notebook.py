"""notebooks/sensitivities.ipynb runs top to bottom, and is committed without outputs, in step with its .py twin."""

import pathlib

import nbformat
import pytest

NOTEBOOKS = pathlib.Path(__file__).resolve().parents[1] / "notebooks"
NOTEBOOK = NOTEBOOKS / "sensitivities.ipynb"


def test_committed_without_outputs_and_paired_with_the_py_file():
    import jupytext

    notebook = nbformat.read(NOTEBOOK, as_version=4)
    assert all(not cell.get("outputs") for cell in notebook.cells if cell.cell_type == "code")
    twin = jupytext.read(NOTEBOOKS / "sensitivities.py")
    assert [c.source for c in notebook.cells] == [c.source for c in twin.cells], (
        "notebooks/sensitivities.ipynb differs from sensitivities.py: run "
        "`jupytext --sync notebooks/sensitivities.py`"
    )


def test_runs_top_to_bottom_from_any_folder(tmp_path):
    """Run from a folder outside the repository: the notebook finds the bundled data by itself."""
    from nbclient import NotebookClient
    from nbclient.exceptions import CellExecutionError

    notebook = nbformat.read(NOTEBOOK, as_version=4)
    client = NotebookClient(notebook, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}})
    try:
        client.execute()
    except CellExecutionError as error:
        pytest.fail(f"a cell of {NOTEBOOK.name} failed:\n{error}")
    outputs = [output for cell in notebook.cells for output in cell.get("outputs", [])]
    assert sum("image/png" in output.get("data", {}) for output in outputs) >= 6, "the figures are missing"
    text = "".join(output.get("text", "") for output in outputs)
    assert "SYNTHETIC" in text and "D-optimal" in text and "relative difference" in text
    assert "best by AICc: barnocki-davis" in text and "best by AICc: exponential" in text
