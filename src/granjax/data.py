"""Data sets of stress ratio against Bagnold number: the CSV schema, loading, validation.

A data set comes from a CSV file (`load`), from arrays (`BagnoldData.from_arrays`) or from a
data frame (`BagnoldData.from_dataframe`); all three go through one validation.

A data file is a CSV with ``#`` comment lines carrying its provenance. Comment lines of the
form ``# key: value`` are also read as metadata; ``# synthetic: true`` marks a data set made
by a model rather than measured (as does the word "synthetic" in the file name). A ``#``
after the data on a line also starts a comment, except inside a quoted cell, so a label may
hold one if quoted: ``"Hunt 2002, Fig. #3"``. A quoted cell ends on its own line.

Columns are separated by commas, semicolons or tabs, whichever the header line uses. Numbers
take a decimal point: a decimal comma (``0,5``, common in semicolon files) is reported as an
error, never read as another number.

Columns (header names exactly as below; any order):

========== ======== ===========================================================
column     required meaning
========== ======== ===========================================================
mu         yes      particle stress ratio s/p, > 0
nu         yes      solid volume concentration, in (0, nu_max)
N          either   Bagnold number, Eq. (8), > 0 ...
shear_rate    or    ... all four flow variables, from which N follows by Eq. (8):
viscosity           shear rate (1/s), fluid viscosity (Pa s),
rho_p               particle density (kg/m^3) and diameter (m), each > 0
d
mu_err     no       one standard deviation of mu, > 0 (absolute weights)
series     no       label grouping points measured together
fluid      no       label of the interstitial fluid (e.g. water, mixture)
source     no       where the point comes from (paper, figure, digitiser)
========== ======== ===========================================================

Validation is eager and complete: every problem is reported on a line of its own that
names the file, the line, the data row and the column (for arrays and data frames: the
name given, the row and the column).

The file is read with Python's csv module, which spares every run the import of pandas
(0.3 s on the machine of benchmarks/results).
"""

from __future__ import annotations

import csv
import dataclasses
import math
import numbers
import os
import re

import numpy as np

from ._bagnold import flow_bagnold_number_on_host
from ._domain import DOMAINS, NU_MAX, Interval, _format_value

__all__ = [
    "COLUMN_RANGES",
    "DELIMITERS",
    "FLOW_COLUMNS",
    "LABEL_COLUMNS",
    "MIN_POINTS",
    "NUMERIC_COLUMNS",
    "BagnoldData",
    "DataError",
    "load",
]

FLOW_COLUMNS = ("shear_rate", "viscosity", "rho_p", "d")
LABEL_COLUMNS = ("series", "fluid", "source")
NUMERIC_COLUMNS = ("N", "mu", "nu", "mu_err", *FLOW_COLUMNS)
MIN_POINTS = 2
"""A fit of (eps, a) needs at least as many points as parameters."""
DELIMITERS = (",", ";", "\t")
"""The column separators a file may use, found from its header line."""

_POSITIVE = Interval(0.0, math.inf, False, False)
COLUMN_RANGES = {
    "N": _POSITIVE,
    "mu": _POSITIVE,
    "nu": DOMAINS["nu"],
    "mu_err": _POSITIVE,
    "shear_rate": _POSITIVE,
    "viscosity": DOMAINS["viscosity"],
    "rho_p": DOMAINS["rho_p"],
    "d": DOMAINS["d"],
}


class DataError(ValueError):
    """A data set that cannot be used; ``problems`` holds one line per problem."""

    def __init__(self, problems: list[str]):
        self.problems = list(problems)
        super().__init__("\n".join(self.problems))


