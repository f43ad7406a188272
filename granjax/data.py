"""Data sets of stress ratio against Bagnold number: the CSV schema, loading, validation.

A data set comes from a CSV file (`load`), from arrays (`BagnoldData.from_arrays`) or from a
data frame (`BagnoldData.from_dataframe`); all three go through one validation, and `as_data`
takes any of them (what `granjax.fit.fit` and `granjax.posterior.sample` are given).

A data file is a CSV with ``#`` comment lines carrying its provenance. Comment lines of the
form ``# key: value`` are also read as metadata; ``# synthetic: true`` marks a data set made
by a model rather than measured (as does the word "synthetic" in the file name). A ``#``
after the data on a line also starts a comment, except inside a quoted cell, so a label may
hold one if quoted: ``"Hunt 2002, Fig. #3"``. A quoted cell ends on its own line.

Columns are separated by commas, semicolons or tabs, whichever the header line uses. Numbers
take a decimal point; a file separated by semicolons or tabs may use decimal commas instead
(``0,5``), if all its numbers do. What spreadsheets add is read past: columns with an empty
header cell and no values, rows of bare separators, cells missing at the end of a row (empty).

Columns (header names exactly as below, any order; ``columns=`` maps headers of one's own):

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
mu_err     no       one standard deviation of mu, >= 1e-150 (absolute weights)
series     no       label grouping points measured together
fluid      no       label of the interstitial fluid (e.g. water, mixture)
source     no       where the point comes from (paper, figure, digitiser)
========== ======== ===========================================================

Validation is eager and complete: every problem is kept, one line each, naming the file,
the line, the data row and the column (for arrays and data frames: the name given, the row
and the column); the message of the `DataError` shows the first `SHOWN_PROBLEMS` of them.

The file is tokenised by `pandas.read_csv` (imported by `load` only, so that `import
granjax` needs no pandas): the numeric columns read as float64 by pandas' correctly rounded
parser, the rows mapped back to the file's lines. A file it does not read cleanly is read
again as text, cell by cell, to locate every problem.
"""

from __future__ import annotations

import codecs
import dataclasses
import io
import math
import numbers
import os
import re
import warnings
from collections.abc import Mapping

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
    "SHOWN_PROBLEMS",
    "BagnoldData",
    "DataError",
    "as_data",
    "load",
]

FLOW_COLUMNS = ("shear_rate", "viscosity", "rho_p", "d")
LABEL_COLUMNS = ("series", "fluid", "source")
NUMERIC_COLUMNS = ("N", "mu", "nu", "mu_err", *FLOW_COLUMNS)
MIN_POINTS = 2
"""A fit of (eps, a) needs at least as many points as parameters."""
DELIMITERS = (",", ";", "\t")
"""The column separators a file may use, found from its header line."""
SHOWN_PROBLEMS = 10
"""A `DataError`'s message shows this many problems, then the count of the rest (all are in ``problems``)."""

_POSITIVE = Interval(0.0, math.inf, False, False)
COLUMN_RANGES = {
    "N": _POSITIVE,
    "mu": _POSITIVE,
    "nu": DOMAINS["nu"],
    # Below 1e-150, 1/mu_err^2 passes 1e300, and chi^2 of even a few points overflows.
    "mu_err": Interval(1e-150, math.inf, True, False),
    "shear_rate": _POSITIVE,
    "viscosity": DOMAINS["viscosity"],
    "rho_p": DOMAINS["rho_p"],
    "d": DOMAINS["d"],
}
_RANGE_REASONS = {"mu_err": (0.0, "chi^2 = sum ((mu_model - mu)/mu_err)^2 cannot be finite")}
"""Per column, (v, why): a value above v yet out of range gets the reason."""


