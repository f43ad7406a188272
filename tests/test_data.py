"""The data loader, arrays and data frames as data sets, and the bundled synthetic data set."""

import csv
import dataclasses
import pathlib
import subprocess
import sys

import numpy as np
import pytest

import granjax
from granjax import data
from tests.support import reference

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


def test_exponential_set_is_reproduced_by_its_generator_and_labelled_synthetic(tmp_path):
    out = tmp_path / "again.csv"
    subprocess.run([sys.executable, str(ROOT / "data" / "make_synthetic.py"), "--law", "exponential", "--out",
                    str(out)], check=True, capture_output=True)
    bundled = ROOT / "data" / "synthetic_exponential.csv"
    assert out.read_text() == bundled.read_text()
    dataset = data.load(bundled)
    assert dataset.synthetic and len(dataset) == 40
    assert any("exp(-a/St)" in line for line in dataset.comments)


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
    flow = [column[c] for c in ("nu", "rho_p", "d", "shear_rate", "viscosity")]
    # Against the high-precision Eq. (8), and against granjax's own (JAX) Eq. (8): the loader's NumPy twin.
    exact = np.array([float(reference.flow_bagnold_number(*row)) for row in zip(*flow)])
    np.testing.assert_allclose(dataset.N, exact, rtol=4e-16, atol=0)
    np.testing.assert_allclose(dataset.N, granjax.flow_bagnold_number(*flow), rtol=4e-16, atol=0)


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
    # A short row ends in empty cells, as a spreadsheet writes it; a long one has a cell with no column.
    ragged.write_text("N,mu,nu\n100,0.5,0.4\n200,0.4\n300,0.3,0.4,7 # a note\n")
    with pytest.raises(data.DataError) as error:
        data.load(ragged)
    assert error.value.problems == ["ragged.csv, line 4: 4 cells, but the header names 3 columns"]
    ragged.write_text("N,mu,nu\n100,0.5,0.4\n200,0.4\n")
    assert problems_of(data.load, ragged) == ["ragged.csv, line 3 (data row 2), column 'nu': empty cell"]
    binary = tmp_path / "binary.csv"
    binary.write_bytes(b"N,mu,nu\n\xff\xfe\x00\n")
    with pytest.raises(data.DataError, match="binary.csv, line 2: a NUL character, which no text holds"):
        data.load(binary)
    ragged.write_text("N,mu,nu\n100,0.5,0.4\n300,0.3,0.4 # a note\n")
    assert problems_of(data.load, ragged) == [
        "ragged.csv, line 3 (data row 2), column 'nu': '0.4 # a note' is not a number"]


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


def test_labels_are_each_cell_stripped_whatever_repeats(tmp_path):
    """Labels that repeat with different spaces, text that looks like a missing value, a short row: as csv reads them."""
    labels = [(" water", "NA", "x"), ("water ", "nan", " x"), ("\twater", "", "y"), ("water", " NA ", "x")]
    rows = [f"{k},0.5,0.4,{fluid},{series},{source}" for k, (fluid, series, source) in enumerate(labels, 1)]
    path = tmp_path / "labels.csv"
    path.write_text("N,mu,nu,fluid,series,source\n" + "\n".join(rows) + "\n5,0.5,0.4\n")
    dataset = data.load(path)
    cells = list(csv.reader(path.read_text().splitlines()))[1:]
    for k, column in enumerate(("fluid", "series", "source"), 3):
        expected = [row[k].strip() if k < len(row) else "" for row in cells]
        assert getattr(dataset, column).tolist() == expected
        assert getattr(dataset, column).dtype.kind == "U"


def assert_same_points(one, other):
    """Every field of two data sets equal, bit for bit and dtype for dtype, but where they came from."""
    for field in dataclasses.fields(data.BagnoldData):
        if field.name in ("path", "line"):
            continue
        mine, theirs = getattr(one, field.name), getattr(other, field.name)
        if isinstance(mine, np.ndarray):
            assert mine.dtype == theirs.dtype, field.name
            np.testing.assert_array_equal(mine, theirs, err_msg=field.name, strict=True)
        else:
            assert mine == theirs, field.name


