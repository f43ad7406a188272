"""The local minimizer of every stage of a fit: optax's L-BFGS with its zoom line search, and the kink active set.

`minimize` polishes a batch of starting points in the unconstrained coordinates z. Each row
may hold coordinates at given values (the profile likelihood's inner problem) and may keep
data points at their onset N0 (a kink surface, ``granjax.fit._kinks``): the optimizer works
on y, and the model sees z = embed(y), the held values and the surface put in. Each
iteration, the host takes r and J at every row from the kernel (``Problem.evaluate``) for
the stopping test below, and from them chi^2 and its gradient 2 J^T r; one jitted step, a
row a call, feeds these to optax's ``lbfgs`` update, whose zoom line search evaluates chi^2
itself (with its derivative by forward mode, as the kernel's), or to Adam with a decaying
step. (Vmapped over rows, the line search's loops would be batched, and tracing that program
costs more than the calls it saves.) The
value and gradient come from the kernel rather than from ``optax.value_and_grad_from_state``
because the stopping test needs J at every iterate anyway: the state's copy would save no
evaluation and would compile a second copy of the model into the step. With per-label copies,
or beyond `SCAN_POINTS` points, scipy's ``least_squares`` first moves each row to its optimum
(`least_squares_polish`), and the loop above only confirms it there. Each row's history (its error against
time, `_history`) holds the trust region's iterates, then the loop's, each named by its stage.

Stopping. A row has converged when the Gauss-Newton estimate of its distance to the
optimum, (g^T (J^T J)^-1 g)^(1/2) with g = J^T r over the free coordinates, is below
``tolerance`` standard errors (with unit weights and no degrees of freedom, below
``tolerance`` in the units of mu); or, whatever the scale of the errors, when the
Gauss-Newton step is below the rounding of z itself, or the decrease of chi^2 it predicts
is below the rounding of chi^2. A last Gauss-Newton step then lands on the optimum. Where fewer
points depend on the parameters than there are free coordinates (most points below their onset
N0), the distance is taken along the directions the data determine (`gauss_newton`): the row goes
down to the floor of its valley, and stops there as singular (the data there locate no optimum).
It has stalled when the distance has
not shrunk for `PATIENCE` iterations, or when an L-BFGS step raises chi^2 beyond rounding
and the distance with it (the line search found no better point: the row stays where it was).

The kink active set (`minimum_on_kinks`). chi^2 has a crease where a point sits at its
onset; an optimum on one has a gradient that does not vanish, so L-BFGS stalls beside it.
At a stall, the points at their onset there (`granjax.fit._kinks.at_onset`) define a
surface z_j = kink_ij(z_others) on which chi^2 is smooth; `minimize` finds its minimum on
it. That is a minimum of chi^2 where the Lagrange multipliers of the constraints have the
right sign: the one-sided slopes of chi^2 along each constrained z_j, into the clamped side
and into the other, must both be non-negative (to within the slope that moves the optimum
by ``tolerance`` standard errors). A constraint whose multiplier has the wrong sign is
dropped and the surface of the rest solved again; a polish that stalls on the surface at a
further point at its onset (along a coordinate still free) takes that constraint in: the
active-set method. optax has no constrained minimizer for a surface that is not a box, hence
this step. Beyond `SEPARABLE_POLISH` coordinates a surface, like the whole space, is first
solved by scipy's ``least_squares`` in its free coordinates. Where no surface passes (many
points near their onsets crease chi^2 all over, and each crease stops a descent along the
gradient), scipy's Nelder-Mead, which uses no gradient, takes the stalled end on, and the
polish follows from where it stops (`past_the_stall`).
"""

from __future__ import annotations

import dataclasses
import functools
import time

import jax
import jax.numpy as jnp
import numpy as np
import optax
from scipy.optimize import least_squares
from scipy.optimize import minimize as scipy_minimize
from scipy.sparse import csr_matrix

from ._kinks import at_onset, on_surface
from ._problem import Points, columns, jacobian, residuals
from ._result import CONDITION_LIMIT, Status
from ._scan import SCAN_POINTS
from ._statistics import LEVELS, delta_chi2_threshold

__all__ = ["MAX_ITERATIONS", "PATIENCE", "SEARCHED_POINTS", "SEEDS", "TOLERANCE", "Polished", "gauss_newton",
           "least_squares_first", "least_squares_polish", "minimize", "minimum_on_kinks", "normal_equations",
           "past_the_stall", "polish", "prepare", "threshold_95"]

TOLERANCE = 1e-8
"""Converged when the estimated distance to the optimum is below this many standard errors."""
MAX_ITERATIONS = {"lbfgs": 500, "adam": 20000}
SEEDS = 8
"""Rows of the compiled step: the polish takes the user's start and the scan's best points, up to this many."""
PATIENCE = {"lbfgs": 20, "adam": 200}
"""A row stops, stalled, after this many iterations without a new smallest distance."""
ROUNDING = 16 * np.finfo(np.float64).eps
"""A Gauss-Newton step below this times (1 + |z|) in every coordinate is rounding: converged."""
COARSE_TOLERANCE = 1e-3
"""How closely (in standard errors) the polish on the scan's subset locates its optima: enough to tell them apart."""
SAME_CHI2 = 1e-10
"""chi^2 values within this (relative to 1 + chi^2) of each other are one minimum located twice."""


