"""The fit's answer on data it has never seen: the global optimum, right interval ends, honest statuses.

Every check is against a brute-force computation (tests/support/brute_force.py): dense grids
and scipy's optimizers, sharing only the model's residuals with granjax.fit.
"""

import dataclasses
import subprocess
import sys
import warnings

import numpy as np
import pytest
from scipy.optimize import brentq

import granjax
from granjax import data, fit
from granjax.fit import _kinks, _profile
from tests.support import brute_force, random_sets


def multimodal(seed, eps=0.8, a=12.0, concentrations=(0.3, 0.5, 0.7), noise=0.03, points=10):
    """The data of the fit issue: N0's clamp makes chi^2 multimodal; unit weights."""
    rng = np.random.default_rng(seed)
    N = np.tile(np.geomspace(50, 1e5, points), len(concentrations))
    nu = np.repeat(concentrations, points)
    mu = np.asarray(granjax.mu(N, eps, a, nu)) * rng.lognormal(0, noise, len(N))
    return data.BagnoldData.from_arrays(N=N, mu=mu, nu=nu, name=f"multimodal seed {seed}", synthetic=True)


def near_the_onset(seed, noise=0.05):
    """Points from below to a little above N0, absolute weights: local minima within the 95 % threshold occur."""
    rng = np.random.default_rng(seed)
    eps, a = rng.uniform(0.6, 0.98), 10 ** rng.uniform(-0.5, 1.5)
    concentrations = rng.choice([0.3, 0.45, 0.6], 2, replace=False)
    N = np.concatenate([np.geomspace(float(granjax.bagnold_number(0.0, eps, a, nu)) * 0.3,
                                     float(granjax.bagnold_number(0.0, eps, a, nu)) * 5, 6) for nu in concentrations])
    nu = np.repeat(concentrations, 6)
    mu = np.asarray(granjax.mu(N, eps, a, nu)) * rng.lognormal(0, noise, len(N))
    return data.BagnoldData.from_arrays(N=N, mu=mu, nu=nu, mu_err=noise * mu, name=f"near N0 seed {seed}")


def ordinary(seed, points=30, noise=0.03):
    """30 points with 3 % mu_err at random (eps, a), over N from 10 to 1e5."""
    rng = np.random.default_rng(seed)
    eps, a = rng.uniform(0.5, 0.99), 10 ** rng.uniform(-1, 1.5)
    nu = rng.choice([0.35, 0.5, 0.62], points)
    N = 10 ** rng.uniform(1, 5, points)
    mu = np.asarray(granjax.mu(N, eps, a, nu)) * rng.lognormal(0, noise, points)
    return data.BagnoldData.from_arrays(N=N, mu=mu, nu=nu, mu_err=noise * mu, name=f"ordinary seed {seed}")


def quiet_fit(dataset, **options):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return fit.fit(dataset, **options)


@pytest.mark.parametrize("seed", [0, 3, 7, 11])
def test_reaches_the_global_minimum_where_chi2_is_multimodal(seed):
    """Seed 0 is a draw where the previous fit settled 40 % above the global chi^2 and said "converged"."""
    dataset = multimodal(seed)
    result = quiet_fit(dataset, intervals=False)
    assert result.trusted
    reference_chi2, reference_z = brute_force.global_minimum(brute_force.widened(result.search.problem))
    assert result.chi2 <= reference_chi2 * (1 + 1e-6)
    np.testing.assert_allclose([result["eps"], result["a"]], result.search.problem.natural(reference_z), rtol=1e-5)


@pytest.mark.parametrize("start", [(0.01, 1000.0), (0.999, 1e-3), (0.5, 50.0), (0.9, 1.0)])
def test_every_start_inside_the_domain_reaches_the_same_optimum(start):
    dataset = multimodal(0)
    result = quiet_fit(dataset, start=start, intervals=False)
    default = quiet_fit(dataset, intervals=False)
    assert result.trusted and result.start == start
    assert result.chi2 == pytest.approx(default.chi2, rel=1e-9)
    np.testing.assert_allclose([result["eps"], result["a"]], [default["eps"], default["a"]], rtol=1e-6)


def test_local_minima_within_the_threshold_are_reported_and_are_real():
    dataset = near_the_onset(1)
    result = quiet_fit(dataset, intervals=False)
    assert result.trusted
    assert result.local_minima, "this data set has a second optimum within the 95 % threshold"
    threshold = fit.delta_chi2_threshold(0.95, result.n_points, result.chi2, True)
    problem = result.search.problem
    for minimum in result.local_minima:
        assert 0 < minimum.delta_chi2 <= threshold
        z = problem.unconstrained([minimum.values[name] for name in problem.names])
        assert brute_force.chi2(problem, z)[0] == pytest.approx(result.chi2 + minimum.delta_chi2, rel=1e-12)
        # A real optimum: no point of a small grid around it is lower.
        around = z + 1e-3 * np.array([[i, j] for i in (-1, 0, 1) for j in (-1, 0, 1)])
        assert np.all(brute_force.chi2(problem, around) >= brute_force.chi2(problem, z)[0] * (1 - 1e-12))
    assert "another local minimum" in result.report()


BATTERY = ([("ordinary", seed) for seed in range(10)] + [("near the onset", seed) for seed in (1, 44, 54, 57, 64)]
           + [("multimodal", 0)])


@pytest.mark.parametrize("kind,seed", BATTERY, ids=[f"{kind}-{seed}" for kind, seed in BATTERY])
def test_every_interval_end_is_where_a_brute_force_profile_crosses(kind, seed):
    dataset = {"ordinary": ordinary, "near the onset": near_the_onset, "multimodal": multimodal}[kind](seed)
    result = quiet_fit(dataset)
    assert result.trusted, result.problems
    _assert_ends_match(result)