def problems_of(make, *args, **kwargs):
    with pytest.raises(data.DataError) as error:
        make(*args, **kwargs)
    assert str(error.value) == "\n".join(error.value.problems)
    return error.value.problems


def test_public_names():
    assert sorted(data.__all__) == [
        "BagnoldData", "COLUMN_RANGES", "DELIMITERS", "DataError", "FLOW_COLUMNS", "LABEL_COLUMNS",
        "MIN_POINTS", "NUMERIC_COLUMNS", "PLAUSIBLE_RANGES", "SHOWN_PROBLEMS", "SI_UNITS", "SPREADSHEETS",
        "STRESS_COLUMNS", "as_data", "load",
    ]
    assert all(hasattr(data, name) for name in data.__all__)


def test_a_comment_is_a_line_that_starts_with_hash_and_a_hash_in_a_cell_is_data(tmp_path):
    path = tmp_path / "quoted.csv"
    path.write_text(
        "# digitised: Fig. 2\n"
        "N,mu,nu,source\n"
        '100,0.5,0.4,"Hunt 2002, Fig. #3"\n'
        '  # a whole comment line among the rows\n'
        '200,0.4,0.4,"say ""#1"" twice"\n'
        '300,0.3,0.4,Probe #2 neu eingefüllt\n'
    )
    dataset = data.load(path)
    assert list(dataset.source) == ["Hunt 2002, Fig. #3", 'say "#1" twice', "Probe #2 neu eingefüllt"]
    assert list(dataset.N) == [100, 200, 300] and list(dataset.line) == [3, 5, 6]
    assert dataset.comments == ("digitised: Fig. 2", "a whole comment line among the rows")
    # A comment among the rows is said, with its line: a run id that starts with '#' would lose its rows unseen.
    assert dataset.notes == ("1 line(s) below the header start with '#' and are left out as comments (line 4); "
                             'quote a label that starts with \'#\' ("#3")',)
    runs = tmp_path / "runs.csv"
    runs.write_text("series,N,mu,nu\n" + "".join(f"#{k},{100 * k},0.5,0.4\n" for k in range(1, 8)))
    problem = problems_of(data.load, runs)
    assert problem == ["runs.csv: the header is there but no data rows follow (an empty table)",
                       "7 line(s) below the header start with '#' and are left out as comments (line 2, 3, 4, 5, "
                       '6, ...); quote a label that starts with \'#\' ("#3")']
    runs.write_text("series,N,mu,nu\n" + "".join(f'"#{k}",{100 * k},0.5,0.4\n' for k in range(1, 8)))
    assert list(data.load(runs).series) == [f"#{k}" for k in range(1, 8)] and data.load(runs).notes == ()


def test_a_quote_left_open_names_its_line(tmp_path):
    path = tmp_path / "open.csv"
    path.write_text('N,mu,nu,source\n100,0.5,0.4,"Hunt 2002\n200,0.4,0.4,Fig. 3"\n')
    assert problems_of(data.load, path) == [
        "open.csv, line 2: a quote is not closed on its line (cells cannot span lines)",
    ]


@pytest.mark.parametrize("delimiter", [";", "\t"], ids=["semicolon", "tab"])
def test_semicolon_and_tab_separated_files_are_read(tmp_path, delimiter):
    rows = [["N", "mu", "nu", "series", "source"], ["120", "0.5", "0.6", "A", "Hunt, Fig. 3"],
            ["900", "0.3", "0.6", "A", f'"quoted {delimiter} delimiter"']]
    separated = tmp_path / "separated.csv"
    separated.write_text("# by hand\n" + "\n".join(delimiter.join(row) for row in rows) + "\n")
    commas = tmp_path / "commas.csv"
    commas.write_text("# by hand\n" + "\n".join(",".join(f'"{cell}"' if "," in cell else cell for cell in row)
                                               for row in rows) + "\n")
    dataset = data.load(separated)
    # A label's whitespace runs read as one space (a quoted tab among them).
    assert list(dataset.source) == ["Hunt, Fig. 3", " ".join(f"quoted {delimiter} delimiter".split())]
    assert_same_points(dataset, data.load(commas))