@dataclasses.dataclass
class Polished:
    """Where one row's polish ended, with the residuals and Jacobian there (in the free coordinates)."""

    z: np.ndarray
    chi2: float
    r: np.ndarray
    J: np.ndarray
    iterations: int
    status: Status
    distance: float
    history: dict
    kink: bool = False
    """The optimum sits on a kink of chi^2 (a point at its onset N0), located by the active set."""


def normal_equations(r, J):
    """Per row: g = J^T r and J^T J, by matrix products (BLAS; numpy's einsum runs them unblocked)."""
    Jt = np.swapaxes(J, 1, 2)
    # Past float64's range (N near its smallest normal) a product is inf: `gauss_newton` then finds J^T J unusable.
    with np.errstate(over="ignore", invalid="ignore"):
        return (Jt @ r[:, :, None])[:, :, 0], Jt @ J


def gauss_newton(r, J, absolute_sigma, free=None):
    """Per row: the Gauss-Newton step in z, the estimated distance to the optimum in standard errors, and whether
    fewer points depend on the parameters than there are free coordinates (underdetermined).

    The distance is (g^T (J^T J)^-1 g)^(1/2), g = J^T r, over the ``free`` coordinates (an (m, k)
    mask; all by default), divided by the reduced chi^2's square root when the weights are unit (the
    errors scale with it) and there are degrees of freedom (without them, sigma = 1 in the units of
    mu). Where J^T J is singular (scaled condition number above `CONDITION_LIMIT`) the step is NaN and
    the distance inf; except where fewer points depend on the parameters than there are free
    coordinates (most points below their onset N0, say): no step can determine the rest, so the
    inverse is the pseudo-inverse, and the step and the distance are those along the directions the
    data determine. The polish then goes down to the floor of that valley, and stops there.
    """
    g, H = normal_equations(r, J)
    m, n, k = J.shape
    free = np.ones((m, k), bool) if free is None else free
    # A held coordinate's row and column become the identity's: the free block's step and condition number
    # are then those of the whole (its scaled diagonal is 1, so its extreme eigenvalues bracket 1).
    h = np.where(free[:, :, None] & free[:, None, :], H, np.eye(k))
    gradient = np.where(free, g, 0.0)
    diagonal = np.diagonal(h, axis1=1, axis2=2)
    usable = np.all(np.isfinite(h), axis=(1, 2)) & np.all(np.isfinite(gradient), axis=1)
    steps, distances, underdetermined = np.full((m, k), np.nan), np.full(m, np.inf), np.zeros(m, bool)
    rows = np.flatnonzero(usable)
    # A coordinate that no point depends on keeps its unit scale; the pseudo-inverse drops it.
    scale = np.sqrt(np.where(diagonal[rows] > 0, diagonal[rows], 1.0))
    scaled = h[rows] / (scale[:, :, None] * scale[:, None, :])
    regular = np.all(diagonal[rows] > 0, axis=1) & (np.linalg.cond(scaled) < CONDITION_LIMIT)
    too_few = np.zeros(len(rows), bool)
    for i in np.flatnonzero(~regular):
        row = rows[i]
        too_few[i] = np.sum(np.any(J[row][:, free[row]] != 0, axis=1)) < free[row].sum()
    underdetermined[rows] = too_few
    rows, scale, scaled, regular = (part[regular | too_few] for part in (rows, scale, scaled, regular))
    inverse = np.linalg.pinv(scaled, rcond=1 / CONDITION_LIMIT, hermitian=True)
    inverse[regular] = np.linalg.inv(scaled[regular])
    step = -(inverse @ (gradient[rows] / scale)[:, :, None])[:, :, 0] / scale
    decrement = np.maximum(-np.sum(gradient[rows] * step, axis=1), 0.0)
    chi2 = np.sum(r[rows] * r[rows], axis=1)
    dof = n - free[rows].sum(axis=1)
    # Without degrees of freedom unit weights leave no chi^2 to scale the errors by: sigma = 1 (in
    # mu's units) then, so that the polish goes on to the exact solution rather than stop at once.
    with np.errstate(divide="ignore"):
        unit = np.where(absolute_sigma | (dof <= 0), 1.0, np.where(chi2 > 0, chi2 / np.maximum(dof, 1), np.inf))
    steps[rows], distances[rows] = step, np.sqrt(decrement / unit)
    none = ~free.any(axis=1)
    steps[none], distances[none], underdetermined[none] = 0.0, 0.0, False
    return steps, distances, underdetermined


