"""Figures of granjax's results: the fit's (``_fit``) and the posterior's (``_posterior``).

They read results only: the numbers drawn are computed before, by ``granjax.fit`` and
``granjax.posterior``. Each uses matplotlib's object API with the Agg canvas, so it needs no
display and changes no global matplotlib state. What every figure shares lives in ``_style``:

- colour means concentration; the marker means the fluid, by the order in which the data
  name them (the first open, the next filled, then further shapes), whatever their language;
- a user's text (labels, file and column names) is drawn literally, never parsed as mathtext;
- every title names the data file, and a synthetic data set says so across its axes;
- a band is the 95 % band unless its legend says otherwise; a residual is (mu - mu_model)/sigma.
"""

from ._fit import comparison, convergence, figure2, sensitivities
from ._posterior import corner, predictive
from ._style import BAND_Z
from ._style import shown as drawn

__all__ = ["BAND_Z", "comparison", "convergence", "corner", "drawn", "figure2", "predictive", "sensitivities"]