@pytest.mark.parametrize("n,weights", [(100_000, "mu_err"), (5_000, "unit")])
def test_interval_ends_with_many_points(n, weights, monkeypatch):
    """With many points every end is found, where a brute-force profile crosses its threshold; the march that
    stands behind the joint solve (`_profile._joint_end`) finds the same ends."""
    rng = np.random.default_rng(5)
    nu = rng.choice([0.375, 0.45, 0.555], n)
    N = 10 ** rng.uniform(1, 4, n)
    mu = np.asarray(granjax.mu(N, 0.95, 5.0, nu)) * rng.lognormal(0.0, 0.05, n)
    errors = {"mu_err": 0.05 * mu} if weights == "mu_err" else {}
    dataset = data.BagnoldData.from_arrays(N=N, mu=mu, nu=nu, **errors, name=f"{n} points")
    joint_ends, joint_end = [], _profile._joint_end
    monkeypatch.setattr(_profile, "_joint_end", lambda *arguments: joint_ends.append(joint_end(*arguments)) or
                        joint_ends[-1])
    result = quiet_fit(dataset)
    assert result.trusted
    # The error against time starts with scipy's trust region on all the points: each of its iterates lower, in
    # time order, down to the optimum's chi^2; L-BFGS then confirms the optimum there.
    history = result.search.history
    stages = np.array(history["stage"])
    trust_region = stages == "least_squares"
    assert trust_region[0] and set(stages[~trust_region]) <= {"lbfgs", "gauss_newton"} and stages[-1] != "least_squares"
    assert np.all(np.diff(np.array(history["chi2"])[trust_region]) < 0) and np.all(np.diff(history["seconds"]) >= 0)
    assert np.all(np.isfinite(np.array(history["distance"])[trust_region]))
    assert np.array(history["chi2"])[trust_region][-1] == pytest.approx(result.chi2, rel=1e-12)
    assert f"({result.search.iterations} iterations, after {trust_region.sum()} of scipy's least_squares)" in \
        result.report()
    # A smooth valley: the joint solve finds all 8 ends, and the march is not needed.
    assert len(joint_ends) == 8 and all(end is not None for end in joint_ends)
    problem = result.search.problem
    z = problem.unconstrained([result[name] for name in problem.names])
    std_z = np.sqrt(np.diag(result.covariance)) / np.abs(problem.derivative(z))
    for j, name in enumerate(problem.names):
        for level, probability in fit.LEVELS.items():
            threshold = fit.delta_chi2_threshold(probability, result.n_points, result.chi2, result.absolute_sigma)
            # In standard errors: chi^2 rises by s^2 per squared standard error (s^2 = 1 with mu_err).
            reach = np.sqrt(threshold / (1.0 if result.absolute_sigma else result.reduced_chi2))
            for side, end in zip((-1.0, 1.0), result.intervals[name][level]):
                assert end is not None, (name, level, side)
                # The profile is quadratic here: the crossing lies between 0.5 and 2 Gaussian predictions.
                window = (z[1 - j] - 8 * std_z[1 - j], z[1 - j] + 8 * std_z[1 - j])

                def excess(t, j=j, side=side, threshold=threshold, window=window, reach=reach):
                    x = z[j] + side * t * reach * std_z[j]
                    return brute_force.profile_value(problem, j, x, window=window) - result.chi2 - threshold
                t = brentq(excess, 0.5, 2.0, xtol=1e-10)
                expected = problem.transforms[j].to_natural(z[j] + side * t * reach * std_z[j])
                assert end == pytest.approx(expected, abs=1e-4 * result.std[name])
    monkeypatch.setattr(_profile, "_joint_end", lambda *arguments: None)
    marched, _, lower = _profile.profile_intervals(result)
    assert lower is None
    for name, levels in result.intervals.items():
        for level, ends in levels.items():
            # Both are exact to far below a standard error: toms748 closes each bracket to 1e-10 in z.
            assert marched[name][level] == pytest.approx(ends, abs=1e-5 * result.std[name]), (name, level)


def test_the_profile_beyond_the_scans_points_finds_a_far_valley_and_passes_a_crease():
    """1500 points with N only up to 300, most below their onset N0 (seed 8). Along eps's profile a second valley
    of a lies far from the first (at eps = 0.0632, a = 2 against 0.25): held to the first, the profile would cross
    its 95 % threshold; searched, it stays below it out to eps = 1 and a's bounds. Beside the first valley's
    minimum a concave crease of chi^2 (a point crossing its onset) holds a shallow local one, 5e-4 standard errors
    of a's 68 % end away. Each is checked against a brute force of the inner minimum."""
    rng = np.random.default_rng(8)
    eps, a, noise = rng.uniform(0.5, 0.99), rng.uniform(1.0, 20.0), rng.uniform(0.02, 0.05)
    N, nu = np.exp(rng.uniform(np.log(10.0), np.log(300.0), 1500)), rng.uniform(0.4, 0.6, 1500)
    mu = np.asarray(granjax.mu(N, eps, a, nu))
    result = quiet_fit({"N": N, "mu": mu + noise * mu * rng.standard_normal(1500), "nu": nu, "mu_err": noise * mu})
    assert result.converged and result.identifiability is fit.Identifiability.UNBOUNDED
    assert result.intervals["eps"]["95%"] == (None, 1.0) and result.intervals["a"]["95%"] == (None, None)
    problem = result.search.problem
    far = problem.unconstrained([0.0632, result["a"]])
    assert fit.profile(result, "eps", [0.0632])[0] == pytest.approx(
        brute_force.profile_value(problem, 0, far[0]), rel=1e-12, abs=1e-9)
    std_z = np.sqrt(np.diag(result.covariance)) / np.abs(problem.derivative(problem.unconstrained(
        [result[name] for name in problem.names])))
    threshold = fit.delta_chi2_threshold(fit.LEVELS["68.27%"], result.n_points, result.chi2, result.absolute_sigma)
    for j, name in enumerate(problem.names):
        for end in result.intervals[name]["68.27%"]:
            z = problem.unconstrained([end if other == name else result[other] for other in problem.names])
            # The inner minimum moves along the profile: a grid of 3 standard errors about the optimum's, refined.
            grid = z[1 - j] + np.linspace(-3, 3, 3001) * std_z[1 - j]
            Z = np.repeat(z[None], len(grid), 0)
            Z[:, 1 - j] = grid
            k = int(np.argmin(brute_force.chi2(problem, Z)))
            window = (grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)])
            rise = brute_force.profile_value(problem, j, z[j], window=window) - result.chi2
            assert rise == pytest.approx(threshold, abs=3e-6), (name, end)


