"""NUTS with Stan's window adaptation (blackjax), K chains under vmap.

Each chain is blackjax's NUTS (multinomial, iterative; Hoffman & Gelman 2014, Betancourt 2017)
with a dense mass matrix, warmed up by one call of `blackjax.window_adaptation` (Stan's
schedule: a fast window of dual averaging of the step size, slow windows of doubling length
that estimate the covariance, a final fast window), then run for the draws with the step size
and inverse mass matrix it returns.

The chains are `jax.vmap` of that whole run, so each chain adapts on its own, as Stan's chains
do: they share nothing but the way their starts were drawn, which is what lets R-hat tell
chains that have not met from chains that have. (blackjax's pooled multi-chain adaptation
exists only for its experimental low-rank metric.)

Warm-up and draws are two compiled programs; the draws are made in `PARTS` calls of theirs,
each followed by a progress report, and the warm-up, one call, reports at its end. No program
calls back to the host: JAX keeps a program with a host callback out of its persistent
compilation cache, which is what spares a second run the compilation.

blackjax is imported when a sampler is built, so that `granjax` and `granjax.fit` never import it.
"""

from __future__ import annotations

import contextlib
import time
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["MAX_DOUBLINGS", "TARGET_ACCEPTANCE", "Chains", "run"]

TARGET_ACCEPTANCE = 0.8
"""The dual averaging's target mean acceptance by default (Stan's ``adapt_delta``). Raising it (0.9, 0.95)
gives smaller steps and fewer divergent transitions where the density has kinks or narrow necks; it is an
argument of the compiled program, so changing it compiles nothing new."""
MAX_DOUBLINGS = 10
"""NUTS doubles a trajectory at most this often (at most 1023 leapfrog steps per draw)."""
PARTS = 10
"""The draws are made in (at most) this many calls of one compiled program, each followed by a progress report."""


class Chains(NamedTuple):
    """The draws after warm-up (in the density's coordinates) and what the sampler did, per chain (first axis) and
    draw (second)."""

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


_PROGRAMS = {}


def _compiled(name, density, build, *arguments, static=()):
    """``build()``'s program, compiled for these arguments' shapes, once per density key, ``name`` and ``static``.

    Densities of equal keys are equal functions of z and the points (`LogDensity`), so the
    first one's program serves them all: the points and the target acceptance are arguments.
    """
    shapes = tuple((x.shape, str(x.dtype)) for x in jax.tree_util.tree_leaves(arguments))
    key = (name, density.key, shapes, static)
    try:
        if key not in _PROGRAMS:
            _PROGRAMS[key] = _compile(build, arguments)
        return _PROGRAMS[key]
    except TypeError:  # a prior that cannot be hashed: a program for this density alone
        return _compile(build, arguments)


def _compile(build, arguments):
    with _blackjax_promotion():
        return jax.jit(build()).lower(*arguments).compile()


@contextlib.contextmanager
def _blackjax_promotion():
    """blackjax mixes Python numbers with integer and boolean arrays and broadcasts ranks: it is traced under
    JAX's standard promotion whatever the caller's (granjax's own code passes strict promotion too)."""
    with jax.numpy_dtype_promotion("standard"), jax.numpy_rank_promotion("allow"):
        yield


def _warmup_program(density, warmup):
    """(keys, starts, target, points) -> each chain's state after warm-up, step size and inverse mass matrix."""
    blackjax = _blackjax()

    def program(keys, starts, target, points):
        def one_chain(key, start):
            logdensity = lambda w: density(w, points)  # noqa: E731
            if not warmup:  # Stan's and blackjax's starting values, unadapted (blackjax's schedule needs a step)
                return blackjax.nuts.init(start, logdensity), jnp.asarray(1.0), jnp.eye(len(start))
            adaptation = blackjax.window_adaptation(blackjax.nuts, logdensity, is_mass_matrix_diagonal=False,
                                                    target_acceptance_rate=target, max_num_doublings=MAX_DOUBLINGS,
                                                    adaptation_info_fn=lambda *_: None)
            (state, parameters), _ = adaptation.run(key, start, warmup)
            return state, parameters["step_size"], parameters["inverse_mass_matrix"]

        return jax.vmap(one_chain)(keys, starts)

    return program


def _sampling_program(density, steps):
    """(keys, states, step sizes, inverse mass matrices, points) -> ``steps`` draws of each chain: its last
    state, and per draw z, ln p, whether it diverged, its leapfrog steps and its acceptance."""
    blackjax = _blackjax()

    def program(keys, states, step_size, inverse_mass_matrix, points):
        def one_chain(key, state, step_size, inverse_mass_matrix):
            kernel = blackjax.nuts(lambda w: density(w, points), step_size, inverse_mass_matrix,
                                   max_num_doublings=MAX_DOUBLINGS)

            def record(state, info):
                return (state.position, state.logdensity, info.is_divergent, info.num_integration_steps,
                        info.acceptance_rate)

            return blackjax.util.run_inference_algorithm(key, kernel, steps, initial_state=state, transform=record)

        return jax.vmap(one_chain)(keys, states, step_size, inverse_mass_matrix)

    return program


def run(density, starts, samples: int, warmup: int, seed: int, progress=None,
        target_acceptance: float = TARGET_ACCEPTANCE) -> Chains:
    """Warm up and sample ``len(starts)`` chains of NUTS on ``density`` from ``starts`` (w, one row per chain).

    **Arguments:** a `LogDensity`; ``starts``, (chains, k) in w; draws per chain after warm-up;
    warm-up steps; the seed; ``progress(done, warmup, total)``, called with the steps done
    once the programs are compiled (0), after the warm-up, and at each tenth of the draws (or
    None); the dual averaging's target acceptance.

    **Returns:** `Chains` (NumPy arrays), the draws in w.
    """
    # The keys' first split compiles too, in a new process: it is timed with the programs.
    timer = time.perf_counter()
    starts = jnp.asarray(starts, jnp.float64)
    points = density.problem.points
    warmup_key, sampling_key = jax.random.split(jax.random.key(seed))
    keys = jax.random.split(warmup_key, len(starts))
    target = jnp.asarray(target_acceptance, jnp.float64)
    steps = -(-samples // PARTS)
    warm = _compiled("warmup", density, lambda: _warmup_program(density, warmup), keys, starts, target, points,
                     static=warmup)
    states, step_size, inverse_mass_matrix = warm.out_info
    draw = _compiled("sampling", density, lambda: _sampling_program(density, steps), keys, states, step_size,
                     inverse_mass_matrix, points, static=steps)
    timings = {"compile": time.perf_counter() - timer}
    report = progress or (lambda *_: None)
    report(0, warmup, warmup + samples)
    timer = time.perf_counter()
    states, step_size, inverse_mass_matrix = jax.block_until_ready(warm(keys, starts, target, points))
    timings["warmup"] = time.perf_counter() - timer
    if warmup:
        report(warmup, warmup, warmup + samples)
    timer, parts = time.perf_counter(), []
    for part in range(-(-samples // steps)):
        states, trace = draw(jax.random.split(jax.random.fold_in(sampling_key, part), len(starts)), states,
                             step_size, inverse_mass_matrix, points)
        parts.append(jax.device_get(trace))
        report(warmup + min(samples, (part + 1) * steps), warmup, warmup + samples)
    timings["sampling"] = time.perf_counter() - timer
    trace = (np.concatenate([part[j] for part in parts], axis=1)[:, :samples] for j in range(len(parts[0])))
    return Chains(*trace, np.asarray(step_size), np.asarray(inverse_mass_matrix), timings)
