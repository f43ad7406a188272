"""Closures in the fit, and fits/compare_models.py: the law that made the data wins, nested models are tested."""

import dataclasses
import json
import re
import pathlib

import numpy as np
import pytest
from scipy import stats

import granjax
from granjax import data, fit
from tests.support import commands, scipy_fit

ROOT = pathlib.Path(__file__).resolve().parents[1]
SETS = {"barnocki-davis": ROOT / "data" / "synthetic_bagnold.csv",
        "exponential": ROOT / "data" / "synthetic_exponential.csv"}


def run(arguments):
    return commands.in_process("compare_models", arguments)


@pytest.fixture(scope="module")
def compared(tmp_path_factory):
    """compare_models.py on each bundled set, with the per-fluid variant; figures for the paper's set only."""
    runs = {}
    for law, path in SETS.items():
        out = tmp_path_factory.mktemp(law)
        plotting = [] if law == "barnocki-davis" else ["--no-plot"]
        completed = run(["--data", str(path), "--out", str(out), "--per", "a=fluid", *plotting])
        runs[law] = (completed, out)
    return runs


# -- the closures as fit models ------------------------------------------------------------------

def test_the_command_line_laws_are_the_models():
    assert commands.script("_cli").LAWS == tuple(fit.MODELS)


def test_exponential_fit_agrees_with_scipy_least_squares_and_brentq():
    dataset = data.load(SETS["exponential"])
    result = fit.fit(dataset, model=fit.EXPONENTIAL)
    assert result.trusted and result.model == "exponential"
    params, covariance, chi2 = scipy_fit.fit(dataset.N, dataset.mu, dataset.nu, dataset.mu_err, law="exponential",
                                             start=(0.9, 10.0))
    np.testing.assert_allclose([result["eps"], result["a"]], params, rtol=1e-6)
    np.testing.assert_allclose(result.covariance, covariance, rtol=1e-4)
    assert result.chi2 == pytest.approx(chi2, rel=1e-9)


def test_scipy_exponential_reference_agrees_with_granjax():
    N = np.geomspace(1e-2, 1e6, 30)
    nu = np.linspace(0.05, 0.7, 30)
    np.testing.assert_allclose(scipy_fit.mu(N, 0.93, 7.0, nu, law="exponential"),
                               granjax.mu(N, 0.93, 7.0, nu, law="exponential"), rtol=1e-12)


def softening_law(St, eps, a, b):
    """e = eps (St / (St + a))^b."""
    return eps * (St / (St + a)) ** b


def growing_length(e, nu, c):
    """L/d = 1 + c nu e^2."""
    return 1 + c * nu * e * e


def test_a_users_closure_is_fitted_with_its_own_parameters(tmp_path):
    """Data made by a user's law and correlation length at known parameters: the fit recovers them."""
    model = fit.closure_model(softening_law, growing_length,
                              (fit.ModelParameter("b", 0.0, np.inf, (0.1, 10.0)),
                               fit.ModelParameter("c", 0.0, np.inf, (0.01, 100.0))))
    assert model.names == ("eps", "a", "b", "c") and model.name == "softening_law+growing_length"
    truth = {"eps": 0.9, "a": 4.0, "b": 1.5, "c": 3.0}
    N = np.tile(np.geomspace(5.0, 5e4, 30), 2)
    nu = np.repeat([0.35, 0.6], 30)
    mu = np.asarray(granjax.mu(N, truth["eps"], truth["a"], nu, law=softening_law,
                               correlation_length=growing_length, parameters={"b": 1.5, "c": 3.0}))
    noisy = mu * np.random.default_rng(7).lognormal(0.0, 0.002, mu.shape)
    dataset = data.BagnoldData.from_arrays(N=N, mu=noisy, nu=nu, mu_err=0.002 * noisy)
    result = fit.fit(dataset, model=model)
    assert result.trusted, result.problems
    for name, value in truth.items():
        assert abs(result[name] - value) < 4 * result.std[name], (name, result[name], result.std[name])
    # The fitted curve is granjax.mu's at the fitted values: one model, not a copy.
    fitted = {k: result[k] for k in ("b", "c")}
    np.testing.assert_allclose(
        noisy - result.residuals * dataset.mu_err,
        granjax.mu(N, result["eps"], result["a"], nu, law=softening_law, correlation_length=growing_length,
                   parameters=fitted), rtol=1e-12)


def test_closure_model_says_which_parameter_is_missing_or_unused():
    with pytest.raises(fit.FitError, match="b: needed"):
        fit.closure_model(softening_law)
    with pytest.raises(fit.FitError, match="z: not arguments"):
        fit.closure_model("exponential", parameters=(fit.ModelParameter("z", 0.0, 1.0, (0.1, 0.9)),))
    with pytest.raises(fit.FitError, match="law"):
        fit.closure_model("hertz")


