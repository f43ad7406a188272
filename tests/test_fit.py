"""The fit: agreement with an independent scipy fit, recovery of known parameters, diagnostics."""

import dataclasses
import math
import warnings

import numpy as np
import pytest

from tests.support import scipy_fit
from tests.support import synthetic
import granjax
from granjax import data, fit


@pytest.fixture(scope="module")
def default_data():
    return data.load(pytest.importorskip("pathlib").Path(__file__).parents[1] / "data" / "synthetic_bagnold.csv")


@pytest.mark.parametrize("weighted", [True, False])
def test_agrees_with_scipy_least_squares_and_brentq(tmp_path, weighted):
    dataset = data.load(synthetic.write_csv(tmp_path / "set.csv", 0.9, 3.0, [0.45, 0.6], per_series=10,
                                            seed=3, with_errors=weighted))
    result = fit.fit(dataset)
    assert result.converged
    params, covariance, chi2 = scipy_fit.fit(dataset.N, dataset.mu, dataset.nu,
                                             None if dataset.mu_err is None else dataset.mu_err)
    np.testing.assert_allclose([result["eps"], result["a"]], params, rtol=1e-6)
    np.testing.assert_allclose(result.covariance, covariance, rtol=1e-4)
    assert result.chi2 == pytest.approx(chi2, rel=1e-9)
    assert result.absolute_sigma is weighted


def test_a_label_missing_on_some_rows_of_a_per_label_column_is_refused_with_its_lines():
    """A spreadsheet's merged cells hold a label in their first row alone: the others would fit as a label ''."""
    dataset = data.BagnoldData.from_arrays(N=[120.0, 340.0, 900.0, 2500.0], mu=[0.6, 0.4, 0.3, 0.25], nu=0.5,
                                           fluid=["water", "", "glycerin", ""], name="merged.xlsx")
    with pytest.raises(fit.FitError) as raised:
        fit.Problem(dataset, per={"a": "fluid"})
    assert str(raised.value) == (
        "per: a = fluid: 2 row(s) have no 'fluid' label, where the others have one (line(s) 2, 4 of merged.xlsx): give "
        "each its label (a spreadsheet's merged cells hold it in the first alone), or leave those rows out")
    assert fit.Problem(dataset).names == ("eps", "a")


def test_the_kernel_in_blocks_is_the_model_at_every_point():
    """Beyond one block of points (`_problem.BUCKET`) the kernel runs block by block: its residuals and its
    Jacobian are the model's, point for point, per-label copies and the padding's last block included."""
    from granjax.fit import _problem

    rng = np.random.default_rng(11)
    n = 2 * _problem.BUCKET + 37
    nu, N = rng.uniform(0.3, 0.6, n), 10 ** rng.uniform(0, 5, n)
    fluid = np.where(rng.random(n) < 0.5, "water", "glycerin")
    mu = np.asarray(granjax.mu(N, 0.9, 4.0, nu)) * rng.lognormal(0.0, 0.05, n)
    dataset = data.BagnoldData.from_arrays(N=N, mu=mu, nu=nu, mu_err=0.05 * mu, fluid=list(fluid), name="blocks")
    problem = fit.Problem(dataset, per={"a": "fluid"})
    assert problem.size == 3 * _problem.BUCKET
    Z = np.array([[1.5, 0.3, 1.9], [2.5, 1.1, 0.7]])
    r, J = problem.evaluate(Z)
    for row, z in enumerate(Z):
        values = dict(zip(problem.names, problem.natural(z)))
        eps, a = values["eps"], np.where(fluid == "water", values["a[water]"], values["a[glycerin]"])
        np.testing.assert_allclose(r[row], (np.asarray(granjax.mu(N, eps, a, nu)) - mu) / (0.05 * mu), rtol=1e-12,
                                   atol=1e-12)
        h = 1e-6
        for j in range(3):
            step = np.eye(3)[j] * h
            forward, backward = (problem.evaluate((z + s)[None])[0][0] for s in (step, -step))
            np.testing.assert_allclose(J[row, :, j], (forward - backward) / (2 * h), rtol=1e-5, atol=1e-7)