def test_tabs_beside_commas_are_padding(tmp_path):
    path = tmp_path / "aligned.csv"
    path.write_text("N,\tmu,\tnu,\tsource\n100,\t0.5,\t0.4,\tFig. 2\n200,\t0.4,\t0.4,\tFig. 3\n")
    dataset = data.load(path)
    assert list(dataset.mu) == [0.5, 0.4] and list(dataset.source) == ["Fig. 2", "Fig. 3"]


def test_decimal_commas_mixed_with_points_are_one_problem_and_in_comma_files_one_per_cell(tmp_path):
    path = tmp_path / "german.csv"
    path.write_text("N;mu;nu\n100;0,5;0.4\n200;0,4;3,5e-1\n")
    assert problems_of(data.load, path) == [
        "german.csv: numbers with decimal commas (line 2, column 'mu': '0,5') and with decimal points (line 2, "
        "column 'nu': '0.4') in one file; write every number with the same one",
    ]
    path.write_text('N,mu,nu\n100,"0,5",0.4\n200,0.4,0.4\n')
    assert problems_of(data.load, path) == [
        "german.csv, line 2 (data row 1), column 'mu': '0,5' is not a number (a decimal comma: write 0.5; decimal "
        "commas are read only in files separated by semicolons or tabs)",
    ]
    # Quoted '2,500' (a spreadsheet's thousands separator) is 2500 or 2.5: both readings, no guess.
    path.write_text('N,mu,nu\n"2,500",0.5,0.4\n3000,0.45,0.4\n')
    assert problems_of(data.load, path) == [
        "german.csv, line 2 (data row 1), column 'N': '2,500' is not a number (write 2500 for a thousands "
        "separator, or 2.500 for a decimal comma; decimal commas are read only in files separated by semicolons or "
        "tabs)"]
    # Beside decimal commas, points that group thousands (1.000, 1.033,656: German, DIN 1333): both readings, or the
    # number to write.
    path.write_text("N;mu;nu\n1.000;0,5;0,5\n2.000;0,3;0,5\n")
    assert problems_of(data.load, path) == [
        "german.csv: numbers with decimal commas (line 2, column 'mu': '0,5') and with decimal points (line 2, "
        "column 'N': '1.000') in one file; write every number with the same one ('1.000' is 1000 if its point "
        "groups thousands, 1.000 if it is a decimal point)"]
    path.write_text("N;mu;nu\n74,3907;0,7973;0,4\n1.033,6560;0,5;0,4\n")
    assert problems_of(data.load, path) == [
        "german.csv, line 3 (data row 2), column 'N': '1.033,6560' is not a number (points that group thousands "
        "beside a decimal comma: write 1033,6560; thousands separators are not read)"]


@pytest.mark.parametrize("header,expected", [
    ("N|mu|nu", "'|'"),
    ("N mu  nu", "spaces"),
    ("N,mu;nu", "both ',' and ';'"),
])
def test_an_unread_delimiter_is_one_line_that_names_it(tmp_path, header, expected):
    path = tmp_path / "other.csv"
    path.write_text(f"# a comment\n{header}\n100|0.5|0.4\n")
    problems = problems_of(data.load, path)
    one_of = "one of " if "both" in expected else ""
    assert problems == [
        (f"other.csv, line 2: the header is separated by {expected}; separate the columns by {one_of}commas, "
         "semicolons or tabs")
    ]


def test_a_directory_or_an_unreadable_file_is_named_on_one_line(tmp_path, monkeypatch):
    assert problems_of(data.load, tmp_path) == [f"{tmp_path} is a directory, not a data file"]
    with pytest.raises(FileNotFoundError):
        data.load(tmp_path / "absent.csv")
    locked = tmp_path / "locked.csv"
    locked.write_text("N,mu,nu\n1,0.5,0.4\n2,0.4,0.4\n")

    def refuse(*args, **kwargs):
        raise PermissionError(13, "Permission denied", args[0])

    # chmod cannot lock out root, under whom tests may run; the loader only sees its read fail.
    monkeypatch.setattr(pathlib.Path, "read_bytes", refuse)
    assert problems_of(data.load, locked) == [f"{locked} cannot be read (Permission denied)"]


