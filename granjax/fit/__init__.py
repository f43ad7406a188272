"""Weighted least-squares fits of the model's parameters to stress ratio against Bagnold number.

Data flow: `granjax.data.BagnoldData` -> `Problem` (arrays, parameters, one compiled
kernel) -> global scan (``_scan``) -> optax's L-BFGS, with the active set on chi^2's kinks
(``_optimize``, ``_kinks``) -> `FitResult` (``_result``, with ``_statistics``) ->
profile-likelihood intervals (``_profile``) -> sensitivities and curves (``_sensitivity``) ->
the fitted curve's standard error (``_prediction``); several models on the same data -> `Comparison` (``_compare``).
Nothing here writes files: the results give their records (``to_dict``), the command line writes them.

Needs optax and scipy (imported when a fit runs) and float64.
"""

from ._compare import AIC_TIE, Comparison, LikelihoodRatio, compare, likelihood_ratio
from ._fit import DEFAULT_START, fit
from ._errors import FitError
from ._optimize import MAX_ITERATIONS, SEEDS, TOLERANCE
from ._models import BARNOCKI_DAVIS, EXPONENTIAL, MODELS, ClosureStressRatio, Model, ModelParameter, closure_model
from ._prediction import Prediction, predicted, prediction
from ._problem import Points, Problem, residuals
from ._profile import profile, profile_intervals, tangent_rises
from ._result import FitResult, Identifiability, LocalMinimum, Search, Status, json_ready, shown
from ._scan import SCAN_CANDIDATES, SCAN_POINTS
from ._statistics import LEVELS, Criteria, chi2_survival, delta_chi2_threshold, information_criteria
from ._sensitivity import Curve, Sensitivities, curves, sensitivities
from ._transform import Transform

__all__ = ["AIC_TIE", "BARNOCKI_DAVIS", "DEFAULT_START", "EXPONENTIAL", "LEVELS", "MAX_ITERATIONS", "MODELS",
    "SCAN_CANDIDATES", "SCAN_POINTS", "SEEDS", "TOLERANCE", "ClosureStressRatio", "Comparison", "Criteria", "Curve",
    "FitError", "FitResult", "Identifiability", "LikelihoodRatio", "LocalMinimum", "Model", "ModelParameter",
    "Points", "Prediction", "Problem", "Search", "Sensitivities", "Status", "Transform", "closure_model",
    "chi2_survival", "compare", "curves", "delta_chi2_threshold", "fit", "information_criteria", "json_ready",
    "likelihood_ratio", "predicted", "prediction", "profile", "profile_intervals", "residuals", "sensitivities",
    "shown", "tangent_rises"]