def test_a_mu_err_far_below_the_misfit_ends_with_standard_errors_and_says_why_not_intervals():
    """With mu_err 1e-12 and a 2 % misfit, chi^2 ~ 1e20 carries a rounding far above the profile's threshold of 1:
    the fit ends (no profile chasing rounding for a lower chi^2), with the curvature's standard errors and a note."""
    rng = np.random.default_rng(4)
    N = np.geomspace(10, 1e4, 20)
    mu = np.asarray(granjax.mu(N, 0.95, 5.0, 0.4)) * (1 + 0.02 * rng.standard_normal(20))
    dataset = data.BagnoldData.from_arrays(N=N, mu=mu, nu=0.4, mu_err=1e-12, name="tiny mu_err")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        result = fit.fit(dataset)
    assert result.trusted and result.intervals is None
    assert any("rounding" in note and "resolve intervals" in note for note in result.notes), result.notes
    params, covariance, _ = scipy_fit.fit(dataset.N, dataset.mu, dataset.nu, dataset.mu_err)
    np.testing.assert_allclose([result["eps"], result["a"]], params, rtol=1e-9)
    np.testing.assert_allclose(result.covariance, covariance, rtol=1e-3)


def test_scipy_reference_model_agrees_with_granjax():
    """The two independent implementations of mu(N) agree before any fit is compared."""
    import granjax

    N = np.geomspace(10, 1e6, 25)
    nu = np.full_like(N, 0.5)
    np.testing.assert_allclose(scipy_fit.mu(N, 0.9, 3.0, nu), granjax.mu(N, 0.9, 3.0, nu), rtol=1e-12)


CASES = [  # (eps, a, concentrations, N range): the default's conditions and unlike them
    (0.95, 5.0, [0.375, 0.555], (10.0, 1e4)),
    (0.7, 0.5, [0.3, 0.5], (1.0, 1e4)),
    (0.99, 20.0, [0.45, 0.62], (50.0, 1e5)),
    (0.5, 2.0, [0.2], (5.0, 1e4)),
]


@pytest.mark.parametrize("optimizer", ["lbfgs", "adam"])
@pytest.mark.parametrize("case", CASES, ids=[f"eps{c[0]}-a{c[1]}" for c in CASES])
def test_recovers_the_truth_within_three_sigma(tmp_path, optimizer, case):
    eps, a, concentrations, N_range = case
    dataset = data.load(synthetic.write_csv(tmp_path / "set.csv", eps, a, concentrations, N_range, seed=11))
    result = fit.fit(dataset, optimizer=optimizer, intervals=False)
    assert result.converged, result.message
    assert result.trusted, result.problems
    assert abs(result["eps"] - eps) <= 3 * result.std["eps"]
    assert abs(result["a"] - a) <= 3 * result.std["a"]


def test_lbfgs_and_adam_reach_the_same_optimum(default_data):
    lbfgs = fit.fit(default_data, intervals=False)
    adam = fit.fit(default_data, optimizer="adam", intervals=False)
    assert lbfgs.converged and adam.converged
    assert abs(lbfgs["eps"] - adam["eps"]) <= 1e-6 * lbfgs.std["eps"]
    assert abs(lbfgs["a"] - adam["a"]) <= 1e-6 * lbfgs.std["a"]


def test_report_and_statistics(default_data):
    result = fit.fit(default_data)
    n = len(default_data)
    assert result.n_points == n and result.dof == n - 2
    assert result.reduced_chi2 == pytest.approx(result.chi2 / (n - 2))
    # The default data give mu_err: -2 ln L is chi^2 itself (Burnham & Anderson), not n ln(chi^2/n).
    assert result.absolute_sigma
    assert result.aic == pytest.approx(result.chi2 + 4)
    assert result.aicc == pytest.approx(result.chi2 + 4 + 12 / (n - 3))
    assert result.bic == pytest.approx(result.chi2 + 2 * math.log(n))
    assert -1 < result.correlation[0, 1] < 1
    text = result.report(synthetic=True)
    assert "SYNTHETIC" in text and "eps" in text and "correlation" in text


def test_the_report_prints_interval_ends_to_the_digits_their_standard_error_needs(default_data):
    result = fit.fit(default_data, intervals=False)
    near_one = dataclasses.replace(result, values={**result.values, "eps": 0.99999983},
                                   std={**result.std, "eps": 2.86e-8},
                                   intervals={"eps": {"68.27%": (0.9999998033, 0.9999998604)}})
    line = next(line for line in near_one.report().splitlines() if line.strip().startswith("eps"))
    assert "68.27%: [0.9999998033, 0.9999998604]" in line, line
    # Where the standard error is far above the last digit, six digits, as ever.
    profiled = fit.fit(default_data)
    low, high = profiled.intervals["eps"]["95%"]
    assert f"95%: [{low:.6g}, {high:.6g}]" in profiled.report()


