"""An optimum on eps = 1, the elastic limit: a constrained optimum, checked against a brute force that shares no
code with granjax (tests/support/scipy_fit.py: the paper's formulas in plain NumPy, brentq, scipy's optimizers)."""

import json
import warnings

import numpy as np
import pytest
from scipy.optimize import brentq, minimize_scalar

import granjax
from granjax import data, fit
from tests.support import brute_force, commands, scipy_fit

N = np.geomspace(30, 3e4, 30)
NU = np.tile([0.4, 0.5, 0.6], 10)


def _made_at_the_elastic_limit():
    """30 points made at eps = 1 exactly, a = 3, 2 % noise (seed 2: its optimum lies on eps = 1)."""
    mu = np.asarray(granjax.mu(N, 1.0, 3.0, NU))
    noisy = mu * (1 + 0.02 * np.random.default_rng(2).standard_normal(30))
    return data.BagnoldData.from_arrays(N=N, mu=noisy, nu=NU, mu_err=0.02 * mu, name="elastic limit"), noisy, 0.02 * mu


def _chi2(eps, a, mu, sigma):
    r = (scipy_fit.mu(N, eps, a, NU) - mu) / sigma
    return float(r @ r)


def _profile(eps, mu, sigma):
    """min over a of chi^2 at eps (brute force: bounded Brent in ln a)."""
    solution = minimize_scalar(lambda log_a: _chi2(eps, np.exp(log_a), mu, sigma), bounds=(np.log(0.5), np.log(20)),
                               method="bounded", options={"xatol": 1e-12})
    return float(solution.fun), float(np.exp(solution.x))


@pytest.fixture(scope="module")
def at_the_limit():
    dataset, mu, sigma = _made_at_the_elastic_limit()
    return fit.fit(dataset), mu, sigma


def test_an_optimum_on_eps_1_is_converged_at_the_bound_and_agrees_with_the_brute_force(at_the_limit):
    result, mu, sigma = at_the_limit
    assert result.converged and result.trusted and result.has_optimum
    assert result.identifiability is fit.Identifiability.AT_BOUND and result.bound == {"eps": 1.0}
    assert any("physical bound" in note for note in result.notes)
    chi2_bound, a_bound = _profile(1.0, mu, sigma)
    assert result.chi2 == pytest.approx(chi2_bound, rel=1e-7)
    assert result["a"] == pytest.approx(a_bound, rel=1e-6) and result["eps"] == 1.0
    # The constrained optimum: chi^2 rises into the range, at every depth (the profile, brute force).
    for eps in (1 - 1e-9, 1 - 1e-6, 1 - 1e-3, 0.99, 0.9):
        assert _profile(eps, mu, sigma)[0] > chi2_bound
    # scipy's bounded least squares from several starts reaches no lower chi^2.
    for start in ((0.9, 1.0), (0.5, 10.0), (0.99, 3.0)):
        x, _, chi2 = scipy_fit.fit(N, mu, NU, sigma=sigma, start=start)
        assert chi2 >= result.chi2 * (1 - 1e-7), (start, x, chi2)
    # a's standard error from the curvature with eps held: sqrt(2 / (d^2 chi^2 / da^2)) at eps = 1.
    h = 1e-4 * a_bound
    curvature = (_chi2(1.0, a_bound + h, mu, sigma) - 2 * chi2_bound + _chi2(1.0, a_bound - h, mu, sigma)) / h**2
    assert result.std["a"] == pytest.approx(np.sqrt(2 / curvature), rel=1e-4)
    # The information criteria count eps among the parameters estimated.
    assert result.dof == 28 and result.aic == pytest.approx(result.chi2 + 4)


def test_the_record_names_each_start_value_by_its_own_parameter_after_one_settles_on_its_bound():
    dataset, _, _ = _made_at_the_elastic_limit()
    result = fit.fit(dataset, start={"eps": 0.8, "a": 3.0}, intervals=False)
    assert result.bound == {"eps": 1.0} and result.names == ("a",)
    assert result.start == (0.8, 3.0) and result.to_dict()["start"] == {"eps": 0.8, "a": 3.0}