def test_ten_thousand_points_near_their_onsets_reach_the_brute_force_optimum_and_profile():
    """10,000 points with N only up to 300 (seed 7 of benchmarks/crease_probe.py): chi^2 is creased all over, and
    each crease stops a descent along the gradient. From every seed the polish stalled short of the valley at
    eps = 0.82 (a simplex takes it on); the inner minimum at a = 16.1 lies where the optimum's tangent does not
    lead (the optimum moved alone does); along a's profile the minimum followed inside a bracket jumps to eps = 1,
    and the root there is no end (searched afresh, the profile is below the threshold, and the march goes on)."""
    rng = np.random.default_rng(7)
    eps, a, noise = rng.uniform(0.5, 0.99), rng.uniform(1.0, 20.0), rng.uniform(0.02, 0.05)
    n = 10_000
    N, nu = np.exp(rng.uniform(np.log(10.0), np.log(300.0), n)), rng.uniform(0.4, 0.6, n)
    mu = np.asarray(granjax.mu(N, eps, a, nu))
    result = quiet_fit({"N": N, "mu": mu + noise * mu * rng.standard_normal(n), "nu": nu, "mu_err": noise * mu},
                       intervals=False)
    problem = result.search.problem
    lowest, _ = brute_force.global_minimum(problem, per_axis=60, polish=4)
    assert result.converged and result.chi2 == pytest.approx(lowest, rel=1e-12)

    def brute_profile(value):
        z = problem.unconstrained([result["eps"], value])
        grid = np.linspace(-12.0, 40.0, 4001)
        k = int(np.argmin(brute_force.chi2(problem, np.column_stack([grid, np.full(len(grid), z[1])]))))
        return brute_force.profile_value(problem, 1, z[1], window=(grid[max(k - 1, 0)], grid[min(k + 1, 4000)]))

    np.testing.assert_allclose(fit.profile(result, "a", [16.1, 4.83]), [brute_profile(16.1), brute_profile(4.83)],
                               rtol=1e-12)
    level = {"68.27%": fit.LEVELS["68.27%"]}
    found, _, lower = _profile.profile_intervals(result, levels=level, names=["a"])
    threshold = fit.delta_chi2_threshold(fit.LEVELS["68.27%"], n, result.chi2, result.absolute_sigma)
    assert lower is None
    for end in found["a"]["68.27%"]:
        assert brute_profile(end) - result.chi2 == pytest.approx(threshold, abs=1e-6), end


def _assert_ends_match(result):
    """Every interval end against the brute-force profile's crossing; returns those crossings (natural units)."""
    problem = brute_force.widened(result.search.problem)
    crossings = {}
    z = problem.unconstrained([result[name] for name in problem.names])
    std_z = np.sqrt(np.diag(result.covariance)) / np.abs(problem.derivative(z))
    for j, name in enumerate(problem.names):
        for level, probability in fit.LEVELS.items():
            threshold = fit.delta_chi2_threshold(probability, result.n_points, result.chi2, result.absolute_sigma)
            pair = []
            for side, end in zip((-1.0, 1.0), result.intervals[name][level]):
                expected = brute_force.profile_end(problem, z, result.chi2, std_z, j, side, threshold)
                pair.append(None if expected is None else float(problem.transforms[j].to_natural(expected)))
                if expected is None:
                    assert end is None, (name, level, side, end)
                    continue
                assert end is not None, (name, level, side, "reported as a bound; the profile crosses at",
                                         problem.transforms[j].to_natural(expected))
                value = problem.transforms[j].to_natural(expected)
                # Within 1e-6 in the parameter's units, and within 1e-3 standard errors where those are smaller.
                tolerance = min(1e-6 * max(1.0, abs(value)), 1e-3 * result.std[name])
                assert end == pytest.approx(value, abs=tolerance), (name, level, side)
            crossings.setdefault(name, {})[level] = tuple(pair)
    return crossings


def test_a_profile_that_finds_a_lower_chi2_restarts_the_fit(monkeypatch):
    dataset = ordinary(2)
    truth = quiet_fit(dataset)
    real_polish = fit._fit.polish
    calls = []

    def stops_short(problem, seeds, **options):
        # The first polish of the fit ends half a standard error off the optimum, and says it converged.
        ends = real_polish(problem, seeds, **options)
        if not calls:
            best = min(ends, key=lambda end: end.chi2)
            z = best.z + np.array([0.5 * truth.std["eps"] / (truth["eps"] * (1 - truth["eps"])), 0.0])
            r, J = problem.evaluate(z[None])
            ends = [dataclasses.replace(best, z=z, r=r[0], J=J[0], chi2=float(r[0] @ r[0]))]
        calls.append(1)
        return ends

    monkeypatch.setattr(fit._fit, "polish", stops_short)
    result = quiet_fit(dataset)
    assert any("went on from there" in note for note in result.notes)
    assert result.chi2 == pytest.approx(truth.chi2, rel=1e-10)
    assert result["eps"] == pytest.approx(truth["eps"], rel=1e-7)
    for name in truth.names:
        for level in fit.LEVELS:
            np.testing.assert_allclose(result.intervals[name][level], truth.intervals[name][level], rtol=1e-6)


def test_exact_data_converge_with_unit_weights_and_say_so():
    N = np.geomspace(200, 1e5, 12)
    nu = np.full(12, 0.5)
    mu = np.asarray(granjax.mu(N, 0.9, 3.0, nu))
    result = quiet_fit(data.BagnoldData.from_arrays(N=N, mu=mu, nu=nu, name="exact"))
    assert result.converged and result.trusted
    assert result.chi2 < 1e-25
    np.testing.assert_allclose([result["eps"], result["a"]], [0.9, 3.0], rtol=1e-10)
    assert result.intervals is None and any("rounding" in note for note in result.notes)
    assert result.aic is None  # log(chi^2 / n) of an exact fit is not a number


def test_no_degrees_of_freedom_converge_and_report_honestly():
    N = np.array([300.0, 3000.0])
    nu = np.array([0.5, 0.5])
    mu = np.asarray(granjax.mu(N, 0.9, 3.0, nu)) * np.array([1.02, 0.99])
    unit = quiet_fit(data.BagnoldData.from_arrays(N=N, mu=mu, nu=nu, name="two points"))
    assert unit.converged and unit.dof == 0 and unit.reduced_chi2 is None
    assert unit.std is None and unit.intervals is None
    assert any("no degrees of freedom" in problem for problem in unit.problems)
    weighted = quiet_fit(data.BagnoldData.from_arrays(N=N, mu=mu, nu=nu, mu_err=0.02 * mu, name="two points"))
    assert weighted.trusted and weighted.std is not None


