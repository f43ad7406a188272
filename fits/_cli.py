"""What the command lines in fits/ share: argument errors, the output folder, strict JSON, exit statuses.

Exit statuses, the same for every command here:
    0  a result to trust;
    3  the computation ran but gives no result to trust (a fit that did not converge, or
       whose parameters are not identifiable or sit on a bound; a sampler that did not mix).
       The output files are still written, with the reason;
    2  bad input (a file, a column, a value or an argument), reported on one line per
       problem, without a traceback, and nothing is written.
"""

import argparse
import json
import math
import os
import pathlib
import re
import sys

import numpy as np

RESULT, UNTRUSTED, BAD_INPUT = 0, 3, 2
EXIT_STATUSES = ("exit status: 0 for a result to trust; 3 for a computation that ran but gives no result "
                 "to trust (the outputs are written, with the reason); 2 for bad input (one line per problem, "
                 "nothing written)")


LAWS = ("barnocki-davis", "exponential")
"""granjax.fit.MODELS by name, here so that --help and argument errors need no JAX (a test keeps them equal)."""


class UsageError(Exception):
    """A bad argument: reported on one line, exit status 2."""


class Parser(argparse.ArgumentParser):
    def error(self, message):
        raise UsageError(message)


def add_data_options(parser, default_data: pathlib.Path, default_out: pathlib.Path, data_help: str = "") -> None:
    """--data FILE, --column NAME=HEADER, --unit NAME=UNIT, --ignore, --encoding, --sheet and --out DIR, as every
    command here takes them."""
    parser.add_argument("--data", type=pathlib.Path, default=default_data,
                        help=f"CSV of mu against N{data_help} (schema: data/README.md); default {default_data.name} "
                             "(synthetic)")
    parser.add_argument("--column", action="append", default=[], metavar="NAME=HEADER",
                        type=_assignment("--column", str, "N='Bagnold number'"),
                        help="read the file's column HEADER as the schema's column NAME, e.g. --column "
                             "N='Bagnold number' --column mu='stress ratio' (repeatable)")
    parser.add_argument("--unit", action="append", default=[], metavar="NAME=UNIT",
                        type=_assignment("--unit", str, "d=mm"),
                        help="the unit of the schema's column NAME in the file, read by pint, e.g. --unit d=mm "
                             "--unit viscosity='mPa s' (repeatable; over a unit in the header, d [mm], or in a "
                             "units row; a column without one is in SI)")
    parser.add_argument("--ignore", action="append", default=[], metavar="HEADER",
                        help="leave the file's column HEADER out, though it looks like a schema name (repeatable)")
    parser.add_argument("--encoding", help="the text file's encoding (default: UTF-8, UTF-16 with a byte-order "
                                           "mark, else cp1252)")
    parser.add_argument("--sheet", help="the sheet of a spreadsheet (.xlsx, .ods) to read (default: the first)")
    parser.add_argument("--out", type=pathlib.Path, default=default_out, help="output folder, created if missing")


def add_run_options(parser, plot_help: str = "write no figures; matplotlib is not imported") -> None:
    """--nu-max, --no-plot and --no-cache, as every command here takes them."""
    parser.add_argument("--nu-max", type=float, default=0.74, help="maximum packing concentration (default 0.74)")
    parser.add_argument("--no-plot", action="store_true", help=plot_help)
    parser.add_argument("--no-cache", action="store_true", help="do not use JAX's persistent compilation cache")


def add_model_options(parser, law=True, per_help=None) -> None:
    """--law (unless ``law`` is false), --fix NAME=VALUE and --per NAME=COLUMN: which closure, and how its
    parameters are fitted."""
    if law:
        parser.add_argument("--law", choices=LAWS, default=LAWS[0],
                            help="restitution law: barnocki-davis (the paper's Eq. 7, default) or exponential "
                                 "(e = eps exp(-a/St))")
    parser.add_argument("--fix", action="append", default=[], type=_assignment("--fix", float, "eps=0.95"),
                        metavar="NAME=VALUE",
                        help="hold a parameter fixed, e.g. --fix eps=0.95 (repeatable)")
    parser.add_argument("--per", action="append", default=[], type=_assignment("--per", str, "a=fluid"),
                        metavar="NAME=COLUMN",
                        help=per_help or "fit one value of a parameter per label of a column (series, fluid or "
                                         "source), e.g. --per a=fluid; the others are shared (repeatable)")


