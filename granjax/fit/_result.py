"""The result of a fit: one immutable record, keyed by parameter name, with its status and its report.

Everything is computed once, when the result is built (`build`): values, covariance,
standard errors and correlations, chi^2 and the information criteria, what makes the
parameters not identifiable, and the status that says whether the result can be trusted.
Arrays stay arrays; `FitResult.to_dict` gives the record that fit.json holds, in plain
Python (`json_ready`).
"""

from __future__ import annotations

import dataclasses
import enum
import math

import numpy as np

from .._domain import format_value, shown
from ._kinks import at_onset, kink_note, points_at_onset, sides_of_the_kink
from ._statistics import NORMAL_95, chi2_distribution, counted_parameters, statistics

__all__ = ["BOUND_MARGIN", "CONDITION_LIMIT", "CRITERIA_NOTES", "MISFIT_P_VALUE", "FitResult", "Identifiability",
           "LocalMinimum", "Search", "Status", "bounds_reached", "criteria_notes", "heading_out", "json_ready",
           "physical_bound", "shown"]

CONDITION_LIMIT = 1e12
"""J^T J with a larger condition number (after scaling to unit diagonal) counts as singular."""
BOUND_MARGIN = 1e-7
"""A parameter within this fraction of its range's edge (or, on a log scale, beyond 1e7 or
1e-7 of its scale) counts as on its bound."""
MISFIT_P_VALUE = 1e-3
"""Below this chi^2 p-value the report warns that the model does not describe the data within mu_err."""


PRINTED_CORRELATIONS = 12
"""The report prints the correlations of up to this many parameters (k (k - 1) / 2 lines)."""

class _Explained(enum.Enum):
    """An outcome with its message and, where it is not a success, its likely cause (the start, or the data)."""

    @property
    def message(self) -> str:
        return _MESSAGES[self]

    @property
    def cause(self) -> str:
        return _CAUSES[self]


class Status(_Explained):
    """How the optimizer's search ended: located the optimum (`CONVERGED`) or why not."""

    CONVERGED = "converged"
    MAX_ITERATIONS = "max_iterations"
    STALLED = "stalled"
    NONFINITE = "nonfinite"
    SINGULAR = "singular"


class Identifiability(_Explained):
    """Whether the data determine every parameter at the optimum (`IDENTIFIABLE`), or why not."""

    IDENTIFIABLE = "identifiable"
    SINGULAR = "singular"
    AT_BOUND = "at_bound"
    ON_BOUND = "on_bound"
    UNBOUNDED = "unbounded"
    WIDE = "wide"


_MESSAGES = {
    Status.CONVERGED: "converged: the optimum is located to the tolerance",
    Status.MAX_ITERATIONS: "not converged: stopped at max_iterations, before reaching the tolerance",
    Status.STALLED: "not converged: the optimizer stopped making progress",
    Status.NONFINITE: "not converged: chi^2 is not finite at the parameters reached",
    Status.SINGULAR: "not converged: J^T W J is singular or not finite where the optimizer stopped, so the data "
                     "there locate no optimum",
    Identifiability.IDENTIFIABLE: "every parameter is determined by the data",
    Identifiability.SINGULAR: "not identifiable: J^T W J is singular, so the data do not determine every parameter",
    Identifiability.AT_BOUND: "the optimum lies on a physical bound of a parameter (a constrained optimum: chi^2 "
                              "rises into the range), and the data determine the others there",
    Identifiability.ON_BOUND: "not identifiable: a parameter runs to the edge of its range",
    Identifiability.UNBOUNDED: "not identifiable: the profile likelihood does not bound a parameter towards an edge "
                               "of its range that the physics does not have, at a level of its intervals",
    Identifiability.WIDE: "not shown identifiable: 1.96 standard errors of a parameter pass an end of its range that "
                          "the physics does not allow, and no profile likelihood (intervals=False) says whether the "
                          "data bound it",
}
_CAUSES = {
    Status.CONVERGED: "",
    Status.MAX_ITERATIONS: "the start or the optimizer: try another start, or raise max_iterations",
    Status.STALLED: "the start or the optimizer: try another start or optimizer",
    Status.NONFINITE: "the start or the data: the model cannot be evaluated there",
    Status.SINGULAR: "the start or the data: mu depends on too few points, or hardly on some combination of the "
                     "parameters, there (the problems say which)",
    Identifiability.IDENTIFIABLE: "",
    Identifiability.SINGULAR: "the data: they do not constrain every parameter (the problems say which)",
    Identifiability.AT_BOUND: "",
    Identifiability.ON_BOUND: "the data: they push a parameter to the edge of its range",
    Identifiability.UNBOUNDED: "the data: they leave a parameter free to run to an edge of its range",
    Identifiability.WIDE: "the data, or intervals=False: fit with intervals, whose profile likelihood decides",
}


