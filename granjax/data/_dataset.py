"""A validated data set (`BagnoldData`), made from arrays, a data frame or a file's cells by one validation."""

import dataclasses
import math
import numbers
import re
import unicodedata
from collections.abc import Mapping

import numpy as np

from .._bagnold import flow_bagnold_number_on_host
from .._domain import DOMAINS, NU_MAX, format_value
from ._schema import (COLUMN_RANGES, FLOW_COLUMNS, KNOWN_COLUMNS, LABEL_COLUMNS, MIN_POINTS, NUMERIC_COLUMNS,
                      RANGE_REASONS, SI_UNITS, DataError, column_problems, read_header, unknown_problem)
from ._units import column_units, implausible, si_factors

NUMBER = re.compile(r"[+-]?(?:(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|inf|infinity|nan)", re.ASCII | re.IGNORECASE)
DECIMAL_COMMA = re.compile(r"[+-]?\d*,\d+(?:[eE][+-]?\d+)?", re.ASCII)
THOUSANDS = re.compile(r"[+-]?[1-9]\d{0,2}(?:,\d{3})+", re.ASCII)  # 1,000: one or a thousand? (0,5 and 1,25: commas)
THOUSANDS_BY_POINTS = re.compile(r"[+-]?[1-9]\d{0,2}(?:\.\d{3})+(?:,\d+)?", re.ASCII)  # 2.000 and 1.033,5 (DIN 1333)


