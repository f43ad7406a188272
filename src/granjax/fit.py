"""Weighted least-squares fits of (eps, a) to stress ratio against Bagnold number, with optax.

Data flow: `granjax.data.BagnoldData` -> `residuals` -> optimizer -> `FitResult` -> report.

Residuals are r_i = (mu(N_i; eps, a, nu_i) - mu_i) / sigma_i, with mu(N) the inverse of
Eq. (9) composed with Eq. (6). With ``mu_err`` given, sigma = mu_err and the covariance is
absolute; without it, sigma = 1 and the covariance is scaled by the reduced chi^2
(scipy.optimize.curve_fit's ``absolute_sigma`` convention).

The optimizer works on unconstrained coordinates z = (logit eps, ln a), so eps stays in
(0, 1) and a > 0; everything reported is in natural units. It stops when the Gauss-Newton
estimate of the distance to the optimum, (g^T (J^T J)^-1 g)^(1/2) with g = J^T r, falls below
``tolerance`` standard errors (converged); or, not converged and with a warning, when
``max_iterations`` is spent, when `PATIENCE` iterations bring no new smallest distance, or
when J^T J turns singular (the data do not constrain the parameters there).

Uncertainties follow at the optimum from J = jacfwd of the residuals in natural units:
covariance (J^T J)^-1 (times the reduced chi^2 without mu_err), and profile-likelihood
intervals as lmfit's conf_interval gives them: Delta chi^2 = chi^2_1 quantile for absolute
sigma, and lmfit's F-test, Delta chi^2 = chi^2_min F_(1, n-2)(p) / (n - 2), otherwise.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import statistics
import time
import warnings

import jax
import jax.numpy as jnp
import numpy as np

from ._domain import check_parameters
from ._inverse import mu as stress_ratio_at
from .data import BagnoldData

PARAMETERS = ("eps", "a")
DEFAULT_START = (0.9, 1.0)
"""Start (eps, a) when none is given: a dissipative but not extreme dry restitution, a = 1."""
LEVELS = {"68.27%": 0.6826894921370859, "95%": 0.95}
"""Confidence levels of the profile-likelihood intervals (one standard deviation, and 95 %)."""
MAX_ITERATIONS = {"lbfgs": 500, "adam": 20000}
TOLERANCE = 1e-8
"""Stop when the estimated distance to the optimum is below this many standard errors."""
PATIENCE = 200
"""Stop, not converged, after this many iterations without a new smallest distance to the optimum."""
BOUND_MARGIN = 1e-7
"""eps within this of 0 or 1, or ln a beyond +-ln(1/BOUND_MARGIN), counts as on its bound."""
CONDITION_LIMIT = 1e12
"""J^T W J with a larger condition number (after scaling to unit diagonal) counts as singular."""


class FitError(ValueError):
    """A fit that cannot start: bad start values, or a data set the model cannot evaluate."""


@dataclasses.dataclass(frozen=True)
class FitArrays:
    """The data as the residuals need them: float arrays on the device, sigma = 1 without mu_err."""

    N: jax.Array
    nu: jax.Array
    mu: jax.Array
    sigma: jax.Array
    nu_max: float
    absolute_sigma: bool

    @classmethod
    def from_data(cls, data: BagnoldData) -> FitArrays:
        sigma = np.ones_like(data.mu) if data.mu_err is None else data.mu_err
        return cls(
            jnp.asarray(data.N), jnp.asarray(data.nu), jnp.asarray(data.mu), jnp.asarray(sigma),
            data.nu_max, data.mu_err is not None,
        )


jax.tree_util.register_dataclass(
    FitArrays, data_fields=["N", "nu", "mu", "sigma"], meta_fields=["nu_max", "absolute_sigma"]
)


def residuals(params, arrays: FitArrays):
    """(mu(N; eps, a, nu) - mu) / sigma for natural parameters ``params = (eps, a)``."""
    eps, a = params[0], params[1]
    return (stress_ratio_at(arrays.N, eps, a, arrays.nu, arrays.nu_max) - arrays.mu) / arrays.sigma


def to_natural(z):
    """(eps, a) from the optimizer's unconstrained coordinates (logit eps, ln a)."""
    return jnp.stack([jax.nn.sigmoid(z[0]), jnp.exp(z[1])])


