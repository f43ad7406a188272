"""`sample`: data -> problem -> log density -> starting points -> NUTS -> `Posterior`."""

from __future__ import annotations

import sys
import time

import jax
import numpy as np

from ..data import as_data
from ..fit import BARNOCKI_DAVIS, Problem
from ._density import log_density
from ._nuts import TARGET_ACCEPTANCE, run
from ._prior import PosteriorError
from ._result import from_chains

__all__ = ["CHAINS", "SAMPLES", "STARTS_SCANNED", "WARMUP", "sample"]

SAMPLES = 1000
"""Draws per chain after warm-up, by default: with `CHAINS` chains, enough for an ESS above 2000 for every
parameter of the bundled data set (benchmarks/posterior_speed.py measures it)."""
CHAINS = 4
WARMUP = 500
"""Warm-up steps per chain (Stan's windows: 75 fast, slow windows of 25, 50, 100 and 200 steps, 50 fast)."""
STARTS_SCANNED = 1024
"""Candidate starting points drawn over the fit's scan ranges; each chain starts at the best of its share."""


def sample(data, priors=None, samples: int = SAMPLES, chains: int = CHAINS, warmup: int = WARMUP, seed: int = 0,
           progress=True, *, model=BARNOCKI_DAVIS, fix=None, per=None,
           target_acceptance: float = TARGET_ACCEPTANCE, columns=None, units=None, ignore=None):
    """Draw from the posterior of the model's parameters given stress-ratio data, by NUTS.

    The posterior is p(theta | data) proportional to exp(-chi^2/2) times the prior, with chi^2
    the fit's (`granjax.fit.Problem`), and sampled where each prior's support is the real line, with
    the Jacobian of the transform (`granjax.posterior.log_density`). ``chains`` chains run
    under vmap, each from the best of its share of `STARTS_SCANNED` points drawn at random
    over the fit's scan ranges, each with its own Stan window adaptation (blackjax's) for
    ``warmup`` steps. The same ``seed`` gives the same draws to the last digit.

    Runs in float64 and refuses to run without it, as the fit does.

    **Arguments:**
    - ``data``: data with ``mu_err``, as `granjax.fit.fit` takes them, or a `granjax.fit.Problem`
      (``model``, ``fix`` and ``per`` are then its own).
    - ``priors``: {name: prior} by model parameter or free parameter name; default
      `granjax.posterior.DEFAULT_PRIORS` (eps uniform on (0, 1), ln a uniform on
      [ln 1e-3, ln 1e3]); see `granjax.posterior.resolve`.
    - ``samples``: draws per chain after warm-up (at least 4); ``chains``: at least 2;
      ``warmup``: warm-up steps per chain; ``seed``: an integer.
    - ``progress``: True to report on stderr once the sampler is compiled, after the warm-up
      and at each tenth of the draws, False for silence, or a function
      ``progress(done, warmup, total)`` of the steps done, called at the same points.
    - ``model``, ``fix``, ``per``: the closure, the parameters held fixed and those fitted per
      label, as for `granjax.fit.fit`.
    - ``columns``, ``units``, ``ignore``: for data from a file or a data frame, as `granjax.data.load`
      takes them.
    - ``target_acceptance``: the step size adaptation's target mean acceptance, in (0, 1)
      (default 0.8, Stan's); 0.9 to 0.95 where divergent transitions are reported.

    **Returns:** a `Posterior`; ``posterior.status`` says whether the chains mixed.

    **Raises:** `PosteriorError` for data without ``mu_err``, bad settings or priors, float64
    off, or a density that is nowhere finite among the candidate starts; `granjax.fit.FitError`
    for bad ``fix`` or ``per``; `granjax.data.DataError` for bad data, TypeError for data of
    another kind; ModuleNotFoundError without blackjax or ArviZ.
    """
    if not jax.config.jax_enable_x64:
        raise PosteriorError("granjax.posterior needs float64: call jax.config.update('jax_enable_x64', True) "
                             "before any JAX computation")
    samples, chains, warmup, seed = _settings(samples, chains, warmup, seed)
    number = isinstance(target_acceptance, (int, float, np.integer, np.floating))
    if isinstance(target_acceptance, bool) or not number or not 0 < target_acceptance < 1:
        raise PosteriorError(f"target_acceptance must lie in (0, 1), not {target_acceptance!r}")
    if not (isinstance(progress, bool) or callable(progress)):
        raise PosteriorError(f"progress must be True, False or a function progress(done, warmup, total), not "
                             f"{progress!r}")
    problem = data if isinstance(data, Problem) else Problem(as_data(data, columns=columns, units=units,
                                                                       ignore=ignore), model=model, fix=fix, per=per)
    problem.require_free()
    density = log_density(problem, priors)
    timer = time.perf_counter()
    starts = _starts(density, chains, np.random.default_rng(seed))
    timings = {"starts": time.perf_counter() - timer}
    report = _printer(chains, samples) if progress is True else progress or None
    drawn = run(density, starts, samples, warmup, seed, report, float(target_acceptance))
    # The draws in the fit's coordinates, where its kernel and curves take them.
    drawn = drawn._replace(z=density.fitted(drawn.z))
    timings.update(drawn.timings)
    return from_chains(problem, drawn, density.priors, seed=seed, samples=samples, warmup=warmup, timings=timings,
                 target_acceptance=float(target_acceptance))


