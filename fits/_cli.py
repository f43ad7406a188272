"""What the command lines in fits/ share: argument errors, the output folder, strict JSON, exit statuses.

Exit statuses, the same for every command here:
    0  a result to trust;
    3  the computation ran but gives no result to trust (a fit that did not converge, or
       whose parameters are not identifiable or sit on a bound the physics does not have; a
       sampler that did not mix).
       The output files are still written, with the reason;
    2  bad input (a file, a column, a value or an argument): a `UsageError`, granjax's
       `DataError` or `FitError`, reported on one line per problem, without a traceback,
       and nothing is written;
    1  a bug: any other exception, with its traceback. A figure that cannot be drawn is
       one too; the result files, written before any figure, are kept.

Every output file is written whole or not at all (`write_atomically`), the results as one set first
(`write_results`), then the figures.
"""

import argparse
import json
import os
import pathlib
import re
import sys
import tempfile
import traceback
import warnings

RESULT, UNTRUSTED, BAD_INPUT, BUG = 0, 3, 2, 1
EXIT_STATUSES = ("exit status: 0 for a result to trust; 3 for a computation that ran but gives no result "
                 "to trust (the outputs are written, with the reason); 2 for bad input (one line per problem, "
                 "nothing written); 1 for a bug in granjax (with its traceback; the results are kept when only "
                 "a figure failed)")


LAWS = ("barnocki-davis", "exponential")
"""granjax.fit.MODELS by name, here so that --help and argument errors need no JAX (a test keeps them equal)."""


class UsageError(Exception):
    """A bad argument: reported on one line, exit status 2."""


class Parser(argparse.ArgumentParser):
    """argparse's parser with --version, whose errors are `UsageError`s."""

    def __init__(self, **options):
        super().__init__(**options)
        self.add_argument("--version", action=_Version)

    def error(self, message):
        raise UsageError(message)


class _Version(argparse.Action):
    """--version: granjax's own ``__version__``, imported only when asked for (it imports JAX)."""

    def __init__(self, option_strings, dest, **options):
        super().__init__(option_strings, dest, nargs=0, help="print granjax's version and exit")

    def __call__(self, parser, namespace, values, option_string=None):
        import granjax

        print(f"{parser.prog} (granjax {granjax.__version__})")
        parser.exit()


def add_data_options(parser, default_data: pathlib.Path, default_out: pathlib.Path, data_help: str = "") -> None:
    """--data FILE, --column NAME=HEADER, --unit NAME=UNIT, --ignore, --encoding, --sheet and --out DIR, as every
    command here takes them."""
    parser.add_argument("--data", type=pathlib.Path, default=default_data,
                        help=f"data file (CSV, .xlsx or .ods) of mu against N{data_help} (schema: data/README.md); "
                             f"default {default_data.name} (synthetic)")
    parser.add_argument("--column", action="append", default=[], metavar="NAME=HEADER",
                        type=_assignment("--column", str, "N='Bagnold number'"),
                        help="read the file's column HEADER as the schema's column NAME, e.g. --column "
                             "N='Bagnold number' --column mu='stress ratio' (repeatable)")
    parser.add_argument("--unit", action="append", default=[], metavar="NAME=UNIT",
                        type=_assignment("--unit", str, "d=mm"),
                        help="the unit of the schema's column NAME in the file, read by pint, e.g. --unit d=mm "
                             "--unit viscosity='mPa s' (repeatable; for a column whose header, d [mm], or units row gives "
                             "none, and an error where it gives another; a column without one is in SI)")
    parser.add_argument("--ignore", action="append", default=[], metavar="HEADER",
                        help="leave the file's column HEADER out, though it looks like a schema name (repeatable)")
    parser.add_argument("--encoding", help="the text file's encoding (default: UTF-8, UTF-16 with a byte-order "
                                           "mark, else cp1252)")
    parser.add_argument("--sheet", help="the sheet of a spreadsheet (.xlsx, .ods) to read (default: the first not hidden)")
    parser.add_argument("--out", type=pathlib.Path, default=default_out, help="output folder, created if missing")


def add_run_options(parser, plot_help: str = "write no figures (and remove those an earlier run left in --out); "
                                              "matplotlib is not imported") -> None:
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


def check_nu_max(granjax, nu_max: float) -> None:
    """UsageError, naming --nu-max, where granjax.check_parameters refuses it."""
    try:
        granjax.check_parameters(nu_max=nu_max)
    except ValueError as error:
        raise UsageError(f"--nu-max: {error}") from None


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


def data_file(path: pathlib.Path, out: pathlib.Path, writes=(), argument: str = "--data") -> pathlib.Path:
    """``path`` checked as a data file that exists, and that is none of the files ``writes`` the command writes into
    the folder ``out``: the user's data are never overwritten by the results. Nor is a folder of ``out`` named as
    one of those files: no file could take its place, after the whole computation."""
    for name in writes:
        if (out / name).is_dir():
            raise UsageError(f"--out {out} holds a folder named {name}, a file this command writes there: rename "
                             "or move it, or give another --out")
    if path.is_dir():
        raise UsageError(f"{argument} {path} is a folder, not a CSV file")
    if not path.exists():
        raise UsageError(f"{argument} {path}: no such file")
    if any(path.resolve() == (out / name).resolve() for name in writes):
        raise UsageError(f"{argument} {path} is a file this command writes in --out {out}: its results would "
                         "replace the data; give another --out")
    return path