@functools.cache
def _step_program(structure, optimizer, learning_rate, k, size, groups):
    """The compiled step for one row: (u, state, first, value, gradient, scale, held, constrained, points,
    real) -> (u, state), in the scaled coordinates u = y / scale: one optax update from the value and gradient
    (in u) that the host computed from the kernel. On a row's first call (``first``) the state given is a
    placeholder, and the update starts from optax's ``init`` at u.
    """
    if optimizer == "lbfgs":
        transform = optax.lbfgs()
    else:
        # A decaying step lets Adam settle on the optimum instead of circling it at the scale of its learning rate.
        transform = optax.adam(optax.exponential_decay(learning_rate, transition_steps=1000, decay_rate=0.5))

    def weighted(y, held, constrained, points, real):
        z = on_surface(structure, jnp.where(jnp.isnan(held), y, held), constrained, points)
        return residuals(structure, z, points) * real

    # chi^2's derivative by forward mode, 2 r^T J t, as the kernel takes it: reverse mode through the model's
    # solver would cost the line search several times the kernel's compilation.
    @jax.custom_jvp
    def chi2(y, held, constrained, points, real):
        r = weighted(y, held, constrained, points, real)
        return jnp.where(jnp.isfinite(r @ r), r @ r, jnp.inf)

    # The gradient in z is gathered from the compressed Jacobian (`granjax.fit._problem.jacobian`), and the
    # tangent in y carried to z through the kink surface by one forward pass of `on_surface`: the program does
    # not grow with the number of labels.
    @chi2.defjvp
    def _(primals, tangents):
        y, held, constrained, points, real = primals
        free = jnp.isnan(held)

        def surface(y):
            return on_surface(structure, jnp.where(free, y, held), constrained, points)

        z, moved = jax.jvp(surface, (y,), (tangents[0],))
        r, J = jacobian(structure, z, points)
        r, J = r * real, J * real[:, None]
        value = r @ r
        gradient = jnp.zeros(len(z)).at[columns(structure, points.groups, len(r))].add(2 * r[:, None] * J)
        return jnp.where(jnp.isfinite(value), value, jnp.inf), gradient @ moved

    def one(u, state, first, value, gradient, scale, held, constrained, points, real):
        def value_fn(u):
            return chi2(u * scale, held, constrained, points, real)

        # The state is made in the first update's own call: a second call per row would cost as much as a step.
        state = jax.lax.cond(first, lambda: transform.init(u), lambda: state)
        extra = dict(value=value, grad=gradient, value_fn=value_fn) if optimizer == "lbfgs" else {}
        updates, new = transform.update(gradient, state, u, **extra)
        return u + updates, new

    def step(u, state, first, value, gradient, scale, held, constrained, N, nu, mu, inverse_sigma, real, *group):
        return one(u, state, first, value, gradient, scale, held, constrained,
                   Points(N, nu, mu, inverse_sigma, group), real)

    row = jax.ShapeDtypeStruct((k,), jnp.float64)
    vector = jax.ShapeDtypeStruct((size,), jnp.float64)
    # optax mixes int32 and int64 counters internally: its code runs under the standard promotion rules.
    with jax.numpy_dtype_promotion("standard"):
        state = jax.eval_shape(transform.init, row)
        program = jax.jit(step).lower(row, state, jax.ShapeDtypeStruct((), bool), jax.ShapeDtypeStruct((), jnp.float64),
                                      row, row, row, jax.ShapeDtypeStruct((k,), jnp.int32), vector, vector, vector,
                                      vector, vector, *(jax.ShapeDtypeStruct((size,), jnp.int32),) * groups).compile()
    placeholder = jax.tree_util.tree_map(lambda leaf: np.zeros(leaf.shape, leaf.dtype), state)
    return program, placeholder


def prepare(problem, optimizer, learning_rate) -> None:
    """Compile the step programs now, so that a fit times its compilation apart from its iterations; none where
    ``least_squares`` moves the rows first (`least_squares_first`): the step compiles there only if a row needs it."""
    if least_squares_first(problem):
        return
    for name in dict.fromkeys((optimizer, "lbfgs")):
        _program(problem, name, learning_rate)


def _program(problem, optimizer, learning_rate):
    return _step_program(problem.structure, optimizer, learning_rate if optimizer == "adam" else None,
                         problem.k, problem.size, len(problem.per))


def _embedded(problem, Y, held, constrained):
    """z = embed(y) per row, and r, J there with J in y: the held columns zero, on a kink surface by the chain
    rule through `on_surface` (its derivative by central differences: it is smooth, and cheap on the host)."""
    free = np.isnan(held)
    Z = np.where(free, Y, held)
    surface = np.flatnonzero(np.any(constrained >= 0, axis=1))

    def put(rows, z):
        return np.array([on_surface(problem.structure, zi, constrained[row], problem.points, np)
                         for row, zi in zip(rows, z)])

    if len(surface):
        Z[surface] = put(surface, Z[surface])
    r, J_z = problem.evaluate(Z)
    J = J_z * (free & (constrained < 0))[:, None, :]
    for row in surface:
        h = 1e-6 * (1 + np.abs(Z[row]))
        moving = np.flatnonzero(free[row] & (constrained[row] < 0))
        steps = np.eye(problem.k)[moving] * h[moving][:, None]
        # Every free coordinate's central difference in one batched call.
        sides = on_surface(problem.structure, np.concatenate([Z[row] - steps, Z[row] + steps]), constrained[row],
                           problem.points, np)
        D = np.zeros((problem.k, problem.k))
        D[:, moving] = ((sides[len(moving):] - sides[:len(moving)]) / (2 * h[moving][:, None])).T
        J[row] = J_z[row] @ D
    return Z, r, J


