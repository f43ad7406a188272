"""Closures beyond the paper's: the exponential law, a user's law and a correlation length.

Against `tests.support.closure_reference` (mpmath, 60 digits, another unknown and another
solver). Targets (closures issue), as the core's: float64 mu to 1e-14 relative and e to
1e-14 relative plus 4e-15 absolute; float32 1e-5. Beyond the core's form, e is also held
to a purely relative bound wherever it is a normal number: 1e-14 plus 4 ulp times the
condition number u = a/St of e(N) (``granjax._closures``, Conditioning), the error of
rounding N's own last bit; no float64 evaluation can do better, and where u <= 10 this is
the 1e-14 the issue asks for.
"""

import functools
import itertools
import re

import jax
import jax.numpy as jnp
import mpmath as mp
import numpy as np
import pytest

import granjax
from granjax import data, fit
from tests.support import closure_reference as reference
from tests.support import derivatives, grids

TARGET = {np.float64: (1e-14, 1e-14, 4e-15), np.float32: (1e-5, 1e-5, 4e-6)}
N_VALUES = [1e-3, 0.1, 10.0, 300.0, 1e4, 1e7, 1e11, 1e15]


def exponential_grid(dtype):
    points = itertools.product(N_VALUES, grids.EPS, grids.A, grids.NU)
    return np.array(list(points), dtype=dtype)


@functools.cache
def exponential_reference(dtype):
    points = exponential_grid(dtype)
    nu_max = float(dtype(0.74))
    e, mu, u = [], [], []
    for N, eps, a, nu in points.astype(np.float64):
        e_ref, mu_ref, St = reference.inverse(N, eps, nu, reference.exponential, law_parameters={"a": a},
                                              nu_max=nu_max)
        e.append(float(e_ref))
        mu.append(float(mu_ref))
        u.append(float(mp.mpf(a) / St) if St != 0 else np.inf)
    return points, np.array(e), np.array(mu), np.array(u)


def _describe(points, index):
    return "N={!r}, eps={!r}, a={!r}, nu={!r}".format(*points[index])


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_exponential_law_matches_the_reference(dtype):
    points, e_ref, mu_ref, u = exponential_reference(dtype)
    columns = [jnp.asarray(c) for c in points.T]
    e = np.asarray(granjax.restitution(*columns, dtype(0.74), law="exponential"))
    mu = np.asarray(granjax.mu(*columns, dtype(0.74), law="exponential"))
    assert e.dtype == mu.dtype == dtype
    e, mu = e.astype(np.float64), mu.astype(np.float64)
    mu_rtol, e_rtol, e_atol = TARGET[dtype]
    mu_error = np.abs(mu - mu_ref) / mu_ref
    worst = int(np.argmax(mu_error))
    assert mu_error[worst] <= mu_rtol, f"mu off by {mu_error[worst]:.3g} at {_describe(points, worst)}"
    e_excess = np.abs(e - e_ref) / (e_rtol * np.abs(e_ref) + e_atol)
    worst = int(np.argmax(e_excess))
    assert e_excess[worst] <= 1, f"e off by {e_excess[worst]:.3g} x its target at {_describe(points, worst)}"
    assert np.all((e >= 0) & (e <= points[:, 1]))


def test_exponential_e_is_relatively_exact_up_to_its_conditioning():
    points, e_ref, _, u = exponential_reference(np.float64)
    e = np.asarray(granjax.restitution(*(jnp.asarray(c) for c in points.T), law="exponential"))
    normal = e_ref >= np.finfo(np.float64).tiny
    relative = np.abs(e[normal] / e_ref[normal] - 1)
    allowed = 1e-14 + 4 * np.finfo(np.float64).eps * u[normal]
    worst = int(np.argmax(relative / allowed))
    assert relative[worst] <= allowed[worst], (
        f"e relative error {relative[worst]:.3g} > {allowed[worst]:.3g} (u = {u[normal][worst]:.3g}) at "
        f"{_describe(points[normal], worst)}")
    well_conditioned = u[normal] <= 10
    assert well_conditioned.sum() > 100 and np.all(relative[well_conditioned] <= 1e-14)


