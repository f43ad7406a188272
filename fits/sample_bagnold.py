"""Sample the posterior of eps and a of Berzi's kinetic theory given stress ratio against Bagnold number.

    python fits/sample_bagnold.py [--data CSV] [--column NAME=HEADER] [--out DIR] [--samples N] [--chains K] [--seed S]
                                  [--warmup W] [--target-acceptance 0.8] [--prior NAME=DISTRIBUTION:P1,P2]
                                  [--law barnocki-davis|exponential] [--fix NAME=VALUE]
                                  [--per NAME=COLUMN] [--nu-max 0.74] [--no-plot] [--no-cache] [--version]

Reads a data set with mu_err (default: the bundled SYNTHETIC set data/synthetic_bagnold.csv),
draws from the posterior of the model's parameters by NUTS (K chains under vmap, Stan's window
adaptation; granjax.posterior), with the default prior eps uniform on (0, 1) and ln a uniform
on [ln 1e-3, ln 1e3] (--prior replaces a parameter's: uniform:LOW,HIGH, log-uniform:LOW,HIGH or
normal:MEAN,STD, e.g. --prior a=log-uniform:1,1e4), and fits the same problem by granjax.fit for the profile-likelihood
intervals to set beside it. Writes to --out (default fits/results/): posterior.json, draws.npz
(one (chains, draws) array per parameter, and the sampler's statistics), posterior.nc (for
arviz.from_netcdf), and unless --no-plot corner.png (the joint and marginal
posteriors with the profile-likelihood intervals) and predictive.png (Fig. 2 with the posterior
median and 90 % band of mu(N) at each concentration). Files of other names in --out are left
alone; these are replaced.
Progress goes to stderr, a compact report to stdout.

The results (posterior.json, draws.npz, posterior.nc) are written before the figures, each
whole or not at all (a temporary file beside it, then renamed over it).

Exit status: 0 for a result to trust; 3 for a run whose chains did not mix (rank-normalised split
R-hat above 1.01, a bulk ESS below 100 per chain, or more than 1 % of the transitions divergent;
posterior.json is still written, with the reason and the advice); 2 for bad input (one line per
problem, no traceback, nothing written), data without mu_err among it; 1 for a bug, a figure
that cannot be drawn among them (its traceback; the results stay).

JAX's persistent compilation cache (in $GRANJAX_CACHE_DIR, default ~/.cache/granjax/jax)
makes the second and later runs start faster; --no-cache turns it off.
"""

import time

_started = time.perf_counter()

import argparse
import importlib.util
import pathlib
import sys
import warnings

import _cli

HERE = pathlib.Path(__file__).resolve().parent
DEFAULT_DATA = HERE.parent / "data" / "synthetic_bagnold.csv"
DEFAULT_OUT = HERE / "results"
FIGURES = ("corner.png", "predictive.png")
BAND = 0.9
"""The predictive band's central probability."""


def parse_arguments(argv):
    parser = _cli.Parser(prog="sample_bagnold.py", description=__doc__.split("\n\n")[0],
                         epilog=_cli.EXIT_STATUSES)
    _cli.add_data_options(parser, DEFAULT_DATA, DEFAULT_OUT, data_help=" with mu_err")
    parser.add_argument("--samples", type=_integer("--samples", 4), default=1000,
                        help="draws per chain after warm-up (default 1000, at least 4)")
    parser.add_argument("--chains", type=_integer("--chains", 2), default=4,
                        help="chains, run under vmap (default 4; at least 2, which split R-hat compares)")
    parser.add_argument("--seed", type=_integer("--seed", 0), default=0, help="random seed (default 0)")
    parser.add_argument("--warmup", type=_integer("--warmup", 0), default=500,
                        help="warm-up (adaptation) steps per chain (default 500)")
    parser.add_argument("--target-acceptance", type=_fraction, default=0.8,
                        help="the step size adaptation's target mean acceptance, in (0, 1) (default 0.8); 0.9 to "
                             "0.95 where divergent transitions are reported")
    parser.add_argument("--prior", action="append", default=[], type=_prior, metavar="NAME=DISTRIBUTION:P1,P2",
                        help="the prior of a parameter (a model parameter such as a, or one label's copy such as "
                             "a[water]): uniform:LOW,HIGH, log-uniform:LOW,HIGH or normal:MEAN,STD, e.g. --prior "
                             "a=log-uniform:1,1e4 (repeatable; the others keep the default)")
    _cli.add_model_options(parser)
    _cli.add_run_options(parser)
    return parser.parse_args(argv)


