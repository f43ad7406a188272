"""A lab's own file fits as it is: spreadsheet exports, headers of one's own, what users hold, exact data.

Each repaired file is checked against its clean twin: the same points, bit for bit, and so the
same fit to the last digit (one fit per kind of input, reusing one compiled kernel).
"""

import contextlib
import dataclasses
import io
import warnings

import numpy as np
import pytest

from granjax import data, fit
from tests.support import scipy_fit
from tests.test_data import assert_same_points, problems_of

CLEAN = """# digitised: Fig. 2 of the seed paper
N,mu,nu,mu_err,fluid
120,0.62,0.555,0.031,water
340,0.41,0.555,0.0205,water
900,0.3,0.555,0.015,mixture
2500,0.26,0.375,0.013,mixture
7000,0.235,0.375,0.01175,water
"""
# What a spreadsheet in a decimal-comma locale writes for the same table ("CSV UTF-8", semicolons):
# a byte-order mark, CRLF line ends, the lab's own headers, a units row, empty columns to the right
# of the table, rows of bare separators below it.
EXPORT = (
    "\ufeff# digitised: Fig. 2 of the seed paper\r\n"
    "Bagnold number;stress ratio;nu;mu_err;fluid;;;\r\n"
    "(-);(-);(-);(-);;;;\r\n"
    "120;0,62;0,555;0,031;water;;;\r\n"
    "340;0,41;0,555;0,0205;water;;;\r\n"
    "900;0,3;0,555;0,015;mixture;;;\r\n"
    "2500;0,26;0,375;0,013;mixture;;;\r\n"
    "7000;0,235;0,375;0,01175;water;;;\r\n"
    ";;;;;;;\r\n"
    ";;;;;;;\r\n"
)
OWN_HEADERS = {"N": "Bagnold number", "mu": "stress ratio"}


def write(folder, name, text, encoding="utf-8"):
    path = folder / name
    path.write_bytes(text.encode(encoding))
    return path


def commented_units(text):
    return text.replace("(-);(-)", "# (-);(-)", 1)


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    return write(tmp_path_factory.mktemp("clean"), "clean.csv", CLEAN)


def test_a_units_row_is_read_as_the_columns_units(tmp_path, clean):
    assert_same_points(data.load(write(tmp_path, "export.csv", EXPORT), columns=OWN_HEADERS), data.load(clean))
    in_percent = EXPORT.replace("(-);(-);(-)", "(-);(-);[%]").replace(";0,555;", ";55,5;").replace(";0,375;", ";37,5;")
    percent = data.load(write(tmp_path, "percent.csv", in_percent), columns=OWN_HEADERS)
    assert percent.notes == ("converted to SI: nu from % (a pure number)",)
    assert_same_points(dataclasses.replace(percent, notes=()), data.load(clean))
    # A pure number's unit written as 1 beside the others' (data/README.md), not a row of values.
    ones = data.load(write(tmp_path, "ones.csv", in_percent.replace("(-);(-);[%];(-)", "1;1;[%];1")),
                     columns=OWN_HEADERS)
    assert_same_points(dataclasses.replace(ones, notes=()), data.load(clean))
    assert_same_points(data.load(write(tmp_path, "dash.csv", EXPORT.replace("(-);(-);(-);(-)", "1;-;1;1")),
                                 columns=OWN_HEADERS), data.load(clean))


@pytest.mark.parametrize("variant", ["export", "tabs", "Excel's sep=;", "Excel's sep=tab", "trailing columns",
                                     "bare rows", "own headers", "short rows"])
