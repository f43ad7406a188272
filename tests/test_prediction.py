"""The fitted curve's standard error (`granjax.fit.prediction`) against independent computations.

The delta method's sqrt(g^T C g) is checked two ways that share nothing with the fit's
kernel but the covariance C: g by central differences of the public `granjax.mu`, and the
spread of `granjax.mu` over parameter vectors drawn from N(theta, C). The data set is made
here at (eps, a) = (0.85, 3), unlike the bundled one, and is fitted three ways: shared,
a per series, eps fixed.
"""

import re

import numpy as np
import pytest

import granjax
from granjax import data, fit
from tests.support import synthetic

TRUTH = (0.85, 3.0)
CONCENTRATIONS = (0.35, 0.5)
VARIANTS = {"shared": {}, "per": {"per": {"a": "series"}}, "fixed": {"fix": {"eps": 0.85}}}


@pytest.fixture(scope="module")
def fits(tmp_path_factory):
    path = synthetic.write_csv(tmp_path_factory.mktemp("prediction") / "set.csv", *TRUTH, list(CONCENTRATIONS),
                               N_range=(5.0, 3e4), per_series=12, seed=22)
    dataset = data.load(path)
    results = {name: fit.fit(dataset, intervals=False, **options) for name, options in VARIANTS.items()}
    for result in results.values():
        assert result.trusted, result.problems
    return results


def _natural(result, nu):
    """(eps, a) of the curve at ``nu``: fixed, shared or the series' own, as the model sees them."""
    label = f"nu{nu}"
    values = {**result.fixed, **result.values}
    return values["eps"], values.get("a", values.get(f"a[{label}]")), ({"a": label} if result.per else {})


def _grid(result, nu):
    """N from twice the onset N0 upward (the delta method does not hold at the kink), and two points below it."""
    eps, a, _ = _natural(result, nu)
    onset = float(granjax.bagnold_number(0.0, eps, a, nu))
    return np.concatenate([[onset / 4, onset / 2], np.geomspace(2 * onset, 1e5, 9)])


def _free(result, nu):
    """The free parameters the curve at ``nu`` depends on, and how each enters granjax.mu (eps or a)."""
    label = f"nu{nu}"
    return [(name, name.partition("[")[0]) for name in result.names
            if "[" not in name or name == f"a[{label}]"]


@pytest.mark.parametrize("variant", VARIANTS)
def test_standard_error_matches_central_differences_of_granjax_mu(fits, variant):
    result = fits[variant]
    for nu in CONCENTRATIONS:
        eps, a, labels = _natural(result, nu)
        N = _grid(result, nu)
        predicted = fit.prediction(result, N, nu, labels)
        np.testing.assert_allclose(predicted.mu, granjax.mu(N, eps, a, nu), rtol=1e-13)
        g = np.zeros((len(N), len(result.names)))
        for name, base in _free(result, nu):
            step = 1e-6 * (1.0 if base == "eps" else a)
            shifted = [dict(eps=eps, a=a) for _ in range(2)]
            shifted[0][base] += step
            shifted[1][base] -= step
            up, down = (np.asarray(granjax.mu(N, p["eps"], p["a"], nu)) for p in shifted)
            g[:, result.names.index(name)] = (up - down) / (2 * step)
        expected = np.sqrt(np.einsum("ni,ij,nj->n", g, result.covariance, g))
        # Central differences at a step of 1e-6: truncation ~1e-12, rounding ~1e-10 relative.
        np.testing.assert_allclose(predicted.std, expected, rtol=1e-6)
        assert np.all(predicted.std[:2] == 0.0), "below N0 mu is clamped and depends on no parameter"
        assert np.all(predicted.std[2:] > 0.0)
        low, high = predicted.band()
        np.testing.assert_allclose(high - predicted.mu, 1.959963984540054 * predicted.std, rtol=1e-12)  # (mu + z s) - mu rounds


DRAWS = 20000


@pytest.mark.parametrize("variant", ["shared", "per"])
def test_standard_error_matches_the_spread_of_mu_over_parameters_drawn_from_the_covariance(fits, variant):
    """The draws' standard deviation of mu(N) against sqrt(g^T C g).

    With 20000 draws the sample standard deviation has a relative standard error of
    1/sqrt(2 (n - 1)) = 0.5 %; 5 of them allow 2.5 %. The fit's relative standard errors
    are ~0.5 % (eps) and ~4 % (a), so the second-order terms the delta method drops are of
    the order of their square, well inside that.
    """
    result = fits[variant]
    rng = np.random.default_rng(7)
    theta = rng.multivariate_normal([result.values[name] for name in result.names], result.covariance, DRAWS)
    for nu in CONCENTRATIONS:
        _, _, labels = _natural(result, nu)
        N = _grid(result, nu)[2:]
        column = {base: theta[:, result.names.index(name)] for name, base in _free(result, nu)}
        mu = np.asarray(granjax.mu(N[None, :], column["eps"][:, None], column["a"][:, None], nu))
        spread = mu.std(axis=0, ddof=1)
        np.testing.assert_allclose(fit.prediction(result, N, nu, labels).std, spread, rtol=5 / np.sqrt(2 * DRAWS))


