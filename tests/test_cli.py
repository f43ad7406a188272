"""fits/fit_bagnold.py as a user runs it: outputs, --no-plot, and bad input with exit status 2.

The default run, a fit that gives no result to trust, one bad file, --no-plot's imports and the
start from an empty cache run in a process of their own (the exit status as the shell sees it, and
what a fresh process imports and prints); the rest run through the command's own ``main`` here
(tests/support/commands.py).
"""

import csv
import json
import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest

from tests.support import commands

ROOT = pathlib.Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "fits" / "fit_bagnold.py"
GOOD_ROWS = ["N,mu,nu,mu_err", "100,0.6,0.4,0.03", "300,0.35,0.4,0.02", "1000,0.25,0.4,0.01", "3000,0.23,0.5,0.01"]


def run(arguments):
    return commands.in_process("fit_bagnold", arguments)


@pytest.fixture(scope="module")
def default_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("results")
    (out / "notes.txt").write_text("the user's own file\n")
    completed = commands.in_a_process("fit_bagnold", ["--out", out])
    return completed, out


def test_default_run_writes_everything(default_run):
    completed, out = default_run
    assert completed.returncode == 0, completed.stderr
    for name in ("figure2.png", "convergence.png", "sensitivities.png"):
        assert (out / name).stat().st_size > 10_000, name
    for name in ("fit.json", "points.csv", "curves.csv"):
        assert (out / name).stat().st_size > 1_000, name
    assert not list(out.glob(".*.part*")), "a temporary file was left behind"
    assert (out / "notes.txt").read_text() == "the user's own file\n", "a file of the user's was touched"
    assert "SYNTHETIC" in completed.stdout
    # The printed timings are fit.json's, then what came after it was written, then the whole command.
    timings = json.loads((out / "fit.json").read_text())["timings"]
    line = next(line for line in completed.stdout.splitlines() if line.startswith("timings (s): "))
    assert line.startswith("timings (s): " + ", ".join(f"{key} {value:.3f}" for key, value in timings.items())
                           + "; after the results: tables ")
    assert ", plot " in line and "; in all " in line and not {"tables", "plot"} & set(timings)


def test_a_band_that_reaches_below_zero_is_named_with_where_it_does():
    """mu > 0 for every parameter: a first-order band below 0 (eps a hair below 1) is the delta method failing."""
    import types

    fit_bagnold = commands.script("fit_bagnold")

    def curve(nu, low, labels=None):
        N = np.array([1e2, 1e3, 1e4])
        return types.SimpleNamespace(nu=np.full(3, nu), N=N, labels=labels or {},
                                     band=lambda: (np.asarray(low), np.asarray(low) + 1))
    lines = fit_bagnold._bands_past_zero([curve(0.4, [0.3, 0.1, 0.05]), curve(0.5, [0.2, -1e-3, -0.1], {"a": "Öl"})])
    assert lines == ["the 95 % band of the curve at nu = 0.5, a Öl reaches below mu = 0 from N = 1e+03: the delta "
                     "method's first order fails there; read the parameters' profile-likelihood intervals instead"]


def test_json_schema(default_run):
    _, out = default_run
    record = json.loads((out / "fit.json").read_text())
    required = {
        "eps", "a", "eps_std", "a_std", "correlation", "covariance", "chi2", "dof", "reduced_chi2", "aic", "bic",
        "intervals", "n_points", "converged", "iterations", "optimizer", "data", "synthetic", "timings", "model",
        "per", "p_value",
    }
    assert required <= set(record)
    assert "law" not in record and "points" not in record and "sensitivities" not in record
    assert record["synthetic"] is True and record["converged"] is True and record["optimizer"] == "lbfgs"
    assert record["n_points"] == 40 and record["dof"] == 38
    assert {"import", "compile", "fit"} <= set(record["timings"])
    assert set(record["intervals"]) == {"eps", "a"}
    assert record["p_value"] == pytest.approx(__import__("scipy").stats.chi2.sf(record["chi2"], 38), rel=1e-10)
    assert record["misfit"] is None and record["p_value_reason"] is None


def test_fit_json_is_the_results_own_record(default_run):
    """fit.json holds FitResult.to_dict() of the same fit, and adds only where the data came from and how it ran."""
    from granjax import fit

    _, out = default_run
    record = json.loads((out / "fit.json").read_text())
    own = fit.fit(ROOT / "data" / "synthetic_bagnold.csv").to_dict()
    assert set(record) - set(own) == {"exit_status", "data", "synthetic", "provenance", "warnings", "timings",
                                      "granjax_version"}
    assert json.loads(json.dumps(own, allow_nan=False)) == own, "to_dict() is JSON as it is"
    for key in ("eps", "a", "eps_std", "a_std", "chi2", "aic", "bic", "p_value"):
        assert record[key] == pytest.approx(own[key], rel=1e-9), key
    for key in ("names", "dof", "n_points", "status", "identifiability", "model", "per", "fixed", "problems"):
        assert record[key] == own[key], key
    assert record["intervals"]["a"]["95%"] == pytest.approx(own["intervals"]["a"]["95%"], rel=1e-9)
    assert (out / "fit.json").stat().st_size < 20_000, "the summary holds no per-point arrays"