def test_repaired_files_give_the_points_of_their_clean_twin(tmp_path, clean, variant):
    text = {
        "export": commented_units(EXPORT),
        "tabs": commented_units(EXPORT).replace(";", "\t"),
        # Excel's CSV exports may name their separator on a line of its own before the table.
        "Excel's sep=;": "\ufeffsep=;\r\n" + commented_units(EXPORT).lstrip("\ufeff"),
        "Excel's sep=tab": "sep=\t\r\n" + commented_units(EXPORT).lstrip("\ufeff").replace(";", "\t"),
        "trailing columns": CLEAN.replace("fluid\n", "fluid,,,\n").replace("water\n", "water,,,\n"),
        "bare rows": CLEAN.replace("water\n", "water\n,,,,\n\n  ,  ,,,\n"),
        "own headers": CLEAN.replace("N,mu,", "Bagnold number,stress ratio,"),
        "short rows": CLEAN.replace("mu_err,fluid", "mu_err,fluid,,") .replace("water\n", "water,\n"),
    }[variant]
    exports = ("export", "tabs", "Excel's sep=;", "Excel's sep=tab")
    columns = OWN_HEADERS if variant in exports + ("own headers",) else None
    repaired, twin = data.load(write(tmp_path, "repaired.csv", text), columns=columns), data.load(clean)
    if variant in exports:
        tabs = variant in ("tabs", "Excel's sep=tab")
        assert repaired.comments[1:] == ("(-);(-);(-);(-);;;;".replace(";", "\t" if tabs else ";").strip(),)
        assert repaired.notes[-1].startswith("1 line(s) below the header start with '#' and are left out")
        # The units row, commented out.
        repaired = dataclasses.replace(repaired, comments=repaired.comments[:1], notes=repaired.notes[:-1])
    assert_same_points(repaired, twin)


def test_a_units_row_below_a_comment_or_a_blank_line_is_still_the_units_row(tmp_path, clean):
    for between in ("# exported by the rheometer\r\n", "\r\n", ";;;;;;;\r\n", '"";"";"";"";"";"";"";""\r\n'):
        text = EXPORT.replace("(-);(-)", between + "(-);(-)", 1)
        read = data.load(write(tmp_path, "export.csv", text), columns=OWN_HEADERS)
        assert_same_points(dataclasses.replace(read, comments=read.comments[:1], notes=()), data.load(clean))
        assert read.line.tolist() == [5, 6, 7, 8, 9], between


def test_a_unit_given_by_the_header_and_the_units_row_must_agree_and_a_count_s_unit_is_no_comment(tmp_path, clean):
    # Either could be the slip: a viscosity in mPa s read as Pa s makes a a thousandfold off, and fits as well.
    conflict = EXPORT.replace("stress ratio;nu;", "stress ratio;nu [%];")
    assert problems_of(data.load, write(tmp_path, "conflict.csv", conflict), columns=OWN_HEADERS) == [
        "conflict.csv, column 'nu': the header gives its unit as '%' and the units row as '-'; give it once"]
    # '#' as the unit of a column of run numbers: the units row, of the header's cells, is no comment.
    counted = EXPORT.replace("\r\nBagnold", "\r\nNr;Bagnold").replace("\r\n(-)", "\r\n#;(-)")
    for k, row in enumerate(("120;", "340;", "900;", "2500;", "7000;")):
        counted = counted.replace(f"\r\n{row}", f"\r\n{k + 1};{row}", 1)
    counted = counted.replace(";;;;;;;\r\n", ";;;;;;;;\r\n")
    read = data.load(write(tmp_path, "counted.csv", counted), columns=OWN_HEADERS)
    assert read.notes == ("columns left out (not in the schema): 'Nr'",) and read.comments == (
        "digitised: Fig. 2 of the seed paper",)
    assert_same_points(dataclasses.replace(read, notes=()), data.load(clean))


def test_every_input_users_hold_gives_the_same_fit_to_the_last_digit(tmp_path, clean):
    pandas = pytest.importorskip("pandas")
    export = write(tmp_path, "export.csv", commented_units(EXPORT))
    reference = fit.fit(data.load(clean))
    assert reference.trusted
    frame = pandas.read_csv(clean, comment="#")
    mapping = {column: frame[column].to_numpy() for column in frame.columns}
    for given in (str(clean), clean, frame, mapping, data.load(export, columns=OWN_HEADERS)):
        result = fit.fit(given)
        assert (result.values, result.std, result.chi2, result.intervals) == \
            (reference.values, reference.std, reference.chi2, reference.intervals), type(given)
        np.testing.assert_array_equal(result.covariance, reference.covariance, strict=True)
    with pytest.raises(TypeError, match="a pandas DataFrame, a path to a CSV file .str or os.PathLike. or a mapping"):
        fit.fit([1.0, 2.0])
    with pytest.raises(TypeError, match="not int"):
        fit.compare(42, {"shared": {}})


