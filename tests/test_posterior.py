"""granjax.posterior checked against the exact posterior on a grid, and fits/sample_bagnold.py as a user runs it.

The reference (tests/support/exact_posterior.py) tabulates p(logit eps, ln a | data) from granjax.mu
directly, vmapped over a grid, under the default prior: nothing of the sampler, the log density or
granjax.fit.Problem is used to make it.

How close a sampled quantile must be to the grid's
--------------------------------------------------
The q quantile x_q of S independent draws from a density f has, for large S, the standard error
sqrt(q (1 - q) / S) / f(x_q) (the delta method on the empirical CDF, whose standard error at x_q is
sqrt(q (1 - q) / S)). Correlated draws count as their effective number: S = ESS, the sampler's own
estimate for that parameter. ESS is estimated for the mean; in the tails of a skewed marginal the
draws can be more correlated than in the bulk, and the ESS estimate is itself uncertain by ~10 %,
so the tolerance is 5 standard errors (a 5 sigma miss has probability ~6e-7 per comparison if the
sampler is right; 6 quantiles on 4 data sets make 24 comparisons, ~1.5e-5 for a false failure), plus
the grid's own error (the change of the grid's quantile when its spacing is doubled).
Where the data constrain both parameters well the prior and the transform's Jacobian are nearly
constant over the posterior (dropping the Jacobian moves eps's quantiles by ~0.04 std there, too
little to see): that case checks the likelihood, the adaptation and the chains. Checked by hand with
the Jacobian left out of the density: the correlated case fails (a's median moves by ~0.12 std, past
its tolerance) and the poorly determined one fails outright (the chains wander to the prior's edges
and do not mix). The seeds are fixed, so a pass is reproducible; seeds 1 to 3 stay within half of the
tolerance (checked by hand).

Mean and covariance against the fit (many data, near-Gaussian posterior)
------------------------------------------------------------------------
There the posterior is close to the Laplace approximation: mean ~ the fit's estimate, covariance ~
the fit's (J^T W J)^-1, both to O(1/n) relative to the posterior's width. The allowance for that is
0.1 posterior std for the mean and 0.1 (relative to sqrt(C_ii C_jj)) for covariance elements, and
the grid is checked to meet it too (so the allowance is a property of the data, not of the sampler).
The Monte Carlo error on top: std / sqrt(ESS) for a mean, and for a covariance element, of a
near-Gaussian posterior, sqrt((C_ii C_jj + C_ij^2) / ESS); again 5 of them.
"""

import json
import math
import pathlib
import re
import subprocess
import sys
import types

import jax
import jax.numpy as jnp
import matplotlib.figure
import numpy as np
import pytest

import granjax
import granjax.plot
from granjax import data, fit, posterior
from tests.support import commands
from tests.support.exact_posterior import exact
from tests.support.synthetic import write_csv

pytest.importorskip("blackjax")

ROOT = pathlib.Path(__file__).resolve().parents[1]
BUNDLED = ROOT / "data" / "synthetic_bagnold.csv"
SIGMAS = 5.0
QUANTILES = (0.05, 0.5, 0.95)

# Four data sets of one size (2 concentrations x 12 points), so that the sampler and the grid compile once.
CASES = {
    # N over the whole curve: both parameters well constrained, correlation ~0.4.
    "well-constrained": {"N_range": (10.0, 1e4), "noise": 0.05, "samples": 1000, "warmup": 500, "target": 0.8},
    # Grain-inertia points only: eps and a strongly correlated (~0.8).
    "correlated": {"N_range": (1e3, 1e4), "noise": 0.03, "samples": 1000, "warmup": 500, "target": 0.8},
    # Points mostly near and below the onset N0 (~100 here): a poorly determined, a long tail to large a and an
    # eps spread over (0.5, 1). The density has kinks where a point crosses N0: at the default target acceptance
    # 0.8 there are ~50-90 divergent transitions per run and half the seeds tried do not mix; at 0.95 (Stan's
    # advice for divergences), with more warm-up and draws, 3-30 and every seed tried mixes.
    "a-poorly-determined": {"N_range": (3.0, 110.0), "noise": 0.05, "samples": 4000, "warmup": 2000,
                            "target": 0.95},
    # Points far in the grain-inertia regime (e at eps): the data leave a to its prior, whose bounds then hold the
    # mass. In the fit's coordinate ln a the density would step down at the bounds, and NUTS diverges on such a step.
    "a-left-to-its-prior": {"N_range": (1e7, 1e9), "noise": 0.01, "samples": 1000, "warmup": 500, "target": 0.8},
}