def test_the_grid_visits_the_corners_of_the_exponential_law():
    points, e_ref, _, u = exponential_reference(np.float64)
    eps = points[:, 1]
    assert np.any((eps == 1.0) & (1 - e_ref < 1e-12)), "e -> eps = 1"
    assert np.any(e_ref < 1e-100), "e -> 0 as N -> 0"
    assert np.any((u > 300) & (e_ref > np.finfo(np.float64).tiny)), "large condition number, e still normal"
    assert np.any(points[:, 3] >= 0.7399), "nu -> nu_max"


def test_the_default_law_is_the_paper_bit_for_bit():
    points = grids.inverse_grid(np.float64)
    columns = [jnp.asarray(c) for c in points.T]
    for public, paper in ((granjax.mu, granjax._inverse._paper_mu),
                          (granjax.restitution, granjax._inverse._paper_restitution)):
        default = np.asarray(public(*columns))
        np.testing.assert_array_equal(default, np.asarray(public(*columns, law="barnocki-davis")))
        np.testing.assert_array_equal(default, np.asarray(paper(*columns)))


def test_the_general_solver_on_eq7_agrees_with_the_papers_own():
    """A unit correlation length sends Eq. (7) through the general closure solver: a second algorithm."""
    points = grids.inverse_grid(np.float64)
    columns = [jnp.asarray(c) for c in points.T]
    unit = functools.partial(jnp.ones_like)

    def unit_length(e, nu):
        return unit(e)

    paper = np.asarray(granjax.mu(*columns))
    general = np.asarray(granjax.mu(*columns, correlation_length=unit_length))
    np.testing.assert_allclose(general, paper, rtol=1e-14, atol=0)


# -- a user's law and a user's correlation length ---------------------------------------------


def power_law(St, eps, a, b):
    """e = eps (St / (St + a))^b: rises from 0 to eps; b sets how sharply."""
    return eps * (St / (St + a)) ** b


def power_law_reference(St, eps, a, b):
    e = eps * (St / (St + a)) ** b
    return e, 1 - e


def growing_length(e, nu, c):
    """L/d = 1 + c nu / (1.05 - e)^(1/2): a correlation length that grows with e and nu."""
    return 1 + c * nu / jnp.sqrt(1.05 - e)


def growing_length_reference(e, nu, c):
    return 1 + c * nu / mp.sqrt(mp.mpf("1.05") - e)


USER_POINTS = [  # (N, eps, a, nu, b, c)
    (50.0, 0.9, 5.0, 0.4, 2.0, 0.5),
    (300.0, 0.95, 5.0, 0.56, 1.5, 2.0),
    (3e3, 0.6, 0.1, 0.2, 3.0, 0.1),
    (1e6, 0.99, 20.0, 0.7, 0.7, 1.0),
    (1e-2, 0.5, 1.0, 0.01, 2.0, 5.0),
    (1e12, 0.999, 1e3, 0.7399, 1.0, 0.3),
]


def _user(point, quantity):
    N, eps, a, nu, b, c = point
    function = granjax.mu if quantity == "mu" else granjax.restitution
    return function(N, eps, a, nu, law=power_law, correlation_length=growing_length, parameters={"b": b, "c": c})


def _user_reference(point):
    N, eps, a, nu, b, c = point
    e, mu, _ = reference.inverse(N, eps, nu, power_law_reference, growing_length_reference,
                                 law_parameters={"a": a, "b": b}, length_parameters={"c": c})
    return float(e), float(mu)