def test_decimal_commas_are_read_in_semicolon_and_tab_files_only(tmp_path):
    semicolons = write(tmp_path, "comma.csv", "N;mu;nu\n100;0,5;0,4\n200;0,4;3,5e-1\n300;1;0,4\n")
    points = write(tmp_path, "point.csv", "N;mu;nu\n100;0.5;0.4\n200;0.4;3.5e-1\n300;1;0.4\n")
    assert_same_points(data.load(semicolons), data.load(points))
    tabs = write(tmp_path, "tabs.csv", "N\tmu\tnu\n100\t0,5\t0,4\n200\t0,4\t3,5e-1\n300\t1\t0,4\n")
    assert_same_points(data.load(tabs), data.load(points))


def test_a_flood_of_problems_is_summarised_and_every_one_kept(tmp_path):
    rows = "\n".join(f"{100 + k},x{k},0.4" for k in range(500))
    path = write(tmp_path, "flood.csv", f"N,mu,nu\n{rows}\n")
    with pytest.raises(data.DataError) as error:
        data.load(path)
    assert len(error.value.problems) == 500
    lines = str(error.value).splitlines()
    assert lines[:10] == error.value.problems[:10] and lines[10] == "... and 490 more problems"
    assert error.value.problems[-1] == "flood.csv, line 501 (data row 500), column 'mu': 'x499' is not a number"


def test_headers_that_differ_only_by_case_spaces_or_underscores_get_did_you_mean(tmp_path):
    path = write(tmp_path, "cases.csv", "n, Mu ,NU,mu err\n100,0.5,0.4,0.1\n200,0.4,0.4,0.1\n")
    problem = problems_of(data.load, path)[0]
    assert problem.startswith("cases.csv: unknown column(s) 'n' (did you mean 'N'?), 'Mu' (did you mean 'mu'?), "
                              "'NU' (did you mean 'nu'?), 'mu err' (did you mean 'mu_err'?); the known columns are")
    assert "columns={'N': 'Bagnold number'}" in problem and "--column N='Bagnold number'" in problem


def test_a_column_mapping_that_names_nothing_is_a_located_error(tmp_path):
    pandas = pytest.importorskip("pandas")
    path = write(tmp_path, "own.csv", "# a comment\nBagnold number,mu,nu\n100,0.5,0.4\n200,0.4,0.4\n")
    assert problems_of(data.load, path, columns={"Mu": "mu"}) == [
        "own.csv: the column mapping Mu='mu' names no known column (did you mean 'mu'?); the known columns are N, mu, "
        "nu, mu_err, shear_rate, viscosity, rho_p, d, shear_stress, pressure, shear_stress_err, pressure_err, series, "
        "fluid, source"
    ]
    assert problems_of(data.load, path, columns={"N": "Bagnold"}) == [
        "own.csv, line 2: the column mapping N='Bagnold' names a header the data do not have; the header has "
        "'Bagnold number', 'mu', 'nu'"
    ]
    frame = pandas.DataFrame({"Bagnold number": [100.0, 200.0], "mu": [0.5, 0.4], "nu": 0.4})
    assert_same_points(data.BagnoldData.from_dataframe(frame, columns={"N": "Bagnold number"}, provenance="a comment"),
                       data.load(path, columns={"N": "Bagnold number"}))


def test_a_nameless_column_with_values_is_named(tmp_path):
    path = write(tmp_path, "nameless.csv", "N,mu,nu,\n100,0.5,0.4,\n200,0.4,0.4,note\n")
    assert problems_of(data.load, path) == [
        "nameless.csv, line 3: column 4 has no name in the header but holds 'note'; name it in the header, or "
        "delete the column"
    ]