def _dataset(path, N_range, noise, seed=1, concentrations=(0.375, 0.555), per_series=12):
    write_csv(path, 0.95, 5.0, concentrations, N_range=N_range, per_series=per_series, noise=noise, seed=seed)
    return data.load(path)


@pytest.fixture(scope="module")
def cases(tmp_path_factory):
    folder = tmp_path_factory.mktemp("posterior-data")
    out = {}
    for name, case in CASES.items():
        dataset = _dataset(folder / f"{name}.csv", case["N_range"], case["noise"])
        result = posterior.sample(dataset, samples=case["samples"], warmup=case["warmup"], chains=4, seed=0,
                                  progress=False, target_acceptance=case["target"])
        # The reference and one at twice its spacing, whose difference bounds the reference's own error.
        out[name] = dataset, result, exact(dataset, 400), exact(dataset, 200)
    return out


def test_a_name_the_posterior_does_not_have_says_which_it_has(cases):
    _, result, _, _ = cases[next(iter(CASES))]
    for ask in (lambda: result["foo"], lambda: result.quantile("foo", 0.5)):
        with pytest.raises(KeyError, match=re.escape("'foo' is not a parameter of this posterior; its parameters "
                                                     "are eps, a")):
            ask()


@pytest.mark.parametrize("name", list(CASES))
def test_sampled_quantiles_match_the_exact_posterior(cases, name):
    _, result, reference, coarse = cases[name]
    assert result.status is posterior.Status.MIXED, result.report()
    for parameter in ("eps", "a"):
        for q in QUANTILES:
            expected = reference.quantile(parameter, q)
            standard_error = math.sqrt(q * (1 - q) / result.ess[parameter]) / reference.density_at(parameter, expected)
            tolerance = SIGMAS * standard_error + abs(expected - coarse.quantile(parameter, q))
            got = result.quantile(parameter, q)
            assert abs(got - expected) <= tolerance, (
                f"{name}: {parameter} q{q}: sampled {got:.6g}, exact {expected:.6g}, tolerance {tolerance:.3g} "
                f"(ESS {result.ess[parameter]:.0f})")


def test_the_cases_are_what_they_claim(cases):
    """The data sets span what the comparison is meant to cover (checked on the grid, not assumed)."""
    def correlation(reference):
        c = reference.covariance
        return c[0, 1] / math.sqrt(c[0, 0] * c[1, 1])

    well, correlated, poor, prior_only = (cases[name][2] for name in CASES)
    assert abs(correlation(well)) < 0.6 and correlation(correlated) > 0.7
    # a's 90 % interval spans a factor > 2 where poorly determined, < 1.2 where well constrained, and nine tenths
    # of the prior's 1e6 (in ln a) where the data leave it to the prior.
    assert poor.quantile("a", 0.95) / poor.quantile("a", 0.05) > 2
    assert well.quantile("a", 0.95) / well.quantile("a", 0.05) < 1.2
    assert prior_only.quantile("a", 0.95) / prior_only.quantile("a", 0.05) > 1e6 ** 0.85


def test_predictive_bands_are_the_quantiles_of_the_model_over_the_draws(cases):
    """The bands (through the fit's kernel, padded points) against granjax.mu evaluated directly on the same draws."""
    dataset, result, _, _ = cases["well-constrained"]
    N = np.geomspace(1.0, 1e5, 60)
    bands = posterior.predictive(result, N, level=0.9, draws=300)
    assert sorted(band.nu for band in bands) == sorted({float(nu) for nu in dataset.nu})
    flat = result.flat
    take = np.unique(np.linspace(0, len(flat) - 1, 300).round().astype(int))
    eps, a = (jnp.asarray(flat[take, j])[:, None] for j in range(2))
    for band in bands:
        shape = (len(take), len(N))
        mu = np.asarray(granjax.mu(jnp.broadcast_to(jnp.asarray(N), shape), jnp.broadcast_to(eps, shape),
                                   jnp.broadcast_to(a, shape), jnp.full(shape, band.nu), dataset.nu_max))
        low, median, high = np.quantile(mu, [0.05, 0.5, 0.95], axis=0)
        np.testing.assert_allclose(band.median, median, rtol=1e-10)
        np.testing.assert_allclose(band.low, low, rtol=1e-10)
        np.testing.assert_allclose(band.high, high, rtol=1e-10)
        assert np.all(band.low <= band.median) and np.all(band.median <= band.high)
        assert np.any(band.high - band.low > 1e-3)  # the band has width where the curve depends on the parameters
    for arguments, message in (((np.ones((1, 2)),), "predictive: N must be a 1-D grid of numbers; got shape (1, 2)"),
                               (([],), "predictive: N must be a 1-D grid of numbers; got shape (0,)"),
                               (([1.0, -1.0],), "predictive: N = -1 at index 1 is outside its valid range [0, inf)"),
                               ((N, [(0.9, {})]), "predictive: groups: nu = 0.9 is outside its valid range (0, "
                                                  "nu_max = 0.74)"),
                               ((N, [(0.5, {"a": "water"})]), "predictive: groups: a is not fitted per label "
                                                              "(per-label parameters: none)")):
        with pytest.raises(posterior.PosteriorError, match=re.escape(message)):
            posterior.predictive(result, *arguments)
    for draws in (0, 2.5):
        with pytest.raises(posterior.PosteriorError, match=re.escape(f"draws must be an integer >= 1, not {draws}")):
            posterior.predictive(result, N, draws=draws)
    # The residuals at the data: the median of granjax.mu over the same draws at each point itself.
    shape = (len(take), len(dataset.N))
    mu = np.asarray(granjax.mu(jnp.broadcast_to(jnp.asarray(dataset.N), shape), jnp.broadcast_to(eps, shape),
                               jnp.broadcast_to(a, shape), jnp.broadcast_to(jnp.asarray(dataset.nu), shape),
                               dataset.nu_max))
    expected = (dataset.mu - np.median(mu, axis=0)) / dataset.mu_err
    np.testing.assert_allclose(posterior.residuals(result, draws=300), expected, rtol=1e-9, atol=1e-12)
    some = np.arange(len(dataset.N)) % 3 == 0
    drawn = posterior.residuals(result, some, draws=300)
    np.testing.assert_array_equal(drawn[some], posterior.residuals(result, draws=300)[some])
    assert np.all(np.isnan(drawn[~some]))


