"""Reading a lab's file: text (CSV, by `pandas.read_csv`) or a spreadsheet (`pandas.read_excel`); `as_data`."""

import csv
import functools
import io
import numbers
import os
import pathlib
import re
import warnings
from collections.abc import Mapping

import numpy as np

from .._domain import NU_MAX, format_value
from ._dataset import DECIMAL_COMMA, NUMBER, THOUSANDS, THOUSANDS_BY_POINTS, BagnoldData, label, validated
from ._schema import (KNOWN_COLUMNS, LABEL_COLUMNS, NUMERIC_COLUMNS, SI_UNITS, DataError, column_problems,
                      read_header, split_unit)
from ._units import column_units, si_factors

DELIMITERS = (",", ";", "\t")
"""The column separators a text file may use, found from its header line."""
SPREADSHEETS = (".xlsx", ".xlsm", ".xls", ".ods")
"""The file name endings read as spreadsheets, by pandas.read_excel with python-calamine (the ``excel`` extra)."""
_COMMENT = re.compile(r"^[ \t]*#(.*?)\r?$", re.MULTILINE)
_DECIMAL_POINT = re.compile(r"[+-]?(?:\d+\.\d*|\.\d+)(?:[eE][+-]?\d+)?", re.ASCII)
_POINT_CELL = re.compile(r'(?m)(?:^|(?<=[;\t]))[ "]*([+-]?(?:\d+\.\d*|\.\d+)(?:[eE][+-]?\d+)?)[ "]*(?=[;\t\r]|$)')
_SPREADSHEET_MAGIC = (b"PK\x03\x04", b"\xd0\xcf\x11\xe0\xa1\xb1\x1a\xe1")  # zip (xlsx, ods), OLE2 (xls)
_EXCEL_SEPARATOR = re.compile(r"sep=([,;\t])\r?", re.IGNORECASE)  # Excel's line before a header: its separator


def as_data(data, nu_max: float = NU_MAX, columns=None, units=None, ignore=None) -> BagnoldData:
    """A validated data set from what a user holds: the one door of `granjax.fit.fit` and its kin.

    **Arguments:** ``data``: a `BagnoldData` (returned as it is); a path, ``str`` or ``os.PathLike`` (`load`); a
    pandas DataFrame, or any object with ``columns`` (`BagnoldData.from_dataframe`); or a mapping from column names
    to arrays or scalars (`BagnoldData.from_arrays`). ``nu_max``; ``columns``, ``units``, ``ignore`` (a path or a
    frame's): as in `load`. **Returns:** a `BagnoldData`. **Raises:** `DataError` as the function it goes through;
    TypeError for anything else (naming the kinds accepted), or for ``columns``, ``units`` or ``ignore`` beside neither.
    """
    header = {"columns": columns, "units": units, "ignore": ignore}
    if isinstance(data, (str, os.PathLike)):
        return load(data, nu_max=nu_max, **header)
    if isinstance(data, (BagnoldData, Mapping)):
        if any(value is not None for value in header.values()):
            raise TypeError("columns, units and ignore are for a file or a data frame, not for a "
                            f"{type(data).__name__} (its columns are the schema's, in SI)")
        return data if isinstance(data, BagnoldData) else BagnoldData.from_arrays(**data, nu_max=nu_max, name="mapping")
    if hasattr(data, "columns") and hasattr(data, "__getitem__"):
        return BagnoldData.from_dataframe(data, nu_max=nu_max, **header)
    raise TypeError(f"data must be a granjax.data.BagnoldData, a pandas DataFrame, a path to a CSV file (str or "
                    f"os.PathLike) or a mapping of column names to arrays; not {type(data).__name__}")


