"""Model comparison: several closures fitted to the same data, ranked by AIC, nested pairs tested.

Each model is fitted by `granjax.fit.fit` exactly as on its own, so that a comparison's
numbers are those of the single fits. Two criteria answer two questions:
- **AICc** (with AIC and BIC beside it, by the weights: ``granjax.fit._statistics``) ranks
  models that need not be nested, such as two restitution laws. Every model whose fit has
  an optimum (`FitResult.has_optimum`: a result to trust, on a physical bound or inside) is
  ranked; the best is the one of lowest AICc among them. A model left
  out is named in the verdict with its reason, so that no sentence of the verdict holds
  only because of it. The Akaike weights exp(-Delta/2) / sum, Delta = AICc - AICc_min,
  say how strongly. A model within `AIC_TIE` of the best cannot be told apart from it
  (Burnham & Anderson 2002, Model Selection and Multimodel Inference, sec. 2.6: Delta < 2
  is substantial support for both), and the comparison says so rather than name a winner
  alone.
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
from ._errors import FitError
from ._fit import fit
from ._result import FitResult, json_ready
from ._statistics import chi2_survival, counted_parameters

__all__ = ["AIC_TIE", "Comparison", "LikelihoodRatio", "compare", "likelihood_ratio"]

AIC_TIE = 2.0
"""Models whose AICc differs from the best's by less than this cannot be told apart by AICc."""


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
    """The fits by name (in the order asked for), the best by AICc, Akaike weights and the nested tests.

    ``indistinguishable`` names the other ranked fits whose AICc lies within `AIC_TIE` of the
    best's: AICc cannot tell them from it. ``left_out`` is {name: why} for each fit not
    ranked (no optimum, or no AICc).
    """

    results: Mapping[str, FitResult]
    best: str | None
    weights: Mapping[str, float]
    tests: tuple[LikelihoodRatio, ...]
    indistinguishable: tuple[str, ...] = ()
    left_out: Mapping[str, str] = dataclasses.field(default_factory=dict)

    @property
    def verdict(self) -> str:
        """The best by AICc, whether AICc can tell it from the other ranked models, and which were not ranked."""
        if self.best is None:
            text = "best by AICc: none (no model can be ranked)"
        elif not self.indistinguishable:
            others = len(self.weights) - 1
            text = (f"best by AICc: {self.best} (every other ranked model lies dAICc >= {AIC_TIE:g} above it)"
                    if others else f"best by AICc: {self.best} (the only model ranked)")
        else:
            others = ", ".join(self.indistinguishable)
            text = (f"best by AICc: {self.best}, but {others} within dAICc < {AIC_TIE:g}: AICc cannot tell "
                    f"{'these models' if len(self.indistinguishable) > 1 else 'the two'} apart")
        if self.left_out:
            text += "; not ranked: " + "; ".join(f"{name} ({why})" for name, why in self.left_out.items())
        return text

    def to_dict(self) -> dict:
        """The comparison as comparison.json holds it, JSON-ready: for each model its name, its Akaike weight
        (None for a fit not ranked) and the record fit.json holds for that fit (`FitResult.to_dict`); the best,
        the models AICc cannot tell from it, those not ranked and why, and the likelihood-ratio tests."""
        return json_ready({
            "models": [{"name": name, "akaike_weight": self.weights.get(name), **result.to_dict()}
                       for name, result in self.results.items()],
            "best": self.best,
            "indistinguishable": list(self.indistinguishable),
            "left_out": dict(self.left_out),
            "verdict": self.verdict,
            "criterion": "AICc = AIC + 2K(K+1)/(n-K-1), with AIC = chi2 + 2K, K = k (absolute sigma, mu_err) or "
                         "n ln(chi2/n) + 2K, K = k + 1 counting sigma (unit weights); lowest among the fits with a "
                         "result to trust (converged and identifiable, or converged on a physical bound, on data with "
                         "no unit in doubt)",
            "likelihood_ratio_tests": [dataclasses.asdict(test) for test in self.tests],
        })

    def table(self, synthetic: bool = False) -> str:
        """A plain-text table a reader can quote: one row per model, then the tests and the verdict."""
        rows = [("model", "k", "chi2", "dof", "AIC", "AICc", "dAICc", "weight", "BIC", "parameters (+- std)",
                 "status")]
        best_aicc = None if self.best is None else self.results[self.best].aicc
        for name, result in self.results.items():
            aic, aicc = result.aic, result.aicc
            parameters = ", ".join(
                f"{key} = {value:.5g}" + ("" if result.std is None or key not in result.std else f" +- {result.std[key]:.2g}")
                + (" (bound)" if key in result.bound else "")
                for key, value in result.values.items())
            rows.append((
                name, str(result.k), f"{result.chi2:.4g}", str(result.dof),
                "-" if aic is None else f"{aic:.3f}",
                "-" if aicc is None else f"{aicc:.3f}",
                "-" if aicc is None or best_aicc is None else f"{aicc - best_aicc:.3f}",
                f"{self.weights[name]:.3f}" if name in self.weights else "-",
                "-" if result.bic is None else f"{result.bic:.3f}",
                parameters, "at bound" if result.trusted and result.bound else "trusted" if result.trusted
                else "unit in doubt" if result.located else result.status.value if not result.converged
                else result.identifiability.value,
            ))
        widths = [max(len(row[j]) for row in rows) for j in range(len(rows[0]))]
        lines = ["  ".join(cell.ljust(width) for cell, width in zip(row, widths)).rstrip() for row in rows]
        lines.insert(1, "  ".join("-" * width for width in widths))
        if synthetic:
            lines.insert(0, "SYNTHETIC DATA - NOT MEASUREMENTS")
        # A trusted fit may still not describe the data within mu_err: a finding the table's status does not show.
        lines += [f"warning: {name}: {result.misfit}" for name, result in self.results.items() if result.misfit]
        for test in self.tests:
            # Wilks' test compares two optima: a fit that gives none to trust gives no test to trust either.
            doubtful = [name for name in (test.null, test.alternative) if not self.results[name].trusted]
            lines.append(f"likelihood ratio, {test.null} inside {test.alternative}: statistic {test.statistic:.4g} "
                         f"on {test.dof} dof, p = {test.p_value:.3g}"
                         + (f" (not to trust: {' and '.join(doubtful)} gives no result to trust)" if doubtful else ""))
        lines.append(self.verdict)
        return "\n".join(lines)