def minimize(problem, Z, held=None, constrained=None, optimizer="lbfgs", max_iterations=None, tolerance=TOLERANCE,
             learning_rate=0.05):
    """Polish every row of Z with optax (module docstring); each row stops on its own.

    **Arguments:** ``Z``, (m, k) starts in z; ``held``, (m, k) values of held coordinates (NaN where
    free); ``constrained``, (m, k) the point each coordinate keeps at its onset (-1 where none); the
    optimizer, its iteration limit and the tolerance of the stopping test.

    **Returns:** one `Polished` per row, in the order of Z.
    """
    max_iterations = MAX_ITERATIONS[optimizer] if max_iterations is None else max_iterations
    Z = np.array(Z, np.float64, ndmin=2)
    m, k = Z.shape
    held = np.full((m, k), np.nan) if held is None else np.asarray(held, np.float64)
    constrained = np.full((m, k), -1, np.int32) if constrained is None else np.asarray(constrained, np.int32)
    free = np.isnan(held) & (constrained < 0)
    known = None
    timer = time.perf_counter()
    histories = [_history() for _ in range(m)]
    if least_squares_first(problem):
        Z, evaluated = least_squares_polish(problem, Z, held, constrained, histories=histories)
        # Where least_squares evaluated every row at its end, the first iteration below starts from those.
        if all(pair is not None for pair in evaluated):
            known = (Z.copy(), np.stack([r for r, _ in evaluated]),
                     np.stack([J for _, J in evaluated]) * free[:, None, :])
    Y = Z.copy()
    states = [None] * m
    scale, start = np.ones(Y.shape), None
    if optimizer == "lbfgs":
        # optax takes L-BFGS's first step inside the unit ball. From a start within a standard error of its
        # optimum (the profile's warm starts) a unit of z can be hundreds of them, and the line search spends
        # its steps coming back: there the coordinates are scaled by their standard errors, 1 / |dr/dz_j|.
        start = known or _embedded(problem, Y, held, constrained)
        _, r, J = start
        column = np.sqrt(np.einsum("mnk,mnk->mk", J, J))
        near = gauss_newton(r, J, problem.absolute_sigma, free)[1] <= 1
        scale = np.where(near[:, None] & np.isfinite(column) & (column > 1), 1 / np.maximum(column, 1), 1.0)
    Y = Y / scale
    points = problem.device_points
    flat = (points.N, points.nu, points.mu, points.inverse_sigma, problem.real, *points.groups)
    patience = PATIENCE[optimizer]

    def advance(chi2, gradient):
        nonlocal timer
        compiling = time.perf_counter()
        program, placeholder = _program(problem, optimizer, learning_rate)
        # A step compiled here, at its first use (`prepare` compiles none where least_squares moves the rows
        # first), is compilation, not the polish's run time: the history's clock leaves it out.
        timer += time.perf_counter() - compiling
        with jax.numpy_dtype_promotion("standard"):
            for row in range(m):
                if done[row] is None:
                    arguments = (chi2[row], gradient[row] * scale[row], scale[row], held[row], constrained[row], *flat)
                    # optax's state is made at a row's first step: rows that stop where they start need no step.
                    first = states[row] is None
                    y, states[row] = program(Y[row], placeholder if first else states[row], np.asarray(first),
                                             *arguments)
                    Y[row] = np.asarray(y)

    done = [None] * m
    best_distance, since_best = np.full(m, np.inf), np.zeros(m, int)
    previous = {}
    for iteration in range(max_iterations + 1):
        # Only the rows still running are evaluated; position i of these arrays is row live[i].
        live = np.array([row for row in range(m) if done[row] is None])
        # The first iteration is at the starts, where the scaling evaluated them.
        z, r, J = start if iteration == 0 and start is not None else \
            _embedded(problem, Y[live] * scale[live], held[live], constrained[live])
        chi2 = np.sum(r * r, axis=1)
        steps, distance, underdetermined = gauss_newton(r, J, problem.absolute_sigma, free[live])
        elapsed = time.perf_counter() - timer
        for i, row in enumerate(live):
            if optimizer == "lbfgs" and row in previous and not distance[i] < previous[row][4] and \
                    not chi2[i] <= previous[row][1] * (1 + 8 * np.finfo(np.float64).eps):
                # The line search found no point lower, or nearer the optimum: the row stays where it was.
                z_before, chi2_before, r_before, J_before, distance_before = previous[row]
                done[row] = Polished(z_before.copy(), float(chi2_before), r_before, J_before, iteration - 1,
                                     Status.STALLED, float(distance_before), histories[row])
                continue
            _record(histories[row], optimizer, elapsed, chi2[i], distance[i])
            # Within rounding: a Gauss-Newton step below the rounding of z, or a decrease of chi^2 it predicts
            # below the rounding of chi^2, which no line search on chi^2 can see (the finishing step takes it).
            predicted = -float(J[i].T @ r[i] @ steps[i])
            rounding = bool(np.all(np.isfinite(steps[i])) and (np.all(np.abs(steps[i]) <= ROUNDING * (1 + np.abs(z[i])))
                                                             or predicted <= ROUNDING * (1 + chi2[i])))
            status = None
            if not np.isfinite(chi2[i]):
                status = Status.NONFINITE
            elif distance[i] <= tolerance or rounding:
                # At the floor of an underdetermined valley the data locate no optimum: not one to prefer.
                status = Status.SINGULAR if underdetermined[i] else Status.CONVERGED
            elif not np.isfinite(distance[i]):
                status = Status.SINGULAR
            elif iteration == max_iterations:
                status = Status.MAX_ITERATIONS
            elif since_best[row] >= patience:
                status = Status.STALLED
            if status is not None:
                done[row] = Polished(z[i].copy(), float(chi2[i]), r[i], J[i], iteration, status, float(distance[i]),
                                     histories[row])
            best_distance[row], since_best[row] = ((distance[i], 0) if distance[i] < best_distance[row]
                                                   else (best_distance[row], since_best[row] + 1))
            previous[row] = (z[i], chi2[i], r[i], J[i], distance[i])
        if all(end is not None for end in done):
            break
        # Rows that have stopped take no step.
        value, gradient = np.zeros(len(Y)), np.zeros(Y.shape)
        value[live], gradient[live] = chi2, 2 * np.einsum("mnk,mn->mk", J, r)
        advance(value, gradient)
    return _gauss_newton_finish(problem, done, free, constrained, timer)