def _assignment(option, kind, example):
    def parse(text):
        name, equals, value = text.partition("=")
        if not equals or not name.strip() or not value.strip():
            raise argparse.ArgumentTypeError(f"{option} takes NAME=VALUE, e.g. {option} {example}; not {text!r}")
        try:
            return name.strip(), kind(value.strip())
        except ValueError:
            raise argparse.ArgumentTypeError(f"{option} {text}: {value.strip()!r} is not a number") from None

    return parse


def assignments(option, pairs) -> dict:
    """{name: value} of repeated NAME=VALUE options; UsageError for a name given twice with two values."""
    seen = {}
    for name, value in pairs:
        if name in seen and seen[name] != value:
            raise UsageError(f"{option} {name} given twice ({seen[name]} and {value})")
        seen[name] = value
    return seen


def load_data(args):
    """The data set of --data and its options (granjax.data.load; DataError for bad data); what reading did is
    printed, one line each: notes to stdout, plausibility warnings to stderr."""
    from granjax import data

    dataset = data.load(args.data, nu_max=args.nu_max, columns=assignments("--column", args.column),
                        units=assignments("--unit", args.unit), ignore=args.ignore, encoding=args.encoding,
                        sheet=args.sheet)
    for note in dataset.notes:
        print(f"data: {note}")
    for warning in dataset.warnings:
        print(f"WARNING: data: {warning}", file=sys.stderr)
    return dataset


def model_options(args) -> dict:
    """The keyword arguments of granjax.fit.fit (and Problem) that --law, --fix and --per ask for."""
    from granjax import fit as fitting

    return {"model": fitting.MODELS[args.law], "fix": assignments("--fix", args.fix),
            "per": assignments("--per", args.per)}


def check_writable(path: pathlib.Path, argument: str = "--out") -> None:
    """Before any work: UsageError if ``path`` could not be created or written (nothing is created)."""
    if path.exists():
        if not path.is_dir():
            raise UsageError(f"{argument} {path} exists and is not a folder")
        if not os.access(path, os.W_OK | os.X_OK):
            raise UsageError(f"{argument} {path} is not writable")
        return
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise UsageError(f"{argument} {path} cannot be created: {parent} is a file, not a folder")
            if not os.access(parent, os.W_OK | os.X_OK):
                raise UsageError(f"{argument} {path} cannot be created: {parent} is not writable")
            return


def data_file(path: pathlib.Path, argument: str = "--data") -> pathlib.Path:
    if path.is_dir():
        raise UsageError(f"{argument} {path} is a folder, not a CSV file")
    if not path.exists():
        raise UsageError(f"{argument} {path}: no such file")
    return path


class _Numbers(list):
    """A 1-D array of finite floats as a list: `write_json` writes it on one line, by json's C encoder."""


class Records:
    """Flat records given by their columns {key: list of numbers, strings and None, one per record}:
    `write_json` writes one record a line, and `plain` passes them as they are (the one who builds them makes
    them JSON-ready).

    Each column goes through json's C encoder at once and is split into its values' texts; a
    line is then one %-format of them. A million records built as dicts and encoded one by one
    took 3 s more, most of it the dicts.
    """

    def __init__(self, columns: dict):
        self.columns = dict(columns)
        if len({len(values) for values in self.columns.values()}) > 1:
            raise ValueError("Records: columns of different lengths")

    def __len__(self):
        return len(next(iter(self.columns.values()), ()))

    def rows(self) -> list:
        """The records as dicts, in order."""
        return [dict(zip(self.columns, row)) for row in zip(*self.columns.values())]

    def lines(self) -> list:
        """Each record's JSON text, the same as json.dumps gives for its dict."""
        template = "{" + ", ".join(json.dumps(key).replace("%", "%%") + ": %s" for key in self.columns) + "}"
        return [template % row for row in zip(*(_value_texts(values) for values in self.columns.values()))]