def _natural_component(index, z):
    """`to_natural` for one coordinate, on the host (plain floats, no dispatch)."""
    return 1 / (1 + math.exp(-z)) if index == 0 else math.exp(z)


def _unconstrained(eps, a):
    """The inverse of `to_natural`, on the host."""
    return np.array([math.log(eps / (1 - eps)), math.log(a)])


def _residuals_and_jacobian(z, arrays):
    """r and dr/dz at unconstrained z, and dr/d(eps, a): forward mode, two tangents for two parameters."""
    params = to_natural(z)
    r = residuals(params, arrays)
    J = jax.jacfwd(residuals)(params, arrays)
    return r, J * jnp.stack([params[0] * (1 - params[0]), params[1]])[None, :], J


# chi^2/2 with its gradient from forward mode (J^T r), not reverse mode: with two parameters
# that is cheaper to run and to compile, and it is the J the diagnostics need anyway.
@jax.custom_vjp
def _half_chi2(z, arrays):
    r = residuals(to_natural(z), arrays)
    return 0.5 * jnp.dot(r, r)


def _half_chi2_forward(z, arrays):
    r, J_z, _ = _residuals_and_jacobian(z, arrays)
    return 0.5 * jnp.dot(r, r), (J_z.T @ r, arrays)


def _half_chi2_backward(saved, cotangent):
    gradient, arrays = saved
    return cotangent * gradient, jax.tree_util.tree_map(jnp.zeros_like, arrays)


_half_chi2.defvjp(_half_chi2_forward, _half_chi2_backward)


def _diagnose(z, arrays):
    """At z: chi^2/2, its gradient, the estimated distance to the optimum, r and dr/d(eps, a).

    The distance is the Gauss-Newton (Newton-decrement) estimate (g^T (J^T J)^-1 g)^(1/2)
    in the unconstrained coordinates, g = J^T r, divided by the reduced chi^2's square root
    when the weights are unit (the errors then scale with it), i.e. in standard errors.
    """
    r, J_z, J = _residuals_and_jacobian(z, arrays)
    g = J_z.T @ r
    chi2 = jnp.dot(r, r)
    scale = 1.0 if arrays.absolute_sigma else jnp.maximum(chi2 / jnp.maximum(r.size - 2, 1), 1e-300)
    # g^T M^-1 g for the symmetric 2 x 2 M = J^T J in closed form (no LAPACK call to trace).
    (p, q), (_, s) = J_z.T @ J_z
    decrement = (s * g[0] ** 2 - 2 * q * g[0] * g[1] + p * g[1] ** 2) / (p * s - q * q)
    return 0.5 * chi2, g, jnp.sqrt(jnp.abs(decrement) / scale), r, J


@functools.cache
def _optimizer(name: str, learning_rate: float):
    import optax

    if name == "lbfgs":
        return optax.lbfgs()
    if name == "adam":
        # A decaying step lets Adam settle on the optimum instead of circling it at the
        # scale of its learning rate.
        schedule = optax.exponential_decay(learning_rate, transition_steps=1000, decay_rate=0.5)
        return optax.adam(schedule)
    raise ValueError(f"optimizer must be 'lbfgs' or 'adam', not {name!r}")


@functools.cache
def _step(name: str, learning_rate: float):
    """One jitted iteration: diagnostics at z, then the optimizer's update."""
    import optax

    optimizer = _optimizer(name, learning_rate)

    @jax.jit
    def step(z, state, arrays):
        value, grad, distance, r, J = _diagnose(z, arrays)
        if name == "lbfgs":
            loss = functools.partial(_half_chi2, arrays=arrays)
            updates, state = optimizer.update(grad, state, z, value=value, grad=grad, value_fn=loss)
        else:
            updates, state = optimizer.update(grad, state, z)
        return optax.apply_updates(z, updates), state, (2 * value, distance, r, J)

    return jax.jit(optimizer.init), step