def _gauss_newton_finish(problem, done, free, constrained, timer):
    """One Gauss-Newton step from each converged row, kept where it lowers chi^2.

    L-BFGS stops once within ``tolerance`` of the optimum; chi^2 is nearly quadratic there, so
    one Gauss-Newton step lands on the optimum to rounding. That matters where the tolerance is
    not in standard errors: without degrees of freedom the optimum is the exact solution, which a
    user compares with scipy's to the last digits. A step is kept where it lowers chi^2, or, where chi^2
    changes by less than its rounding, brings the row nearer the optimum. Rows on a kink surface keep
    their point. A step kept is the last iterate of the row's history, stage ``gauss_newton``.
    """
    rows = [row for row, end in enumerate(done) if end.status is Status.CONVERGED and end.distance > 0
            and not np.any(constrained[row] >= 0)]
    if not rows:
        return done
    steps, _, _ = gauss_newton(np.stack([done[row].r for row in rows]), np.stack([done[row].J for row in rows]),
                            problem.absolute_sigma, free[rows])
    finite = np.all(np.isfinite(steps), axis=1)
    rows, steps = [row for row, ok in zip(rows, finite) if ok], steps[finite]
    if not rows:
        return done
    Z = np.stack([done[row].z for row in rows]) + steps
    r, J = problem.evaluate(Z)
    J = J * free[rows][:, None, :]
    _, distance, _ = gauss_newton(r, J, problem.absolute_sigma, free[rows])
    for i, row in enumerate(rows):
        chi2 = float(r[i] @ r[i])
        # Within a hair of the optimum chi^2 cannot tell the two points apart (its change is below its rounding):
        # there the nearer to the optimum by the Gauss-Newton distance is kept.
        if chi2 <= done[row].chi2 or (chi2 <= done[row].chi2 + problem.chi2_rounding(r[i])
                                      and distance[i] < done[row].distance):
            done[row] = dataclasses.replace(done[row], z=Z[i], chi2=chi2, r=r[i], J=J[i], distance=float(distance[i]))
            _record(done[row].history, "gauss_newton", time.perf_counter() - timer, chi2, distance[i])
    return done