def test_profile_intervals_bracket_the_optimum_and_match_the_quadratic_approximation(default_data):
    result = fit.fit(default_data)
    for name in result.names:
        value, std = result.values[name], result.std[name]
        (low68, high68), (low95, high95) = result.intervals[name].values()
        assert low95 < low68 < value < high68 < high95
        # With 40 points at 5 % the likelihood is nearly Gaussian: 1 sigma and 1.96 sigma, to ~15 %.
        assert (high68 - low68) / 2 == pytest.approx(std, rel=0.15)
        assert (high95 - low95) / 2 == pytest.approx(1.96 * std, rel=0.15)


def test_profile_interval_ends_are_where_chi2_rises_by_the_threshold(default_data):
    result = fit.fit(default_data)
    threshold = fit.delta_chi2_threshold(fit.LEVELS["95%"], result.n_points, result.chi2, True)
    assert threshold == pytest.approx(3.841458820694124, rel=1e-12)  # chi^2_1 quantile at 0.95
    low, high = result.intervals["eps"]["95%"]
    for end in (low, high):
        # Refit a with eps held at the interval's end: chi^2 must have risen by the threshold.
        chi2 = fit.profile(result, "eps", [end])
        assert float(chi2[0]) - result.chi2 == pytest.approx(threshold, rel=1e-6)


def test_unit_weight_threshold_is_lmfits_f_test():
    from scipy.stats import f

    chi2, n = 37.0, 25
    expected = chi2 * f.ppf(0.95, 1, n - 2) / (n - 2)
    assert fit.delta_chi2_threshold(0.95, n, chi2, absolute_sigma=False) == pytest.approx(expected, rel=1e-10)


def test_all_points_below_the_onset_are_not_identifiable(tmp_path):
    path = synthetic.write_csv(tmp_path / "flat.csv", 0.9, 5.0, [0.4], N_range=(1.0, 30.0), noise=0.02, seed=1)
    with pytest.warns(RuntimeWarning, match="singular"):
        result = fit.fit(data.load(path))
    assert not result.trusted and result.identifiability is not fit.Identifiability.IDENTIFIABLE
    assert result.covariance is None and result.std is None and result.intervals is None
    assert any("singular" in problem or "bound" in problem for problem in result.problems)


def test_one_point_above_the_onset_is_fitted_down_to_its_valley_and_named():
    """With one point above its onset N0 J^T W J is singular everywhere, and a step still lowers chi^2 until that
    point is fitted exactly: the fit goes down to the valley's floor, chi^2 of the clamped points alone (mu at
    e = 0, Eq. 6), stops there as singular, and says how many points lie above N0 there."""
    rng = np.random.default_rng(11)
    N0 = float(granjax.bagnold_number(0.0, 0.9, 3.0, 0.5))
    N = np.concatenate([np.geomspace(N0 / 30, N0 / 3, 11), [5 * N0]])
    mu = np.asarray(granjax.mu(N, 0.9, 3.0, 0.5)) * rng.lognormal(0, 0.03, 12)
    dataset = data.BagnoldData.from_arrays(N=N, mu=mu, nu=np.full(12, 0.5), mu_err=0.03 * mu, name="one above N0")
    with pytest.warns(RuntimeWarning, match="singular"):
        result = fit.fit(dataset)
    floor = float(np.sum(((mu[:11] - float(granjax.stress_ratio(0.0))) / (0.03 * mu[:11])) ** 2))
    assert result.chi2 <= floor + 1e-7 * (1 + floor)
    assert result.status is fit.Status.SINGULAR and result.identifiability is fit.Identifiability.SINGULAR
    assert any("1 of the 12 points lies above their onset N0" in problem for problem in result.problems)


def test_non_convergence_warns_and_says_so(default_data):
    with pytest.warns(RuntimeWarning, match="did not converge"):
        result = fit.fit(default_data, max_iterations=2, intervals=False)
    assert not result.converged
    assert "max_iterations" in result.message