def _written_beside(path: pathlib.Path, write, mode: str | None) -> pathlib.Path:
    """``write`` into a temporary file beside ``path`` (`write_atomically`), whole and on disk; returns its path.

    Its name keeps ``path``'s suffix, so that a writer that takes its format from the name (a figure) writes it.
    """
    path = pathlib.Path(path)
    handle = tempfile.NamedTemporaryFile(mode or "wb", dir=path.parent, prefix=f".{path.name}.",
                                         suffix=f".part{path.suffix}", delete=False,
                                         **({"encoding": "utf-8", "newline": ""} if "b" not in (mode or "b") else {}))
    try:
        # mkstemp makes the file private (0o600); the result is an ordinary file, as open() would make it.
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(handle.name, 0o666 & ~umask)
        with handle:
            if mode is not None:
                write(handle)
                handle.flush()
                os.fsync(handle.fileno())
        if mode is None:
            write(pathlib.Path(handle.name))
    except BaseException:
        pathlib.Path(handle.name).unlink(missing_ok=True)
        raise
    return pathlib.Path(handle.name)


def write_atomically(path: pathlib.Path, write, mode: str | None = "w") -> None:
    """Call ``write(handle)`` on a temporary file beside ``path``, then put it in ``path``'s place; with ``mode``
    None, ``write(temporary path)``, for writers that take only a path (ArviZ's netCDF, a figure).

    ``os.replace`` within one folder is atomic: a crash or a kill at any moment leaves the old
    file or the new one whole at ``path``, never a cut one (the temporary file is removed
    unless the process is killed outright).
    """
    os.replace(_written_beside(path, write, mode), path)


def write_results(out: pathlib.Path, files: dict, figures, announce: bool) -> None:
    """This run's result ``files`` {name: (write, mode)} (as `write_atomically` takes them) put in ``out`` as one
    set, and the ``figures`` an earlier run left there removed (`remove_figures`, named where ``announce``).

    Each file is first written whole beside its place; only then are the earlier run's figures removed and
    every file put in its place, one ``os.replace`` after another. A run stopped at any moment (a kill, a
    crash) leaves each file old or new and whole, the earlier run's results or this run's (but within the
    instant of those renames), and never one run's figures beside another run's results: this run's figures
    are drawn after (`draw_figures`).
    """
    written = []
    try:
        for name, (write, mode) in files.items():
            written.append((_written_beside(out / name, write, mode), out / name))
    except BaseException:
        for temporary, _ in written:
            temporary.unlink(missing_ok=True)
        raise
    remove_figures(out, figures, announce)
    for temporary, path in written:
        os.replace(temporary, path)


def json_file(record: dict):
    """(write, mode) of a record as strict JSON (null, never NaN or Infinity; `granjax.fit.json_ready`),
    indented, for `write_atomically` and `write_results`."""
    from granjax.fit import json_ready

    def write(handle):
        json.dump(json_ready(record), handle, indent=1, allow_nan=False)
        handle.write("\n")

    return write, "w"


def write_json(path: pathlib.Path, record: dict) -> None:
    """A record as strict JSON (`json_file`), written atomically (`write_atomically`)."""
    write_atomically(path, *json_file(record))


def table_file(frame):
    """(write, mode) of a pandas DataFrame as CSV, empty cells where a value is missing, for `write_results`.

    Arrow's CSV writer, not ``DataFrame.to_csv``: both write each float in its shortest form that reads back
    to the same bits, but pandas formats them one by one in Python, which a million-point table (ten million
    numbers) would make the slowest part of a command.
    """
    import pyarrow
    import pyarrow.csv

    table = pyarrow.Table.from_pandas(frame, preserve_index=False)
    return (lambda handle: pyarrow.csv.write_csv(table, handle)), "wb"


def timings_line(recorded: dict, after: dict, started: float) -> str:
    """The printed timings: those of the result file (``recorded``, up to its writing), then what came ``after`` it
    (tables, figures), and the whole command since ``started``."""
    import time

    line = "timings (s): " + ", ".join(f"{key} {value:.3f}" for key, value in recorded.items())
    if after:
        line += "; after the results: " + ", ".join(f"{key} {value:.3f}" for key, value in after.items())
    return line + f"; in all {time.perf_counter() - started:.3f}"


def figure_grid(dataset):
    """The N along which the figures draw their curves: the data's range widened by 3 each way, and at least the
    paper's Fig. 2 range 1 to 1e5."""
    import numpy as np

    largest = float(dataset.N.max())
    # Widened by 3 only where that stays a float64 (N up to its largest finite value is valid input).
    high = largest * 3 if largest < np.finfo(np.float64).max / 3 else largest
    return np.geomspace(min(1.0, dataset.N.min() / 3), max(1e5, high), 300)