@pytest.mark.parametrize("point", USER_POINTS)
def test_user_law_and_correlation_length_match_the_reference(point):
    e_ref, mu_ref = _user_reference(point)
    granjax.check_closure(power_law, growing_length, {"b": point[4], "c": point[5]}, eps=point[1], a=point[2],
                          nu=point[3])
    assert float(_user(point, "mu")) == pytest.approx(mu_ref, rel=1e-14)
    assert float(_user(point, "e")) == pytest.approx(e_ref, rel=1e-14, abs=4e-15)


def test_user_closures_in_float32():
    for point in USER_POINTS[:4]:
        e_ref, mu_ref = _user_reference(tuple(float(np.float32(x)) for x in point))
        N, eps, a, nu, b, c = (np.float32(x) for x in point)
        mu = granjax.mu(N, eps, a, nu, np.float32(0.74), law=power_law, correlation_length=growing_length,
                        parameters={"b": b, "c": c})
        assert mu.dtype == np.float32
        assert float(mu) == pytest.approx(mu_ref, rel=2e-5)  # the reference at nu_max = 0.74 in float64


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_a_users_law_rounding_above_eps_1_is_the_elastic_limit_not_a_stress_ratio_of_half(dtype):
    """eps (St/(St + a))^b at eps = 1 rounds to a few ulp above 1 at large St, where 1 - e < 0 is no state (taken as
    it comes, mu = 0.588 at N = 1e20; the truth is below 1e-19). Within its rounding e is eps, and mu the limit's 0."""
    def saturating(St, eps, a, b):
        return eps * (St / (St + a)) ** b

    # float32's solve fails (NaN) from N ~ 1e22 at eps = 1, as it did before: the test stops short of it.
    N = np.array([1e17, 6.288e17, 1e19, 1e20, *([1e40, 1e100] if dtype == np.float64 else [])], dtype)
    closure = {"law": saturating, "parameters": {"b": dtype(1.5)}}
    e = np.asarray(granjax.restitution(N, dtype(1.0), dtype(1e-3), dtype(0.4), **closure))
    mu = np.asarray(granjax.mu(N, dtype(1.0), dtype(1e-3), dtype(0.4), **closure))
    assert np.all(e <= 1) and np.all((0 <= mu) & (mu < 1e-12)), (e, mu)


def test_a_correlation_length_scales_mu_by_its_root():
    """With L/d constant, mu = mu_Eq6(e) (d/L)^(1/2) at the e that solves N (d/L)^(-1/2) = N_paper."""
    def doubled(e, nu):
        return jnp.full_like(e, 4.0)

    N = 700.0
    e = granjax.restitution(N, 0.95, 5.0, 0.4, correlation_length=doubled)
    # N = lambda^(1/2) St h (d/L)^(1/2): the paper's chain at 2 N gives the same St h, so the same e.
    np.testing.assert_allclose(e, granjax.restitution(2 * N, 0.95, 5.0, 0.4), rtol=1e-14)
    np.testing.assert_allclose(granjax.mu(N, 0.95, 5.0, 0.4, correlation_length=doubled),
                               granjax.stress_ratio(e) / 2, rtol=1e-14)


# -- derivatives ---------------------------------------------------------------------------------

EXPONENTIAL_POINTS = [
    (500.0, 0.95, 5.0, 0.4, 0.74),
    (3.0e4, 0.5, 0.1, 0.7, 0.74),
    (2.0, 0.99, 20.0, 0.2, 0.74),
    (1.0e8, 0.8, 1.0, 0.56, 0.7),
    (0.05, 0.3, 0.1, 0.05, 0.74),  # e ~ 1e-9: the far end of the law
]


def _exponential(quantity):
    function = granjax.mu if quantity == "mu" else granjax.restitution
    return lambda *args: function(*args, law="exponential")


@functools.cache
def _exponential_directional(quantity):
    return derivatives.directional(_exponential(quantity), EXPONENTIAL_POINTS)