@dataclasses.dataclass(frozen=True)
class BagnoldData:
    """Validated arrays of one data set, float64 in SI units, one entry per point.

    ``mu_err`` is None when the data give no uncertainties (unit weights; a fit's covariance is then scaled by the
    reduced chi^2). ``line`` is each point's line in the file (row in a spreadsheet), or its row from 1 in arrays
    or a frame, whose ``path`` is the name given. ``notes``: what reading did (columns left out, units converted,
    mu from s/p, the encoding); ``warnings``: columns outside their plausible range (`granjax.data.PLAUSIBLE_RANGES`);
    ``doubts``: those on a column whose unit the data do not state (SI taken), likely unit slips: no fit to trust.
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
    notes: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()
    doubts: tuple[str, ...] = ()

    def __len__(self) -> int:
        return len(self.mu)

    @classmethod
    def from_arrays(cls, *, nu_max: float = NU_MAX, synthetic: bool = False, provenance=(), name: str = "arrays",
                    **columns) -> "BagnoldData":
        """Validate arrays of one data set, in SI units, as `load` validates the columns of a file.

        **Arguments:**
        - ``columns``: the schema's (data/README.md) as keywords: ``nu``; ``mu``, or ``shear_stress`` and ``pressure``
          (mu = s/p); ``N``, or the four flow columns (Eq. 8); optionally ``mu_err``, or the stresses' errors. Each a
          sequence or a scalar, broadcast to one length; strings, complex numbers, booleans, NaN and inf are problems.
        - ``series``, ``fluid``, ``source``: labels, strings or one string; absent, None or NaN, a label is "".
        - ``nu_max``: maximum packing concentration for the range of ``nu`` and for Eq. (8).
        - ``synthetic``: True for a set made by a model, as is one whose ``name`` says "synthetic" or whose
          ``provenance`` says ``synthetic: true``. ``name``: in messages, and its ``path``.
        - ``provenance``: lines kept as ``comments`` (a string is split); ``key: value`` lines are metadata.
        **Returns:** a `BagnoldData` whose ``line`` counts the rows from 1. **Raises:** `DataError` listing every
        problem, one line each, located as ``"<name>, row k, column 'mu'"``.
        """
        if unknown := [column for column in columns if column not in KNOWN_COLUMNS]:
            raise DataError([unknown_problem(name, unknown)])
        given = {column: columns[column] for column in KNOWN_COLUMNS if columns.get(column) is not None}
        comments, problems = _provenance(name, provenance)
        cells, shape_problems = _broadcast(name, given)
        problems += column_problems(name, list(given)) + shape_problems
        if problems:
            raise DataError(problems)
        rows = len(next(iter(cells.values())))
        return validated(name, name, cells, lambda row: f"{name}, row {row + 1}", np.arange(1, rows + 1),
                         nu_max=nu_max, text=False, comments=comments, synthetic=synthetic)

    @classmethod
    def from_dataframe(
        cls, frame, nu_max: float = NU_MAX, name: str = "DataFrame", synthetic: bool = False, provenance=(),
        columns: Mapping[str, str] | None = None, units: Mapping[str, str] | None = None, ignore=None,
    ) -> "BagnoldData":
        """Validate a data frame whose columns are those of the schema, as `load` validates a file.

        pandas is not imported: any object with ``frame.columns`` and ``frame[column].to_numpy()`` will do. Column
        names, stripped, are read as a file's header is. A problem in a cell is located by the row from 1 and by the
        frame's index label, ``"<name>, row 2 (index 'b'), column 'mu'"``, so that ``frame.loc['b']`` finds it.

        **Arguments:** ``frame``, one row per point; ``columns``, ``units``, ``ignore``, as in `load`; the others
        as in `from_arrays`. **Returns:** a `BagnoldData` (``line``: rows from 1). **Raises:** `DataError`.
        """
        originals = list(frame.columns)
        stripped = [column.strip() if isinstance(column, str) else column for column in originals]
        names, header_units, notes, problems = read_header(name, name, stripped, columns, ignore)
        kept = [column for column in names if column is not None]
        found, unit_problems = column_units(name, kept, header_units, units=units)
        comments, provenance_problems = _provenance(name, provenance)
        if problems := provenance_problems + (problems or column_problems(name, names, stripped) + unit_problems):
            raise DataError(problems)
        # A column of numbers as float64 (checked at once), any other as its cells.
        cells = {column: values.astype(np.float64) if (values := frame[original].to_numpy()).dtype.kind in "fiu"
                 and column in NUMERIC_COLUMNS else values.tolist() for column, original in zip(names, originals)
                 if column}
        rows = len(frame[originals[0]].to_numpy())
        index = frame.index.tolist() if hasattr(frame, "index") else None
        return validated(name, name, cells, lambda row: f"{name}, row {row + 1}" + (
                         "" if index is None else f" (index {index[row]!r})"),
                         np.arange(1, rows + 1), nu_max=nu_max, text=False, comments=comments, synthetic=synthetic,
                         units=found, notes=notes)


def validated(name, path, cells, locate, line, *, nu_max, text, comments, synthetic, units=None, notes=(),
              sheet=False) -> "BagnoldData":
    """The one validation of every source: units, numbers, ranges, labels, the number of points.

    ``cells`` maps each column present to its cells, one per row; ``locate(row)`` names a row. ``text``: the cells
    are a file's, text to read as numbers or float64 read by pandas (NaN for an empty cell); else a string in a
    numeric column is a problem. ``units``: {column: unit of its cells} (SI where absent; None for arrays, SI by
    contract), converted to SI before the ranges are checked. ``sheet``: a spreadsheet's, whose cells under a percent
    unit may be formatted as percent, which holds 37.5 % as 0.375: that unit is not stated for sure."""
    # Out of range, nu_max would make every N of Eq. (8) NaN rather than fail.
    valid, real = DOMAINS["nu_max"], isinstance(nu_max, numbers.Real)
    if not real or not valid.contains(float(nu_max)):
        raise DataError([f"nu_max = {format_value(nu_max)} is outside its valid range {valid.describe()}" if real else
                         f"nu_max = {nu_max!r} is not a number; its valid range is {valid.describe()}"])
    stated = set(NUMERIC_COLUMNS) if units is None else {column for column, unit in units.items() if unit.strip()}
    # A pure number's bare header states its unit; mu from the stresses is as stated as both their units are.
    stated |= {"N", "nu", "mu_err", *["mu"] * ({"shear_stress", "pressure"} <= stated or "pressure" not in cells)}
    units = dict(units or {})
    factors, problems = si_factors(name, units)
    stated -= (percent := {column for column, factor in factors.items() if sheet and factor == 0.01
                           and not SI_UNITS[column]})
    # An error without a unit beside a value with one is in that unit to a lab, in SI here; and pint's % is of 1, a
    # lab's mu_err [%] most often of mu.
    for value, error in (("mu", "mu_err"), ("shear_stress", "shear_stress_err"), ("pressure", "pressure_err")):
        mine = units.get(error, "").strip()
        if {value, error} <= set(cells) and factors.get(error, 1.0) != factors.get(value, 1.0) and (
                value == "mu" or not mine):
            problems.append(f"{name}, column {error!r}: its unit, {mine or 'none'!r}, is not {value}'s "
                            f"({units.get(value, '').strip() or 'none'!r}): " + (
                                "give it in mu's (3 % of mu = 0.5 is mu_err = 0.015)" if mine else
                                f"state it ({error} [{units[value].strip()}] where it is in {value}'s unit)"))
    if problems:
        raise DataError(problems)
    notes = list(notes) + ["converted to SI: " + ", ".join(f"{column} from {units[column].strip()} "
                                                           f"({SI_UNITS[column] or 'a pure number'})"
                                                           for column in factors)] * bool(factors)
    rows, values = len(line), {}
    for column in NUMERIC_COLUMNS:
        if column in cells:
            values[column], column_problems = _numeric_column(cells[column], column, locate, nu_max, text,
                                                              factors.get(column, 1.0), units.get(column))
            problems += column_problems
    labels = {}
    for column in LABEL_COLUMNS:
        labels[column], column_problems = _label_column(cells.get(column), rows, column, locate)
        problems += column_problems
    if rows < MIN_POINTS:
        problems.append(f"{name}: {rows} data row{'' if rows == 1 else 's'}, fewer than the {MIN_POINTS} a data set "
                        "needs (as many as the paper's model has parameters, eps and a, whatever a fit fixes)")
    if problems:
        raise DataError(problems)
    if "shear_stress" in values:
        notes.append(_stress_ratio(values, locate, nu_max))
    N = values["N"] if "N" in values else flow_bagnold_number_on_host(
        nu=values["nu"], nu_max=nu_max, **{column: values[column] for column in FLOW_COLUMNS})
    metadata, warnings = _metadata(comments), implausible(values, factors)
    for column in warnings.keys() & percent:
        warnings[column] += " (a spreadsheet's cell formatted as percent holds its fraction: if so, drop its unit)"
    synthetic = (bool(synthetic) or "synthetic" in name.lower()
                 or metadata.get("synthetic", "").lower() in ("true", "yes", "1"))
    return BagnoldData(N=N, mu=values["mu"], nu=values["nu"], mu_err=values.get("mu_err"), line=line, path=path,
                       comments=comments, metadata=metadata, synthetic=synthetic, nu_max=nu_max, notes=tuple(notes),
                       warnings=tuple(warnings.values()), **labels,
                       doubts=tuple(warning for column, warning in warnings.items() if column not in stated))


def _stress_ratio(values, locate, nu_max):
    """The paper's particle stress ratio mu = s/p into ``values``, and mu_err to first order; the note that says so."""
    s, p = values["shear_stress"], values["pressure"]
    values["mu"] = s / p
    note = "mu = shear_stress/pressure at every point"
    if "shear_stress_err" in values or "pressure_err" in values:
        values["mu_err"] = values["mu"] * np.hypot(values.get("shear_stress_err", 0.0) / s,
                                                   values.get("pressure_err", 0.0) / p)
        note += ("; mu_err = mu sqrt((shear_stress_err/shear_stress)^2 + (pressure_err/pressure)^2), to first order "
                 "for independent errors (a missing one taken as 0)")
    problems = [f"{problem} (from the stresses)" for column in ("mu", "mu_err") if column in values
                for problem in _numeric_column(values[column], column, locate, nu_max, False)[1]]
    if problems:
        raise DataError(problems)
    return note