@dataclasses.dataclass
class FitResult:
    """The outcome of `fit`, in natural units, with the conventions of scipy and lmfit.

    ``covariance``, the standard errors, ``correlation`` and ``intervals`` are None where
    the parameters are not identifiable (``identifiable`` False, reasons in ``problems``).
    ``intervals[name][level]`` is (low, high); an end is None where the profile does not
    cross the threshold before the parameter's bound.
    """

    eps: float
    a: float
    eps_std: float | None
    a_std: float | None
    covariance: list | None
    correlation: float | None
    chi2: float
    dof: int
    reduced_chi2: float
    aic: float
    bic: float
    intervals: dict | None
    n_points: int
    converged: bool
    iterations: int
    optimizer: str
    message: str
    identifiable: bool
    problems: list
    absolute_sigma: bool
    start: tuple
    history: dict
    timings: dict

    def summary(self) -> dict:
        """The JSON-ready fields (no history)."""
        fields = dataclasses.asdict(self)
        fields.pop("history")
        return fields

    def report(self, synthetic: bool = False) -> str:
        """A compact printed report: values +- standard errors, intervals, correlation, statistics."""
        lines = []
        if synthetic:
            lines.append("SYNTHETIC DATA: this fit recovers the parameters the data were made with.")
        status = "converged" if self.converged else "NOT CONVERGED"
        lines.append(f"optimizer {self.optimizer}: {status} after {self.iterations} iterations ({self.message})")
        sigma = "absolute (mu_err)" if self.absolute_sigma else "unit weights, scaled by reduced chi^2"
        lines.append(f"{self.n_points} points, weights: {sigma}")
        for name in PARAMETERS:
            value, std = getattr(self, name), getattr(self, f"{name}_std")
            text = f"  {name:<4} = {value:.8g}"
            text += f" +/- {std:.3g}" if std is not None else "  (no standard error: not identifiable)"
            if self.intervals is not None:
                for level, (low, high) in self.intervals[name].items():
                    text += f"   {level}: [{_end(low)}, {_end(high)}]"
            lines.append(text)
        if self.correlation is not None:
            lines.append(f"  correlation(eps, a) = {self.correlation:+.4f}")
        lines.append(
            f"  chi2 = {self.chi2:.6g}, dof = {self.dof}, reduced chi2 = {self.reduced_chi2:.4g}, "
            f"AIC = {self.aic:.4g}, BIC = {self.bic:.4g}"
        )
        for problem in self.problems:
            lines.append(f"  warning: {problem}")
        return "\n".join(lines)


def _end(value):
    return "bound" if value is None else f"{value:.6g}"