def load(path, nu_max: float = NU_MAX, columns: Mapping[str, str] | None = None, units: Mapping[str, str] | None = None,
         ignore=None, encoding: str | None = None, sheet: str | None = None) -> BagnoldData:
    """Read and validate a data file of stress ratio against Bagnold number (the format: data/README.md).

    **Arguments:**
    - ``path``: text (UTF-8, UTF-16 with a byte-order mark, else cp1252), or a spreadsheet (`SPREADSHEETS`, the
      ``excel`` extra). ``nu_max``: for nu's range and Eq. (8). ``encoding``: the text's; ``sheet``: the one to read
      (default: the first not hidden; a hidden row that holds data is an error).
    - ``columns``: {schema name: the file's own header}, e.g. ``{"N": "Bagnold number"}``; ``ignore``: headers to
      leave out, though they look like a schema name.
    - ``units``: {schema name: unit}, e.g. ``{"d": "mm"}``, read by pint, where the header (``d [mm]``) or a units
      row gives none (another there is a problem). A column without one is in SI.
    **Returns:** a `BagnoldData`, in SI. **Raises:** `DataError` (a ValueError), one located line per problem;
    FileNotFoundError."""
    path = os.fspath(path)
    name, raw = os.path.basename(path), _read_bytes(path)
    options = {"nu_max": nu_max, "columns": columns, "units": units,
               "ignore": [ignore] if isinstance(ignore, str) else list(ignore or ())}
    # A file's first bytes say what it is, whatever its ending: instruments write tab-separated text as .xls.
    book, ending = raw.startswith(_SPREADSHEET_MAGIC), path.lower().endswith(SPREADSHEETS)
    html = raw[:256].removeprefix(b"\xef\xbb\xbf").lstrip().lower().startswith((b"<!doctype html", b"<html", b"<table"))
    if book and ending:
        return _spreadsheet(path, name, sheet, **options)
    if book or html or sheet is not None:
        endings = ", ".join(SPREADSHEETS)
        raise DataError([f"{name}: " + (f"a spreadsheet (or another zip archive) under a text file's name: give it "
                                        f"its ending ({endings})" if book else "an HTML page (a web table saved as a "
                                        "spreadsheet?): open it and save it as CSV or .xlsx" if html else
                                        f"a sheet ({sheet!r}) is for a spreadsheet ({endings}), not a text file")])
    text, notes = _decoded(name, raw, encoding)
    return _text(name, path, text, notes + ["read as text: no spreadsheet, despite its name"] * ending, **options)


def _read_bytes(path):
    try:
        return pathlib.Path(path).read_bytes()
    except FileNotFoundError:
        raise  # callers tell a missing file apart ("no such file")
    except OSError as error:  # a folder among them: Windows reports reading one as PermissionError
        raise DataError([f"{path} is a directory, not a data file" if os.path.isdir(path) else
                         f"{path} cannot be read ({error.strerror or error})"]) from None


def _decoded(name, raw, encoding):
    """The text of a file and the note that names its encoding when it is not UTF-8."""
    utf16 = raw.startswith((b"\xff\xfe", b"\xfe\xff"))  # a UTF-16 byte-order mark
    for codec in [encoding] if encoding else ["utf-16"] if utf16 else ["utf-8-sig", "cp1252"]:
        try:
            text = raw.decode(codec)
            break
        except LookupError:
            raise DataError([f"{name}: encoding {encoding!r} is not one Python knows (e.g. utf-8, cp1252, "
                             "utf-16)"]) from None
        except UnicodeDecodeError as error:
            line = raw.count(b"\n", 0, error.start) + 1
            problem = f"{name}, line {line}: not {codec} text ({error.reason} at byte {error.start})"
    else:
        raise DataError([f"{problem}; name its encoding (--encoding, or encoding= in Python)"])
    if (nul := text.find("\x00")) >= 0:
        # UTF-16 without its byte-order mark writes a NUL beside each ASCII letter; no text file holds one.
        raise DataError([f"{name}, line {text.count(chr(10), 0, nul) + 1}: a NUL character, which no text holds "
                         "(UTF-16 without a byte-order mark? name it: --encoding utf-16-le, or encoding=)"])
    found = "named" if encoding else "found" if utf16 else "taken, the file not being UTF-8"
    return text, [] if codec == "utf-8-sig" else [f"read as {codec} text ({found}; --encoding or encoding= names "
                                                  "another)"]


