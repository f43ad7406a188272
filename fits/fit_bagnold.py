"""Fit eps and a of Berzi's kinetic theory to stress ratio against Bagnold number.

    python fits/fit_bagnold.py [--data CSV] [--column NAME=HEADER] [--out DIR]
                               [--law barnocki-davis|exponential] [--fix NAME=VALUE] [--per NAME=COLUMN] [--optimizer lbfgs|adam]
                               [--start eps,a] [--nu-max 0.74] [--no-plot] [--no-cache]

Reads a data set (default: the bundled SYNTHETIC set data/synthetic_bagnold.csv), finds the
global minimum of chi^2 over (eps, a) (a scan, then optax from the best points), and
writes to --out (default fits/results/): fit.json, and unless --no-plot figure2.png,
convergence.png and sensitivities.png. Files of other names in --out are left alone;
these four are replaced. A compact report goes to stdout.

Exit status: 0 for a result to trust; 3 for a fit that ran but gives no result to trust
(not converged, not identifiable, or a parameter on its bound; fit.json is still written,
with the reason, and the message names the likely cause: the start or the data); 2 for
bad input (one line per problem, no traceback, nothing written).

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
    _cli.data_file(args.data)
    return fit_and_report(args)


def fit_and_report(args) -> int:
    import jax

    jax.config.update("jax_enable_x64", True)
    if not args.no_cache:
        _cli.enable_compilation_cache(jax)
    import granjax
    from granjax import fit as fitting

    imported = time.perf_counter()
    granjax.check_parameters(nu_max=args.nu_max)
    dataset = _cli.load_data(args)
    loaded = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", RuntimeWarning)
        options = _cli.model_options(args)
        start = None if args.start is None else {
            name: value for name, value in zip(options["model"].names, args.start) if name not in options["fix"]}
        result = fitting.fit(dataset, optimizer=args.optimizer, start=start, **options)
    fitted = time.perf_counter()
    sensitivity, paper, limits, bands = _shown(fitting, result, _figure_grid(dataset))
    computed = time.perf_counter()

    written = ["fit.json"]
    if not args.no_plot:
        from granjax import plot

        args.out.mkdir(parents=True, exist_ok=True)
        plot.figure2(dataset, result, sensitivity, args.out / "figure2.png", paper=paper, limits=limits,
                     bands=bands)
        plot.convergence(result, args.out / "convergence.png", synthetic=dataset.synthetic)
        plot.sensitivities(sensitivity, dataset, args.out / "sensitivities.png")
        written += list(FIGURES)
    finished = time.perf_counter()

    timings = {
        "import": imported - _started,
        "load": loaded - imported,
        "compile": result.search.timings["compile"],
        "scan": result.search.timings["scan"],
        "fit": result.search.timings["fit"],
        "intervals": result.search.timings.get("intervals", 0.0),
        "sensitivities": computed - fitted,
        "plot": finished - computed,
        "total": finished - _started,
    }
    status = _cli.RESULT if result.trusted else _cli.UNTRUSTED
    args.out.mkdir(parents=True, exist_ok=True)
    _cli.write_json(args.out / "fit.json", record(result, sensitivity, dataset, args, timings, status, granjax))

    synthetic = "  [SYNTHETIC - not measurements]" if dataset.synthetic else ""
    print(f"data: {args.data} ({len(dataset)} points){synthetic}")
    print(result.report(synthetic=dataset.synthetic))
    print("timings (s): " + ", ".join(f"{key} {value:.3f}" for key, value in timings.items()))
    for warning in caught:
        print(f"WARNING: {warning.message}", file=sys.stderr)
    print(f"wrote {', '.join(written)} to {args.out}")
    if status != _cli.RESULT:
        print(f"fit_bagnold.py: no result to trust ({result.message}); likely cause: {result.cause}",
              file=sys.stderr)
    return status


def _shown(fitting, result, grid):
    """What the figures show of a fit: its sensitivities along ``grid``, the paper's lines, mu's two limits, and
    each curve's standard error (none where the fit has no covariance)."""
    sensitivity = fitting.sensitivities(result, N=grid)
    bands = [] if result.covariance is None else [fitting.predicted(result, curve) for curve in sensitivity.curves]
    paper = _paper_curves(fitting, result.search.problem, grid)
    # mu's two limits, e = 0 (N = 0) and e = eps (N -> infinity), through the fit's own kernel.
    ends = fitting.curves(result.search.problem, result.values, [0.0, 1e300])[0]
    limits = {"$e$ = 0": float(ends.mu[0]), r"$e = \varepsilon$ (fit)": float(ends.mu[1])}
    return sensitivity, paper, limits, bands


