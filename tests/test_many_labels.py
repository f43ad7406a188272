"""Fits with one copy of a parameter per label, for many labels: the optimum, and programs that do not grow.

For fixed eps the labels' a are independent one-dimensional least-squares problems: each is
found here by a dense grid in ln a and scipy's bounded scalar minimiser around the grid's best,
on granjax.mu alone, and compared with the joint fit.
"""

import jax
import jax.extend.core
import numpy as np
import pytest
from scipy.optimize import minimize_scalar

import granjax
from granjax import data, fit
from granjax.fit._kinks import on_surface, points_at_onset
from granjax.fit._problem import Problem, jacobian
from tests.support.synthetic import write_labels_csv


def _label_minimum(N, mu, mu_err, nu, eps):
    """min over a of one label's chi^2 at fixed eps: a grid of 801 values of ln a in [ln 0.2, ln 50], refined."""

    def chi2(ln_a):
        ln_a = np.atleast_1d(ln_a)
        model = np.asarray(granjax.mu(np.tile(N, len(ln_a)), np.full(len(ln_a) * len(N), eps),
                                      np.repeat(np.exp(ln_a), len(N)), np.full(len(ln_a) * len(N), nu)))
        return np.sum(((model.reshape(len(ln_a), len(N)) - mu) / mu_err) ** 2, axis=1)

    grid = np.linspace(np.log(0.2), np.log(50.0), 801)
    values = chi2(grid)
    best = int(np.argmin(values))
    low, high = grid[max(best - 1, 0)], grid[min(best + 1, len(grid) - 1)]
    found = minimize_scalar(lambda x: chi2(x)[0], bounds=(low, high), method="bounded",
                            options={"xatol": 1e-11})
    return float(np.exp(found.x)), float(found.fun)


def _fifty_runs():
    """50 runs of 5 points each from N = 20 to 2e4, at two concentrations, 4 % scatter, written to 6 digits as a
    lab's file holds them: an optimum on a kink surface of three points at their onset, two of which a polish
    on the first one's surface stalls on."""
    rng = np.random.default_rng(3)
    columns = {"N": [], "mu": [], "nu": [], "mu_err": [], "series": []}
    for k in range(50):
        nu = 0.375 if k % 2 else 0.555
        N = np.geomspace(20, 2e4, 5) * rng.uniform(0.8, 1.2)
        mu = np.asarray(granjax.mu(N, 0.95, 5.0, nu)) * np.exp(0.04 * rng.standard_normal(5))
        for name, values in (("N", N), ("mu", mu), ("mu_err", 0.05 * mu)):
            columns[name] += [float(f"{value:.6g}") for value in values]
        columns["nu"] += [nu] * 5
        columns["series"] += [f"run {k:02d}"] * 5
    return data.BagnoldData.from_arrays(**columns, name="fifty runs")


@pytest.mark.parametrize("case", ["60 labels", "50 runs on three kinks"])
def test_per_label_optimum_agrees_with_independent_one_label_fits(tmp_path, case):
    if case == "60 labels":
        write_labels_csv(tmp_path / "labels.csv", 60, seed=11, points=(3, 5))
        dataset = data.load(tmp_path / "labels.csv")
    else:
        dataset = _fifty_runs()
    result = fit.fit(dataset, per={"a": "series"}, intervals=False)
    assert result.converged and result.trusted, result.message
    eps = result.values["eps"]
    labels = sorted(set(dataset.series.tolist()))
    assert len(labels) == {"60 labels": 60, "50 runs on three kinks": 50}[case]
    if case != "60 labels":
        problem = result.search.problem
        at_onset = points_at_onset(problem, problem.unconstrained([result[name] for name in problem.names]))
        assert len(at_onset) >= 2, at_onset

    def profile(eps):
        found = {}
        for label in labels:
            rows = dataset.series == label
            found[label] = _label_minimum(dataset.N[rows], dataset.mu[rows], dataset.mu_err[rows],
                                          float(dataset.nu[rows][0]), eps)
        return found

    at_optimum = profile(eps)
    for label in labels:
        assert result.values[f"a[{label}]"] == pytest.approx(at_optimum[label][0], rel=1e-5), label
    chi2 = sum(value for _, value in at_optimum.values())
    assert result.chi2 == pytest.approx(chi2, rel=1e-7)
    # eps is the minimum of the labels' summed minima: one standard error to either side, the profile is higher.
    step = result.std["eps"]
    for side in (-step, step):
        assert sum(value for _, value in profile(eps + side).values()) > chi2


def _equations(jaxpr):
    """Equations of a jaxpr, counting those of the jaxprs inside its equations (jit, cond, custom rules)."""
    count = 0
    for equation in jaxpr.eqns:
        count += 1
        for parameter in equation.params.values():
            for inner in parameter if isinstance(parameter, (tuple, list)) else [parameter]:
                if isinstance(inner, jax.extend.core.ClosedJaxpr):
                    count += _equations(inner.jaxpr)
                elif isinstance(inner, jax.extend.core.Jaxpr):
                    count += _equations(inner)
    return count