@pytest.mark.parametrize("quantity", ["e", "mu"])
@pytest.mark.parametrize("point", EXPONENTIAL_POINTS)
def test_exponential_second_order_derivatives_match_finite_differences(quantity, point):
    """check_grads' order-2 checks in both modes (tests/support/derivatives.py), all points in one program."""
    derivatives.assert_second_order(_exponential_directional(quantity), EXPONENTIAL_POINTS.index(point),
                                    f"{quantity} at {point}")


def _reference_derivatives(function, point):
    """d function / d each argument by mpmath's high-precision differences (one-sided at eps = 1)."""
    point = [mp.mpf(x) for x in point]
    derivatives = []
    for k in range(len(point)):
        def along(x, k=k):
            moved = list(point)
            moved[k] = x
            return function(moved)

        derivatives.append(float(mp.diff(along, point[k], direction=-1 if (k == 1 and point[1] == 1) else 0)))
    return np.array(derivatives)


@pytest.mark.parametrize("point", [*EXPONENTIAL_POINTS[:4], (1e12, 1.0, 5.0, 0.4, 0.74), (1e9, 1 - 1e-9, 5.0, 0.7399, 0.74)])
def test_exponential_implicit_derivatives_match_high_precision_differences(point):
    for quantity, component in (("e", 0), ("mu", 1)):
        expected = _reference_derivatives(
            lambda p: reference.inverse(p[0], p[1], p[3], reference.exponential, law_parameters={"a": p[2]},
                                        nu_max=p[4])[component], point)
        actual = np.array(jax.grad(_exponential(quantity), argnums=(0, 1, 2, 3, 4))(*point))
        np.testing.assert_allclose(actual, expected, rtol=1e-11, atol=0, err_msg=quantity)


@pytest.mark.parametrize("point", USER_POINTS[:4])
def test_user_closure_derivatives_in_every_parameter_match_high_precision_differences(point):
    def reference_mu(p):
        N, eps, a, nu, b, c = p
        return reference.inverse(N, eps, nu, power_law_reference, growing_length_reference,
                                 law_parameters={"a": a, "b": b}, length_parameters={"c": c})[1]

    expected = _reference_derivatives(reference_mu, point)

    def mu(N, eps, a, nu, b, c):
        return granjax.mu(N, eps, a, nu, law=power_law, correlation_length=growing_length,
                          parameters={"b": b, "c": c})

    # Both modes against the reference, to the same bound: a user's law forms 1 - e from e, so
    # near e = 0.99 the two modes' rounding differs by more than a few ulps (1.5e-12 in d mu/dN
    # at point3, measured), and neither is the other's reference.
    for mode in (jax.jacrev, jax.jacfwd):
        actual = np.array(mode(mu, argnums=tuple(range(6)))(*point))
        np.testing.assert_allclose(actual, expected, rtol=1e-10, atol=0, err_msg=mode.__name__)


def test_exponential_has_no_onset_and_reaches_zero_smoothly():
    N = jnp.array([0.0, 1e-300, 1e-3, 1.0, 10.0])
    e = granjax.restitution(N, 0.95, 5.0, 0.4, law="exponential")
    assert float(e[0]) == 0.0 and np.all(np.diff(np.asarray(e)) >= 0) and float(e[-1]) > 0
    mu = granjax.mu(N, 0.95, 5.0, 0.4, law="exponential")
    np.testing.assert_allclose(mu[:2], granjax.stress_ratio(0.0), rtol=1e-15)
    slopes = jax.vmap(jax.grad(lambda N: granjax.mu(N, 0.95, 5.0, 0.4, law="exponential")))(N)
    assert np.all(np.isfinite(slopes)) and float(slopes[0]) == 0.0 and float(slopes[-1]) < 0