@dataclasses.dataclass(frozen=True)
class BagnoldData:
    """Validated arrays of one data set, float64, one entry per point.

    ``mu_err`` is None when the data give no uncertainties (unit weights; the covariance
    of a fit is then scaled by the reduced chi^2). ``line`` is each point's line in the file,
    or its row counted from 1 for a set made by `from_arrays` or `from_dataframe`; ``path``
    is then the name given to those.
    """

    N: np.ndarray
    mu: np.ndarray
    nu: np.ndarray
    mu_err: np.ndarray | None
    series: np.ndarray
    fluid: np.ndarray
    source: np.ndarray
    line: np.ndarray
    path: str
    comments: tuple[str, ...]
    metadata: dict
    synthetic: bool
    nu_max: float = NU_MAX

    def __len__(self) -> int:
        return len(self.mu)

    @classmethod
    def from_arrays(
        cls,
        *,
        mu,
        nu,
        N=None,
        shear_rate=None,
        viscosity=None,
        rho_p=None,
        d=None,
        mu_err=None,
        series=None,
        fluid=None,
        source=None,
        nu_max: float = NU_MAX,
        synthetic: bool = False,
        provenance=(),
        name: str = "arrays",
    ) -> BagnoldData:
        """Validate arrays of one data set as `load` validates the columns of a file.

        The columns are those of the CSV schema (module docstring), given as keywords: ``mu``,
        ``nu``, and either ``N`` or all four of ``shear_rate``, ``viscosity``, ``rho_p``, ``d``.

        **Arguments:**
        - ``mu``, ``nu``, ``N``, ``shear_rate``, ``viscosity``, ``rho_p``, ``d``, ``mu_err``:
          real numbers, each a sequence or a scalar; together they broadcast to one length
          (a scalar, or a sequence of length 1, stands for every point). Strings, complex
          numbers, booleans and NaN or inf are problems.
        - ``series``, ``fluid``, ``source``: labels, each a sequence of strings or one string
          for every point; absent, every label is "". None or NaN is an empty label, as an
          empty cell in a file; any other non-string is a problem.
        - ``nu_max``: maximum packing concentration for the range of ``nu`` and for Eq. (8).
        - ``synthetic``: True for a set made by a model. It is so marked also when ``name``
          contains "synthetic" or ``provenance`` says ``synthetic: true``, as for a file.
        - ``provenance``: lines of provenance, kept as ``comments`` (a single string is split
          into its lines); ``key: value`` lines are read as metadata as in a file.
        - ``name``: names the set in messages and becomes its ``path``.

        **Returns:** a `BagnoldData` whose ``line`` counts the rows from 1.

        **Raises:** `DataError` listing every problem, one line each, located as
        ``"<name>, row k, column 'mu'"`` with k counting from 1.
        """
        arguments = {
            "N": N, "mu": mu, "nu": nu, "mu_err": mu_err, "shear_rate": shear_rate, "viscosity": viscosity,
            "rho_p": rho_p, "d": d, "series": series, "fluid": fluid, "source": source,
        }
        given = {column: value for column, value in arguments.items() if value is not None}
        comments, problems = _provenance(name, provenance)
        problems += _column_problems(name, list(given))
        cells, shape_problems = _broadcast(name, given)
        problems += shape_problems
        if problems:
            raise DataError(problems)
        rows = len(next(iter(cells.values())))
        return _dataset(
            name, name, cells, [f"{name}, row {row + 1}" for row in range(rows)], np.arange(1, rows + 1),
            nu_max=nu_max, text=False, comments=comments, synthetic=synthetic,
        )

    @classmethod
    def from_dataframe(
        cls, frame, nu_max: float = NU_MAX, name: str = "DataFrame", synthetic: bool = False, provenance=()
    ) -> BagnoldData:
        """Validate a data frame whose columns are those of the CSV schema, as `load` validates a file.

        pandas is not imported: any object with ``frame.columns`` and ``frame[column].to_numpy()``
        will do. Column names are stripped of surrounding spaces, as in a file's header; an
        unknown column is an error.

        A problem in a cell is located by the row counted from 1 and by the frame's own index
        label, ``"<name>, row 2 (index 'b'), column 'mu'"``, so that ``frame.loc['b']`` finds it;
        a frame without an ``index`` gets the row alone.

        **Arguments:**
        - ``frame``: the data frame, one row per point.
        - ``nu_max``: maximum packing concentration for the range of ``nu`` and for Eq. (8).
        - ``name``: names the set in messages and becomes its ``path``.
        - ``synthetic``, ``provenance``: as in `from_arrays`.

        **Returns:** a `BagnoldData` whose ``line`` counts the rows from 1.

        **Raises:** `DataError` listing every problem, one line each.
        """
        names = [column.strip() if isinstance(column, str) else column for column in frame.columns]
        comments, problems = _provenance(name, provenance)
        problems += _column_problems(name, names)
        if problems:
            raise DataError(problems)
        cells = {column: frame[original].to_numpy().tolist()
                 for column, original in zip(names, frame.columns)}
        rows = len(cells[names[0]])
        index = getattr(frame, "index", None)
        where = (
            [f"{name}, row {row + 1}" for row in range(rows)] if index is None
            else [f"{name}, row {row + 1} (index {label!r})" for row, label in enumerate(index.tolist())]
        )
        return _dataset(
            name, name, cells, where, np.arange(1, rows + 1),
            nu_max=nu_max, text=False, comments=comments, synthetic=synthetic,
        )