def _value_texts(values: list) -> list:
    """The JSON text of each value, by one call of the C encoder where the column's texts split apart at ", "
    (numbers and null always do; a string that holds ", " is encoded on its own)."""
    if not values:
        return []
    texts = json.dumps(values, allow_nan=False)[1:-1].split(", ")
    return texts if len(texts) == len(values) else [json.dumps(value, allow_nan=False) for value in values]


def plain(value):
    """A JSON-ready copy of ``value``: arrays to lists, NumPy scalars to numbers, NaN and inf to null."""
    if isinstance(value, Records):
        return value
    if isinstance(value, dict):
        return {str(key): plain(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(item) for item in value]
    if isinstance(value, np.ndarray):
        if value.ndim == 1 and value.dtype.kind == "f" and np.isfinite(value).all():
            # A million points' floats: one conversion, not a Python call per number.
            return _Numbers(value.tolist())
        return plain(value.tolist())
    if isinstance(value, (np.floating, float)):
        value = float(value)
        return value if math.isfinite(value) else None
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


def write_json(path: pathlib.Path, record: dict) -> None:
    """Strict JSON (null, never NaN or Infinity), indented, with each array of numbers on one line.

    json indents by a Python loop per value; the arrays go through its C encoder instead, each
    in place of a token (a data set of a million points writes in seconds, not tens of them).
    """
    import uuid

    arrays, mark = [], uuid.uuid4().hex

    def tokens(value):
        if isinstance(value, _Numbers):
            arrays.append(json.dumps(value, allow_nan=False))
            return f"{mark}{len(arrays) - 1}"
        if isinstance(value, Records):
            arrays.append("[\n  " + ",\n  ".join(value.lines()) + "\n ]" if len(value) else "[]")
            return f"{mark}{len(arrays) - 1}"
        if isinstance(value, dict):
            return {key: tokens(item) for key, item in value.items()}
        if isinstance(value, list):
            return [tokens(item) for item in value]
        return value

    text = json.dumps(tokens(plain(record)), indent=1, allow_nan=False)
    text = re.sub(f'"{mark}(\\d+)"', lambda match: arrays[int(match.group(1))], text)
    path.write_text(text + "\n")


def enable_compilation_cache(jax) -> None:
    """JAX's persistent compilation cache in $GRANJAX_CACHE_DIR (default ~/.cache/granjax/jax)."""
    directory = pathlib.Path(os.environ.get("GRANJAX_CACHE_DIR", pathlib.Path.home() / ".cache" / "granjax" / "jax"))
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError:
        return  # an unwritable cache only costs time
    jax.config.update("jax_compilation_cache_dir", str(directory))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)


def command(run, program: str) -> None:
    """Run a command as its own process: `main` (``run``, ``program``), then exit with its status.

    Python's cyclic garbage collector is off for the whole process. Importing JAX leaves about
    a million objects, and each of the collector's full passes walks every one of them: in the
    default fit, 0.3 s of a 2.3 s run (timed by gc.callbacks). A command lives seconds and makes
    little cyclic garbage (its peak memory grows by about 1 %, 4-6 MB, in the default fit and
    the default posterior), and what it makes dies with the process. The interpreter's
    final collections run even with the collector off, and took another 0.4 s: ``gc.freeze``
    moves every object out of their reach (atexit handlers, flushing and closing still run).
    Only for a process that ends here: a test's process keeps its collector.
    """
    import gc

    gc.disable()
    status = main(run, program)
    gc.freeze()
    sys.exit(status)


def main(run, program: str) -> int:
    """Run ``run()`` and turn bad input into one line on stderr and exit status 2."""
    try:
        return run()
    except UsageError as error:
        print(f"{program}: error: {error}", file=sys.stderr)
    except FileNotFoundError as error:
        print(f"{program}: error: no such file: {error.filename}", file=sys.stderr)
    except (ValueError, OSError) as error:  # DataError and FitError are ValueErrors
        print(f"{program}: error: {error}", file=sys.stderr)
    return BAD_INPUT
