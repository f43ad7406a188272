"""Fit eps and a of Berzi's kinetic theory to stress ratio against Bagnold number.

    python fits/fit_bagnold.py [--data CSV] [--column NAME=HEADER] [--out DIR]
                               [--law barnocki-davis|exponential] [--fix NAME=VALUE] [--per NAME=COLUMN] [--optimizer lbfgs|adam]
                               [--start eps,a] [--nu-max 0.74] [--no-plot] [--no-cache] [--version]

Reads a data set (default: the bundled SYNTHETIC set data/synthetic_bagnold.csv), finds the
global minimum of chi^2 over (eps, a) (a scan, then optax from the best points), and
writes to --out (default fits/results/), first the results: fit.json (the summary,
`granjax.fit.FitResult.to_dict`), points.csv (one row per data point: the data, the model
there with its standard error, the residual, d mu/d theta, the labels) and curves.csv (each
drawn curve with its 95 % band, one row per N); then, unless --no-plot, figure2.png,
convergence.png and sensitivities.png. Each file is written whole or not at all; files of
other names in --out are left alone. A compact report goes to stdout.

Exit status: 0 for a result to trust (an optimum on a physical bound, eps = 1, is one: it is
reported at the bound, with a note); 3 for a fit that ran but gives no result to trust
(not converged, not identifiable, or a parameter on a bound the physics does not have, such
as a -> 0 or a -> infinity; the results are still
written, with the reason, and the message names the likely cause: the start or the data); 2
for bad input (one line per problem, no traceback, nothing written); 1 for a bug (a
traceback; where only a figure failed, the results are written and the message names it).

JAX's persistent compilation cache (in $GRANJAX_CACHE_DIR, default ~/.cache/granjax/jax)
makes the second and later runs start faster; --no-cache turns it off.
"""

import time

_started = time.perf_counter()

import argparse  # noqa: E402
import pathlib  # noqa: E402
import sys  # noqa: E402
import warnings  # noqa: E402

import _cli  # noqa: E402

HERE = pathlib.Path(__file__).resolve().parent
DEFAULT_DATA = HERE.parent / "data" / "synthetic_bagnold.csv"
DEFAULT_OUT = HERE / "results"
RESULTS = ("fit.json", "points.csv", "curves.csv")
FIGURES = ("figure2.png", "convergence.png", "sensitivities.png")
PAPER = {"eps": 0.95, "a": 5.0, "nu": (0.40, 0.56)}
"""The theory lines of the paper's Fig. 2."""


def parse_arguments(argv):
    parser = _cli.Parser(prog="fit_bagnold.py", description=__doc__.split("\n\n")[0],
                         epilog=_cli.EXIT_STATUSES)
    _cli.add_data_options(parser, DEFAULT_DATA, DEFAULT_OUT)
    _cli.add_model_options(parser)
    parser.add_argument("--optimizer", choices=("lbfgs", "adam"), default="lbfgs",
                        help="optax's L-BFGS with a batched line search (default), or Adam")
    parser.add_argument("--start", type=_start, default=None, metavar="EPS,A",
                        help="starting values, e.g. 0.9,1 (the default), eps in (0, 1), a > 0 (a fixed "
                             "parameter ignores its value; a per-label one starts every label there); the scan "
                             "makes the result independent of it")
    _cli.add_run_options(parser)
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


def run(argv=None) -> int:
    args = parse_arguments(argv)
    _cli.check_writable(args.out)
    _cli.data_file(args.data, args.out, RESULTS + FIGURES)
    return fit_and_report(args)