def test_many_data_mean_and_covariance_agree_with_the_fit(tmp_path):
    dataset = _dataset(tmp_path / "many.csv", (10.0, 1e4), 0.05, concentrations=(0.375, 0.45, 0.555), per_series=30)
    result = posterior.sample(dataset, samples=1000, chains=4, seed=0, progress=False)
    assert result.status is posterior.Status.MIXED, result.report()
    fitted = fit.fit(dataset)
    estimate = np.array([fitted.values[name] for name in result.names])
    reference = exact(dataset)
    std = np.sqrt(np.diag(reference.covariance))
    ess = np.array([result.ess[name] for name in result.names])
    norm = np.outer(std, std)
    # The allowance for non-Gaussianity holds for the exact posterior itself ...
    assert np.all(np.abs(reference.mean - estimate) <= 0.1 * std)
    assert np.all(np.abs(reference.covariance - fitted.covariance) <= 0.1 * norm)
    # ... and the draws meet it within their Monte Carlo error.
    assert np.all(np.abs(result.mean - estimate) <= 0.1 * std + SIGMAS * std / np.sqrt(ess)), (result.mean, estimate)
    monte_carlo = np.sqrt((norm**2 + reference.covariance**2) / np.minimum.outer(ess, ess))
    assert np.all(np.abs(result.covariance - fitted.covariance) <= 0.1 * norm + SIGMAS * monte_carlo), (
        result.covariance, fitted.covariance)


def test_the_log_density_is_chi2_prior_and_jacobian_on_the_fits_problem():
    dataset = data.load(BUNDLED)
    problem = fit.Problem(dataset)
    density = posterior.log_density(problem)
    assert density.problem is problem
    eps, a = 0.93, 4.0
    z = jnp.array([math.log(eps / (1 - eps)), math.log(a)])
    chi2 = float(problem.residuals(z) @ problem.residuals(z))
    # The sampler's a runs over the prior's support (1e-3, 1e3), mapped onto the line by a scaled logistic; eps's
    # uniform prior on (0, 1) keeps the fit's logit.
    fraction = (a - 1e-3) / (1e3 - 1e-3)
    w = jnp.array([z[0], math.log(fraction / (1 - fraction))])
    np.testing.assert_allclose(density.fitted(w, jnp), z, rtol=1e-14)
    np.testing.assert_allclose(density.sampled(np.asarray(z)), w, rtol=1e-12)
    # uniform eps: ln 1; log-uniform a: -ln a - ln ln 1e6; Jacobians: ln eps(1 - eps), ln (1e3 - 1e-3) f (1 - f).
    expected = (-0.5 * chi2 - math.log(a) - math.log(math.log(1e6)) + math.log(eps * (1 - eps))
                + math.log((1e3 - 1e-3) * fraction * (1 - fraction)))
    assert float(density(w)) == pytest.approx(expected, rel=1e-12)
    assert float(density.on_host(np.asarray(w)[None])[0]) == pytest.approx(expected, rel=1e-12)
    # The prior's bound is never met: towards a = 1e3 the density falls smoothly, finite all the way.
    edge = [float(density(jnp.array([w[0], t]))) for t in (10.0, 20.0, 30.0)]
    assert np.all(np.isfinite(edge)) and edge[0] > edge[1] > edge[2], edge
    # A prior without bounds keeps the fit's coordinate, ln a, and its Jacobian, ln a.
    normal = posterior.log_density(problem, {"a": posterior.Normal(5.0, 1.0)})
    expected = (-0.5 * chi2 - 0.5 * (a - 5.0) ** 2 - math.log(math.sqrt(2 * math.pi)) + math.log(eps * (1 - eps))
                + math.log(a))
    assert float(normal(z)) == pytest.approx(expected, rel=1e-12)