PRIORS = {"uniform": "Uniform", "log-uniform": "LogUniform", "normal": "Normal"}
"""--prior's distributions: their names in posterior.json's "prior" record, and their classes in granjax.posterior."""


def _prior(text):
    """NAME=DISTRIBUTION:P1,P2 -> (name, distribution, (p1, p2)); the distribution is made once granjax is imported."""
    example = "e.g. --prior a=log-uniform:1,1e4"
    name, equals, spec = text.partition("=")
    distribution, colon, numbers = spec.partition(":")
    if not (equals and colon and name.strip()):
        raise argparse.ArgumentTypeError(f"--prior takes NAME=DISTRIBUTION:P1,P2, {example}; not {text!r}")
    distribution = distribution.strip().lower()
    if distribution not in PRIORS:
        raise argparse.ArgumentTypeError(f"--prior {text}: unknown distribution {distribution!r}; give one of "
                                         f"{', '.join(PRIORS)}")
    try:
        values = tuple(float(part) for part in numbers.split(","))
    except ValueError:
        values = ()
    if len(values) != 2:
        raise argparse.ArgumentTypeError(f"--prior {text}: {distribution} takes two numbers "
                                         f"{'MEAN,STD' if distribution == 'normal' else 'LOW,HIGH'}, {example}")
    return name.strip(), distribution, values


def priors_from(posterior, problem, options) -> dict:
    """{name: prior} of the --prior options, checked against the problem's free parameters (`UsageError`)."""
    chosen = {}
    for name, distribution, values in options:
        if name in chosen:
            raise _cli.UsageError(f"--prior {name} given twice")
        try:
            chosen[name] = getattr(posterior, PRIORS[distribution])(*values)
        except posterior.PosteriorError as error:
            raise _cli.UsageError(f"--prior {name}={distribution}:{values[0]:g},{values[1]:g}: {error}") from None
    try:
        posterior.resolve(problem, chosen)
    except posterior.PosteriorError as error:
        raise _cli.UsageError(f"--prior: {error}") from None
    return chosen


def _fraction(text):
    try:
        value = float(text)
    except ValueError:
        value = None
    if value is None or not 0 < value < 1:
        raise argparse.ArgumentTypeError(f"--target-acceptance must be a number in (0, 1), not {text!r}")
    return value


def _integer(option, least):
    def parse(text):
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{option} must be an integer >= {least}, not {text!r}") from None
        if value < least or (option == "--seed" and value >= 2**63):
            raise argparse.ArgumentTypeError(f"{option} must be an integer >= {least}"
                                             f"{' and < 2^63' if option == '--seed' else ''}, not {text!r}")
        return value

    return parse


def run(argv=None) -> int:
    args = parse_arguments(argv)
    _cli.check_writable(args.out)
    _cli.data_file(args.data, args.out, ("posterior.json", "draws.npz", "posterior.nc") + FIGURES)
    missing = [name for name in ("blackjax", "arviz") if importlib.util.find_spec(name) is None]
    if missing:
        raise _cli.UsageError(f"the sampler needs {' and '.join(missing)}, not installed: pip install -e \".[bayes]\"")
    return sample_and_report(args)


