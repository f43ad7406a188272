"""The data loader and the bundled synthetic data set."""

import pathlib
import subprocess
import sys

import numpy as np
import pytest

import granjax
from granjax import data

ROOT = pathlib.Path(__file__).resolve().parents[1]
BUNDLED = ROOT / "data" / "synthetic_bagnold.csv"


def test_bundled_data_is_labelled_synthetic_everywhere():
    dataset = data.load(BUNDLED)
    assert "synthetic" in BUNDLED.name
    assert dataset.synthetic and dataset.metadata["synthetic"] == "true"
    assert dataset.comments[0].startswith("SYNTHETIC DATA - NOT MEASUREMENTS")
    assert len(dataset) == 40 and dataset.mu_err is not None
    assert set(np.unique(dataset.nu)) == {0.375, 0.555}
    assert set(np.unique(dataset.fluid)) == {"water", "mixture"}
    assert 5 < dataset.N.min() < 20 and 5e3 < dataset.N.max() < 2e4


def test_bundled_data_is_reproduced_by_its_generator(tmp_path):
    out = tmp_path / "again.csv"
    subprocess.run([sys.executable, str(ROOT / "data" / "make_synthetic.py"), "--out", str(out)], check=True,
                   capture_output=True)
    assert out.read_text() == BUNDLED.read_text()


def test_generator_never_overwrites_without_force(tmp_path):
    out = tmp_path / "mine.csv"
    out.write_text("my data\n")
    completed = subprocess.run([sys.executable, str(ROOT / "data" / "make_synthetic.py"), "--out", str(out)],
                               capture_output=True, text=True)
    assert completed.returncode == 2 and "--force" in completed.stderr
    assert out.read_text() == "my data\n"


def test_flow_columns_give_N_by_eq8():
    dataset = data.load(BUNDLED)
    lines = [line for line in BUNDLED.read_text().splitlines() if not line.startswith("#")]
    header = lines[0].split(",")
    rows = np.array([[float(cell) for cell in line.split(",")[2:]] for line in lines[1:]])
    column = {name: rows[:, k - 2] for k, name in enumerate(header) if k >= 2}
    expected = granjax.flow_bagnold_number(*(column[c] for c in ("nu", "rho_p", "d", "shear_rate", "viscosity")))
    np.testing.assert_allclose(dataset.N, expected, rtol=1e-15)


def test_every_problem_is_reported_on_its_own_line(tmp_path):
    path = tmp_path / "several.csv"
    path.write_text("# provenance\nN,mu,nu\n100,0.5,0.4\nx,0.4,0.9\n300,-1,0.4\n")
    with pytest.raises(data.DataError) as error:
        data.load(path)
    problems = error.value.problems
    assert problems == [
        "several.csv, line 4 (data row 2), column 'N': 'x' is not a number",
        "several.csv, line 5 (data row 3), column 'mu': -1 is outside the valid range (0, inf)",
        "several.csv, line 4 (data row 2), column 'nu': 0.9 is outside the valid range (0, nu_max = 0.74)",
    ]
    assert str(error.value) == "\n".join(problems)


def test_ragged_rows_binary_files_and_inline_comments(tmp_path):
    ragged = tmp_path / "ragged.csv"
    ragged.write_text("N,mu,nu\n100,0.5,0.4\n200,0.4\n300,0.3,0.4 # a note\n")
    with pytest.raises(data.DataError) as error:
        data.load(ragged)
    assert error.value.problems == ["ragged.csv, line 3 (data row 2): 2 cells, but the header names 3 columns"]
    binary = tmp_path / "binary.csv"
    binary.write_bytes(b"N,mu,nu\n\xff\xfe\x00\n")
    with pytest.raises(data.DataError, match="binary.csv: not a UTF-8 text file"):
        data.load(binary)
    ragged.write_text("N,mu,nu\n100,0.5,0.4\n300,0.3,0.4 # a note\n")
    assert list(data.load(ragged).nu) == [0.4, 0.4]


def test_N_and_flow_columns_together_are_ambiguous(tmp_path):
    path = tmp_path / "both.csv"
    path.write_text("N,mu,nu,shear_rate,viscosity,rho_p,d\n1,0.5,0.4,1,1,1,1\n2,0.5,0.4,1,1,1,1\n")
    with pytest.raises(data.DataError, match="not both"):
        data.load(path)


def test_labels_comments_and_nu_max(tmp_path):
    path = tmp_path / "digitised.csv"
    path.write_text(
        "# source: WebPlotDigitizer, Fig. 2 of the seed paper\n# digitised-by: a user\n"
        "N, mu, nu, series, fluid\n120, 0.5, 0.60, A, water\n900, 0.3, 0.60, A, water\n"
    )
    dataset = data.load(path, nu_max=0.64)
    assert not dataset.synthetic and dataset.mu_err is None
    assert dataset.metadata == {"source": "WebPlotDigitizer, Fig. 2 of the seed paper", "digitised-by": "a user"}
    assert list(dataset.series) == ["A", "A"] and list(dataset.line) == [4, 5]
    with pytest.raises(data.DataError, match="nu_max = 0.58"):
        data.load(path, nu_max=0.58)
