"""Stiff and extreme cases: accuracy in two tiers, no NaN or inf, finite derivatives, NaN out of domain."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import granjax
from tests.support import stability_cases

CASES = stability_cases.built_cases()


@pytest.fixture(scope="module")
def references():
    return {case.name: ref for case, ref in stability_cases.cases()}


@pytest.fixture(scope="module")
def evaluated():
    case_list = list(CASES)
    results = stability_cases.evaluate(case_list + stability_cases.widened(case_list))
    representable = stability_cases.representable_hessian(case_list, results)
    results = results[:len(case_list)]
    return dict(zip((case.name for case in case_list), zip(results, representable)))


@pytest.mark.parametrize("case", CASES, ids=[case.name for case in CASES])
def test_case(case, references, evaluated):
    ref = references[case.name]
    result, representable = evaluated[case.name]
    verdict = stability_cases.check(case, ref, result)
    assert result["e"].dtype == np.float64  # (compared in float64; the dtype itself is tested below)
    bad = np.flatnonzero(~verdict["e_ok"])
    assert bad.size == 0, f"e misses its target at N={case.N[bad[0]]!r}, eps={case.eps[bad[0]]!r}"
    bad = np.flatnonzero(~verdict["mu_ok"])
    assert bad.size == 0, (
        f"mu misses its target at N={case.N[bad[0]]!r}, eps={case.eps[bad[0]]!r}, a={case.a[bad[0]]!r}, "
        f"nu={case.nu[bad[0]]!r}: {result['mu'][bad[0]]!r} vs {ref['mu'][bad[0]]!r}"
    )
    assert not verdict["nonfinite"].any(), "NaN or inf where the true value is finite"
    tier_one = verdict["tier_one"]
    assert verdict["finite_gradient"][tier_one].all(), "non-finite gradient up to N = 1e15"
    missing = tier_one & representable & ~verdict["finite_hessian"]
    assert not missing.any(), "non-finite Hessian up to N = 1e15"
    if case.dtype == np.float64:
        assert representable[tier_one].all()


@pytest.fixture(scope="module")
def masked():
    return dict(zip((case.name for case in CASES), stability_cases.masked_gradients(list(CASES))))


@pytest.mark.parametrize("case", CASES, ids=[case.name for case in CASES])
def test_masked_reverse_mode_equals_forward_mode(case, references, masked):
    """Out-of-range points, masked out of a loss, change no gradient, in reverse mode as in forward mode."""
    ref = references[case.name]
    gradients = masked[case.name]
    reverse, forward = gradients["reverse"], gradients["forward"]
    np.testing.assert_array_equal(reverse[len(case.N):], 0.0)
    assert np.array_equal(np.isfinite(reverse), np.isfinite(forward))
    agree = stability_cases.masked_agreement(case, ref, gradients)
    assert agree.all(), (reverse[~agree], forward[~agree])


def test_mixed_precision_promotes_to_float64():
    case = next(case for case in CASES if case.N_dtype is not None)
    N, eps, a, nu = case.arrays()
    assert N.dtype == jnp.float32 and eps.dtype == jnp.float64
    assert granjax.mu(N, eps, a, nu).dtype == jnp.float64


def test_float32_case_stays_float32():
    case = next(case for case in CASES if case.dtype == np.float32)
    assert granjax.mu(*case.arrays(), np.float32(0.74)).dtype == jnp.float32


@pytest.mark.parametrize(
    "argument,value",
    [("N", -1.0), ("N", np.inf), ("N", np.nan), ("eps", 0.0), ("eps", 1.0 + 2**-52), ("a", -1e-300),
     ("a", np.inf), ("nu", 0.0), ("nu", 0.74), ("nu", -1e-300), ("nu_max", 0.0)],
)
def test_out_of_domain_is_nan_never_a_number(argument, value):
    arguments = dict(N=1e300, eps=1.0, a=5.0, nu=0.4, nu_max=0.74)
    arguments[argument] = value
    for function in (granjax.restitution, granjax.mu):
        assert np.isnan(function(**arguments))
        assert np.isnan(jax.grad(lambda x: function(**dict(arguments, **{argument: x})))(value))