def test_fix_and_per_change_the_sampled_set(tmp_path):
    dataset = data.load(BUNDLED)
    fixed = posterior.sample(dataset, samples=200, warmup=200, chains=2, seed=1, progress=False, fix={"eps": 0.95})
    assert fixed.names == ("a",) and fixed.draws.shape == (2, 200, 1)
    per = posterior.sample(dataset, samples=200, warmup=200, chains=2, seed=1, progress=False, per={"a": "fluid"})
    assert per.names == ("eps", "a[water]", "a[mixture]") and per.draws.shape == (2, 200, 3)
    # Each label's posterior median lies near the fit's per-label estimate: within 0.5 posterior std (the
    # Laplace difference is ~0.05 std on these 40 points, the Monte Carlo error of a median of ~300 effective
    # draws ~0.1 std).
    fitted = fit.fit(dataset, per={"a": "fluid"})
    for name in per.names:
        assert abs(per.quantile(name, 0.5) - fitted.values[name]) < 0.5 * per.summary[name]["std"], name
    # The record names each label's parameter as fit.json does: per[name][label] = {"value", "std"}.
    record = json.loads(json.dumps(per.to_dict(), allow_nan=False))
    assert record["per"] == {"a": {label: {"value": per.summary[f"a[{label}]"]["mean"],
                                           "std": per.summary[f"a[{label}]"]["std"]} for label in ("mixture", "water")}}
    assert record["per_columns"] == {"a": "fluid"} and record["fixed"] == {}
    assert fixed.to_dict()["fixed"] == {"eps": 0.95} and fixed.to_dict()["names"] == ["a"]


@pytest.mark.parametrize("law", [name for name in fit.MODELS if name != fit.BARNOCKI_DAVIS.name])
def test_every_other_closure_samples_on_the_fits_problem(law):
    """Any model in granjax.fit.MODELS samples as the default does; its medians near the fit's optimum.

    Within 0.5 posterior std: on 40 points at 5 % the Laplace difference is ~0.05 std and the Monte Carlo error of
    a median of ~1000 effective draws ~0.04 std.
    """
    dataset = data.load(ROOT / "data" / "synthetic_exponential.csv" if law == "exponential" else BUNDLED)
    fitted = fit.fit(dataset, model=fit.MODELS[law])
    result = posterior.sample(fitted.search.problem, samples=500, warmup=300, chains=4, seed=0, progress=False)
    assert result.problem is fitted.search.problem and result.status is posterior.Status.MIXED, result.report()
    for name in result.names:
        assert abs(result.quantile(name, 0.5) - fitted.values[name]) < 0.5 * result.summary[name]["std"], name


def test_same_seed_same_numbers_and_another_seed_other_numbers(cases):
    dataset, first, _, _ = cases["well-constrained"]
    case = CASES["well-constrained"]
    again, other = (posterior.sample(dataset, samples=case["samples"], warmup=case["warmup"], chains=4, seed=seed,
                                     progress=False) for seed in (0, 1))
    assert np.array_equal(first.draws, again.draws) and first.summary == again.summary
    assert not np.array_equal(first.draws, other.draws)


def test_rhat_and_ess_agree_with_blackjax_s_estimators(cases):
    """ArviZ's rank-normalised split R-hat and bulk ESS, in the result, against blackjax's, another implementation."""
    import blackjax.diagnostics

    for name, (_, result, _, _) in cases.items():
        with jax.numpy_dtype_promotion("standard"), jax.numpy_rank_promotion("allow"):  # blackjax's own mixing
            rhat, ess = (np.asarray(f(jnp.asarray(result.draws))) for f in (blackjax.diagnostics.rhat,
                                                                             blackjax.diagnostics.ess_bulk))
        for j, parameter in enumerate(result.names):
            assert result.rhat[parameter] == pytest.approx(float(rhat[j]), rel=1e-9), name
            # The two cut Geyer's initial monotone sequence at slightly different lags: 2e-4 relative apart on the
            # poorly determined case, equal to the last digits on the others.
            assert result.ess[parameter] == pytest.approx(float(ess[j]), rel=1e-3), name