def test_points_csv_one_row_per_data_point(default_run):
    """Each point's data, the model there with its delta-method standard error, the residual (data - model)/sigma
    and d mu/d theta, checked against granjax.mu, jax.grad and granjax.fit.prediction at the fitted values."""
    import granjax
    import jax
    import numpy as np
    import pandas

    from granjax import data, fit

    _, out = default_run
    record = json.loads((out / "fit.json").read_text())
    points = pandas.read_csv(out / "points.csv", keep_default_na=False)
    dataset = data.load(ROOT / "data" / "synthetic_bagnold.csv")
    assert len(points) == len(dataset) == 40
    assert list(points.columns) == ["N", "nu", "mu", "mu_err", "mu_model", "mu_model_std", "residual", "dmu_deps",
                                    "dmu_da", "series", "fluid"]
    column = {key: points[key].to_numpy(np.float64) for key in ("N", "nu", "mu", "mu_err", "mu_model", "residual")}
    np.testing.assert_array_equal(column["mu"], dataset.mu)
    np.testing.assert_array_equal(column["mu_err"], dataset.mu_err)
    np.testing.assert_allclose(column["mu_model"], granjax.mu(column["N"], record["eps"], record["a"], column["nu"]),
                               rtol=1e-12)
    np.testing.assert_allclose(column["residual"], (column["mu"] - column["mu_model"]) / column["mu_err"], rtol=1e-10,
                               atol=1e-12)
    assert float(np.sum(column["residual"] ** 2)) == pytest.approx(record["chi2"], rel=1e-10)
    assert points["fluid"].tolist() == dataset.fluid.tolist()
    dmu = np.array(jax.vmap(jax.grad(granjax.mu, argnums=(1, 2)), in_axes=(0, None, None, 0))(
        column["N"], record["eps"], record["a"], column["nu"])).T
    np.testing.assert_allclose(points[["dmu_deps", "dmu_da"]].to_numpy(), dmu, rtol=1e-10, atol=1e-300)
    # The model's standard error at each point: sqrt(g^T C g), granjax.fit.prediction's, at the same fit.
    result = fit.fit(dataset)
    for nu in np.unique(dataset.nu):
        at = dataset.nu == nu
        expected = fit.prediction(result, dataset.N[at], nu)
        np.testing.assert_allclose(points["mu_model_std"].to_numpy()[at], expected.std, rtol=1e-8, atol=1e-15)
    np.testing.assert_allclose(result.residuals, column["residual"], rtol=1e-10, atol=1e-12)
    assert abs(record["eps"] - 0.95) < 3 * record["eps_std"] and abs(record["a"] - 5) < 3 * record["a_std"]


def test_curves_csv_holds_every_drawn_curve_with_its_band(default_run):
    """The fit's curve at each concentration of the data, with the 95 % band of granjax.fit.prediction, and the
    paper's lines, each against granjax.mu."""
    import granjax
    import numpy as np
    import pandas

    from granjax import fit

    _, out = default_run
    record = json.loads((out / "fit.json").read_text())
    curves = pandas.read_csv(out / "curves.csv")
    assert list(curves.columns) == ["curve", "nu", "N", "mu_model", "mu_model_std", "mu_low_95", "mu_high_95"]
    result = fit.fit(ROOT / "data" / "synthetic_bagnold.csv")
    fitted = curves[curves["curve"] == "fit"]
    assert sorted(set(fitted["nu"])) == [0.375, 0.555]
    for nu, curve in fitted.groupby("nu"):
        N = curve["N"].to_numpy()
        assert np.all(np.diff(N) > 0) and N[0] <= 1.0 and N[-1] >= 1e5
        np.testing.assert_allclose(curve["mu_model"], granjax.mu(N, record["eps"], record["a"], nu), rtol=1e-12)
        expected = fit.prediction(result, N, nu)
        np.testing.assert_allclose(curve["mu_model_std"], expected.std, rtol=1e-8, atol=1e-15)
        low, high = expected.band()
        np.testing.assert_allclose(curve["mu_low_95"], low, rtol=1e-8, atol=1e-15)
        np.testing.assert_allclose(curve["mu_high_95"], high, rtol=1e-8, atol=1e-15)
    paper = curves[curves["curve"] == "paper"]
    assert sorted(set(paper["nu"])) == [0.40, 0.56] and paper["mu_model_std"].isna().all()
    for nu, curve in paper.groupby("nu"):
        np.testing.assert_allclose(curve["mu_model"], granjax.mu(curve["N"].to_numpy(), 0.95, 5.0, nu), rtol=1e-12)