def likelihood_ratio(null: FitResult, alternative: FitResult, names=("null", "alternative")) -> LikelihoodRatio:
    """Wilks' test of ``null`` inside the larger ``alternative`` (module docstring); p from chi^2's survival function."""
    dof = alternative.k - null.k
    if dof <= 0:
        raise ValueError(f"likelihood ratio: {names[1]} has {alternative.k} parameters, not more than "
                         f"{names[0]}'s {null.k}; it cannot contain it")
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
    """Same law and fixed values; the larger has per-label parameters where the smaller shares them, and so more
    parameters (a column of one label gives a per-label fit the shared one's)."""
    return (small.model == large.model and small.fixed == large.fixed and small.nu_max == large.nu_max
            and set(small.per.items()) < set(large.per.items()) and large.k > small.k)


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
    for pair in pairs:
        if not (isinstance(pair, tuple) and len(pair) == 2 and isinstance(pair[0], str)
                and isinstance(pair[1], Mapping)):
            raise FitError(f"compare: variants must be {{name: keyword arguments of granjax.fit.fit}} or (name, "
                           f"arguments) pairs, e.g. {{'shared': {{}}, 'a per fluid': {{'per': {{'a': 'fluid'}}}}}}; "
                           f"got {pair!r}")
    names = [name for name, _ in pairs]
    if len(set(names)) != len(names):
        raise ValueError(f"compare: variant names must differ; given {names}")
    results = {name: fit(data, **{**options, **arguments}) for name, arguments in pairs}
    ranked, left_out = {}, {}
    for name, result in results.items():
        if not result.has_optimum:
            left_out[name] = result.message
        elif result.aicc is None or not math.isfinite(result.aicc):
            left_out[name] = (f"AICc undefined: {result.n_points} points for K = "
                              f"{counted_parameters(result.k, result.absolute_sigma)} parameters estimated"
                              if result.aic is not None else "AICc undefined: chi^2 at its floor")
        else:
            ranked[name] = result.aicc
    best = min(ranked, key=ranked.get) if ranked else None
    for name in left_out:
        aicc = results[name].aicc
        if best is not None and aicc is not None and aicc < ranked[best]:
            # Where it stopped it already beats the best: the ranking cannot say which is better.
            left_out[name] += f"; where it stopped its AICc is already {ranked[best] - aicc:.3g} below the best's"
    weights = {}
    if ranked:
        delta = np.array([ranked[name] - ranked[best] for name in ranked])
        w = np.exp(-delta / 2)
        weights = dict(zip(ranked, (float(x) for x in w / w.sum())))
    tests = tuple(likelihood_ratio(results[a], results[b], (a, b))
                  for a in names for b in names if a != b and _nested(results[a], results[b]))
    tied = tuple(name for name in ranked if name != best and ranked[name] - ranked[best] < AIC_TIE)
    return Comparison(results, best, weights, tests, tied, left_out)