def _settings(samples, chains, warmup, seed):
    checked = []
    # Two chains at least: the split R-hat that says whether they mixed compares chains (ArviZ refuses one).
    for name, value, least in (("samples", samples, 4), ("chains", chains, 2), ("warmup", warmup, 0)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < least:
            raise PosteriorError(f"{name} must be an integer >= {least}, not {value!r}")
        checked.append(int(value))
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= seed < 2**63:
        raise PosteriorError(f"seed must be an integer in [0, 2^63), not {seed!r}")
    return (*checked, int(seed))


def _starts(density, chains, rng):
    """One start per chain, in the sampler's coordinates w: the highest density in its share of random points over
    the fit's scan ranges, each cut to its prior's support (or, where the two do not meet, over that support alone).

    Shares rather than the overall best few, so that the chains start apart and split R-hat can
    tell when they do not meet.
    """
    low, high = np.array(density.problem.scan_ranges(), np.float64).T
    for j, (prior, transform) in enumerate(zip(density.priors, density.problem.transforms)):
        # The prior's support within the parameter's range, in z; an open end is the scan's width beyond the other.
        support = np.array([max(prior.support[0], transform.low), min(prior.support[1], transform.high)])
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            first, last = (float(x) for x in transform.to_unconstrained(support))
        width = high[j] - low[j]
        first = first if np.isfinite(first) else (last - width if np.isfinite(last) else low[j])
        last = last if np.isfinite(last) else (first + width if np.isfinite(first) else high[j])
        low[j], high[j] = (max(low[j], first), min(high[j], last)) if max(low[j], first) < min(high[j], last) \
            else (first, last)
    candidates = density.sampled(low + (high - low) * rng.random((max(STARTS_SCANNED, chains), len(low))))
    value = density.on_host(candidates)
    shares = np.array_split(rng.permutation(len(candidates)), chains)
    best = [share[np.argmax(value[share])] for share in shares]
    if not np.all(np.isfinite(value[best])):
        raise PosteriorError("the posterior density is not finite at any candidate start in a share of the scan "
                             "ranges cut to the priors' supports: is a prior's support inside the parameter's range?")
    return candidates[best]


def _printer(chains, samples):
    """Progress on stderr: a line once the sampler is compiled, then one at each step `run` reports."""
    started = time.perf_counter()

    def report(done, warmup, total):
        phase = "compiled" if done == 0 else f"warm-up {done}/{warmup}" if done <= warmup else \
            f"draws {done - warmup}/{samples}"
        print(f"NUTS, {chains} chains: {phase} ({time.perf_counter() - started:.1f} s)", file=sys.stderr, flush=True)

    return report