def draw_figures(program: str, figures: dict, out: pathlib.Path, record=None) -> list:
    """Draw each figure {file name: function of (`granjax.plot`, its path)} into ``out``; returns the names of
    those written.

    A figure that cannot be drawn is a bug of granjax (the data were checked when they were
    read, and the results are already written): its traceback and name go to stderr, the other
    figures are still drawn, and the command exits with status 1 (`BUG`) when one is missing;
    so too where granjax.plot (matplotlib) cannot be imported, once for every figure.
    ``record``, (path, record) of the result file written before: its ``exit_status`` then says 1 too.
    """
    written = []
    try:
        from granjax import plot
    except Exception:
        traceback.print_exc()
        plot = None
    for name, draw in figures.items():
        try:
            if plot is None:
                raise ImportError("granjax.plot could not be imported (the traceback above)")
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                # Drawn beside its place, then moved there: a kill while it is drawn leaves no cut PNG.
                write_atomically(out / name, lambda path: draw(plot, path), mode=None)
            missing_glyphs(name, caught)
        except Exception:
            if plot is not None:
                traceback.print_exc()
            print(f"{program}: error: the figure {name} could not be drawn (a bug in granjax; the results "
                  "are written)", file=sys.stderr)
        else:
            written.append(name)
    if record is not None and len(written) < len(figures):
        path, values = record
        write_json(path, {**values, "exit_status": BUG})
    return written


_MISSING_GLYPH = re.compile(r"Glyph (\d+) \(.*\) missing from font\(s\) .*")


def missing_glyphs(name, caught) -> None:
    """One line for the characters of a figure that no installed font has (matplotlib warns once per glyph drawn, in
    words that name neither the figure nor the remedy); other warnings go on as they came."""
    missing = {}
    for warning in caught:
        if match := _MISSING_GLYPH.fullmatch(str(warning.message)):
            missing[chr(int(match[1]))] = None
        else:
            warnings.warn_explicit(warning.message, warning.category, warning.filename, warning.lineno)
    if missing:
        shown = ", ".join(f"{char} (U+{ord(char):04X})" for char in missing)
        print(f"WARNING: {name}: no installed font has {shown}, which a label or a name holds: drawn as a box; install "
              "a font that has it (Noto Sans CJK, for Chinese, Japanese and Korean), and the figures take it",
              file=sys.stderr)


def remove_figures(out: pathlib.Path, names, announce: bool = True) -> None:
    """Remove the command's own figures ``names`` that an earlier run left in ``out``: beside this run's results
    they would show another run's. Where ``announce`` (the run draws none of them: --no-plot), say so."""
    removed = [name for name in names if (out / name).is_file()]
    for name in removed:
        (out / name).unlink()
    if removed and announce:
        print(f"removed {', '.join(removed)} from {out}: an earlier run's figures, which this run does not draw")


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
    """Run a command as its own process: `main` (``run``, ``program``), then exit with its status."""
    sys.stdout, sys.stderr = _ReaderMayLeave(sys.stdout), _ReaderMayLeave(sys.stderr)
    sys.exit(main(run, program))


class _ReaderMayLeave:
    """A standard stream whose reader may go before the command ends (``fit_bagnold.py | head``): its output then
    goes to os.devnull, and the command goes on to write its results and exits with its own status, where a
    BrokenPipeError would have stopped it as a bug."""

    def __init__(self, stream):
        self.stream = stream

    def write(self, text):
        return self._guarded(self.stream.write, text)

    def flush(self):
        return self._guarded(self.stream.flush)

    def _guarded(self, call, *arguments):
        try:
            return call(*arguments)
        except BrokenPipeError:
            # The file descriptor itself, so that the interpreter's flush at exit finds a reader too.
            os.dup2(os.open(os.devnull, os.O_WRONLY), self.stream.fileno())
            return call(*arguments)

    def __getattr__(self, name):
        return getattr(self.stream, name)


def main(run, program: str) -> int:
    """Run ``run()``: bad input (`UsageError`, `DataError`, `FitError`) is one line on stderr and exit status 2;
    any other exception is a bug of granjax, reported with its traceback, exit status 1."""
    try:
        return run()
    except UsageError as error:
        print(f"{program}: error: {error}", file=sys.stderr)
        return BAD_INPUT
    except Exception as error:
        if isinstance(error, _bad_input()):
            print(f"{program}: error: {error}", file=sys.stderr)
            return BAD_INPUT
        traceback.print_exc()
        print(f"{program}: error: the command failed (a bug in granjax, not in the input: please report it "
              "with the traceback above)", file=sys.stderr)
        return BUG


def _bad_input() -> tuple:
    """granjax's DataError and FitError, of the modules imported so far: an error of either was raised by one of
    them, and --help or an argument error needs no JAX."""
    kinds = (("granjax.data", "DataError"), ("granjax.fit", "FitError"))
    return tuple(getattr(sys.modules[module], name) for module, name in kinds if module in sys.modules)
