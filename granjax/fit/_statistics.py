"""The fit's statistics from scipy.special: the profile's thresholds and the goodness of fit.

- The rise of chi^2 that bounds a profile-likelihood interval, as lmfit's ``conf_interval``
  sets it: with absolute sigma the chi^2_1 quantile; with unit weights, where sigma is
  estimated from the residuals, chi2_min F_(1, n-k)(level) / (n - k) (lmfit's F-test).
- The p-value of the fit, P(chi^2_dof >= chi2): the chi^2 distribution's survival function.
  Only with absolute sigma; with unit weights chi^2 has been used to estimate sigma and
  tests nothing.
- The information criteria of a least-squares fit of k parameters to n points, by the
  weights (Burnham & Anderson 2002, Model Selection and Multimodel Inference, sec. 2.2 and
  2.4), with K the parameters estimated (`counted_parameters`). With absolute sigma
  (``mu_err``) the Gaussian log-likelihood is -chi^2/2 plus a constant that no model changes,
  K = k, and AIC = chi^2 + 2K, BIC = chi^2 + K ln n. With unit weights sigma is estimated
  too, at its maximum-likelihood value chi^2/n: -2 ln L = n ln(chi^2/n) plus a constant, and
  K = k + 1 counts sigma, as Burnham & Anderson do for least squares (lmfit counts k alone;
  AIC and BIC differences between two such fits are the same either way, AICc's are not).
  Either way the small-sample AICc = AIC + 2K(K+1)/(n-K-1) (Burnham & Anderson eq. 2.14),
  defined for n > K + 1: on few points per parameter, the one to rank by.

The quantiles are scipy.special's, the functions behind ``scipy.stats.chi2.ppf`` (2
gammaincinv(dof/2, q)) and ``scipy.stats.f.ppf`` (fdtri): ``scipy.stats`` would import every
distribution it has.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from scipy.special import chdtr, chdtrc, fdtri, gammaincinv, ndtri

__all__ = ["LEVELS", "NORMAL_95", "Criteria", "chi2_distribution", "chi2_survival", "counted_parameters",
           "delta_chi2_threshold", "goodness_of_fit", "information_criteria", "statistics"]

LEVELS = {"68.27%": 0.6826894921370859, "95%": 0.95}
"""Confidence levels of the profile-likelihood intervals (one standard deviation, and 95 %)."""
NORMAL_95 = float(ndtri(0.975))
"""1.95996...: a normal error's 95 % range, in standard errors, either side."""


def delta_chi2_threshold(level: float, n_points: int, chi2_min: float, absolute_sigma: bool,
                         n_parameters: int = 2) -> float:
    """The rise of chi^2 that bounds a profile-likelihood interval at ``level`` (module docstring).

    **Arguments:** the confidence level in (0, 1); the number of points; chi^2 at the optimum;
    whether sigma is absolute; the number of free parameters (for the degrees of freedom).

    **Returns:** Delta chi^2: the chi^2_1 quantile, 2 gammaincinv(1/2, level), or the F_(1, dof) quantile, fdtri.
    """
    if absolute_sigma:
        return float(2 * gammaincinv(0.5, level))
    dof = n_points - n_parameters
    return float(chi2_min * fdtri(1, dof, level) / dof)


def chi2_survival(chi2: float, dof: int) -> float:
    """P(chi^2_dof >= chi2), ``scipy.special.chdtrc``: the regularised upper incomplete gamma Q(dof/2, chi2/2)."""
    return float(chdtrc(dof, chi2))


def chi2_distribution(chi2: float, dof: int) -> float:
    """P(chi^2_dof <= chi2), ``scipy.special.chdtr``: the lower tail, small where the scatter is far below sigma."""
    return float(chdtr(dof, chi2))


def goodness_of_fit(chi2: float, dof: int, absolute_sigma: bool) -> tuple[float | None, str]:
    """(P(chi^2_dof >= chi2), "") with absolute sigma and dof > 0; otherwise (None, why there is none)."""
    if not absolute_sigma:
        return None, ("unit weights: without mu_err sigma is estimated from the residuals, so chi2 cannot test "
                      "the model; give mu_err for a p-value")
    if dof <= 0:
        return None, f"{dof} degrees of freedom: chi2 cannot test the model"
    return chi2_survival(chi2, dof), ""


class Criteria(NamedTuple):
    """AIC, AICc and BIC of one fit (module docstring); each None where it is undefined."""

    aic: float | None
    aicc: float | None
    bic: float | None


def counted_parameters(n_parameters: int, absolute_sigma: bool) -> int:
    """K of the information criteria: the k parameters fitted, and sigma where the fit estimates it (unit
    weights)."""
    return n_parameters + (0 if absolute_sigma else 1)


def information_criteria(chi2: float, n_points: int, n_parameters: int, absolute_sigma: bool) -> Criteria:
    """AIC, AICc and BIC by the weights (module docstring).

    **Arguments:** chi^2 at the optimum; the number of points n; the number of free parameters
    k; whether sigma is absolute (``mu_err``).

    **Returns:** a `Criteria`. With unit weights all three are None where chi^2 = 0 (ln 0: an
    exact fit); AICc is None where n <= K + 1 (its correction has no finite value).
    """
    n, k = n_points, counted_parameters(n_parameters, absolute_sigma)
    if absolute_sigma:
        deviance = chi2
    elif chi2 > 0:
        deviance = n * math.log(chi2 / n)
    else:
        return Criteria(None, None, None)
    aic = deviance + 2 * k
    aicc = aic + 2 * k * (k + 1) / (n - k - 1) if n - k - 1 > 0 else None
    return Criteria(aic, aicc, deviance + k * math.log(n))


def statistics(chi2: float, n_points: int, n_parameters: int, absolute_sigma: bool, floor: float) -> dict:
    """What a fit's chi^2 says, given its n points and k parameters, as the `FitResult` fields of the same names:
    dof = n - k, the reduced chi^2 (None without dof), the information criteria and the goodness of fit.

    With unit weights a chi^2 at or below ``floor`` (its rounding, `Problem.chi2_floor`) is an exact fit, and
    ln(chi^2/n) of its rounding would mean nothing: the criteria take chi^2 = 0 (undefined). With mu_err chi^2 is
    the deviance itself, defined down to 0.
    """
    dof = n_points - n_parameters
    exact = chi2 <= floor and not absolute_sigma
    criteria = information_criteria(0.0 if exact else chi2, n_points, n_parameters, absolute_sigma)
    p_value, p_value_reason = goodness_of_fit(chi2, dof, absolute_sigma)
    return dict(dof=dof, reduced_chi2=chi2 / dof if dof > 0 else None, **criteria._asdict(), p_value=p_value,
                p_value_reason=p_value_reason)
