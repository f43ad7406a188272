"""An independent high-precision reference for the paper's chain, in mpmath.

Every function takes the same floats as granjax (converted exactly with mpf) and
evaluates the paper's formulas as written, at `DIGITS` significant digits: the working
precision absorbs the cancellations that granjax has to avoid. One exception: on the
inverse branch 1 - e is formed as (1 - eps) + (eps - e), because the gap eps - e can be
far smaller than 10^-DIGITS (down to 1e-600 at N = 1e300), where no fixed precision
would resolve e itself. Both terms are exact at any precision, so this loses nothing.
The root of Eq. (9) is bracketed in ln(eps - e) and solved by mpmath's own bracketing
solver, so nothing here shares code or algorithm with granjax. It is solved to mpmath's
default tolerance, which follows the working precision: 60 digits for a value, and the
higher precision mp.diff works at for a derivative. (A fixed 1e-110 cost twice the
evaluations, to the same digits: the solver ran to its step limit wherever that was below
the working precision.)
"""

import mpmath as mp

DIGITS = 60
mp.mp.dps = DIGITS
NU_MAX = 0.74


def J(e):
    """Eq. (3)."""
    e = mp.mpf(e)
    return (1 + e) / 2 + mp.pi / 4 * (1 + e) ** 2 * (3 * e - 1) / (24 - 6 * (1 - e) ** 2 - 5 * (1 - e**2))


def stress_ratio(e):
    """Eq. (6)."""
    e = mp.mpf(e)
    return mp.sqrt(24 * J(e) * (1 - e**2) / (5 * mp.pi * (1 + e) ** 2))


def granular_temperature(e, d, shear_rate):
    """Eq. (5)."""
    e = mp.mpf(e)
    return 2 * J(e) / (15 * (1 - e**2)) * mp.mpf(d) ** 2 * mp.mpf(shear_rate) ** 2


def pressure(e, nu, g0, T, rho_p):
    """Eq. (1)."""
    e, nu, g0, T, rho_p = map(mp.mpf, (e, nu, g0, T, rho_p))
    return 2 * (1 + e) * rho_p * nu**2 * g0 * T


def shear_stress(e, nu, g0, T, rho_p, d, shear_rate):
    """Eq. (2)."""
    e, nu, g0, T, rho_p, d, shear_rate = map(mp.mpf, (e, nu, g0, T, rho_p, d, shear_rate))
    return 8 * J(e) / (5 * mp.sqrt(mp.pi)) * rho_p * nu**2 * g0 * mp.sqrt(T) * d * shear_rate


def linear_concentration(nu, nu_max=NU_MAX):
    """The bracket of Eqs. (8)-(9)."""
    return 1 / ((mp.mpf(nu_max) / mp.mpf(nu)) ** (mp.mpf(1) / 3) - 1)


def flow_bagnold_number(nu, rho_p, d, shear_rate, viscosity, nu_max=NU_MAX):
    """Eq. (8)."""
    rho_p, d, shear_rate, viscosity = map(mp.mpf, (rho_p, d, shear_rate, viscosity))
    return mp.sqrt(linear_concentration(nu, nu_max)) * rho_p * d**2 * shear_rate / viscosity


def _bagnold_number_at_gap(delta, eps, a, nu, nu_max):
    """Eq. (9) with e = eps - delta, delta an mpf."""
    eps = mp.mpf(eps)
    e = eps - delta
    one_minus_e = (1 - eps) + delta
    return (
        mp.mpf(a)
        * mp.sqrt(linear_concentration(nu, nu_max))
        * (1 + eps)
        / delta
        * mp.sqrt(15 * one_minus_e * (1 + e) / (2 * J(e)))
    )


def bagnold_number(e, eps, a, nu, nu_max=NU_MAX):
    """Eq. (9)."""
    return _bagnold_number_at_gap(mp.mpf(eps) - mp.mpf(e), eps, a, nu, nu_max)


def gap(N, eps, a, nu, nu_max=NU_MAX):
    """eps - e at the root of Eq. (9); eps where N <= N(e = 0) (e clamped to 0)."""
    N, eps = mp.mpf(N), mp.mpf(eps)
    if N <= _bagnold_number_at_gap(eps, eps, a, nu, nu_max):
        return eps

    def residual(t):
        return mp.log(_bagnold_number_at_gap(mp.exp(t), eps, a, nu, nu_max)) - mp.log(N)

    high = mp.log(eps)
    low = high - 1
    while residual(low) < 0:
        low = high - 2 * (high - low)
    return mp.exp(mp.findroot(residual, (low, high), solver="anderson"))


def inverse(N, eps, a, nu, nu_max=NU_MAX):
    """(e, mu, eps - e) at the root of Eq. (9): e clamped to 0 below N0, mu by Eq. (6) with 1 - e from the gap."""
    eps = mp.mpf(eps)
    delta = gap(N, eps, a, nu, nu_max)
    e = eps - delta
    one_minus_e = (1 - eps) + delta
    return e, mp.sqrt(24 * J(e) * one_minus_e * (1 + e) / (5 * mp.pi * (1 + e) ** 2)), delta


def restitution(N, eps, a, nu, nu_max=NU_MAX):
    """The root e of Eq. (9) on [0, eps), clamped to 0 below N0."""
    return inverse(N, eps, a, nu, nu_max)[0]


def mu(N, eps, a, nu, nu_max=NU_MAX):
    """Eq. (6) at the root of Eq. (9)."""
    return inverse(N, eps, a, nu, nu_max)[1]