def test_underscores_other_encodings_and_a_tiny_mu_err_are_located(tmp_path):
    path = write(tmp_path, "grouped.csv", "N,mu,nu\n1_000,0.5,0.4\n2000,0.4,0.4\n")
    assert problems_of(data.load, path) == [
        "grouped.csv, line 2 (data row 1), column 'N': '1_000' is not a number (digits grouped by '_': write 1000)"
    ]
    table = "# from a Windows tool\nN,mu,nu,source\n100,0.5,0.4,Müller\n200,0.4,0.4,x\n"
    utf8 = data.load(write(tmp_path, "utf8.csv", table))
    assert problems_of(data.load, write(tmp_path, "utf16.csv", table, "utf-16-le")) == [
        "utf16.csv, line 1: a NUL character, which no text holds (UTF-16 without a byte-order mark? name it: "
        "--encoding utf-16-le, or encoding=)"
    ]
    named = data.load(tmp_path / "utf16.csv", encoding="utf-16-le")
    found = data.load(write(tmp_path, "bom.csv", table, "utf-16"))
    taken = data.load(write(tmp_path, "latin.csv", table, "cp1252"))
    for dataset in (named, found, taken):
        assert_same_points(dataset, dataclasses.replace(utf8, notes=dataset.notes))
    assert named.notes == ("read as utf-16-le text (named; --encoding or encoding= names another)",)
    assert found.notes == ("read as utf-16 text (found; --encoding or encoding= names another)",)
    assert taken.notes == ("read as cp1252 text (taken, the file not being UTF-8; --encoding or encoding= names "
                           "another)",) and utf8.notes == ()
    assert problems_of(data.load, tmp_path / "latin.csv", encoding="utf-8") == [
        "latin.csv, line 3: not utf-8 text (invalid start byte at byte 50); name its encoding (--encoding, "
        "or encoding= in Python)"
    ]
    assert problems_of(data.load, tmp_path / "latin.csv", encoding="klingon") == [
        "latin.csv: encoding 'klingon' is not one Python knows (e.g. utf-8, cp1252, utf-16)"]
    # Below 1e-60 the fit squares a gradient of order mu_err^-4: a stall at 1e-80, where 1e-75 still fits.
    tiny = write(tmp_path, "tiny.csv", "N,mu,nu,mu_err\n100,0.5,0.4,0.01\n200,0.4,0.4,1e-320\n300,0.3,0.4,1e-80\n")
    assert problems_of(data.load, tiny) == [
        f"tiny.csv, line {line} (data row {line - 1}), column 'mu_err': {value} is outside the valid range [1e-60, "
        "inf) (the fit squares chi^2's gradient, of order mu_err^-4, which overflows below it)"
        for line, value in ((3, "1e-320"), (4, "1e-80"))]