def sample_and_report(args) -> int:
    import blackjax
    import jax

    jax.config.update("jax_enable_x64", True)
    if not args.no_cache:
        _cli.enable_compilation_cache(jax)
    import granjax
    from granjax import fit as fitting
    from granjax import posterior

    imported = time.perf_counter()
    _cli.check_nu_max(granjax, args.nu_max)
    dataset = _cli.load_data(args)
    if dataset.mu_err is None:
        raise _cli.UsageError(f"--data {args.data}: no mu_err column; the posterior needs the measurement error of "
                              "each mu (column mu_err, one standard deviation, > 0), from which its likelihood is "
                              "built")
    if args.law not in fitting.MODELS:
        raise _cli.UsageError(f"--law {args.law}: not a model of this granjax; the models are "
                              f"{', '.join(fitting.MODELS)}")
    options = _cli.model_options(args)
    problem = fitting.Problem(dataset, **options).require_free()
    priors = priors_from(posterior, problem, args.prior)
    loaded = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", RuntimeWarning)
        profile = fitting.fit(dataset, **options)
    fitted = time.perf_counter()
    # The sampler compiles inside `sample`, after the fit, so that its progress line and timings["compile"] time
    # the compilation itself. It samples the problem as the user gave it: the fit's own holds a parameter that ends
    # on its physical bound (eps = 1) there, where the posterior keeps it free within its range.
    result = posterior.sample(problem, priors, samples=args.samples, chains=args.chains, warmup=args.warmup,
                              seed=args.seed, target_acceptance=args.target_acceptance, progress=True)
    sampled = time.perf_counter()
    bands = posterior.predictive(result, _cli.figure_grid(dataset), level=BAND)
    computed = time.perf_counter()

    timings = {
        "import": imported - _started,
        "load": loaded - imported,
        "fit": fitted - loaded,
        "compile": result.timings["compile"],
        "starts": result.timings["starts"],
        "warmup": result.timings["warmup"],
        "sampling": result.timings["sampling"],
        "predictive": computed - sampled,
        "total": computed - _started,
    }
    # Draws that mix on data whose unit is in doubt (granjax.data.BagnoldData.doubts) are no result to trust either.
    mixed = result.status is posterior.Status.MIXED
    status = _cli.RESULT if mixed and not dataset.doubts else _cli.UNTRUSTED
    record = {**result.to_dict(), "doubts": list(dataset.doubts), "profile_likelihood": profile.to_dict(),
              "predictive": [band.to_dict() for band in bands], "data": str(args.data), "synthetic": dataset.synthetic,
              "provenance": list(dataset.comments), "timings": timings, "exit_status": status,
              "granjax_version": granjax.__version__, "blackjax_version": blackjax.__version__}
    # The results first, each file whole or not at all; the figures after them.
    args.out.mkdir(parents=True, exist_ok=True)
    written = ["posterior.json", "draws.npz", "posterior.nc"]
    _cli.write_results(args.out, {
        "posterior.json": _cli.json_file(record),
        "draws.npz": ((lambda handle: write_draws(result, handle)), "wb"),
        "posterior.nc": ((lambda path: write_netcdf(result, dataset, path)), None),
    }, FIGURES, announce=args.no_plot)
    if not args.no_plot:
        title = (f"posterior ({problem.model.name}; NUTS, {result.chains} chains x {result.samples} draws) beside "
                 "the profile likelihood (granjax.fit)")
        written += _cli.draw_figures("sample_bagnold.py", {
            "corner.png": lambda plot, path: plot.corner(result.names, result.flat, path, intervals=profile.intervals,
                                                         estimate=profile.values, title=title, data=dataset),
            "predictive.png": lambda plot, path: plot.predictive(
                dataset, bands, path, residuals=posterior.residuals(result, plot.drawn(len(dataset.N))),
                title=f"Fig. 2 with the posterior median and {100 * BAND:g} % band of mu(N)"),
        }, args.out, (args.out / "posterior.json", record))
    after = {"plot": time.perf_counter() - computed} if not args.no_plot else {}

    synthetic = "  [SYNTHETIC - not measurements]" if dataset.synthetic else ""
    print(f"data: {args.data} ({len(dataset)} points){synthetic}")
    print(result.report(synthetic=dataset.synthetic))
    print(_beside(result, profile))
    print(_cli.timings_line(timings, after, _started))
    for warning in caught:
        print(f"WARNING (profile likelihood): {warning.message}", file=sys.stderr)
    cut = outside_priors(result, profile)
    for line in cut:
        print(f"WARNING: {line}", file=sys.stderr)
    print(f"wrote {', '.join(written)} to {args.out}")
    if status != _cli.RESULT:
        # A doubt on the data's units is the likelier cause, where the chains fail too; the profile likelihood's fit,
        # on the same data, names it; so does a prior that cuts the posterior off short of the fit.
        doubt = [f"the data look mis-scaled: {'; '.join(dataset.doubts)}"] * bool(dataset.doubts)
        reason = "; ".join(([] if mixed else [result.status.message]) + doubt)
        cause = profile.cause if dataset.doubts else cut[0] if cut else result.status.cause
        print(f"sample_bagnold.py: no result to trust ({reason}); likely cause: {cause}", file=sys.stderr)
    if not args.no_plot and not set(FIGURES) <= set(written):
        return _cli.BUG
    return status