def test_the_bound_parameters_interval_is_one_sided_and_ends_where_its_profile_crosses(at_the_limit):
    result, mu, sigma = at_the_limit
    chi2_bound = result.chi2
    for level, threshold in (("68.27%", 1.0), ("95%", 3.841458820694124)):
        low, high = result.intervals["eps"][level]
        assert high == 1.0 and 0 < low < 1
        assert _profile(low, mu, sigma)[0] - chi2_bound == pytest.approx(threshold, rel=1e-4)
    record = result.to_dict()
    assert record["bound"] == {"eps": 1.0} and record["eps"] == 1.0 and record["eps_std"] is None
    assert record["intervals"]["eps"]["95%"][1] == 1.0 and record["identifiability"] == "at_bound"
    assert "on its physical bound" in result.report()
    # The printed ends keep the digits that tell the low end from the bound (the interval's width gives them).
    low = result.intervals["eps"]["95%"][0]
    printed = result.report().split("on its physical bound")[1].split("95%: [")[1].split(",")[0]
    assert printed != "1" and abs(float(printed) - low) <= 1e-3 * (1 - low), printed


def test_the_command_exits_0_at_the_bound(tmp_path):
    dataset, _, _ = _made_at_the_elastic_limit()
    path = tmp_path / "elastic.csv"
    rows = ["N,mu,nu,mu_err"] + [f"{float(n)!r},{float(m)!r},{float(v)!r},{float(e)!r}" for n, m, v, e in
                                  zip(dataset.N, dataset.mu, dataset.nu, dataset.mu_err)]
    path.write_text("\n".join(rows) + "\n")
    completed = commands.in_process("fit_bagnold", ["--data", str(path), "--no-plot", "--out", str(tmp_path / "out")])
    assert completed.returncode == 0, completed.stderr
    record = json.loads((tmp_path / "out" / "fit.json").read_text())
    assert record["bound"] == {"eps": 1.0} and record["trusted"] and record["exit_status"] == 0


def test_an_optimum_a_hair_inside_eps_1_has_its_interval_ends_where_the_brute_force_profile_crosses():
    """500 points at eps = 1, 0.1 % noise, unit weights, a fixed (seed 6): the optimum lies 1.5e-11 inside the bound,
    where one standard error (2e-7) is 1e4 in z = logit(eps): the profile steps by standard errors of eps, not of z.
    The same optimum, reached twice a hair apart, is not another local minimum."""
    n = 500
    N, nu = np.geomspace(30, 3e4, n), np.resize([0.4, 0.5, 0.6], n)
    mu = np.asarray(granjax.mu(N, 1.0, 5.0, nu)) * (1 + 0.001 * np.random.default_rng(6).standard_normal(n))
    result = fit.fit(data.BagnoldData.from_arrays(N=N, mu=mu, nu=nu, name="a hair inside"), fix={"a": 5.0})
    assert result.trusted and 1 - 1e-9 < result["eps"] < 1 and result.local_minima == ()

    def chi2(eps):
        r = np.asarray(granjax.mu(N, eps, 5.0, nu)) - mu
        return float(r @ r)

    for level, probability in fit.LEVELS.items():
        low, high = result.intervals["eps"][level]
        threshold = fit.delta_chi2_threshold(probability, n, result.chi2, False, 1)
        gap = brentq(lambda x: chi2(1 - x) - result.chi2 - threshold, 1e-12, 1e-3, xtol=1e-20, rtol=1e-12)
        assert high == 1.0 and 1 - low == pytest.approx(gap, rel=1e-6), level


def test_nothing_free_on_the_bound_keeps_the_resolution_check_of_the_intervals():
    """Exact data with unit weights, and errors far below the misfit: chi^2's rounding hides the profile's rise, and
    eps's one-sided intervals would be rounding; as inside the range, none are reported, and a note says why."""
    exact = np.asarray(granjax.mu(N, 1.0, 5.0, NU))
    noisy = exact * (1 + 0.01 * np.random.default_rng(1).standard_normal(len(N)))
    for mu, mu_err, why in ((exact, None, "chi^2 at its floor"), (noisy, 1e-10 * exact, "carries a rounding")):
        dataset = data.BagnoldData.from_arrays(N=N, mu=mu, nu=NU, mu_err=mu_err, name="eps = 1, a fixed")
        with warnings.catch_warnings():
            warnings.simplefilter("error", RuntimeWarning)
            result = fit.fit(dataset, fix={"a": 5.0})
        assert result.bound == {"eps": 1.0} and result.intervals is None, why
        assert any("the profile cannot resolve intervals" in note or "for the profile to resolve intervals" in note
                   for note in result.notes) and any(why in note for note in result.notes), result.notes