def test_bad_settings_and_priors_are_one_clear_error():
    dataset = data.load(BUNDLED)
    with pytest.raises(posterior.PosteriorError, match="samples must be an integer >= 4"):
        posterior.sample(dataset, samples=2)
    with pytest.raises(posterior.PosteriorError, match="chains must be an integer >= 2, not 1"):
        posterior.sample(dataset, chains=1)
    with pytest.raises(posterior.PosteriorError, match=re.escape("priors must be a mapping {name: prior}")):
        posterior.sample(dataset, priors=[posterior.Uniform(0.0, 1.0)])
    with pytest.raises(posterior.PosteriorError, match=re.escape("the prior of eps has no support (low, high)")):
        posterior.sample(dataset, priors={"eps": types.SimpleNamespace(log_density=lambda x: 0.0, describe=str)})
    with pytest.raises(posterior.PosteriorError, match=re.escape("progress must be True, False or a function")):
        posterior.sample(dataset, progress="yes")
    with pytest.raises(posterior.PosteriorError, match="not a free parameter"):
        posterior.sample(dataset, priors={"b": posterior.Uniform(0.0, 1.0)})
    with pytest.raises(posterior.PosteriorError, match="needs finite low < high"):
        posterior.Uniform(1.0, 0.0)
    with pytest.raises(fit.FitError, match="every parameter of the barnocki-davis model is fixed"):
        posterior.sample(dataset, fix={"eps": 0.95, "a": 5.0})


def test_import_granjax_and_the_fit_do_not_import_blackjax_or_arviz():
    code = ("import sys, jax; jax.config.update('jax_enable_x64', True); import granjax, granjax.fit, "
            "granjax.data, granjax.posterior; granjax.fit.fit(granjax.data.load(sys.argv[1])); "
            "assert 'blackjax' not in sys.modules, 'blackjax imported'; "
            "assert 'arviz' not in sys.modules, 'arviz imported'; print('ok')")
    completed = subprocess.run([sys.executable, "-c", code, str(BUNDLED)], capture_output=True, text=True,
                               cwd=ROOT, timeout=300, check=False)
    assert completed.returncode == 0 and completed.stdout.strip() == "ok", completed.stderr[-2000:]


# The command line.

def _run(arguments):
    return commands.in_process("sample_bagnold", arguments)


def test_the_posterior_keeps_free_a_parameter_whose_fit_ends_on_its_bound(tmp_path):
    """Data made at eps = 1 with a fixed: the fit holds eps on its bound, the posterior samples it within (0, 1]."""
    N, nu = np.geomspace(30, 3e4, 30), np.tile([0.4, 0.5, 0.6], 10)
    mu = np.asarray(granjax.mu(N, 1.0, 5.0, nu)) * (1 + 0.01 * np.random.default_rng(1).standard_normal(30))
    path = tmp_path / "elastic.csv"
    path.write_text("N,mu,nu,mu_err\n" + "".join(f"{n!r},{m!r},{v!r},{0.01 * m!r}\n"
                                                  for n, m, v in zip(N.tolist(), mu.tolist(), nu.tolist())))
    completed = _run(["--data", path, "--fix", "a=5", "--prior", "eps=uniform:0.5,1", "--samples", 20, "--warmup", 20,
                      "--chains", 2, "--no-plot", "--out", tmp_path / "out"])
    assert completed.returncode in (0, 3), completed.stderr[-3000:]
    record = json.loads((tmp_path / "out" / "posterior.json").read_text())
    assert list(record["summary"]) == ["eps"] and record["profile_likelihood"]["bound"] == {"eps": 1.0}
    assert record["prior"] == {"eps": {"distribution": "uniform", "low": 0.5, "high": 1.0}}
    assert 0 < record["summary"]["eps"]["q05"] <= record["summary"]["eps"]["q95"] <= 1
    # Printed with the digits its standard deviation needs: a posterior within 1e-7 of 1 is not "1, 1, 1".
    q05 = f"{record['summary']['eps']['q05']:.12g}"[:9]
    assert q05.startswith("0.99999") and q05 in completed.stdout.split("\n  eps ")[1].splitlines()[0], completed.stdout


