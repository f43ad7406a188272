"""NUTS with Stan's window adaptation, K chains under vmap, run in compiled chunks of steps.

The sampler is blackjax's NUTS (multinomial, iterative; Hoffman & Gelman 2014, Betancourt 2017)
with a dense mass matrix, tuned by Stan's warm-up as blackjax's `window_adaptation` does it:
a fast window of dual averaging of the step size (target acceptance 0.8), slow windows of
doubling length that estimate the posterior covariance (Welford, regularised) and restart the
dual averaging, a final fast window; the step size after warm-up is the dual average. The
pieces are blackjax's own (`build_schedule`, `dual_averaging_adaptation`,
`mass_matrix_adaptation`); they are assembled here so that warm-up and sampling are one and
the same compiled program, run chunk after chunk: one compilation instead of two (it is most
of a cold run's time), and a progress report after every chunk. Each chain adapts its own
step size and mass matrix.

A step's random key is folded from the seed, the chain and the step's index, so the draws do
not depend on the chunking, and the same seed gives the same draws to the last digit.

blackjax is imported when a sampler is first built, so that `granjax` and `granjax.fit` never
import it.
"""

from __future__ import annotations

import contextlib
import time
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["CHUNK", "MAX_DOUBLINGS", "TARGET_ACCEPTANCE", "Chains", "prepare", "run"]

CHUNK = 100
"""Steps per call of the compiled program: the progress report's grain."""
TARGET_ACCEPTANCE = 0.8
"""The dual averaging's target mean acceptance by default (Stan's ``adapt_delta``). Raising it (0.9, 0.95)
gives smaller steps and fewer divergent transitions where the density has kinks or narrow necks; it is an
argument of the compiled program, so changing it compiles nothing new."""
MAX_DOUBLINGS = 10
"""NUTS doubles a trajectory at most this often (at most 1023 leapfrog steps per draw)."""
INITIAL_STEP_SIZE = 1.0
"""Where the dual averaging starts (blackjax's default; the first fast window corrects it)."""


class Chains(NamedTuple):
    """The draws after warm-up and what the sampler did, per chain (first axis) and draw (second)."""

    z: np.ndarray
    log_density: np.ndarray
    divergent: np.ndarray
    integration_steps: np.ndarray
    acceptance: np.ndarray
    step_size: np.ndarray
    inverse_mass_matrix: np.ndarray
    timings: dict


def _blackjax():
    try:
        import blackjax
    except ImportError:  # the optional extra
        raise ModuleNotFoundError("granjax.posterior samples with blackjax, which is not installed: "
                                  "pip install 'granjax[bayes]' (or pip install blackjax)") from None
    return blackjax