def test_no_plot_never_imports_matplotlib(tmp_path):
    code = (
        "import runpy, sys\n"
        f"sys.argv = [{str(SCRIPT)!r}, *sys.argv[1:]]\n"
        f"sys.path.insert(0, {str(SCRIPT.parent)!r})  # as python does for a script\n"
        "try:\n"
        f"    runpy.run_path({str(SCRIPT)!r}, run_name='__main__')\n"
        "except SystemExit as stop:\n"
        "    assert stop.code == 0, stop.code\n"
        "assert 'matplotlib' not in sys.modules, 'matplotlib was imported'\n"
    )
    completed = subprocess.run([sys.executable, "-c", code, "--no-plot", "--out", str(tmp_path)],
                               capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert completed.returncode == 0, completed.stderr
    assert (tmp_path / "fit.json").exists() and not list(tmp_path.glob("*.png"))


def test_adam_from_the_command_line(tmp_path):
    completed = run(["--optimizer", "adam", "--start", "0.8,2", "--no-plot", "--out", str(tmp_path)])
    assert completed.returncode == 0, completed.stderr
    record = json.loads((tmp_path / "fit.json").read_text())
    assert record["optimizer"] == "adam" and record["converged"] and record["start"] == {"eps": 0.8, "a": 2.0}


BAD_FILES = {
    "missing_column": (["N,mu,mu_err", "100,0.5,0.01", "200,0.4,0.01"], "missing required column 'nu'"),
    "missing_flow_column": (["mu,nu,shear_rate,viscosity,rho_p", "0.5,0.4,10,0.001,1000"] * 1,
                            "flow column(s) d"),
    "non_numeric": ([*GOOD_ROWS, "5000,abc,0.4,0.01"], "line 7 (data row 5), column 'mu': 'abc' is not a number"),
    "nan": ([*GOOD_ROWS[:2], "nan,0.3,0.4,0.01", *GOOD_ROWS[2:]], "column 'N': nan is not a finite number"),
    "inf": ([*GOOD_ROWS, "inf,0.3,0.4,0.01"], "column 'N': inf is not a finite number"),
    "nu_range": ([*GOOD_ROWS, "4000,0.3,0.75,0.01"], "column 'nu': 0.75 is outside the valid range (0, nu_max = 0.74)"),
    "mu_nonpositive": ([*GOOD_ROWS, "4000,0,0.4,0.01"], "column 'mu': 0 is outside the valid range (0, inf)"),
    "N_nonpositive": ([*GOOD_ROWS, "-3,0.3,0.4,0.01"], "column 'N': -3 is outside the valid range (0, inf)"),
    "mu_err_nonpositive": ([*GOOD_ROWS, "4000,0.3,0.4,-0.01"], "column 'mu_err': -0.01 is outside the valid range"),
    "empty": ([], "the file has no header and no rows (empty?)"),
    "header_only": (["N,mu,nu"], "no data rows"),
    "too_few_points": (["N,mu,nu", "100,0.5,0.4"], "fewer than the 2 a data set needs"),
    "unknown_column": (["N,mu,nu,mu_error", "100,0.5,0.4,0.1", "200,0.4,0.4,0.1"], "unknown column(s) 'mu_error'"),
    "empty_cell": ([*GOOD_ROWS, "4000,,0.4,0.01"], "column 'mu': empty cell"),
}


@pytest.mark.parametrize("case", BAD_FILES)
def test_bad_file_exits_2_with_a_message(tmp_path, case):
    rows, expected = BAD_FILES[case]
    path = tmp_path / f"{case}.csv"
    path.write_text("# a user's file\n" + "\n".join(rows) + ("\n" if rows else ""))
    completed = run(["--data", str(path), "--no-plot", "--out", str(tmp_path / "out")])
    assert completed.returncode == 2
    assert expected in completed.stderr, completed.stderr
    assert path.name in completed.stderr
    assert "Traceback" not in completed.stderr
    assert not (tmp_path / "out").exists(), "nothing is written for a bad file"


def test_a_bad_file_exits_2_from_the_shell_too(tmp_path):
    rows, expected = BAD_FILES["non_numeric"]
    path = tmp_path / "non_numeric.csv"
    path.write_text("# a user's file\n" + "\n".join(rows) + "\n")
    completed = commands.in_a_process("fit_bagnold", ["--data", path, "--no-plot", "--out", tmp_path / "out"])
    assert completed.returncode == 2 and expected in completed.stderr, completed.stderr
    assert len(completed.stderr.strip().splitlines()) == 1 and not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    "arguments,expected",
    [
        (["--data", "no/such/file.csv"], "no such file"),
        (["--optimizer", "sgd"], "invalid choice: 'sgd'"),
        (["--start", "0.9"], "--start must be two numbers"),
        (["--start", "x,y"], "--start must be two numbers"),
        (["--start", "1.5,5"], "invalid start: eps = 1.5 must lie inside (0, 1) to start a fit"),
        (["--start", "1,5"], "invalid start: eps = 1 must lie inside (0, 1) to start a fit"),
        (["--start", "0.9,-2"], "invalid start: a = -2 must lie inside (0, inf) to start a fit"),
        (["--nu-max", "1.5"], "nu_max = 1.5 is outside its valid range (0, 1]"),
        (["--bogus"], "unrecognized arguments: --bogus"),
        (["--fix", "eps"], "--fix takes NAME=VALUE"),
        (["--fix", "eps=high"], "'high' is not a number"),
        (["--fix", "c=1"], "fix: unknown parameter(s) c"),
        (["--fix", "eps=1.5"], "fix: eps = 1.5 is outside its range (0, 1]"),
        (["--fix", "eps=1.0000001"], "fix: eps = 1.0000001 is outside its range (0, 1]"),
        (["--fix", "eps=0.9", "--fix", "eps=0.8"], "--fix eps given twice"),
        (["--per", "a=nu"], "give one of the label columns series, fluid, source"),
        (["--per", "a=source"], "the data have no 'source' labels"),
        (["--per", "a=fluid", "--fix", "a=5"], "a cannot be both fixed and fitted per label"),
        (["--fix", "eps=0.95", "--fix", "a=5"], "every parameter of the barnocki-davis model is fixed"),
        (["--law", "hertz"], "invalid choice: 'hertz'"),
    ],
)
def test_bad_argument_exits_2_with_one_line(tmp_path, arguments, expected):
    completed = run([*arguments, "--no-plot", "--out", str(tmp_path / "out")])
    assert completed.returncode == 2
    assert expected in completed.stderr, completed.stderr
    assert len(completed.stderr.strip().splitlines()) == 1, completed.stderr
    assert "Traceback" not in completed.stderr