def test_nu_max_outside_its_range_is_refused_not_turned_into_nan(tmp_path):
    path = tmp_path / "flow.csv"
    path.write_text("mu,nu,shear_rate,viscosity,rho_p,d\n0.5,0.4,10,1e-3,1e3,1e-3\n0.4,0.4,20,1e-3,1e3,1e-3\n")
    assert problems_of(data.load, path, nu_max=1.5) == ["nu_max = 1.5 is outside its valid range (0, 1]"]
    assert problems_of(data.BagnoldData.from_arrays, mu=[0.5, 0.4], nu=0.4, N=[1, 2], nu_max=0.0) == [
        "nu_max = 0 is outside its valid range (0, 1]"
    ]


def bundled_columns():
    """The bundled file's columns and comments, read without granjax."""
    lines = BUNDLED.read_text().splitlines()
    comments = tuple(line[1:].strip() for line in lines if line.startswith("#"))
    table = list(csv.DictReader(line for line in lines if not line.startswith("#")))
    columns = {name: [row[name] for row in table] for name in table[0]}
    return {name: cells if name in data.LABEL_COLUMNS else [float(cell) for cell in cells]
            for name, cells in columns.items()}, comments


def test_from_arrays_gives_what_load_gives_for_the_same_numbers(tmp_path):
    columns, comments = bundled_columns()
    made = data.BagnoldData.from_arrays(**columns, provenance=comments, name="bundled")
    assert_same_points(made, data.load(BUNDLED))
    assert made.path == "bundled" and list(made.line) == list(range(1, 41))
    assert made.synthetic, "'# synthetic: true' in the provenance marks the set, as in a file"

    path = tmp_path / "small.csv"
    path.write_text("# who: me\nN,mu,nu,mu_err,fluid\n120,0.5,0.6,0.01, water\n900,0.3,0.6,0.02,mixture\n")
    made = data.BagnoldData.from_arrays(N=[120, 900], mu=np.array([0.5, 0.3]), nu=0.6, mu_err=[0.01, 0.02],
                                        fluid=[" water", "mixture"], provenance="who: me")
    assert_same_points(made, data.load(path))
    assert not made.synthetic and list(made.series) == ["", ""]


def test_from_arrays_reports_every_problem_by_row_and_column():
    problems = problems_of(data.BagnoldData.from_arrays, mu=[0.5, -1, "0.3", True], nu=[0.4, 0.4, 0.9, 0.4],
                           N=[1, 2j, np.nan, 4], series=["A", "A", 3.5, "B"], name="mine")
    assert problems == [
        "mine, row 2, column 'N': 2j is a complex number, not a real one",
        "mine, row 3, column 'N': nan is not a finite number",
        "mine, row 2, column 'mu': -1 is outside the valid range (0, inf)",
        "mine, row 3, column 'mu': '0.3' is a string, not a number",
        "mine, row 4, column 'mu': True is not a number",
        "mine, row 3, column 'nu': 0.9 is outside the valid range (0, nu_max = 0.74)",
        "mine, row 3, column 'series': 3.5 is not text or an integer (labels are text)",
    ]


def test_from_arrays_shapes_columns_and_counts():
    make = data.BagnoldData.from_arrays
    assert problems_of(make, mu=[0.5, 0.4, 0.3], nu=[0.4, 0.4], N=[1, 2, 3]) == [
        ("arrays: the arguments do not broadcast to one length (N 3, mu 3, nu 2); "
         "give each as a scalar or as a sequence of the common length")
    ]
    assert problems_of(make, mu=[[0.5, 0.4]], nu=0.4, N=[1, 2]) == [
        "arrays: argument 'mu' has shape (1, 2); give a scalar or a 1-D sequence"
    ]
    assert problems_of(make, mu=[0.5, 0.4], nu=0.4, N=[1, 2], shear_rate=[1, 2]) == [
        ("arrays: give either column 'N' or the flow columns shear_rate, viscosity, rho_p, d, not both "
         "(found N and shear_rate)")
    ]
    assert problems_of(make, mu=[0.5, 0.4], nu=0.4, shear_rate=[1, 2], d=1e-3)[0].endswith(
        "flow column(s) viscosity, rho_p (N follows from shear_rate, viscosity, rho_p, d by Eq. 8)")
    too_few = ("fewer than the 2 a data set needs (as many as the paper's model has parameters, eps and a, whatever a "
               "fit fixes)")
    assert problems_of(make, mu=0.5, nu=0.4, N=10) == [f"arrays: 1 data row, {too_few}"]
    assert problems_of(make, mu=[], nu=0.4, N=10) == [f"arrays: 0 data rows, {too_few}"]
    assert problems_of(make, mu=[0.5, 0.4], nu=0.4, N=[1, 2], provenance=["ok", 7]) == [
        "arrays: provenance line 2 is 7, not a string"
    ]