def test_a_comparison_ranks_the_better_model_on_its_bound_and_names_what_it_leaves_out():
    """Data of the exponential law at eps = 1 (seed 0: its fit ends there); a third variant stops after one step."""
    mu_true = np.asarray(granjax.mu(N, 1.0, 3.0, NU, law="exponential"))
    mu = mu_true * (1 + 0.02 * np.random.default_rng(0).standard_normal(30))
    sigma = 0.02 * mu_true
    dataset = data.BagnoldData.from_arrays(N=N, mu=mu, nu=NU, mu_err=sigma, name="exponential at eps = 1")
    comparison = fit.compare(dataset, {"barnocki-davis": {"model": fit.BARNOCKI_DAVIS},
                                       "exponential": {"model": fit.EXPONENTIAL},
                                       "one step": {"model": fit.EXPONENTIAL, "max_iterations": 1}}, intervals=False)
    on_bound = comparison.results["exponential"]
    assert on_bound.bound == {"eps": 1.0} and on_bound.has_optimum and on_bound.k == 2 == 30 - on_bound.dof
    brute = minimize_scalar(lambda log_a: float(np.sum(((scipy_fit.mu(N, 1.0, np.exp(log_a), NU, law="exponential")
                                                          - mu) / sigma) ** 2)),
                            bounds=(np.log(0.5), np.log(20)), method="bounded", options={"xatol": 1e-12})
    assert on_bound.chi2 == pytest.approx(brute.fun, rel=1e-7)
    assert set(comparison.weights) == {"barnocki-davis", "exponential"} and comparison.best == "exponential"
    aicc = {name: comparison.results[name].aicc for name in comparison.weights}
    w = {name: np.exp(-(value - aicc["exponential"]) / 2) for name, value in aicc.items()}
    for name in w:
        assert comparison.weights[name] == pytest.approx(w[name] / sum(w.values()), rel=1e-12)
    assert not comparison.results["one step"].converged and "one step" in comparison.left_out
    verdict = comparison.verdict
    assert verdict.startswith("best by AICc: exponential") and "every other ranked model" in verdict
    assert "not ranked: one step (not converged" in verdict and comparison.to_dict()["left_out"] == comparison.left_out
    assert "at bound" in comparison.table()


def test_the_other_parameters_intervals_profile_eps_within_its_range():
    """a's interval ends where chi^2 minimised over eps in (0, 1] (not held at 1) has risen by the threshold. In
    this set (the second of rng 2026's draws) eps comes inside the bound at a's low 95 % end."""
    rng = np.random.default_rng(2026)
    mu_true = np.asarray(granjax.mu(N, 1.0, 3.0, NU))
    mu = [mu_true * (1 + 0.02 * rng.standard_normal(30)) for _ in range(2)][1]
    sigma = 0.02 * mu_true
    result = fit.fit(data.BagnoldData.from_arrays(N=N, mu=mu, nu=NU, mu_err=sigma, name="elastic limit"))
    assert result.bound == {"eps": 1.0}

    def profile_a(a):
        # min over eps <= 1: the bound itself, or inside it (bounded Brent in ln(1 - eps)).
        inside = minimize_scalar(lambda u: _chi2(1 - np.exp(u), a, mu, sigma), bounds=(-40.0, np.log(0.5)),
                                 method="bounded", options={"xatol": 1e-10})
        return min(_chi2(1.0, a, mu, sigma), float(inside.fun))

    for level, threshold in (("68.27%", 1.0), ("95%", 3.841458820694124)):
        for end in result.intervals["a"][level]:
            assert profile_a(end) - result.chi2 == pytest.approx(threshold, rel=1e-4), (level, end)


