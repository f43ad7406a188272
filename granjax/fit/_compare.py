"""Model comparison: several closures fitted to the same data, ranked by AIC, nested pairs tested.

Each model is fitted by `granjax.fit.fit` exactly as on its own, so that a comparison's
numbers are those of the single fits. Two criteria answer two questions:
- **AIC** (and BIC), as `FitResult` defines them (lmfit's, n ln(chi^2/n) + 2k), rank
  models that need not be nested, such as two restitution laws. The best model is the one
  of lowest AIC among the fits to trust (`FitResult.trusted`): a fit that gives no
  result to trust cannot win. The Akaike weights exp(-Delta/2) / sum say how strongly.
  A model within `AIC_TIE` of the best cannot be told apart from it (Burnham & Anderson
  2002, Model Selection and Multimodel Inference, sec. 2.6: Delta < 2 is substantial
  support for both), and the comparison says so rather than name a winner alone.
- A **likelihood-ratio test** decides between nested models: the same law and fixed
  values, one with parameters shared and one with some of them per label (``per``). By
  Wilks' theorem the statistic is chi^2-distributed with as many degrees of freedom as
  the larger model has extra parameters. With absolute sigma (``mu_err``) it is the fall of
  chi^2; with unit weights, where sigma is estimated, it is n ln(chi^2_0 / chi^2_1).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence

import numpy as np

from ..data import as_data
from ._fit import fit
from ._result import FitResult, json_ready
from ._statistics import chi2_survival

__all__ = ["AIC_TIE", "Comparison", "LikelihoodRatio", "compare", "likelihood_ratio"]

AIC_TIE = 2.0
"""Models whose AIC differs from the best's by less than this cannot be told apart by AIC."""


@dataclasses.dataclass(frozen=True)
class LikelihoodRatio:
    """The test of a model (``null``) against a larger one that contains it (``alternative``)."""

    null: str
    alternative: str
    statistic: float
    dof: int
    p_value: float


@dataclasses.dataclass(frozen=True)
class Comparison:
    """The fits by name (in the order asked for), the best by AIC, Akaike weights and the nested tests.

    ``indistinguishable`` names the other fits to trust whose AIC lies within `AIC_TIE` of the
    best's: AIC cannot tell them from it.
    """

    results: Mapping[str, FitResult]
    best: str | None
    weights: Mapping[str, float]
    tests: tuple[LikelihoodRatio, ...]
    indistinguishable: tuple[str, ...] = ()

    @property
    def verdict(self) -> str:
        """One line: the best by AIC, and whether AIC can tell it from the others."""
        if self.best is None:
            return "best by AIC: none (no fit gives a result to trust)"
        if not self.indistinguishable:
            return f"best by AIC: {self.best} (every other fit to trust lies {AIC_TIE:g} or more above it)"
        others = ", ".join(self.indistinguishable)
        return (f"best by AIC: {self.best}, but {others} within dAIC < {AIC_TIE:g}: AIC cannot tell "
                f"{'these models' if len(self.indistinguishable) > 1 else 'the two'} apart")

    def to_dict(self) -> dict:
        """The comparison as comparison.json holds it, JSON-ready: for each model its name, its Akaike weight
        (None for a fit that gives no result to trust) and the record fit.json holds for that fit
        (`FitResult.to_dict`); the best, the models AIC cannot tell from it, and the likelihood-ratio tests."""
        return json_ready({
            "models": [{"name": name, "akaike_weight": self.weights.get(name), **result.to_dict()}
                       for name, result in self.results.items()],
            "best": self.best,
            "indistinguishable": list(self.indistinguishable),
            "verdict": self.verdict,
            "criterion": "AIC = n ln(chi2/n) + 2k (lmfit), lowest among the fits to trust (status 'converged', "
                         "identifiability 'identifiable')",
            "likelihood_ratio_tests": [dataclasses.asdict(test) for test in self.tests],
        })

    def table(self, synthetic: bool = False) -> str:
        """A plain-text table a reader can quote: one row per model, then the tests and the verdict."""
        rows = [("model", "k", "chi2", "dof", "AIC", "dAIC", "weight", "BIC", "parameters (+- std)", "status")]
        best_aic = None if self.best is None else self.results[self.best].aic
        for name, result in self.results.items():
            aic = result.aic
            parameters = ", ".join(
                f"{key} = {value:.5g}" + ("" if result.std is None else f" +- {result.std[key]:.2g}")
                for key, value in result.values.items())
            rows.append((
                name, str(len(result.names)), f"{result.chi2:.4g}", str(result.dof),
                "-" if aic is None else f"{aic:.3f}",
                "-" if aic is None or best_aic is None else f"{aic - best_aic:.3f}",
                f"{self.weights[name]:.3f}" if name in self.weights else "-",
                "-" if result.bic is None else f"{result.bic:.3f}",
                parameters, "trusted" if result.trusted else result.status.value if not result.converged
                else result.identifiability.value,
            ))
        widths = [max(len(row[j]) for row in rows) for j in range(len(rows[0]))]
        lines = ["  ".join(cell.ljust(width) for cell, width in zip(row, widths)).rstrip() for row in rows]
        lines.insert(1, "  ".join("-" * width for width in widths))
        if synthetic:
            lines.insert(0, "SYNTHETIC DATA - NOT MEASUREMENTS")
        for test in self.tests:
            lines.append(f"likelihood ratio, {test.null} inside {test.alternative}: statistic {test.statistic:.4g} "
                         f"on {test.dof} dof, p = {test.p_value:.3g}")
        lines.append(self.verdict)
        return "\n".join(lines)