def outside_priors(result, profile) -> list:
    """A line for each parameter whose profile-likelihood optimum lies outside its prior's support: there the prior
    cuts the posterior off short of where the data put it, and the draws pile up against its bound."""
    lines = []
    for name, prior in result.priors.items():
        low, high = prior.support
        value = profile.values.get(name)
        if value is not None and not low <= value <= high:
            base = name.partition("[")[0]
            lines.append(f"the fit's {name} = {value:.6g} lies outside the support [{low:g}, {high:g}] of its prior "
                         f"{prior.describe()}: the posterior is cut off at that bound; sample with a prior that holds "
                         f"it (--prior {base}=log-uniform:LOW,HIGH)")
    return lines


def _statistics(result):
    """The sampler's statistics per chain and draw, under ArviZ's names (step_size repeated along the draws)."""
    import numpy as np

    shape = result.divergent.shape
    return {"diverging": result.divergent, "lp": result.log_density, "n_steps": result.integration_steps,
            "step_size": np.broadcast_to(result.step_size[:, None], shape).copy()}


def write_draws(result, file):
    """draws.npz: one (chains, draws) array per parameter (natural units, by name), and the sampler's statistics.

    numpy.load(path)["eps"] is eps; "diverging", "lp" (log posterior density), "n_steps"
    (leapfrog steps) and "step_size" are per chain and draw; "inverse_mass_matrix" is
    (chains, k, k) in the sampler's coordinates, in the order of "names".
    """
    import numpy as np

    arrays = {name: result.draws[:, :, j] for j, name in enumerate(result.names)}
    np.savez(file, **arrays, **_statistics(result), inverse_mass_matrix=result.inverse_mass_matrix,
             names=np.array(result.names))


def write_netcdf(result, dataset, path):
    """posterior.nc through ArviZ's own converter (arviz.from_dict), for arviz.from_netcdf: groups posterior,
    sample_stats and observed_data (mu, with N, nu and mu_err as constant_data)."""
    with warnings.catch_warnings():
        # arviz 0.2x announces its coming refactor on import, a FutureWarning about arviz itself, not these draws.
        warnings.simplefilter("ignore", FutureWarning)
        import arviz

    inference = arviz.from_dict(
        posterior={name: result.draws[:, :, j] for j, name in enumerate(result.names)},
        sample_stats=_statistics(result),
        observed_data={"mu": dataset.mu},
        constant_data={"N": dataset.N, "nu": dataset.nu, "mu_err": dataset.mu_err},
        dims={"mu": ["point"], "N": ["point"], "nu": ["point"], "mu_err": ["point"]},
    )
    inference.to_netcdf(str(path))


def _beside(result, profile):
    """The profile likelihood's intervals beside the posterior's central intervals, one line per parameter, with the
    digits the posterior's standard deviation needs."""
    from granjax.fit import shown

    # The fit's whole verdict, not its search's status alone: a converged fit need not be one to trust.
    verdict = "a result to trust" if profile.trusted else f"no result to trust: {profile.message}"
    lines = [f"profile likelihood (granjax.fit, {verdict}) beside the posterior:"]
    for name in result.names:
        q = result.summary[name]
        fitted = shown(profile.values[name], q["std"])
        if profile.intervals is not None and name in profile.intervals:
            ends = profile.intervals[name]["95%"]
            fitted += ", 95 % [" + ", ".join("bound" if end is None else shown(end, q["std"]) for end in ends) + "]"
        low, high = (shown(end, q["std"]) for end in result.quantile(name, [0.025, 0.975]))
        lines.append(f"  {name:<12} fit {fitted};  posterior median {shown(q['q50'], q['std'])}, 95 % [{low}, {high}]")
    return "\n".join(lines)


if __name__ == "__main__":
    _cli.command(run, "sample_bagnold.py")