def fit(
    data: BagnoldData,
    optimizer: str = "lbfgs",
    start=None,
    max_iterations: int | None = None,
    tolerance: float = TOLERANCE,
    learning_rate: float = 0.05,
    intervals: bool = True,
) -> FitResult:
    """Fit eps and a to a data set by minimising chi^2 with optax.

    **Arguments:**
    - ``data``: a validated `granjax.data.BagnoldData`.
    - ``optimizer``: ``"lbfgs"`` (optax.lbfgs with its zoom line search) or ``"adam"``.
    - ``start``: (eps, a) to start from, eps in (0, 1) and a > 0; default `DEFAULT_START`.
    - ``max_iterations``: default `MAX_ITERATIONS` of the optimizer.
    - ``tolerance``: the convergence test, in standard errors (module docstring).
    - ``learning_rate``: Adam's initial step (halved every 1000 steps).
    - ``intervals``: compute the profile-likelihood intervals.

    **Returns:** a `FitResult`. A fit that stops without converging warns (RuntimeWarning)
    and has ``converged=False``.

    **Raises:** `FitError` for an invalid start, or one at which chi^2 is not finite.
    """
    if optimizer not in MAX_ITERATIONS:
        raise FitError(f"optimizer must be one of {', '.join(MAX_ITERATIONS)}, not {optimizer!r}")
    start = tuple(float(x) for x in (DEFAULT_START if start is None else start))
    _check_start(start)
    arrays = FitArrays.from_data(data)
    z = jnp.asarray(_unconstrained(*start))
    max_iterations = MAX_ITERATIONS[optimizer] if max_iterations is None else max_iterations

    timer = time.perf_counter()
    initialise, step = _step(optimizer, learning_rate)
    # optax mixes int32 and int64 counters internally; granjax's own code also runs under
    # strict promotion, optax's only under the standard rules.
    with jax.numpy_dtype_promotion("standard"):
        state = initialise(z)
        compiled_step = step.lower(z, state, arrays).compile()
    compile_seconds = time.perf_counter() - timer

    history = {"seconds": [], "chi2": [], "eps": [], "a": [], "distance": []}
    timer = time.perf_counter()
    converged, message, iterations = False, f"stopped after max_iterations = {max_iterations}", max_iterations
    best_distance, since_best = math.inf, 0
    for iteration in range(max_iterations + 1):
        z_next, state_next, diagnostics = compiled_step(z, state, arrays)
        chi2, distance = float(diagnostics[0]), float(diagnostics[1])
        z_host = np.asarray(z)
        eps, a = _natural_component(0, z_host[0]), _natural_component(1, z_host[1])
        _record(history, time.perf_counter() - timer, chi2, eps, a, distance)
        if not math.isfinite(chi2):
            if iteration == 0:
                raise FitError(f"chi^2 is not finite at the start eps = {start[0]:g}, a = {start[1]:g}")
            iterations, message = iteration, "chi^2 became non-finite"
            break
        if not math.isfinite(distance):
            iterations = iteration
            message = "J^T J is singular at these parameters: the data do not constrain eps and a here"
            break
        if distance <= tolerance:
            converged, iterations = True, iteration
            message = f"estimated distance to the optimum {distance:.2g} <= {tolerance:g} standard errors"
            break
        best_distance, since_best = (distance, 0) if distance < best_distance else (best_distance, since_best + 1)
        if since_best >= PATIENCE:
            iterations = iteration
            message = (f"no progress in {PATIENCE} iterations; the estimated distance to the optimum is "
                       f"{best_distance:.2g} standard errors, above the tolerance {tolerance:g}")
            break
        if iteration < max_iterations:
            z, state = z_next, state_next
    fit_seconds = time.perf_counter() - timer

    result = _statistics(diagnostics, arrays, converged, iterations, optimizer, message, start, history)
    result.timings.update(compile=compile_seconds, fit=fit_seconds)
    if intervals and result.identifiable:
        timer = time.perf_counter()
        result.intervals = profile_intervals(result, arrays)
        result.timings["intervals"] = time.perf_counter() - timer
    if not converged:
        warnings.warn(f"the {optimizer} fit did not converge: {message}", RuntimeWarning, stacklevel=2)
    return result


def _check_start(start):
    if len(start) != 2:
        raise FitError(f"start must be two numbers eps,a; got {len(start)}")
    try:
        check_parameters(eps=start[0], a=start[1])
    except ValueError as error:
        raise FitError(f"invalid start: {error}") from None
    if not (start[0] < 1 and math.isfinite(start[1])):
        raise FitError(f"invalid start: eps must be below 1 and a finite to start a fit; got eps = {start[0]}, a = {start[1]}")


def _record(history, seconds, chi2, eps, a, distance):
    for key, value in zip(history, (seconds, chi2, eps, a, distance)):
        history[key].append(value)