def fit_and_report(args) -> int:
    import jax

    jax.config.update("jax_enable_x64", True)
    if not args.no_cache:
        _cli.enable_compilation_cache(jax)
    import granjax
    from granjax import fit as fitting

    imported = time.perf_counter()
    _cli.check_nu_max(granjax, args.nu_max)
    dataset = _cli.load_data(args)
    loaded = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", RuntimeWarning)
        options = _cli.model_options(args)
        start = None if args.start is None else {
            name: value for name, value in zip(options["model"].names, args.start) if name not in options["fix"]}
        result = fitting.fit(dataset, optimizer=args.optimizer, start=start, **options)
    fitted = time.perf_counter()
    sensitivity, paper, limits, bands = _shown(fitting, result, _cli.figure_grid(dataset))
    computed = time.perf_counter()

    status = _cli.RESULT if result.trusted else _cli.UNTRUSTED
    timings = {
        "import": imported - _started,
        "load": loaded - imported,
        "compile": result.search.timings["compile"],
        "scan": result.search.timings["scan"],
        "fit": result.search.timings["fit"],
        "intervals": result.search.timings.get("intervals", 0.0),
        "sensitivities": computed - fitted,
        "total": computed - _started,
    }
    args.out.mkdir(parents=True, exist_ok=True)
    summary = record(result, dataset, args, timings, status, granjax)
    _cli.write_results(args.out, {
        "fit.json": _cli.json_file(summary),
        "points.csv": _cli.table_file(points_table(fitting, result, sensitivity, dataset)),
        "curves.csv": _cli.table_file(curves_table(sensitivity.curves, bands, paper, result.per)),
    }, FIGURES, announce=args.no_plot)
    after = {"tables": time.perf_counter() - computed}

    written = list(RESULTS)
    if not args.no_plot:
        drawn = time.perf_counter()
        figures = {
            "figure2.png": lambda plot, path: plot.figure2(dataset, result, sensitivity, path, paper=paper,
                                                           limits=limits, bands=bands),
            "convergence.png": lambda plot, path: plot.convergence(result, path, data=dataset),
            "sensitivities.png": lambda plot, path: plot.sensitivities(sensitivity, dataset, path, result=result),
        }
        shown = _cli.draw_figures("fit_bagnold.py", figures, args.out, (args.out / "fit.json", summary))
        written += shown
        after["plot"] = time.perf_counter() - drawn

    synthetic = "  [SYNTHETIC - not measurements]" if dataset.synthetic else ""
    print(f"data: {args.data} ({len(dataset)} points){synthetic}")
    print(result.report(synthetic=dataset.synthetic))
    print(_cli.timings_line(timings, after, _started))
    for warning in caught:
        print(f"WARNING: {warning.message}", file=sys.stderr)
    for line in _bands_past_zero(bands):
        print(f"WARNING: {line}", file=sys.stderr)
    print(f"wrote {', '.join(written)} to {args.out}")
    if status != _cli.RESULT:
        print(f"fit_bagnold.py: no result to trust ({result.message}); likely cause: {result.cause}",
              file=sys.stderr)
    if not args.no_plot and len(written) < len(RESULTS) + len(FIGURES):
        return _cli.BUG
    return status


def _shown(fitting, result, grid):
    """What the figures and curves.csv show of a fit: its sensitivities along ``grid``, the paper's lines, mu's
    two limits, and each curve's standard error (none where the fit has no covariance)."""
    sensitivity = fitting.sensitivities(result, N=grid)
    bands = [] if result.covariance is None else [fitting.predicted(result, curve) for curve in sensitivity.curves]
    paper = _paper_curves(fitting, result.search.problem, grid)
    # mu's two limits, e = 0 (N = 0) and e = eps (N -> infinity), through the fit's own kernel.
    ends = fitting.curves(result.search.problem, result.values, [0.0, 1e300])[0]
    limits = {"e = 0": float(ends.mu[0]), "e = \u03b5 (fit)": float(ends.mu[1])}
    return sensitivity, paper, limits, bands


def _bands_past_zero(bands) -> list:
    """A line for each curve whose 95 % band (the delta method's, first order) reaches below mu = 0, which no
    parameters give: there the curve is far from linear in them (eps a hair below 1, say), and its band says
    nothing; the profile-likelihood intervals are not linear, and hold."""
    import numpy as np

    lines = []
    for band in bands:
        below = np.flatnonzero(band.band()[0] < 0)
        if below.size:
            labels = "".join(f", {name} {label}" for name, label in band.labels.items())
            lines.append(f"the 95 % band of the curve at nu = {band.nu[0]:g}{labels} reaches below mu = 0 from "
                         f"N = {band.N[below[0]]:.3g}: the delta method's first order fails there; read the "
                         "parameters' profile-likelihood intervals instead")
    return lines


