"""Dense kinetic theory of simple shear flow: Eqs. (1)-(6) of the seed paper.

D. Berzi, "Simple shear flow of collisional granular-fluid mixtures"
(``shared/seed/000_61cc475eb95cc635.txt``). Frictionless rigid spheres of diameter d and
density rho_p at volume concentration nu, sheared at rate shear_rate, colliding with
coefficient of restitution e. The radial distribution function at contact, g0, is
supplied by the caller: it cancels in the stress ratio and in the Bagnold number.

Near the elastic limit e -> 1 the factor 1 - e^2 cancels catastrophically if formed
from e. The private helpers therefore take ``e`` together with ``one_minus_e`` computed
by the caller in the most accurate way available (from eps - e and 1 - eps in the
inverse of Eq. 9).
"""

import math

import jax.numpy as jnp

from ._domain import NU_MAX, elementwise

__all__ = [
    "fluctuation_factor",
    "fluctuation_factor_squared_per_gap",
    "granular_temperature",
    "pressure",
    "shear_stress",
    "shear_stress_factor",
    "stress_ratio",
    "stress_ratio_from",
    "stress_ratio_per_root_gap",
]


def _denominator_of_eq3(e, one_minus_e):
    """D = 24 - 6 (1-e)^2 - 5 (1-e^2), the denominator in Eq. (3); 13 <= D <= 24 on [0, 1]."""
    return 24 - 6 * one_minus_e**2 - 5 * one_minus_e * (1 + e)


def shear_stress_factor(e, one_minus_e):
    """The collisional factor J(e) of the shear stress, Eq. (3).

    J = (1+e)/2 + (pi/4) (1+e)^2 (3e-1) / (24 - 6(1-e)^2 - 5(1-e^2)).
    J increases monotonically from 1/2 - pi/52 at e = 0 to 1 + pi/12 at e = 1.
    """
    one_plus_e = 1 + e
    return one_plus_e / 2 + (math.pi / 4) * one_plus_e**2 * (3 * e - 1) / _denominator_of_eq3(e, one_minus_e)


def stress_ratio_per_root_gap(e, one_minus_e):
    """M(e) = mu / (1 - e)^(1/2) = [24 J(e) / (5 pi (1 + e))]^(1/2), the smooth part of Eq. (6)."""
    return jnp.sqrt(24 * shear_stress_factor(e, one_minus_e) / (5 * math.pi * (1 + e)))


def stress_ratio_from(e, one_minus_e, root_one_minus_e):
    """mu of Eq. (6), from e and accurately computed 1 - e and (1 - e)^(1/2).

    mu = [24 J (1-e^2) / (5 pi (1+e)^2)]^(1/2) = [24 J / (5 pi (1+e))]^(1/2) (1-e)^(1/2). The
    square root of 1 - e is taken apart so that callers can form it where 1 - e itself
    underflows (e -> eps = 1 at astronomically large N; see `granjax._inverse`).
    """
    return stress_ratio_per_root_gap(e, one_minus_e) * root_one_minus_e


def fluctuation_factor_squared_per_gap(e, one_minus_e):
    """g(e) = h^2 / (1 - e) = 15 (1 + e) / (2 J(e)), the smooth part of h^2 (Eqs. 3, 5 and 9).

    h(e) = [15 (1 - e^2) / (2 J)]^(1/2) = d shear_rate / T^(1/2) by Eq. (5). Splitting off
    the vanishing factor 1 - e lets callers form h and T without cancellation. With J of
    Eq. (3) and its denominator D = 24 - 6(1-e)^2 - 5(1-e^2), the factor 1 + e cancels:
    g = 15 D / (D + (pi/2)(1 + e)(3e - 1)), one division where J/g would take two (this is
    the inner loop of the inverse of Eq. 9).
    """
    denominator = _denominator_of_eq3(e, one_minus_e)
    return 15 * denominator / (denominator + (math.pi / 2) * (1 + e) * (3 * e - 1))