def polish(problem, seeds, optimizer="lbfgs", max_iterations=None, tolerance=TOLERANCE, learning_rate=0.05):
    """`minimize` from every seed; a seed that stalls on a kink goes on by the active set (`minimum_on_kinks`).

    On more than `SCAN_POINTS` points the seeds are first polished on the scan's subset of them, to
    `COARSE_TOLERANCE`: that tells the basins apart, and all the points then locate the optimum of each
    basin whose chi^2 there lies within the 95 % threshold of the lowest (not with per-label copies beyond
    `SEPARABLE_POLISH` coordinates: a subset changes a label's own problem). Only a stall that could be the
    optimum or a reported local minimum is worth the active set: one within twice that threshold.
    """
    options = dict(optimizer=optimizer, max_iterations=max_iterations, learning_rate=learning_rate)
    # A subset of the points would leave a label of a few points with others, or none: a problem of its own.
    coarse = problem if problem.k > SEPARABLE_POLISH else problem.spread(SCAN_POINTS)
    if coarse is not problem:
        ends = minimize(coarse, seeds, tolerance=max(tolerance, COARSE_TOLERANCE), **options)
        lowest = min(end.chi2 for end in ends)
        kept = []
        for end in sorted(ends, key=lambda end: end.chi2):
            # Seeds that the subset took to one optimum (one chi^2, one point) are polished on all the points once.
            if end.chi2 - lowest <= threshold_95(coarse, lowest) and not any(
                    abs(end.chi2 - other.chi2) <= COARSE_TOLERANCE**2 + SAME_CHI2 * (1 + other.chi2)
                    and np.allclose(end.z, other.z, rtol=1e-6, atol=1e-6) for other in kept):
                kept.append(end)
        seeds = [end.z for end in kept]
    ends = minimize(problem, seeds, tolerance=tolerance, **options)
    finite = [end.chi2 for end in ends if np.isfinite(end.chi2)]
    if not finite:
        return ends
    lowest = min(finite)
    return [past_the_stall(problem, end, tolerance)
            if end.status is Status.STALLED and end.chi2 - lowest <= 2 * threshold_95(problem, lowest) else end
            for end in ends]


SEARCHED_POINTS = 10_000
"""Up to this many points a stall is searched past, here by Nelder-Mead, and in the profile's inner problem from a
scan and past the creases (``granjax.fit._profile``): chi^2 of many points near their onsets is creased all over,
each crease one point's share of chi^2, which falls as 1/n; beyond, each search costs kernel calls on every point
(benchmarks/crease_probe.py measures the intervals' ends with and without the searches, and the time)."""
STALL_SIMPLEX = 10.0
"""Nelder-Mead's first simplex spans this many conditional standard errors (1/|dr/dz_j|) along each coordinate."""
STALL_RESOLUTION = 1e-3
"""Nelder-Mead stops once its simplex lies within this many conditional standard errors: the polish that follows
locates the optimum to the tolerance."""
STALL_EVALUATIONS = 1000
"""Nelder-Mead's evaluations of chi^2 at most, one kernel call each."""


def past_the_stall(problem, end, tolerance, held=None):
    """A stalled end on the kink surface it stalled on (`minimum_on_kinks`, the coordinates ``held`` kept); else, up
    to `SEARCHED_POINTS` points and `SEPARABLE_POLISH` coordinates, taken on by scipy's Nelder-Mead in the free
    coordinates and polished again there: chi^2 of many points near their onsets is creased all over, and a descent
    along its gradient stops at each crease it meets, where a simplex, which uses no gradient, steps over it. The
    lower of that and ``end``."""
    on_kink = minimum_on_kinks(problem, end, tolerance, held)
    if on_kink is not None or len(problem.points) > SEARCHED_POINTS or problem.k > SEPARABLE_POLISH:
        return on_kink or end
    free = np.ones(problem.k, bool) if held is None else np.isnan(held)
    # In conditional standard errors (1/|dr/dz_j|) from the stall: the simplex needs only to reach the basin.
    column = np.sqrt(np.einsum("nk,nk->k", end.J, end.J))[free]
    unit = np.where(np.isfinite(column) & (column > 0), 1 / np.where(column > 0, column, 1.0), 0.1)

    def moved_by(u):
        z = end.z.copy()
        z[free] += u * unit
        return z

    def chi2(u):
        r, _ = problem.evaluate(moved_by(u)[None])
        return float(r[0] @ r[0]) if np.all(np.isfinite(r)) else np.inf

    with np.errstate(all="ignore"):
        found = scipy_minimize(chi2, np.zeros(free.sum()), method="Nelder-Mead", options=dict(
            initial_simplex=np.vstack([np.zeros(free.sum()), STALL_SIMPLEX * np.eye(free.sum())]),
            xatol=STALL_RESOLUTION, fatol=np.inf, maxfev=STALL_EVALUATIONS))
    if not found.fun < end.chi2:
        return end
    [moved] = minimize(problem, moved_by(found.x)[None], held=None if held is None else held[None], tolerance=tolerance)
    if moved.status is Status.STALLED:
        moved = minimum_on_kinks(problem, moved, tolerance, held) or moved
    return moved if moved.chi2 < end.chi2 else end


SEPARABLE_POLISH = 4
"""Beyond this many free coordinates (per-label copies), `minimize` moves its rows first by
`least_squares_polish`, as it does on more than `SCAN_POINTS` points."""


def least_squares_first(problem) -> bool:
    """Whether `minimize` moves its rows by `least_squares_polish` before its own loop (`SEPARABLE_POLISH`)."""
    return problem.k > SEPARABLE_POLISH or len(problem.points) > SCAN_POINTS


