"""The columns of a data set (data/README.md lists them): names, SI units, ranges, and a header read against them."""

import difflib
import functools
import math
import re
from collections.abc import Mapping

from .._domain import DOMAINS, Interval

FLOW_COLUMNS = ("shear_rate", "viscosity", "rho_p", "d")
STRESS_COLUMNS = ("shear_stress", "pressure", "shear_stress_err", "pressure_err")
"""The raw stresses s and p and their standard deviations, from which mu = s/p and mu_err follow."""
LABEL_COLUMNS = ("series", "fluid", "source")
NUMERIC_COLUMNS = ("N", "mu", "nu", "mu_err", *FLOW_COLUMNS, *STRESS_COLUMNS)
KNOWN_COLUMNS = NUMERIC_COLUMNS + LABEL_COLUMNS
MIN_POINTS = 2
"""A fit of (eps, a) needs at least as many points as parameters."""
SHOWN_PROBLEMS = 10
"""A `DataError`'s message shows this many problems, then the count of the rest (all are in ``problems``)."""

_POSITIVE = Interval(0.0, math.inf, False, False)
_ERROR = Interval(0.0, math.inf, True, False)
COLUMN_RANGES = {
    "N": _POSITIVE, "mu": _POSITIVE, "nu": DOMAINS["nu"],
    # The fit multiplies chi^2's gradient by itself, of order mu_err^-4: below 1e-75 it passes float64's 1.8e308.
    "mu_err": Interval(1e-60, math.inf, True, False),
    "shear_rate": _POSITIVE, "viscosity": DOMAINS["viscosity"], "rho_p": DOMAINS["rho_p"], "d": DOMAINS["d"],
    # s = 0 would make mu = 0, outside mu's range.
    "shear_stress": _POSITIVE, "pressure": _POSITIVE, "shear_stress_err": _ERROR, "pressure_err": _ERROR}
"""The valid range of each numeric column, in SI units."""
RANGE_REASONS = {"mu_err": (0.0, "the fit squares chi^2's gradient, of order mu_err^-4, which overflows below it"),
                 "nu": (1.0, "a percentage? give its unit: nu [%] in the header, or --unit nu=%")}
"""Per column, (v, why): a value above v yet out of range gets the reason."""
SI_UNITS = {
    "N": "", "mu": "", "nu": "", "mu_err": "", "shear_rate": "1/s", "viscosity": "Pa s", "rho_p": "kg/m^3", "d": "m",
    "shear_stress": "Pa", "pressure": "Pa", "shear_stress_err": "Pa", "pressure_err": "Pa"}
"""The unit of each numeric column's values once read ("" for a pure number); a file may give others."""
PLAUSIBLE_RANGES = {"d": (1e-6, 0.1), "rho_p": (100.0, 25e3), "viscosity": (1e-6, 1e3), "shear_rate": (1e-4, 1e6),
                    "mu": (1e-2, 1.0), "nu": (1e-2, 1.0)}
"""A laboratory's range of each column in SI: a value outside it is read, with a warning; mu and nu warn only where
the whole column is outside (`WHOLE_COLUMN`): a mu near 0 is physics (e -> 1); above 1, the theory has none."""
WHOLE_COLUMN = ("mu", "nu")
SLIPS = {"d": (("in mm", 1e-3), ("in um", 1e-6), ("in cm", 1e-2)), "rho_p": (("in g/cm^3", 1e3),),
         "viscosity": (("in mPa s", 1e-3),), "shear_rate": (("in 1/min", 1 / 60),), "nu": (("a fraction, not %", 1.0),),
         "mu": (("in %", 1e-2), ("1000 times too small (a stress in Pa, the other in kPa)", 1e3),
                ("1000 times too large (a stress in kPa, the other in Pa)", 1e-3))}
"""What a column outside its plausible range likely is, with the factor that brings it into SI."""


class DataError(ValueError):
    """A data set that cannot be used; ``problems`` holds every problem, one line each, and the message shows
    the first `SHOWN_PROBLEMS`, then one line with the count of the rest, then the hints among them."""

    def __init__(self, problems: list[str]):
        # A hint, in parentheses, speaks of all the problems: it is shown whatever their number.
        self.problems, hints = list(problems), [problem for problem in problems[SHOWN_PROBLEMS:] if problem[:1] == "("]
        rest = len(problems) - SHOWN_PROBLEMS - len(hints)
        super().__init__("\n".join(self.problems[:SHOWN_PROBLEMS]
                                   + [f"... and {rest} more problem{'s' * (rest > 1)}"] * (rest > 0) + hints))