def test_without_float64_the_fit_is_a_clear_error():
    code = (
        "import granjax, numpy as np\n"
        "from granjax import data, fit\n"
        "d = data.BagnoldData.from_arrays(N=[300.0, 3000.0, 1e4], mu=[0.5, 0.3, 0.25], nu=0.5)\n"
        "try:\n"
        "    fit.fit(d)\n"
        "except fit.FitError as error:\n"
        "    print(error)\n"
    )
    completed = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert "needs float64" in completed.stdout and "jax_enable_x64" in completed.stdout, completed.stderr


def test_the_result_is_immutable_and_keyed_by_name():
    result = quiet_fit(ordinary(0), intervals=False)
    assert result.names == ("eps", "a") and result["eps"] == result.values["eps"]
    assert set(result.std) == {"eps", "a"} and result.covariance.shape == (2, 2)
    assert not hasattr(result, "a_std") and not hasattr(result, "eps"), "values are keyed, not attributes"
    assert result.residuals.shape == (30,) and result.search.jacobian.shape == (30, 2)
    assert result.nu_max == 0.74 and result.start == fit.DEFAULT_START
    with pytest.raises(dataclasses.FrozenInstanceError):
        result.chi2 = 0.0
    assert isinstance(result.status, fit.Status) and result.status.message.startswith("converged")
    assert result.identifiability is fit.Identifiability.IDENTIFIABLE and result.trusted


# -- optima on a kink, and per-label fits, against brute force ------------------------------------

def _drawn(draw, seed, index):
    """The index-th set that ``draw`` makes from default_rng(seed) (benchmarks/kink_battery.py draws them so)."""
    rng = np.random.default_rng(seed)
    for _ in range(index + 1):
        dataset, per = draw(rng)
    return dataset, per


@pytest.fixture(scope="module")
def per_fluid_fits():
    """Two sets with four fluids (5 parameters, 32 points: one compiled kernel): the first's optimum lies on a
    kink; the second's has one fluid whose a the scan missed (chi^2 37.88 against 37.09) before the separable
    pass."""
    fits = {}
    for index in (5, 1):
        dataset, per = _drawn(random_sets.per_fluid, 2026, index)
        fits[index] = quiet_fit(dataset, per=per, intervals=False)
    return fits


@pytest.mark.parametrize("index", [5, 1])
def test_per_fluid_fits_reach_the_brute_force_optimum(per_fluid_fits, index):
    result = per_fluid_fits[index]
    assert result.trusted and result.status is fit.Status.CONVERGED, result.problems
    reference, _ = brute_force.per_label_minimum(brute_force.widened(result.search.problem))
    assert result.chi2 <= reference * (1 + 1e-7), (result.chi2, reference)
    on_kink = any("kink" in note for note in result.notes)
    assert on_kink == (index == 5)
    if on_kink:
        problem = result.search.problem
        z = problem.unconstrained([result[name] for name in problem.names])
        assert _kinks.at_onset(problem, z), "the note says a point sits at its onset: one does"


def test_a_stall_on_a_kink_that_is_not_the_optimum_is_not_converged(per_fluid_fits):
    """A stalled end put on the crease of a point's onset a little off the optimum: the active-set step finds
    the minimum on that crease, its multiplier has the wrong sign (chi^2 falls off the crease towards the
    optimum), and the end stays stalled, without a Gauss-Newton distance that means nothing there."""
    result = per_fluid_fits[1]
    problem = result.search.problem
    z = problem.unconstrained([result[name] for name in problem.names])
    assert not _kinks.at_onset(problem, z)
    # The point whose onset along a[fluid0] lies nearest the optimum, and z moved onto that onset.
    j = problem.names.index("a[fluid0]")
    kinks = _kinks.kinks(problem, z[None], [j])[0]
    i = int(np.nanargmin(np.abs(kinks - z[j])))
    moved = z.copy()
    moved[j] = kinks[i]
    r, J = problem.evaluate(moved[None])
    stalled = fit._optimize.Polished(moved, float(r[0] @ r[0]), r[0], J[0], 10, fit.Status.STALLED, 0.5, {})
    assert _kinks.at_onset(problem, moved) == {j: i}
    assert fit._optimize.minimum_on_kinks(problem, stalled, fit.TOLERANCE) is None
    report = fit._result.build(problem, stalled, optimizer="lbfgs", tolerance=fit.TOLERANCE, start=(),
                               local_minima=(), history={}, timings={}, notes=())
    assert not report.trusted and any("distance to the optimum is unknown" in p for p in report.problems)
    assert not any("estimated distance" in p for p in report.problems)
    assert "estimated distance" not in report.report() and "distance to the optimum is unknown" in report.report()
    # At max_iterations on the same crease the distance means nothing either.
    stopped = dataclasses.replace(stalled, status=fit.Status.MAX_ITERATIONS)
    report = fit._result.build(problem, stopped, optimizer="lbfgs", tolerance=fit.TOLERANCE, start=(),
                               local_minima=(), history={}, timings={}, notes=())
    assert "estimated distance" not in report.report() and "distance to the optimum is unknown" in report.report()


def test_a_one_series_optimum_on_a_kink_is_converged_with_intervals_that_match_brute_force():
    """Set 20 of seed 2: one of 210 one-series draws whose optimum sits on a kink (eps holds point 2 at its
    onset, and point 12, at the same N / N0 at the other concentration, with it). Its standard errors are the
    clamped side's, and they bound the brute-force profile's half-widths."""
    dataset, _ = _drawn(random_sets.one_series, 2, 20)
    result = quiet_fit(dataset)
    assert result.trusted and any("kink" in note for note in result.notes), (result.problems, result.notes)
    # The error's history goes on along the kink's surface, down to the tolerance, in time order.
    history = result.search.history
    assert min(history["distance"]) <= fit.TOLERANCE and np.all(np.diff(history["seconds"]) >= 0), history
    reference, _ = brute_force.global_minimum(brute_force.widened(result.search.problem))
    assert result.chi2 <= reference * (1 + 1e-7)
    ends = _assert_ends_match(result)
    _assert_clamped_side_errors(result)
    for name in result.names:
        low, high = ends[name]["68.27%"]
        assert max(result[name] - low, high - result[name]) <= result.std[name], (name, low, high, result.std)


