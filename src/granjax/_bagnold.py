"""The Bagnold number: Eq. (8) from flow variables and Eq. (9) from kinetic theory.

The fluid enters only through the restitution coefficient, which falls with the Stokes
number as eps - e ~ (1 + eps)/St, Eq. (7) (Barnocki and Davis 1988), with
St ~ rho_p d T^(1/2) / eta. Substituting Eq. (5) for T turns Bagnold's number, Eq. (8),
into Eq. (9), a closed form in e whose only free constants are eps and a.
"""

import jax
import jax.numpy as jnp

from ._domain import NU_MAX, domain_arrays
from ._kinetic import fluctuation_factor


@jax.custom_jvp
def _cube_root(x):
    """x^(1/3) for x in (0, 1], to about an ulp: Halley's iteration from a bit-level guess.

    XLA on CPU evaluates cbrt as a scalar library call that costs as much as all the rest of
    Eq. (9) together (benchmarks/work_precision.py); this form vectorises. Dividing the
    bit pattern by 3 (which divides the exponent by 3) gives a first guess within 6 %, and
    Halley's steps r <- r (r^3 + 2x)/(2 r^3 + x) cube the error: 6 % -> 2e-4 -> 1e-11 ->
    below an ulp.
    """
    dtype = jnp.dtype(x.dtype)
    integer = {jnp.dtype("float64"): jnp.int64, jnp.dtype("float32"): jnp.int32}[dtype]
    info = jnp.finfo(dtype)
    bias = 2 ** (info.nexp - 1) - 1
    magic = int((bias - bias / 3) * 2**info.nmant)
    bits = jax.lax.bitcast_convert_type(x, integer)
    root = jax.lax.bitcast_convert_type(bits // 3 + magic, dtype)
    for _ in range(3):
        cube = root * root * root
        root = root * (cube + 2 * x) / (2 * cube + x)
    return root


@_cube_root.defjvp
def _cube_root_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    root = _cube_root(x)
    return root, root / (3 * x) * dx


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


@jax.jit
def linear_concentration(nu, nu_max=NU_MAX):
    """Bagnold's linear concentration lambda(nu), the bracket of Eqs. (8) and (9).

    lambda = 1 / ((nu_max/nu)^(1/3) - 1): the ratio of particle diameter to the mean gap
    between neighbours. It rises from 0 at nu -> 0 to infinity at nu -> nu_max.

    **Arguments:**
    - ``nu``: solid volume concentration, in (0, nu_max).
    - ``nu_max``: maximum packing concentration, in (0, 1]; 0.74 for rigid spheres.

    **Returns:** lambda, dimensionless; NaN where an argument is out of range.
    """
    nu, nu_max = domain_arrays(nu=nu, nu_max=nu_max)
    return linear_concentration_from(nu, nu_max)


@jax.jit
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
    nu, rho_p, d, shear_rate, viscosity, nu_max = domain_arrays(
        nu=nu, rho_p=rho_p, d=d, shear_rate=shear_rate, viscosity=viscosity, nu_max=nu_max
    )
    return jnp.sqrt(linear_concentration_from(nu, nu_max)) * rho_p * d**2 * shear_rate / viscosity


def amplitude(a, nu, nu_max):
    """A = a lambda^(1/2), the e-independent prefactor of Eq. (9)."""
    return a * jnp.sqrt(linear_concentration_from(nu, nu_max))


@jax.jit
def bagnold_number(e, eps, a, nu, nu_max=NU_MAX):
    """Bagnold number predicted by kinetic theory at restitution e, Eq. (9).

    N = a lambda^(1/2) (1 + eps)/(eps - e) [15 (1 - e^2) / (2 J(e))]^(1/2), with lambda
    the linear concentration and J of Eq. (3). N rises monotonically from
    N0 = N(e = 0) to infinity as e -> eps.

    **Arguments:**
    - ``e``: coefficient of restitution, in [0, eps]; N(eps) = inf.
    - ``eps``: dry coefficient of restitution (e at St -> infinity), in (0, 1].
    - ``a``: proportionality constant of Eq. (7), > 0 (the paper uses 5).
    - ``nu``: solid volume concentration, in (0, nu_max).
    - ``nu_max``: maximum packing concentration, in (0, 1].

    **Returns:** N, dimensionless; NaN where an argument is out of range.
    """
    e, eps, a, nu, nu_max = domain_arrays(e=e, eps=eps, a=a, nu=nu, nu_max=nu_max)
    at_dry_limit = e == eps
    # Evaluate the closed form away from e = eps (where it is 0/0 for eps = 1) so that no
    # NaN reaches the derivative through the unselected branch.
    e_finite = jnp.where(at_dry_limit, eps / 2, e)
    N = amplitude(a, nu, nu_max) * (1 + eps) * fluctuation_factor(e_finite, 1 - e_finite) / (eps - e_finite)
    return jnp.where(at_dry_limit, jnp.inf, N)
