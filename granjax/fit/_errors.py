"""The one error of granjax.fit: a fit that cannot start."""

__all__ = ["FitError"]


class FitError(ValueError):
    """A fit that cannot start: bad arguments, or a data set the model cannot evaluate."""