def test_an_optimum_inside_whose_profile_stays_below_its_threshold_out_to_eps_1_has_an_interval_ending_on_1():
    # Draw 72 of seed 2026 at eps = 1 (benchmarks/coverage_at_the_bound.py): the optimum lies 1.2e-7 inside the
    # bound, and chi^2 at eps = 1 is within the 95 % threshold of it but not the 68.27 % one.
    mu_true = np.asarray(granjax.mu(N, 1.0, 3.0, NU))
    draws = np.random.default_rng(2026).standard_normal((73, 30))
    mu, sigma = mu_true * (1 + 0.02 * draws[72]), 0.02 * mu_true
    result = fit.fit(data.BagnoldData.from_arrays(N=N, mu=mu, nu=NU, mu_err=sigma, name="inside, near eps = 1"))
    assert result.trusted and not result.bound and 1 - 1e-6 < result["eps"] < 1 - 1e-7
    at_the_bound = _profile(1.0, mu, sigma)[0] - result.chi2
    assert 1.0 < at_the_bound < 3.841458820694124
    low, high = result.intervals["eps"]["95%"]
    assert high == 1.0 and result.to_dict()["intervals"]["eps"]["95%"][1] == 1.0
    assert _profile(low, mu, sigma)[0] - result.chi2 == pytest.approx(3.841458820694124, rel=1e-4)
    low, high = result.intervals["eps"]["68.27%"]
    assert low < result["eps"] < high < 1.0
    for end in (low, high):
        assert _profile(end, mu, sigma)[0] - result.chi2 == pytest.approx(1.0, rel=1e-4)


def test_many_points_near_eps_1_with_unit_weights_end_where_the_brute_force_profile_crosses():
    """2,000 points made at eps = 1, unit weights: the optimum lies 1.2e-9 inside the bound, and the standard
    error of eps's coordinate z is about 100, so the joint solve's quadratic prediction is far off and the march
    finds the lower ends. There a try of toms748 far out puts the inner minimum of a on a plateau (a -> 0), which
    a later try must not start from. Each lower end is where the brute-force profile crosses its threshold; the
    upper ends are the bound; and the fit warns of nothing."""
    rng = np.random.default_rng(34)
    n = 2000
    a = 10 ** rng.uniform(np.log10(0.5), np.log10(20))
    concentrations = np.sort(rng.choice([0.3, 0.36, 0.42, 0.48, 0.54, 0.58], rng.integers(2, 4), replace=False))
    nu = rng.choice(concentrations, n)
    N = 10 ** rng.uniform(1, 4.5, n)
    mu = np.asarray(granjax.mu(N, 1.0, a, nu)) * rng.lognormal(0, 0.03, n)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        result = fit.fit(data.BagnoldData.from_arrays(N=N, mu=mu, nu=nu, name="2,000 points at eps = 1"))
    assert result.trusted and not result.bound and result.values["eps"] < 1.0
    problem = result.search.problem
    for level, probability in fit.LEVELS.items():
        low, high = result.intervals["eps"][level]
        assert high == 1.0
        threshold = fit.delta_chi2_threshold(probability, result.n_points, result.chi2, False)
        x = problem.transforms[0].to_unconstrained(np.array(low))
        rise = brute_force.profile_value(problem, 0, x) - result.chi2
        assert rise == pytest.approx(threshold, rel=1e-6), level