def load(path, nu_max: float = NU_MAX) -> BagnoldData:
    """Read and validate a CSV of stress ratio against Bagnold number (schema in the module docstring).

    **Arguments:**
    - ``path``: the CSV file, its columns separated by commas, semicolons or tabs.
    - ``nu_max``: maximum packing concentration for the range of ``nu`` and for Eq. (8).

    **Returns:** a `BagnoldData`.

    **Raises:** `DataError` (a ValueError) listing every problem, one line each, with file,
    line, data row and column, or naming the path when it is a directory or cannot be read;
    FileNotFoundError if there is no such file.
    """
    path = os.fspath(path)
    name = os.path.basename(path)
    lines = _read_lines(path, name)
    comments = tuple(line.lstrip()[1:].strip() for line in lines if line.lstrip().startswith("#"))
    table = [(number, line) for number, line in enumerate(lines, 1)
             if line.strip() and not line.lstrip().startswith("#")]
    if not table:
        raise DataError([f"{name}: the file has no header and no data rows (an empty file?)"])
    delimiter = _delimiter(name, *table[0])

    problems, contents = [], []
    for number, line in table:
        content, _, unclosed = _scan(line, delimiter)
        contents.append(content)
        if unclosed:
            problems.append(f"{name}, line {number}: a quote is not closed on its line "
                            "(cells cannot span lines)")
    if problems:
        raise DataError(problems)
    # Every line closes its quotes, so one reader gives one row per line.
    rows = list(csv.reader(contents, delimiter=delimiter, skipinitialspace=True))
    columns = [cell.strip() for cell in rows[0]]
    line_of_row = [number for number, _ in table[1:]]
    body = rows[1:]

    problems = _column_problems(name, columns)
    if problems:
        raise DataError(problems)
    if not body:
        raise DataError([f"{name}: the header is there but no data rows follow (an empty table)"])
    problems += [
        f"{name}, line {line} (data row {row + 1}): {len(cells)} cells, but the header names {len(columns)} columns"
        for row, (line, cells) in enumerate(zip(line_of_row, body)) if len(cells) != len(columns)
    ]
    if problems:
        raise DataError(problems)
    cells = {column: [row[k] for row in body] for k, column in enumerate(columns)}
    where = [f"{name}, line {line} (data row {row + 1})" for row, line in enumerate(line_of_row)]
    return _dataset(
        name, path, cells, where, np.array(line_of_row),
        nu_max=nu_max, text=True, comments=comments, synthetic=False,
    )


def _dataset(name, path, cells, where, line, *, nu_max, text, comments, synthetic) -> BagnoldData:
    """The one validation of every source: numbers, ranges, labels, the number of points.

    ``cells`` maps each column present to its cells, one per row, already of one length;
    ``where`` locates each row in messages. ``text`` says the cells are a file's text, to be
    read as numbers; otherwise a string in a numeric column is a problem.
    """
    # Out of range, nu_max would make every N of Eq. (8) NaN rather than fail.
    valid = DOMAINS["nu_max"]
    if not isinstance(nu_max, numbers.Real):
        raise DataError([f"nu_max = {nu_max!r} is not a number; its valid range is {valid.describe()}"])
    if not valid.contains(float(nu_max)):
        raise DataError([f"nu_max = {_format_value(nu_max)} is outside its valid range {valid.describe()}"])
    rows = len(where)
    problems = []
    values = {}
    for column in NUMERIC_COLUMNS:
        if column in cells:
            values[column], column_problems = _numeric_column(cells[column], column, where, nu_max, text)
            problems += column_problems
    labels = {}
    for column in LABEL_COLUMNS:
        labels[column], column_problems = _label_column(cells.get(column, [""] * rows), column, where)
        problems += column_problems
    if rows < MIN_POINTS:
        rows_text = f"{rows} data row{'' if rows == 1 else 's'}"
        problems.append(f"{name}: {rows_text}, fewer than the {MIN_POINTS} parameters (eps, a) to fit")
    if problems:
        raise DataError(problems)

    if "N" in values:
        N = values["N"]
    else:
        flow = {column: values[column] for column in FLOW_COLUMNS}
        N = flow_bagnold_number_on_host(nu=values["nu"], nu_max=nu_max, **flow)
    metadata = _metadata(comments)
    synthetic = (
        bool(synthetic) or "synthetic" in name.lower()
        or metadata.get("synthetic", "").lower() in ("true", "yes", "1")
    )
    return BagnoldData(
        N=N,
        mu=values["mu"],
        nu=values["nu"],
        mu_err=values.get("mu_err"),
        line=line,
        path=path,
        comments=comments,
        metadata=metadata,
        synthetic=synthetic,
        nu_max=nu_max,
        **labels,
    )