def test_the_papers_law_as_a_closure_model_finds_the_same_optimum_on_a_kink():
    """closure_model("barnocki-davis") is Eq. 9 again: on the set above, whose optimum holds a point at its onset,
    it knows the onset too, so the active set converges on the kink where it would stall beside it."""
    dataset, _ = _drawn(random_sets.one_series, 2, 20)
    paper, closure = (quiet_fit(dataset, model=model, intervals=False)
                      for model in (fit.BARNOCKI_DAVIS, fit.closure_model("barnocki-davis")))
    assert closure.trusted and any("kink" in note for note in closure.notes), (closure.problems, closure.notes)
    assert closure.chi2 == pytest.approx(paper.chi2, rel=1e-12)
    for name in paper.names:
        assert closure[name] == pytest.approx(paper[name], rel=1e-9)


def test_a_smooth_minimum_near_a_kink_is_not_called_one():
    """Set 1 of seed 2026 has its optimum near a kink, on a smooth minimum 0.17 in z (two standard errors) from
    the nearest onset: no note of a kink, and no one-sided Jacobian."""
    dataset, _ = _drawn(random_sets.one_series, 2026, 1)
    result = quiet_fit(dataset, intervals=False)
    problem = result.search.problem
    z = problem.unconstrained([result[name] for name in problem.names])
    assert result.trusted and not _kinks.at_onset(problem, z, within=1e-2)
    assert not any("kink" in note for note in result.notes), result.notes


def test_standard_errors_at_a_per_fluid_kink_are_the_clamped_sides(per_fluid_fits):
    """Set 5: a[fluid1] holds point 10 at its onset. The unclamped side's standard error of a[fluid1] is 1.58
    against the clamped side's 2.74; the profile's 68 % half-widths are 1.22 (unclamped) and 1.78 (clamped)."""
    result = per_fluid_fits[5]
    _assert_clamped_side_errors(result)
    note = next(note for note in result.notes if "kink" in note)
    assert "clamped side's" in note and "approximate (the profile" not in note
    assert note in result.report()


def _assert_clamped_side_errors(result):
    """The covariance is symmetric positive definite and is J^T J's inverse for J by central differences of the
    residuals a step into the clamped side of every kink: none of the kernel's derivatives."""
    problem = result.search.problem
    z = problem.unconstrained([result[name] for name in problem.names])
    at_onset = _kinks.points_at_onset(problem, z)
    assert at_onset
    covariance = result.covariance
    np.testing.assert_allclose(covariance, covariance.T, rtol=1e-12, atol=0)
    assert np.all(np.linalg.eigvalsh(covariance) > 0)
    std_z = np.sqrt(np.diag(covariance)) / np.abs(problem.derivative(z))
    step, h = 1e-4 * std_z, 1e-7 * std_z
    # The clamped side of each kink is the one where the point's residual does not move.
    probes = np.concatenate([z[None], z + np.diag(step), z - np.diag(step)])
    r, _ = problem.evaluate(probes)
    clamped = z.copy()
    for i, j in at_onset.items():
        up, down = abs(r[1 + j, i] - r[0, i]), abs(r[1 + problem.k + j, i] - r[0, i])
        assert min(up, down) == 0 and max(up, down) > 0, (up, down)
        toward = z[j] + (step[j] if up == 0 else -step[j])
        assert clamped[j] in (z[j], toward), "points on one coordinate clamp on the same side"
        clamped[j] = toward
    r, _ = problem.evaluate(np.concatenate([clamped + np.diag(h), clamped - np.diag(h)]))
    J_z = ((r[:problem.k] - r[problem.k:]) / (2 * h[:, None])).T
    for i in at_onset:
        assert np.all(J_z[i] == 0), "the step stays on the clamped side"
    J = J_z / problem.derivative(z)[None, :]
    # J is taken 1e-4 standard errors into the clamped side, not at z: the smooth rows differ from z's by that
    # order (the covariances differ by 4e-5 on both kink optima tested); the other side's is 11-40 % away.
    np.testing.assert_allclose(covariance, np.linalg.inv(J.T @ J), rtol=2e-4, atol=0)


def test_the_active_set_step_finds_the_optimum_on_the_kink_from_a_stall_elsewhere_on_it(per_fluid_fits):
    """From a stalled end on the same crease, 1e-2 off in every free coordinate, the step returns the fit's
    optimum on the kink: the surface solved, the multipliers' signs right."""
    result = per_fluid_fits[5]
    problem = result.search.problem
    z = problem.unconstrained([result[name] for name in problem.names])
    active = _kinks.at_onset(problem, z)
    assert active
    moved = z + 1e-2 * np.where(np.isin(np.arange(problem.k), list(active)), 0.0, 1.0)
    for j, i in active.items():
        moved[j] = _kinks.kinks(problem, moved[None], [j])[0, i]
    r, J = problem.evaluate(moved[None])
    stalled = fit._optimize.Polished(moved, float(r[0] @ r[0]), r[0], J[0], 10, fit.Status.STALLED, 0.5, {})
    assert stalled.chi2 > result.chi2 + 1e-3
    found = fit._optimize.minimum_on_kinks(problem, stalled, fit.TOLERANCE)
    assert found is not None and found.status is fit.Status.CONVERGED and found.kink
    assert found.chi2 == pytest.approx(result.chi2, rel=1e-10)
    np.testing.assert_allclose(found.z, z, atol=1e-6)


def test_a_fit_that_runs_a_towards_zero_says_so():
    """mu = 0.8 at N = 1, 2, 3: chi^2 falls as a -> 0 (with eps near 0.075), a bound the physics does not have."""
    dataset = data.BagnoldData.from_arrays(N=[1.0, 2.0, 3.0], mu=0.8, nu=0.4, name="a -> 0")
    with pytest.warns(RuntimeWarning):
        result = fit.fit(dataset)
    assert not result.trusted and result.values["a"] < 1e-3
    assert any(line.startswith("a = ") and "ends on the edge of its range (0, inf), a bound the physics does not "
               "have, so no optimum" in line for line in result.problems), result.problems
    assert result.cause.startswith("the data"), "however the search ended, the edge is the data's doing"


