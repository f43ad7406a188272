"""Rows whose N or mu reach float64's largest values: a row that makes chi^2 overflow is named; one that does not
fits, with no NumPy warning, no empty curve and its figures drawn."""

import warnings

import numpy as np
import pandas

import granjax
from tests.support import commands


def _file(path, last_row):
    N = np.geomspace(30, 3e4, 12)
    nu = np.tile([0.4, 0.5, 0.6], 4)
    mu = np.asarray(granjax.mu(N, 0.9, 3.0, nu)) * (1 + 0.02 * np.random.default_rng(1).standard_normal(12))
    rows = ["N,mu,nu,mu_err"] + [f"{float(n)!r},{float(m)!r},{float(v)!r},{0.02 * float(m)!r}"
                                 for n, m, v in zip(N, mu, nu)]
    path.write_text("\n".join([*rows, last_row]) + "\n")
    return path


def test_a_row_whose_mu_overflows_chi2_is_named(tmp_path):
    path = _file(tmp_path / "big_mu.csv", "300,1e308,0.5,0.01")
    completed = commands.in_process("fit_bagnold", ["--data", str(path), "--no-plot", "--out", str(tmp_path / "out")])
    assert completed.returncode == 2, completed.stderr
    # The header is line 1, so the 13th point is line 14.
    assert "line 14 (N = 300, mu = 1e+308" in completed.stderr and "Traceback" not in completed.stderr


def test_a_row_at_n_1e308_fits_with_no_warning_and_full_curves(tmp_path):
    path = _file(tmp_path / "big_N.csv", "1e308,0.3,0.5,0.01")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        completed = commands.in_process("fit_bagnold", ["--data", str(path), "--out", str(tmp_path / "out")])
    assert completed.returncode == 0, completed.stderr
    # The figures are drawn, with the N axis ending short of float64's largest value (matplotlib's ticks overflow).
    for figure in ("figure2.png", "sensitivities.png", "convergence.png"):
        assert (tmp_path / "out" / figure).stat().st_size > 0
    assert not [w for w in caught if issubclass(w.category, RuntimeWarning)], [str(w.message) for w in caught]
    curves = pandas.read_csv(tmp_path / "out" / "curves.csv")
    fitted = curves[curves["curve"] == "fit"]
    assert np.isfinite(fitted["N"]).all() and fitted["N"].max() == 1e308
    assert fitted[["mu_model", "mu_model_std"]].notna().all().all()
