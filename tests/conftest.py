"""Test-wide settings: float64 on, and strict dtype and rank promotion.

Strict promotion makes silent float32/float64 mixing and accidental broadcasting fail
here rather than in users' hands; granjax promotes explicitly and must run under it.
"""

import jax

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_dtype_promotion", "strict")
jax.config.update("jax_numpy_rank_promotion", "raise")