class DataError(ValueError):
    """A data set that cannot be used; ``problems`` holds every problem, one line each.

    The message shows the first `SHOWN_PROBLEMS`, then one line with the count of the rest.
    """

    def __init__(self, problems: list[str]):
        self.problems = list(problems)
        shown = self.problems[:SHOWN_PROBLEMS]
        rest = len(self.problems) - len(shown)
        if rest:
            shown.append(f"... and {rest} more problem{'s' if rest > 1 else ''}")
        super().__init__("\n".join(shown))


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
            name, name, cells, lambda row: f"{name}, row {row + 1}", np.arange(1, rows + 1),
            nu_max=nu_max, text=False, comments=comments, synthetic=synthetic,
        )

    @classmethod
    def from_dataframe(
        cls, frame, nu_max: float = NU_MAX, name: str = "DataFrame", synthetic: bool = False, provenance=(),
        columns: Mapping[str, str] | None = None,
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
        - ``columns``: {schema name: the frame's own column name}, e.g. ``{"N": "Bagnold number"}``.

        **Returns:** a `BagnoldData` whose ``line`` counts the rows from 1.

        **Raises:** `DataError` listing every problem, one line each.
        """
        originals = list(frame.columns)
        stripped = [column.strip() if isinstance(column, str) else column for column in originals]
        names, problems = _renamed(name, name, stripped, columns)
        comments, provenance_problems = _provenance(name, provenance)
        problems = provenance_problems + (problems or _column_problems(name, names))
        if problems:
            raise DataError(problems)
        cells = {column: _frame_column(frame[original]) for column, original in zip(names, originals)}
        rows = len(cells[names[0]])
        index = getattr(frame, "index", None)
        if index is None:
            def locate(row):
                return f"{name}, row {row + 1}"
        else:
            labels = index.tolist()

            def locate(row):
                return f"{name}, row {row + 1} (index {labels[row]!r})"
        return _dataset(
            name, name, cells, locate, np.arange(1, rows + 1),
            nu_max=nu_max, text=False, comments=comments, synthetic=synthetic,
        )


def as_data(data, nu_max: float = NU_MAX) -> BagnoldData:
    """A validated data set from what a user holds: the one door of `granjax.fit.fit` and its kin.

    **Arguments:**
    - ``data``: a `BagnoldData` (returned as it is); a path to a CSV file, ``str`` or
      ``os.PathLike`` (`load`); a pandas DataFrame, or any object with ``columns``
      (`BagnoldData.from_dataframe`); or a mapping from column names to arrays or scalars
      (`BagnoldData.from_arrays`).
    - ``nu_max``: for the last three, as in `load`.

    **Returns:** a `BagnoldData`.

    **Raises:** `DataError` as the function it goes through; TypeError for anything else,
    naming the kinds accepted.
    """
    if isinstance(data, BagnoldData):
        return data
    if isinstance(data, (str, os.PathLike)):
        return load(data, nu_max=nu_max)
    if isinstance(data, Mapping):
        # Checked here, so that an unknown name is a located problem rather than a keyword TypeError.
        problems = _column_problems("mapping", list(data))
        if problems:
            raise DataError(problems)
        return BagnoldData.from_arrays(**data, nu_max=nu_max, name="mapping")
    if hasattr(data, "columns") and hasattr(data, "__getitem__"):
        return BagnoldData.from_dataframe(data, nu_max=nu_max)
    raise TypeError(f"data must be a granjax.data.BagnoldData, a pandas DataFrame, a path to a CSV file (str or "
                    f"os.PathLike) or a mapping of column names to arrays; not {type(data).__name__}")


def load(path, nu_max: float = NU_MAX, columns: Mapping[str, str] | None = None) -> BagnoldData:
    """Read and validate a CSV of stress ratio against Bagnold number (schema in the module docstring).

    **Arguments:**
    - ``path``: the CSV file, its columns separated by commas, semicolons or tabs.
    - ``nu_max``: maximum packing concentration for the range of ``nu`` and for Eq. (8).
    - ``columns``: {schema name: the file's own header}, e.g. ``{"N": "Bagnold number"}``,
      for headers of one's own.

    **Returns:** a `BagnoldData`.

    **Raises:** `DataError` (a ValueError) listing every problem, one line each, with file,
    line, data row and column, or naming the path when it is a directory or cannot be read;
    FileNotFoundError if there is no such file.
    """
    path = os.fspath(path)
    name = os.path.basename(path)
    raw = _read_bytes(path, name)
    lines = _Lines(raw)
    if lines.header is None:
        raise DataError([f"{name}: the file has no header and no data rows (an empty file?)"])
    header_line = lines.header + 1
    delimiter = _delimiter(name, header_line, lines.text(lines.header))
    header = _split(name, header_line, lines.text(lines.header), delimiter)
    named, problems = _renamed(name, f"{name}, line {header_line}", header, columns)
    # A mapping that went wrong is the cause of the columns' problems: told alone.
    problems = problems or _column_problems(name, [column for column in named if column != ""])
    if problems:
        raise DataError(problems)
    table, problems = _table(name, raw, lines, delimiter, named)
    try:
        dataset = _dataset(name, path, table.cells, table.locate, table.line, nu_max=nu_max, text=True,
                           comments=lines.comments(), synthetic=False)
    except DataError as error:
        problems += [problem for problem in error.problems
                     if not (table.mixed_decimals and "(a decimal comma:" in problem)]
    if problems:
        raise DataError(problems)
    return dataset


def _read_bytes(path, name):
    try:
        with open(path, "rb") as handle:
            raw = handle.read()
    except FileNotFoundError:
        raise  # callers tell a missing file apart (the command line says "no such file")
    except OSError as error:
        # Asked after the fact because Windows reports a directory as PermissionError.
        if os.path.isdir(path):
            raise DataError([f"{path} is a directory, not a CSV file"]) from None
        raise DataError([f"{path} cannot be read ({error.strerror or error})"]) from None
    utf16 = raw.startswith((codecs.BOM_UTF16_LE, codecs.BOM_UTF16_BE))
    raw = raw.removeprefix(codecs.BOM_UTF8)
    save = "; save it as UTF-8 text (spreadsheets: 'CSV UTF-8')"
    try:
        raw.decode("utf-8")
    except UnicodeDecodeError as error:
        line = raw.count(b"\n", 0, error.start) + 1
        kind = "UTF-16 text, not UTF-8" if utf16 else f"not a UTF-8 text file ({error.reason} at byte {error.start})"
        raise DataError([f"{name}, line {line}: {kind}{save}"]) from None
    # NUL is valid UTF-8 but no text file holds one: UTF-16 without its byte-order mark writes one per ASCII letter.
    nul = raw.find(b"\x00")
    if nul >= 0:
        line = raw.count(b"\n", 0, nul) + 1
        raise DataError([f"{name}, line {line}: not a UTF-8 text file (a NUL byte at byte {nul}: UTF-16 "
                         f"or another encoding?){save}"])
    return raw


class _Lines:
    """A file's lines: where each starts and ends, its comments, its header, and the lines pandas reads as rows.

    pandas skips a line that is empty or holds only spaces and tabs (tabs count as data where
    they separate the columns), and one that starts with '#'; every other line after the
    header is a row. Found from each line's first byte, so that a million lines cost no loop:
    only lines that start with a space or a tab are looked at one by one.
    """

    def __init__(self, raw):
        self.raw = raw
        b = np.frombuffer(raw, np.uint8)
        # Lines end at \n (with or without \r), or at \r alone in a file that has no \n.
        terminator = b"\r" if b"\n" not in raw and b"\r" in raw else b"\n"
        ends = np.flatnonzero(b == ord(terminator))
        self.starts = np.concatenate([[0], ends + 1])
        self.ends = np.concatenate([ends, [len(b)]])
        if self.starts[-1] == len(b):
            self.starts, self.ends = self.starts[:-1], self.ends[:-1]
        first = np.where(self.starts < self.ends, b[np.minimum(self.starts, max(len(b) - 1, 0))], ord("\n"))
        self.hashed = first == ord("#")
        self.padded = np.flatnonzero(np.isin(first, [ord(" "), ord("\t"), ord("\r"), ord("\n")]))
        content = {int(k): raw[self.starts[k]:self.ends[k]] for k in self.padded}
        self.blank = np.zeros(len(self.starts), bool)
        self.commented = self.hashed.copy()
        for k, text in content.items():
            stripped = text.strip(b" \t\r")
            self.blank[k] = not stripped
            self.commented[k] = stripped.startswith(b"#")
        self.content = content
        candidates = np.flatnonzero(~self.blank & ~self.commented)
        self.header = int(candidates[0]) if len(candidates) else None

    def text(self, k):
        return self.raw[self.starts[k]:self.ends[k]].decode("utf-8").rstrip("\r")

    def comments(self):
        return tuple(self.text(k).lstrip()[1:].strip() for k in np.flatnonzero(self.commented))

    def rows(self, delimiter):
        """The 0-based lines that pandas reads as rows, from the header on."""
        row = ~self.hashed
        if delimiter == "\t":
            # A line of tabs is a row of empty cells there, not a blank line.
            for k, text in self.content.items():
                row[k] = bool(text.strip(b" \r"))
        else:
            row &= ~self.blank
        row[:self.header] = False
        return np.flatnonzero(row)


def _split(name, number, line, delimiter):
    """The cells of one line, as pandas reads them, stripped; a DataError for a quote left open."""
    import pandas

    try:
        frame = pandas.read_csv(io.StringIO(line), sep=delimiter, header=None, dtype=object, keep_default_na=False,
                                comment="#", skipinitialspace=True, skip_blank_lines=False)
    except pandas.errors.ParserError:
        raise DataError([f"{name}, line {number}: a quote is not closed on its line (cells cannot span lines)"]) \
            from None
    return [cell.strip() for cell in frame.iloc[0].tolist()]


def _describe_delimiter(char):
    return {"\t": "tabs", " ": "spaces"}.get(char, repr(char))


def _delimiter(name, number, header):
    """The delimiter of the header line, or a DataError naming what separates its names instead."""
    found = [char for char in DELIMITERS if len(_split(name, number, header, char)) > 1]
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
    content = _split(name, number, header, ",")[0]
    for char in dict.fromkeys(re.findall(r"[^\w\"]", content)):
        if sum(part.strip(' "') in known for part in content.split(char)) >= 2:
            raise DataError([f"{where} {_describe_delimiter(char)}; separate the columns by {accepted}"])
    return ","


@dataclasses.dataclass
class _Table:
    """A file's data rows as columns of cells, each row's line, and how to name a row in a message."""

    cells: dict
    line: np.ndarray
    locate: object
    mixed_decimals: bool = False
    """Decimal commas beside decimal points: one problem says so, rather than one per cell."""


def _read(raw, delimiter, skip, dtype, empty_is_nan):
    """pandas' reading of the rows after ``skip`` lines, and the lines it skipped as having too many cells."""
    import pandas

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", pandas.errors.ParserWarning)
        frame = pandas.read_csv(
            io.BytesIO(raw), sep=delimiter, header=None, skiprows=skip, dtype=dtype, keep_default_na=False,
            na_values={column: [""] for column in empty_is_nan}, comment="#", skipinitialspace=True,
            on_bad_lines="warn", encoding="utf-8",
        )
    text = "\n".join(str(warning.message) for warning in caught)
    long = {int(line): int(saw) for line, saw in re.findall(r"Skipping line (\d+): expected \d+ fields, saw (\d+)", text)}
    return frame, long


def _table(name, raw, lines, delimiter, header):
    """The data rows of a file whose header is ``header``: read by pandas, then checked, every problem located.

    First as float64 wherever the schema wants numbers: a clean file is then read at pandas'
    speed. A file that does not read so (a cell that is not a number, a row with too many
    cells, a cell that spans lines) is read again as text, and `_text_table` locates why.
    """
    import pandas

    width = len(header)
    numeric = [k for k, column in enumerate(header) if column in NUMERIC_COLUMNS]
    rows = lines.rows(delimiter)
    if len(rows) == 1:
        raise DataError([f"{name}: the header is there but no data rows follow (an empty table)"])
    try:
        frame, long = _read(raw, delimiter, lines.header + 1, {k: (np.float64 if k in numeric else object)
                                                               for k in range(width)}, numeric)
    except (ValueError, pandas.errors.ParserError):
        frame = None
    if frame is None or long or frame.shape[1] != width or len(frame) != len(rows) - 1:
        return _text_table(name, raw, lines, delimiter, header, rows)
    cells = {}
    for k, column in enumerate(header):
        values = frame[k].to_numpy()
        cells[column] = values if k in numeric else _stripped(values)
    return _kept(name, header, cells, rows[1:] + 1), []


def _stripped(values):
    """Text cells stripped, as a NumPy string array (NumPy's string functions: no Python loop per cell)."""
    return np.char.strip(np.asarray(values, dtype=str))


def _kept(name, header, cells, line):
    """The table without its rows of bare separators and without its nameless, empty columns."""
    empty = np.ones(len(line), bool)
    for column, values in cells.items():
        empty &= np.isnan(values) if values.dtype.kind == "f" else values == ""
    keep = np.flatnonzero(~empty)
    line = line[keep]
    problems, kept = [], {}
    for k, column in enumerate(header):
        values = cells[column][keep]
        if column == "":
            if len(values) and (values != "").any():
                row = int(np.flatnonzero(values != "")[0])
                problems.append(f"{name}, line {line[row]}: column {k + 1} has no name in the header but holds "
                                f"{str(values[row])!r}; name it in the header, or delete the column")
            continue
        kept[column] = values
    if problems:
        raise DataError(problems)
    if not len(line):
        raise DataError([f"{name}: the header is there but no data rows follow (an empty table)"])

    def locate(row):
        return f"{name}, line {line[row]} (data row {row + 1})"

    return _Table(kept, line, locate)


_NUMBER = re.compile(r"[+-]?(?:(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|inf|infinity|nan)", re.ASCII | re.IGNORECASE)
_DECIMAL_COMMA = re.compile(r"[+-]?\d*,\d+(?:[eE][+-]?\d+)?", re.ASCII)
_DECIMAL_POINT = re.compile(r"[+-]?(?:\d+\.\d*|\.\d+)(?:[eE][+-]?\d+)?", re.ASCII)


def _text_table(name, raw, lines, delimiter, header, rows):
    """A file read as text, cell by cell: every problem of its structure and its numbers located."""
    frame, long = _read(raw, delimiter, lines.header, object, [])
    width = len(header)
    problems = [
        f"{name}, line {line}: {saw} cells, but the header names {width} columns" for line, saw in sorted(long.items())
    ]
    rows = rows[~np.isin(rows + 1, list(long))]
    if len(frame) != len(rows):
        # A quoted cell ran on past its line: rows and lines agree up to it.
        spans = next(position for position, row in enumerate(frame.itertuples(index=False))
                     if any(isinstance(cell, str) and ("\n" in cell or "\r" in cell) for cell in row))
        raise DataError(problems + [f"{name}, line {rows[spans] + 1}: a quote is not closed on its line (cells "
                                    "cannot span lines)"])
    if problems:
        raise DataError(problems)
    cells = {column: _stripped(frame[k].to_numpy()[1:]) for k, column in enumerate(header)}
    table = _kept(name, header, cells, rows[1:] + 1)
    numeric = [column for column in header if column in NUMERIC_COLUMNS]
    first = [table.cells[column][0] for column in numeric]
    if any(first) and not any(_NUMBER.fullmatch(cell) or _DECIMAL_COMMA.fullmatch(cell) for cell in first):
        shown = delimiter.join(first)
        problems.append(f"{name}, line {table.line[0]}: this row looks like units ({shown}), not data; comment it "
                        f"out with '#' at its start ('# {shown}'), or delete it")
        line = table.line[1:]
        table = _Table({column: values[1:] for column, values in table.cells.items()}, line,
                       lambda row: f"{name}, line {line[row]} (data row {row + 2})")
    if delimiter != ",":
        problems += _decimal_commas(name, table, numeric)
    return table, problems


def _decimal_commas(name, table, numeric):
    """Read decimal commas as points where a file's numbers all use them; the problem where some use points."""
    commas = points = None
    for column in numeric:
        joined = "".join(table.cells[column])
        if commas is None and "," in joined:
            row = next(row for row, cell in enumerate(table.cells[column]) if _DECIMAL_COMMA.fullmatch(cell)) \
                if any(_DECIMAL_COMMA.fullmatch(cell) for cell in table.cells[column]) else None
            commas = None if row is None else (column, row)
        if points is None and "." in joined:
            row = next((row for row, cell in enumerate(table.cells[column]) if _DECIMAL_POINT.fullmatch(cell)), None)
            points = None if row is None else (column, row)
    if commas is None:
        return []
    if points is not None:
        (comma_column, comma_row), (point_column, point_row) = commas, points
        table.mixed_decimals = True
        return [f"{name}: numbers with decimal commas (line {table.line[comma_row]}, column '{comma_column}': "
                f"{str(table.cells[comma_column][comma_row])!r}) and with decimal points (line {table.line[point_row]}, "
                f"column '{point_column}': {str(table.cells[point_column][point_row])!r}) in one file; write every "
                "number with the same one"]
    for column in numeric:
        table.cells[column] = np.array([cell.replace(",", ".") if _DECIMAL_COMMA.fullmatch(cell) else cell
                                        for cell in table.cells[column]], dtype=str)
    return []


def _dataset(name, path, cells, locate, line, *, nu_max, text, comments, synthetic) -> BagnoldData:
    """The one validation of every source: numbers, ranges, labels, the number of points.

    ``cells`` maps each column present to its cells, one per row, already of one length;
    ``locate(row)`` names a row in messages. ``text`` says the cells are a file's: text to be
    read as numbers, or float64 where pandas read them, NaN for an empty cell; otherwise a
    string in a numeric column is a problem.
    """
    # Out of range, nu_max would make every N of Eq. (8) NaN rather than fail.
    valid = DOMAINS["nu_max"]
    if not isinstance(nu_max, numbers.Real):
        raise DataError([f"nu_max = {nu_max!r} is not a number; its valid range is {valid.describe()}"])
    if not valid.contains(float(nu_max)):
        raise DataError([f"nu_max = {_format_value(nu_max)} is outside its valid range {valid.describe()}"])
    rows = len(line)
    problems = []
    values = {}
    for column in NUMERIC_COLUMNS:
        if column in cells:
            values[column], column_problems = _numeric_column(cells[column], column, locate, nu_max, text)
            problems += column_problems
    labels = {}
    for column in LABEL_COLUMNS:
        labels[column], column_problems = _label_column(cells.get(column), rows, column, locate)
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


def _known():
    return NUMERIC_COLUMNS + LABEL_COLUMNS


def _normalised(column):
    return re.sub(r"[\s_]", "", column).lower() if isinstance(column, str) else column


def _did_you_mean(column):
    match = [known for known in _known() if _normalised(known) == _normalised(column)]
    return f" (did you mean {match[0]!r}?)" if match else ""


def _renamed(name, where, header, columns):
    """The header's names with ``columns`` ({schema name: header of one's own}) applied, and its problems."""
    if columns is None:
        return list(header), []
    if not isinstance(columns, Mapping):
        raise TypeError(f"columns must be a mapping {{schema name: header}}, not {type(columns).__name__}")
    problems, renamed, taken = [], list(header), {}
    for column, own in columns.items():
        mapping = f"the column mapping {column}={own!r}"
        if column not in _known():
            problems.append(f"{name}: {mapping} names no known column{_did_you_mean(column)}; the known columns "
                            f"are {', '.join(_known())}")
        elif own not in header:
            problems.append(f"{where}: {mapping} names a header the data do not have; the header has "
                            f"{', '.join(map(repr, header))}")
        elif own in taken:
            problems.append(f"{name}: {mapping}: {own!r} is already mapped to {taken[own]}")
        else:
            taken[own] = column
            renamed = [column if cell == own else cell for cell in renamed]
    return renamed, problems


def _column_problems(name, columns):
    problems = []
    unknown = [column for column in columns if column not in _known()]
    if unknown:
        problems.append(
            f"{name}: unknown column(s) {', '.join(repr(column) + _did_you_mean(column) for column in unknown)}; "
            f"the known columns are {', '.join(_known())} (names are exact; map a header of your own with "
            "columns={'N': 'Bagnold number'}, or --column N='Bagnold number' on the command line)"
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


def _frame_column(column):
    """A data frame's column: a float64 array where it holds numbers (checked at once), else its cells."""
    values = column.to_numpy()
    if values.dtype.kind in "fiu":
        return values.astype(np.float64)
    return values.tolist()


def _provenance(name, provenance):
    lines = provenance.splitlines() if isinstance(provenance, str) else list(provenance)
    problems = [
        f"{name}: provenance line {k + 1} is {line!r}, not a string"
        for k, line in enumerate(lines) if not isinstance(line, str)
    ]
    return tuple(lines), problems


def _numeric_column(cells, column, locate, nu_max, text):
    interval = COLUMN_RANGES[column]
    bounds = {"nu_max": nu_max}
    reasons, shown = {}, {}
    if isinstance(cells, np.ndarray) and cells.dtype.kind == "f":
        values = cells.astype(np.float64)
        if text:  # pandas reads an empty cell of a number column as NaN
            reasons = dict.fromkeys(np.flatnonzero(np.isnan(values)).tolist(), "empty cell")
    else:
        values = np.full(len(cells), math.nan)
        for row, cell in enumerate(cells):
            value, shown[row], problem = _real(cell, text)
            if problem is None:
                values[row] = value
            else:
                reasons[row] = problem
    bad = np.flatnonzero(~(interval.contains(values, bounds) & np.isfinite(values)) | np.isnan(values))
    problems = []
    for row in bad.tolist():
        problem = reasons.get(row)
        if problem is None:
            value = float(values[row])
            number = shown.get(row) or _format_value(value)
            if not math.isfinite(value):
                problem = f"{number} is not a finite number"
            else:
                problem = f"{number} is outside the valid range {interval.describe(bounds)}"
                threshold, why = _RANGE_REASONS.get(column, (math.inf, ""))
                if value > threshold:
                    problem += f" ({why})"
        problems.append(f"{locate(row)}, column '{column}': {problem}")
    return values, problems


def _real(cell, text):
    """A cell as (value, how to show it, None), or (None, None, the problem)."""
    if isinstance(cell, str):
        if not text:
            return None, None, f"{cell!r} is a string, not a number"
        shown = cell.strip()
        if not shown:
            return None, None, "empty cell"
        if _NUMBER.fullmatch(shown):
            return float(shown), shown, None
        hint = ""
        if _DECIMAL_COMMA.fullmatch(shown):
            hint = (f" (a decimal comma: write {shown.replace(',', '.')}; decimal commas are read only in files "
                    "separated by semicolons or tabs)")
        elif "_" in shown and _NUMBER.fullmatch(shown.replace("_", "")):
            hint = f" (digits grouped by '_': write {shown.replace('_', '')})"
        return None, None, f"{shown!r} is not a number{hint}"
    # bool is an int to Python, but True in a column of numbers is a mistake, not a 1.
    if isinstance(cell, numbers.Real) and not isinstance(cell, bool):
        value = float(cell)
        return value, _format_value(value), None
    if isinstance(cell, numbers.Complex) and not isinstance(cell, numbers.Real):
        return None, None, f"{complex(cell)!r} is a complex number, not a real one"
    return None, None, f"{cell!r} is not a number"


def _label_column(cells, rows, column, locate):
    if cells is None:
        return np.full(rows, "", dtype=str), []
    if isinstance(cells, np.ndarray) and cells.dtype.kind == "U":
        return cells, []  # a file's cells, already stripped
    labels, problems = [], []
    for row, cell in enumerate(cells):
        if isinstance(cell, str):
            labels.append(cell.strip())
        elif cell is None or (isinstance(cell, float) and math.isnan(cell)):
            # How pandas and arrays write the empty cell of a file.
            labels.append("")
        else:
            problems.append(f"{locate(row)}, column '{column}': {cell!r} is not a string (labels are text)")
    return np.array(labels, dtype=str), problems


def _metadata(comments):
    """``key: value`` pairs from the comment lines (keys lower-cased)."""
    metadata = {}
    for comment in comments:
        key, separator, value = comment.partition(":")
        if separator and key.strip() and " " not in key.strip():
            metadata[key.strip().lower()] = value.strip()
    return metadata