def test_from_arrays_broadcasts_scalars_and_takes_N_from_the_flow_variables():
    shear_rate = np.array([10.0, 20.0], np.float32)
    dataset = data.BagnoldData.from_arrays(mu=[0.5, 0.4], nu=0.4, shear_rate=shear_rate, viscosity=1e-3,
                                           rho_p=1000, d=1e-3, fluid="water")
    exact = [float(reference.flow_bagnold_number(0.4, 1000.0, 1e-3, rate, 1e-3)) for rate in (10.0, 20.0)]
    np.testing.assert_allclose(dataset.N, exact, rtol=4e-16, atol=0)
    assert dataset.N.dtype == np.float64 and list(dataset.nu) == [0.4, 0.4]
    assert list(dataset.fluid) == ["water", "water"]
    assert dataset.mu_err is None and dataset.comments == () and dataset.metadata == {}


def test_from_dataframe_gives_what_load_gives():
    pandas = pytest.importorskip("pandas")
    columns, comments = bundled_columns()
    loaded = data.load(BUNDLED)
    made = data.BagnoldData.from_dataframe(pandas.DataFrame(columns), provenance=comments)
    assert_same_points(made, loaded)
    assert made.path == "DataFrame" and list(made.line) == list(range(1, 41))
    # As a user would make it: integer columns (rho_p) and pandas' own float parser, which need not
    # agree with Python's float() in the last bit.
    read = data.BagnoldData.from_dataframe(pandas.read_csv(BUNDLED, comment="#"), provenance=comments)
    for column in ("N", "mu", "nu", "mu_err"):
        np.testing.assert_allclose(getattr(read, column), getattr(loaded, column), rtol=4e-16, atol=0)
    assert list(read.fluid) == list(loaded.fluid) and read.synthetic


def test_from_dataframe_names_rows_by_index_label():
    pandas = pytest.importorskip("pandas")
    frame = pandas.DataFrame({"N": [100.0, 200.0, 300.0], " mu ": [0.5, -1.0, 0.3], "nu": [0.4, 0.4, 0.9],
                              "series": ["A", "A", 3.5], "source": ["Fig. 2", None, "Fig. 3"]},
                             index=["a", "b", "c"])
    assert problems_of(data.BagnoldData.from_dataframe, frame, name="frame") == [
        "frame, row 2 (index 'b'), column 'mu': -1 is outside the valid range (0, inf)",
        "frame, row 3 (index 'c'), column 'nu': 0.9 is outside the valid range (0, nu_max = 0.74)",
        "frame, row 3 (index 'c'), column 'series': 3.5 is not text or an integer (labels are text)",
    ]
    unknown = frame.assign(mu_error=0.1)
    assert problems_of(data.BagnoldData.from_dataframe, unknown)[0].startswith(
        "DataFrame: unknown column(s) 'mu_error' (did you mean 'mu_err'?); the known columns are N, mu, nu")
    # A near miss with its unit beside it is named by its name.
    units = frame.rename(columns={"N": "Shear_rate (1/s)", " mu ": "Mu [-]"})
    assert problems_of(data.BagnoldData.from_dataframe, units)[0].startswith(
        "DataFrame: unknown column(s) 'Shear_rate (1/s)' (did you mean 'shear_rate'?), 'Mu [-]' (did you mean 'mu'?)")
    good = frame.assign(**{" mu ": [0.5, 0.4, 0.3], "nu": 0.4, "series": "A"})
    dataset = data.BagnoldData.from_dataframe(good)
    assert list(dataset.mu) == [0.5, 0.4, 0.3]
    assert list(dataset.source) == ["Fig. 2", "", "Fig. 3"], "a missing label is empty, as an empty cell is"
    # Run numbers, an int64 column as pandas reads them from a file, are the labels the file's cells give.
    runs = data.BagnoldData.from_dataframe(good.assign(series=[1, 2, 2]))
    assert list(runs.series) == ["1", "2", "2"]