def test_labels_are_checked(fits):
    with pytest.raises(ValueError, match="per label"):
        fit.prediction(fits["per"], [100.0], 0.35)
    with pytest.raises(ValueError, match="no fitted value"):
        fit.prediction(fits["per"], [100.0], 0.35, {"a": "glycerol"})
    with pytest.raises(ValueError, match="not fitted per label"):
        fit.prediction(fits["shared"], [100.0], 0.35, {"a": "nu0.35"})


def test_a_prediction_or_a_profile_of_the_wrong_shape_name_or_range_says_so(fits):
    """A notebook's slips, each a FitError that names what was wrong: N of two axes, nu of another shape than N,
    a parameter the fit does not have (or holds), a value outside the range; a number is a number's worth."""
    shared = fits["shared"]
    for N, nu, shapes in ((np.full((2, 3), 1e3), 0.4, "(2, 3) and nu of shape ()"),
                          ([1e3, 2e3], [0.4, 0.4, 0.4], "(2,) and nu of shape (3,)")):
        with pytest.raises(fit.FitError, match=re.escape(f"prediction: N must be a number or a 1-D array, and nu a "
                                                         f"number or an array of N's shape; got N of shape {shapes}")):
            fit.prediction(shared, N, nu)
    np.testing.assert_array_equal(fit.prediction(shared, 1e3, 0.4).mu, fit.prediction(shared, [1e3], [0.4]).mu)
    # Outside the ranges the model is NaN: a number, never; the message gives the range and the first value outside.
    for N, nu, message in (([], 0.4, "N holds no values"),
                           ([1e3, -1.0, -2.0], 0.4, "N = -1 at index 1 is outside its valid range [0, inf) (2 of 3 "
                                                    "values)"),
                           ([np.inf], 0.4, "N = inf at index 0 is outside its valid range [0, inf)"),
                           ([1e3], shared.nu_max, f"nu = {shared.nu_max:g} is outside its valid range (0, nu_max = "
                                                  f"{shared.nu_max:g})")):
        with pytest.raises(fit.FitError, match=re.escape(f"prediction: {message}")):
            fit.prediction(shared, N, nu)
    for name, values, message in (
            ("b", [1.0], "'b' is not a free parameter of the fit; the free parameters are eps, a"),
            ("eps", [0.9, 1.2], "the values of eps must be a number or a 1-D array inside its range (0, 1]; got 1.2"),
            ("a", -1.0, "the values of a must be a number or a 1-D array inside its range (0, inf); got -1"),
            ("a", np.ones((2, 2)), "the values of a must be a number or a 1-D array inside its range (0, inf); got "
                                   "shape (2, 2)")):
        with pytest.raises(fit.FitError, match=re.escape(f"profile: {message}")):
            fit.profile(shared, name, values)
    with pytest.raises(fit.FitError, match=re.escape("'eps' is not a free parameter of the fit (held: it is fixed")):
        fit.profile(fits["fixed"], "eps", [0.9])
    at = shared.values["a"]
    assert fit.profile(shared, "a", at) == fit.profile(shared, "a", [at])[0]


@pytest.mark.parametrize("variant", VARIANTS)
def test_a_curves_prediction_is_the_prediction_along_its_grid(fits, variant):
    """`predicted` on the curves of `fit.curves` (all groups in one evaluation) gives `prediction`'s numbers, group by
    group: the labels, concentrations and slices of the shared evaluation line up."""
    result = fits[variant]
    N = np.geomspace(3.0, 3e4, 37)
    curves = fit.curves(result.search.problem, result.values, N)
    assert len(curves) == len(CONCENTRATIONS)
    for curve in curves:
        one = fit.prediction(result, N, curve.nu, curve.labels)
        from_curve = fit.predicted(result, curve)
        np.testing.assert_array_equal(from_curve.mu, one.mu)
        np.testing.assert_array_equal(from_curve.std, one.std)
        np.testing.assert_array_equal(from_curve.jacobian, one.jacobian)
        eps, a, _ = _natural(result, curve.nu)
        np.testing.assert_allclose(curve.mu, granjax.mu(N, eps, a, curve.nu), rtol=1e-13)
