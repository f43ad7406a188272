"""granjax: kinetic-theory rheology of granular-fluid mixtures in JAX.

The model chain of D. Berzi, "Simple shear flow of collisional granular-fluid mixtures":
closed forms of dense kinetic theory (Eqs. 1-6, ``_kinetic``), the Bagnold number from
flow variables and from kinetic theory (Eqs. 8-9, ``_bagnold``), and the differentiable
inverse e(N) with mu(N) (``_solver``, ``_inverse``), and the same inverse for other
closures: restitution laws and a correlation length (``_closures``). Fitting (``granjax.fit``), data
(``granjax.data``) and figures (``granjax.plot``) are separate submodules that bring their
own dependencies (optax, matplotlib); ``import granjax`` needs jax and numpy only.

granjax never enables float64 itself: call
``jax.config.update("jax_enable_x64", True)`` for double precision.
"""

from ._bagnold import bagnold_number, flow_bagnold_number, linear_concentration
from ._closures import LAWS as _LAWS
from ._closures import check_closure
from ._domain import NU_MAX, check_parameters
from ._inverse import mu, restitution
from ._kinetic import granular_temperature, pressure, shear_stress, stress_ratio

RESTITUTION_LAWS = tuple(_LAWS)
"""The names of the built-in restitution laws, for ``law=`` of `mu` and `restitution`."""

__all__ = [
    "NU_MAX",
    "RESTITUTION_LAWS",
    "bagnold_number",
    "check_closure",
    "check_parameters",
    "flow_bagnold_number",
    "granular_temperature",
    "linear_concentration",
    "mu",
    "pressure",
    "restitution",
    "shear_stress",
    "stress_ratio",
]

__version__ = "0.1.0"