def test_out_must_be_a_folder(tmp_path):
    target = tmp_path / "a_file"
    target.write_text("keep me")
    completed = run(["--no-plot", "--out", str(target)])
    assert completed.returncode == 2 and "not a folder" in completed.stderr
    assert target.read_text() == "keep me"


@pytest.mark.parametrize("name, result", [("fit_bagnold", "fit.json"), ("compare_models", "comparison.json"),
                                          ("sample_bagnold", "posterior.json")])
def test_a_folder_named_as_a_result_file_is_bad_input_before_any_work(tmp_path, name, result):
    """No file could take its place: found after the whole computation, that would pass for a bug of granjax."""
    out = tmp_path / "out"
    (out / result).mkdir(parents=True)
    completed = commands.in_process(name, ["--out", out])
    assert completed.returncode == 2, completed.stderr
    assert f"--out {out} holds a folder named {result}, a file this command writes there" in completed.stderr
    assert completed.stdout == "" and (out / result).is_dir()


@pytest.mark.parametrize("name, figures", [("fit_bagnold", ["figure2.png", "convergence.png", "sensitivities.png"]),
                                            ("compare_models", ["comparison.png"])])
def test_no_plot_removes_the_figures_an_earlier_run_left_and_nothing_else(tmp_path, name, figures):
    """Beside this run's results, an earlier run's figures would show another result."""
    out = tmp_path / "out"
    out.mkdir()
    for figure in figures:
        (out / figure).write_bytes(b"an earlier run's figure")
    (out / "mine.png").write_bytes(b"the user's own figure")
    completed = commands.in_process(name, ["--no-plot", "--out", out])
    assert completed.returncode == 0, completed.stderr
    assert not any((out / figure).exists() for figure in figures) and (out / "mine.png").exists()
    assert f"removed {', '.join(figures)} from {out}" in completed.stdout


def _strict_json(path):
    """fit.json as strict JSON: NaN or Infinity in it is an error."""
    def refuse(constant):
        raise ValueError(f"{constant} in {path.name}: not strict JSON")

    return json.loads(path.read_text(), parse_constant=refuse)


def _write(path, rows):
    path.write_text("# a user's file\n" + "\n".join(rows) + "\n")
    return path