def test_default_command_writes_everything_and_mixes(tmp_path, monkeypatch):
    (tmp_path / "notes.txt").write_text("the user's own file\n")
    titles, save = [], matplotlib.figure.Figure.savefig
    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", lambda figure, path, **options: (
        titles.append((figure.get_suptitle() or figure.axes[0].get_title()).replace("\n", " ")),
        save(figure, path, **options)))
    completed = _run(["--data", str(BUNDLED), "--out", str(tmp_path)])
    assert len(titles) == 2 and all("synthetic_bagnold.csv" in title for title in titles), titles
    assert completed.returncode == 0, completed.stderr[-3000:]
    assert "profile likelihood (granjax.fit, a result to trust) beside the posterior:" in completed.stdout
    record = json.loads((tmp_path / "posterior.json").read_text())
    assert {"summary", "rhat", "ess", "n_samples", "chains", "seed", "prior", "data", "synthetic", "timings"} <= set(
        record)
    assert set(record["summary"]) == {"eps", "a"}
    for name, summary in record["summary"].items():
        assert set(summary) == {"mean", "std", "q05", "q50", "q95"}
        assert summary["q05"] < summary["q50"] < summary["q95"]
        # fit.json's names for the same quantities, here and in the profile likelihood beside it.
        assert (record[name], record[f"{name}_std"]) == (summary["mean"], summary["std"])
        low, high = record["intervals"][name]["95%"]
        assert low < summary["q05"] < summary["q95"] < high
        assert set(record["profile_likelihood"]["intervals"][name]) == set(record["intervals"][name])
        assert record["profile_likelihood"][name] == pytest.approx(summary["mean"], abs=summary["std"])
    # The requirement on the defaults: ESS >= 2000 for every parameter on the bundled data.
    assert min(record["ess"].values()) >= 2000, record["ess"]
    assert max(record["rhat"].values()) <= 1.01
    assert record["synthetic"] is True and record["n_samples"] == 1000 and record["chains"] == 4
    assert record["prior"]["eps"] == {"distribution": "uniform", "low": 0.0, "high": 1.0}
    for name in ("corner.png", "predictive.png"):
        assert (tmp_path / name).stat().st_size > 10_000
    assert (tmp_path / "notes.txt").read_text() == "the user's own file\n"
    # The progress report: a line at the end of the warm-up (one call of blackjax's), one at each tenth of the draws.
    steps = re.findall(r"(warm-up|draws) (\d+)/", completed.stderr)
    assert steps == [("warm-up", "500")] + [("draws", str(100 * j)) for j in range(1, 11)]
    # The compilation is timed where it happens: the progress line says what timings["compile"] says.
    printed = float(re.search(r"compiled \((\d+\.\d) s\)", completed.stderr).group(1))
    assert printed == pytest.approx(record["timings"]["compile"], abs=0.15)
    assert "compile_after_fit" not in record["timings"]
    _check_saved_draws(tmp_path, record)


def _check_saved_draws(out, record):
    """draws.npz and posterior.nc hold the draws the summaries were made from, and the sampler's statistics."""
    saved = np.load(out / "draws.npz")
    for name in ("eps", "a"):
        assert saved[name].shape == (4, 1000)
        assert float(saved[name].mean()) == pytest.approx(record["summary"][name]["mean"], rel=1e-12)
        assert float(np.quantile(saved[name], 0.95)) == pytest.approx(record["summary"][name]["q95"], rel=1e-12)
    assert int(saved["diverging"].sum()) == record["divergences"]
    np.testing.assert_array_equal(saved["step_size"][:, 0], record["step_size"])
    assert list(saved["names"]) == ["eps", "a"]
    arviz = pytest.importorskip("arviz")
    inference = arviz.from_netcdf(out / "posterior.nc")
    assert {"posterior", "sample_stats", "observed_data"} <= set(inference.groups())
    np.testing.assert_array_equal(inference.posterior["eps"].values, saved["eps"])
    np.testing.assert_array_equal(inference.sample_stats["diverging"].values, saved["diverging"])
    np.testing.assert_array_equal(inference.observed_data["mu"].values, data.load(BUNDLED).mu)


@pytest.mark.parametrize("arguments, message", [
    (["--nu-max", "2"], "--nu-max: nu_max = 2 is outside its valid range (0, 1]"),
    (["--chains", "1"], "--chains must be an integer >= 2"),
    (["--prior", "a=gamma:1,2"], "--prior a=gamma:1,2: unknown distribution 'gamma'; give one of uniform, log-uniform"),
    (["--prior", "a=normal:5"], "--prior a=normal:5: normal takes two numbers MEAN,STD"),
    (["--prior", "a"], "--prior takes NAME=DISTRIBUTION:P1,P2"),
    (["--prior", "a=uniform:5,1"], "--prior a=uniform:5,1: Uniform needs finite low < high, not (5.0, 1.0)"),
    (["--prior", "a=log-uniform:0,5"], "LogUniform needs 0 < low, not low = 0.0"),
    (["--prior", "b=uniform:0,1"], "--prior: priors: b not a free parameter; the free parameters are eps, a"),
    (["--prior", "a=uniform:-5,-1"], "--prior: priors: the prior of a on [-5, -1] has no mass inside the range"),
    (["--prior", "a=uniform:0,9", "--prior", "a=uniform:1,9"], "--prior a given twice"),
])
def test_bad_settings_exit_2_with_one_line_and_write_nothing(tmp_path, arguments, message):
    completed = _run([*arguments, "--out", str(tmp_path / "out"), "--no-plot"])
    assert completed.returncode == 2 and message in completed.stderr, completed.stderr
    assert len(completed.stderr.strip().splitlines()) == 1 and not (tmp_path / "out").exists()