@dataclasses.dataclass(frozen=True)
class Search:
    """How the optimum was found: the optimizer, its test and iterations, its error against time, the Jacobian
    (natural units, weighted) at the optimum, the timings, and the `Problem` (for profiles and curves)."""

    optimizer: str
    tolerance: float
    iterations: int
    history: dict
    timings: dict
    jacobian: np.ndarray
    problem: object


@dataclasses.dataclass(frozen=True)
class LocalMinimum:
    """Another optimum the polish reached, with its chi^2 above the global one."""

    values: dict
    chi2: float
    delta_chi2: float


@dataclasses.dataclass(frozen=True)
class FitResult:
    """The outcome of `granjax.fit.fit`, in natural units, with the conventions of scipy and lmfit.

    Keyed by parameter name: ``result.values["eps"]`` (or ``result["eps"]``) is eps,
    ``result.std["a"]`` its standard error, ``result.intervals["a"]["95%"]`` its
    profile-likelihood interval (low, high). ``covariance`` and ``correlation`` are (k, k)
    arrays in the order of ``names``; they, ``std`` and ``intervals`` are None where they
    are not defined (a singular J^T W J, or unit weights with no degrees of freedom). An
    interval end is None where the profile does not cross its threshold before the
    parameter's bound, or that bound where the physics allows it (1 for eps). ``residuals`` are
    (mu - mu_model)/sigma at the optimum, data minus model
    (mu - mu_model with unit weights).

    ``p_value`` is the goodness of fit: P(chi^2_dof >= chi2), the chi^2 distribution's
    survival function at the fit's chi^2, defined only with absolute weights (``mu_err``)
    and dof > 0; otherwise None, and ``p_value_reason`` says why. A small p-value is a
    finding about the model (``misfit``), not a failed fit: it changes neither ``status``
    nor ``trusted``.

    ``status`` says how the search ended (`Status.CONVERGED`: the optimum is located), and ``identifiability``
    whether the data determine every parameter there (``located``: both); ``trusted`` is ``located`` with no
    ``doubts``, the data's warnings on a column whose unit they do not state
    (`granjax.data.BagnoldData.doubts`): a diameter in mm read as metres fits well. A parameter whose optimum
    lies on a physical bound (eps = 1, `ModelParameter.closed`) is in ``bound`` {name: value}, not in ``names``:
    the others' covariance, standard errors and intervals are those with it held there, its own interval is
    one-sided ([low, 1] for eps), and the status is `Identifiability.AT_BOUND`, a result to trust. ``dof`` and
    the information criteria count it among the k parameters estimated. ``problems`` says why not, ``notes``
    what else a reader should know; ``search`` holds how the optimum was found.
    """

    names: tuple
    values: dict
    std: dict | None
    covariance: np.ndarray | None
    correlation: np.ndarray | None
    intervals: dict | None
    chi2: float
    dof: int
    reduced_chi2: float | None
    aic: float | None
    aicc: float | None
    bic: float | None
    p_value: float | None
    p_value_reason: str
    n_points: int
    absolute_sigma: bool
    residuals: np.ndarray
    status: Status
    identifiability: Identifiability
    problems: tuple
    notes: tuple
    model: str
    fixed: dict
    per: dict
    nu_max: float
    start: tuple
    local_minima: tuple
    search: Search = dataclasses.field(repr=False, compare=False)
    bound: dict = dataclasses.field(default_factory=dict)
    doubts: tuple = ()
    start_names: tuple = ()
    """The names of ``start``'s values: the fit's free parameters as it began, before any settled on a bound."""

    def __getitem__(self, name):
        return self.values[name]

    @property
    def k(self) -> int:
        """The parameters estimated: the free ones and those on a physical bound (``dof`` = ``n_points`` - k)."""
        return len(self.names) + len(self.bound)

    @property
    def converged(self) -> bool:
        return self.status is Status.CONVERGED

    @property
    def located(self) -> bool:
        """The optimum is located and the data determine every parameter there."""
        return self.converged and self.identifiability in (Identifiability.IDENTIFIABLE, Identifiability.AT_BOUND)

    @property
    def trusted(self) -> bool:
        """A result to trust: `located`, on data with no doubt about their units (``doubts``)."""
        return self.located and not self.doubts

    @property
    def has_optimum(self) -> bool:
        """An optimum to rank and report: a result to trust (`trusted`), on a physical bound or inside."""
        return self.trusted

    @property
    def message(self) -> str:
        message = (f"{self.status.message}, and {self.identifiability.message}" if self.located
                   else self.status.message if not self.converged else self.identifiability.message)
        return message + (f"; but the data look mis-scaled: {'; '.join(self.doubts)}" if self.doubts else "")

    @property
    def cause(self) -> str:
        """The likely cause where the result is not to be trusted: the start, or the data."""
        if self.doubts:  # the likelier cause, where the fit fails as well
            return ("the data: a column whose unit they do not state (SI taken), or a spreadsheet's column under [%], "
                    "lies outside its plausible range; "
                    "state its unit, in its header (NAME [UNIT]) or by --unit NAME=UNIT (units= in Python), or, for a "
                    "cell formatted as percent that holds its fraction, drop the [%]: a stated unit, SI included, is "
                    "taken as meant")
        # A parameter at the edge of its range is the data's doing, however the search ended there.
        return (self.status.cause if not self.converged and self.identifiability is not Identifiability.ON_BOUND
                else self.identifiability.cause)

    @property
    def misfit(self) -> str:
        """One line where chi^2 is improbable under mu_err, else "": p < `MISFIT_P_VALUE` (the model does not
        describe the data within mu_err), or P(chi^2_dof <= chi2) below it (the scatter is far below mu_err)."""
        if self.p_value is None:
            return ""
        if self.p_value < MISFIT_P_VALUE:
            return (f"chi2 = {self.chi2:.4g} on {self.dof} dof (p = {self.p_value:.2g} < {MISFIT_P_VALUE:g}): the "
                    "model does not describe the data within mu_err (a finding about the model or the errors, not a "
                    "failed fit)")
        below = chi2_distribution(self.chi2, self.dof)
        if below < MISFIT_P_VALUE:
            return (f"chi2 = {self.chi2:.4g} on {self.dof} dof (P(chi2_dof <= chi2) = {below:.2g} < "
                    f"{MISFIT_P_VALUE:g}): the data scatter far less than mu_err says (are they standard deviations "
                    "of mu, in mu's units, and not percent or ranges?); the standard errors and intervals take mu_err "
                    "as given and are then too wide")
        return ""

    @property
    def per_label(self) -> dict:
        """{name: {label: {"value", "std"}}} for each parameter fitted per label (``per``)."""
        out = {}
        for name in self.per:
            out[name] = {}
            for label in self.search.problem.labels[name]:
                key = f"{name}[{label}]"
                out[name][label] = {"value": self.values[key], "std": None if self.std is None else self.std[key]}
        return out

    def to_dict(self) -> dict:
        """The result as fit.json holds it, JSON-ready (`json_ready`): each value and standard error by name
        (``eps``, ``eps_std``, ...), the covariance and correlation in the order of ``names``, the statistics,
        the intervals {name: {level: [low, high]}}, the status and why, and how the optimum was found. No
        per-point arrays: ``residuals`` and the Jacobian stay on the result."""
        names = list(self.names)
        intervals = None if self.intervals is None else {
            name: {level: list(ends) for level, ends in levels.items()} for name, levels in self.intervals.items()}
        return json_ready({
            **self.values,
            **{f"{name}_std": None if self.std is None else self.std[name] for name in names},
            **{f"{name}_std": None for name in self.bound},
            "names": names, "bound": self.bound,
            "covariance": self.covariance, "correlation": self.correlation,
            "chi2": self.chi2, "dof": self.dof, "reduced_chi2": self.reduced_chi2, "aic": self.aic, "aicc": self.aicc,
            "bic": self.bic,
            "p_value": self.p_value, "p_value_reason": self.p_value_reason or None, "misfit": self.misfit or None,
            "intervals": intervals,
            "n_points": self.n_points, "absolute_sigma": self.absolute_sigma, "nu_max": self.nu_max,
            "model": self.model, "fixed": self.fixed, "per": self.per_label, "per_columns": self.per,
            "start": dict(zip(self.start_names, self.start)),
            "status": self.status.value, "identifiability": self.identifiability.value, "converged": self.converged,
            "trusted": self.trusted, "message": self.message, "cause": self.cause or None,
            "problems": list(self.problems), "notes": list(self.notes), "doubts": list(self.doubts),
            "local_minima": [{"values": m.values, "chi2": m.chi2, "delta_chi2": m.delta_chi2}
                             for m in self.local_minima],
            "optimizer": self.search.optimizer, "tolerance": self.search.tolerance,
            "iterations": self.search.iterations,
        })

    def with_timings(self, **timings) -> FitResult:
        return dataclasses.replace(self, search=dataclasses.replace(self.search,
                                                                    timings=dict(self.search.timings, **timings)))

    def unprofiled(self) -> FitResult:
        """The result of a fit without intervals: `Identifiability.WIDE` where a parameter's value +- 1.96 standard
        errors passes an end of its range that the physics does not allow (a -> 0; eps = 1 is allowed). The curvature
        alone cannot tell a parameter the data bound from one they leave free (every point but a few below its onset
        N0, say), which the profile likelihood would find."""
        if self.std is None or self.identifiability is not Identifiability.IDENTIFIABLE:
            return self
        problem, wide = self.search.problem, []
        for name, base, transform in zip(self.names, problem.bases, problem.transforms):
            value, reach, closed = self.values[name], NORMAL_95 * self.std[name], problem.model.parameter(base).closed
            if (value - reach <= transform.low and not closed[0]) or (value + reach >= transform.high and not closed[1]):
                wide.append(f"{name} = {value:.4g} +- {self.std[name]:.3g}: 1.96 standard errors pass an end of its "
                            f"range ({transform.low:g}, {transform.high:g}); only the profile likelihood (intervals=True) "
                            "can say whether the data bound it")
        if not wide:
            return self
        return dataclasses.replace(self, identifiability=Identifiability.WIDE, problems=self.problems + tuple(wide))

    def with_intervals(self, intervals, notes=(), edges=()) -> FitResult:
        """The result with its profile-likelihood intervals; UNBOUNDED where one stays open at a level towards an edge
        of the range the physics does not have: the data then allow a parameter out to that edge at that
        confidence, whatever its curvature says (an end open at eps = 1 is a one-sided interval). ``edges``:
        a line for each parameter whose profile is as low at an edge the physics does not have as at the optimum
        (`granjax.fit._profile.runs_to_the_edge`): ON_BOUND, no optimum inside the range."""
        identifiability, problems = self.identifiability, self.problems + tuple(edges)
        if edges:
            identifiability = Identifiability.ON_BOUND
        problem = self.search.problem
        for name, levels in (intervals or {}).items():
            # An end open towards an edge the physics has (eps = 1) is a one-sided interval; towards one it has not
            # (a -> 0 or infinity) the data leave the parameter free that way, whatever its curvature says.
            j = problem.names.index(name) if name in problem.names else None
            open_at = [(level, side) for level, ends in levels.items() for side, end in enumerate(ends)
                       if end is None and not (j is not None and physical_bound(problem, j, side))]
            if open_at:
                level, side = open_at[0]
                sides = {side for _, side in open_at}
                where = "both ends" if len(sides) == 2 else ("the low end", "the high end")[side]
                problems += (f"the profile likelihood of {name} stays below its {level} threshold out to {where} "
                             "of its range, an edge the physics does not have: the data do not determine it",)
                if identifiability is Identifiability.IDENTIFIABLE:
                    identifiability = Identifiability.UNBOUNDED
        return dataclasses.replace(self, intervals=intervals, notes=self.notes + tuple(notes),
                                   identifiability=identifiability, problems=problems)

    def report(self, synthetic: bool = False) -> str:
        """A compact printed report: values +- standard errors, intervals, correlations, statistics, status."""
        lines = []
        if synthetic:
            lines.append("SYNTHETIC DATA (made by a model, not measured): a test of the machinery, not of the physics.")
        # Where scipy's trust region moved the rows first (many points, per-label copies), the optimizer's
        # iterations alone would understate the search: its iterates are counted too.
        moved = self.search.history.get("stage", []).count("least_squares")
        after = f", after {moved} of scipy's least_squares" if moved else ""
        lines.append(f"model {self.model}, optimizer {self.search.optimizer}: {self.message} "
                     f"({self.search.iterations} iterations{after})")
        if not self.trusted:
            lines.append(f"  likely cause: {self.cause}")
        sigma = "absolute (mu_err)" if self.absolute_sigma else "unit weights, scaled by reduced chi^2"
        lines.append(f"{self.n_points} points, weights: {sigma}, nu_max = {self.nu_max:g}")
        for name in self.names:
            std = None if self.std is None else self.std[name]
            text = f"  {name:<12} = {shown(self.values[name], std, least=8)}"
            text += f" +/- {std:.3g}" if std is not None else "  (no standard error)"
            if self.intervals is not None and name in self.intervals:
                for level, (low, high) in self.intervals[name].items():
                    text += f"   {level}: [{_end(low, std)}, {_end(high, std)}]"
            lines.append(text)
        for name, value in self.bound.items():
            held = "; the others' errors with it held there" if self.names else ""
            text = f"  {name:<12} = {value:.8g} (on its physical bound{held})"
            if self.intervals is not None and name in self.intervals:
                for level, (low, high) in self.intervals[name].items():
                    # Digits by the interval's width, as no standard error gives them: 1 - 1e-8 is not 1.
                    width = None if None in (low, high) else high - low
                    text += f"   {level}: [{_end(low, width)}, {_end(high, width)}]"
            lines.append(text)
        for name, value in self.fixed.items():
            lines.append(f"  {name:<12} = {format_value(value)} (fixed)")
        if self.correlation is not None and len(self.names) > PRINTED_CORRELATIONS:
            lines.append(f"  correlations of the {len(self.names)} parameters: in fit.json (to_dict)")
        elif self.correlation is not None:
            for i, j in zip(*np.triu_indices(len(self.names), 1)):
                lines.append(f"  correlation({self.names[i]}, {self.names[j]}) = {self.correlation[i, j]:+.4f}")
        reduced = "undefined" if self.reduced_chi2 is None else f"{self.reduced_chi2:.4g}"
        criteria = "" if self.aic is None else (
            f", AIC = {self.aic:.4g}" + ("" if self.aicc is None else f", AICc = {self.aicc:.4g}")
            + f", BIC = {self.bic:.4g}")
        lines.append(f"  chi2 = {self.chi2:.6g}, dof = {self.dof}, reduced chi2 = {reduced}{criteria}")
        lines.append(f"  goodness of fit: p = {self.p_value:.3g} (P(chi2_dof >= chi2))" if self.p_value is not None
                     else f"  goodness of fit: no p-value ({self.p_value_reason})")
        if self.misfit:
            lines.append(f"  warning: {self.misfit}")
        for minimum in self.local_minima:
            values = ", ".join(f"{name} = {value:.6g}" for name, value in minimum.values.items())
            lines.append(f"  another local minimum: {values}, chi2 higher by {minimum.delta_chi2:.3g}")
        for problem in self.problems:
            lines.append(f"  warning: {problem}")
        for note in self.notes:
            lines.append(f"  note: {note}")
        return "\n".join(lines)