@pytest.mark.parametrize("start", [(1.0, 5.0), (0.0, 5.0), (0.9, -1.0), (0.9, 0.0), (math.nan, 1.0), (0.9,)])
def test_bad_start_is_a_clear_error(default_data, start):
    with pytest.raises(fit.FitError, match="start"):
        fit.fit(default_data, start=start)


def test_sensitivities_match_finite_differences(default_data):
    import granjax

    result = fit.fit(default_data, intervals=False)
    sensitivity = fit.sensitivities(result)
    N, nu = sensitivity.N, sensitivity.nu
    step = 1e-6
    for key, shift in (("eps", (step, 0.0)), ("a", (0.0, step * result["a"]))):
        up = np.asarray(granjax.mu(N, result["eps"] + shift[0], result["a"] + shift[1], nu))
        down = np.asarray(granjax.mu(N, result["eps"] - shift[0], result["a"] - shift[1], nu))
        difference = (up - down) / (2 * max(shift))
        np.testing.assert_allclose(sensitivity.of(key), difference, rtol=1e-6, atol=1e-9)
    assert {curve.nu for curve in sensitivity.curves} == {0.375, 0.555}


def test_fit_does_not_warn_when_converged(default_data):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fit.fit(default_data, intervals=False)


def test_p_value_is_the_chi2_survival_function_with_absolute_weights(default_data):
    from scipy import stats

    result = fit.fit(default_data, intervals=False)
    assert result.p_value == pytest.approx(stats.chi2.sf(result.chi2, result.dof), rel=1e-10)
    assert f"p = {result.p_value:.3g}" in result.report() and not result.misfit


def test_errors_far_larger_than_the_scatter_are_warned_of_by_the_lower_tail():
    """mu_err 5 times the scatter (percent read as hundredths, or ranges for standard deviations): chi^2 far below
    its dof, P(chi^2_dof <= chi^2) against scipy.stats, one line of warning, and the fit still a result."""
    from scipy import stats

    rng = np.random.default_rng(8)
    N = np.geomspace(60, 1e4, 40)
    mu = np.asarray(granjax.mu(N, 0.95, 5.0, 0.45)) * (1 + 0.01 * rng.standard_normal(40))
    overstated = fit.fit(data.BagnoldData.from_arrays(N=N, mu=mu, nu=0.45, mu_err=0.05 * mu, name="overstated"),
                         intervals=False)
    below = stats.chi2.cdf(overstated.chi2, overstated.dof)
    assert overstated.trusted and below < 1e-3 and overstated.p_value > 0.5
    assert f"P(chi2_dof <= chi2) = {below:.2g}" in overstated.misfit and "far less than mu_err" in overstated.misfit
    assert overstated.misfit in overstated.report()
    honest = fit.fit(data.BagnoldData.from_arrays(N=N, mu=mu, nu=0.45, mu_err=0.01 * mu, name="honest"),
                     intervals=False)
    assert stats.chi2.cdf(honest.chi2, honest.dof) > 1e-3 and not honest.misfit


def test_the_p_value_function_matches_high_precision_on_random_draws_and_corners():
    """P(chi^2_dof >= chi2) = Q(dof/2, chi2/2) against mpmath at 40 digits, on draws it was not tuned to and on
    corners: dof 1 and 2, chi2 -> 0, the far tail (down to 1e-306), chi2 beyond 1490 (where e^-chi2/2 underflows)
    with Q near 1/2, Q near 1 (never above it), and a million dof. The tolerance, 1e-12, is digits beyond any use
    of a p-value, and far below the error of a wrong argument order or formula (of order 1); scipy's chdtrc, which
    computes it, is measured at 2e-13 worst on these cases (deep in the tail)."""
    import mpmath
    from granjax.fit import chi2_survival

    rng = np.random.default_rng(20261219)
    dof = np.unique((10 ** rng.uniform(0, 4.5, 150)).astype(int))
    spread = rng.normal(0.0, 5.0, len(dof))
    cases = [(max(float(d + z * math.sqrt(2 * d)), 1e-3), int(d)) for d, z in zip(dof, spread)]
    small = (10 ** rng.uniform(0, 3, 40)).astype(int)
    cases += [(float(x), int(d)) for x, d in zip(10 ** rng.uniform(-6, 2.8, 40), small)]
    cases += [(1e-300, 1), (1e-12, 2), (1.0, 1), (2.0, 2), (1400.0, 1), (1400.0, 2), (1200.0, 5), (2000.0, 2001),
              (3000.0, 2500), (1e6 + 1414.0, 1_000_000), (1e6, 999_999), (1529.0793987652073, 250),
              (1680.1176145015427, 117), (0.5, 34), (100.0, 400)]
    with mpmath.workdps(40):
        for chi2, d in cases:
            exact = mpmath.gammainc(mpmath.mpf(d) / 2, mpmath.mpf(chi2) / 2, regularized=True)
            assert exact > np.finfo(np.float64).tiny, (chi2, d)  # a normal float: every digit kept
            got = chi2_survival(chi2, d)
            assert abs(got - exact) <= 1e-12 * exact and got <= 1.0, (chi2, d, got, float(exact))
    assert chi2_survival(0.0, 3) == 1.0 and chi2_survival(math.inf, 3) == 0.0
    assert chi2_survival(1e5, 2) == 0.0  # e^-50000, below the smallest float