def _read_lines(path, name):
    try:
        with open(path, encoding="utf-8-sig", newline="") as handle:
            return handle.read().splitlines()
    except FileNotFoundError:
        raise  # callers tell a missing file apart (the command line says "no such file")
    except UnicodeDecodeError as error:
        raise DataError([f"{name}: not a UTF-8 text file ({error.reason} at byte {error.start})"]) from None
    except OSError as error:
        # Asked after the fact because Windows reports a directory as PermissionError.
        if os.path.isdir(path):
            raise DataError([f"{path} is a directory, not a CSV file"]) from None
        raise DataError([f"{path} cannot be read ({error.strerror or error})"]) from None


_START, _UNQUOTED, _QUOTED, _AFTER_QUOTE = range(4)


def _scan(line, delimiters):
    """The line without its comment, the delimiters met outside quotes, and whether a quote is left open.

    Follows the csv module's reading (with ``skipinitialspace``): a quote opens a quoted cell
    only at the start of a cell, and ``""`` inside one is a quote; elsewhere a quote is an
    ordinary character. ``#`` outside a quoted cell starts the comment.
    """
    state, seen = _START, []
    for position, char in enumerate(line):
        if state == _QUOTED:
            if char == '"':
                state = _AFTER_QUOTE
        elif char in delimiters:
            seen.append(char)
            state = _START
        elif char == "#":
            return line[:position], seen, False
        elif char == '"' and state in (_START, _AFTER_QUOTE):
            state = _QUOTED
        elif not (char == " " and state == _START):
            state = _UNQUOTED
    return line, seen, state == _QUOTED


def _describe_delimiter(char):
    return {"\t": "tabs", " ": "spaces"}.get(char, repr(char))


def _delimiter(name, number, header):
    """The delimiter of the header line, or a DataError naming what separates its names instead."""
    content, seen, _ = _scan(header, DELIMITERS)
    found = list(dict.fromkeys(seen))
    if len(found) > 1 and "\t" in found:
        # Tabs beside commas or semicolons align the columns; cells are stripped of them.
        found.remove("\t")
    if len(found) == 1:
        return found[0]
    where = f"{name}, line {number}: the header is separated by"
    accepted = "commas, semicolons or tabs"
    if found:
        both = " and ".join(map(_describe_delimiter, found))
        raise DataError([f"{where} both {both}; separate the columns by one of {accepted}"])
    # One name, or names joined by a separator this loader does not read ("N|mu|nu", "N mu nu"):
    # a separator is taken to be one that splits off at least two column names.
    known = set(NUMERIC_COLUMNS) | set(LABEL_COLUMNS)
    content = content.strip()
    for char in dict.fromkeys(re.findall(r"[^\w\"]", content)):
        if sum(part.strip(' "') in known for part in content.split(char)) >= 2:
            raise DataError([f"{where} {_describe_delimiter(char)}; separate the columns by {accepted}"])
    return ","


def _column_problems(name, columns):
    problems = []
    known = set(NUMERIC_COLUMNS) | set(LABEL_COLUMNS)
    unknown = [column for column in columns if column not in known]
    if unknown:
        problems.append(
            f"{name}: unknown column(s) {', '.join(map(repr, unknown))}; the known columns are "
            f"{', '.join(NUMERIC_COLUMNS + LABEL_COLUMNS)}"
        )
    duplicated = sorted({column for column in columns if columns.count(column) > 1}, key=str)
    if duplicated:
        problems.append(f"{name}: column(s) {', '.join(map(repr, duplicated))} appear more than once")
    for column in ("mu", "nu"):
        if column not in columns:
            problems.append(f"{name}: missing required column '{column}'")
    flow_present = [column for column in FLOW_COLUMNS if column in columns]
    if "N" in columns and flow_present:
        problems.append(
            f"{name}: give either column 'N' or the flow columns {', '.join(FLOW_COLUMNS)}, not both "
            f"(found N and {', '.join(flow_present)})"
        )
    elif "N" not in columns and len(flow_present) < len(FLOW_COLUMNS):
        missing = [column for column in FLOW_COLUMNS if column not in columns]
        problems.append(
            f"{name}: missing column 'N', or else the flow column(s) {', '.join(missing)} "
            f"(N follows from {', '.join(FLOW_COLUMNS)} by Eq. 8)"
        )
    return problems


