"""How fast the posterior is sampled: ESS per second of NUTS against emcee on one posterior, and the cold command.

    python -m benchmarks.posterior_speed [--quick] [--rounds 3] [--out DIR]

1. ESS per second, warm (every program compiled first, compilation excluded), on the bundled
   data and the default prior, in the sampler's coordinates for both (logit eps, and a's prior support
   (1e-3, 1e3) mapped onto the line by a scaled logistic; `granjax.posterior.LogDensity`):
   - NUTS: `granjax.posterior.sample` with its defaults (4 chains under vmap, 500 warm-up
     steps, 1000 draws each); the time is that of warm-up and draws together (the adaptation
     is part of the price of a draw), and the ESS the smallest over the parameters (the bulk
     ESS of `blackjax.diagnostics.ess_bulk`, rank-normalised and split).
   - emcee in its strongest setup: the same log density (`granjax.posterior.log_density` on
     the fit's Problem), jitted and vmapped over walkers, with ``vectorize=True`` (one call per
     ensemble step), walkers started in a small ball around the fit's optimum (no search for the
     mode is charged to it), the stretch move. Walker counts 32 to 512 are tried (at a fixed number
   of log density evaluations) and the best kept.
     Its burn-in is 5 integrated autocorrelation times, dropped and charged; its ESS is
     walkers x kept steps / tau with emcee's own tau (``get_autocorr_time``), the smallest over
     the parameters. The time is the whole run (burn-in included).
   Each sampler is run ``--rounds`` times with different seeds, in turn; medians are reported.
2. Cold: wall time of the default command ``python fits/sample_bagnold.py --data
   data/synthetic_bagnold.csv --out DIR`` (figures included) in a new process with an empty
   persistent compilation cache, and with the cache a previous run left (warm), against the
   bare start of Python, importing JAX and running one jitted operation; medians of
   ``--rounds`` interleaved rounds, reported as seconds beyond bare.
Writes DIR/posterior_speed.{md,json} (default benchmarks/results/).
"""

import argparse
import json
import pathlib
import statistics
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np

from benchmarks import _common
from granjax import data, fit, posterior

BUNDLED = _common.ROOT / "data" / "synthetic_bagnold.csv"
WALKERS = (32, 64, 128, 256, 512, 1024, 2048)
"""Tried in turn; the best ESS per second among runs of at least 50 autocorrelation times is kept (emcee's
own advice for a reliable tau). Its ESS per second rises with the ensemble on this cheap 2-D density."""
EVALUATIONS = 1_280_000
"""Log density evaluations per emcee run: steps = EVALUATIONS / walkers (10,000 steps for 128 walkers)."""
BURN_TAUS = 5


def nuts(dataset, seed, samples=posterior.SAMPLES):
    result = posterior.sample(dataset, seed=seed, samples=samples, progress=False)
    seconds = result.timings["warmup"] + result.timings["sampling"]
    ess = min(result.ess.values())
    return {"seed": seed, "seconds": seconds, "draws_seconds": result.timings["sampling"], "ess": ess,
            "ess_by_parameter": result.ess, "rhat": result.rhat, "status": result.status.value,
            "ess_per_second": ess / seconds, "gradient_evaluations": int(result.integration_steps.sum())}


def emcee_setup(dataset):
    """The log density, jitted and vectorised over walkers, and the starting ball: emcee's best case."""
    problem = fit.Problem(dataset)
    density = posterior.log_density(problem)
    batched = jax.jit(jax.vmap(density))

    def log_prob(Z):
        return np.asarray(batched(Z))

    optimum = fit.fit(dataset, intervals=False)
    # The sampler's coordinates of the optimum, where the density is defined.
    centre = density.sampled(problem.unconstrained([optimum.values[name] for name in problem.names]))
    for walkers in WALKERS:
        log_prob(np.tile(centre, (walkers, 1)))  # compile for each batch size
    return log_prob, centre