LEAST_SQUARES_EVALUATIONS = 200


def _history():
    """A row's error against time: per iterate, the seconds since its polish began, chi^2, the estimated distance
    to the optimum (NaN where not estimated) and the stage that took it (``least_squares``, or the optimizer)."""
    return {"seconds": [], "chi2": [], "distance": [], "stage": []}


def _record(history, stage, seconds, chi2, distance):
    for key, value in zip(("seconds", "chi2", "distance"), (seconds, chi2, distance)):
        history[key].append(float(value))
    history["stage"].append(stage)


def least_squares_polish(problem, seeds, held=None, constrained=None, evaluations=LEAST_SQUARES_EVALUATIONS,
                         histories=None):
    """The seeds moved by scipy's ``least_squares`` (trust-region reflective), the coordinates ``held`` (not NaN)
    kept at their values, and those ``constrained`` (>= 0) on their kink surface (`granjax.fit._kinks.on_surface`:
    a row on one is solved in the others, with the dense Jacobian through the surface, `_embedded`).

    Two cases have a cheaper route to the optimum than L-BFGS, whose line search evaluates the
    model on every point at each of its trial steps:
    - per-label copies: a point depends on the shared coordinates and its own label's copies only,
      so the compressed Jacobian (`granjax.fit._problem.jacobian`) is a sparse matrix with a few
      nonzeros per row; a trust-region step on it (LSMR) costs little beside a kernel call, where
      L-BFGS would take hundreds of steps in a thousand coordinates;
    - many points and few coordinates (beyond `SCAN_POINTS` points: the main polish from the
      subset's optima, and the profile's inner minima from warm starts): chi^2 is one smooth valley
      there, and the trust region's Gauss-Newton steps on the dense Jacobian converge in a few
      kernel calls.

    ``minimize`` then judges every seed as it does any other (kinks included), and stops at its first
    iteration where the seed is already at its optimum. Each evaluation that the trust region accepts as lower
    than the last goes into the row's ``histories`` (`_history`), stage ``least_squares``; with the distance to
    the optimum where the Jacobian is dense (a sparse one's distance is left to `minimize`).

    **Returns:** (Z, evaluated): the moved seeds, and per row (r, J) at its end (J dense) where the last
    evaluation was there, else None.
    """
    Z = np.array(seeds, np.float64, ndmin=2)
    m, k = Z.shape
    held = np.full((m, k), np.nan) if held is None else held
    constrained = np.full((m, k), -1, np.int32) if constrained is None else constrained
    Z = np.where(np.isnan(held), Z, held)
    n = len(problem.points)
    where = columns(problem.structure, problem.points.groups, n, np)
    ends = [None] * m
    timer = time.perf_counter()
    for row in range(m):
        surface = bool(np.any(constrained[row] >= 0))
        sparse = problem.k > SEPARABLE_POLISH and not surface
        free = np.isnan(held[row]) & (constrained[row] < 0)
        # Free coordinates renumbered; a held one's entries are dropped from the sparse Jacobian.
        index = np.full(k, -1)
        index[free] = np.arange(free.sum())
        kept = index[where] >= 0
        rows = np.broadcast_to(np.arange(n)[:, None], where.shape)[kept]
        evaluated = {}

        def at(x):
            key = x.tobytes()
            if key not in evaluated:
                z = Z[row].copy()
                z[free] = x
                evaluated.clear()
                if surface:
                    _, r, J = _embedded(problem, z[None], held[row][None], constrained[row][None])
                    evaluated[key] = (r, J)
                else:
                    evaluated[key] = problem.evaluate(z[None], dense=not sparse)
                if histories is not None:
                    r, J = evaluated[key]
                    chi2 = float(r[0] @ r[0])
                    history = histories[row]
                    # The trust region's rejected trials are not iterates: only a lower chi^2 is.
                    if np.isfinite(chi2) and not (history["chi2"] and chi2 >= history["chi2"][-1]):
                        distance = np.nan if sparse else gauss_newton(r, J * free, problem.absolute_sigma,
                                                                     free[None])[1][0]
                        _record(history, "least_squares", time.perf_counter() - timer, chi2, distance)
            return evaluated[key]

        def residuals(x):
            # A step to where r is not finite is rejected by the trust region, which shrinks.
            return at(x)[0][0]

        def jacobian(x):
            if not sparse:
                return at(x)[1][0][:, free]
            return csr_matrix((at(x)[1][0][kept], (rows, index[where][kept])), shape=(n, int(free.sum())))

        # A start on a bound (eps = 1 is z = +inf) is left to `minimize`'s own loop: the trust region needs finite x.
        if not free.any() or not np.all(np.isfinite(Z[row][free])) or not np.all(np.isfinite(at(Z[row][free])[0])):
            continue
        # Dense: tolerances at rounding, so that the seed leaves at its optimum for `minimize` to confirm in one
        # call. Sparse (per-label copies): scipy's defaults, and `minimize` goes on from there. Driven to rounding,
        # the trust region follows a label's copy into the valley beside a crease of its chi^2 (a point crossing
        # its onset) and stays there, where from its default stop L-BFGS reaches the deeper one.
        found = least_squares(residuals, Z[row][free], jac=jacobian, method="trf",
                              tr_solver="lsmr" if sparse else "exact", x_scale="jac", max_nfev=evaluations,
                              **({} if sparse else dict(ftol=ROUNDING, xtol=1e-10, gtol=ROUNDING)))
        Z[row][free] = found.x
        if surface:
            Z[row] = on_surface(problem.structure, Z[row], constrained[row], problem.points, np)
        elif not sparse and found.x.tobytes() in evaluated:
            r, J = evaluated[found.x.tobytes()]
            ends[row] = (r[0], J[0])
    return Z, ends


