"""Independent references and shared cases for the tests and the benchmarks.

- `reference`: the paper's chain in mpmath at 60 digits, sharing no code with granjax.
- `scipy_fit`: the fit a user would otherwise write, scipy's least_squares with a brentq loop.
- `grids`, `stability_cases`: the parameter grids and the stiff and extreme cases.
- `synthetic`: synthetic data sets written as CSV, for the fit tests.

Importable as ``tests.support`` from the repository's root (pytest puts it on the path; the
benchmarks run as ``python -m benchmarks.<name>`` from there).
"""
