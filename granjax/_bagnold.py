"""The Bagnold number: Eq. (8) from flow variables and Eq. (9) from kinetic theory.

The fluid enters only through the restitution coefficient, which falls with the Stokes
number as eps - e ~ (1 + eps)/St, Eq. (7) (Barnocki and Davis 1988), with
St ~ rho_p d T^(1/2) / eta. Substituting Eq. (5) for T turns Bagnold's number, Eq. (8),
into Eq. (9), a closed form in e whose only free constants are eps and a.
"""

import jax
import jax.numpy as jnp
import numpy as np

from ._domain import NU_MAX, elementwise
from ._kinetic import fluctuation_factor

__all__ = [
    "amplitude",
    "bagnold_number",
    "flow_bagnold_number",
    "flow_bagnold_number_on_host",
    "linear_concentration",
    "linear_concentration_from",
    "linear_concentration_on_host",
]


@jax.custom_jvp
def _cube_root(x):
    """x^(1/3) for normal x > 0, to about an ulp, by Halley's iteration on the mantissa.

    XLA on CPU evaluates cbrt as a scalar library call that costs as much as all the rest of
    Eq. (9) together (benchmarks/work_precision.py); this form vectorises. x = m 2^(3k) with
    m in [1/2, 4) gives x^(1/3) = m^(1/3) 2^k, so the iteration only ever sees numbers of
    order one: nothing in it can underflow, whatever XLA does to the order of its products
    (iterating on x itself loses everything below nu ~ 1e-200). From the line 0.7 + m/4,
    within 7 % of m^(1/3) on [1/2, 4), each Halley step r <- r (r^3 + 2m)/(2r^3 + m) cubes
    the error: 7 % -> 4e-4 -> 1e-11 -> below an ulp.
    """
    mantissa, exponent = jnp.frexp(x)
    third = jnp.floor_divide(exponent, 3)
    scaled = jnp.ldexp(mantissa, exponent - 3 * third)
    root = 0.7 + 0.25 * scaled
    for _ in range(3):
        cube = root * root * root
        root = root * (cube + 2 * scaled) / (2 * cube + scaled)
    return jnp.ldexp(root, third)


@_cube_root.defjvp
def _cube_root_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    root = _cube_root(x)
    # dx / (3 root^2) rather than root / (3x) dx: no quotient of two tiny numbers.
    return root, dx / (3 * root * root)


def linear_concentration_from(nu, nu_max):
    """lambda = 1 / ((nu_max/nu)^(1/3) - 1), free of cancellation as nu -> nu_max.

    With r = (nu/nu_max)^(1/3): (nu_max/nu)^(1/3) - 1 = (1 - r)/r and
    1 - r = (1 - r^3)/(1 + r + r^2) = (nu_max - nu)/(nu_max (1 + r + r^2)),
    so lambda = r (1 + r + r^2) nu_max / (nu_max - nu). The difference nu_max - nu is
    exact in floating point near nu_max (Sterbenz), where the textbook form loses
    all its digits.
    """
    r = _cube_root(nu / nu_max)
    return r * (1 + r + r * r) * nu_max / (nu_max - nu)


@elementwise
def linear_concentration(nu, nu_max=NU_MAX):
    """Bagnold's linear concentration lambda(nu), the bracket of Eqs. (8) and (9).

    lambda = 1 / ((nu_max/nu)^(1/3) - 1): the ratio of particle diameter to the mean gap
    between neighbours. It rises from 0 at nu -> 0 to infinity at nu -> nu_max.

    **Arguments:**
    - ``nu``: solid volume concentration, in (0, nu_max).
    - ``nu_max``: maximum packing concentration, in (0, 1]; 0.74 for rigid spheres.

    **Returns:** lambda, dimensionless; NaN where an argument is out of range.
    """
    return linear_concentration_from(nu, nu_max)


