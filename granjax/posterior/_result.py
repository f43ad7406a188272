"""The result of sampling: the draws in natural units, their summaries and diagnostics, and a status.

Everything is computed once, when the result is built (`from_chains`). The diagnostics are
ArviZ's (blackjax leaves storage, diagnostics and plots to it), as Vehtari et al. 2021
("Rank-normalization, folding, and localization", Bayesian Analysis 16, 667) define them: the
rank-normalised split R-hat (the larger of the bulk's and the folded draws') and the bulk
effective sample size. A run is to be trusted (`Status.MIXED`) when every parameter's R-hat is at
most `RHAT_LIMIT`, its ESS at least `MIN_ESS_PER_CHAIN` per chain (their advice: R-hat below 1.01,
ESS above 100 per chain), and at most `MAX_DIVERGENT` of the transitions after warm-up diverged.
ArviZ is imported when a result is built, so that `import granjax.posterior` does not import it.
"""

from __future__ import annotations

import dataclasses
import enum
import warnings

import numpy as np

from ..fit import LEVELS, json_ready, shown
from ._nuts import MAX_DOUBLINGS

__all__ = ["MAX_DIVERGENT", "MIN_ESS_PER_CHAIN", "QUANTILES", "RHAT_LIMIT", "Posterior", "Status", "from_chains"]

RHAT_LIMIT = 1.01
MAX_DIVERGENT = 0.01
"""The largest fraction of divergent transitions after warm-up in a run to trust. A divergence marks a region
that the trajectories cannot enter at the adapted step size, so the draws under-represent it; a few (Stan's
runs of a sound model show some in a thousand) move no quantile past its Monte Carlo error, but on a posterior
with a kink (a point at its onset N0) half the transitions diverged and a's 5 % quantile was 0.094 against an
exact 0.75 (tests/test_posterior.py), where R-hat and ESS alone need not see it. Beyond this fraction the
status is `Status.DIVERGENT`, whatever R-hat says: the divergences are then the likelier cause of chains that
disagree."""
MIN_ESS_PER_CHAIN = 100
QUANTILES = {"q05": 0.05, "q50": 0.5, "q95": 0.95}


class Status(enum.Enum):
    """How a run ended. Only `MIXED` is a result to trust; each status carries its message and likely cause."""

    MIXED = "mixed"
    NOT_MIXED = "not_mixed"
    DIVERGENT = "divergent"
    FEW_EFFECTIVE_DRAWS = "few_effective_draws"

    @property
    def message(self) -> str:
        return _MESSAGES[self]

    @property
    def cause(self) -> str:
        return _CAUSES[self]


_MESSAGES = {
    Status.MIXED: f"mixed: split R-hat <= {RHAT_LIMIT} and ESS >= {MIN_ESS_PER_CHAIN} per chain for every parameter",
    Status.NOT_MIXED: f"not mixed: split R-hat above {RHAT_LIMIT}, the chains (or their halves) disagree",
    Status.DIVERGENT: f"divergent: more than {MAX_DIVERGENT:.0%} of the transitions after warm-up were divergent, "
                      "so the draws miss part of the posterior",
    Status.FEW_EFFECTIVE_DRAWS: f"too few effective draws: ESS below {MIN_ESS_PER_CHAIN} per chain",
}
_CAUSES = {
    Status.MIXED: "",
    Status.NOT_MIXED: "too short a run, or a posterior with separate modes: sample longer (more warm-up and "
                      "draws), and look at the corner plot",
    Status.DIVERGENT: "a posterior whose curvature changes faster than the step size can follow (a kink where a "
                      "point sits at its onset N0, or a funnel): a higher target acceptance (0.95 to 0.99: "
                      "target_acceptance=, --target-acceptance) for smaller steps, or a reparametrisation "
                      "(fix or bound the parameter the data leave open, a prior that keeps it off the flat region)",
    Status.FEW_EFFECTIVE_DRAWS: "too few draws for the correlation between them: sample longer",
}