def test_a_fit_that_gives_no_result_to_trust_exits_3_and_still_writes_why(tmp_path):
    # Every point below the onset N0: the parameters are not identifiable.
    rows = ["N,mu,nu,mu_err"] + [f"{n},{0.8195 * f:.6f},0.4,0.02" for n, f in
                                  zip((1, 2, 4, 8, 16, 30), (1.01, 0.99, 1.0, 1.02, 0.98, 1.0))]
    path = _write(tmp_path / "flat.csv", rows)
    completed = commands.in_a_process("fit_bagnold", ["--data", path, "--no-plot", "--out", tmp_path / "out"])
    assert completed.returncode == 3, completed.stderr
    assert "likely cause: the data" in completed.stderr
    record = _strict_json(tmp_path / "out" / "fit.json")
    assert record["identifiability"] in ("singular", "on_bound", "unbounded") and record["exit_status"] == 3
    assert record["problems"] and record["cause"].startswith("the data")
    assert "Traceback" not in completed.stderr


def test_a_start_far_away_still_reaches_the_optimum(tmp_path):
    completed = run(["--start", "0.01,1000", "--no-plot", "--out", str(tmp_path)])
    assert completed.returncode == 0, completed.stderr
    record = _strict_json(tmp_path / "fit.json")
    assert record["status"] == "converged" and record["start"] == {"eps": 0.01, "a": 1000.0}
    assert abs(record["eps"] - 0.9511655) < 1e-6 and abs(record["a"] - 5.171196) < 1e-5


def test_no_degrees_of_freedom_give_strict_json(tmp_path):
    path = _write(tmp_path / "two.csv", ["N,mu,nu", "300,0.5,0.4", "3000,0.3,0.4"])
    completed = run(["--data", str(path), "--no-plot", "--out", str(tmp_path / "out")])
    record = _strict_json(tmp_path / "out" / "fit.json")
    assert record["dof"] == 0 and record["reduced_chi2"] is None and record["converged"] is True
    assert completed.returncode == 0, completed.stderr


def test_labels_with_hash_and_unusual_concentrations_draw_their_figures(tmp_path):
    rows = ["N,mu,nu,mu_err,source"] + [
        f"{n},{m},0.4012345,{0.05 * m:.5f},\"Hunt 2002, Fig. #3\"" for n, m in
        ((150, 0.62), (300, 0.41), (800, 0.30), (2000, 0.25), (6000, 0.23), (20000, 0.22))]
    path = _write(tmp_path / "digitised.csv", rows)
    completed = run(["--data", str(path), "--nu-max", "0.64", "--out", str(tmp_path / "out")])
    assert completed.returncode in (0, 3), completed.stderr
    assert "Traceback" not in completed.stderr
    for name in ("figure2.png", "convergence.png", "sensitivities.png"):
        assert (tmp_path / "out" / name).stat().st_size > 10_000
    record = _strict_json(tmp_path / "out" / "fit.json")
    assert record["nu_max"] == 0.64
    with open(tmp_path / "out" / "curves.csv", newline="") as handle:
        first = next(iter(csv.DictReader(handle)))
    assert (first["curve"], first["nu"]) == ("fit", "0.4012345"), first


def test_the_default_run_says_nothing_it_should_not(default_run):
    completed, out = default_run
    assert completed.stderr == "", completed.stderr  # no warnings, no source lines
    record = _strict_json(out / "fit.json")
    assert record["status"] == "converged" and record["identifiability"] == "identifiable"
    assert record["exit_status"] == 0 and record["local_minima"] == []
    timings = record["timings"]
    assert "plot" not in timings, "fit.json is written before the figures"
    assert timings["total"] >= sum(v for k, v in timings.items() if k != "total") - 1e-9


@pytest.mark.parametrize("make,expected", [
    (lambda tmp: tmp, "is a folder, not a CSV file"),
])
def test_data_that_is_a_folder_is_one_line(tmp_path, make, expected):
    completed = run(["--data", str(make(tmp_path)), "--no-plot", "--out", str(tmp_path / "out")])
    assert completed.returncode == 2 and expected in completed.stderr
    assert len(completed.stderr.strip().splitlines()) == 1, completed.stderr