def _text(name, path, text, notes, *, nu_max, columns, units, ignore, place="line", delimiter=None):
    """A text file: its comments and header found line by line, its rows read by pandas, every problem located;
    ``place`` names a line in messages: ``line``, or ``sheet 'S', row`` in a spreadsheet (its ``delimiter`` given)."""
    at = functools.partial("{}, {} {}".format, name, place)  # at(number): that line, as messages name it
    if "\r" in text and text.count("\r") != text.count("\r\n"):  # pandas ends a line at a lone \r too
        text = text.replace("\r\n", "\n").replace("\r", "\n")
    comments, header, start, number, named = [], None, 0, 0, None
    while start < len(text) and header is None:
        end, number = text.find("\n", start) % (len(text) + 1), number + 1
        header_text, start = text[start:end], end + 1
        if header_text.strip().startswith("#"):
            comments.append(header_text.strip()[1:].strip())
            commented_out = number  # the last comment above the header: numpy.savetxt writes its header as one
        elif named is None and (excel := _EXCEL_SEPARATOR.fullmatch(header_text)):
            named = excel[1]
        elif header_text.strip():
            header = number
    if header is None:
        raise DataError([f"{name}: {'the file' if place == 'line' else place[:-5]} has no header and no rows (empty?)"])
    delimiter = delimiter or named or _delimiter(at, header, header_text)
    cells = _split(at, header, header_text, delimiter)
    names, header_units, header_notes, problems = read_header(name, at(header), cells, columns, ignore)
    problems = problems or column_problems(name, names, cells)
    # Not where the user left a column out; a header that names no column is more likely a title.
    missing = any(problem.startswith(f"{name}: missing") for problem in problems) and not set(ignore) & set(KNOWN_COLUMNS)
    problems += [f"({note}: is one the missing column? map it: --column NAME=HEADER, or columns={{NAME: HEADER}})"
                 for note in header_notes] * (missing and any(names))
    title = sum(map(bool, names)) < 2  # a header that names two schema columns is the header, not a title above it
    named_above = comments and sum(split_unit(cell.strip(' "'))[0] in KNOWN_COLUMNS
                                   for cell in re.split(r"[,;\t]", comments[-1])) >= 2
    problems += [f"(read as the header: {at(header)}, {header_text.strip()[:60]!r}; " + (
        f"the comment above it, {place} {commented_out}, {comments[-1][:60]!r}, names columns: is that the header? "
        "drop its '#'; numpy.savetxt writes one unless given comments=''" if named_above else
        "a title row above the header? start it with '#'") + ")"] * (missing and (named_above or title))
    body, first = text[start:], header + 1
    # A label can start with '#' (run #3: a note says so); a row of the header's cells whose first is '#' alone is one.
    among = [match for match in (_COMMENT.finditer(body) if "#" in body else ()) if match[1].lstrip(" ")[:1] != delimiter
             or len(_split(at, first + body.count("\n", 0, match.start()), match[0], delimiter)) != len(names)]
    commented = [f"{len(among)} line(s) below the header start with '#' and are left out as comments ({place} "
                 f"{', '.join(str(first + body.count(chr(10), 0, match.start())) for match in among[:5])}"
                 f"{', ...' * (len(among) > 5)}); quote a label that starts with '#' (\"#3\")"] * bool(among)
    comments += [match[1].strip() for match in among]
    spans = {match.start() for match in among}
    body = _COMMENT.sub(lambda match: "" if match.start() in spans else match[0], body) if among else body
    numeric = [k for k, column in enumerate(names) if column in NUMERIC_COLUMNS]
    below = re.search(rf"(?m)^.*[^\s\"{re.escape(delimiter)}].*$", body)  # the first below the header with a cell
    row = _split(at, units_line := first + body.count("\n", 0, below.start()), below[0], delimiter) if below else []
    cells = [(row[k], SI_UNITS[names[k]]) for k in numeric if k < len(row)]
    numbers = [cell for cell, si in cells if NUMBER.fullmatch(cell) or DECIMAL_COMMA.fullmatch(cell)]
    # A units row holds units: a pure number's "1" among them is its unit, not a value.
    if any(cell and cell not in numbers for cell, _ in cells) and all(
            cell == "1" and not si for cell, si in cells if cell in numbers):
        body = body[:below.start()] + body[below.end():]  # a units row, blanked: every row keeps its line
    else:
        row = None
    found, unit_problems = column_units(name, names, header_units, row, units)
    if row is not None and not unit_problems and (unit_problems := si_factors(name, found)[1]):
        unit_problems.append(f"(read as a row of units: {at(units_line)}, {below[0].strip()[:60]!r}; a row of "
                             "descriptions? start it with '#')")
    if problems + unit_problems:
        raise DataError(problems + unit_problems)
    data = re.search(r"(?m)^.*\S.*$", body)  # the first row that is not blank
    if data is None:
        raise DataError([f"{name}: the header is there but no data rows follow (an empty table)"] + commented)
    commas = any(DECIMAL_COMMA.fullmatch(cell) for cell in _split(at, first, data[0], delimiter))
    decimal = "," if delimiter != "," and commas else "."
    # Where commas are decimal (files separated by semicolons or tabs) 2.000 can be 2000: only another number says.
    if place == "line" and delimiter != "," and decimal == "." and (grouped := next(_POINT_CELL.finditer(body), 0)) \
            and all(THOUSANDS_BY_POINTS.fullmatch(match[1]) for match in _POINT_CELL.finditer(body)):
        raise DataError([f"{at(first + body.count(chr(10), 0, grouped.start()))}: {grouped[1]!r} has a thousands "
                         "separator or a decimal point, and no other number says which: write "
                         f"{grouped[1].replace('.', '')} for a thousands separator, or {grouped[1]}0 for a decimal point"])
    again = body.find(bare := header_text.strip())  # str.find, not a regex: it reads every row
    if again >= 0 and not body[body.rfind("\n", 0, again) + 1:again].strip() and not body[
            again + len(bare):body.find("\n", again) % (len(body) + 1)].strip():
        raise DataError([f"{at(first + body.count(chr(10), 0, again))}: the header again (runs one after another, each "
                         "with its header?): keep the first; start the others, and their rows of units, with '#'"])
    table, line = _rows(name, at, body, first, delimiter, names, numeric, decimal)
    if delimiter != "," and any(table[names[k]].dtype.kind == "U" for k in numeric):
        _decimal_commas(name, place, table, line, [names[k] for k in numeric])
    return validated(name, path, table, lambda row: f"{at(line[row])} (data row {row + 1})", line, nu_max=nu_max,
                     text=True, comments=tuple(comments), synthetic=False, units=found, sheet=place != "line",
                     notes=notes + header_notes + commented)


