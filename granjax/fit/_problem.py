"""The fitting problem: the data as arrays, the model's free and fixed parameters, one compiled kernel.

Residuals are r_i = (mu(N_i; theta) - mu_i) / sigma_i, with mu(N) the model's (for the paper's,
the inverse of Eq. (9) composed with Eq. (6)). With ``mu_err`` given, sigma = mu_err and the
covariance is absolute; without it, sigma = 1 and the covariance is scaled by the reduced chi^2
(scipy.optimize.curve_fit's ``absolute_sigma`` convention).

The optimizer sees unconstrained coordinates z, one per free parameter (`granjax.fit.Transform`).
`Problem` holds the kernel that every stage of a fit calls: residuals and their Jacobian in z for
a batch of parameter vectors. One jitted program serves the global scan, the polish, the profile
likelihood, the sensitivities and the figures' curves: the points it is evaluated at are
arguments, not constants, so the same compiled program takes any set of points up to its
compiled length.
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import math
from collections.abc import Mapping

import jax
import jax.numpy as jnp
import numpy as np

from .._bagnold import linear_concentration_on_host
from .._closures import check_closure
from .._domain import DOMAINS, Interval
from ..data import LABEL_COLUMNS, BagnoldData
from ._errors import FitError
from ._models import BARNOCKI_DAVIS, MODELS, Model

__all__ = ["MAX_LABELS", "Points", "Problem", "Structure", "by_parameter", "columns", "compiled_length", "jacobian",
           "layout", "natural", "parameter_values", "residuals"]

KERNEL_ROWS = 32768
"""Rows x points per kernel call, roughly: the batch of parameter vectors shrinks as the data grow."""
MAX_LABELS = 300
"""The most labels of one per-label parameter: the polish and its normal equations grow with the labels
(benchmarks/many_labels.py measures how)."""
BUCKET = 4096
"""The kernel's compiled length: the data's length rounded up to a power of two up to this, to a multiple of it
beyond (`compiled_length`)."""


def compiled_length(n: int) -> int:
    """The number of points the kernel is compiled for, n rounded up (at least 8).

    Data sets of nearby lengths share one compiled program, in a process and in JAX's
    persistent cache (a file of 37 points and one of 40 both run on 64), at the cost of at
    most twice the arithmetic on small sets, where a kernel call costs little beside its
    compilation, and of under 4096 points on large ones. The extra points are the data's
    own, repeated (`Points.padded`), and their residuals are dropped.
    """
    if n <= BUCKET:
        return max(8, 1 << (n - 1).bit_length())
    return -(-n // BUCKET) * BUCKET


@dataclasses.dataclass(frozen=True)
class Points:
    """Where the kernel evaluates: N, nu, the observed mu and 1/sigma, and each point's group per parameter."""

    N: np.ndarray
    nu: np.ndarray
    mu: np.ndarray
    inverse_sigma: np.ndarray
    groups: tuple[np.ndarray, ...]

    def __len__(self):
        return len(self.N)

    def padded(self, size):
        """The points repeated cyclically to ``size`` (the kernel's compiled length): real points, whose
        residuals are computed and dropped, so that no padding value can make a NaN or slow a solve."""
        take = np.arange(size) % len(self.N)
        return Points(self.N[take], self.nu[take], self.mu[take], self.inverse_sigma[take],
                      tuple(group[take] for group in self.groups))