def emcee_run(log_prob, centre, walkers, steps, seed):
    import logging

    import emcee

    # Its warning that a run is under 50 tau is recorded as reliable_tau instead (and such runs are not kept).
    logging.getLogger("emcee").setLevel(logging.ERROR)

    rng = np.random.default_rng(seed)
    start = centre + 1e-3 * rng.standard_normal((walkers, len(centre)))
    sampler = emcee.EnsembleSampler(walkers, len(centre), log_prob, vectorize=True)
    sampler.random_state = np.random.RandomState(seed).get_state()
    timer = time.perf_counter()
    sampler.run_mcmc(start, steps, progress=False)
    seconds = time.perf_counter() - timer
    tau = sampler.get_autocorr_time(quiet=True)
    burn = int(np.ceil(BURN_TAUS * tau.max()))
    kept = steps - burn
    tau_kept = sampler.get_autocorr_time(discard=burn, quiet=True)
    ess = walkers * kept / tau_kept
    return {"seed": seed, "walkers": walkers, "steps": steps, "burn": burn, "seconds": seconds,
            "tau": tau_kept.tolist(), "ess": float(ess.min()), "ess_per_second": float(ess.min()) / seconds,
            "reliable_tau": bool(steps > 50 * tau_kept.max()),
            "acceptance": float(np.mean(sampler.acceptance_fraction))}