def _broadcast(name, given):
    """The arguments of `BagnoldData.from_arrays` as lists of one length, or the problems of their shapes."""
    # dtype=object keeps each value as given: a plain np.asarray would turn [0.5, "x"] into two strings.
    arrays = {column: np.asarray(value, dtype=object) for column, value in given.items()}
    problems = [
        f"{name}: argument '{column}' has shape {array.shape}; give a scalar or a 1-D sequence"
        for column, array in arrays.items() if array.ndim > 1
    ]
    if problems:
        return {}, problems
    try:
        broadcast = np.broadcast_arrays(*arrays.values())
    except ValueError:
        lengths = ", ".join(f"{column} {len(array)}" for column, array in arrays.items() if array.ndim == 1)
        return {}, [(
            f"{name}: the arguments do not broadcast to one length ({lengths}); "
            "give each as a scalar or as a sequence of the common length"
        )]
    return {column: np.atleast_1d(array).tolist() for column, array in zip(arrays, broadcast)}, []


def _provenance(name, provenance):
    lines = provenance.splitlines() if isinstance(provenance, str) else list(provenance)
    problems = [
        f"{name}: provenance line {k + 1} is {line!r}, not a string"
        for k, line in enumerate(lines) if not isinstance(line, str)
    ]
    return tuple(lines), problems


def _numeric_column(cells, column, where, nu_max, text):
    interval = COLUMN_RANGES[column]
    bounds = {"nu_max": nu_max}
    values = np.full(len(cells), math.nan)
    problems = []
    for row, cell in enumerate(cells):
        value, shown, problem = _real(cell, text)
        if problem is None:
            values[row] = value
            if not math.isfinite(value):
                problem = f"{shown} is not a finite number"
            elif not interval.contains(value, bounds):
                problem = f"{shown} is outside the valid range {interval.describe(bounds)}"
        if problem is not None:
            problems.append(f"{where[row]}, column '{column}': {problem}")
    return values, problems


_DECIMAL_COMMA = re.compile(r"[+-]?\d*,\d+([eE][+-]?\d+)?")


def _real(cell, text):
    """A cell as (value, how to show it, None), or (None, None, the problem)."""
    if isinstance(cell, str):
        if not text:
            return None, None, f"{cell!r} is a string, not a number"
        shown = cell.strip()
        if not shown:
            return None, None, "empty cell"
        try:
            return float(shown), shown, None
        except ValueError:
            if _DECIMAL_COMMA.fullmatch(shown):
                point = shown.replace(",", ".")
                return None, None, f"{shown!r} is not a number (a decimal comma: write {point})"
            return None, None, f"{shown!r} is not a number"
    # bool is an int to Python, but True in a column of numbers is a mistake, not a 1.
    if isinstance(cell, numbers.Real) and not isinstance(cell, bool):
        value = float(cell)
        return value, _format_value(value), None
    if isinstance(cell, numbers.Complex) and not isinstance(cell, numbers.Real):
        return None, None, f"{complex(cell)!r} is a complex number, not a real one"
    return None, None, f"{cell!r} is not a number"


def _label_column(cells, column, where):
    labels, problems = [], []
    for row, cell in enumerate(cells):
        if isinstance(cell, str):
            labels.append(cell.strip())
        elif cell is None or (isinstance(cell, float) and math.isnan(cell)):
            # How pandas and arrays write the empty cell of a file.
            labels.append("")
        else:
            problems.append(f"{where[row]}, column '{column}': {cell!r} is not a string (labels are text)")
    return np.array(labels, dtype=str), problems


def _metadata(comments):
    """``key: value`` pairs from the comment lines (keys lower-cased)."""
    metadata = {}
    for comment in comments:
        key, separator, value = comment.partition(":")
        if separator and key.strip() and " " not in key.strip():
            metadata[key.strip().lower()] = value.strip()
    return metadata