def test_exponential_masked_reverse_mode_equals_forward_mode():
    N = jnp.array([1e2, 1e4, 1e3, np.nan, 1e3])
    nu = jnp.array([0.4, 0.56, 0.8, 0.4, 0.4])
    eps = jnp.array([0.95, 0.9, 0.95, 0.95, 1.5])
    valid = jnp.array([True, True, False, False, False])

    def losses(eps, a):
        values = granjax.mu(N, eps, a, nu, law="exponential")
        return jnp.where(valid, (values - 1) ** 2, jnp.zeros_like(values))

    a = jnp.full(5, 5.0)
    reverse = jax.grad(lambda eps, a: jnp.sum(losses(eps, a)), argnums=(0, 1))(eps, a)
    forward = jax.jacfwd(lambda eps, a: jnp.sum(losses(eps, a)), argnums=(0, 1))(eps, a)
    for r, f in zip(reverse, forward):
        assert np.all(np.isfinite(r)) and np.all(np.asarray(r)[2:] == 0)
        np.testing.assert_allclose(r, f, rtol=1e-14)


def test_half_precision_through_the_closures():
    for dtype in (jnp.float16, jnp.bfloat16):
        mu = granjax.mu(jnp.asarray(300.0, dtype), jnp.asarray(0.95, dtype), jnp.asarray(5.0, dtype),
                        jnp.asarray(0.4, dtype), law="exponential")
        exact = granjax.mu(float(jnp.asarray(300.0, dtype)), float(jnp.asarray(0.95, dtype)), 5.0,
                           float(jnp.asarray(0.4, dtype)), float(jnp.asarray(0.74, dtype)), law="exponential")
        assert mu.dtype == dtype
        assert float(mu) == pytest.approx(float(exact), rel=2 * float(jnp.finfo(dtype).eps))


# -- bad closures and bad arguments --------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs,error,message",
    [
        (dict(law="hertz"), ValueError, "law = 'hertz': unknown; give one of 'barnocki-davis', 'exponential'"),
        (dict(law=3), TypeError, "law must be a name"),
        (dict(law=power_law), TypeError, "needs parameter(s) b: pass parameters={'b': ...}"),
        (dict(law="exponential", parameters={"b": 1.0}), TypeError, "b are not arguments of the law"),
        (dict(law="exponential", parameters={"eps": 1.0}), TypeError, "eps are arguments of their own"),
        (dict(correlation_length=2.0), TypeError, "correlation_length must be a function"),
        (dict(law=lambda *args: args[0]), TypeError, "must name its parameters"),
    ],
)
def test_bad_closures_say_what_is_wrong(kwargs, error, message):
    with pytest.raises(error) as raised:
        granjax.mu(300.0, 0.95, 5.0, 0.4, **kwargs)
    assert message in str(raised.value)


def test_out_of_range_arguments_are_nan_for_every_law():
    for law in granjax.RESTITUTION_LAWS:
        values = granjax.mu(jnp.array([300.0, 300.0, -1.0]), jnp.array([0.95, 1.5, 0.95]), 5.0, 0.4, law=law)
        assert np.isfinite(values[0]) and np.all(np.isnan(values[1:]))


@pytest.mark.parametrize(
    "law,length,message",
    [
        (lambda St, eps, a: eps * a / (St + a), None, "e falls as St rises"),
        (lambda St, eps, a: eps + 0 * St, None, "not near 0"),
        (lambda St, eps, a: 2 * eps * St / (St + a), None, "exceeds eps"),
        ("exponential", lambda e, nu: 0.5 + e, "L/d = 0.5 at e = 0"),
        ("exponential", lambda e, nu: 1 + 1e3 * e**8, "N(St) does not rise"),
    ],
)
def test_check_closure_finds_what_breaks_the_inverse(law, length, message):
    with pytest.raises(ValueError) as raised:
        granjax.check_closure(law, length, eps=0.95, a=5.0)
    assert message in str(raised.value)


def _numpy_law(St, eps, a):
    return eps * np.exp(-a / St)


