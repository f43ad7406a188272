"""Data sets of stress ratio against Bagnold number: the CSV schema, loading, validation.

A data file is a CSV with ``#`` comment lines carrying its provenance. Comment lines of the
form ``# key: value`` are also read as metadata; ``# synthetic: true`` marks a data set made
by a model rather than measured (as does the word "synthetic" in the file name).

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
names the file, the line, the data row and the column.

The file is read with Python's csv module, which spares every run the import of pandas
(0.3 s on the machine of benchmarks/results).
"""

from __future__ import annotations

import csv
import dataclasses
import math
import os

import numpy as np

from ._bagnold import flow_bagnold_number
from ._domain import DOMAINS, NU_MAX, Interval

FLOW_COLUMNS = ("shear_rate", "viscosity", "rho_p", "d")
LABEL_COLUMNS = ("series", "fluid", "source")
NUMERIC_COLUMNS = ("N", "mu", "nu", "mu_err", *FLOW_COLUMNS)
MIN_POINTS = 2
"""A fit of (eps, a) needs at least as many points as parameters."""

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
    """A data file that cannot be used; ``problems`` holds one line per problem."""

    def __init__(self, problems: list[str]):
        self.problems = list(problems)
        super().__init__("\n".join(self.problems))


@dataclasses.dataclass(frozen=True)
class BagnoldData:
    """Validated arrays of one data set, float64, one entry per point.

    ``mu_err`` is None when the file gives no uncertainties (unit weights; the covariance
    of a fit is then scaled by the reduced chi^2). ``line`` is each point's line in the file.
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


def load(path, nu_max: float = NU_MAX) -> BagnoldData:
    """Read and validate a CSV of stress ratio against Bagnold number (schema in the module docstring).

    **Arguments:**
    - ``path``: the CSV file.
    - ``nu_max``: maximum packing concentration for the range of ``nu`` and for Eq. (8).

    **Returns:** a `BagnoldData`.

    **Raises:** `DataError` (a ValueError) listing every problem, one line each, with file,
    line, data row and column; FileNotFoundError if there is no such file.
    """
    path = os.fspath(path)
    name = os.path.basename(path)
    try:
        with open(path, encoding="utf-8-sig", newline="") as handle:
            lines = handle.read().splitlines()
    except UnicodeDecodeError as error:
        raise DataError([f"{name}: not a UTF-8 text file ({error.reason} at byte {error.start})"]) from None
    comments = tuple(line.lstrip()[1:].strip() for line in lines if line.lstrip().startswith("#"))
    # '#' starts a comment anywhere on a line; blank lines are skipped.
    table = [(i + 1, line.split("#", 1)[0]) for i, line in enumerate(lines)]
    table = [(number, line) for number, line in table if line.strip()]
    if not table:
        raise DataError([f"{name}: the file has no header and no data rows (an empty file?)"])
    rows = list(csv.reader((line for _, line in table), skipinitialspace=True))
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

    values = {}
    for column in NUMERIC_COLUMNS:
        if column in cells:
            values[column], column_problems = _parse_column(name, cells[column], column, line_of_row, nu_max)
            problems += column_problems
    if len(body) < MIN_POINTS:
        problems.append(f"{name}: {len(body)} data row, fewer than the {MIN_POINTS} parameters (eps, a) to fit")
    if problems:
        raise DataError(problems)

    if "N" in values:
        N = values["N"]
    else:
        flow = {column: values[column] for column in FLOW_COLUMNS}
        N = np.asarray(flow_bagnold_number(nu=values["nu"], nu_max=nu_max, **flow), np.float64)
    labels = {
        column: np.array([cell.strip() for cell in cells[column]] if column in cells else [""] * len(body), dtype=str)
        for column in LABEL_COLUMNS
    }
    metadata = _metadata(comments)
    synthetic = "synthetic" in name.lower() or metadata.get("synthetic", "").lower() in ("true", "yes", "1")
    return BagnoldData(
        N=N,
        mu=values["mu"],
        nu=values["nu"],
        mu_err=values.get("mu_err"),
        line=np.array(line_of_row),
        path=path,
        comments=comments,
        metadata=metadata,
        synthetic=synthetic,
        nu_max=nu_max,
        **labels,
    )


def _column_problems(name, columns):
    problems = []
    known = set(NUMERIC_COLUMNS) | set(LABEL_COLUMNS)
    unknown = [column for column in columns if column not in known]
    if unknown:
        problems.append(
            f"{name}: unknown column(s) {', '.join(map(repr, unknown))}; the known columns are "
            f"{', '.join(NUMERIC_COLUMNS + LABEL_COLUMNS)}"
        )
    duplicated = sorted({column for column in columns if columns.count(column) > 1})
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


def _parse_column(name, cells, column, line_of_row, nu_max):
    interval = COLUMN_RANGES[column]
    bounds = {"nu_max": nu_max}
    values = np.empty(len(cells))
    problems = []
    for row, cell in enumerate(cells):
        where = f"{name}, line {line_of_row[row]} (data row {row + 1}), column '{column}'"
        text = cell.strip()
        try:
            value = float(text)
        except ValueError:
            problems.append(f"{where}: {text!r} is not a number" if text else f"{where}: empty cell")
            values[row] = math.nan
            continue
        values[row] = value
        if not math.isfinite(value):
            problems.append(f"{where}: {text} is not a finite number")
        elif not interval.contains(value, bounds):
            problems.append(f"{where}: {text} is outside the valid range {interval.describe(bounds)}")
    return values, problems


def _metadata(comments):
    """``key: value`` pairs from the comment lines (keys lower-cased)."""
    metadata = {}
    for comment in comments:
        key, separator, value = comment.partition(":")
        if separator and key.strip() and " " not in key.strip():
            metadata[key.strip().lower()] = value.strip()
    return metadata
