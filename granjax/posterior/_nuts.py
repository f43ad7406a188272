"""NUTS with Stan's window adaptation (blackjax), K chains under vmap, and the chains' diagnostics.

Each chain is blackjax's NUTS (multinomial, iterative; Hoffman & Gelman 2014, Betancourt 2017)
with a dense mass matrix, warmed up by one call of `blackjax.window_adaptation` (Stan's
schedule: a fast window of dual averaging of the step size, slow windows of doubling length
that estimate the covariance, a final fast window), then run for the draws with the step size
and inverse mass matrix it returns.

The chains are `jax.vmap` of that whole run, so each chain adapts on its own, as Stan's chains
do: they share nothing but the way their starts were drawn, which is what lets R-hat tell
chains that have not met from chains that have. (blackjax's pooled multi-chain adaptation
exists only for its experimental low-rank metric.)

The diagnostics are blackjax's (`blackjax.diagnostics`, Vehtari et al. 2021, "Rank-normalization,
folding, and localization", Bayesian Analysis 16, 667), of the draws in natural units: the
rank-normalised split R-hat (the larger of the bulk's and the folded draws') and the bulk
effective sample size.

Warm-up, draws and diagnostics are one compiled program: its size, and so its compile time,
is that of two NUTS kernels. Progress comes from a host callback at each step (with no
argument, so that under vmap it fires once per step, not once per chain).

blackjax is imported when a sampler is built, so that `granjax` and `granjax.fit` never import it.
"""

from __future__ import annotations

import contextlib
import itertools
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


class Chains(NamedTuple):
    """The draws after warm-up and what the sampler did, per chain (first axis) and draw (second); R-hat and
    ESS per parameter. ``theta`` holds the draws ``z`` in natural units, the numbers the diagnostics are of."""

    z: np.ndarray
    log_density: np.ndarray
    divergent: np.ndarray
    integration_steps: np.ndarray
    acceptance: np.ndarray
    theta: np.ndarray
    step_size: np.ndarray
    inverse_mass_matrix: np.ndarray
    rhat: np.ndarray
    ess: np.ndarray
    timings: dict


def _blackjax():
    try:
        import blackjax
        import blackjax.diagnostics
    except ImportError:  # the optional extra
        raise ModuleNotFoundError("granjax.posterior samples with blackjax, which is not installed: "
                                  "pip install 'granjax[bayes]' (or pip install blackjax)") from None
    return blackjax


_PROGRAMS = {}
_LISTENER = [None]
"""What the host callback of the program running now calls at each step: `run` sets it."""


def _on_step():
    if _LISTENER[0] is not None:
        _LISTENER[0]()


def _program(density, keys, starts, target, points, warmup, samples):
    """The compiled program for these shapes and lengths, built once per density key.

    Densities of equal keys are equal functions of z and the points (`LogDensity`), so the
    first one's program serves them all: the points and the target acceptance are arguments.
    """
    key = (density.key, starts.shape, len(points.N), len(points.groups), warmup, samples)
    try:
        if key not in _PROGRAMS:
            _PROGRAMS[key] = _build(density, keys, starts, target, points, warmup, samples)
        return _PROGRAMS[key]
    except TypeError:  # a prior that cannot be hashed: a program for this density alone
        return _build(density, keys, starts, target, points, warmup, samples)


def _build(density, keys, starts, target, points, warmup, samples):
    blackjax = _blackjax()

    def tick(*_):
        jax.debug.callback(_on_step)

    def program(keys, starts, target, points):
        def logdensity(z):
            return density(z, points)

        def one_chain(key, start):
            warmup_key, sample_key = jax.random.split(key)
            adaptation = blackjax.window_adaptation(blackjax.nuts, logdensity, is_mass_matrix_diagonal=False,
                                                    target_acceptance_rate=target, adaptation_info_fn=tick,
                                                    max_num_doublings=MAX_DOUBLINGS)
            if warmup:
                (state, parameters), _ = adaptation.run(warmup_key, start, warmup)
            else:  # Stan's and blackjax's starting values, unadapted (blackjax's schedule needs a step)
                state = blackjax.nuts.init(start, logdensity)
                parameters = {"step_size": jnp.asarray(1.0), "inverse_mass_matrix": jnp.eye(len(start)),
                              "max_num_doublings": MAX_DOUBLINGS}

            def record(state, info):
                tick()
                return (state.position, state.logdensity, info.is_divergent, info.num_integration_steps,
                        info.acceptance_rate)

            _, trace = blackjax.util.run_inference_algorithm(sample_key, blackjax.nuts(logdensity, **parameters),
                                                             samples, initial_state=state, transform=record)
            return trace, parameters["step_size"], parameters["inverse_mass_matrix"]

        trace, step_size, inverse_mass_matrix = jax.vmap(one_chain)(keys, starts)
        theta = jnp.stack([transform.to_natural(trace[0][:, :, j], jnp)
                           for j, transform in enumerate(density.problem.transforms)], axis=-1)
        return (trace, theta, step_size, inverse_mass_matrix, blackjax.diagnostics.rhat(theta),
                blackjax.diagnostics.ess_bulk(theta))

    with _blackjax_promotion():
        return jax.jit(program).lower(keys, starts, target, points).compile()


@contextlib.contextmanager
def _blackjax_promotion():
    """blackjax mixes Python numbers with integer and boolean arrays and broadcasts ranks: it is traced under
    JAX's standard promotion whatever the caller's (granjax's own code passes strict promotion too)."""
    with jax.numpy_dtype_promotion("standard"), jax.numpy_rank_promotion("allow"):
        yield


def run(density, starts, samples: int, warmup: int, seed: int, progress=None,
        target_acceptance: float = TARGET_ACCEPTANCE) -> Chains:
    """Warm up and sample ``len(starts)`` chains of NUTS on ``density`` from ``starts`` (z, one row per chain).

    **Arguments:** a `LogDensity`; ``starts``, (chains, k) in z; draws per chain after warm-up;
    warm-up steps; the seed; ``progress(done, warmup, total)``, called with the steps done
    once the program is compiled (0), then at each tenth of the warm-up and of the draws (or
    None); the dual averaging's target acceptance.

    **Returns:** `Chains` (NumPy arrays), the draws in z.
    """
    starts = jnp.asarray(starts, jnp.float64)
    points = density.problem.points
    keys = jax.random.split(jax.random.key(seed), len(starts))
    target = jnp.asarray(target_acceptance, jnp.float64)
    timer = time.perf_counter()
    program = _program(density, keys, starts, target, points, warmup, samples)
    timings = {"compile": time.perf_counter() - timer}
    total = warmup + samples
    marks = {round(warmup * j / 10) for j in range(1, 11)} | {warmup + round(samples * j / 10) for j in range(1, 11)}
    report = progress or (lambda *_: None)
    report(0, warmup, total)
    done, ended = itertools.count(1), {}

    def on_step():
        step = next(done)
        if step == warmup:
            ended["warmup"] = time.perf_counter()
        if step in marks:
            report(step, warmup, total)

    _LISTENER[0] = on_step
    timer = time.perf_counter()
    try:
        trace, theta, step_size, inverse_mass_matrix, rhat, ess = jax.device_get(program(keys, starts, target,
                                                                                         points))
    finally:
        _LISTENER[0] = None
    timings["warmup"] = ended.get("warmup", timer) - timer
    timings["sampling"] = time.perf_counter() - timer - timings["warmup"]
    return Chains(*trace, theta, step_size, inverse_mass_matrix, np.atleast_1d(rhat), np.atleast_1d(ess), timings)