def _broadcast(name, given):
    """The arguments of `BagnoldData.from_arrays` as lists of one length, or the problems of their shapes."""
    # dtype=object keeps each value as given: a plain np.asarray would turn [0.5, "x"] into two strings.
    arrays = {column: np.asarray(value, dtype=object) for column, value in given.items()}
    problems = [f"{name}: argument '{column}' has shape {array.shape}; give a scalar or a 1-D sequence"
                for column, array in arrays.items() if array.ndim > 1]
    if problems:
        return {}, problems
    try:
        broadcast = np.broadcast_arrays(*arrays.values())
    except ValueError:
        lengths = ", ".join(f"{column} {len(array)}" for column, array in arrays.items() if array.ndim == 1)
        return {}, [f"{name}: the arguments do not broadcast to one length ({lengths}); give each as a scalar or "
                    "as a sequence of the common length"]
    return {column: np.atleast_1d(array).tolist() for column, array in zip(arrays, broadcast)}, []


def _provenance(name, provenance):
    lines = tuple(provenance.splitlines() if isinstance(provenance, str) else provenance)
    return lines, [f"{name}: provenance line {k + 1} is {line!r}, not a string" for k, line in enumerate(lines)
                   if not isinstance(line, str)]


def _numeric_column(cells, column, locate, nu_max, text, factor=1.0, unit=None):
    """A column's values in SI (times ``factor``, from ``unit``), and a problem for each cell out of range."""
    interval, bounds, reasons, shown = COLUMN_RANGES[column], {"nu_max": nu_max}, {}, {}
    if isinstance(cells, np.ndarray) and cells.dtype.kind == "f":
        values = cells.astype(np.float64)
        if text:  # pandas reads an empty cell of a number column as NaN
            reasons = dict.fromkeys(np.flatnonzero(np.isnan(values)).tolist(), "empty cell")
    else:
        values = np.full(len(cells), math.nan)
        for row, cell in enumerate(cells):
            value, shown[row], reasons[row] = _real(cell, text)
            values[row] = math.nan if value is None else value
    values = values * factor
    bad = np.flatnonzero(~(interval.contains(values, bounds) & np.isfinite(values)) | np.isnan(values))
    problems = []
    for row in bad.tolist():
        problem = reasons.get(row)
        if problem is None:
            value = float(values[row])
            number = shown.get(row) or format_value(value / factor)
            if factor != 1.0:
                number += f" {unit.strip()} = {format_value(value)}" + f" {SI_UNITS[column]}" * bool(SI_UNITS[column])
            threshold, why = RANGE_REASONS.get(column, (math.inf, ""))
            problem = f"{number} is not a finite number" + " (or lies beyond float64's 1.8e308)" * (
                text and math.isinf(value)) if not math.isfinite(value) else \
                f"{number} is outside the valid range {interval.describe(bounds)}" + f" ({why})" * (value > threshold)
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
        if NUMBER.fullmatch(number := shown.replace("\u2212", "-")):  # typesetting's minus sign, U+2212
            return float(number), shown, None
        hint = (f" (write {shown.replace(',', '')} for a thousands separator, or {shown.replace(',', '.')} for a "
                "decimal comma; decimal commas are read only in files separated by semicolons or tabs)"
                if THOUSANDS.fullmatch(shown) else
                f" (a decimal comma: write {shown.replace(',', '.')}; decimal commas are read only in files "
                "separated by semicolons or tabs)" if DECIMAL_COMMA.fullmatch(shown) else
                f" (points that group thousands beside a decimal comma: write {shown.replace('.', '')}; thousands "
                "separators are not read)" if THOUSANDS_BY_POINTS.fullmatch(shown) else
                f" (digits grouped by '_': write {shown.replace('_', '')})"
                if "_" in shown and NUMBER.fullmatch(shown.replace("_", "")) else "")
        return None, None, f"{shown!r} is not a number{hint}"
    # bool is an int to Python, but True in a column of numbers is a mistake, not a 1.
    if isinstance(cell, numbers.Real) and not isinstance(cell, bool):
        return float(cell), format_value(float(cell)), None
    if isinstance(cell, numbers.Complex) and not isinstance(cell, numbers.Real):
        return None, None, f"{complex(cell)!r} is a complex number, not a real one"
    return None, None, f"{cell!r} is not a number"


