"""An independent high-precision reference for the closures: other restitution laws and a correlation length.

The chain, at `reference.DIGITS` digits in mpmath: N = lambda^(1/2) St h(e) (d/L)^(1/2) and
mu = mu_Eq6(e) (d/L)^(1/2), with h and mu_Eq6 from `reference` (Eqs. 3, 5, 6) and e = e(St)
from the law. The root is bracketed in ln u, u = a/St for the laws written with a (and in
ln St for a law without), and found by mpmath's Anderson-Bjorck solver: neither the
unknown nor the algorithm is granjax's (Newton in ln St from a lower bound). Every law is
written here a second time, in mpmath, from its formula, not taken from granjax.
"""

import mpmath as mp

from tests.support import reference

NU_MAX = reference.NU_MAX


def exponential(St, eps, a):
    """Legendre, Daniel and Guiraud (2005): e = eps exp(-a/St); returns (e, 1 - e)."""
    u = mp.mpf(a) / St
    return eps * mp.exp(-u), (1 - eps) - eps * mp.expm1(-u)


def barnocki_davis(St, eps, a):
    """Eq. (7): eps - e = a (1 + eps)/St; returns (e, 1 - e), e clamped to 0 by the caller."""
    gap = mp.mpf(a) * (1 + eps) / St
    return eps - gap, (1 - eps) + gap


def unit_length(e, nu):
    return mp.mpf(1)


def _state(St, eps, law, length, parameters):
    e, one_minus_e = law(St, eps, **parameters["law"])
    if e <= 0:
        e, one_minus_e = mp.mpf(0), mp.mpf(1)
    return e, one_minus_e, length(e, parameters["nu"], **parameters["length"])


def _h(e, one_minus_e):
    return mp.sqrt(15 * one_minus_e * (1 + e) / (2 * reference.J(e)))


def bagnold_number_at_stokes(St, eps, nu, law, length=unit_length, law_parameters=None, length_parameters=None,
                             nu_max=NU_MAX):
    """N(St) of the closure, with e = e(St) clamped to 0 below the law's onset."""
    eps, St = mp.mpf(eps), mp.mpf(St)
    parameters = {"law": law_parameters or {}, "length": length_parameters or {}, "nu": mp.mpf(nu)}
    e, one_minus_e, L = _state(St, eps, law, length, parameters)
    return mp.sqrt(reference.linear_concentration(nu, nu_max)) * St * _h(e, one_minus_e) / mp.sqrt(L)


def inverse(N, eps, nu, law, length=unit_length, law_parameters=None, length_parameters=None, nu_max=NU_MAX):
    """(e, mu, St) at the root N(St) = N of the closure; N = 0 gives the limit St -> 0."""
    N, eps = mp.mpf(N), mp.mpf(eps)
    law_parameters = {k: mp.mpf(v) for k, v in (law_parameters or {}).items()}
    length_parameters = {k: mp.mpf(v) for k, v in (length_parameters or {}).items()}
    parameters = {"law": law_parameters, "length": length_parameters, "nu": mp.mpf(nu)}
    scale = law_parameters.get("a", mp.mpf(1))
    if N == 0:
        St = mp.mpf(0)
        e, one_minus_e, L = mp.mpf(0), mp.mpf(1), length(mp.mpf(0), parameters["nu"], **length_parameters)
    else:
        def residual(t):  # t = ln u = ln(a / St)
            St = scale / mp.exp(t)
            return mp.log(bagnold_number_at_stokes(St, eps, nu, law, length, law_parameters, length_parameters,
                                                   nu_max) / N)

        low, high = mp.mpf(-1), mp.mpf(1)
        while residual(low) < 0:  # N(St) grows as t falls
            low = 2 * low - 1
        while residual(high) > 0:
            high = 2 * high + 1
        t = mp.findroot(residual, (low, high), solver="anderson")  # to the working precision (`reference`)
        St = scale / mp.exp(t)
        e, one_minus_e, L = _state(St, eps, law, length, parameters)
    mu = mp.sqrt(24 * reference.J(e) * one_minus_e * (1 + e) / (5 * mp.pi * (1 + e) ** 2)) / mp.sqrt(L)
    return e, mu, St