def _split(at, number, line, delimiter):
    """The cells of one line, as pandas reads them, stripped; a DataError for a quote left open."""
    import pandas
    try:
        frame = pandas.read_csv(io.StringIO(line), sep=delimiter, header=None, dtype=object, keep_default_na=False,
                                skipinitialspace=True, skip_blank_lines=False)
    except pandas.errors.ParserError:
        raise DataError([f"{at(number)}: a quote is not closed on its line (cells cannot span lines)"]) from None
    return [cell.strip() for cell in frame.iloc[0].tolist()]


def _delimiter(at, number, header):
    """The delimiter of the header line, or a DataError naming what separates its names instead."""
    splits = {char: _split(at, number, header, char) for char in DELIMITERS}
    found = [char for char in DELIMITERS if len(splits[char]) > 1]
    if len(found) > 1:  # a name's own comma ('T, °C'), or tabs that align the columns: the one that names columns
        named = {char: sum(split_unit(cell)[0] in KNOWN_COLUMNS for cell in splits[char]) for char in found}
        found = [char for char in found if named[char] == max(named.values())]
    if len(found) > 1 and "\t" in found:
        found.remove("\t")  # tabs beside commas or semicolons align the columns; cells are stripped of them
    if len(found) == 1:
        return found[0]
    # Else one name, or names joined by another separator ("N|mu|nu", "N mu nu"): one that splits off two names.
    content = _split(at, number, header, ",")[0]
    other = [char for char in dict.fromkeys(re.findall(r"[^\w\"]", content))
             if sum(part.strip(' "') in KNOWN_COLUMNS for part in content.split(char)) >= 2]
    if found or other:
        described = [{"\t": "tabs", " ": "spaces"}.get(char, repr(char)) for char in found or other[:1]]
        separated = f"both {' and '.join(described)}" if found else described[0]
        raise DataError([f"{at(number)}: the header is separated by {separated}; separate the columns by "
                         f"{'one of ' if found else ''}commas, semicolons or tabs"])
    return ","