def test_a_fit_whose_only_free_parameter_ends_on_its_bound_is_confirmed_there_against_the_brute_force(tmp_path):
    """a fixed, data made at eps = 1 (seed 1: the fit of eps runs to 1): no parameter is left beside the bound, and
    the result is the model on it, with eps's one-sided intervals where chi^2(eps) crosses its threshold."""
    mu_true = np.asarray(granjax.mu(N, 1.0, 5.0, NU))
    mu = mu_true * (1 + 0.01 * np.random.default_rng(1).standard_normal(len(N)))
    sigma = 0.01 * mu_true
    dataset = data.BagnoldData.from_arrays(N=N, mu=mu, nu=NU, mu_err=sigma, name="eps = 1, a fixed")
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        result = fit.fit(dataset, fix={"a": 5.0})
    assert result.trusted and result.bound == {"eps": 1.0} and result.names == () and result.fixed == {"a": 5.0}
    assert result.k == 1 and "no other parameter is free" in result.notes[-1]
    chi2_bound = _chi2(1.0, 5.0, mu, sigma)
    # The reference solves for e itself, whose gap 1 - e (1e-4 at the largest N) carries brentq's 1e-16: about 1e-12
    # of mu there, 1e-10 of r at 1 % errors.
    assert result.chi2 == pytest.approx(chi2_bound, rel=1e-9)
    assert result.dof == 29 and result.aic == pytest.approx(chi2_bound + 2)
    for eps in (1 - 1e-12, 1 - 1e-9, 1 - 1e-6, 0.99, 0.9):
        assert _chi2(eps, 5.0, mu, sigma) > chi2_bound
    for level, threshold in (("68.27%", 1.0), ("95%", 3.841458820694124)):
        low, high = result.intervals["eps"][level]
        gap = brentq(lambda x: _chi2(1 - x, 5.0, mu, sigma) - chi2_bound - threshold, 1e-15, 0.5, xtol=1e-22,
                     rtol=1e-13)
        assert high == 1.0 and 1 - low == pytest.approx(gap, rel=1e-6), level
    # The curves and the tables at the fit: the band has no width, as nothing free is left to move mu.
    curve = fit.prediction(result, N[:5], NU[:5])
    assert np.allclose(curve.mu, scipy_fit.mu(N[:5], 1.0, 5.0, NU[:5]), rtol=1e-11) and np.all(curve.std == 0)
    path = tmp_path / "elastic.csv"
    path.write_text("N,mu,nu,mu_err\n" + "".join(f"{n!r},{m!r},{v!r},{e!r}\n" for n, m, v, e in
                                                  zip(N.tolist(), mu.tolist(), NU.tolist(), sigma.tolist())))
    completed = commands.in_process("fit_bagnold", ["--data", path, "--fix", "a=5", "--out", tmp_path / "out"])
    assert completed.returncode == 0, completed.stderr
    record = json.loads((tmp_path / "out" / "fit.json").read_text())
    assert record["bound"] == {"eps": 1.0} and record["trusted"] and record["names"] == []
    assert (tmp_path / "out" / "sensitivities.png").stat().st_size > 0
    # On two points AICc is undefined for the one parameter estimated (eps, on its bound), as the note says.
    two = fit.fit(data.BagnoldData.from_arrays(N=N[-2:], mu=mu_true[-2:] * [0.99, 1.005], nu=NU[-2:],
                                               mu_err=sigma[-2:], name="two"), fix={"a": 5.0})
    assert two.bound == {"eps": 1.0} and two.aicc is None and two.aic == pytest.approx(two.chi2 + 2)
    assert [note for note in two.notes if "AICc" in note] == [
        "2 points for K = 1 parameters estimated: AICc = AIC + 2K(K+1)/(n-K-1) is undefined (n <= K + 1)"]


def test_exact_data_at_eps_1_with_unit_weights_settle_on_the_bound_where_no_step_reaches_it():
    """Made at eps = 1 and a = 5 by the brute force's formulas, no noise, unit weights, a free: chi^2 goes as
    (1 - eps)^2 towards the bound, and its Gauss-Newton distance in standard errors (scaled by chi^2 itself) stays
    at sqrt(dof), so the polish stalls beyond the scan. The bound is tried there, and is the optimum: a is the
    value the data were made with, to the rounding of the reference."""
    mu = scipy_fit.mu(N, 1.0, 5.0, NU)
    result = fit.fit(data.BagnoldData.from_arrays(N=N, mu=mu, nu=NU, name="exact, eps = 1"))
    assert result.trusted and result.bound == {"eps": 1.0} and result.identifiability is fit.Identifiability.AT_BOUND
    assert result["a"] == pytest.approx(5.0, rel=1e-12) and result.chi2 < 1e-24
    # Every point inside the range fits worse, whatever a (the brute force's profile).
    for eps in (1 - 1e-9, 1 - 1e-6, 1 - 1e-3):
        assert _profile(eps, mu, np.ones_like(mu))[0] > result.chi2
    assert result.intervals is None and not any("one-sided" in note for note in result.notes)