def test_a_closure_that_ignores_a_has_no_a():
    def saturating(St, eps, b):
        return eps * St / (St + b)

    model = fit.closure_model(saturating, parameters=(fit.ModelParameter("b", 0.0, np.inf, (0.1, 100.0)),))
    assert model.names == ("eps", "b")
    N, nu = np.geomspace(1, 1e4, 5), np.full(5, 0.4)
    np.testing.assert_array_equal(model.stress_ratio(N, nu, 0.74, eps=0.9, b=3.0),
                                  granjax.mu(N, 0.9, 1.0, nu, law=saturating, parameters={"b": 3.0}))


def test_closures_of_the_same_source_never_share_a_kernel():
    """Two laws with the same source text but different closed-over values give their own residuals."""
    def made(power):
        def law(St, eps, a):
            return eps * (St / (St + a)) ** power  # same source, different value of power
        return law

    dataset = data.BagnoldData.from_arrays(N=[300.0, 3e3, 3e4], mu=[0.5, 0.3, 0.25], nu=0.5, name="three points")
    z = np.array([[1.5, 0.5]])
    first, second = (fit.Problem(dataset, model=fit.closure_model(made(p))).evaluate(z)[0] for p in (1.0, 2.0))
    assert not np.allclose(first, second)
    np.testing.assert_array_equal(first, fit.Problem(dataset, model=fit.closure_model(made(1.0))).evaluate(z)[0])


def test_compare_gives_each_models_own_fit():
    dataset = data.load(SETS["exponential"])
    # A model by its name in fit.MODELS, as --law names it, is that model.
    comparison = fit.compare(dataset, {"bd": {"model": fit.BARNOCKI_DAVIS}, "exp": {"model": "exponential"},
                                       "exp per": {"model": fit.EXPONENTIAL, "per": {"a": "fluid"}}})
    alone = fit.fit(dataset, model=fit.EXPONENTIAL)
    assert comparison.results["exp"].values == alone.values and comparison.results["exp"].chi2 == alone.chi2
    assert comparison.best in ("exp", "exp per")
    assert sum(comparison.weights.values()) == pytest.approx(1.0)
    (test,) = comparison.tests
    assert (test.null, test.alternative, test.dof) == ("exp", "exp per", 1)
    assert test.statistic == pytest.approx(alone.chi2 - comparison.results["exp per"].chi2, rel=1e-12)
    assert test.p_value == pytest.approx(stats.chi2.sf(test.statistic, 1), rel=1e-10)


    # Wilks' test of two optima, one of which is not to trust, is not to trust either: the table says so.
    stalled = {**comparison.results, "exp per": dataclasses.replace(comparison.results["exp per"],
                                                                    status=fit.Status.STALLED)}
    table = dataclasses.replace(comparison, results=stalled).table()
    assert "exp inside exp per: statistic" in table and "(not to trust: exp per gives no result to trust)" in table
    assert "(not to trust" not in comparison.table()


def test_a_column_of_one_label_nests_no_model_and_bad_variants_or_models_say_what_is_wrong():
    """With one fluid, a per fluid is the shared a: the two fits have the same parameters, and no test is made."""
    water = data.load(SETS["barnocki-davis"])
    water = data.BagnoldData.from_arrays(**{name: getattr(water, name)[water.fluid == "water"]
                                            for name in ("N", "mu", "nu", "mu_err", "fluid")}, name="water")
    comparison = fit.compare(water, {"shared": {}, "a per fluid": {"per": {"a": "fluid"}}}, intervals=False)
    assert comparison.tests == () and comparison.results["a per fluid"].k == comparison.results["shared"].k
    with pytest.raises(fit.FitError, match=re.escape("compare: variants must be {name: keyword arguments of "
                                                     "granjax.fit.fit} or (name, arguments) pairs")):
        fit.compare(water, ["barnocki-davis"])
    with pytest.raises(fit.FitError, match=re.escape("model must be a granjax.fit.Model (granjax.fit.closure_model "
                                                     "makes one of a closure) or the name of one of granjax.fit.MODELS "
                                                     "(barnocki-davis, exponential), not 'exp'")):
        fit.fit(water, model="exp")


def test_likelihood_ratio_with_unit_weights_uses_the_ratio_of_chi2():
    dataset = data.load(SETS["barnocki-davis"])
    unweighted = data.BagnoldData.from_arrays(N=dataset.N, mu=dataset.mu, nu=dataset.nu, fluid=dataset.fluid)
    null = fit.fit(unweighted)
    alternative = fit.fit(unweighted, per={"a": "fluid"})
    test = fit.likelihood_ratio(null, alternative)
    assert test.statistic == pytest.approx(len(dataset) * np.log(null.chi2 / alternative.chi2), rel=1e-12)
    with pytest.raises(ValueError, match="cannot contain"):
        fit.likelihood_ratio(alternative, null)


