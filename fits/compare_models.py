"""Fit every built-in restitution law to the same data, and say which explains it best.

    python fits/compare_models.py [--data CSV] [--column NAME=HEADER] [--out DIR] [--per NAME=COLUMN] [--fix NAME=VALUE]
                                  [--nu-max 0.74] [--no-plot] [--no-cache] [--version]

Fits each law of granjax.fit.MODELS (barnocki-davis, the paper's Eq. 7, and exponential,
e = eps exp(-a/St)) with its parameters shared, and again for each --per NAME=COLUMN asked
for, with that parameter one per label (e.g. --per a=fluid). Each fit is the one
fit_bagnold.py makes. Writes to --out (default fits/comparison/) first comparison.json (for
each model the record fit.json holds for its fit, `granjax.fit.Comparison.to_dict`), then,
unless --no-plot, comparison.png (the data with every model's curves, and the residuals
(mu - mu_model)/sigma). Each file is written whole or not at all; files of other names in
--out are left alone. A table goes to stdout.

The best model is the one of lowest AICc (AIC + 2K(K+1)/(n-K-1), with AIC = chi^2 + 2K, K = k
given mu_err, and n ln(chi^2/n) + 2K, K = k + 1 counting sigma, with unit weights, as in
fit.json) among the fits with an optimum (converged, or converged on a physical bound such as
eps = 1); a model within dAICc < 2 of it cannot be told apart from it, and the table says so; a model not ranked is
named in the verdict with its reason. Nested pairs (a law shared against the same
law per label) get a likelihood-ratio test.

Exit status: 0 when a model is ranked best (its fit one to trust); 3 when none can be ranked,
because no fit gives a result to trust or because none has an AICc (n <= K + 1 points) (the
outputs are still written, with each fit's status); 2 for bad input (one line, nothing written); 1 for a
bug (a traceback; where only the figure failed, comparison.json is written and the message
names the figure).
"""

import time

_started = time.perf_counter()

import pathlib  # noqa: E402
import sys  # noqa: E402
import warnings  # noqa: E402

import _cli  # noqa: E402

HERE = pathlib.Path(__file__).resolve().parent
DEFAULT_DATA = HERE.parent / "data" / "synthetic_bagnold.csv"
DEFAULT_OUT = HERE / "comparison"


def parse_arguments(argv):
    parser = _cli.Parser(prog="compare_models.py", description=__doc__.split("\n\n")[0],
                         epilog=_cli.EXIT_STATUSES)
    _cli.add_data_options(parser, DEFAULT_DATA, DEFAULT_OUT)
    _cli.add_model_options(parser, law=False, per_help=(
        "also fit every law with this parameter one per label of a column (series, fluid or source), e.g. "
        "--per a=fluid; each --per is one more variant, tested against the shared fit (repeatable)"))
    _cli.add_run_options(parser, plot_help="write no figure (and remove one an earlier run left in --out); "
                                           "matplotlib is not imported")
    return parser.parse_args(argv)


def variants(fitting, fix, per):
    """(name, fit arguments) of every model compared: each law shared, then each law with each --per."""
    out = []
    for law, model in fitting.MODELS.items():
        out.append((law, {"model": model, "fix": fix}))
        for name, column in per:
            out.append((f"{law}, {name} per {column}", {"model": model, "fix": fix, "per": {name: column}}))
    return out


def run(argv=None) -> int:
    args = parse_arguments(argv)
    _cli.check_writable(args.out)
    _cli.data_file(args.data, args.out, ("comparison.json", "comparison.png"))
    fix = _cli.assignments("--fix", args.fix)
    per = list(dict.fromkeys(args.per))  # one variant each; the same one asked twice is fitted once
    return compare_and_report(args, fix, per)


def compare_and_report(args, fix, per) -> int:
    import jax

    jax.config.update("jax_enable_x64", True)
    if not args.no_cache:
        _cli.enable_compilation_cache(jax)
    import granjax
    from granjax import fit as fitting

    _cli.check_nu_max(granjax, args.nu_max)
    dataset = _cli.load_data(args)
    loaded = time.perf_counter()
    with warnings.catch_warnings():
        # Each fit's own warning names no model: the lines below say the same of each, by name.
        warnings.simplefilter("ignore", RuntimeWarning)
        comparison = fitting.compare(dataset, variants(fitting, fix, per))
    fitted = time.perf_counter()

    status = _cli.RESULT if comparison.best is not None else _cli.UNTRUSTED
    timings = {"load": loaded - _started, "fit": fitted - loaded, "total": fitted - _started}
    args.out.mkdir(parents=True, exist_ok=True)
    summary = record(comparison, dataset, args, timings, status, granjax)
    _cli.write_results(args.out, {"comparison.json": _cli.json_file(summary)}, ["comparison.png"],
                       announce=args.no_plot)
    written, after = ["comparison.json"], {}
    if not args.no_plot:
        grid = _cli.figure_grid(dataset)
        models = [{"name": name, "curves": fitting.curves(result.search.problem, result.values, grid),
                   "residuals": result.residuals, "aicc": result.aicc, "best": name == comparison.best,
                   "tied": name in comparison.indistinguishable}
                  for name, result in comparison.results.items()]
        written += _cli.draw_figures("compare_models.py", {
            "comparison.png": lambda plot, path: plot.comparison(dataset, models, path)}, args.out,
            (args.out / "comparison.json", summary))
        after["plot"] = time.perf_counter() - fitted

    print(f"data: {args.data} ({len(dataset)} points)"
          + ("  [SYNTHETIC - not measurements]" if dataset.synthetic else ""))
    print(comparison.table(synthetic=dataset.synthetic))
    print(_cli.timings_line(timings, after, _started))
    for name, result in comparison.results.items():
        if not result.trusted:
            print(f"WARNING: {name}: no result to trust: {result.message} (likely cause: {result.cause})",
                  file=sys.stderr)
    print(f"wrote {', '.join(written)} to {args.out}")
    if status != _cli.RESULT:
        causes = "; ".join(f"{name}: {why}" for name, why in comparison.left_out.items())
        print(f"compare_models.py: no model can be ranked ({causes})", file=sys.stderr)
    if not args.no_plot and "comparison.png" not in written:
        return _cli.BUG
    return status


def record(comparison, dataset, args, timings, status, granjax):
    """comparison.json: the comparison's own record (`Comparison.to_dict`: each model's fit as fit.json holds it),
    where the data came from, and how it ran."""
    return {
        **comparison.to_dict(),
        "exit_status": status,
        "nu_max": args.nu_max,
        "absolute_sigma": dataset.mu_err is not None,
        "data": str(args.data),
        "synthetic": dataset.synthetic,
        "provenance": list(dataset.comments),
        "timings": timings,
        "granjax_version": granjax.__version__,
    }


if __name__ == "__main__":
    _cli.command(run, "compare_models.py")
