"""A lab's units converted to SI by pint (imported by the first unit to convert), and the plausible ranges."""

import re
from collections.abc import Mapping

from ._schema import PLAUSIBLE_RANGES, SI_UNITS, SLIPS, WHOLE_COLUMN, registry

_PURE = ("", "-", "1")  # a pure number's unit as labs write it (pint reads '%' by itself, as 0.01)
_MASS_FRACTION = re.compile(r"w/w|m/m|wt|mass|gew|weight|\bm?k?g\s*/\s*k?g\b", re.IGNORECASE)
UNIT_CELL = re.compile(r"\s*[\[(]?\s*(.*?)\s*[\])]?\s*")  # a units row's cell: mm, [mm], (mm)
_VOLUME = re.compile(r"\bvol(?:ume)?\b\.?-?", re.IGNORECASE)  # vol%, Vol.-% (DIN), % vol: what nu is, a volume's


def si_factors(name, units):
    """{column: the factor that takes its values to SI} for {column: unit text}, and one problem per bad unit.

    A column without a unit, or a pure number's column with ``-`` or ``1``, has no factor."""
    factors, problems = {}, []
    for column, text in units.items():
        text, si = text.strip(), SI_UNITS[column]
        expected = (f"{column} is a pure number (-, 1, % or no unit)" if not si else f"{column} is in {si}"
                    + " (centipoise is cP)" * (column == "viscosity" and text.lower() in ("cp", "cps")))
        if text in _PURE and (not si or not text):
            continue
        if column == "nu" and _MASS_FRACTION.search(text):  # pint reads g/g, w/w as pure numbers
            problems.append(f"{name}, column 'nu': {text!r} is a mass fraction, and nu the solids' volume fraction: "
                            "convert it by the densities, nu = (w/rho_p) / (w/rho_p + (1 - w)/rho_fluid)")
            continue
        read = text.strip("\"'")  # a unit quoted in its brackets, d ["mm"]
        read = _VOLUME.sub("", read).strip() if column == "nu" else re.sub(r"\bU\b", "rev", read)
        try:
            quantity = registry().Quantity(1.0, "dimensionless" if read in _PURE else read)
        except Exception as error:  # pint's parser raises many kinds (AssertionError, TokenError, ...) on text
            # Only pint's own word on a name it does not know says something; its parser's errors do not.
            undefined = f" ({error})" * (type(error).__name__ == "UndefinedUnitError")
            problems.append(f"{name}, column {column!r}: pint cannot read the unit {text!r}{undefined}; {expected}"
                            + " (powers are written with ^: m^3, s^-1)" * bool(re.search(r"(?<![\d.])[A-Za-z]-?\d", read))
                            + " (a product is written with a space or *: mPa s)" * bool(re.search("[A-Za-z]-[A-Za-z]", read)))
            continue
        target = registry().Quantity(1.0, si or "dimensionless")
        # pint takes an angle or a count for a pure number, and Hz for 1/s: a rotation speed would pass for a rate.
        angle = any(word in str(quantity.to_root_units().units) for word in ("radian", "count")) or "hertz" in str(
            quantity.units)
        if angle or quantity.dimensionality != target.dimensionality:
            problems.append(f"{name}, column {column!r}: the unit {text!r} " + (
                f"counts turns or cycles (an angle or Hz), which no column's unit does (a rotation speed becomes a "
                f"shear rate only through the rheometer's geometry); {expected}" if angle else
                f"has the dimension {quantity.dimensionality}, not {target.dimensionality}; {expected}" + (
                    f" ({read!r} is pint's plural of {read[:-1]!r}, a pressure: write {read[:-1]} s)") * (
                    read.endswith("Pas"))))
            continue
        factors[column] = float(quantity.to(target.units).magnitude)
    return {column: factor for column, factor in factors.items() if factor != 1.0}, problems


def implausible(values, factors):
    """{column: one warning line} for each column that leaves its plausible laboratory range (`PLAUSIBLE_RANGES`)."""
    warnings = {}
    for column, (low, high) in PLAUSIBLE_RANGES.items():
        smallest, largest = (values[column].min(), values[column].max()) if column in values else (low, high)
        whole, unit = column in WHOLE_COLUMN, f" {SI_UNITS[column]}" * bool(SI_UNITS[column])
        if (largest < low or smallest > high) if whole else not low <= smallest <= largest <= high:
            runs = (f"lies between {smallest:.3g} and {largest:.3g}" if whole else f"runs to {largest:.3g}{unit}"
                    if largest > high else f"runs down to {smallest:.3g}{unit}")
            stated = factors.get(column, 1.0)  # a slip relative to the unit stated, that unit itself left out
            slips = [slip for slip, factor in SLIPS[column]
                     if factor != stated and low <= smallest * factor / stated and largest * factor / stated <= high]
            warnings[column] = (f"{column} {runs}, outside the plausible laboratory range {low:g} to {high:g}{unit}: "
                                + (f"is it {slips[0]}?" if slips else "check its unit"))
    return warnings


def column_units(name, names, header_units, row=None, units=None):
    """{column: unit text} from the header, a units row (a cell per header cell) or ``units``, which must agree:
    where two give a column's unit, either could be the slip."""
    if units is not None and not isinstance(units, Mapping):
        raise TypeError(f"units must be a mapping {{schema name: unit}}, not {type(units).__name__}")
    in_row = {column: UNIT_CELL.fullmatch(cell)[1] for column, cell in zip(names, row or ())
              if column and isinstance(cell, str)}
    stated = in_row | dict(header_units)
    problems = [f"{name}: the unit {column}={text!r} names no numeric column of the data; the data have "
                f"{', '.join(c for c in names if c in SI_UNITS)}" for column, text in (units or {}).items()
                if column not in names or column not in SI_UNITS]
    for where, by, first, second in (("header", "the units row", header_units, in_row),
                                     ("file", "units= (--unit)", stated, units or {})):
        for column, text in second.items():
            mine, theirs = str(first.get(column, "")).strip(), str(text).strip()
            # One unit in two spellings agrees (um and µm, mPa s and mPa*s): both read, to one factor.
            read = [si_factors(name, {column: unit}) for unit in (mine, theirs)] if mine and theirs not in ("", mine) \
                else ()
            if read and (read[0][1] or read[1][1] or read[0][0].get(column, 1.0) != read[1][0].get(column, 1.0)):
                problems.append(f"{name}, column {column!r}: the {where} gives its unit as {mine!r} and {by} as "
                                f"{theirs!r}; give it once")
    return {column: text for column, text in (stated | dict(units or {})).items() if column in SI_UNITS}, problems