def test_two_points_with_unit_weights_give_the_exact_solution_and_no_warning():
    """The data README's own example: dof = 0, and the exact solution scipy's least_squares reaches."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        result = fit.fit(data.BagnoldData.from_arrays(N=[120, 900], mu=[0.5, 0.3], nu=0.6, fluid="water"))
    exact, _, _ = scipy_fit.fit(np.array([120.0, 900.0]), np.array([0.5, 0.3]), np.array([0.6, 0.6]),
                                sigma=np.ones(2), start=(0.9, 1.0))
    np.testing.assert_allclose([result["eps"], result["a"]], exact, rtol=1e-8)
    assert result["eps"] == pytest.approx(0.91894501, abs=1e-8) and result["a"] == pytest.approx(1.7798416, abs=1e-7)
    assert result.chi2 < 1e-15 and result.dof == 0 and result.trusted
    assert result.std is None and result.intervals is None
    assert any("standard errors are undetermined" in problem for problem in result.problems)


@pytest.fixture
def commands(monkeypatch):
    """The commands of fits/, run in this process: main(argv) -> (exit status, stdout, stderr)."""
    import pathlib

    monkeypatch.syspath_prepend(str(pathlib.Path(__file__).resolve().parents[1] / "fits"))
    import _cli
    import compare_models
    import fit_bagnold
    import sample_bagnold

    def run(module, argv):
        out, err = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            status = _cli.main(lambda: module.run([*argv, "--no-plot", "--no-cache"]), module.__name__)
        return status, out.getvalue(), err.getvalue()

    return {"fit": lambda argv: run(fit_bagnold, argv), "compare": lambda argv: run(compare_models, argv),
            "sample": lambda argv: run(sample_bagnold, argv)}


def test_every_command_takes_column_and_reports_a_bad_one_in_one_line(tmp_path, commands):
    path = write(tmp_path, "own.csv", "Bagnold number,mu,nu,mu_err\n100,0.5,0.4,0.02\n300,0.35,0.4,0.02\n")
    out = str(tmp_path / "out")
    for command in ("fit", "compare", "sample"):
        status, _, err = commands[command](["--data", str(path), "--out", out, "--column", "N=Bagnold"])
        assert status == 2 and err.count("\n") == 1, err
        assert "own.csv, line 1: the column mapping N='Bagnold' names a header the data do not have" in err
        status, _, err = commands[command](["--data", str(path), "--out", out, "--column", "Bagnold number"])
        assert status == 2 and "--column takes NAME=VALUE, e.g. --column N='Bagnold number'" in err, err
    status, _, err = commands["fit"](["--data", str(path), "--out", out, "--column", "N=x", "--column", "N=y"])
    assert status == 2 and "--column N given twice" in err
    assert not (tmp_path / "out").exists()


def test_the_command_prints_the_summary_of_a_flood(tmp_path, commands):
    rows = "\n".join(f"{100 + k},0.5,{k}" for k in range(1, 41))
    status, _, err = commands["fit"](["--data", str(write(tmp_path, "flood.csv", f"N,mu,nu\n{rows}\n")),
                                      "--out", str(tmp_path / "out")])
    lines = err.splitlines()
    assert status == 2 and len(lines) == 11 and lines[-1] == "... and 30 more problems", err
    assert lines[0].startswith("fit_bagnold: error: flood.csv, line 2 (data row 1), column 'nu': 1 is outside")


def test_two_points_from_the_command_exit_0_with_undetermined_errors_and_no_warning(tmp_path, commands):
    path = write(tmp_path, "two.csv", "N,mu,nu\n120,0.5,0.6\n900,0.3,0.6\n")
    status, report, err = commands["fit"](["--data", str(path), "--out", str(tmp_path / "out")])
    assert status == 0 and err == "", err
    assert "eps          = 0.91894501  (no standard error)" in report
    assert "standard errors are undetermined" in report


def test_a_title_row_read_as_the_header_is_named_beside_the_missing_columns(tmp_path):
    """A lab's title line above the header is taken for the header: the missing columns' error names that line."""
    path = tmp_path / "title.csv"
    path.write_text("Messreihe 12 - Glaskugeln\nN,mu,nu\n120,0.6,0.5\n900,0.3,0.5\n")
    problems = problems_of(data.load, path)
    assert problems[0].startswith("title.csv: missing required column 'mu'") and problems[-1] == (
        "(read as the header: title.csv, line 1, 'Messreihe 12 - Glaskugeln'; a title row above the header? start it "
        "with '#')")
    path.write_text("# Messreihe 12 - Glaskugeln\nN,mu,nu\n120,0.6,0.5\n900,0.3,0.5\n")
    assert data.load(path).comments == ("Messreihe 12 - Glaskugeln",)
    # A header that names columns is the header, whatever it lacks: no title row to suspect.
    path.write_text("N,nu,mu_err\n120,0.5,0.01\n900,0.5,0.01\n")
    assert problems_of(data.load, path) == [
        "title.csv: missing required column 'mu' (or else the stresses shear_stress and pressure, from which mu = s/p)"]
    # numpy.savetxt(..., header="N,mu,nu", delimiter=",") writes the header as a comment: the first row is read as one.
    path.write_text("# N,mu,nu [-]\n1.2e+02,6.0e-01,5.0e-01\n9.0e+02,3.0e-01,5.0e-01\n")
    assert problems_of(data.load, path)[-1] == (
        "(read as the header: title.csv, line 2, '1.2e+02,6.0e-01,5.0e-01'; the comment above it, line 1, "
        "'N,mu,nu [-]', names columns: is that the header? drop its '#'; numpy.savetxt writes one unless given "
        "comments='')")