def _figure_grid(dataset):
    import numpy as np

    return np.geomspace(min(1.0, dataset.N.min() / 3), max(1e5, dataset.N.max() * 3), 300)


def _paper_curves(fitting, problem, grid):
    """The paper's Fig. 2 lines (eps = 0.95, a = 5), through the fit's own kernel where it is the paper's model."""
    if not (problem.model is fitting.BARNOCKI_DAVIS and not problem.fixed and not problem.per):
        problem = fitting.Problem(problem.data)
    return fitting.curves(problem, {"eps": PAPER["eps"], "a": PAPER["a"]}, grid,
                          groups=[(nu, {}) for nu in PAPER["nu"]])


def record(result, sensitivity, dataset, args, timings, status, granjax):
    """fit.json: the result's fields by name, the sensitivities, where the data came from, and how it ran."""
    names = list(result.names)
    intervals = None
    if result.intervals is not None:
        intervals = {name: {level: list(ends) for level, ends in levels.items()}
                     for name, levels in result.intervals.items()}
    fields = {
        **{name: result.values[name] for name in names},
        **{f"{name}_std": None if result.std is None else result.std[name] for name in names},
        "names": names,
        "covariance": result.covariance,
        "correlation": result.correlation,
        "chi2": result.chi2, "dof": result.dof, "reduced_chi2": result.reduced_chi2,
        "aic": result.aic, "bic": result.bic,
        "intervals": intervals,
        "n_points": result.n_points,
        "status": result.status.value,
        "identifiability": result.identifiability.value,
        "message": result.message,
        "cause": result.cause or None,
        "converged": result.converged,
        "exit_status": status,
        "iterations": result.search.iterations,
        "optimizer": result.search.optimizer,
        "tolerance": result.search.tolerance,
        "problems": list(result.problems),
        "notes": list(result.notes),
        "local_minima": [{"values": m.values, "chi2": m.chi2, "delta_chi2": m.delta_chi2}
                         for m in result.local_minima],
        "absolute_sigma": result.absolute_sigma,
        "nu_max": result.nu_max,
        "model": result.model,
        "law": result.model,
        "fixed": result.fixed,
        "per": result.per_label,
        "per_columns": result.per,
        "start": dict(zip(names, result.start)),
        "p_value": result.p_value,
        "p_value_reason": result.p_value_reason or None,
        "misfit": result.misfit or None,
        "points": _points(result, sensitivity, dataset),
    }
    # At the data, only what `points` lacks: d mu/d theta, one array per parameter, in the order of `points`.
    points = {f"dmu_d{name}": sensitivity.of(name) for name in names}
    curves = [{"nu": curve.nu, "labels": curve.labels, "N": curve.N, "mu_model": curve.mu,
               **{f"dmu_d{name}": curve.dmu[:, k] for k, name in enumerate(names)}} for curve in sensitivity.curves]
    return {
        **fields,
        "data": str(args.data),
        "synthetic": dataset.synthetic,
        "provenance": list(dataset.comments),
        "warnings": list(dataset.warnings),
        "timings": timings,
        "sensitivities": {"names": names, "points": points, "curves": curves},
        "granjax_version": granjax.__version__,
    }


def _points(result, sensitivity, dataset):
    """One record per data point: the data, the model's mu there, the residual (mu - mu_model)/mu_err, the labels.

    The residual is data minus model, the sign a reader plots; with unit weights it is
    mu - mu_model and mu_err is null. Label columns the data leave empty are left out.
    """
    import numpy as np

    def numbers(values):
        """As a list of floats, None where not finite (strict JSON)."""
        values = np.asarray(values, np.float64)
        return values.tolist() if np.isfinite(values).all() else np.where(np.isfinite(values), values, None).tolist()

    mu_err = dataset.mu_err
    residual = (dataset.mu - sensitivity.mu) / (1.0 if mu_err is None else mu_err)
    columns = {"N": numbers(dataset.N), "nu": numbers(dataset.nu), "mu": numbers(dataset.mu),
               "mu_err": [None] * len(dataset) if mu_err is None else numbers(mu_err),
               "mu_model": numbers(sensitivity.mu), "residual": numbers(residual)}
    for column in ("series", "fluid", "source"):
        labels = getattr(dataset, column)
        if np.any(labels != ""):
            columns[column] = labels.tolist()
    return _cli.Records(columns)


if __name__ == "__main__":
    _cli.command(run, "fit_bagnold.py")