def test_data_as_well_fitted_at_a_to_zero_as_anywhere_have_no_optimum():
    """Six repeats at N = 1000 and at 2000, the same values at both: mu does not depend on N, which the model gives
    only where e = eps at every St, as a -> 0. chi^2 there is the repeats' scatter about their mean, 35 exactly. In
    z = log a the gradient vanishes on the way, and the polish converges where it comes to rest (a = 1e-7): the
    profile, as low out at a = 1e-25, says that the optimum is the edge, which the physics does not have."""
    mu = np.repeat([0.31, 0.32, 0.33, 0.34, 0.35, 0.36], 2)
    dataset = data.BagnoldData.from_arrays(N=np.tile([1000.0, 2000.0], 6), mu=mu, nu=0.5, mu_err=0.01, name="flat")
    with pytest.warns(RuntimeWarning, match="no result to trust"):
        result = fit.fit(dataset)
    scatter = np.sum((mu - mu.mean()) ** 2) / 0.01**2
    assert scatter == pytest.approx(35.0, rel=1e-12) and result.chi2 == pytest.approx(scatter, rel=1e-12)
    edge = np.asarray(granjax.mu(np.array([1000.0, 2000.0]), result["eps"], 1e-30, 0.5))
    assert edge == pytest.approx(np.full(2, mu.mean()), rel=1e-6), "at the edge mu is constant, at the data's mean"
    assert not result.trusted and result.identifiability is fit.Identifiability.ON_BOUND
    assert any(line.startswith("a = ") and "the data push a to that edge, where the model has no optimum" in line
               for line in result.problems), result.problems
    assert result.cause.startswith("the data") and result.intervals["a"]["95%"][0] is None
    # On the plateau above the onsets the polish stalls on its way to a -> 0: the cause is still the data's.
    N = np.geomspace(1e4, 1e5, 8)
    mu = [0.311324, 0.303585, 0.30375, 0.285252, 0.323496, 0.316871, 0.302981, 0.312973]
    with pytest.warns(RuntimeWarning, match="likely cause: the data"):
        stalled = fit.fit(data.BagnoldData.from_arrays(N=N, mu=mu, nu=0.5, mu_err=0.03 * np.array(mu), name="above"))
    assert stalled.status is fit.Status.STALLED and stalled.identifiability is fit.Identifiability.ON_BOUND
    assert stalled.cause.startswith("the data") and stalled["a"] < 1e-3


def test_every_point_below_its_onset_says_the_data_say_nothing_there():
    """mu at its clamped value mu(e = 0) at every point, N far below the onsets of the scan's range: no parameter
    moves mu at any point."""
    N = np.geomspace(20, 2e4, 12) * 1e-6
    mu = np.full(12, float(granjax.stress_ratio(0.0)))
    with pytest.warns(RuntimeWarning):
        result = fit.fit(data.BagnoldData.from_arrays(N=N, mu=mu, nu=0.5, mu_err=0.02 * mu, name="clamped"))
    assert not result.trusted
    assert any("0 of the 12 points lie above their onset N0" in line and "the data say nothing of the parameters "
               "there" in line for line in result.problems), result.problems


def test_an_optimum_far_beyond_the_scans_range_is_found_beside_the_kinks():
    """mu depends on N and a through N / a alone (beta = a lambda^(1/2) (1 + eps) / N): the model's mu at a million
    times the N is fitted, at these N, by a million times smaller an a, 5e-6, far below the grid's range of a.
    There every point sits below its onset; a hair beside a point's onset it does not."""
    N = np.geomspace(20, 2e4, 12) * 1e-6
    mu = np.asarray(granjax.mu(N * 1e6, 0.95, 5.0, 0.5))
    result = fit.fit(data.BagnoldData.from_arrays(N=N, mu=mu, nu=0.5, mu_err=0.02 * mu, name="N / a"))
    assert result.converged and result["eps"] == pytest.approx(0.95, rel=1e-9)
    assert result["a"] == pytest.approx(5e-6, rel=1e-9) and result.chi2 < 1e-16


def test_a_parameter_whose_95_percent_profile_spans_its_range_is_not_determined():
    """Ten points on the plateau below the onset (mu = mu(0) with 4 % scatter): the fit bends the curve into the
    scatter, and a's 68 % interval closes, but at 95 % the data allow any a; a brute-force profile agrees."""
    rng = np.random.default_rng(31)
    noise = rng.uniform(0.02, 0.05)
    N, nu = np.logspace(0, 1.8, 10), rng.uniform(0.3, 0.6, 10)
    mu = np.asarray(granjax.mu(N, 0.95, 5.0, nu)) * np.exp(noise * rng.standard_normal(10))
    with pytest.warns(RuntimeWarning, match="no result to trust"):
        result = fit.fit(data.BagnoldData.from_arrays(N=N, mu=mu, nu=nu, mu_err=noise * mu, name="plateau"))
    assert result.converged and not result.trusted and result.identifiability is fit.Identifiability.UNBOUNDED
    assert result.intervals["a"]["95%"] == (None, None) and None not in result.intervals["a"]["68.27%"]
    assert "a stays below its 95% threshold out to both ends" in " ".join(result.problems)
    problem = result.search.problem
    index = problem.names.index("a")
    threshold = fit.delta_chi2_threshold(fit.LEVELS["95%"], result.n_points, result.chi2, True)
    for a in (1e-3, 1e-1, 10.0, 1e3):
        x = problem.transforms[index].to_unconstrained(a)
        assert brute_force.profile_value(problem, index, x) - result.chi2 < threshold, a


def _twelve_fluids_near_their_onsets():
    """12 fluids of 3-10 points from below to far above their onsets, each its own a (0.1 to 50), one eps."""
    return _fluids_near_their_onsets([1, 12, sum(map(ord, "onset")), 1], 12, (3, 10), (0.3, 30))