def ess_per_second(rounds, quick):
    dataset = data.load(BUNDLED)
    posterior.sample(dataset, seed=1000, progress=False)  # compiles the sampler
    log_prob, centre = emcee_setup(dataset)
    evaluations = EVALUATIONS // 5 if quick else EVALUATIONS
    walker_trials = {walkers: emcee_run(log_prob, centre, walkers, evaluations // walkers, 1000)
                     for walkers in WALKERS}
    reliable = [walkers for walkers in WALKERS if walker_trials[walkers]["reliable_tau"]] or list(WALKERS)
    best = max(reliable, key=lambda walkers: walker_trials[walkers]["ess_per_second"])
    steps = evaluations // best
    nuts_rows, long_rows, emcee_rows = [], [], []
    for k in range(rounds):
        nuts_rows.append(nuts(dataset, k))
        long_rows.append(nuts(dataset, k, samples=4 * posterior.SAMPLES))
        emcee_rows.append(emcee_run(log_prob, centre, best, steps, k))
    median_nuts = statistics.median(row["ess_per_second"] for row in nuts_rows)
    median_emcee = statistics.median(row["ess_per_second"] for row in emcee_rows)
    return {"nuts": nuts_rows, "nuts_long": long_rows, "emcee": emcee_rows,
            "median_nuts_long_ess_per_second": statistics.median(row["ess_per_second"] for row in long_rows), "emcee_walker_trials": list(walker_trials.values()),
            "emcee_walkers": best, "median_nuts_ess_per_second": median_nuts,
            "median_emcee_ess_per_second": median_emcee, "ratio": median_nuts / median_emcee}


def cold_command(rounds):
    script = [sys.executable, str(_common.ROOT / "fits" / "sample_bagnold.py"), "--data", str(BUNDLED)]
    job = _common.cold_and_warm(script, "posterior.json", rounds)
    job["cold_run_breakdown"] = job["cold_timings"]
    return job


def render(results):
    speed, job = results["ess_per_second"], results["cold_command"]
    nuts_row = speed["nuts"][0]
    lines = [f"Measured on: {results['machine']}", "",
             ("ESS per second on the bundled data (data/synthetic_bagnold.csv, 40 points), default prior, warm "
             f"(compiled), median of {len(speed['nuts'])} seeds; ESS the smallest over (eps, a):"), "",
             "| sampler | setup | seconds per run | ESS per run | ESS per second |", "|---|---|---|---|---|"]
    median = statistics.median
    lines.append(f"| NUTS (granjax.posterior, blackjax) | 4 chains under vmap, 500 warm-up + 1000 draws each, "
                 f"warm-up charged | {median(r['seconds'] for r in speed['nuts']):.3f} | "
                 f"{median(r['ess'] for r in speed['nuts']):.0f} | {speed['median_nuts_ess_per_second']:.0f} |")
    lines.append(f"| NUTS, longer run | 4 chains, 500 warm-up + 4000 draws each, warm-up charged | "
                 f"{median(r['seconds'] for r in speed['nuts_long']):.3f} | "
                 f"{median(r['ess'] for r in speed['nuts_long']):.0f} | "
                 f"{speed['median_nuts_long_ess_per_second']:.0f} |")
    best = speed["emcee"][0]
    lines.append(f"| emcee (stretch move) | {best['walkers']} walkers x {best['steps']} steps, jitted vmapped log "
                 f"density, vectorize=True, start at the optimum, burn-in {BURN_TAUS} tau charged | "
                 f"{median(r['seconds'] for r in speed['emcee']):.3f} | {median(r['ess'] for r in speed['emcee']):.0f} "
                 f"| {speed['median_emcee_ess_per_second']:.0f} |")
    long_ratio = speed["median_nuts_long_ess_per_second"] / speed["median_emcee_ess_per_second"]
    lines += ["", (f"NUTS / emcee: **{speed['ratio']:.1f}x** ESS per second with the defaults, {long_ratio:.1f}x "
              "with the longer run (aim: 15x)."), "",
              "emcee by walker count (seed 1000): " + ", ".join(
                  f"{r['walkers']} walkers x {r['steps']} steps {r['ess_per_second']:.0f} ESS/s (tau "
                  f"{max(r['tau']):.1f} steps{'' if r['reliable_tau'] else ', run < 50 tau: not kept'})"
                  for r in speed["emcee_walker_trials"]) + ".", "",
              (f"NUTS draws alone (warm-up not charged): {nuts_row['ess'] / nuts_row['draws_seconds']:.0f} ESS/s "
              f"(seed 0); {nuts_row['gradient_evaluations']} gradient evaluations for {nuts_row['ess']:.0f} ESS."), "",
              ("The default command `python fits/sample_bagnold.py --data data/synthetic_bagnold.csv` (fit, sampler, "
              f"figures), new process, median of {job['rounds']} interleaved rounds:"), "",
              "| run | seconds | beyond bare |", "|---|---|---|",
              f"| python + import jax + one jitted op (bare) | {job['median']['bare']:.2f} | |",
              f"| empty compilation cache (cold) | {job['median']['cold']:.2f} | {job['cold_beyond_bare']:.2f} |",
              f"| cache from a previous run (warm) | {job['median']['warm']:.2f} | {job['warm_beyond_bare']:.2f} |", "",
              ("Cold and warm runs give the same numbers (posterior.json but its timings): "
              f"{'yes' if job['cold_and_warm_give_the_same_numbers'] else 'NO'}."), "",
              "Where a cold run's time goes (s): " + ", ".join(f"{key} {value:.2f}"
                                                          for key, value in job["cold_run_breakdown"].items())]
    return "\n".join(lines) + "\n"


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="one round, short emcee runs; for the smoke test")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--out", type=pathlib.Path, default=_common.RESULTS)
    args = parser.parse_args()
    rounds = 1 if args.quick else args.rounds
    results = {"machine": _common.machine(), "ess_per_second": ess_per_second(rounds, args.quick)}
    print(json.dumps({key: results["ess_per_second"][key] for key in ("median_nuts_ess_per_second",
                                                                      "median_emcee_ess_per_second", "ratio")}),
          flush=True)
    results["cold_command"] = cold_command(rounds)
    report = render(results)
    print(report)
    name = "posterior_speed_quick" if args.quick else "posterior_speed"
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / f"{name}.md").write_text(report)
    (args.out / f"{name}.json").write_text(json.dumps(_common_plain(results), indent=1) + "\n")


def _common_plain(value):
    if isinstance(value, dict):
        return {str(key): _common_plain(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_common_plain(item) for item in value]
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    return value


if __name__ == "__main__":
    main()