def likelihood_ratio(null: FitResult, alternative: FitResult, names=("null", "alternative")) -> LikelihoodRatio:
    """Wilks' test of ``null`` inside the larger ``alternative`` (module docstring); p from chi^2's survival function."""
    dof = len(alternative.names) - len(null.names)
    if dof <= 0:
        raise ValueError(f"likelihood ratio: {names[1]} has {len(alternative.names)} parameters, not more than "
                         f"{names[0]}'s {len(null.names)}; it cannot contain it")
    if alternative.absolute_sigma:
        statistic = null.chi2 - alternative.chi2
    elif alternative.chi2 > 0 and null.chi2 > 0:
        statistic = null.n_points * math.log(null.chi2 / alternative.chi2)
    else:
        statistic = math.nan
    # A larger model fits at least as well; below 0 only by the optimizers' last digits.
    statistic = max(statistic, 0.0) if math.isfinite(statistic) else statistic
    p_value = chi2_survival(statistic, dof) if math.isfinite(statistic) else math.nan
    return LikelihoodRatio(names[0], names[1], float(statistic), dof, p_value)


def _nested(small: FitResult, large: FitResult) -> bool:
    """Same law and fixed values; the larger has per-label parameters where the smaller shares them."""
    return (small.model == large.model and small.fixed == large.fixed and small.nu_max == large.nu_max
            and set(small.per.items()) < set(large.per.items()))


def compare(data, variants: Mapping[str, Mapping] | Sequence[tuple[str, Mapping]], *, columns=None, units=None,
            ignore=None, **options) -> Comparison:
    """Fit every variant to ``data`` and compare them (module docstring).

    **Arguments:** the data, as `granjax.fit.fit` takes them (read once for every fit), with ``columns``, ``units`` and ``ignore`` as `granjax.data.load` takes them; ``variants``, {name: keyword arguments of `granjax.fit.fit`}
    (``model``, ``fix``, ``per``, ...), or (name, arguments) pairs; ``options``, further
    keyword arguments for every fit.

    **Returns:** a `Comparison`. Every nested pair among the variants is tested.
    """

    data = as_data(data, columns=columns, units=units, ignore=ignore)
    pairs = list(variants.items()) if isinstance(variants, Mapping) else list(variants)
    names = [name for name, _ in pairs]
    if len(set(names)) != len(names):
        raise ValueError(f"compare: variant names must differ; given {names}")
    results = {name: fit(data, **{**options, **arguments}) for name, arguments in pairs}
    trusted = {name: r.aic for name, r in results.items()
               if r.trusted and r.aic is not None and math.isfinite(r.aic)}
    best = min(trusted, key=trusted.get) if trusted else None
    weights = {}
    if trusted:
        delta = np.array([trusted[name] - trusted[best] for name in trusted])
        w = np.exp(-delta / 2)
        weights = dict(zip(trusted, (float(x) for x in w / w.sum())))
    tests = tuple(likelihood_ratio(results[a], results[b], (a, b))
                  for a in names for b in names if a != b and _nested(results[a], results[b]))
    tied = tuple(name for name in trusted if name != best and trusted[name] - trusted[best] < AIC_TIE)
    return Comparison(results, best, weights, tests, tied)