@pytest.mark.parametrize("traced", ["kernel", "kink surface"])
def test_the_traced_programs_do_not_grow_with_the_number_of_labels(tmp_path, traced):
    counts = []
    for labels in (12, 40):
        write_labels_csv(tmp_path / f"labels{labels}.csv", labels, seed=labels, points=(3, 4))
        problem = Problem(data.load(tmp_path / f"labels{labels}.csv"), per={"a": "series"})
        points = problem.device_points
        z = problem.unconstrained([0.9] + [2.0] * (problem.k - 1))
        assert problem.k == labels + 1
        if traced == "kernel":
            program = jax.make_jaxpr(lambda z: jacobian(problem.structure, z, points))(z)
        else:
            constrained = np.full(problem.k, -1, np.int32)
            program = jax.make_jaxpr(lambda z: on_surface(problem.structure, z, constrained, points))(z)
        counts.append(_equations(program.jaxpr))
    assert counts[0] == counts[1]
    assert counts[0] > 10


def test_copies_whose_chi2_is_not_quadratic_within_two_standard_errors_are_named(tmp_path):
    # Seed 0's labels run0018 and run0019 have their lowest point near its onset N0: chi^2 flattens within two
    # standard errors on one side, and the truth of run0019 lies several of the curvature's standard errors out.
    truth = write_labels_csv(tmp_path / "labels.csv", 20, seed=0)
    dataset = data.load(tmp_path / "labels.csv")
    result = fit.fit(dataset, per={"a": "series"})
    assert result.trusted, result.message
    assert abs(result.values["a[run0019]"] - truth["run0019"]) > 4 * result.std["a[run0019]"]
    copies = [f"a[{label}]" for label in sorted(truth)]
    rises = fit.tangent_rises(result, copies)

    def chi2(theta):
        values = dict(zip(result.names, theta))
        a = np.array([values[f"a[{label}]"] for label in dataset.series])
        model = np.asarray(granjax.mu(dataset.N, np.full(len(a), values["eps"]), a, dataset.nu))
        return float(np.sum(((model - dataset.mu) / dataset.mu_err) ** 2))

    theta = np.array([result.values[name] for name in result.names])
    C = result.covariance
    for j, name in enumerate(copies):
        index = result.names.index(name)
        tangent = C[:, index] / np.sqrt(C[index, index])
        for side, sign in enumerate((1.0, -1.0)):
            rise = (chi2(theta + 2.0 * sign * tangent) - result.chi2) / 4.0
            assert rises[side, j] == pytest.approx(rise, rel=1e-6, abs=1e-9), name
    off = {name for j, name in enumerate(copies) if not np.all((0.5 <= rises[:, j]) & (rises[:, j] <= 2.0))}
    assert {"a[run0018]", "a[run0019]"} <= off and len(off) < len(copies) // 2
    [note] = [note for note in result.notes if "not quadratic" in note]
    assert f"For {len(off)} of the 20 copies" in note
    assert all(name in note for name in off) and not any(f"{name} (" in note for name in set(copies) - off)


def test_a_label_whose_point_cannot_be_evaluated_leaves_the_other_labels_parts_of_chi2():
    """Each label's part of chi^2 on a grid row: inf for the label of a point whose residual is not finite there,
    the sum of its own points' squares for every other (inf x 0 in a sum over all points would be NaN for all)."""
    from granjax.fit._scan import by_label

    dataset = data.BagnoldData.from_arrays(N=[100, 200, 300, 400, 500], mu=0.4, nu=0.5,
                                           fluid=["water", "oil", "water", "glycerin", "oil"])
    problem = Problem(dataset, per={"a": "fluid"})
    squares = np.array([[1.0, 2.0, 4.0, 8.0, 16.0], [1.0, np.inf, 4.0, 8.0, np.nan]])
    # Labels in the order the data first name them: water, oil, glycerin.
    np.testing.assert_array_equal(by_label(problem, ["a"], squares), [[5.0, 18.0, 8.0], [5.0, np.inf, 8.0]])


def test_labels_keep_the_order_the_data_first_name_them_in():
    """Not text order, where 'run 10' sorts before 'run 2': each point's copy is its own label's."""
    series = np.array(["run 2", "run 10", "run 2", "run 1", "run 10", "run 1"])
    N = np.geomspace(100, 1e4, len(series))
    dataset = data.BagnoldData.from_arrays(N=N, mu=np.asarray(granjax.mu(N, 0.9, 2.0, 0.5)), nu=0.5, series=series)
    problem = Problem(dataset, per={"a": "series"})
    assert problem.labels == {"a": ("run 2", "run 10", "run 1")}
    assert problem.names == ("eps", "a[run 2]", "a[run 10]", "a[run 1]")
    [group] = problem.points.groups
    assert [problem.labels["a"][g] for g in np.asarray(group)[:len(series)]] == series.tolist()