def schedule(warmup: int, samples: int):
    """Per step, padded to whole chunks: (stage, window end, adapting, last warm-up step), as arrays.

    Stage 0 adapts the step size only, stage 1 also accumulates the covariance; at a window's
    end the mass matrix is renewed. After warm-up nothing adapts.
    """
    from blackjax.adaptation.window_adaptation import build_schedule

    total = -(-(warmup + samples) // CHUNK) * CHUNK
    stage, window_end = np.zeros(total, np.int32), np.zeros(total, bool)
    if warmup:
        with _blackjax_promotion():
            plan = np.array(build_schedule(warmup), dtype=np.int64).reshape(-1, 2)
        stage[:warmup], window_end[:warmup] = plan[:, 0], plan[:, 1].astype(bool)
    steps = np.arange(total)
    return stage, window_end, steps < warmup, steps == warmup - 1


@contextlib.contextmanager
def _blackjax_promotion():
    """blackjax mixes Python numbers with integer and boolean arrays and broadcasts ranks: it runs under JAX's
    standard promotion whatever the caller's (granjax's own code passes strict promotion too)."""
    with jax.numpy_dtype_promotion("standard"), jax.numpy_rank_promotion("allow"):
        yield


class _Adaptation(NamedTuple):
    step_size_state: tuple
    mass_matrix_state: tuple
    step_size: jax.Array
    inverse_mass_matrix: jax.Array


_PROGRAMS = {}


def _program(density, chains: int, k: int, n: int, groups: int):
    """The compiled chunk of CHUNK steps for every chain, built once per density key and shapes.

    Densities of equal keys are equal functions of z and the points (`LogDensity`), so the
    first one's program serves them all.
    """
    key = (density.key, chains, k, n, groups)
    try:
        if key not in _PROGRAMS:
            _PROGRAMS[key] = _build(density, chains, k, n, groups)
        return _PROGRAMS[key]
    except TypeError:  # a prior that cannot be hashed: a program for this density alone
        return _build(density, chains, k, n, groups)


def _build(density, chains, k, n, groups):
    blackjax = _blackjax()
    from blackjax.adaptation.mass_matrix import mass_matrix_adaptation
    from blackjax.adaptation.step_size import dual_averaging_adaptation

    da_init, _, da_final = dual_averaging_adaptation(TARGET_ACCEPTANCE)  # init and final do not use the target
    mm_init, mm_update, mm_final = mass_matrix_adaptation(False)

    def fresh_adaptation():
        return _Adaptation(da_init(INITIAL_STEP_SIZE), mm_init(k), jnp.asarray(INITIAL_STEP_SIZE), jnp.eye(k))

    def adapt(old, stage, window_end, last, position, acceptance, da_update):
        step_size_state = da_update(old.step_size_state, acceptance)
        mass_matrix_state = jax.lax.cond(stage == 1, lambda state: mm_update(state, position), lambda state: state,
                                         old.mass_matrix_state)

        def renew(step_size_state, mass_matrix_state):
            # The end of a slow window: the covariance so far becomes the mass matrix, the dual
            # averaging restarts from its average.
            return da_init(da_final(step_size_state)), mm_final(mass_matrix_state)

        step_size_state, mass_matrix_state = jax.lax.cond(window_end, renew, lambda *states: states,
                                                          step_size_state, mass_matrix_state)
        step_size = jnp.where(last, da_final(step_size_state), jnp.exp(step_size_state.log_step_size))
        return _Adaptation(step_size_state, mass_matrix_state, step_size, mass_matrix_state.inverse_mass_matrix)

    def chunk(position, log_density, gradient, adaptation, fresh, target, key, steps, stage, window_end, adapting,
              last, points):
        _, da_update, _ = dual_averaging_adaptation(target)

        def logdensity(z):
            return density(z, points)

        def one_chain(chain, position, log_density, gradient, adaptation):
            # A fresh chain's density and gradient come from the host (`LogDensity.on_host_with_gradient`).
            state = blackjax.mcmc.hmc.HMCState(position, log_density, gradient)
            adaptation = jax.lax.cond(fresh, fresh_adaptation, lambda: adaptation)
            chain_key = jax.random.fold_in(key, chain)

            def step(carry, schedule):
                state, adaptation = carry
                index, stage, window_end, adapting, last = schedule
                kernel = blackjax.nuts(logdensity, adaptation.step_size, adaptation.inverse_mass_matrix,
                                       max_num_doublings=MAX_DOUBLINGS)
                state, info = kernel.step(jax.random.fold_in(chain_key, index), state)
                updated = adapt(adaptation, stage, window_end, last, state.position, info.acceptance_rate,
                                da_update)
                adaptation = jax.tree_util.tree_map(lambda new, old: jnp.where(adapting, new, old), updated,
                                                    adaptation)
                return (state, adaptation), (state.position, state.logdensity, info.is_divergent,
                                             info.num_integration_steps, info.acceptance_rate)

            (state, adaptation), trace = jax.lax.scan(step, (state, adaptation),
                                                      (steps, stage, window_end, adapting, last))
            return (state.position, state.logdensity, state.logdensity_grad, adaptation), trace

        return jax.vmap(one_chain)(jnp.arange(chains), position, log_density, gradient, adaptation)

    vector = jax.ShapeDtypeStruct((n,), jnp.float64)
    from granjax.fit import Points

    points = Points(vector, vector, vector, vector, (jax.ShapeDtypeStruct((n,), jnp.int32),) * groups)
    adaptation = jax.tree_util.tree_map(lambda shape: jax.ShapeDtypeStruct(shape.shape, shape.dtype), jax.eval_shape(
        lambda: jax.vmap(lambda _: fresh_adaptation())(jnp.arange(chains))))
    arguments = (
        jax.ShapeDtypeStruct((chains, k), jnp.float64), jax.ShapeDtypeStruct((chains,), jnp.float64),
        jax.ShapeDtypeStruct((chains, k), jnp.float64), adaptation, jax.ShapeDtypeStruct((), jnp.bool_),
        jax.ShapeDtypeStruct((), jnp.float64),
        jax.ShapeDtypeStruct((2,), jnp.uint32),
        jax.ShapeDtypeStruct((CHUNK,), jnp.int32), jax.ShapeDtypeStruct((CHUNK,), jnp.int32),
        *(jax.ShapeDtypeStruct((CHUNK,), jnp.bool_),) * 3, points,
    )
    with _blackjax_promotion():
        return jax.jit(chunk).lower(*arguments).compile(), adaptation


def prepare(density, chains: int = 4) -> None:
    """Compile the sampler of ``density`` for ``chains`` chains ahead of `run` (in a thread, say, beside other work).

    **Arguments:** a `LogDensity`; the number of chains.
    """
    points = density.problem.points
    _program(density, chains, density.problem.k, len(points), len(points.groups))


def run(density, starts, samples: int, warmup: int, seed: int, progress=None,
        target_acceptance: float = TARGET_ACCEPTANCE) -> Chains:
    """Warm up and sample ``len(starts)`` chains of NUTS on ``density`` from ``starts`` (z, one row per chain).

    **Arguments:** a `LogDensity`; ``starts``, (chains, k) in z; draws per chain after warm-up;
    warm-up steps; the seed; ``progress(done, warmup, total)``, called with the steps done
    once the program is compiled (0) and after each chunk (or None); the dual averaging's target
    acceptance.

    **Returns:** `Chains` (NumPy arrays), the draws in z.
    """
    starts = np.asarray(starts, np.float64)
    chains, k = starts.shape
    points = density.problem.points
    timer = time.perf_counter()
    program, adaptation_shapes = _program(density, chains, k, len(points), len(points.groups))
    timings = {"compile": time.perf_counter() - timer}
    if progress is not None:
        progress(0, warmup, warmup + samples)
    stage, window_end, adapting, last = schedule(warmup, samples)
    total = warmup + samples
    key = np.asarray(jax.random.key_data(jax.random.key(seed)), np.uint32)
    value, gradient = density.on_host_with_gradient(starts)
    if not np.all(np.isfinite(value)):
        from ._prior import PosteriorError

        raise PosteriorError("the posterior density or its gradient is not finite at every start")
    state = (starts, value, gradient,
             jax.tree_util.tree_map(lambda shape: np.zeros(shape.shape, shape.dtype), adaptation_shapes))
    steps = np.arange(len(stage), dtype=np.int32)
    traces = []
    timings["warmup"] = timings["sampling"] = 0.0
    for start in range(0, len(stage), CHUNK):
        window = slice(start, start + CHUNK)
        timer = time.perf_counter()
        state, trace = program(*state, np.bool_(start == 0), np.float64(target_acceptance), key, steps[window],
                               stage[window], window_end[window], adapting[window], last[window], points)
        trace = jax.device_get(trace)
        seconds = time.perf_counter() - timer
        timings["warmup" if start + CHUNK <= warmup else "sampling"] += seconds
        traces.append(trace)
        if progress is not None:
            progress(min(start + CHUNK, total), warmup, total)
    position, log_density, divergent, integration, acceptance = (
        np.concatenate([trace[j] for trace in traces], axis=1)[:, warmup:total] for j in range(5))
    adaptation = jax.device_get(state[3])
    return Chains(position, log_density, divergent, integration, acceptance, np.asarray(adaptation.step_size),
                  np.asarray(adaptation.inverse_mass_matrix), timings)