@elementwise
def flow_bagnold_number(nu, rho_p, d, shear_rate, viscosity, nu_max=NU_MAX):
    """Bagnold number of a sheared suspension from its flow variables, Eq. (8).

    N = lambda^(1/2) rho_p d^2 shear_rate / eta: the ratio of particle inertia to viscous
    forces that Bagnold (1954) used in place of the Stokes number.

    **Arguments:**
    - ``nu``: solid volume concentration, in (0, nu_max).
    - ``rho_p``: particle density, kg/m^3, > 0.
    - ``d``: particle diameter, m, > 0.
    - ``shear_rate``: shear rate, 1/s, >= 0.
    - ``viscosity``: dynamic viscosity eta of the fluid, Pa s, > 0.
    - ``nu_max``: maximum packing concentration, in (0, 1].

    **Returns:** N, dimensionless; NaN where an argument is out of range.
    """
    return jnp.sqrt(linear_concentration_from(nu, nu_max)) * rho_p * d**2 * shear_rate / viscosity


def linear_concentration_on_host(nu, nu_max):
    """lambda(nu) of `linear_concentration_from` in NumPy, for validated values on the host (nothing to compile)."""
    r = np.cbrt(nu / nu_max)
    return r * (1 + r + r * r) * nu_max / (nu_max - nu)


def flow_bagnold_number_on_host(nu, rho_p, d, shear_rate, viscosity, nu_max):
    """Eq. (8) of `flow_bagnold_number` in NumPy and float64, for the data loader's validated columns.

    A file's N is then float64 whether or not JAX's float64 is on, and reading it compiles nothing.
    """
    nu, rho_p, d, shear_rate, viscosity = (np.asarray(x, np.float64) for x in (nu, rho_p, d, shear_rate, viscosity))
    return np.sqrt(linear_concentration_on_host(nu, np.float64(nu_max))) * rho_p * d**2 * shear_rate / viscosity


def amplitude(a, nu, nu_max):
    """A = a lambda^(1/2), the e-independent prefactor of Eq. (9)."""
    return a * jnp.sqrt(linear_concentration_from(nu, nu_max))


def _bagnold_number_off_the_dry_limit(e, eps, a, nu, nu_max):
    return amplitude(a, nu, nu_max) * (1 + eps) * fluctuation_factor(e, 1 - e) / (eps - e)


@jax.custom_jvp
def _bagnold_number(e, eps, a, nu, nu_max):
    dry = e == eps
    # The closed form is 0/0 at e = eps = 1: evaluate it elsewhere there (double where).
    e_off = jnp.where(dry, eps / 2, e)
    return jnp.where(dry, jnp.inf, _bagnold_number_off_the_dry_limit(e_off, eps, a, nu, nu_max))


@_bagnold_number.defjvp
def _bagnold_number_jvp(primals, tangents):
    e, eps, a, nu, nu_max = primals
    de, deps, da, dnu, dnu_max = tangents
    dry = e == eps
    off = (jnp.where(dry, eps / 2, e), eps, a, nu, nu_max)
    N, dN = jax.jvp(_bagnold_number_off_the_dry_limit, off, tangents)
    # At e = eps every partial derivative is infinite, with the sign of N's growth: +inf in
    # e, a and nu, -inf in eps and nu_max. One infinite factor times one signed sum keeps
    # each partial right in forward and in reverse mode, where the quotient rule's own
    # derivative would meet inf - inf, and the where keeps the factor off all other points.
    infinite = jnp.where(dry, jnp.inf, 0.0)
    growth = de - deps + da + dnu - dnu_max
    return jnp.where(dry, jnp.inf, N), infinite * growth + jnp.where(dry, 0.0, dN)


@elementwise
def bagnold_number(e, eps, a, nu, nu_max=NU_MAX):
    """Bagnold number predicted by kinetic theory at restitution e, Eq. (9).

    N = a lambda^(1/2) (1 + eps)/(eps - e) [15 (1 - e^2) / (2 J(e))]^(1/2), with lambda
    the linear concentration and J of Eq. (3). N rises monotonically from
    N0 = N(e = 0) to infinity as e -> eps. At e = eps, N = inf, and so are its partial
    derivatives: +inf in e, a and nu, -inf in eps and nu_max (never a finite slope).

    **Arguments:**
    - ``e``: coefficient of restitution, in [0, eps].
    - ``eps``: dry coefficient of restitution (e at St -> infinity), in (0, 1].
    - ``a``: proportionality constant of Eq. (7), > 0 (the paper uses 5).
    - ``nu``: solid volume concentration, in (0, nu_max).
    - ``nu_max``: maximum packing concentration, in (0, 1].

    **Returns:** N, dimensionless; NaN where an argument is out of range.
    """
    return _bagnold_number(e, eps, a, nu, nu_max)
