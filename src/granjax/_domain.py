"""Valid ranges of every physical argument, shared by traced code and eager checks.

One table, `DOMAINS`, states the range of each argument once. Traced code uses it to
turn out-of-range input into NaN (never a finite wrong number); `check_parameters` uses
the same table to raise a ValueError that names the argument, the offending value and
the valid range.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping

import jax
import jax.numpy as jnp
import numpy as np

NU_MAX = 0.74
"""Maximum packing concentration of rigid spheres, the default `nu_max` (paper, after Eq. 8)."""


@dataclasses.dataclass(frozen=True)
class Interval:
    """A real interval whose ends may name another argument (e.g. ``nu < nu_max``)."""

    low: float | str
    high: float | str
    low_closed: bool
    high_closed: bool

    def _bound(self, end, bounds):
        return bounds[end] if isinstance(end, str) else end

    def contains(self, x, bounds: Mapping[str, object] = {}):
        """Elementwise membership; False for NaN. Works on NumPy and JAX arrays alike."""
        low, high = self._bound(self.low, bounds), self._bound(self.high, bounds)
        above = (x >= low) if self.low_closed else (x > low)
        below = (x <= high) if self.high_closed else (x < high)
        return above & below

    def describe(self, bounds: Mapping[str, object] = {}) -> str:
        def show(end):
            if isinstance(end, str):
                value = bounds.get(end)
                return end if value is None else f"{end} = {_format_value(value)}"
            return _format_value(end)

        left = "[" if self.low_closed else "("
        right = "]" if self.high_closed else ")"
        return f"{left}{show(self.low)}, {show(self.high)}{right}"


DOMAINS: dict[str, Interval] = {
    "nu_max": Interval(0.0, 1.0, False, True),
    "eps": Interval(0.0, 1.0, False, True),
    "a": Interval(0.0, math.inf, False, False),
    "nu": Interval(0.0, "nu_max", False, False),
    "N": Interval(0.0, math.inf, True, False),
    "e": Interval(0.0, 1.0, True, True),
    "g0": Interval(0.0, math.inf, False, False),
    "T": Interval(0.0, math.inf, True, True),
    "rho_p": Interval(0.0, math.inf, False, False),
    "d": Interval(0.0, math.inf, False, False),
    "shear_rate": Interval(0.0, math.inf, True, False),
    "viscosity": Interval(0.0, math.inf, False, False),
}
"""The valid range of each argument. ``e`` is further limited to ``[0, eps]`` where eps is given."""


def _format_value(value) -> str:
    """The shortest text that reads back as the same float, integers without '.0'."""
    value = float(value)
    if value.is_integer() and abs(value) < 1e16:
        return str(int(value))
    return repr(value)


def in_domain(**arrays):
    """Traced: True where every named argument lies in its range (`DOMAINS`)."""
    bounds = {"nu_max": arrays.get("nu_max", NU_MAX), "eps": arrays.get("eps")}
    valid = True
    for name, x in arrays.items():
        valid = valid & DOMAINS[name].contains(x, bounds)
        if name == "e" and "eps" in arrays:
            valid = valid & (x <= arrays["eps"])
    return valid


def domain_arrays(**arguments):
    """Promote and broadcast the named arguments, then poison every element out of range.

    Where any argument lies outside its range (`DOMAINS`), all arguments of that element
    are multiplied by NaN. Every result computed from them is then NaN, in value and in
    every derivative, forward or reverse: no finite wrong number or gradient escapes, and
    branch selections (``where``) cannot hide the NaN, since every input carries it.

    **Returns:** the arrays, in the order given.
    """
    arrays = as_float_arrays(*arguments.values())
    valid = in_domain(**dict(zip(arguments, arrays)))
    poison = jnp.where(valid, jnp.ones_like(arrays[0]), jnp.full_like(arrays[0], jnp.nan))
    return tuple(x * poison for x in arrays)


def as_float_arrays(*args):
    """Cast arguments to one floating dtype and broadcast them against each other.

    The dtype follows JAX's standard promotion of the inputs (Python scalars are weak and
    adopt the arrays' dtype; float32 with float64 gives float64), with integers taken to
    the default float. The promotion is done explicitly, so the functions also run when a
    caller (or the test suite) has set ``jax_numpy_dtype_promotion`` to ``"strict"``.
    """
    with jax.numpy_dtype_promotion("standard"):
        dtype = jnp.result_type(*args)
        if not jnp.issubdtype(dtype, jnp.floating):
            dtype = jnp.result_type(float)
    return jnp.broadcast_arrays(*(jnp.asarray(x, dtype) for x in args))


def check_parameters(**arguments) -> None:
    """Eagerly check concrete arguments against their valid ranges.

    Call it on concrete values (not inside `jax.jit`) before a computation whose inputs
    come from a user: the traced functions return NaN for out-of-range input, this gives
    the reason.

    **Arguments:** any of ``N, e, eps, a, nu, nu_max, g0, T, rho_p, d, shear_rate,
    viscosity`` as keywords, each a scalar or an array. ``nu`` is checked against the
    given ``nu_max`` (default 0.74) and ``e`` against ``eps`` where both are given.

    **Returns:** None.

    **Raises:** ValueError naming the first argument out of range, the offending value
    (with its index in an array) and the valid range; TypeError for an unknown name.
    """
    unknown = sorted(set(arguments) - set(DOMAINS))
    if unknown:
        raise TypeError(
            f"check_parameters() got unknown argument(s) {', '.join(unknown)}; "
            f"known: {', '.join(DOMAINS)}"
        )
    concrete = {name: np.asarray(value, dtype=np.float64) for name, value in arguments.items()}
    bounds = {"nu_max": concrete.get("nu_max", NU_MAX), "eps": concrete.get("eps", 1.0)}
    for name in DOMAINS:
        if name not in concrete:
            continue
        interval = DOMAINS[name]
        if name == "e" and "eps" in concrete:
            interval = Interval(0.0, "eps", True, True)
        _raise_if_outside(name, concrete[name], interval, bounds)


def _raise_if_outside(name, values, interval, bounds):
    try:
        shape = np.broadcast_shapes(np.shape(values), *(np.shape(v) for v in bounds.values()))
    except ValueError:
        shapes = ", ".join(f"{k} {np.shape(v)}" for k, v in bounds.items())
        raise ValueError(f"{name} has shape {np.shape(values)}, which does not broadcast with {shapes}") from None
    values = np.broadcast_to(values, shape)
    bounds = {k: np.broadcast_to(v, shape) for k, v in bounds.items()}
    inside = interval.contains(values, bounds)
    if np.all(inside):
        return
    outside = np.argwhere(~inside)
    index = tuple(int(i) for i in outside[0])
    shown = {k: v[index] for k, v in bounds.items()}
    location = ""
    if index:
        location = f" at index {index[0] if len(index) == 1 else index}"
    count = f" ({len(outside)} of {values.size} values)" if values.size > 1 else ""
    raise ValueError(
        f"{name} = {_format_value(values[index])}{location} is outside its valid range "
        f"{interval.describe(shown)}{count}"
    )
