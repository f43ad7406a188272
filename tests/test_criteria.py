"""Information criteria by the weights, and the comparison that ranks by AICc, against the formulas written out here."""

import math

import numpy as np
import pytest

import granjax
from granjax import data, fit

EXACT = [
    # (chi2, n, k, absolute sigma) -> AIC, AICc, BIC written out by hand (Burnham & Anderson 2002, eqs. 2.1, 2.14)
    ((6.9, 30, 2, True), (6.9 + 4, 6.9 + 4 + 12 / 27, 6.9 + 2 * math.log(30))),
    # Unit weights: sigma is estimated too, K = k + 1 = 3 (Burnham & Anderson sec. 2.2).
    ((6.9, 30, 2, False), (30 * math.log(6.9 / 30) + 6, 30 * math.log(6.9 / 30) + 6 + 24 / 26,
                           30 * math.log(6.9 / 30) + 3 * math.log(30))),
    ((12.5, 20, 5, True), (22.5, 22.5 + 60 / 14, 12.5 + 5 * math.log(20))),
    ((0.0, 10, 2, True), (4.0, 4.0 + 12 / 7, 2 * math.log(10))),
]


@pytest.mark.parametrize("arguments, expected", EXACT)
def test_information_criteria_match_their_formulas(arguments, expected):
    criteria = fit.information_criteria(*arguments)
    np.testing.assert_allclose(criteria, expected, rtol=1e-14)


def test_information_criteria_undefined_where_their_formulas_are():
    assert fit.information_criteria(0.0, 10, 2, False) == (None, None, None)  # ln 0
    assert fit.information_criteria(1.0, 4, 2, False)[1] is None  # n - K - 1 = 0, K = 3 with sigma
    aic, aicc, bic = fit.information_criteria(1.0, 3, 2, True)  # n - k - 1 = 0
    assert aic == 5.0 and aicc is None and bic == pytest.approx(1 + 2 * math.log(3))


def _noisy(mu_err_scale):
    rng = np.random.default_rng(28)
    N = np.geomspace(30, 3e4, 24)
    nu = np.tile([0.45, 0.55], 12)
    mu = np.asarray(granjax.mu(N, 0.85, 2.0, nu))
    mu = mu * (1 + 0.03 * rng.standard_normal(24))
    mu_err = None if mu_err_scale is None else mu_err_scale * 0.03 * mu
    return data.BagnoldData.from_arrays(N=N, mu=mu, nu=nu, mu_err=mu_err, name="criteria")


def test_the_fit_and_the_comparison_use_the_criteria_of_their_weights():
    """mu_err that overstate the scatter: the comparison's weights come from AICc = chi2 + 2K + 2K(K+1)/(n-K-1)."""
    for scale in (None, 3.0):
        dataset = _noisy(scale)
        comparison = fit.compare(dataset, {"bd": {"model": fit.BARNOCKI_DAVIS},
                                           "exp": {"model": fit.EXPONENTIAL}}, intervals=False)
        n = len(dataset)
        aicc = {}
        for name, result in comparison.results.items():
            k, chi2 = len(result.names) + (scale is None), result.chi2  # K counts sigma with unit weights
            deviance = chi2 if scale is not None else n * math.log(chi2 / n)
            assert result.aic == pytest.approx(deviance + 2 * k, rel=1e-12)
            assert result.aicc == pytest.approx(deviance + 2 * k + 2 * k * (k + 1) / (n - k - 1), rel=1e-12)
            assert result.bic == pytest.approx(deviance + k * math.log(n), rel=1e-12)
            record = result.to_dict()
            assert record["aicc"] == result.aicc and f"AICc = {result.aicc:.4g}" in result.report()
            aicc[name] = result.aicc
        best = min(aicc, key=aicc.get)
        assert comparison.best == best
        w = {name: math.exp(-(value - aicc[best]) / 2) for name, value in aicc.items()}
        for name in aicc:
            assert comparison.weights[name] == pytest.approx(w[name] / sum(w.values()), rel=1e-12)
        tied = [name for name in aicc if name != best and aicc[name] - aicc[best] < fit.AIC_TIE]
        assert list(comparison.indistinguishable) == tied
        assert comparison.to_dict()["models"][0]["aicc"] == comparison.results["bd"].aicc
        assert "AICc" in comparison.table() and "dAICc" in comparison.table()
