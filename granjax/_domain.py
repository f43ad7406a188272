"""Valid ranges of every physical argument, and the one wrapper that makes a formula a public function.

One table, `DOMAINS`, states the range of each argument once. `check_parameters` uses it
to raise a ValueError that names the argument, the offending value and the valid range;
`elementwise` uses it in traced code, where an error cannot be raised, to give NaN for
out-of-range input instead of a finite wrong number.

How an out-of-range element becomes NaN matters for derivatives. Multiplying the inputs
by NaN (the obvious way) poisons reverse mode across elements: a masked loss
``sum(where(valid, loss_i, 0))`` sends a zero cotangent to the bad element, and the
transpose of a multiplication by NaN turns 0 into NaN, which then flows into every shared
parameter. `elementwise` selects instead (the "double where"): an argument out of its range
is replaced by one inside it (`STAND_IN`), so that the formula only ever sees valid points
and no inf or NaN arises inside it, and the result of a bad element is replaced by NaN at
the end. That element's derivatives are NaN, never a finite wrong slope: the final
selection sends a finite non-zero tangent of the bad element's inputs to NaN, and a zero
one (or, in reverse mode, a masked NaN one) to zero (`_nan_unless_zero`, its own
transpose). So a derivative is NaN exactly when it involves a bad element, and exact
otherwise, in forward and reverse mode alike.

Arguments are replaced on their own shapes and broadcast only by the formula itself: a
scalar eps stays a scalar, and what depends on it alone is computed once, not per point.
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
import math
from collections.abc import Mapping

import jax
import jax.numpy as jnp
import numpy as np
from jax.custom_derivatives import SymbolicZero

__all__ = ["DOMAINS", "NU_MAX", "Interval", "check_parameters", "elementwise", "format_value", "guarded", "poison",
           "real_arguments", "shown"]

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
                return end if value is None else f"{end} = {format_value(value)}"
            return format_value(end)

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

STAND_IN: dict[str, float] = {
    "nu_max": 0.74, "eps": 0.5, "a": 1.0, "N": 1e3, "e": 0.25, "g0": 1.0, "T": 1.0,
    "rho_p": 1.0, "d": 1.0, "shear_rate": 1.0, "viscosity": 1.0,
}
"""What an argument out of its range is replaced by inside `elementwise` (module docstring).
nu becomes `NU_STAND_IN` times nu_max and e half of eps, so that the point is valid as a whole."""
NU_STAND_IN = 0.4


def format_value(value) -> str:
    """The shortest text that reads back as the same float, integers without '.0'."""
    value = float(value)
    if value.is_integer() and abs(value) < 1e16:
        return str(int(value))
    return repr(value)


def shown(value, scale=None, least=6) -> str:
    """A value as printed: ``least`` digits, or as many more as ``scale`` (its standard error, an interval's width)
    needs to show it apart from its neighbours (eps = 0.99999983 +/- 3e-8 would print as 1)."""
    finite = scale and value and math.isfinite(scale) and math.isfinite(value)
    digits = int(np.clip(math.ceil(math.log10(abs(value) / scale)) + 2, least, 17)) if finite else least
    return f"{value:.{digits}g}"


def in_domain(**arrays):
    """Traced: True where every named argument lies in its range (`DOMAINS`)."""
    bounds = {"nu_max": arrays.get("nu_max", NU_MAX), "eps": arrays.get("eps")}
    valid = True
    for name, x in arrays.items():
        valid = valid & DOMAINS[name].contains(x, bounds)
        if name == "e" and "eps" in arrays:
            valid = valid & (x <= arrays["eps"])
    return valid


def _nan_where_finite_and_nonzero(t):
    return jnp.where(jnp.isfinite(t) & (t != 0), jnp.full_like(t, jnp.nan), jnp.zeros_like(t))


def _nan_unless_zero(t):
    """The derivative of an out-of-range element: NaN for a finite non-zero tangent or cotangent, else 0.

    A finite non-zero (co)tangent asks for the element's derivative, which does not exist:
    NaN. A zero one comes from a mask (``where(valid, loss_i, 0)``), and so, in reverse mode,
    does a NaN one: the mask's zero times the derivative of the user's loss at the NaN value
    (2 (mu - obs) for a square). Both give 0, so that nothing leaks out of the element.
    No linear map does this (NaN * 0 is NaN), so JAX's own transpose cannot be used:
    `jax.lax.custom_linear_solve`, with the identity as its operator, is JAX's public way to
    give a map its own transpose, and this map is its own transpose.
    """
    return jax.lax.custom_linear_solve(
        lambda x: x, t, lambda _, b: _nan_where_finite_and_nonzero(b), lambda _, b: _nan_where_finite_and_nonzero(b)
    )


@jax.custom_jvp
def poison(valid, y, inputs):
    """y where valid, NaN elsewhere; there, the tangent is `_nan_unless_zero` of the inputs' tangents."""
    return jnp.where(valid, y, jnp.full_like(y, jnp.nan))


def _poison_jvp(primals, tangents):
    valid, y, _ = primals
    _, dy, dinputs = tangents
    dy = jnp.zeros_like(y) if isinstance(dy, SymbolicZero) else dy
    perturbed = [dx for dx in dinputs if not isinstance(dx, SymbolicZero)]
    if not perturbed:
        return poison(*primals), jnp.where(valid, dy, jnp.zeros_like(dy))
    # One sum over the inputs: a bad element's derivative in any of them is NaN. (A direction
    # whose components cancel exactly in the sum is the one blind spot: it gives 0 there.)
    total = functools.reduce(jnp.add, (jnp.broadcast_to(dx, y.shape) for dx in perturbed))
    return poison(*primals), jnp.where(valid, dy, _nan_unless_zero(total))


poison.defjvp(_poison_jvp, symbolic_zeros=True)


def _inside(named):
    """Every argument replaced, where it is out of its range, by a value inside it (`STAND_IN`).

    The bounds come first (nu_max, eps), then what they bound (nu, e), so that the point is
    valid as a whole. Each argument keeps its own shape unless its bound broadcasts it.
    """
    inside = {}
    for name in sorted(named, key=lambda name: name in ("nu", "e")):
        x = named[name]
        if name == "nu":
            bound = inside.get("nu_max", NU_MAX)
            inside[name] = jnp.where(DOMAINS[name].contains(x, {"nu_max": bound}), x, NU_STAND_IN * bound)
        elif name == "e" and "eps" in inside:
            inside[name] = jnp.where(DOMAINS[name].contains(x) & (x <= inside["eps"]), x, inside["eps"] / 2)
        else:
            inside[name] = jnp.where(DOMAINS[name].contains(x), x, jnp.asarray(STAND_IN[name], x.dtype))
    return inside


_HALF_PRECISION = (jnp.dtype(jnp.float16), jnp.dtype(jnp.bfloat16))


def as_float_arrays(arguments: Mapping[str, object]):
    """Cast the named arguments to one floating dtype and one rank, ready to broadcast together.

    The dtype follows JAX's standard promotion of the inputs (Python scalars are weak and
    adopt the arrays' dtype; float32 with float64 gives float64), with integers taken to
    the default float. The promotion is done explicitly, so the functions also run when a
    caller (or the test suite) has set ``jax_numpy_dtype_promotion`` to ``"strict"``.
    float16 and bfloat16 are computed in float32 (their 3 and 2 significant digits cannot
    carry Eq. 9 or its inverse) and returned in their own dtype. Arrays are brought to one
    rank (so strict rank promotion holds) but not broadcast (module docstring).

    **Returns:** (the arrays, in the order given; the dtype of the results).

    **Raises:** TypeError for complex or non-numeric input, naming the argument.
    """
    arrays = {}
    for name, value in arguments.items():
        if isinstance(value, (list, tuple)):
            with jax.numpy_dtype_promotion("standard"):
                value = jnp.asarray(value)
        dtype = jnp.result_type(value) if hasattr(value, "dtype") else np.result_type(type(value))
        if jnp.issubdtype(dtype, jnp.complexfloating):
            raise TypeError(f"{name} is complex ({dtype}): granjax computes with real numbers; "
                            "complex numbers are not supported")
        if not (jnp.issubdtype(dtype, jnp.number) or jnp.issubdtype(dtype, jnp.bool_)):
            raise TypeError(f"{name} must be a real number or an array of them, not {dtype}")
        arrays[name] = value
    with jax.numpy_dtype_promotion("standard"):
        result = jnp.result_type(*arrays.values())
        if not jnp.issubdtype(result, jnp.floating):
            result = jnp.result_type(float)
    compute = jnp.dtype(jnp.float32) if jnp.dtype(result) in _HALF_PRECISION else result
    arrays = [jnp.asarray(x, compute) for x in arrays.values()]
    rank = max(x.ndim for x in arrays)
    return [x.reshape((1,) * (rank - x.ndim) + x.shape) if x.ndim else x for x in arrays], result


def elementwise(formula):
    """Make ``formula`` (the mathematics, written for valid arrays) a public, jitted granjax function.

    The result takes lists, tuples, scalars and arrays; promotes them (`as_float_arrays`);
    replaces every argument outside `DOMAINS` by one inside (`_inside`), evaluates the formula,
    and returns NaN for every element with an argument out of range, with a NaN derivative in
    its own inputs and no effect on any other element (module docstring); the results
    broadcast over all the arguments, in their common dtype. The argument names of
    ``formula`` are names of `DOMAINS`; its defaults are kept.
    """
    signature = inspect.signature(formula)

    @functools.wraps(formula)
    def public(*args, **kwargs):
        bound = signature.bind(*args, **kwargs)
        bound.apply_defaults()
        return guarded(formula, bound.arguments)

    traced = jax.jit(public)

    @functools.wraps(formula)
    def checked(*args, **kwargs):
        real_arguments(signature.bind(*args, **kwargs).arguments)
        return traced(*args, **kwargs)

    return checked


def real_arguments(arguments: Mapping[str, object]) -> None:
    """A TypeError that names the argument, for one that holds no number (a string, an object), before jit: jit's
    own error names a private function and speaks of abstract arrays. Complex numbers go on to `as_float_arrays`."""
    for name, value in arguments.items():
        for leaf in jax.tree_util.tree_leaves(value):
            if not hasattr(leaf, "dtype") and np.result_type(type(leaf)).kind not in "biufc":
                raise TypeError(f"{name} must be a real number or an array of them, not {type(leaf).__name__} "
                                f"{leaf!r:.40}")


def guarded(formula, arguments: Mapping[str, object]):
    """``formula(**arguments)`` with `elementwise`'s promotion, stand-ins and NaN for out-of-range elements.

    Arguments whose names are in `DOMAINS` are checked; any other (a parameter of a user's
    closure, whose range granjax cannot know) is promoted and passed through unchecked.
    """
    arrays, dtype = as_float_arrays(arguments)
    named = dict(zip(arguments, arrays))
    checked = {name: x for name, x in named.items() if name in DOMAINS}
    shape = jnp.broadcast_shapes(*(x.shape for x in arrays))
    valid = jnp.broadcast_to(in_domain(**checked), shape)
    results = formula(**(named | _inside(checked)))
    return jax.tree_util.tree_map(
        lambda y: poison(valid, jnp.broadcast_to(y, shape), tuple(arrays)).astype(dtype), results
    )


def check_parameters(**arguments) -> None:
    """Eagerly check concrete arguments against their valid ranges.

    Call it on concrete values (not inside `jax.jit`) before a computation whose inputs
    come from a user: the traced functions return NaN for out-of-range input, this gives
    the reason.

    **Arguments:** any of ``N, e, eps, a, nu, nu_max, g0, T, rho_p, d, shear_rate,
    viscosity`` as keywords, each a scalar, a list or an array. ``nu`` is checked against
    the given ``nu_max`` (default 0.74) and ``e`` against ``eps`` where both are given.

    **Returns:** None.

    **Raises:** ValueError naming the first argument out of range, the offending value
    (with its index in an array) and the valid range; TypeError for an unknown name, or
    for a complex or non-numeric value.
    """
    unknown = sorted(set(arguments) - set(DOMAINS))
    if unknown:
        raise TypeError(
            f"check_parameters() got unknown argument(s) {', '.join(unknown)}; "
            f"known: {', '.join(DOMAINS)}"
        )
    concrete = {name: _real_array(name, value) for name, value in arguments.items()}
    bounds = {"nu_max": concrete.get("nu_max", NU_MAX), "eps": concrete.get("eps", 1.0)}
    for name in DOMAINS:
        if name not in concrete:
            continue
        interval = DOMAINS[name]
        if name == "e" and "eps" in concrete:
            interval = Interval(0.0, "eps", True, True)
        _raise_if_outside(name, concrete[name], interval, bounds)


def _real_array(name, value):
    array = np.asarray(value)
    if np.iscomplexobj(array):
        raise TypeError(f"{name} = {value!r} is complex: granjax computes with real numbers; "
                        "complex numbers are not supported")
    try:
        return array.astype(np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a real number or an array of them, not {value!r}") from None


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
        f"{name} = {format_value(values[index])}{location} is outside its valid range "
        f"{interval.describe(shown)}{count}"
    )
