"""The fit's statistics from scipy.stats: the profile's thresholds and the goodness of fit.

- The rise of chi^2 that bounds a profile-likelihood interval, as lmfit's ``conf_interval``
  sets it: with absolute sigma the chi^2_1 quantile; with unit weights, where sigma is
  estimated from the residuals, chi2_min F_(1, n-k)(level) / (n - k) (lmfit's F-test).
- The p-value of the fit, P(chi^2_dof >= chi2): the chi^2 distribution's survival function.
  Only with absolute sigma; with unit weights chi^2 has been used to estimate sigma and
  tests nothing.

scipy is imported where these run, not by ``import granjax``.
"""

from __future__ import annotations

__all__ = ["LEVELS", "chi2_survival", "delta_chi2_threshold", "goodness_of_fit"]

LEVELS = {"68.27%": 0.6826894921370859, "95%": 0.95}
"""Confidence levels of the profile-likelihood intervals (one standard deviation, and 95 %)."""


def delta_chi2_threshold(level: float, n_points: int, chi2_min: float, absolute_sigma: bool,
                         n_parameters: int = 2) -> float:
    """The rise of chi^2 that bounds a profile-likelihood interval at ``level`` (module docstring).

    **Arguments:** the confidence level in (0, 1); the number of points; chi^2 at the optimum;
    whether sigma is absolute; the number of free parameters (for the degrees of freedom).

    **Returns:** Delta chi^2, from ``scipy.stats.chi2.ppf`` or ``scipy.stats.f.ppf``.
    """
    from scipy import stats

    if absolute_sigma:
        return float(stats.chi2.ppf(level, 1))
    dof = n_points - n_parameters
    return float(chi2_min * stats.f.ppf(level, 1, dof) / dof)


def chi2_survival(chi2: float, dof: int) -> float:
    """P(chi^2_dof >= chi2), ``scipy.special.chdtrc``: the regularised upper incomplete gamma Q(dof/2, chi2/2)."""
    from scipy.special import chdtrc

    return float(chdtrc(dof, chi2))


def goodness_of_fit(chi2: float, dof: int, absolute_sigma: bool) -> tuple[float | None, str]:
    """(P(chi^2_dof >= chi2), "") with absolute sigma and dof > 0; otherwise (None, why there is none)."""
    if not absolute_sigma:
        return None, ("unit weights: without mu_err sigma is estimated from the residuals, so chi2 cannot test "
                      "the model; give mu_err for a p-value")
    if dof <= 0:
        return None, f"{dof} degrees of freedom: chi2 cannot test the model"
    return chi2_survival(chi2, dof), ""
