"""An independent fit of the same residuals with scipy: brentq for e(N), least_squares for (eps, a).

This is the tool a user would otherwise reach for. It shares no code with granjax: the
paper's formulas are typed here again in plain NumPy, e(N) is bracketed on [0, eps) and
solved by brentq point by point, and the covariance comes from least_squares' own
finite-difference Jacobian at the solution. ``law="exponential"`` puts e = eps exp(-a/St)
in place of Eq. (7): N(e) = a lambda^(1/2) h(e) / ln(eps/e), with no onset.
"""

import math

import numpy as np
from scipy.optimize import brentq, least_squares

NU_MAX = 0.74


def _J(e):
    return (1 + e) / 2 + math.pi / 4 * (1 + e) ** 2 * (3 * e - 1) / (24 - 6 * (1 - e) ** 2 - 5 * (1 - e * e))


def _bagnold_number(e, eps, a, nu, nu_max=NU_MAX):
    lam = 1 / ((nu_max / nu) ** (1 / 3) - 1)
    return a * math.sqrt(lam) * (1 + eps) / (eps - e) * math.sqrt(15 * (1 - e * e) / (2 * _J(e)))


def _exponential_bagnold_number(u, eps, a, nu, nu_max=NU_MAX):
    """N at u = ln(eps/e) = a/St: N = a lambda^(1/2) h(e) / u."""
    lam = 1 / ((nu_max / nu) ** (1 / 3) - 1)
    e = eps * math.exp(-u)
    one_minus_e = (1 - eps) - eps * math.expm1(-u)  # not 1 - e, which is 0 for eps = 1 and tiny u
    return a * math.sqrt(lam) / u * math.sqrt(15 * one_minus_e * (1 + e) / (2 * _J(e)))


def exponential_restitution(N, eps, a, nu, nu_max=NU_MAX):
    """e from brentq on ln u, u = ln(eps/e): N falls monotonically in u, from infinity to 0."""
    def residual(log_u):
        return math.log(_exponential_bagnold_number(math.exp(log_u), eps, a, nu, nu_max) / N)

    lower, upper = -30.0, 5.0
    while residual(upper) > 0:
        upper += 5.0
    while residual(lower) < 0:
        lower -= 10.0
    return eps * math.exp(-math.exp(brentq(residual, lower, upper, xtol=1e-15, rtol=8.9e-16)))


def restitution(N, eps, a, nu, nu_max=NU_MAX, law="barnocki-davis"):
    if law == "exponential":
        return exponential_restitution(N, eps, a, nu, nu_max)
    if N <= _bagnold_number(0.0, eps, a, nu, nu_max):
        return 0.0
    def residual(e):
        return math.log(_bagnold_number(e, eps, a, nu, nu_max) / N)

    # The largest float below eps: beyond it e cannot be told from eps in floating point.
    upper = float(np.nextafter(eps, 0.0))
    if residual(upper) <= 0:
        return upper
    return brentq(residual, 0.0, upper, xtol=1e-16, rtol=8.9e-16)


def stress_ratio(e):
    return math.sqrt(24 * _J(e) * (1 - e * e) / (5 * math.pi * (1 + e) ** 2))


def mu(N, eps, a, nu, nu_max=NU_MAX, law="barnocki-davis"):
    return np.array([stress_ratio(restitution(n, eps, a, x, nu_max, law)) for n, x in zip(N, nu)])


def fit(N, mu_data, nu, sigma=None, start=(0.9, 1.0), nu_max=NU_MAX, law="barnocki-davis"):
    """(params, covariance, chi2) of the weighted least-squares fit, curve_fit's conventions."""
    weights = np.ones_like(mu_data) if sigma is None else np.asarray(sigma)

    def residuals(params):
        return (mu(N, params[0], params[1], nu, nu_max, law) - mu_data) / weights

    solution = least_squares(
        residuals, start, bounds=([1e-12, 1e-12], [1.0, np.inf]), method="trf", jac="3-point",
        x_scale="jac", ftol=1e-15, xtol=1e-15, gtol=1e-15, max_nfev=2000,
    )
    J = solution.jac
    chi2 = float(solution.fun @ solution.fun)
    covariance = np.linalg.inv(J.T @ J)
    if sigma is None:
        covariance *= chi2 / (len(mu_data) - 2)
    return solution.x, covariance, chi2