def test_a_closure_jax_cannot_trace_or_a_check_out_of_range_says_what_is_wrong():
    """A law of NumPy's functions runs on numbers, so a check by numbers alone would pass it; jit cannot run it."""
    untraceable = "cannot be traced by JAX (TracerArrayConversionError): write it with jax.numpy"
    for call in (lambda: granjax.check_closure(_numpy_law, eps=0.9, a=2.0),
                 lambda: granjax.mu(300.0, 0.9, 2.0, 0.4, law=_numpy_law),
                 lambda: granjax.check_closure("exponential", lambda e, nu: 1 + np.sqrt(e))):
        with pytest.raises(TypeError, match=re.escape(untraceable)):
            call()
    with pytest.raises(fit.FitError, match=re.escape(f"the closure fails granjax.check_closure over the data's "
                                                     f"range: the law {untraceable}")):
        fit.Problem(data.BagnoldData.from_arrays(N=[10.0, 1e3], mu=[0.8, 0.3], nu=[0.4, 0.4]),
                    model=fit.closure_model(_numpy_law))
    for options, message in ((dict(eps=0.0), "eps = 0 is outside its valid range (0, 1]"),
                             (dict(eps=1.5), "eps = 1.5 is outside its valid range (0, 1]"),
                             (dict(nu=0.8), "nu = 0.8 is outside its valid range (0, nu_max = 0.74)"),
                             (dict(points=0), "points = 0: give an integer >= 2"),
                             (dict(stokes=(1.0, 0.1)), "stokes = (1.0, 0.1): give (low, high) with 0 < low < high")):
        with pytest.raises(ValueError, match=re.escape(message)):
            granjax.check_closure("exponential", **options)


def test_check_closure_accepts_the_built_in_laws():
    for law in granjax.RESTITUTION_LAWS:
        for eps in (1e-6, 0.5, 1.0):
            granjax.check_closure(law, eps=eps, a=5.0)


UNDERFLOW_N = (1e9, 1e11)


@functools.cache
def _second_derivatives_in_a(dtype):
    """d2 mu/da2 at a = 1e-3, eps = 1, nu = 0.7399 and each of `UNDERFLOW_N`, in float64 three ways (forward over
    reverse, forward over forward, reverse over reverse), in float32 the first: one program for all."""
    def seconds(N):
        def mu(a):
            return granjax.mu(N, dtype(1.0), a, dtype(0.7399), dtype(0.74), law="exponential")

        if dtype == np.float32:  # float32 asks only that the second derivative be finite
            return jax.hessian(mu)(dtype(1e-3))[None]
        return jnp.stack([jax.hessian(mu)(dtype(1e-3)), jax.jacfwd(jax.jacfwd(mu))(dtype(1e-3)),
                          jax.grad(jax.grad(mu))(dtype(1e-3))])

    return np.asarray(jax.jit(jax.vmap(seconds))(jnp.asarray(UNDERFLOW_N, dtype)))


@pytest.mark.parametrize("N", UNDERFLOW_N)
def test_exponential_second_derivative_in_a_where_u_underflows_against_one(N):
    """At eps = 1 and tiny u = a/St, (1 - e^-u)/u must keep its slope -1/2: d2 mu/da2 against mpmath.

    A quotient -expm1(-u)/u loses that slope (e^-u and the quotient both round to 1), which
    gave d2 mu/da2 the wrong sign here; and its reverse-mode second derivative squares u.
    """
    expected = float(mp.diff(lambda a: reference.inverse(N, 1, 0.7399, reference.exponential,
                                                         law_parameters={"a": a})[1], mp.mpf("1e-3"), 2))
    index = UNDERFLOW_N.index(N)
    np.testing.assert_allclose(_second_derivatives_in_a(np.float64)[index], expected, rtol=1e-9)
    assert np.all(np.isfinite(_second_derivatives_in_a(np.float32)[index]))


# -- a user's closure that breaks its conditions gives NaN, never a finite wrong number ----------

def _above_eps(St, eps, a):
    """e = 1.05 eps St/(St + a): above eps for St > 20 a."""
    return 1.05 * eps * St / (St + a)