def _paper_curves(fitting, problem, grid):
    """The paper's Fig. 2 lines (eps = 0.95, a = 5), through the fit's own kernel where it is the paper's model."""
    if not (problem.model is fitting.BARNOCKI_DAVIS and not problem.fixed and not problem.per):
        problem = fitting.Problem(problem.data)
    return fitting.curves(problem, {"eps": PAPER["eps"], "a": PAPER["a"]}, grid,
                          groups=[(nu, {}) for nu in PAPER["nu"]])


def record(result, dataset, args, timings, status, granjax):
    """fit.json: the result's own record (`FitResult.to_dict`), where the data came from, and how it ran."""
    return {
        **result.to_dict(),
        "exit_status": status,
        "data": str(args.data),
        "synthetic": dataset.synthetic,
        "provenance": list(dataset.comments),
        "warnings": list(dataset.warnings),
        "timings": timings,
        "granjax_version": granjax.__version__,
    }


LABEL_COLUMNS = ("series", "fluid", "source")


def points_table(fitting, result, sensitivity, dataset):
    """points.csv: one row per data point, in the data's order.

    N, nu, mu, mu_err (empty with unit weights), mu_model, mu_model_std (the model's standard
    error there, sqrt(g^T C g) by the delta method, `granjax.fit.predicted`; empty without a
    covariance), residual = (mu - mu_model)/mu_err (mu - mu_model with unit weights; the sign
    of ``result.residuals``), dmu_d<name> = d mu/d theta for each free parameter, and the label
    columns the data fill.
    """
    import numpy as np
    import pandas

    at_points = fitting.predicted(result, fitting.Curve(dataset.nu, {}, dataset.N, sensitivity.mu, sensitivity.dmu))
    missing = np.full(len(dataset), np.nan)
    columns = {"N": dataset.N, "nu": dataset.nu, "mu": dataset.mu,
               "mu_err": missing if dataset.mu_err is None else dataset.mu_err,
               "mu_model": sensitivity.mu, "mu_model_std": missing if at_points.std is None else at_points.std,
               "residual": result.residuals,
               **{f"dmu_d{name}": sensitivity.of(name) for name in sensitivity.names}}
    columns.update({column: getattr(dataset, column) for column in LABEL_COLUMNS
                    if np.any(getattr(dataset, column) != "")})
    return pandas.DataFrame(columns)


def curves_table(curves, bands, paper, per):
    """curves.csv: every curve figure2 draws, one row per N.

    ``curve`` says whose it is: "fit" (at the fitted values, with mu_model_std and the 95 %
    band mu_model -+ 1.959964 mu_model_std, `granjax.fit.Prediction.band`; empty without a covariance) or
    "paper" (the seed paper's eps = 0.95, a = 5). ``nu`` and, for a per-label fit, the label columns
    (``per``'s, e.g. ``fluid``) say which curve of the fit it is.
    """
    import numpy as np
    import pandas

    frames = []
    for k, curve in enumerate(curves):
        missing = np.full(curve.N.shape, np.nan)
        std, (low, high) = (bands[k].std, bands[k].band()) if bands else (missing, (missing, missing))
        frames.append(pandas.DataFrame({
            "curve": "fit", "nu": curve.nu, **{per[name]: label for name, label in curve.labels.items()},
            "N": curve.N, "mu_model": curve.mu, "mu_model_std": std, "mu_low_95": low, "mu_high_95": high}))
    for curve in paper:
        frames.append(pandas.DataFrame({"curve": "paper", "nu": curve.nu, "N": curve.N, "mu_model": curve.mu}))
    return pandas.concat(frames, ignore_index=True)


if __name__ == "__main__":
    _cli.command(run, "fit_bagnold.py")