def label(text):
    """A label as one text: Unicode's composed form (macOS writes the decomposed), whitespace runs as one space."""
    return unicodedata.normalize("NFC", " ".join(text.split()))


def _label_column(cells, rows, column, locate):
    if cells is None or isinstance(cells, np.ndarray) and cells.dtype.kind == "U":  # a file's, already stripped
        return np.full(rows, "", dtype=str) if cells is None else cells, []
    # An integer is a label as a file's cell is (run 3); a float (3.0 or 3?) or a boolean is not. None or NaN: empty.
    text = [str(cell) if isinstance(cell, numbers.Integral) and not isinstance(cell, bool) else "" if cell is None
            or isinstance(cell, float) and math.isnan(cell) else cell for cell in cells]
    problems = [f"{locate(row)}, column '{column}': {cell!r} is not text or an integer (labels are text)"
                for row, cell in enumerate(text) if not isinstance(cell, str)]
    return np.array([label(cell) if isinstance(cell, str) else "" for cell in text], dtype=str), problems


def _metadata(comments):
    """``key: value`` pairs from the comment lines (keys lower-cased)."""
    pairs = (comment.partition(":") for comment in comments)
    return {key.strip().lower(): value.strip() for key, separator, value in pairs
            if separator and key.strip() and " " not in key.strip()}