def _statistics(diagnostics, arrays, converged, iterations, optimizer, message, start, history) -> FitResult:
    r, J = np.asarray(diagnostics[2]), np.asarray(diagnostics[3])
    n, k = len(r), len(PARAMETERS)
    chi2 = float(r @ r)
    dof = n - k
    reduced = chi2 / dof if dof > 0 else math.nan
    # lmfit's information criteria for least squares.
    aic = n * math.log(chi2 / n) + 2 * k
    bic = n * math.log(chi2 / n) + math.log(n) * k
    eps, a = history["eps"][iterations], history["a"][iterations]

    problems = []
    if min(eps, 1 - eps) < BOUND_MARGIN:
        problems.append(f"eps = {eps:.10g} ends on its bound of (0, 1): not identifiable from these data")
    if abs(math.log(a)) > -math.log(BOUND_MARGIN):
        problems.append(f"a = {a:.6g} runs off towards {'0' if a < 1 else 'infinity'}: not identifiable from these data")
    fisher = J.T @ J
    diagonal = np.diag(fisher)
    if np.any(~np.isfinite(fisher)) or np.any(diagonal <= 0):
        problems.append("J^T W J is singular: mu does not depend on a parameter at any data point "
                        "(are all points below the onset N0 of the grain-inertia branch?)")
    else:
        scaled = fisher / np.sqrt(np.outer(diagonal, diagonal))
        condition = np.linalg.cond(scaled)
        if not condition < CONDITION_LIMIT:
            problems.append(f"J^T W J is singular (condition number {condition:.3g}): eps and a are not separately determined")
    if dof <= 0:
        problems.append(f"{n} points leave no degrees of freedom for {k} parameters")

    covariance = eps_std = a_std = correlation = None
    if not problems:
        covariance = np.linalg.inv(fisher) * (1.0 if arrays.absolute_sigma else reduced)
        eps_std, a_std = (float(x) for x in np.sqrt(np.diag(covariance)))
        correlation = float(covariance[0, 1] / (eps_std * a_std))
        covariance = covariance.tolist()
    return FitResult(
        eps=eps, a=a, eps_std=eps_std, a_std=a_std, covariance=covariance, correlation=correlation,
        chi2=chi2, dof=dof, reduced_chi2=reduced, aic=aic, bic=bic, intervals=None, n_points=n,
        converged=converged, iterations=iterations, optimizer=optimizer, message=message,
        identifiable=not problems, problems=problems, absolute_sigma=arrays.absolute_sigma,
        start=tuple(start), history=history, timings={},
    )


# Profile likelihood --------------------------------------------------------------------

PROFILE_STEPS = 8
"""Gauss-Newton steps of the free parameter at each fixed value (warm-started; converges in 2-3)."""
PROFILE_ITERATIONS = 16
"""Steps of the search for each interval end (Newton converges in about 4 from the Gaussian guess)."""
PROFILE_REACH = 30.0
"""How far (in unconstrained units) the search for a crossing goes before it declares the bound reached."""


def delta_chi2_threshold(level: float, n_points: int, chi2_min: float, absolute_sigma: bool) -> float:
    """The rise of chi^2 that bounds a profile-likelihood interval at ``level``, as lmfit sets it."""
    if absolute_sigma:
        return statistics.NormalDist().inv_cdf((1 + level) / 2) ** 2
    dof = n_points - len(PARAMETERS)
    return chi2_min * _f_one_quantile(level, dof) / dof


def _f_one_quantile(level, dof):
    """Quantile of F(1, dof): the square of Student's t quantile at (1 + level)/2, by bisection."""

    def upper_tail(t):  # P(T > t) = I_x(dof/2, 1/2) / 2 with x = dof / (dof + t^2)
        return 0.5 * _regularised_incomplete_beta(dof / 2, 0.5, dof / (dof + t * t))

    target = (1 - level) / 2
    low, high = 0.0, 1.0
    while upper_tail(high) > target:
        low, high = high, 2 * high
    for _ in range(100):
        middle = 0.5 * (low + high)
        low, high = (middle, high) if upper_tail(middle) > target else (low, middle)
    return (0.5 * (low + high)) ** 2