def test_a_header_name_split_by_its_own_delimiter_is_an_error_not_a_shifted_column(tmp_path):
    """'Temperature, C' in a comma-separated header makes one header cell two: every row one cell short, and each
    value beside the split name would land in the column after it (a fluid's labels in 'C', the fluid column empty)."""
    rows = "100,0.5,0.4,20,water\n200,0.4,0.4,20,water\n300,0.35,0.4,20,oil\n"
    split = tmp_path / "split.csv"
    split.write_text("N,mu,nu,Temperature, C,fluid\n" + rows)
    assert problems_of(data.load, split) == [
        "split.csv, line 1: the header has 6 cells, and no row more than 5: does a name hold the delimiter ',' "
        "('Temperature, C')? quote it, or take it out"]
    quoted = tmp_path / "quoted.csv"
    quoted.write_text('N,mu,nu,"Temperature, C",fluid\n' + rows)
    assert list(data.load(quoted).fluid) == ["water", "water", "oil"]


def test_the_error_of_a_column_without_one_is_the_labs_own_not_a_near_miss_of_mu_err(tmp_path):
    path = tmp_path / "errors.csv"
    path.write_text(" N,mu,nu,nu_err,N_err\n100,0.5,0.4,0.01,3\n200,0.4,0.4,0.01,5\n")
    dataset = data.load(path, columns={"N": " N "})
    assert "columns left out (not in the schema): 'nu_err', 'N_err'" in dataset.notes and dataset.mu_err is None


class _Column:
    def __init__(self, values):
        self.values = values

    def to_numpy(self):
        return np.asarray(self.values)


class _Table:
    """A data frame in the two attributes from_dataframe uses, without an index."""

    def __init__(self, **columns):
        self.columns = list(columns)
        self._columns = columns

    def __getitem__(self, name):
        return _Column(self._columns[name])


def test_from_dataframe_duck_types_and_granjax_data_imports_without_pandas():
    table = _Table(N=[1.0, 2.0], mu=[0.5, 0.0], nu=[0.4, 0.4])
    problems = problems_of(data.BagnoldData.from_dataframe, table)
    assert problems == ["DataFrame, row 2, column 'mu': 0 is outside the valid range (0, inf)"]
    code = "import sys, granjax.data; assert not {'pandas', 'pint'} & set(sys.modules), 'pandas or pint was imported'"
    completed = subprocess.run([sys.executable, "-c", code], check=False, capture_output=True, text=True)
    assert completed.returncode == 0, completed.stderr


def test_N_from_flow_columns_is_float64_and_compiles_nothing_even_without_jax_float64(tmp_path):
    """Reading a file computes Eq. (8) on the host: float64 whatever JAX's precision, and no program compiled."""
    program = (
        "import jax, numpy as np\n"
        "from granjax import data\n"
        "compiled = []\n"
        "jax.monitoring.register_event_duration_secs_listener(\n"
        "    lambda event, seconds, **_: compiled.append(event) if 'backend_compile' in event else None)\n"
        f"dataset = data.load({str(BUNDLED)!r})\n"
        "assert not jax.config.jax_enable_x64\n"
        "assert dataset.N.dtype == np.float64, dataset.N.dtype\n"
        "assert not compiled, compiled\n"
        "print(dataset.N.tobytes().hex())\n"
    )
    completed = subprocess.run([sys.executable, "-c", program], capture_output=True, text=True)
    assert completed.returncode == 0, completed.stderr
    assert np.frombuffer(bytes.fromhex(completed.stdout.strip())).tolist() == data.load(BUNDLED).N.tolist()


def test_the_data_layer_stays_under_1050_lines():
    """pandas and pint do the parsing and the units (issue 27): the package reads a lab's file, with the traps of its
    locale and instrument (decimal commas, thousands, units written out, percent cells, mass fractions, hidden rows),
    in few lines."""
    lines = sum(len(path.read_text().splitlines()) for path in (ROOT / "granjax" / "data").glob("*.py"))
    assert lines < 1050, lines