_UNIT = re.compile(r"(.*?)\s*(?:\[([^\[\]]*)\]|\(([^()]*)\)|\s/\s+(.*\S))")  # ISO 80000's 'd / mm' too


def split_unit(cell):
    """A header cell as (name, unit): ``d [mm]``, ``d (mm)`` and ``d / mm`` carry the unit mm; a plain name has None."""
    match = _UNIT.fullmatch(cell) if isinstance(cell, str) else None
    units = [unit for unit in match.groups()[1:] if unit is not None] if match and match[1] else []
    return (match[1], units[0]) if units else (cell, None)


def _written_out(cell, column=None):
    """(name, unit) of a header that writes its unit out, ``viscosity in mPa s`` (DIN 1313), ``viscosity/mPa s`` or
    ``viscosity, mPa s``, where the unit has ``column``'s dimension (the name's, if none is given); else None."""
    match = re.fullmatch(r"(.*?\S)(?:\s+in\s+|\s*/\s*|\s*,\s+)(\S.*)", cell) if isinstance(cell, str) else None
    if not match or not SI_UNITS.get(column or match[1]):
        return None
    try:
        unit, si = registry().Quantity(1.0, match[2]), registry().Quantity(1.0, SI_UNITS[column or match[1]])
    except Exception:  # pint's parser raises many kinds on text that is no unit
        return None
    return (match[1], match[2]) if unit.dimensionality == si.dimensionality else None


@functools.cache
def registry():
    """pint's unit registry, imported by the first unit to read."""
    import pint
    units = pint.UnitRegistry()
    units.define("@alias revolution = rev")  # rev/min and U/min (German; U read as rev): a rotation speed
    units.define("@alias percent = pct")  # else pico-carats, a mass
    return units


def near_miss(name):
    """The schema column a header is close to but not (case, spaces, underscores, a letter or two), or None."""
    def plain(text):
        return re.sub(r"[\s_\-]", "", text).lower()

    table = {plain(known): known for known in KNOWN_COLUMNS}
    # Nor is the error of a schema column that has none of its own (nu_err): it is a column of the lab's.
    if not isinstance(name, str) or name in KNOWN_COLUMNS or name.endswith("_err") and name[:-4] in KNOWN_COLUMNS:
        return None
    # A ratio of 0.8 lets 'mu_error' and 'rho' through; a name of one or two letters only by case ('n', 'Mu').
    close = difflib.get_close_matches(plain(name), table, n=1, cutoff=0.8)
    return table[close[0]] if close and (len(close[0]) > 2 or close[0] == plain(name)) else None


def unknown_problem(name, columns):
    """One line naming the columns no schema name fits, each with its near miss (by its name, a unit beside it)."""
    shown = [repr(column) + (f" (did you mean {near!r}?)" if (near := near_miss(split_unit(column)[0])) else "")
             for column in columns]
    return (f"{name}: unknown column(s) {', '.join(shown)}; the known columns are {', '.join(KNOWN_COLUMNS)} (names "
            "are exact; map a header of your own with columns={'N': 'Bagnold number'}, or --column N='Bagnold "
            "number' on the command line; leave one out with ignore=[...] or --ignore HEADER)")