def fluctuation_factor(e, one_minus_e):
    """h(e) = [15 (1 - e^2) / (2 J(e))]^(1/2), the e-dependent factor of Eq. (9)."""
    return jnp.sqrt(one_minus_e * fluctuation_factor_squared_per_gap(e, one_minus_e))


@elementwise
def stress_ratio(e):
    """Particle stress ratio mu = s/p of dense simple shear flow, Eq. (6).

    mu(e) = [24 J(e) (1 - e^2) / (5 pi (1 + e)^2)]^(1/2), with J(e) of Eq. (3). It is
    independent of the concentration and of g0, and falls from mu(0) = 0.81953... (the
    macro-viscous limit) to mu(1) = 0.

    **Arguments:**
    - ``e``: coefficient of restitution, dimensionless, in [0, 1].

    **Returns:** mu, dimensionless, the dtype and shape of ``e``; NaN outside [0, 1].
    """
    return stress_ratio_from(e, 1 - e, jnp.sqrt(1 - e))


@elementwise
def granular_temperature(e, d, shear_rate):
    """Granular temperature of dense simple shear flow, Eq. (5).

    T = 2 J(e) / (15 (1 - e^2)) d^2 shear_rate^2, from the balance of collisional
    production and dissipation, Eq. (4), with correlation length L = d and no viscous
    dissipation (the fluid acts only through e). T grows without bound as e -> 1 and is
    +inf at e = 1.

    **Arguments:**
    - ``e``: coefficient of restitution, in [0, 1].
    - ``d``: particle diameter, m, > 0.
    - ``shear_rate``: shear rate, 1/s, >= 0.

    **Returns:** T, m^2/s^2; NaN where an argument is out of range.
    """
    return (d * shear_rate) ** 2 / ((1 - e) * fluctuation_factor_squared_per_gap(e, 1 - e))


@elementwise
def pressure(e, nu, g0, T, rho_p, nu_max=NU_MAX):
    """Collisional particle pressure in the dense limit, Eq. (1).

    p = 2 (1 + e) rho_p nu^2 g0 T.

    **Arguments:**
    - ``e``: coefficient of restitution, in [0, 1].
    - ``nu``: solid volume concentration, in (0, nu_max).
    - ``g0``: radial distribution function at contact, > 0 (any model; it cancels in mu).
    - ``T``: granular temperature, m^2/s^2, >= 0.
    - ``rho_p``: particle density, kg/m^3, > 0.
    - ``nu_max``: maximum packing concentration, in (0, 1]; it only bounds nu here.

    **Returns:** p, Pa; NaN where an argument is out of range.
    """
    return 2 * (1 + e) * rho_p * nu**2 * g0 * T


@elementwise
def shear_stress(e, nu, g0, T, rho_p, d, shear_rate, nu_max=NU_MAX):
    """Collisional particle shear stress in the dense limit, Eq. (2).

    s = 8 J(e) / (5 pi^(1/2)) rho_p nu^2 g0 T^(1/2) d shear_rate, with J of Eq. (3).

    **Arguments:**
    - ``e``: coefficient of restitution, in [0, 1].
    - ``nu``: solid volume concentration, in (0, nu_max).
    - ``g0``: radial distribution function at contact, > 0.
    - ``T``: granular temperature, m^2/s^2, >= 0.
    - ``rho_p``: particle density, kg/m^3, > 0.
    - ``d``: particle diameter, m, > 0.
    - ``shear_rate``: shear rate, 1/s, >= 0.
    - ``nu_max``: maximum packing concentration, in (0, 1]; it only bounds nu here.

    **Returns:** s, Pa; NaN where an argument is out of range.
    """
    J = shear_stress_factor(e, 1 - e)
    return 8 * J / (5 * math.sqrt(math.pi)) * rho_p * nu**2 * g0 * jnp.sqrt(T) * d * shear_rate