def _read(body, delimiter, dtype, empty_is_nan, decimal="."):
    """pandas' reading of the rows, one per line, and the lines (from 1) it skipped as having too many cells."""
    import pandas
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", pandas.errors.ParserWarning)
        # Bytes: pandas reads a StringIO by copying it chunk by chunk, a tenth of a second per 10 MB.
        frame = pandas.read_csv(io.BytesIO(body.encode()), encoding="utf-8", sep=delimiter, header=None, dtype=dtype,
                                keep_default_na=False, na_values={k: [""] for k in empty_is_nan}, decimal=decimal,
                                skipinitialspace=True, skip_blank_lines=False, on_bad_lines="warn")
    text = "\n".join(str(warning.message) for warning in caught)
    return frame, {int(line): int(saw) for line, saw in re.findall(r"line (\d+): expected \d+ fields, saw (\d+)", text)}


def _rows(name, at, body, first, delimiter, names, numeric, decimal):
    """The rows of a body whose first line is ``first``: cells by column, and their lines. As float64 where the schema
    wants numbers, at pandas' speed; else read again as text under a header of its width, to locate why, and without
    the empty cells beyond that width (an export of a wider range than the table)."""
    import pandas
    lines, width = body.count("\n") + (not body.endswith("\n")), len(names)
    # Labels as categories (their cells repeat); a column left out as text, only to see which rows are empty.
    kinds = {k: np.float64 if k in numeric else object if names[k] is None else "category" for k in range(width)}
    try:
        frame, long = _read(body, delimiter, kinds, numeric, decimal)
    except (ValueError, pandas.errors.ParserError):
        frame = None
    if frame is not None and not long and any(names[frame.shape[1]:]):  # pandas takes its width from the first row
        raise DataError([f"{at(first - 1)}: the header has {width} cells, and no row more than {frame.shape[1]}: does "
                         f"a name hold the delimiter {delimiter!r} ('Temperature, C')? quote it, or take it out"])
    if frame is not None and not long and frame.shape[1] == width and len(frame) == lines:
        cells = [_stripped(frame[k]) if kinds[k] == "category" else frame[k].to_numpy() for k in range(width)]
    else:
        try:
            frame, long = _read(delimiter.join(['""'] * width) + "\n" + body, delimiter, "category", [])
        except pandas.errors.ParserError:
            frame = None
        if frame is None or len(frame) - 1 + len(long) != lines:
            for k, text in enumerate(body.split("\n")):  # a quoted cell runs on past its line: which one
                _split(at, first + k, text, delimiter)
            raise DataError([f"{name}: a quoted cell runs on past its line (cells cannot span lines)"])
        if long and (bare := re.sub(rf"(?m)(?:[ \t]*{re.escape(delimiter)}[ \t]*)+(?=\r?$)", "", body)) != body:
            return _rows(name, at, bare, first, delimiter, names, numeric, decimal)
        if long:
            raise DataError([f"{at(line + first - 2)}: {saw} cells, but the header names {width} columns"
                             for line, saw in sorted(long.items())] + [
                "(decimal commas (0,5) in a comma-separated file split every number in two: separate the columns by "
                "semicolons, or write decimal points)"] * (delimiter == "," and len(long) == lines))
        cells = [_stripped(frame[k].iloc[1:], names[k] in LABEL_COLUMNS) for k in range(width)]
    # Rows of bare separators and blank or comment lines are dropped.
    keep = np.flatnonzero(~np.logical_and.reduce([np.isnan(v) if v.dtype.kind == "f" else v == "" for v in cells]))
    line, table = np.arange(first, first + lines)[keep], {}
    for k, column in enumerate(names):
        values = cells[k][keep]
        if column == "" and (values != "").any():
            row = int(np.flatnonzero(values != "")[0])
            raise DataError([f"{at(line[row])}: column {k + 1} has no name in the header but holds "
                             f"{str(values[row])!r}; name it in the header, or delete the column"])
        if column:
            table[column] = values
    return table, line


def _stripped(column, labels=True):
    """A categorical column's text cells, stripped (as `label`s in a label column), a NumPy string array: each
    distinct text read once."""
    texts = np.asarray(column.cat.categories, dtype=str)
    return (np.array([label(text) for text in texts], dtype=str) if labels else np.char.strip(texts))[
        column.cat.codes.to_numpy()]