def read_header(name, where, cells, columns=None, ignore=None):
    """The schema name of each header cell (None where left out), the units the header gives, notes and problems.

    A cell is a schema name, with or without a unit (``d [mm]``), or mapped by ``columns`` ({schema name: the
    header, with or without its unit}). Any other cell is left out and listed in one note, unless it is a near miss
    of a schema name (`near_miss`): that is a problem, unless ``ignore`` names it."""
    if columns is not None and not isinstance(columns, Mapping):
        raise TypeError(f"columns must be a mapping {{schema name: header}}, not {type(columns).__name__}")
    ignore = [ignore] if isinstance(ignore, str) else list(ignore or ())
    split = [split_unit(cell) for cell in cells]
    names, problems, taken = [None] * len(cells), [], {}
    for column, own in (columns or {}).items():
        mapping = f"the column mapping {column}={own!r}"
        hits = [k for k, (cell, (label, _)) in enumerate(zip(cells, split)) if str(own).strip() in (cell, label)]
        if column not in KNOWN_COLUMNS:
            near = near_miss(column)
            problems.append(f"{name}: {mapping} names no known column{f' (did you mean {near!r}?)' if near else ''}; "
                            f"the known columns are {', '.join(KNOWN_COLUMNS)}")
        elif not hits:
            problems.append(f"{where}: {mapping} names a header the data do not have; the header has "
                            f"{', '.join(map(repr, cells))}")
        elif own in taken:
            problems.append(f"{name}: {mapping}: {own!r} is already mapped to {taken[own]}")
        else:
            taken[own] = column
            names = [column if k in hits else known for k, known in enumerate(names)]
    ignored, misses = [], []
    for k, (cell, (label, _)) in enumerate(zip(cells, split)):
        if names[k] is not None:
            continue
        if cell in ignore or label in ignore:
            ignored.append(cell)
        elif cell == "" or label in KNOWN_COLUMNS:
            names[k] = label
        elif written := _written_out(cell):
            names[k], split[k] = written[0], written
        else:
            (misses if near_miss(label) else ignored).append(cell)
    for k, column in enumerate(names):  # a mapped header that writes its unit out
        if column and split[k][1] is None and (written := _written_out(cells[k], column)):
            split[k] = written
    problems += [f"{name}: ignore={text!r} names no column of the data" for text in ignore
                 if text not in cells and text not in [label for label, _ in split]]
    problems += [unknown_problem(name, misses)] if misses else []
    notes = [f"columns left out (not in the schema): {', '.join(map(repr, ignored))}"] if ignored else []
    return names, {names[k]: unit for k, (_, unit) in enumerate(split) if names[k] and unit is not None}, notes, \
        problems


def column_problems(name, columns, headers=None):
    """The problems of a set of columns as a whole: duplicates, what is missing, what is given twice over.
    ``columns``: the schema name of each, in order (None or "" where one is left out); ``headers``: the file's own
    header of each, where there is one, to tell a header written twice from one mapped beside another."""
    problems = []
    for column in sorted({column for column in columns if column and columns.count(column) > 1}, key=str):
        where = [k for k, other in enumerate(columns) if other == column]
        twice = headers is not None and len({headers[k] for k in where}) == 1
        problems.append(f"{name}: column {column!r} appears more than once (columns "
                        f"{', '.join(str(k + 1) for k in where)}" + ("): rename or delete all but one" if twice else
                        "; a header mapped by --column or columns= beside one of that name? leave one out: --ignore "
                        "or ignore=)"))
    columns = [column for column in columns if column]
    stresses = [column for column in ("shear_stress", "pressure") if column in columns]
    if "mu" in columns and stresses:
        problems.append(f"{name}: give either column 'mu' or the stresses shear_stress and pressure (mu = s/p), "
                        f"not both (found mu and {', '.join(stresses)}): drop 'mu' or drop {' and '.join(stresses)}")
    elif len(stresses) == 1:
        other = "pressure" if stresses == ["shear_stress"] else "shear_stress"
        problems.append(f"{name}: column {stresses[0]!r} without {other!r}: mu = shear_stress/pressure needs both")
    elif "mu" not in columns and not stresses:
        problems.append(f"{name}: missing required column 'mu' (or else the stresses shear_stress and pressure, "
                        "from which mu = s/p)")
    for error, stress in (("shear_stress_err", "shear_stress"), ("pressure_err", "pressure")):
        if error in columns and stress not in columns:
            problems.append(f"{name}: column {error!r} without {stress!r}")
        elif error in columns and "mu_err" in columns:
            problems.append(f"{name}: give either column 'mu_err' or the stresses' errors it follows from, not "
                            f"both (found mu_err and {error}): drop one")
    if "nu" not in columns:
        problems.append(f"{name}: missing required column 'nu'")
    flow = [column for column in FLOW_COLUMNS if column in columns]
    if "N" in columns and flow:
        problems.append(f"{name}: give either column 'N' or the flow columns {', '.join(FLOW_COLUMNS)}, not both "
                        f"(found N and {', '.join(flow)})")
    elif "N" not in columns and len(flow) < len(FLOW_COLUMNS):
        problems.append(f"{name}: missing column 'N', or else the flow column(s) "
                        f"{', '.join(column for column in FLOW_COLUMNS if column not in flow)} (N follows from "
                        f"{', '.join(FLOW_COLUMNS)} by Eq. 8)")
    return problems