def _regularised_incomplete_beta(a, b, x):
    """I_x(a, b) by its continued fraction (modified Lentz), in plain Python floats."""
    if x <= 0 or x >= 1:
        return 0.0 if x <= 0 else 1.0
    if x > (a + 1) / (a + b + 2):  # the fraction converges fast on this side only
        return 1.0 - _regularised_incomplete_beta(b, a, 1 - x)
    log_front = math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b) + a * math.log(x) + b * math.log1p(-x)
    tiny = 1e-300
    c, d = 1.0, 1.0 - (a + b) * x / (a + 1)
    d = 1.0 / (d if abs(d) > tiny else tiny)
    fraction = d
    for m in range(1, 1000):
        for numerator in (m * (b - m) * x / ((a + 2 * m - 1) * (a + 2 * m)),
                          -(a + m) * (a + b + m) * x / ((a + 2 * m) * (a + 2 * m + 1))):
            d = 1.0 + numerator * d
            d = 1.0 / (d if abs(d) > tiny else tiny)
            c = 1.0 + numerator / c
            c = c if abs(c) > tiny else tiny
            fraction *= c * d
        if abs(c * d - 1.0) < 1e-16:
            break
    return math.exp(log_front) * fraction / a


@jax.jit
def _profile(fixed_index, fixed_z, free_z, arrays):
    """chi^2 minimised over the free parameter, and its derivative in the fixed one.

    Vectorised: element k holds parameter ``fixed_index[k]`` at ``fixed_z[k]`` and starts
    the other at ``free_z[k]`` (all unconstrained). The free parameter follows by
    Gauss-Newton, each step limited to 2 so that a far start cannot jump away. At that
    minimum the profile's derivative is the partial derivative in the fixed parameter
    (the envelope theorem), one forward-mode derivative.
    """

    def one(index, fixed, free):
        def chi2_terms(fixed, free):
            z = jnp.where(index == 0, jnp.stack([fixed, free]), jnp.stack([free, fixed]))
            return residuals(to_natural(z), arrays)

        def gauss_newton(_, free):
            r, dr = jax.jvp(lambda free: chi2_terms(fixed, free), (free,), (jnp.ones_like(free),))
            return free - jnp.clip(jnp.dot(dr, r) / jnp.dot(dr, dr), -2.0, 2.0)

        free = jax.lax.fori_loop(0, PROFILE_STEPS, gauss_newton, free)
        r, dr = jax.jvp(lambda fixed: chi2_terms(fixed, free), (fixed,), (jnp.ones_like(fixed),))
        return jnp.dot(r, r), 2 * jnp.dot(r, dr)

    return jax.vmap(one)(fixed_index, fixed_z, free_z)