@pytest.mark.parametrize("law", list(SETS))
def test_the_comparison_picks_the_law_that_made_each_set(compared, law):
    completed, out = compared[law]
    assert completed.returncode == 0, completed.stderr
    record = json.loads((out / "comparison.json").read_text())
    by_name = {model["name"]: model for model in record["models"]}
    assert set(by_name) == {"barnocki-davis", "barnocki-davis, a per fluid", "exponential",
                            "exponential, a per fluid"}
    assert by_name[record["best"]]["model"] == law
    converged = [m for m in record["models"] if m["status"] == "converged" and m["identifiability"] == "identifiable"]
    assert record["best"] == min(converged, key=lambda m: m["aicc"])["name"]
    other = next(m for m in record["models"] if m["model"] != law and "per" not in m["name"])
    assert other["aic"] - by_name[law]["aicc"] > 4, "the wrong law should lose clearly on 40 points at 5 % noise"
    assert record["synthetic"] is True and "SYNTHETIC" in completed.stdout
    assert "best by AICc: " + record["best"] in completed.stdout
    best_aic = by_name[record["best"]]["aicc"]
    tied = [m["name"] for m in converged if m["name"] != record["best"] and m["aicc"] - best_aic < 2]
    assert record["indistinguishable"] == tied
    assert ("AICc cannot tell" in completed.stdout) == bool(tied) and record["verdict"] in completed.stdout
    # On each set, the law's fit with a per fluid adds a parameter that the set (one a for both fluids) does not
    # need: its AICc lies within 2 of the shared fit's, and the comparison must say that AICc cannot tell them apart.
    assert {law, f"{law}, a per fluid"} == {record["best"], *tied}


def test_comparison_json_schema(compared):
    _, out = compared["barnocki-davis"]
    record = json.loads((out / "comparison.json").read_text())
    for model in record["models"]:
        # Each model's record is the one fit.json holds for its fit (FitResult.to_dict), with its name and weight.
        assert {"name", "akaike_weight", "model", "names", "chi2", "dof", "aic", "aicc", "bic", "covariance", "intervals",
                "p_value", "per", "status"} <= set(model)
        assert "law" not in model and "params" not in model
        for name in model["names"]:
            assert isinstance(model[name], float) and isinstance(model[f"{name}_std"], float), name
    tests = record["likelihood_ratio_tests"]
    assert {(t["null"], t["alternative"]) for t in tests} == {
        ("barnocki-davis", "barnocki-davis, a per fluid"), ("exponential", "exponential, a per fluid")}
    for t in tests:
        models = {m["name"]: m for m in record["models"]}
        assert t["statistic"] == pytest.approx(models[t["null"]]["chi2"] - models[t["alternative"]]["chi2"])
    assert (out / "comparison.png").stat().st_size > 20_000