@dataclasses.dataclass(frozen=True)
class Posterior:
    """Draws from the posterior of a `granjax.fit.Problem`'s free parameters, keyed by name.

    ``draws`` is (chains, samples, k) in natural units, in the order of ``names``;
    ``unconstrained`` the same draws in the fit's coordinates z (`granjax.fit.Problem.natural`
    maps them back; the sampler itself moved in w, `granjax.posterior.LogDensity`). ``posterior["eps"]``
    gives one parameter's draws, all chains together. ``summary[name]`` holds the mean,
    standard deviation and the 5, 50 and 95 % quantiles; ``rhat`` and ``ess`` the rank-normalised
    split R-hat and the bulk effective sample size (ArviZ's ``rhat(method="rank")`` and
    ``ess(method="bulk")``).
    ``status`` says whether the chains mixed, ``problems`` why not, ``notes`` what else a
    reader should know (divergent transitions, say). ``step_size`` and
    ``inverse_mass_matrix`` are each chain's adapted values (in w).
    """

    names: tuple
    draws: np.ndarray
    unconstrained: np.ndarray
    log_density: np.ndarray
    divergent: np.ndarray
    integration_steps: np.ndarray
    summary: dict
    rhat: dict
    ess: dict
    status: Status
    problems: tuple
    notes: tuple
    priors: dict
    seed: int
    samples: int
    chains: int
    warmup: int
    target_acceptance: float
    step_size: np.ndarray
    inverse_mass_matrix: np.ndarray
    timings: dict
    problem: object = dataclasses.field(repr=False, compare=False)

    def __getitem__(self, name) -> np.ndarray:
        """The draws of the parameter ``name``, all chains together."""
        if name not in self.names:
            raise KeyError(f"{name!r} is not a parameter of this posterior; its parameters are {', '.join(self.names)}")
        return self.draws[:, :, self.names.index(name)].reshape(-1)

    @property
    def flat(self) -> np.ndarray:
        """All draws, (chains * samples, k), natural units."""
        return self.draws.reshape(-1, len(self.names))

    @property
    def mean(self) -> np.ndarray:
        return self.flat.mean(axis=0)

    @property
    def covariance(self) -> np.ndarray:
        """The posterior covariance, (k, k), natural units, in the order of ``names``."""
        return np.atleast_2d(np.cov(self.flat, rowvar=False))

    @property
    def correlation(self) -> np.ndarray:
        std = np.sqrt(np.diag(self.covariance))
        return self.covariance / np.outer(std, std)

    @property
    def divergences(self) -> int:
        return int(self.divergent.sum())

    def quantile(self, name, q):
        """The ``q`` quantile(s) of ``name``'s draws, all chains together."""
        return np.quantile(self[name], q)

    def report(self, synthetic: bool = False) -> str:
        """A compact printed report: quantiles, R-hat, ESS and the status."""
        lines = []
        if synthetic:
            lines.append("SYNTHETIC DATA: this posterior is that of the parameters the data were made with.")
        lines.append(f"NUTS, {self.chains} chains x {self.samples} draws after {self.warmup} warm-up steps "
                     f"(seed {self.seed}): {self.status.message}")
        if self.status is not Status.MIXED:
            lines.append(f"  likely cause: {self.status.cause}")
        lines.append(f"  {'':<12}   {'mean':>11} {'std':>10}   {'5%':>11} {'50%':>11} {'95%':>11}   "
                     f"{'R-hat':>6} {'ESS':>7}")
        for name in self.names:
            s = self.summary[name]
            mean, q05, q50, q95 = (shown(s[key], s["std"]) for key in ("mean", "q05", "q50", "q95"))
            lines.append(f"  {name:<12}   {mean:>11} {s['std']:>10.3g}   {q05:>11} {q50:>11} {q95:>11}   "
                         f"{self.rhat[name]:>6.4f} {self.ess[name]:>7.0f}")
        for name, prior in self.priors.items():
            described = ", ".join(f"{key} = {value:g}" if isinstance(value, float) else f"{value}"
                                  for key, value in prior.describe().items())
            lines.append(f"  prior of {name}: {described}")
        for problem in self.problems:
            lines.append(f"  warning: {problem}")
        for note in self.notes:
            lines.append(f"  note: {note}")
        return "\n".join(lines)

    def to_dict(self) -> dict:
        """The result as JSON values (null where a number is not finite), for posterior.json.

        A quantity that fit.json also holds has its name there: ``eps`` and ``eps_std`` are the
        posterior mean and standard deviation of eps; ``covariance`` and ``correlation`` the
        posterior's; ``intervals[name][level]`` the central credible interval [low, high] at each
        of fit.json's levels (`granjax.fit.LEVELS`); ``per`` {name: {label: {"value", "std"}}} for
        each parameter sampled per label; ``status``, ``message``, ``cause``, ``problems``,
        ``notes``, ``model``, ``fixed``, ``per_columns``, ``n_points`` and ``nu_max`` as there.
        Beside them: ``summary`` (mean, std, q05, q50, q95 by name), ``rhat``, ``ess``, the
        sampler's settings (``n_samples``, ``chains``, ``warmup``, ``target_acceptance``,
        ``seed``), ``prior``, ``divergences`` and each chain's adapted ``step_size``.
        """
        names, problem = list(self.names), self.problem
        tails = {level: ((1 - p) / 2, (1 + p) / 2) for level, p in LEVELS.items()}
        return json_ready({
            **{name: self.summary[name]["mean"] for name in names},
            **{f"{name}_std": self.summary[name]["std"] for name in names},
            "names": names, "covariance": self.covariance, "correlation": self.correlation,
            "intervals": {name: {level: self.quantile(name, q) for level, q in tails.items()} for name in names},
            "per": {base: {label: {"value": self.summary[f"{base}[{label}]"]["mean"],
                                   "std": self.summary[f"{base}[{label}]"]["std"]} for label in problem.labels[base]}
                    for base in problem.per},
            "summary": self.summary, "rhat": self.rhat, "ess": self.ess,
            "status": self.status.value, "message": self.status.message, "cause": self.status.cause or None,
            "problems": self.problems, "notes": self.notes,
            "n_samples": self.samples, "chains": self.chains, "warmup": self.warmup,
            "target_acceptance": self.target_acceptance, "seed": self.seed,
            "prior": {name: prior.describe() for name, prior in self.priors.items()},
            "divergences": self.divergences, "step_size": self.step_size,
            "model": problem.model.name, "fixed": problem.fixed, "per_columns": problem.per,
            "n_points": len(problem.data), "nu_max": problem.data.nu_max,
        })