def _decimal_commas(name, place, table, line, numeric):
    """Decimal commas read as points where a file's numbers all use them; a DataError where some use points."""
    found = [next(((column, row) for column in numeric for row, cell in enumerate(table[column])
                   if pattern.fullmatch(cell)), None) for pattern in (DECIMAL_COMMA, _DECIMAL_POINT)]
    if None not in found:
        commas, points = (f"{place} {line[row]}, column '{column}': {str(table[column][row])!r}" for column, row in found)
        point = str(table[found[1][0]][found[1][1]])  # beside decimal commas 1.000 may be a thousand: both readings
        raise DataError([f"{name}: numbers with decimal commas ({commas}) and with decimal points ({points}) in one "
                         f"file; write every number with the same one" + f" ({point!r} is {point.replace('.', '')} if "
                         f"its point groups thousands, {point} if it is a decimal point)" * bool(
                             THOUSANDS_BY_POINTS.fullmatch(point))])
    for column in numeric if found[0] is not None else ():
        table[column] = np.array([cell.replace(",", ".") if DECIMAL_COMMA.fullmatch(cell) else cell
                                  for cell in table[column]], dtype=str)


def _spreadsheet(path, name, sheet, **options):
    """A spreadsheet's sheet, written row for row as the lines of a text file (numbers exact), read as one is."""
    import pandas
    try:
        book = pandas.ExcelFile(path, engine="calamine")  # python-calamine: pandas' engine for every format
    except ImportError:
        raise DataError([f"{name}: reading a spreadsheet needs python-calamine: pip install 'granjax[excel]' "
                         "(or pip install python-calamine)"]) from None
    except Exception as error:  # the engine's own error kinds, for a file that is no spreadsheet
        raise DataError([f"{name}: cannot be read as a spreadsheet ({type(error).__name__}: {error})"]) from None
    # By default the first sheet the workbook shows, not a chart: a hidden one holds what its author keeps out of view.
    shown = [meta.name for meta in book.book.sheets_metadata if meta.visible == type(meta.visible).Visible
             and meta.name in book.sheet_names]
    chosen = (shown or book.sheet_names)[0] if sheet is None else sheet
    others = [other for other in book.sheet_names if other != chosen] if sheet is None else []
    if chosen not in book.sheet_names:
        raise DataError([f"{name}: no sheet {sheet!r}; its sheets are {', '.join(map(repr, book.sheet_names))}"])
    try:
        grid = pandas.read_excel(book, sheet_name=chosen, header=None, dtype=object).to_numpy(dtype=object)
    except Exception as error:  # the engine's own error kinds, for a sheet whose part is not where the index says
        raise DataError([f"{name}: sheet {chosen!r} cannot be read ({type(error).__name__}: {error})"]) from None
    hidden, held = _hidden_rows(name, path, chosen), []
    # Tabs, beside which a text cell's decimal comma (0,5) reads as one; the numbers then take the text's commas.
    lines = io.StringIO()
    texts = [cell.strip() for cell in grid.ravel() if isinstance(cell, str)]
    commas = [text for text in texts if DECIMAL_COMMA.fullmatch(text) and not THOUSANDS.fullmatch(text)]
    point = "," if commas and not any(map(_DECIMAL_POINT.fullmatch, texts)) else "."
    if point == "." and (ambiguous := [text for text in texts if THOUSANDS.fullmatch(text)]):
        raise DataError([f"{name}, sheet {chosen!r}: the text cell {ambiguous[0]!r} has a thousands separator or a "
                         "decimal comma, and no other cell says which; enter it as a number"])
    for number, row in enumerate(grid, 1):
        # repr keeps every float exact; a whole number, a run id say, is shown as the sheet shows it (7, not 7.0).
        cells = ["" if pandas.isna(cell) else format_value(cell).replace(".", point) if isinstance(cell, numbers.Real)
                 and not isinstance(cell, bool) else " ".join(str(cell).splitlines()) for cell in row]  # TRUE: text, not 1
        while cells and cells[-1] == "":  # a row of empty cells is a blank line, as a text file has it
            cells.pop()
        # A text cell is data: one that starts with '#' is a comment only alone on its row.
        quoting = csv.QUOTE_ALL if cells and cells[0].lstrip().startswith("#") and any(cells[1:]) else csv.QUOTE_MINIMAL
        csv.writer(lines, delimiter="\t", lineterminator="\n", quoting=quoting).writerow(cells)
        # A hidden or filtered-out row is often a run the lab left out: fitting it, or not, would be a guess.
        if number in hidden and cells and (quoting == csv.QUOTE_ALL or not cells[0].lstrip().startswith("#")):
            held.append(str(number))
    if held:
        raise DataError([f"{name}, sheet {chosen!r}, row{'s' * (len(held) > 1)} {', '.join(held[:8])}"
                         f"{', ...' * (len(held) > 8)}: hidden (or filtered out), and holding data: granjax reads "
                         "what a sheet holds, not what it shows; show the rows to fit them, or delete them to leave "
                         "them out"])
    try:
        return _text(name, path, lines.getvalue(), [], place=f"sheet {chosen!r}, row", delimiter="\t", **options)
    except DataError as error:  # from the first sheet of several, perhaps the wrong one: the others named
        empty = any("empty cell" in problem for problem in error.problems)
        raise DataError(error.problems + [f"(read sheet {chosen!r}; the others are {', '.join(map(repr, others))}: "
                                          "--sheet or sheet= names one)"] * bool(others) + [
            "(as the reader gives them, a formula's error value (#DIV/0!, #N/A) and a formula never computed (a file "
            "that no spreadsheet program saved) read as empty cells)"] * empty) from None