def profile_intervals(result: FitResult, arrays: FitArrays) -> dict:
    """Profile-likelihood intervals of each parameter at each of `LEVELS` (see the module docstring).

    All 8 ends (2 parameters x 2 levels x 2 sides) are found together, in the unconstrained
    coordinate of the fixed parameter: from the Gaussian prediction, a Newton iteration on
    Delta chi^2(x) - threshold with the profile's exact slope, kept inside a bracket that
    starts at the optimum and is widened outwards until the threshold is crossed (or the
    parameter's bound is reached, where the end is reported as None).
    """
    best_z = _unconstrained(result.eps, result.a)
    covariance_z = _covariance_unconstrained(result)
    thresholds = [delta_chi2_threshold(level, result.n_points, result.chi2, result.absolute_sigma)
                  for level in LEVELS.values()]
    searches = [(index, level, side) for index in range(2) for level in range(len(LEVELS)) for side in (-1.0, 1.0)]
    index = np.array([k for k, _, _ in searches])
    threshold = np.array([thresholds[level] for _, level, _ in searches])
    side = np.array([s for _, _, s in searches])
    std = np.sqrt(covariance_z[index, index])
    slope = covariance_z[1 - index, index] / covariance_z[index, index]  # the free parameter's conditional mean

    def excess(offset):
        fixed = best_z[index] + side * offset
        start = best_z[1 - index] + slope * side * offset
        chi2, derivative = (np.asarray(x) for x in _profile(index, fixed, start, arrays))
        return chi2 - result.chi2 - threshold, side * derivative

    inner, outer = np.zeros(len(searches)), np.full(len(searches), np.inf)
    offset = np.sqrt(threshold) * std
    for _ in range(PROFILE_ITERATIONS):
        value, derivative = excess(offset)
        inner = np.where(value < 0, offset, inner)
        outer = np.where(value >= 0, offset, outer)
        newton = offset - value / np.where(derivative > 0, derivative, np.nan)
        widened = np.minimum(2 * offset, PROFILE_REACH)
        fallback = np.where(np.isfinite(outer), 0.5 * (inner + outer), widened)
        acceptable = np.isfinite(newton) & (newton > inner) & (newton <= np.minimum(outer, PROFILE_REACH))
        # An iterate on the crossing itself is the answer (bisecting away from it is not).
        on_crossing = np.abs(value) <= 1e-12 * threshold
        offset = np.where(on_crossing, offset, np.where(acceptable, newton, fallback))
    value, _ = excess(offset)
    crossed = np.abs(value) <= 1e-6 * threshold

    intervals = {name: {} for name in PARAMETERS}
    for k, (parameter, level, side_k) in enumerate(searches):
        end = _natural_component(parameter, best_z[parameter] + side_k * offset[k]) if crossed[k] else None
        ends = intervals[PARAMETERS[parameter]].setdefault(list(LEVELS)[level], [None, None])
        ends[0 if side_k < 0 else 1] = end
    return {name: {level: tuple(ends) for level, ends in levels.items()} for name, levels in intervals.items()}


def _covariance_unconstrained(result):
    """The covariance in (logit eps, ln a): the natural one through the transformation's Jacobian."""
    scale = np.array([1 / (result.eps * (1 - result.eps)), 1 / result.a])
    return np.asarray(result.covariance) * np.outer(scale, scale)


# Sensitivities -------------------------------------------------------------------------


@jax.jit
def _sensitivity(N, nu, eps, a, nu_max):
    def mu_at(eps, a):
        return stress_ratio_at(N, eps, a, nu, nu_max)

    dmu_deps, dmu_da = jax.jacfwd(mu_at, argnums=(0, 1))(eps, a)
    return mu_at(eps, a), dmu_deps, dmu_da


def sensitivities(result: FitResult, data: BagnoldData, points_per_curve: int = 200) -> dict:
    """d mu/d eps and d mu/d a at the fitted parameters: at every data point, and along a fine N grid.

    **Returns:** ``{"points": {N, nu, mu, dmu_deps, dmu_da}, "curves": {nu: {N, mu, dmu_deps, dmu_da}}}``,
    lists of floats; the grid spans the data's N range widened by a factor 3 each way, at
    each concentration in the data.
    """
    grid = np.geomspace(data.N.min() / 3, data.N.max() * 3, points_per_curve)
    concentrations = np.unique(data.nu)
    # One evaluation for the points and every curve: one compilation, one dispatch.
    N = np.concatenate([data.N, np.tile(grid, len(concentrations))])
    nu = np.concatenate([data.nu, np.repeat(concentrations, len(grid))])
    mu, d_eps, d_a = (np.asarray(x) for x in _sensitivity(N, nu, result.eps, result.a, data.nu_max))

    def part(where):
        return {"N": N[where].tolist(), "mu": mu[where].tolist(),
                "dmu_deps": d_eps[where].tolist(), "dmu_da": d_a[where].tolist()}

    n = len(data.N)
    points = dict(part(slice(0, n)), nu=data.nu.tolist())
    curves = {
        f"{value:g}": part(slice(n + k * len(grid), n + (k + 1) * len(grid))) for k, value in enumerate(concentrations)
    }
    return {"points": points, "curves": curves}
