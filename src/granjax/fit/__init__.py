"""Weighted least-squares fits of the model's parameters to stress ratio against Bagnold number.

Data flow: `granjax.data.BagnoldData` -> `Problem` (arrays, parameters, one compiled
kernel) -> global scan and optax polish (``_optimize``) -> `FitResult` (``_result``) ->
profile-likelihood intervals (``_profile``) -> sensitivities and curves (``_sensitivity``).
Nothing here writes files or JSON: that is the command line's business.

Needs optax (imported when a fit runs) and float64.
"""

from ._fit import DEFAULT_START, SCAN_POINTS, fit
from ._optimize import MAX_ITERATIONS, SCAN_CANDIDATES, SEEDS, TOLERANCE
from ._problem import BARNOCKI_DAVIS, MODELS, FitError, Model, ModelParameter, Points, Problem, Transform
from ._profile import LEVELS, delta_chi2_threshold, profile, profile_intervals
from ._result import FitResult, LocalMinimum, Status
from ._sensitivity import Curve, Sensitivities, curves, sensitivities

__all__ = [
    "BARNOCKI_DAVIS",
    "DEFAULT_START",
    "LEVELS",
    "MAX_ITERATIONS",
    "MODELS",
    "SCAN_CANDIDATES",
    "SCAN_POINTS",
    "SEEDS",
    "TOLERANCE",
    "Curve",
    "FitError",
    "FitResult",
    "LocalMinimum",
    "Model",
    "ModelParameter",
    "Points",
    "Problem",
    "Sensitivities",
    "Status",
    "Transform",
    "curves",
    "delta_chi2_threshold",
    "fit",
    "profile",
    "profile_intervals",
    "sensitivities",
]