def test_no_p_value_with_unit_weights_and_the_report_says_why(tmp_path):
    # 40 points, as many as the bundled set: the same compiled kernel.
    dataset = data.load(synthetic.write_csv(tmp_path / "set.csv", 0.9, 3.0, [0.45, 0.6], per_series=20, seed=3,
                                            with_errors=False))
    result = fit.fit(dataset, intervals=False)
    assert result.p_value is None and "unit weights" in result.p_value_reason
    assert f"no p-value ({result.p_value_reason})" in result.report()


def test_a_model_that_misses_the_data_is_warned_of_but_still_converged(default_data):
    """mu_err a tenth of the scatter the data were made with: chi^2 ~ 100 dof, p far below 0.001."""
    dataset = data.as_data({"N": default_data.N, "mu": default_data.mu, "nu": default_data.nu,
                            "mu_err": default_data.mu_err / 10})
    result = fit.fit(dataset, intervals=False)
    assert result.p_value < 1e-3 and result.trusted and result.status is fit.Status.CONVERGED
    warnings_shown = [line for line in result.report().splitlines() if "does not describe the data" in line]
    assert len(warnings_shown) == 1 and "within mu_err" in warnings_shown[0]


def test_a_narrow_valley_beside_a_points_onset_is_the_optimum_found():
    """8 points (seed 103), five on or near the clamped branch: chi^2's deepest valley lies beside one point's onset
    (N0 = 94.8, under its N = 97.25), 0.05 wide in ln a, between the global scan's grid lines. A brute force on the
    plain-NumPy reference finds it (a grid over the basin of both valleys, Nelder-Mead from its best cells); so must
    the fit, with the other valley listed as a local minimum."""
    from scipy.optimize import minimize

    rng = np.random.default_rng(103)
    N, nu = np.sort(10 ** rng.uniform(1.3, 3.5, 8)), np.full(8, 0.4)
    mu = np.asarray(granjax.mu(N, 0.8, 6.0, nu)) + rng.normal(0, 0.02, 8)
    result = fit.fit(data.BagnoldData.from_arrays(N=N, mu=mu, nu=nu, mu_err=np.full(8, 0.02), name="kink"))

    def chi2(x):
        return float(np.sum(((scipy_fit.mu(N, x[0], np.exp(x[1]), nu) - mu) / 0.02) ** 2))

    grid = [(eps, ln_a) for eps in np.linspace(0.6, 0.95, 36) for ln_a in np.linspace(np.log(2), np.log(20), 61)]
    values = [chi2(x) for x in grid]
    ends = sorted((minimize(chi2, grid[k], method="Nelder-Mead", options={"xatol": 1e-11, "fatol": 1e-12,
                                                                           "maxiter": 4000})
                   for k in np.argsort(values)[:6]), key=lambda end: end.fun)
    best, other = ends[0], next(end for end in ends if end.fun > ends[0].fun + 1e-6)
    assert result.trusted and result.chi2 == pytest.approx(best.fun, rel=1e-10)
    assert result["eps"] == pytest.approx(best.x[0], rel=1e-7) and result["a"] == pytest.approx(np.exp(best.x[1]),
                                                                                                 rel=1e-7)
    [minimum] = result.local_minima
    assert minimum.chi2 == pytest.approx(other.fun, rel=1e-10)