def _nan_above_half(e, nu):
    return jnp.where(e > 0.5, jnp.nan, 1 + e)


def _below_one(e, nu):
    return jnp.where(e > 0.5, 0.99, 1 + e)


@pytest.mark.parametrize("law,length", [(_above_eps, None), ("barnocki-davis", _nan_above_half),
                                        ("exponential", _below_one), ("exponential", _nan_above_half)])
def test_a_closure_broken_at_the_root_gives_nan_there_with_nan_derivatives(law, length):
    """Where the root's e lies above eps or L/d is NaN or below 1: NaN in value, jacfwd and grad; exact elsewhere.

    Low N (e = 0 or small) is inside every condition; high N (e near eps = 0.9) breaks each one. The
    finite values are those of the same closure repaired above the break, which it never reaches there.
    """
    N = jnp.array([1e-2, 1.0, 1e5, 1e7])
    broken = np.array([False, False, True, True])
    closure = dict(law=law, correlation_length=length)
    repaired = dict(law=(lambda St, eps, a: jnp.minimum(_above_eps(St, eps, a), eps)) if law is _above_eps else law,
                    correlation_length=None if length is None else (lambda e, nu: jnp.where(e > 0.5, 1.5, 1 + e)))

    @jax.jit  # one program for all of it: eagerly, each transformation compiles one of its own
    def evaluated(eps, a):
        def mu(eps, a):
            return granjax.mu(N, eps, a, 0.4, **closure)

        return (granjax.restitution(N, eps, a, 0.4, **closure), mu(eps, a), granjax.mu(N, eps, a, 0.4, **repaired),
                {jacobian.__name__: jacobian(mu, argnums=(0, 1))(eps, a) for jacobian in (jax.jacfwd, jax.jacrev)})

    e, values, repaired_values, jacobians = evaluated(0.9, 0.5)
    np.testing.assert_array_equal(np.isnan(e), broken)
    assert np.array_equal(np.isnan(values), broken), values
    np.testing.assert_allclose(values[~broken], repaired_values[~broken], rtol=1e-13)
    # jacrev pulls back one element's cotangent at a time: a NaN of a broken element that leaked
    # into the shared eps or a would show up in the rows of the others.
    for name, slopes in jacobians.items():
        assert all(np.array_equal(np.isnan(slope), broken) for slope in slopes), (name, slopes)


def _power_law(St, eps, a, b):
    return eps * (St / (St + a)) ** b


class _PowerLaw:
    """A callable object with a bound exponent: its signature is (St, eps, a)."""

    def __init__(self, b):
        self.b = b

    def __call__(self, St, eps, a):
        return _power_law(St, eps, a, self.b)


def test_bound_arguments_are_accepted_and_give_the_same_numbers():
    N = jnp.geomspace(1e-1, 1e6, 9)
    expected = granjax.mu(N, 0.9, 2.0, 0.4, law=_power_law, parameters={"b": 1.5})
    for law in (functools.partial(_power_law, b=1.5), _PowerLaw(1.5)):
        np.testing.assert_array_equal(granjax.mu(N, 0.9, 2.0, 0.4, law=law), expected)
        granjax.check_closure(law, eps=0.9, a=2.0)
    # A keyword bound by partial stays a parameter that may still be given.
    np.testing.assert_array_equal(granjax.mu(N, 0.9, 2.0, 0.4, law=functools.partial(_power_law, b=0.5),
                                             parameters={"b": 1.5}), expected)
    length = functools.partial(lambda e, nu, c: 1 + c * nu * e * e, c=3.0)
    np.testing.assert_array_equal(
        granjax.mu(N, 0.9, 2.0, 0.4, law=_power_law, correlation_length=length, parameters={"b": 1.5}),
        granjax.mu(N, 0.9, 2.0, 0.4, law=_power_law, correlation_length=lambda e, nu, c: 1 + c * nu * e * e,
                   parameters={"b": 1.5, "c": 3.0}))