def _hidden_rows(name, path, sheet):
    """The rows (from 1) that a sheet of an .xlsx, .xlsm or .ods hides (by hand, a filter or a zero height); none in
    an .xls. Elements are matched by their local names: Strict Open XML has namespaces of its own."""
    import posixpath
    import zipfile
    from xml.etree import ElementTree

    def local(key):
        return key.rpartition("}")[2]

    hidden, number = set(), 0
    if not zipfile.is_zipfile(path):
        return hidden
    with zipfile.ZipFile(path) as archive:
        parts = {part.lower(): part for part in archive.namelist()}  # Excel's part names ignore case
        if "content.xml" in parts:  # OpenDocument: rows may repeat, a run of them in one element
            content = archive.read(parts["content.xml"])
            rows = next((table.iter() for table in ElementTree.fromstring(content).iter() if local(table.tag) == "table"
                         and sheet in table.attrib.values()), ()) if b"visibility" in content else ()
            for row in (row for row in rows if local(row.tag) == "table-row"):
                attributes = {local(key): value for key, value in row.items()}
                repeated = int(attributes.get("number-rows-repeated", 1))
                if attributes.get("visibility", "visible") != "visible":
                    hidden.update(range(number + 1, number + 1 + min(repeated, 2**20)))
                number += repeated
            return hidden
        try:
            [key] = [value for element in ElementTree.fromstring(archive.read(parts["xl/workbook.xml"])).iter()
                     if local(element.tag) == "sheet" and element.get("name") == sheet
                     for attribute, value in element.items() if local(attribute) == "id"]
            target = next(element.get("Target") for element in ElementTree.fromstring(archive.read(
                parts["xl/_rels/workbook.xml.rels"])) if element.get("Id") == key)
            target = posixpath.normpath(target[1:] if target.startswith("/") else posixpath.join("xl", target))
            content = archive.read(parts[target.lower()])
        except (KeyError, ValueError, StopIteration, ElementTree.ParseError):
            raise DataError([f"{name}: the part of sheet {sheet!r} is not where the workbook's index says (a "
                             "damaged file? open it and save it again)"]) from None
    # The XML is parsed only where it may hide a row: most sheets hide none, and the engine has parsed it once already.
    for _, row in ElementTree.iterparse(io.BytesIO(content)) if re.search(rb"hidden|\bht\s*=\s*[\"']0*\.?0*[\"']",
                                                                          content) else ():
        if local(row.tag) == "row":
            number = int(row.get("r", number + 1))
            if row.get("hidden") in ("1", "true") or float(row.get("ht", 1)) == 0:
                hidden.add(number)
        row.clear()  # every element once read: a sheet of a million rows in little memory
    return hidden