def threshold_95(problem, chi2):
    """The 95 % rise of chi^2 above ``chi2``; 0 with unit weights and no degrees of freedom, where it is undefined."""
    if not problem.absolute_sigma and len(problem.points) <= problem.k:
        return 0.0
    return delta_chi2_threshold(LEVELS["95%"], len(problem.points), chi2, problem.absolute_sigma, problem.k)


def minimum_on_kinks(problem, end, tolerance, held=None):
    """The active-set step at a stalled end: chi^2 minimised on the kink surface it stalled on, and tested there;
    the coordinates ``held`` (not NaN; a profile's inner problem) kept at their values.

    **Returns:** a `Polished`, CONVERGED with ``kink`` True, or None where there is no point at its onset or no
    surface passes the test of its multipliers (module docstring).
    """
    free = np.ones(problem.k, bool) if held is None else np.isnan(held)
    active = at_onset(problem, end.z, free=free)
    z = end.z.copy()
    # Each step adds a coordinate or drops one: a bound on the steps, not a tolerance.
    for _ in range(2 * problem.k + 1):
        if not active:
            return None
        constrained = np.full((1, problem.k), -1, np.int32)
        for j, i in active.items():
            constrained[0, j] = i
        [on] = minimize(problem, z[None], held=None if held is None else held[None], constrained=constrained,
                        tolerance=tolerance)
        if not np.isfinite(on.chi2):
            return None
        z = on.z
        # Stalled on the surface at a further kink (another point at its onset along a coordinate still free):
        # that constraint blocks the step, and joins the active set.
        blocking = {j: i for j, i in at_onset(problem, z, free=free).items() if j not in active} \
            if on.status is Status.STALLED else {}
        if blocking:
            active = {**active, **blocking}
            continue
        wrong = _wrong_multipliers(problem, z, active, tolerance)
        if not wrong:
            # Confirmed without the surface too: no point a hair away in any free coordinate is lower.
            hair = np.diag(1e-8 * (1 + np.abs(z)))[free]
            r, J = problem.evaluate(np.concatenate([z[None], z + hair, z - hair]))
            chi2 = np.sum(r * r, axis=1)
            if np.all(chi2[1:] >= chi2[0] - SAME_CHI2 * (1 + chi2[0])) and \
                    chi2[0] <= end.chi2 + SAME_CHI2 * (1 + end.chi2):
                # The history goes on along the surface, so that the figure of the error shows the kink's stage too.
                after = (end.history.get("seconds") or [0.0])[-1]
                history = {key: end.history.get(key, []) + [after + value if key == "seconds" else value
                                                            for value in on.history[key]] for key in on.history}
                return Polished(z, float(chi2[0]), r[0], J[0], end.iterations + on.iterations, Status.CONVERGED,
                                0.0, history, kink=True)
            return None
        active = {j: i for j, i in active.items() if j not in wrong}
    return None


def _wrong_multipliers(problem, z, active, tolerance):
    """The active coordinates along which chi^2 falls on one side of the kink: their multipliers have the wrong sign.

    The slopes 2 r^T dr/dz_j a hair into each side, from the kernel's Jacobian there. A slope that would
    move the optimum by less than ``tolerance`` standard errors counts as zero.
    """
    wrong, coordinates = [], list(active)
    # Each coordinate a hair up and a hair down, every one in a single kernel call.
    hairs = np.zeros((len(coordinates), problem.k))
    hairs[np.arange(len(coordinates)), coordinates] = 1e-7 * (1 + np.abs(z[coordinates]))
    r, J = problem.evaluate(np.concatenate([z + hairs, z - hairs]))
    for i, j in enumerate(coordinates):
        up, down = i, len(coordinates) + i
        slopes = 2 * np.array([r[up] @ J[up, :, j], r[down] @ J[down, :, j]])
        allowed = 2 * tolerance * np.sqrt(max(J[up, :, j] @ J[up, :, j], J[down, :, j] @ J[down, :, j]))
        # Into the clamped side the slope must rise; into the other, chi^2 must rise as z_j falls.
        if slopes[0] < -allowed or -slopes[1] < -allowed or not np.all(np.isfinite(slopes)):
            wrong.append(j)
    return wrong
