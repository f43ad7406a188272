"""Fit eps and a of Berzi's kinetic theory to stress ratio against Bagnold number.

    python fits/fit_bagnold.py [--data CSV] [--out DIR] [--optimizer lbfgs|adam]
                               [--start eps,a] [--no-plot] [--no-cache]

Reads a data set (default: the bundled SYNTHETIC set data/synthetic_bagnold.csv), fits
(eps, a) by weighted least squares with optax, and writes to --out (default fits/results/):
fit.json, and unless --no-plot figure2.png, convergence.png and sensitivities.png. Files of
other names in --out are left alone; these four are replaced. A compact report goes to
stdout. Bad files and arguments exit with status 2 and a message, without a traceback.

JAX's persistent compilation cache (in $GRANJAX_CACHE_DIR, default ~/.cache/granjax/jax)
makes the second and later runs start faster; --no-cache turns it off.
"""

import time

_started = time.perf_counter()

import argparse  # noqa: E402
import json  # noqa: E402
import os  # noqa: E402
import pathlib  # noqa: E402
import sys  # noqa: E402
import warnings  # noqa: E402

HERE = pathlib.Path(__file__).resolve().parent
DEFAULT_DATA = HERE.parent / "data" / "synthetic_bagnold.csv"
DEFAULT_OUT = HERE / "results"
OUTPUTS = ("fit.json", "figure2.png", "convergence.png", "sensitivities.png")


class UsageError(Exception):
    """A bad argument: reported on one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise UsageError(message)


def parse_arguments(argv):
    parser = _Parser(prog="fit_bagnold.py", description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=pathlib.Path, default=DEFAULT_DATA,
                        help=f"CSV of mu against N (schema: data/README.md); default {DEFAULT_DATA.name} (synthetic)")
    parser.add_argument("--out", type=pathlib.Path, default=DEFAULT_OUT, help="output folder, created if missing")
    parser.add_argument("--optimizer", choices=("lbfgs", "adam"), default="lbfgs",
                        help="optax.lbfgs with zoom line search (default), or Adam gradient descent")
    parser.add_argument("--start", type=_start, default=None, metavar="EPS,A",
                        help="starting values, e.g. 0.9,1 (the default), eps in (0, 1), a > 0")
    parser.add_argument("--no-plot", action="store_true", help="write no figures; matplotlib is not imported")
    parser.add_argument("--no-cache", action="store_true", help="do not use JAX's persistent compilation cache")
    parser.add_argument("--nu-max", type=float, default=0.74, help="maximum packing concentration (default 0.74)")
    return parser.parse_args(argv)


def _start(text):
    parts = text.split(",")
    try:
        values = tuple(float(part) for part in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--start must be two numbers eps,a (e.g. 0.9,1), not {text!r}") from None
    if len(values) != 2:
        raise argparse.ArgumentTypeError(f"--start must be two numbers eps,a (e.g. 0.9,1), not {text!r}")
    return values


def _enable_compilation_cache(jax):
    directory = pathlib.Path(os.environ.get("GRANJAX_CACHE_DIR", pathlib.Path.home() / ".cache" / "granjax" / "jax"))
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError:
        return  # an unwritable cache only costs time
    jax.config.update("jax_compilation_cache_dir", str(directory))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)


def run(argv=None) -> int:
    args = parse_arguments(argv)
    if args.out.exists() and not args.out.is_dir():
        raise UsageError(f"--out {args.out} exists and is not a folder")

    import jax

    jax.config.update("jax_enable_x64", True)
    if not args.no_cache:
        _enable_compilation_cache(jax)
    import granjax
    from granjax import data as datasets
    from granjax import fit as fitting

    imported = time.perf_counter()
    granjax.check_parameters(nu_max=args.nu_max)
    dataset = datasets.load(args.data, nu_max=args.nu_max)
    loaded = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", RuntimeWarning)
        result = fitting.fit(dataset, optimizer=args.optimizer, start=args.start)
    sensitivity_timer = time.perf_counter()
    sensitivity = fitting.sensitivities(result, dataset)
    finished = time.perf_counter()

    timings = {
        "import": imported - _started,
        "load": loaded - imported,
        "compile": result.timings["compile"],
        "fit": result.timings["fit"],
        "intervals": result.timings.get("intervals", 0.0),
        "sensitivities": finished - sensitivity_timer,
        "total": finished - _started,
    }
    record = dict(result.summary(), data=str(args.data), synthetic=dataset.synthetic, timings=timings,
                  sensitivities=sensitivity, granjax_version=granjax.__version__,
                  provenance=list(dataset.comments))
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "fit.json").write_text(json.dumps(record, indent=1, allow_nan=True) + "\n")

    print(f"data: {args.data} ({len(dataset)} points){'  [SYNTHETIC - not measurements]' if dataset.synthetic else ''}")
    print(result.report(synthetic=dataset.synthetic))
    print("timings (s): " + ", ".join(f"{key} {value:.3f}" for key, value in timings.items()))
    for warning in caught:
        print(f"WARNING: {warning.message}", file=sys.stderr)

    if not args.no_plot:
        from granjax import plot

        others = {name: fitting.fit(dataset, optimizer=name, start=args.start, intervals=False)
                  for name in ("lbfgs", "adam") if name != args.optimizer}
        plot.figure2(dataset, result, args.out / "figure2.png")
        plot.convergence({args.optimizer: result, **others}, args.out / "convergence.png")
        plot.sensitivities(sensitivity, dataset, args.out / "sensitivities.png")
    print(f"wrote {', '.join(name for name in OUTPUTS if not (args.no_plot and name.endswith('.png')))} to {args.out}")
    return 0


def main(argv=None) -> int:
    try:
        return run(argv)
    except UsageError as error:
        print(f"fit_bagnold.py: error: {error}", file=sys.stderr)
    except FileNotFoundError as error:
        print(f"fit_bagnold.py: error: no such file: {error.filename}", file=sys.stderr)
    except (ValueError, OSError) as error:  # DataError and FitError are ValueErrors
        print(f"fit_bagnold.py: error: {error}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