def _fluids_near_their_onsets(seed, fluids, points, span):
    """``fluids`` fluids of ``points`` (a range) points each, from ``span[0]`` to ``span[1]`` times their onset N0
    (each scattered by 10^+-0.1), each its own a (0.1 to 50), one eps (0.5 to 0.999), 2-8 % noise."""
    rng = np.random.default_rng(seed)
    eps, noise = rng.uniform(0.5, 0.999), rng.uniform(0.02, 0.08)
    N, nu, mu, fluid = [], [], [], []
    for label in range(fluids):
        a, concentration, m = 10 ** rng.uniform(-1, np.log10(50)), float(rng.choice([0.3, 0.45, 0.6])), \
            int(rng.integers(points[0], points[1] + 1))
        onset = float(granjax.bagnold_number(0.0, eps, a, concentration))
        at = np.clip(onset * np.geomspace(*span, m) * 10 ** rng.uniform(-0.1, 0.1, m), 1, 1e5)
        N.append(at)
        nu.append(np.full(m, concentration))
        mu.append(np.asarray(granjax.mu(at, eps, a, concentration)) * rng.lognormal(0, noise, m))
        fluid += [f"f{label}"] * m
    N, nu, mu = (np.concatenate(x) for x in (N, nu, mu))
    return data.BagnoldData.from_arrays(N=N, mu=mu, nu=nu, mu_err=noise * mu, fluid=np.array(fluid))


def test_eps_profile_of_a_per_fluid_fit_leaves_no_label_beside_a_crease():
    """a per fluid, 12 fluids near their onsets: with eps held the labels are independent, so eps's profile is
    the sum over the fluids of each one's own profile, each found by brute force. Held at eps's 95 % end, one
    fluid's a (f7, 6 points) has a shallow valley behind a concave crease beside its deepest one: the inner
    minimum must leave it, or the end falls short of the brute force's."""
    dataset = _twelve_fluids_near_their_onsets()
    result = quiet_fit(dataset, per={"a": "fluid"})
    assert result.trusted, result.problems
    problem = result.search.problem
    threshold = fit.delta_chi2_threshold(fit.LEVELS["95%"], result.n_points, result.chi2, True)
    fluids = [brute_force.widened(fit.Problem(brute_force._subset(dataset, dataset.fluid == label),
                                              model=problem.model)) for label in problem.labels["a"]]
    to_z = problem.transforms[0].to_unconstrained

    def brute(eps):
        return sum(brute_force.profile_value(one, 0, float(to_z(np.array(eps)))) for one in fluids)

    low, high = result.intervals["eps"]["95%"]
    crossing = brentq(lambda eps: brute(eps) - result.chi2 - threshold, low - 0.02, low + 0.005, xtol=1e-12)
    assert low == pytest.approx(crossing, abs=1e-6 * result.std["eps"])
    # A standard error beyond, f9's a holds a point at its onset: the inner polish stalls on that kink, and every
    # other fluid's a with it, unless the active set, with eps held, takes it on.
    beyond = low - result.std["eps"]
    assert fit.profile(result, "eps", [beyond])[0] == pytest.approx(brute(beyond), rel=1e-9)


def test_a_labels_narrow_deepest_valley_between_the_grids_points_is_found_at_the_profiles_end():
    """6 fluids of 8 points, a per fluid: held at eps's 95 % end, fluid 2's own chi^2 has its deepest valley (a near
    7.46) narrower than a cell of the per-label grid, beside a shallower one (a 8.11) where the inner polish ends.
    The per-label grid and its refinement around each label's lowest cells find it: the end and the profile on
    either side of it are the sums of each fluid's brute-force profile (left there, the end falls 0.0031 standard
    errors inside, and the profile is 2.8e-4 too high)."""
    dataset, per = random_sets.per_fluid(np.random.default_rng(5202), fluids=(6, 6))
    result = quiet_fit(dataset, per=per)
    assert result.trusted, result.problems
    problem = result.search.problem
    fluids = [brute_force.widened(fit.Problem(brute_force._subset(dataset, dataset.fluid == label),
                                              model=problem.model)) for label in problem.labels["a"]]
    to_z = problem.transforms[0].to_unconstrained

    def brute(eps):
        return sum(brute_force.profile_value(one, 0, float(to_z(np.array(eps)))) for one in fluids)

    threshold = fit.delta_chi2_threshold(fit.LEVELS["95%"], result.n_points, result.chi2, True)
    low = result.intervals["eps"]["95%"][0]
    crossing = brentq(lambda eps: brute(eps) - result.chi2 - threshold, low - 0.005, low + 0.002, xtol=1e-12)
    assert low == pytest.approx(crossing, abs=1e-6 * result.std["eps"])
    # Just outside the end, and just inside it, where the valley is a hundredth of a unit of ln a wide.
    beside = [low - 0.05 * result.std["eps"], low + 0.2 / 7 * result.std["eps"]]
    assert fit.profile(result, "eps", beside) == pytest.approx([brute(eps) for eps in beside], rel=1e-9)


def test_a_profile_point_beyond_the_end_has_every_fluid_at_its_own_minimum():
    """6 fluids of 4-10 points from 0.3 to 30 times their onsets, a per fluid: a standard error beyond eps's low
    95 % end, fluid f3's own minimum (a 0.23410) lies where a grid of 256 points along a leaves it 8e-5 in chi^2
    higher (a 0.23444); the profile there is the sum of each fluid's brute-force profile."""
    dataset = _fluids_near_their_onsets([11, 6], 6, (4, 10), (0.3, 30))
    result = quiet_fit(dataset, per={"a": "fluid"})
    assert result.trusted, result.problems
    problem = result.search.problem
    to_z = problem.transforms[0].to_unconstrained
    fluids = [brute_force.widened(fit.Problem(brute_force._subset(dataset, dataset.fluid == label),
                                              model=problem.model)) for label in problem.labels["a"]]
    beyond = result.intervals["eps"]["95%"][0] - result.std["eps"]
    brute = sum(brute_force.profile_value(one, 0, float(to_z(np.array(beyond)))) for one in fluids)
    assert fit.profile(result, "eps", [beyond])[0] == pytest.approx(brute, rel=1e-9)