class Problem:
    """One fitting problem: data, model, free and fixed parameters, and the compiled kernel.

    **Arguments:**
    - ``data``: a validated `granjax.data.BagnoldData`.
    - ``model``: the closure (default `BARNOCKI_DAVIS`, the paper's Eq. 7), or its name in `MODELS`.
    - ``fix``: {name: value} of parameters held fixed.
    - ``per``: {name: column}: one value of the parameter per label of the data column
      (``series``, ``fluid`` or ``source``), e.g. {"a": "fluid"}; the others are shared.

    The free parameters, in the order of z, are the model's parameters that are not fixed,
    each per-label parameter expanded to ``name[label]`` for its labels in the order the data first name them.

    **Raises:** `FitError` for an unknown or doubly given name, a fixed value out of range,
    a column that is not a label column, or one of more than `MAX_LABELS` labels. A problem with every parameter
    fixed evaluates the model there (for a fit whose every free parameter ends on a physical bound); `fit`
    refuses one.
    """

    def __init__(self, data: BagnoldData, model: Model = BARNOCKI_DAVIS, fix: Mapping | None = None,
                 per: Mapping | None = None):
        fix, per = dict(fix or {}), dict(per or {})
        model = _model(model)
        self.data, self.model, self.fixed, self.per = data, model, fix, per
        _check_names(model, fix, per)
        _check_closure(model, fix, data)
        # Labels in the order the data first name them, as the figures' symbols take them: run 2 before run 10.
        groups, self.labels = [], {}
        for name, column in per.items():
            distinct, first, inverse = np.unique(getattr(data, column), return_index=True, return_inverse=True)
            order = np.argsort(first)
            self.labels[name] = tuple(distinct[order].tolist())
            groups.append(np.argsort(order)[inverse].astype(np.int32))
        for name, labels in self.labels.items():
            if labels == ("",):
                raise FitError(f"per: {name} = {per[name]}: the data have no {per[name]!r} labels to fit "
                               f"{name} per label")
            if "" in labels:
                lines = data.line[getattr(data, per[name]) == ""]
                raise FitError(f"per: {name} = {per[name]}: {len(lines)} row(s) have no {per[name]!r} label, where the "
                               f"others have one (line(s) {', '.join(map(str, lines[:5]))}{', ...' * (len(lines) > 5)} of "
                               f"{data.path}): give each its label (a spreadsheet's merged cells hold it in the first "
                               "alone), or leave those rows out")
            if len(labels) > MAX_LABELS:
                raise FitError(f"per: {name} = {per[name]}: the data have {len(labels)} {per[name]!r} labels, more "
                               f"than the {MAX_LABELS} a fit with one {name} per label supports (its polish and "
                               f"normal equations grow with the labels); fit the labels in groups of at most "
                               f"{MAX_LABELS}, or {name} per a column of fewer labels")
        names, transforms, bases = [], [], []
        for parameter in model.parameters:
            if parameter.name in fix:
                continue
            copies = [f"{parameter.name}[{label}]" for label in self.labels[parameter.name]] \
                if parameter.name in per else [parameter.name]
            names += copies
            transforms += [parameter.transform] * len(copies)
            bases += [parameter.name] * len(copies)
        self.names, self.transforms, self.bases = tuple(names), tuple(transforms), tuple(bases)
        sigma = np.ones_like(data.mu) if data.mu_err is None else data.mu_err
        self.points = Points(data.N, data.nu, data.mu, 1 / sigma, tuple(groups))
        self.absolute_sigma = data.mu_err is not None
        self.nu_max = float(data.nu_max)
        self.size = compiled_length(len(data))
        self._spread = {}
        self.rows = int(2 ** np.clip(np.floor(np.log2(KERNEL_ROWS / self.size)), 0, 5))

    @property
    def k(self) -> int:
        return len(self.names)

    def require_free(self) -> Problem:
        """Itself; `FitError` where every parameter is fixed, and there is nothing to fit or sample."""
        if not self.k:
            raise FitError(f"fix: every parameter of the {self.model.name} model is fixed ("
                           f"{', '.join(f'{name} = {value:g}' for name, value in self.fixed.items())}): nothing is "
                           "left to fit; leave at least one parameter free")
        return self

    def natural(self, z) -> np.ndarray:
        """theta (natural units) from unconstrained z, along the last axis."""
        return natural(self.structure, np.asarray(z, np.float64), np)

    def unconstrained(self, theta) -> np.ndarray:
        return by_parameter(self.structure, np.asarray(theta, np.float64), "to_unconstrained")

    def derivative(self, z) -> np.ndarray:
        """d theta / dz, elementwise along the last axis (the transform is diagonal)."""
        return by_parameter(self.structure, np.asarray(z, np.float64), "derivative")

    @property
    def chi2_floor(self) -> float:
        """chi^2's own rounding: data fitted this well are fitted exactly (to the last digits of mu).

        Each residual carries a rounding of some ulps of mu / sigma; 64 of them squared and
        summed is the floor below which chi^2 says nothing more about the parameters.
        """
        return self.chi2_rounding(np.zeros(len(self.points)))

    def chi2_rounding(self, r) -> float:
        """How far chi^2 at the residuals ``r`` can be off by rounding: each residual's rounding (`chi2_floor`'s
        ulps) moves r^2 by twice r times it. Differences of chi^2 below this are noise."""
        ulps = 64 * np.finfo(np.float64).eps * np.abs(self.points.mu * self.points.inverse_sigma)
        return float(2 * np.abs(r) @ ulps + ulps @ ulps)

    def spread(self, size) -> Problem:
        """This problem on ``size`` of its points spread evenly through the data (the order of the file);
        itself where it has no more, or where the subset would leave out every point of some label."""
        if len(self.points) <= size:
            return self
        if size not in self._spread:
            take = np.unique(np.linspace(0, len(self.data) - 1, size).round().astype(int))
            if any(len(np.unique(group[take])) < len(self.labels[name])
                   for name, group in zip(self.per, self.points.groups)):
                # A subset without some label's points would be a problem of other coordinates.
                self._spread[size] = self
                return self
            fields = ("N", "mu", "nu", "series", "fluid", "source", "line") + (("mu_err",) if self.absolute_sigma else ())
            data = dataclasses.replace(self.data, **{field: getattr(self.data, field)[take] for field in fields})
            self._spread[size] = Problem(data, model=self.model, fix=self.fixed, per=self.per)
        return self._spread[size]

    def scan_ranges(self) -> list[tuple[float, float]]:
        """Per free parameter, the global scan's range in z."""
        return [tuple(t.to_unconstrained(np.array(self.model.parameter(base).scan)))
                for t, base in zip(self.transforms, self.bases)]

    # -- the model, traced -----------------------------------------------------------------

    @functools.cached_property
    def structure(self) -> Structure:
        """What the kernel depends on besides its arguments: equal structures share one compiled program."""
        return Structure(self.model, self.transforms, self.bases, tuple(sorted(self.fixed.items())),
                         tuple(self.per), self.nu_max)

    def residuals(self, z, points: Points | None = None):
        """Traced: r(z) = (mu(N; theta(z)) - mu) / sigma at the points (default: the data's)."""
        return residuals(self.structure, z, self.points if points is None else points)

    @functools.cached_property
    def device_points(self) -> Points:
        """The points padded to the kernel's compiled length (`Points.padded`), on the device."""
        return jax.device_put(self.points.padded(self.size))

    @functools.cached_property
    def real(self) -> np.ndarray:
        """1 for the data's points and 0 for the padding, over the compiled length: the weight of each in chi^2."""
        return (np.arange(self.size) < len(self.points)).astype(np.float64)

    def compile(self, program="kernel", rows=None):
        """The kernel (or, with ``program`` "squares", r^2 alone) compiled for this problem's shapes, once per
        structure, rows and `compiled_length` for the process."""
        return _compiled(program, self.structure, rows or self.rows, self.k, self.size, len(self.per))

    def _calls(self, program, Z, rows, padded):
        """``program`` on the rows of Z, ``rows`` a call (the last call's block filled with Z's last row): its
        outputs, joined along the rows."""
        m = len(Z)
        blocks = -(-m // rows) * rows
        Z = np.concatenate([Z, np.repeat(Z[-1:], blocks - m, axis=0)]) if blocks > m else Z
        flat = (padded.N, padded.nu, padded.mu, padded.inverse_sigma, *padded.groups)
        parts = [program(Z[start:start + rows], *flat) for start in range(0, blocks, rows)]
        return [np.concatenate([np.asarray(part[i]) for part in parts])[:m] for i in range(len(parts[0]))]

    def evaluate(self, Z, points: Points | None = None, dense: bool = True):
        """Residuals and their Jacobian in z at each row of Z, on the host.

        **Arguments:** ``Z``, an (m, k) array of unconstrained parameter vectors; ``points``,
        where to evaluate (default: the data), at most ``size`` of them (the kernel's compiled length).

        **Returns:** (r, J), arrays of shapes (m, n) and (m, n, k), float64, n = len(points); with ``dense``
        False, J compressed to (m, n, c), its columns those of `columns` (`jacobian`).
        """
        if points is None:
            points, padded = self.points, self.device_points
        elif len(points) > self.size:
            raise ValueError(f"{len(points)} points, more than the {self.size} the kernel is compiled for")
        else:
            padded = points.padded(self.size)
        n = len(points)
        Z = np.atleast_2d(np.asarray(Z, np.float64))
        m = len(Z)
        r, compressed = (part[:, :n] for part in self._calls(self.compile(), Z, self.rows, padded))
        if not dense or not self.per:
            # Without per-label copies the compressed Jacobian is the dense one: column j is coordinate j.
            return r, compressed
        J = np.zeros((m, n, self.k))
        J[:, np.arange(n)[:, None], columns(self.structure, points.groups, n, np)] = compressed
        return r, J

    def chi2_terms(self, Z):
        """The squared residuals r^2, (m, n), at each row of Z, without the Jacobian: for scans of many rows.

        A scan of 10^5 rows spends its time in the Jacobian and in kernel calls of a few rows;
        this program computes r alone, `SCAN_ROWS` rows a call. It is compiled on first use (the
        fit's first scan, of few rows, uses `evaluate`, so the default command never compiles it).
        Rows where r is not finite give inf.
        """
        Z = np.atleast_2d(np.asarray(Z, np.float64))
        rows = max(1, min(SCAN_ROWS // self.size, len(Z)))
        return self._calls(self.compile("squares", rows), Z, rows, self.device_points)[0][:, :len(self.points)]


jax.tree_util.register_dataclass(Points, data_fields=["N", "nu", "mu", "inverse_sigma", "groups"], meta_fields=[])


@dataclasses.dataclass(frozen=True)
class Structure:
    """The static part of a problem: model, transforms, which parameter each coordinate is, fixed values."""

    model: Model
    transforms: tuple
    bases: tuple
    fixed: tuple
    per: tuple
    nu_max: float

    def __hash__(self):
        return self._hash

    @functools.cached_property
    def _hash(self):
        # Hashed once: the tuples hold one entry per coordinate, and the traced functions look structures up often.
        return hash((self.model, self.transforms, self.bases, self.fixed, self.per, self.nu_max))


@functools.cache
def layout(structure) -> tuple:
    """Per free parameter of the model, in the order of z: (name, transform, first coordinate, copies), copies
    being 1 for a shared parameter and its number of labels for a per-label one (its copies are consecutive)."""
    found, start = [], 0
    for base, group in itertools.groupby(structure.bases):
        count = len(list(group))
        found.append((base, structure.transforms[start], start, count))
        start += count
    return tuple(found)


def natural(structure, z, xp=jnp):
    """theta from z along the last axis, one transform per parameter applied to all its copies at once."""
    return by_parameter(structure, z, "to_natural", xp)


def by_parameter(structure, x, method, xp=np):
    """The `Transform` ``method`` of each free parameter applied to its coordinates of x (the last axis); x itself
    where no parameter is free."""
    parts = [getattr(transform, method)(x[..., start:start + count], xp)
             for _, transform, start, count in layout(structure)]
    return xp.concatenate(parts, axis=-1) if parts else x


def parameter_values(structure, theta, groups, xp=jnp):
    """{name: value} of every parameter of the model: fixed, shared (one free coordinate) or per label (the copy
    of each point's label, gathered by ``groups``, the points' label indices per per-label parameter); ``theta``
    is the free coordinates' natural values along its last axis (a shared value keeps that axis, of length 1, so
    that it broadcasts against the gathered copies). A label is an index into theta, not code: the traced
    program is the same for any number of labels."""
    first = {base: start for base, _, start, _ in layout(structure)}
    fixed, per_index = dict(structure.fixed), dict(zip(structure.per, groups))
    return {name: fixed[name] if name in fixed else theta[..., first[name] + per_index[name]] if name in per_index
            else theta[..., first[name]:first[name] + 1] for name in structure.model.names}


def columns(structure, groups, n, xp=jnp):
    """(n, c): for each point, the coordinate of z of each free parameter of the model that it depends on: a
    shared parameter's one, or its own label's copy of a per-label one; the columns of `jacobian`."""
    per_index = dict(zip(structure.per, groups))
    return xp.stack([(start + per_index[base]).astype(np.int32) if base in per_index
                     else xp.full(n, start, np.int32) for base, _, start, _ in layout(structure)], axis=1)


def residuals(structure, z, points, own=None):
    """Traced: r(z) = (mu(N; theta(z)) - mu) / sigma at the points, for the static part of a problem; each
    per-label parameter's copies gathered to the points and moved by ``own[p]`` (for the p-th per-label parameter,
    one value per point; none by default): the handle `jacobian` differentiates by."""
    per_index = dict(zip(structure.per, (jnp.asarray(group) for group in points.groups)))
    fixed = dict(structure.fixed)
    values = {name: fixed[name] for name in fixed}
    for base, transform, start, _ in layout(structure):
        if base in per_index:
            gathered = z[start + per_index[base]]
            if own is not None:
                gathered = gathered + own[structure.per.index(base)]
            values[base] = transform.to_natural(gathered, jnp)
        else:
            values[base] = transform.to_natural(z[start], jnp)
    mu = structure.model.stress_ratio(jnp.asarray(points.N), jnp.asarray(points.nu), structure.nu_max, **values)
    return (mu - jnp.asarray(points.mu)) * jnp.asarray(points.inverse_sigma)


def jacobian(structure, z, points):
    """Traced: r and the compressed Jacobian (n, c), whose column c at point i is dr_i / dz_j, j = `columns`[i, c].

    A point depends on the shared coordinates and on its own label's copy of each per-label parameter alone, so
    forward mode needs one tangent per free parameter of the model, not per coordinate: along a shared one's
    coordinate, or along every copy of a per-label one at once (each point sees only its own move). c, the
    tangents and the program do not depend on the number of labels.
    """
    parts = layout(structure)
    own = jnp.zeros((len(structure.per), len(points.N)))
    tangents_z = np.zeros((len(parts), len(structure.bases)))
    tangents_own = np.zeros((len(parts), len(structure.per), len(points.N)))
    for c, (base, _, start, _) in enumerate(parts):
        if base in structure.per:
            tangents_own[c, structure.per.index(base)] = 1.0
        else:
            tangents_z[c, start] = 1.0

    def along(tz, to):
        return jax.jvp(lambda z, own: residuals(structure, z, points, own), (z, own), (tz, to))

    return jax.vmap(along, out_axes=(None, 1))(jnp.asarray(tangents_z), jnp.asarray(tangents_own))


def _in_blocks(per_points, points):
    """``per_points(points)``, whose outputs hold the points on their second axis (after the rows), evaluated
    `BUCKET` points at a time where there are more (a compiled length beyond `BUCKET` is a multiple of it).

    The model's chain makes an array of every step of its Newton solve and of its slopes. Over a block these
    stay in the CPU's cache; over a million points each goes out to memory and back, and memory, not
    arithmetic, would then set the kernel's pace.
    """
    n = len(points.N)
    if n <= BUCKET:
        return per_points(points)
    blocks = jax.tree_util.tree_map(lambda leaf: leaf.reshape(n // BUCKET, BUCKET), points)
    out = jax.lax.map(per_points, blocks)
    return jax.tree_util.tree_map(lambda leaf: jnp.moveaxis(leaf, 0, 1).reshape(leaf.shape[1], n, *leaf.shape[3:]),
                                  out)


def _kernel(Z, points, structure):
    """Residuals and their compressed Jacobian in z (`jacobian`) for each row of Z."""
    return _in_blocks(lambda block: jax.vmap(lambda z: jacobian(structure, z, block))(Z), points)


def _squares(Z, points, structure):
    """r^2 for each row of Z, inf where r is not finite (`Problem.chi2_terms`), as a tuple like `_kernel`'s."""
    r = _in_blocks(lambda block: jax.vmap(lambda z: residuals(structure, z, block))(Z), points)
    return (jnp.where(jnp.isfinite(r), r * r, jnp.inf),)


SCAN_ROWS = 2**20
"""Rows x points per call of `Problem.chi2_terms`."""


@functools.cache
def _compiled(program, structure, rows, k, n, groups):
    traced = {"kernel": _kernel, "squares": _squares}[program]

    def flat(Z, N, nu, mu, inverse_sigma, *group):
        return traced(Z, Points(N, nu, mu, inverse_sigma, group), structure)

    vector = jax.ShapeDtypeStruct((n,), jnp.float64)
    arguments = (jax.ShapeDtypeStruct((rows, k), jnp.float64), vector, vector, vector, vector,
                 *(jax.ShapeDtypeStruct((n,), jnp.int32),) * groups)
    return jax.jit(flat).lower(*arguments).compile()


def _check_closure(model, fix, data):
    """`granjax.check_closure` on a user's closure, at the fit's default start, over the data's nu and N.

    Where a closure breaks its conditions mu is NaN (e above eps, L/d below 1) or one of several
    roots (N(St) not monotone): a fit would wander among NaN or fit a function that is not the
    model. Checked at one point of parameter space, the default start with the fixed values, at
    the smallest and largest nu of the data, over Stokes numbers past the data's largest N.
    """
    if not getattr(model.stress_ratio, "users", False):
        return
    stress_ratio = model.stress_ratio
    values = {p.name: float(fix.get(p.name, p.typical)) for p in model.parameters}
    eps, a = values.pop("eps"), values.pop("a", 1.0)
    nu_max = float(data.nu_max)
    for nu in sorted({float(np.min(data.nu)), float(np.max(data.nu))}):
        # St = N / (lambda^(1/2) H) with H <= h(0) < 4.2: past 1e3 times the largest N's St, e is at eps.
        stokes_high = max(1e12, 1e3 * float(np.max(data.N)) / math.sqrt(linear_concentration_on_host(nu, nu_max)))
        try:
            check_closure(stress_ratio.law, stress_ratio.correlation_length, values or None, eps=eps, a=a, nu=nu,
                          nu_max=nu_max, stokes=(1e-8, stokes_high))
        except (TypeError, ValueError) as error:
            raise FitError(f"the closure fails granjax.check_closure over the data's range: {error}") from None


def _model(model) -> Model:
    """``model``, a `Model` or its name in `MODELS` (the command line's --law)."""
    if isinstance(model, str) and model in MODELS:
        return MODELS[model]
    if not isinstance(model, Model):
        raise FitError(f"model must be a granjax.fit.Model (granjax.fit.closure_model makes one of a closure) or the "
                       f"name of one of granjax.fit.MODELS ({', '.join(MODELS)}), not {model!r}")
    return model


def _check_names(model, fix, per):
    known = set(model.names)
    for what, names in (("fix", fix), ("per", per)):
        unknown = sorted(set(names) - known)
        if unknown:
            raise FitError(f"{what}: unknown parameter(s) {', '.join(unknown)} of the {model.name} model; "
                           f"its parameters are {', '.join(model.names)}")
    both = sorted(set(fix) & set(per))
    if both:
        raise FitError(f"{', '.join(both)} cannot be both fixed and fitted per label")
    for name, value in fix.items():
        parameter = model.parameter(name)
        try:
            value = float(value)
        except (TypeError, ValueError):
            raise FitError(f"fix: {name} = {value!r} is not a number") from None
        interval = Interval(parameter.low, parameter.high, *parameter.closed)
        if not (interval.contains(value) or (name in DOMAINS and DOMAINS[name].contains(value))):
            raise FitError(f"fix: {name} = {value!r} is outside its range {interval.describe()}")
        fix[name] = value
    for name, column in per.items():
        if column not in LABEL_COLUMNS:
            raise FitError(f"per: {name} = {column!r}: give one of the label columns {', '.join(LABEL_COLUMNS)}")