def test_the_chains_start_inside_a_prior_that_lies_beyond_the_fits_scan_ranges():
    """A prior with mass in the range but none in the scan's (a in [2000, 3000], or below 1e-4) is a valid prior:
    the chains start where it has its mass, each at a finite density."""
    from granjax.posterior import _sample

    problem = fit.Problem(data.load(BUNDLED))
    for prior, (low, high) in ((posterior.LogUniform(2000.0, 3000.0), (2000.0, 3000.0)),
                               (posterior.Uniform(-5.0, 1e-4), (0.0, 1e-4))):
        density = posterior.log_density(problem, {"a": prior})
        starts = _sample._starts(density, 4, np.random.default_rng(0))
        assert np.all(np.isfinite(density.on_host(starts)))
        a = density.natural(starts)[:, 1]
        assert np.all((low < a) & (a <= high)), a


def test_a_fit_outside_the_prior_is_named_as_what_cuts_the_posterior_off():
    """Data made at a = 3000 put the fit there, beyond the default prior's a <= 1000: the draws pile up at 1000."""
    sample_bagnold = commands.script("sample_bagnold")
    priors = {"eps": posterior.Uniform(0.0, 1.0), "a": posterior.LogUniform(1e-3, 1e3)}
    result = types.SimpleNamespace(priors=priors)
    assert sample_bagnold.outside_priors(result, types.SimpleNamespace(values={"eps": 0.95, "a": 5.0})) == []
    (line,) = sample_bagnold.outside_priors(result, types.SimpleNamespace(values={"eps": 0.949, "a": 2978.4}))
    assert line.startswith("the fit's a = 2978.4 lies outside the support [0.001, 1000] of its prior "
                           "{'distribution': 'log-uniform', 'low': 0.001, 'high': 1000.0}: the posterior is cut off")


def test_missing_mu_err_exits_2_with_one_line(tmp_path):
    csv = tmp_path / "no_errors.csv"
    write_csv(csv, 0.95, 5.0, (0.4,), with_errors=False)
    completed = _run(["--data", str(csv), "--out", str(tmp_path / "out"), "--no-plot"])
    assert completed.returncode == 2
    lines = completed.stderr.strip().splitlines()
    assert len(lines) == 1 and "mu_err" in lines[0] and "Traceback" not in completed.stderr
    assert not (tmp_path / "out").exists()


def test_chains_that_did_not_mix_exit_3_and_say_why(tmp_path):
    completed = _run(["--data", str(BUNDLED), "--out", str(tmp_path), "--samples", "8", "--warmup", "0",
                      "--no-plot"])
    assert completed.returncode == 3, completed.stderr[-3000:]
    record = json.loads((tmp_path / "posterior.json").read_text())
    assert record["status"] != "mixed" and record["problems"]
    assert "no result to trust" in completed.stderr


def test_draws_that_mix_on_data_whose_unit_is_in_doubt_exit_3_and_say_why(tmp_path):
    """A density in g/cm^3 under a bare header, read as kg/m^3: a falls a thousandfold, inside its prior, and the
    chains mix; the result is still not to trust."""
    rate = np.geomspace(200.0, 20000.0, 12)  # every point above its onset: no kink for the chains to diverge on
    N = np.asarray(granjax.flow_bagnold_number(0.5, 1000.0, 1.3e-3, rate, 1e-3))
    mu = np.asarray(granjax.mu(N, 0.93, 6.0, 0.5)) * np.exp(0.03 * np.sin(np.arange(12.0)))
    csv = tmp_path / "bare_rho.csv"
    csv.write_text("shear_rate,viscosity,rho_p,d,nu,mu,mu_err\n" + "".join(
        f"{r:.17g},0.001,1.0,0.0013,0.5,{m:.17g},{0.03 * m:.17g}\n" for r, m in zip(rate, mu)))
    completed = _run(["--data", str(csv), "--out", str(tmp_path / "out"), "--no-plot"])
    record = json.loads((tmp_path / "out" / "posterior.json").read_text())
    assert completed.returncode == 3 and record["status"] == "mixed", completed.stderr[-3000:]
    assert record["doubts"] == ["rho_p runs down to 1 kg/m^3, outside the plausible laboratory range 100 to 25000 "
                                "kg/m^3: is it in g/cm^3?"]
    assert "no result to trust (the data look mis-scaled: rho_p runs down to 1 kg/m^3" in completed.stderr
    assert "likely cause: the data: a column whose unit they do not state (SI taken)" in completed.stderr