def test_both_parameters_per_fluid_reach_each_fluids_own_brute_force_optimum():
    """eps and a per fluid, 6 fluids of 3-10 points near their onsets: the fluids are independent problems, so
    the fit's chi^2 is the sum of each fluid's own global minimum, found by brute force. One fluid (f0, 4 points)
    has its deepest valley (eps 0.496, a 24.3) narrower than a cell of a 16 x 16 grid of its own two values."""
    rng = np.random.default_rng([2, 6, sum(map(ord, "onset")), 2])
    rng.uniform(0.5, 0.999)
    noise = rng.uniform(0.02, 0.08)
    N, nu, mu, fluid = [], [], [], []
    for label in range(6):
        eps, a = rng.uniform(0.5, 0.999), 10 ** rng.uniform(-1, np.log10(50))
        concentration, m = float(rng.choice([0.3, 0.45, 0.6])), int(rng.integers(3, 11))
        onset = float(granjax.bagnold_number(0.0, eps, a, concentration))
        at = np.clip(onset * np.geomspace(0.3, 30, m) * 10 ** rng.uniform(-0.1, 0.1, m), 1, 1e5)
        N.append(at)
        nu.append(np.full(m, concentration))
        mu.append(np.asarray(granjax.mu(at, eps, a, concentration)) * rng.lognormal(0, noise, m))
        fluid += [f"f{label}"] * m
    N, nu, mu = (np.concatenate(x) for x in (N, nu, mu))
    dataset = data.BagnoldData.from_arrays(N=N, mu=mu, nu=nu, mu_err=noise * mu, fluid=np.array(fluid))
    result = quiet_fit(dataset, per={"a": "fluid", "eps": "fluid"}, intervals=False)
    assert result.trusted, result.problems
    brute = sum(brute_force.global_minimum(brute_force.widened(fit.Problem(
        brute_force._subset(dataset, dataset.fluid == label))), per_axis=100, polish=6)[0]
        for label in result.search.problem.labels["a"])
    assert result.chi2 == pytest.approx(brute, rel=1e-7)


def test_a_step_compiled_mid_polish_is_left_out_of_the_error_against_time(monkeypatch):
    """With per-label copies scipy's trust region moves the rows first and the optax step compiles at its first
    use, inside the polish: that compilation is not run time, and convergence.png's clock leaves it out. A clock
    that jumps 1000 s while the step is made shows it."""
    import types

    from granjax.fit import _optimize

    clock = {"offset": 0.0}
    real = _optimize.time.perf_counter
    fake = types.SimpleNamespace(perf_counter=lambda: real() + clock["offset"])
    made, program = [], _optimize._program

    def slow_to_make(*arguments):
        made.append(arguments)
        clock["offset"] += 1000.0
        return program(*arguments)

    monkeypatch.setattr(_optimize, "time", fake)
    monkeypatch.setattr(_optimize, "_program", slow_to_make)
    dataset = _twelve_fluids_near_their_onsets()
    result = quiet_fit(dataset, per={"a": "fluid"}, intervals=False)
    assert made and "lbfgs" in result.search.history["stage"]
    assert max(result.search.history["seconds"]) < 1000.0, result.search.history["seconds"]


def test_without_intervals_a_standard_error_past_an_open_end_is_not_called_identifiable():
    """Ten points below N = 20, mu about e = 0's 0.82: the fit lands where a few of them sit above their onset,
    eps = 0.1 +- 0.15 and a = 0.11 +- 0.26. The profile finds neither bounded (UNBOUNDED); without it, 1.96 standard
    errors past eps > 0 and a > 0 say only that the curvature cannot tell (WIDE), and the result is not trusted. A
    fit whose standard errors stay inside is unchanged, and eps = 1, an end the physics allows, is no such end."""
    rng = np.random.default_rng(0)
    flat = {"N": np.geomspace(1, 20, 10), "nu": 0.4, "mu": 0.82 + 0.01 * rng.standard_normal(10), "mu_err": 0.01}
    profiled, unprofiled = quiet_fit(flat), quiet_fit(flat, intervals=False)
    assert profiled.identifiability is fit.Identifiability.UNBOUNDED and not profiled.trusted
    assert unprofiled.identifiability is fit.Identifiability.WIDE and not unprofiled.trusted
    assert unprofiled.values == profiled.values and unprofiled.std == profiled.std
    assert [line.split(":")[0] for line in unprofiled.problems[-2:]] == [
        f"{name} = {unprofiled.values[name]:.4g} +- {unprofiled.std[name]:.3g}" for name in ("eps", "a")]
    N = np.geomspace(100, 1e4, 20)
    for eps in (0.95, 1.0):
        mu = np.asarray(granjax.mu(N, eps, 5.0, 0.4)) * (1 + 0.01 * np.sin(np.arange(20)))
        located = quiet_fit({"N": N, "nu": 0.4, "mu": mu, "mu_err": 0.01 * mu}, intervals=False)
        assert located.trusted and located.identifiability in (fit.Identifiability.IDENTIFIABLE,
                                                               fit.Identifiability.AT_BOUND), located.problems


def test_a_label_whose_points_all_lie_below_its_onset_bounds_its_a_on_one_side_only_and_is_not_trusted():
    """Four points of one fluid below N0 say only that its a is large enough to keep them there: the profile of
    a[low] crosses its thresholds below the optimum and stays below them out to a -> infinity, an edge the physics
    does not have. Its +- std (the curvature at the optimum) would pass for a determination; the fit is UNBOUNDED."""
    N = [20.0, 39.89473197550057, 79.57948196985137, 158.74010519681985, 316.644697529495, 631.6227669701317,
         1259.9210498948728, 2513.210629792361, 5013.193223677262, 10000.0, 5.0, 10.0, 20.0, 30.0]
    mu = [0.9075801527422597, 0.7212260977112892, 0.8368466761448329, 0.48590421260105116, 0.3342298636742748,
          0.27161931256897087, 0.22125676825276183, 0.22825471128479488, 0.21475550496053372, 0.26091946652624415,
          0.8288384471888226, 0.8052110275051636, 0.8080884802962542, 0.792611834152255]
    dataset = data.BagnoldData.from_arrays(N=N, mu=mu, nu=np.full(14, 0.375), mu_err=0.05 * np.asarray(mu),
                                           fluid=["w"] * 10 + ["low"] * 4, name="a label below its onset")
    result = quiet_fit(dataset, per={"a": "fluid"})
    assert result.converged and not result.trusted
    assert result.identifiability is fit.Identifiability.UNBOUNDED
    for level, (low, high) in result.intervals["a[low]"].items():
        assert low is not None and high is None, level
    assert any(problem.startswith("the profile likelihood of a[low] stays below its 68.27% threshold out to the "
                                  "high end of its range") for problem in result.problems), result.problems
