"""Bayesian inference of the model's parameters: priors, the log posterior density, NUTS, diagnostics.

Data flow: `granjax.data.BagnoldData` -> `granjax.fit.Problem` (the fit's own residuals and
coordinates) -> `log_density` (chi^2, priors ``_prior``, the transform's Jacobian) -> NUTS with
blackjax's window adaptation, chains under vmap (``_nuts``) -> `Posterior`, with ArviZ's R-hat
and ESS (``_result``) -> predictive bands (``_predictive``). Nothing here writes
files: that is the command line's business (``fits/sample_bagnold.py``).

The sampler needs blackjax and ArviZ, the optional extra ``pip install -e ".[bayes]"``, imported
only when a sampler runs: ``import granjax``, ``granjax.fit`` and ``granjax.posterior`` never import
them. Needs float64.

Example::

    import jax
    jax.config.update("jax_enable_x64", True)
    from granjax import data, posterior

    dataset = data.load("data/synthetic_bagnold.csv")
    result = posterior.sample(dataset, samples=1000, chains=4, seed=0)
    print(result.report())                       # quantiles, R-hat, ESS, status
    result["eps"], result.summary["a"]["q95"]    # draws of eps; the 95 % quantile of a
    result.to_dict()                             # posterior.json's record, under fit.json's names
    posterior.sample(dataset, priors={"a": posterior.Normal(5.0, 1.0)})  # another prior for a
"""

from ._density import LogDensity, log_density
from ._nuts import Chains
from ._predictive import Band, predictive, residuals
from ._prior import DEFAULT_PRIORS, LogUniform, Normal, PosteriorError, Uniform, default_prior, resolve
from ._result import MAX_DIVERGENT, MIN_ESS_PER_CHAIN, QUANTILES, RHAT_LIMIT, Posterior, Status, from_chains
from ._sample import CHAINS, SAMPLES, WARMUP, sample

__all__ = [
    "CHAINS",
    "DEFAULT_PRIORS",
    "MIN_ESS_PER_CHAIN",
    "QUANTILES",
    "MAX_DIVERGENT",
    "RHAT_LIMIT",
    "SAMPLES",
    "WARMUP",
    "Band",
    "Chains",
    "LogDensity",
    "LogUniform",
    "Normal",
    "Posterior",
    "PosteriorError",
    "Status",
    "Uniform",
    "default_prior",
    "from_chains",
    "log_density",
    "predictive",
    "residuals",
    "resolve",
    "sample",
]