def from_chains(problem, chains, priors, *, seed, samples, warmup, timings, target_acceptance=0.8) -> Posterior:
    """The `Posterior` of the sampler's `Chains`: natural units, summaries, diagnostics and status."""
    with warnings.catch_warnings():
        # arviz 0.2x announces its coming refactor on import, a FutureWarning about arviz itself.
        warnings.simplefilter("ignore", FutureWarning)
        import arviz

    theta = problem.natural(chains.z)
    names = problem.names
    with np.errstate(divide="ignore", invalid="ignore"):  # chains that never moved: R-hat inf or NaN, ESS 0
        rhat = {name: float(arviz.rhat(theta[:, :, j], method="rank")) for j, name in enumerate(names)}
        ess = {name: float(arviz.ess(theta[:, :, j], method="bulk")) for j, name in enumerate(names)}
    summary = {}
    for j, name in enumerate(names):
        values = theta[:, :, j].reshape(-1)
        summary[name] = {"mean": float(values.mean()), "std": float(values.std(ddof=1)),
                         **{key: float(np.quantile(values, q)) for key, q in QUANTILES.items()}}
    count, divergent = theta.shape[0], int(chains.divergent.sum())
    fraction = divergent / chains.divergent.size
    # Digits enough to show it above the limit: 1.0105 is not 1.01.
    unmixed = [f"split R-hat of {name} is {shown(rhat[name], rhat[name] - RHAT_LIMIT, least=4)}, above {RHAT_LIMIT}"
               for name in names
               if not rhat[name] <= RHAT_LIMIT]
    few = [f"ESS of {name} is {ess[name]:.0f}, below {MIN_ESS_PER_CHAIN} x {count} chains" for name in names
           if not ess[name] >= MIN_ESS_PER_CHAIN * count]
    diverged = [f"{divergent} of {chains.divergent.size} transitions after warm-up ({fraction:.1%}) were divergent, "
                f"above {MAX_DIVERGENT:.0%}"] if fraction > MAX_DIVERGENT else []
    # Divergences first: where they pass the limit they are the likelier cause of chains that disagree, and the
    # advice that goes with them (smaller steps, a reparametrisation) is what such a run needs.
    status = (Status.DIVERGENT if diverged else Status.NOT_MIXED if unmixed else Status.FEW_EFFECTIVE_DRAWS if few
              else Status.MIXED)
    notes = []
    if divergent and fraction <= MAX_DIVERGENT:
        notes.append(f"{divergent} of {chains.divergent.size} transitions after warm-up were divergent (the "
                     "trajectory met a region the step size cannot follow, or the edge of the prior): the draws "
                     f"near them may be biased; a higher target_acceptance than {target_acceptance:g} (0.95, "
                     "say) gives smaller steps")
    if chains.integration_steps.max() >= 2**MAX_DOUBLINGS - 1:
        notes.append("some trajectories reached NUTS's largest tree: the posterior may be badly scaled")
    return Posterior(
        names=names, draws=theta, unconstrained=chains.z, log_density=chains.log_density,
        divergent=chains.divergent, integration_steps=chains.integration_steps,
        summary=summary, rhat=rhat, ess=ess, status=status, problems=(*unmixed, *few, *diverged), notes=tuple(notes),
        priors=dict(zip(names, priors)), seed=int(seed), samples=int(samples), chains=count, warmup=int(warmup),
        target_acceptance=float(target_acceptance),
        step_size=chains.step_size, inverse_mass_matrix=chains.inverse_mass_matrix,
        timings=dict(timings), problem=problem,
    )