def test_out_that_cannot_be_created_is_one_line_naming_it(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("keep me")
    completed = run(["--no-plot", "--out", str(blocker / "results")])
    assert completed.returncode == 2 and "--out" in completed.stderr and "is a file, not a folder" in completed.stderr
    assert len(completed.stderr.strip().splitlines()) == 1, completed.stderr
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        if os.access(locked, os.W_OK):
            pytest.skip("running as a user who may write anywhere (root): an unwritable folder cannot be made")
        completed = run(["--no-plot", "--out", str(locked / "results")])
        assert completed.returncode == 2 and "--out" in completed.stderr and "not writable" in completed.stderr
    finally:
        locked.chmod(0o700)


def test_semicolon_files_are_read(tmp_path):
    path = _write(tmp_path / "semicolons.csv", [row.replace(",", ";") for row in GOOD_ROWS])
    completed = run(["--data", str(path), "--no-plot", "--out", str(tmp_path / "out")])
    assert completed.returncode in (0, 3), completed.stderr
    assert _strict_json(tmp_path / "out" / "fit.json")["n_points"] == 4


def test_help_documents_the_exit_statuses():
    completed = run(["--help"])
    assert completed.returncode == 0
    assert "exit status: 0" in completed.stdout and "3 for" in completed.stdout and "2 for bad input" in completed.stdout


def test_a_first_and_a_later_run_give_the_same_numbers(tmp_path):
    """An empty compilation cache and the one it leaves: the same fit.json to the last digit, timings apart."""
    environment = dict(os.environ, GRANJAX_CACHE_DIR=str(tmp_path / "cache"))
    records = []
    for name in ("first", "later"):
        completed = commands.in_a_process("fit_bagnold", ["--no-plot", "--out", tmp_path / name], environment)
        assert completed.returncode == 0, completed.stderr
        record = _strict_json(tmp_path / name / "fit.json")
        record.pop("timings")
        records.append(record)
    assert any((tmp_path / "cache").iterdir()), "JAX's persistent cache kept nothing"
    assert records[0] == records[1]


def test_per_fluid_records_one_value_per_label_with_eps_shared(tmp_path):
    completed = run(["--per", "a=fluid", "--no-plot", "--out", str(tmp_path)])
    assert completed.returncode == 0, completed.stderr
    record = _strict_json(tmp_path / "fit.json")
    # The labels in the order the file first names them, as the figures' symbols take them: water, then mixture.
    assert record["names"] == ["eps", "a[water]", "a[mixture]"] and list(record["per"]["a"]) == ["water", "mixture"]
    for label, entry in record["per"]["a"].items():
        assert entry["value"] == record[f"a[{label}]"] and entry["std"] == record[f"a[{label}]_std"]
        assert 4 < entry["value"] < 6  # the synthetic set was made with a = 5 for both fluids
    assert record["per_columns"] == {"a": "fluid"} and record["fixed"] == {}
    assert record["model"] == "barnocki-davis"


def test_fix_holds_a_parameter_and_records_it(tmp_path):
    """The fixed value is recorded and printed as given, to its last digit: 1 - 1e-12 is not 1."""
    completed = run(["--fix", "eps=0.999999999999", "--start", "0.5,2", "--no-plot", "--out", str(tmp_path)])
    assert completed.returncode == 0, completed.stderr
    record = _strict_json(tmp_path / "fit.json")
    assert record["names"] == ["a"] and record["fixed"] == {"eps": 0.999999999999} and record["per"] == {}
    assert record["start"] == {"a": 2.0}
    assert "eps          = 0.999999999999 (fixed)" in completed.stdout


def test_law_exponential_fits_the_exponential_set(tmp_path):
    data = ROOT / "data" / "synthetic_exponential.csv"
    completed = run(["--law", "exponential", "--data", str(data), "--out", str(tmp_path)])
    assert completed.returncode == 0, completed.stderr
    record = _strict_json(tmp_path / "fit.json")
    assert record["model"] == "exponential" and record["synthetic"] is True
    # The set was made at eps = 0.95, a = 12.5 (data/make_synthetic.py --law exponential).
    for name, truth in (("eps", 0.95), ("a", 12.5)):
        assert abs(record[name] - truth) < 4 * record[f"{name}_std"], name
    assert (tmp_path / "figure2.png").stat().st_size > 10_000


def test_import_works_beside_a_clone_named_granjax(tmp_path):
    """From the folder that holds a clone named granjax, installed as README.md says, the package is the clone's.

    The clone's folder is on sys.path first (the working directory) and holds no __init__.py:
    an editable install by an import hook would lose to it (an empty namespace package);
    hatchling's .pth entry puts the clone's root on sys.path, where granjax/ is a package.
    """
    import shutil
    import sysconfig

    clone = tmp_path / "granjax"
    clone.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, clone / name)
    shutil.copytree(ROOT / "granjax", clone / "granjax", ignore=shutil.ignore_patterns("__pycache__"))
    environment = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(environment)], check=True, timeout=300)
    python = environment / "bin" / "python"
    # jax, numpy and the build backend from this environment, so that nothing is downloaded; this
    # environment's pip installs into the new one (pip's --python).
    site = subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          capture_output=True, text=True, check=True).stdout.strip()
    (pathlib.Path(site) / "parent.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    installed = subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install", "--quiet",
                                "--no-deps", "--no-build-isolation", "-e", "."], capture_output=True, text=True,
                               cwd=clone, timeout=600)
    assert installed.returncode == 0, installed.stderr
    completed = subprocess.run([str(python), "-c", "import granjax; print(granjax.__file__); "
                                "print(granjax.mu(1e3, 0.95, 5.0, 0.4))"],
                               capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert completed.returncode == 0, completed.stderr
    where, value = completed.stdout.split()
    assert pathlib.Path(where) == clone / "granjax" / "__init__.py"
    assert float(value) > 0


def test_a_misfit_is_warned_of_in_one_line_and_the_exit_status_stays_0(tmp_path):
    """mu_err a tenth of the bundled set's: the model cannot describe the data within it, yet the fit is sound."""
    rows = [row for row in (ROOT / "data" / "synthetic_bagnold.csv").read_text().splitlines()
            if row and not row.startswith("#")]
    assert rows[0].endswith(",mu_err")
    path = tmp_path / "tight.csv"
    path.write_text("\n".join([rows[0]] + [f"{row.rpartition(',')[0]},{float(row.rpartition(',')[2]) / 10!r}"
                                           for row in rows[1:]]) + "\n")
    completed = run(["--data", str(path), "--no-plot", "--out", str(tmp_path / "out")])
    assert completed.returncode == 0, completed.stderr
    lines = [line for line in completed.stdout.splitlines() if "does not describe the data within mu_err" in line]
    assert len(lines) == 1
    record = _strict_json(tmp_path / "out" / "fit.json")
    assert record["p_value"] < 1e-3 and record["misfit"] and record["status"] == "converged"


class Killed(BaseException):
    """The process killed at a hook: no handler of the command's catches it, as none would catch a SIGKILL."""


def test_a_command_killed_while_it_writes_leaves_each_file_old_or_new_and_whole(tmp_path, monkeypatch):
    """Killed half-way through points.csv: every result file is the old run's, whole, byte for byte, and no
    new fit.json stands beside the old tables. A writer into the file itself would leave half a table there."""
    import pyarrow.csv

    out = tmp_path / "out"
    assert run(["--fix", "eps=0.95", "--no-plot", "--out", str(out)]).returncode == 0
    old = {name: (out / name).read_bytes() for name in ("fit.json", "points.csv", "curves.csv")}
    assert json.loads(old["fit.json"])["names"] == ["a"]
    written = pyarrow.csv.write_csv

    def killed_half_way(table, handle, **options):
        written(table.slice(0, table.num_rows // 2), handle, **options)
        handle.flush()
        raise Killed

    monkeypatch.setattr(pyarrow.csv, "write_csv", killed_half_way)
    with pytest.raises(Killed):
        run(["--no-plot", "--out", str(out)])
    for name, content in old.items():
        assert (out / name).read_bytes() == content, f"{name}: the old run's, whole"
    assert not list(out.glob(".*.part*"))


def test_a_command_killed_while_it_draws_leaves_no_cut_figure_and_no_earlier_run_s(tmp_path, monkeypatch):
    """Killed half-way through a figure's PNG: the new results stand whole, with no earlier run's figure beside
    them (it would show another fit) and no cut PNG (a savefig into the file itself would leave one)."""
    from matplotlib.figure import Figure

    out = tmp_path / "out"
    assert run(["--fix", "eps=0.95", "--out", str(out)]).returncode == 0
    saved = Figure.savefig

    def killed_half_way(figure, path, **options):
        saved(figure, path, **options)
        with open(path, "r+b") as handle:
            handle.truncate(100)
        raise Killed

    monkeypatch.setattr(Figure, "savefig", killed_half_way)
    with pytest.raises(Killed):
        run(["--out", str(out)])
    assert json.loads((out / "fit.json").read_text())["names"] == ["eps", "a"], "fit.json: the new run's"
    assert "dmu_deps" in (out / "points.csv").read_text().splitlines()[0], "points.csv: the new run's"
    assert not list(out.glob("*.png")) and not list(out.glob(".*.part*"))


def test_a_figure_that_fails_keeps_the_results_names_itself_and_exits_1(tmp_path, monkeypatch):
    from granjax import plot

    def broken(*arguments, **options):
        raise RuntimeError("a bug in a figure")

    monkeypatch.setattr(plot, "sensitivities", broken)
    out = tmp_path / "out"
    out.mkdir()
    (out / "sensitivities.png").write_bytes(b"an earlier run's figure, which must not pass for this run's")
    completed = run(["--out", str(out)])
    assert completed.returncode == 1, completed.stderr
    assert "sensitivities.png could not be drawn" in completed.stderr and "Traceback" in completed.stderr
    for name in ("fit.json", "points.csv", "curves.csv", "figure2.png", "convergence.png"):
        assert (out / name).stat().st_size > 1_000, name
    assert not (out / "sensitivities.png").exists()
    assert json.loads((out / "fit.json").read_text())["exit_status"] == 1, "fit.json: the command's own status"
    # A plotting library that cannot be imported fails every figure, after the results, in the same way.
    import granjax

    monkeypatch.delattr(granjax, "plot")
    monkeypatch.setitem(sys.modules, "granjax.plot", None)
    completed = run(["--out", str(out)])
    assert completed.returncode == 1 and "Traceback" in completed.stderr, completed.stderr
    assert all(f"the figure {name} could not be drawn" in completed.stderr
               for name in ("figure2.png", "convergence.png", "sensitivities.png")), completed.stderr
    assert not list(out.glob("*.png")) and json.loads((out / "fit.json").read_text())["exit_status"] == 1


def test_a_bug_is_a_traceback_and_exit_1_not_bad_input(tmp_path, monkeypatch):
    from granjax import fit

    def broken(*arguments, **options):
        raise ValueError("an internal inconsistency")

    monkeypatch.setattr(fit, "fit", broken)
    completed = run(["--no-plot", "--out", str(tmp_path / "out")])
    assert completed.returncode == 1
    assert "Traceback" in completed.stderr and "an internal inconsistency" in completed.stderr
    assert "a bug in granjax" in completed.stderr


@pytest.mark.parametrize("name", ["fit_bagnold", "compare_models", "sample_bagnold"])
def test_every_command_says_its_version(name):
    import granjax

    completed = commands.in_process(name, ["--version"])
    assert completed.returncode == 0 and completed.stdout == f"{name}.py (granjax {granjax.__version__})\n"


def test_a_reader_that_leaves_early_costs_no_result(tmp_path):
    """``fit_bagnold.py | head``: the pipe's reader is gone before the report is printed; the command still writes
    its results and exits with its own status, not a BrokenPipeError's traceback and 1."""
    path = tmp_path / "good.csv"
    path.write_text("\n".join(GOOD_ROWS) + "\n")
    read, write = os.pipe()
    os.close(read)
    try:
        completed = subprocess.run([sys.executable, str(SCRIPT), "--data", path, "--no-plot", "--out", tmp_path / "out"],
                                   stdout=write, stderr=subprocess.PIPE, text=True, cwd=ROOT, timeout=600)
    finally:
        os.close(write)
    assert completed.returncode in (0, 3) and "Traceback" not in completed.stderr, completed.stderr
    assert json.loads((tmp_path / "out" / "fit.json").read_text())["exit_status"] == completed.returncode


@pytest.mark.parametrize("name,written", [("fit_bagnold", "points.csv"), ("compare_models", "comparison.png"),
                                          ("sample_bagnold", "posterior.json")])
def test_data_that_the_command_would_overwrite_is_refused(tmp_path, name, written):
    """--data inside --out under the name of one of the command's own outputs: refused before any work."""
    path = tmp_path / "out" / written
    path.parent.mkdir()
    path.write_text("\n".join(GOOD_ROWS) + "\n")
    completed = commands.in_process(name, ["--data", path, "--out", tmp_path / "out"])
    assert completed.returncode == 2 and "is a file this command writes in --out" in completed.stderr, completed.stderr
    assert path.read_text() == "\n".join(GOOD_ROWS) + "\n" and os.listdir(path.parent) == [written]


def test_a_label_no_installed_font_can_draw_is_named_once_per_figure(tmp_path):
    """A fluid named in Chinese (水, water): drawn from a fallback font where one is installed (Noto Sans CJK, ...);
    where none is, each figure that shows it says so in one line that names the character, in place of matplotlib's
    warning per glyph drawn, and the results and figures are written all the same."""
    from matplotlib import font_manager
    from matplotlib.ft2font import FT2Font

    from granjax.plot import _style

    path = tmp_path / "cjk.csv"
    path.write_text("N,mu,nu,fluid\n" + "".join(f"{N},{mu},0.5,\u6c34 #1\n" for N, mu in (
        (100, 0.79), (300, 0.7), (1000, 0.6), (3000, 0.5), (10000, 0.45))), encoding="utf-8")
    completed = run(["--data", path, "--out", tmp_path / "out"])
    assert completed.returncode == 0, completed.stderr
    assert {file.name for file in (tmp_path / "out").iterdir()} >= {"fit.json", "figure2.png", "sensitivities.png"}
    installed = {entry.name for entry in font_manager.fontManager.ttflist}
    fonts = ["DejaVu Sans", *(font for font in _style.FALLBACK_FONTS if font in installed)]
    drawable = any(0x6C34 in FT2Font(font_manager.findfont(font)).get_charmap() for font in fonts)
    lines = [line for line in completed.stderr.splitlines() if "no installed font" in line]
    assert lines == ([] if drawable else [
        f"WARNING: {name}: no installed font has \u6c34 (U+6C34), which a label or a name holds: drawn as a box; "
        "install a font that has it (Noto Sans CJK, for Chinese, Japanese and Korean), and the figures take it"
        for name in ("figure2.png", "sensitivities.png")])
    assert "Glyph" not in completed.stderr