def test_the_divergent_fraction_decides_the_status():
    """Independent normal draws (R-hat ~1, ESS ~ the draws) with divergences marked: trusted up to 1 %."""
    dataset = data.load(BUNDLED)
    problem = fit.Problem(dataset)
    rng = np.random.default_rng(3)
    shape = (4, 1000)
    for marked, status in ((40, posterior.Status.MIXED), (41, posterior.Status.DIVERGENT)):
        divergent = np.zeros(shape, bool)
        divergent.flat[rng.choice(divergent.size, marked, replace=False)] = True
        chains = posterior.Chains(z=rng.normal(size=(*shape, 2)), log_density=np.zeros(shape), divergent=divergent,
                                  integration_steps=np.full(shape, 3), acceptance=np.full(shape, 0.8),
                                  step_size=np.full(4, 0.5), inverse_mass_matrix=np.ones((4, 2, 2)), timings={})
        result = posterior.from_chains(problem, chains, (None, None), seed=0, samples=1000, warmup=0, timings={})
        assert result.status is status, (marked, result.report())
        assert (status is posterior.Status.DIVERGENT) == any("divergent, above 1%" in p for p in result.problems)


def test_results_are_written_whole_before_the_figures(tmp_path, monkeypatch):
    """A figure that fails is a bug (not bad input): the results are there, whole; a failed write leaves the old file."""
    monkeypatch.setattr(granjax.plot, "corner", lambda *arguments, **options: math.log(-1.0))
    completed = _run(["--data", str(BUNDLED), "--out", str(tmp_path), "--samples", "8", "--warmup", "0"])
    assert completed.returncode == 1 and "corner.png could not be drawn" in completed.stderr, completed.stderr
    assert "Traceback" in completed.stderr
    record = json.loads((tmp_path / "posterior.json").read_text())
    assert record["n_samples"] == 8 and np.load(tmp_path / "draws.npz")["eps"].shape == (4, 8)
    assert record["exit_status"] == 1 and (tmp_path / "predictive.png").exists(), "the other figure is still drawn"

    def cut(path):
        path.write_text('{"cut": ')
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        commands.script("_cli").write_atomically(tmp_path / "posterior.json", cut, mode=None)
    assert json.loads((tmp_path / "posterior.json").read_text()) == record
    names = {path.name for path in tmp_path.iterdir()}
    assert {"draws.npz", "posterior.json"} <= names and not any(name.startswith(".") for name in names)


def test_a_set_below_the_onset_is_divergent_and_exits_3_with_advice(tmp_path):
    """Every point below N0: the data bound a from one side only; about half the transitions diverge at the defaults
    (1728 of 4000 with seed 0, and R-hat of a 1.02). The divergences decide the status, and their advice is given.
    Exit 0 is allowed only with the exact grid's quantiles (5 Monte Carlo errors, as above)."""
    csv = write_csv(tmp_path / "below_onset.csv", 0.95, 5.0, (0.375, 0.555), N_range=(3.0, 60.0), seed=1)
    dataset = data.load(csv)
    onset = granjax.bagnold_number(0.0, 0.95, 5.0, dataset.nu)
    assert np.all(dataset.N < onset)
    completed = _run(["--data", str(csv), "--out", str(tmp_path / "out"), "--no-plot"])
    record = json.loads((tmp_path / "out" / "posterior.json").read_text())
    if completed.returncode == 0:
        reference, coarse = exact(dataset, 400), exact(dataset, 200)
        for parameter in ("eps", "a"):
            for q, key in zip(QUANTILES, ("q05", "q50", "q95")):
                expected = reference.quantile(parameter, q)
                error = math.sqrt(q * (1 - q) / record["ess"][parameter]) / reference.density_at(parameter, expected)
                assert abs(record["summary"][parameter][key] - expected) <= SIGMAS * error + abs(
                    expected - coarse.quantile(parameter, q))
    assert completed.returncode == 3, completed.stderr[-3000:]
    assert record["status"] == "divergent" and record["divergences"] > 0.01 * 4 * 1000
    assert "target acceptance" in completed.stderr and "reparametrisation" in completed.stderr