def _end(value, std=None):
    """An interval's end as printed (`shown`); "bound" where the profile does not cross before the bound."""
    return "bound" if value is None else shown(value, std)


def json_ready(value):
    """A copy of ``value`` that `json.dump` writes as strict JSON: arrays to lists, NumPy scalars to numbers,
    tuples to lists, NaN and infinities to None (null)."""
    if isinstance(value, dict):
        return {str(key): json_ready(item) for key, item in value.items()}
    if isinstance(value, np.ndarray):
        return json_ready(value.tolist())
    if isinstance(value, (list, tuple)):
        return [json_ready(item) for item in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    return value


def build(problem, polished, *, optimizer, tolerance, start, local_minima, history, timings, notes=()):
    """The `FitResult` of the best polished seed: statistics, identifiability and status, computed once."""
    z, r, J_z = polished.z, np.asarray(polished.r), np.asarray(polished.J)
    theta = problem.natural(z)
    with np.errstate(divide="ignore", invalid="ignore"):
        # On a bound at float precision (eps = 1 to the last digit) d theta/dz is 0: J is not finite there, and
        # `_singular` says so.
        J = J_z / problem.derivative(z)[None, :]
    n, k = len(r), problem.k
    chi2 = float(r @ r)
    fitted = statistics(chi2, n, k, problem.absolute_sigma, problem.chi2_floor)
    reduced = fitted["reduced_chi2"]
    notes = (*notes, *criteria_notes(fitted, n, k, problem.absolute_sigma))
    values = dict(zip(problem.names, (float(x) for x in theta)))

    problems, status = [], polished.status
    on_kinks = points_at_onset(problem, z) if polished.kink else {}
    if on_kinks:
        J, unclamped = sides_of_the_kink(problem, z, J, on_kinks)
        notes = (*notes, kink_note(problem, J, unclamped, on_kinks))
    on_bound = _on_bound(problem, theta)
    if on_bound:
        problems += on_bound
    fisher = J.T @ J
    covariance = std = correlation = None
    singular = _singular(problem, J)
    if singular:
        problems.append(singular)
    identifiability = (Identifiability.ON_BOUND if on_bound else Identifiability.SINGULAR if singular
                       else Identifiability.IDENTIFIABLE)
    if status is not Status.CONVERGED and status is not Status.SINGULAR:
        ended_on_a_kink = at_onset(problem, polished.z) if status is not Status.NONFINITE else {}
        if ended_on_a_kink:
            # The Gauss-Newton distance assumes chi^2 smooth at the end: on a kink it says nothing.
            tested = (" and no minimum on that kink passes the test of its multipliers" if status is Status.STALLED
                      else "")
            problems.append(f"{polished.status.message}, where {len(ended_on_a_kink)} data point(s) sit at their "
                            f"onset N0 (a kink of chi^2){tested}: the distance to the optimum is unknown")
        else:
            problems.append(f"{polished.status.message}; the estimated distance to the optimum is "
                            f"{polished.distance:.2g} standard errors, above the tolerance {tolerance:g}")
            problems += _beyond_the_scan(problem, polished, theta)
    if not singular:
        if problem.absolute_sigma or reduced is not None:
            covariance = np.linalg.inv(fisher) * (1.0 if problem.absolute_sigma else reduced)
            errors = np.sqrt(np.diag(covariance))
            std = dict(zip(problem.names, (float(x) for x in errors)))
            correlation = covariance / np.outer(errors, errors)
        else:
            problems.append(f"{n} points leave no degrees of freedom for {k} parameters: the standard errors are "
                            "undetermined (with unit weights they are scaled by the reduced chi^2, and there is none)")
    return FitResult(
        names=problem.names, values=values, std=std, covariance=covariance, correlation=correlation, intervals=None,
        chi2=chi2, **fitted, n_points=n, absolute_sigma=problem.absolute_sigma,
        residuals=-r, status=status, identifiability=identifiability, problems=tuple(problems), notes=tuple(notes),
        model=problem.model.name, fixed=dict(problem.fixed), per=dict(problem.per), nu_max=problem.nu_max,
        start=tuple(start), start_names=problem.names if len(start) else (), local_minima=tuple(local_minima),
        search=Search(optimizer=optimizer, tolerance=tolerance, iterations=polished.iterations, history=history,
                      timings=dict(timings), jacobian=J, problem=problem),
        doubts=tuple(problem.data.doubts),
    )


CRITERIA_NOTES = ("the data are fitted to the rounding of mu (chi^2 at its floor): AIC and BIC are undefined",
                  "{n} points for K = {K} parameters estimated{sigma}: AICc = AIC + 2K(K+1)/(n-K-1) is undefined "
                  "(n <= K + 1)")


def criteria_notes(fitted, n, k, absolute_sigma) -> tuple:
    """The note on an information criterion that `statistics` (``fitted``) leaves undefined, if any."""
    floor, few = CRITERIA_NOTES
    if fitted["aic"] is None:
        return (floor,)
    sigma = "" if absolute_sigma else " (sigma among them)"
    return (few.format(n=n, K=counted_parameters(k, absolute_sigma), sigma=sigma),) if fitted["aicc"] is None else ()


def bounds_reached(problem, theta) -> list[tuple[int, int]]:
    """(index, end) of each free parameter within `BOUND_MARGIN` of an end of its range: end 0 the low one,
    1 the high one (on a log scale, beyond 1e7 or within 1e-7 of its scale from the finite end)."""
    reached = []
    for j, (value, transform) in enumerate(zip(theta, problem.transforms)):
        low, high = transform.low, transform.high
        if math.isfinite(low) and math.isfinite(high):
            if min(value - low, high - value) < BOUND_MARGIN * (high - low):
                reached.append((j, int(high - value < value - low)))
        else:
            base = low if math.isfinite(low) else high
            distance = abs(value - base)
            if distance == 0 or abs(math.log(distance)) > -math.log(BOUND_MARGIN):
                # Near the finite end, or far from it (towards the infinite one).
                towards_finite = distance == 0 or distance < 1
                reached.append((j, int(towards_finite != math.isfinite(low))))
    return reached


def physical_bound(problem, index, end) -> bool:
    """Whether the physics allows the parameter ``index`` to take the end ``end`` of its range
    (`ModelParameter.closed`): there the optimum is a constrained one, elsewhere it is not an optimum."""
    return bool(problem.model.parameter(problem.bases[index]).closed[end])


def _on_bound(problem, theta):
    messages = []
    for j, end in bounds_reached(problem, theta):
        name, value, transform = problem.names[j], theta[j], problem.transforms[j]
        kind = ("a physical bound; no constrained optimum was confirmed there" if physical_bound(problem, j, end)
                else "a bound the physics does not have, so no optimum")
        messages.append(f"{name} = {value:.10g} ends on the edge of its range ({transform.low:g}, "
                        f"{transform.high:g}), {kind}: not identifiable from these data")
    return messages


def heading_out(problem, polished) -> list[tuple[int, int]]:
    """(index, end) of each parameter that a fit which stopped short left outside the global scan's range, still
    moving away from it (its Gauss-Newton step there points outwards): end 0 towards the low end, 1 the high one."""
    if not (np.all(np.isfinite(polished.J)) and np.all(np.isfinite(polished.r)) and np.all(np.isfinite(polished.z))):
        return []  # on a bound to the last digit (z infinite) or where r is not finite: no step to read
    step = np.linalg.lstsq(polished.J, -polished.r, rcond=None)[0]
    return [(j, int(polished.z[j] > high)) for j, (low, high) in enumerate(problem.scan_ranges())
            if (polished.z[j] < low and step[j] < 0) or (polished.z[j] > high and step[j] > 0)]


def _beyond_the_scan(problem, polished, theta):
    """A line per parameter `heading_out` of the scan's range: the data may push it to an edge."""
    lines = []
    for j, end in heading_out(problem, polished):
        scan = problem.model.parameter(problem.bases[j]).scan
        edge = (problem.transforms[j].low, problem.transforms[j].high)[end]
        lines.append(f"{problem.names[j]} = {theta[j]:.3g} lies outside the global scan's range ({scan[0]:g} to "
                     f"{scan[1]:g}), and the fit was still moving it towards {edge:g}: the data may push it to the "
                     "edge of its range, where the model has no optimum")
    return lines


def _singular(problem, J):
    """Why J^T W J is singular at the optimum, in the data's terms; None where it is not (or is empty: no
    parameter is free)."""
    if not J.shape[1]:
        return None
    fisher = J.T @ J
    diagonal = np.diag(fisher)
    depends = np.any(J != 0, axis=1)
    # Below its onset N0 a point sits on the clamped branch (e = 0), where mu depends on no parameter.
    verb = "lies" if depends.sum() == 1 else "lie"
    clamped = (f"; {int(depends.sum())} of the {len(J)} points {verb} above their onset N0, where mu depends on the "
               "parameters (the others sit on the clamped branch e = 0)" if not depends.all() else "")
    if not depends.any():
        clamped += (": the data say nothing of the parameters there (are the flow columns in the units they say, or "
                    "does the optimum lie beyond the global scan? --start can begin nearer it)")
    if np.any(~np.isfinite(fisher)):
        return "J^T W J is not finite at the optimum"
    if np.any(diagonal <= 0):
        names = ", ".join(name for name, d in zip(problem.names, diagonal) if d <= 0)
        return f"J^T W J is singular: mu depends on {names} at no data point{clamped}"
    scaled = fisher / np.sqrt(np.outer(diagonal, diagonal))
    condition = np.linalg.cond(scaled)
    if not condition < CONDITION_LIMIT:
        return (f"J^T W J is singular (condition number {condition:.3g}): the parameters are not separately "
                f"determined{clamped}")
    return None