@pytest.mark.parametrize("arguments, message", [
    (["--per", "a=colour"], "colour"),
    (["--per", "z=fluid"], "z"),
    (["--fix", "eps=2"], "eps"),
    (["--data", "no/such.csv"], "no such file"),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, arguments, message):
    out = tmp_path / "out"
    completed = run([*arguments, "--out", str(out), "--no-plot"])
    assert completed.returncode == 2, completed.stdout + completed.stderr
    assert message in completed.stderr and "Traceback" not in completed.stderr
    assert len(completed.stderr.strip().splitlines()) == 1, completed.stderr
    assert not out.exists()


def _above_eps(St, eps, a):
    return 1.05 * eps * St / (St + a)


def _folding_length(e, nu):
    """L/d = 1 + 1e3 e^8: N(St) then falls over a range of St, and the inverse has several roots."""
    return 1 + 1e3 * e**8


def test_fit_compare_and_sample_refuse_a_closure_that_fails_check_closure():
    """The condition is named, before anything is compiled (a FitError: exit 2 from the commands)."""
    from granjax import posterior

    dataset = data.BagnoldData.from_arrays(N=np.geomspace(1.0, 1e5, 12), mu=np.linspace(0.8, 0.3, 12), nu=0.4,
                                           mu_err=np.full(12, 0.01))
    for model, condition in ((fit.closure_model(_above_eps), "exceeds eps"),
                             (fit.closure_model("exponential", _folding_length), "N(St) does not rise")):
        for run in (lambda: fit.fit(dataset, model=model), lambda: fit.compare(dataset, {"m": {"model": model}}),
                    lambda: posterior.sample(dataset, model=model, progress=False)):
            with pytest.raises(fit.FitError, match=f"check_closure over the data's range.*{re.escape(condition)}"):
                run()


def test_a_law_with_a_bound_parameter_is_a_model_without_it():
    import functools

    bound = fit.closure_model(functools.partial(softening_law, b=1.5))
    assert bound.names == ("eps", "a")
    free = fit.closure_model(functools.partial(softening_law, b=1.5),
                             parameters=(fit.ModelParameter("b", 0.0, np.inf, (0.1, 10.0)),))
    assert free.names == ("eps", "a", "b")
    N, nu = np.geomspace(1, 1e4, 5), np.full(5, 0.4)
    np.testing.assert_array_equal(bound.stress_ratio(N, nu, 0.74, eps=0.9, a=2.0),
                                  free.stress_ratio(N, nu, 0.74, eps=0.9, a=2.0, b=1.5))


def test_a_comparison_with_no_result_to_trust_warns_by_model_name_in_one_line_each(tmp_path):
    """A density in g/cm^3 under a bare header: every model's fit is in doubt; each says so on a line that names it,
    not in Python's warning format (a file, a line number and the source line: it reads as a crash)."""
    rate = np.geomspace(200.0, 20000.0, 12)
    N = np.asarray(granjax.flow_bagnold_number(0.5, 1000.0, 1.3e-3, rate, 1e-3))
    mu = np.asarray(granjax.mu(N, 0.93, 6.0, 0.5)) * np.exp(0.03 * np.sin(np.arange(12.0)))
    path = tmp_path / "bare_rho.csv"
    path.write_text("shear_rate,viscosity,rho_p,d,nu,mu,mu_err\n" + "".join(
        f"{r:.17g},0.001,1.0,0.0013,0.5,{m:.17g},{0.03 * m:.17g}\n" for r, m in zip(rate, mu)))
    completed = run(["--data", path, "--out", tmp_path / "out", "--no-plot"])
    assert completed.returncode == 3, completed.stderr
    lines = completed.stderr.splitlines()
    assert [line.split(":")[1].strip() for line in lines if line.startswith("WARNING: ") and "no result" in line] == [
        "barnocki-davis", "exponential"]
    assert "RuntimeWarning" not in completed.stderr and "_compare.py" not in completed.stderr


def test_three_points_leave_every_trusted_fit_unranked_and_say_why_not_that_they_are_untrusted(tmp_path):
    """With 3 points for 2 parameters AICc = AIC + 2K(K+1)/(n-K-1) is undefined: both laws fit, each a result to
    trust, and the comparison ranks neither. The verdict and the command's last line give that reason, and no
    line calls the fits untrusted."""
    N = np.array([200.0, 1000.0, 5000.0])
    mu = np.asarray(granjax.mu(N, 0.9, 3.0, 0.5)) * np.array([1.02, 0.98, 1.01])
    path = tmp_path / "three.csv"
    path.write_text("N,mu,nu,mu_err\n" + "".join(f"{n:.17g},{m:.17g},0.5,{0.03 * m:.17g}\n" for n, m in zip(N, mu)))
    completed = run(["--data", path, "--out", tmp_path / "out", "--no-plot"])
    assert completed.returncode == 3, completed.stderr
    record = json.loads((tmp_path / "out" / "comparison.json").read_text())
    assert [model["trusted"] for model in record["models"]] == [True, True]
    assert record["best"] is None
    assert record["left_out"] == {name: "AICc undefined: 3 points for K = 2 parameters estimated"
                                  for name in ("barnocki-davis", "exponential")}
    assert record["verdict"].startswith("best by AICc: none (no model can be ranked); not ranked: barnocki-davis "
                                        "(AICc undefined: 3 points for K = 2 parameters estimated)")
    last = completed.stderr.strip().splitlines()[-1]
    assert last == ("compare_models.py: no model can be ranked (barnocki-davis: AICc undefined: 3 points for K = 2 "
                    "parameters estimated; exponential: AICc undefined: 3 points for K = 2 parameters estimated)")
    assert "no result to trust" not in completed.stderr


def test_the_table_warns_of_a_trusted_fit_that_does_not_describe_the_data_within_mu_err():
    """3 % scatter under mu_err of 0.3 %: both laws fit, each a result to trust, with p far below 1e-3. The table's
    status says "trusted"; a line per model below it says that the model does not describe the data within mu_err."""
    N = np.geomspace(100.0, 1e4, 24)
    mu = np.asarray(granjax.mu(N, 0.9, 3.0, 0.5)) * (1 + 0.03 * np.sin(np.arange(24.0)))
    compared = fit.compare({"N": N, "nu": 0.5, "mu": mu, "mu_err": 0.003 * mu},
                           {"barnocki-davis": {}, "exponential": {"model": fit.EXPONENTIAL}}, intervals=False)
    table = compared.table().splitlines()
    for name, result in compared.results.items():
        assert result.trusted and result.p_value < 1e-3
        assert f"warning: {name}: {result.misfit}" in table
        assert result.misfit.startswith(f"chi2 = {result.chi2:.4g} on {result.dof} dof (p = ")
