"""Bad input: NaN inside traced code, a ValueError that explains itself from check_parameters."""

import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import granjax

GOOD = {"N": 500.0, "eps": 0.95, "a": 5.0, "nu": 0.4, "nu_max": 0.74}
BAD = [
    ("eps", 0.0),
    ("eps", -0.1),
    ("eps", 1.0 + 1e-12),
    ("a", 0.0),
    ("a", -5.0),
    ("nu", 0.0),
    ("nu", 0.74),
    ("nu", 0.9),
    ("N", -1e-300),
    ("N", np.inf),
    ("nu_max", 1.5),
    *((name, np.nan) for name in GOOD),
]


@pytest.mark.parametrize("name,value", BAD)
@pytest.mark.parametrize("function", [granjax.restitution, granjax.mu])
def test_out_of_domain_gives_nan_in_value_and_derivative(function, name, value):
    arguments = dict(GOOD, **{name: value})
    assert np.isnan(function(**arguments))
    gradient = jax.grad(lambda x: function(**dict(arguments, **{name: x})))(value)
    assert np.isnan(gradient)


def test_nan_stays_in_its_own_element():
    N = jnp.array([500.0, 500.0, 500.0])
    eps = jnp.array([0.95, 1.5, 0.95])
    np.testing.assert_array_equal(np.isnan(granjax.mu(N, eps, 5.0, 0.4)), [False, True, False])
    gradient = jax.grad(lambda eps: jnp.sum(granjax.mu(N, eps, 5.0, 0.4)))(eps)
    np.testing.assert_array_equal(np.isnan(gradient), [False, True, False])


@pytest.mark.parametrize(
    "function,arguments",
    [
        (granjax.stress_ratio, {"e": 1.5}),
        (granjax.stress_ratio, {"e": -0.1}),
        (granjax.bagnold_number, {"e": 0.96, "eps": 0.95, "a": 5.0, "nu": 0.4}),
        (granjax.bagnold_number, {"e": 0.5, "eps": 0.95, "a": 5.0, "nu": 0.8}),
        (granjax.linear_concentration, {"nu": 0.75}),
        (granjax.granular_temperature, {"e": 0.5, "d": -1.0, "shear_rate": 1.0}),
        (granjax.pressure, {"e": 0.5, "nu": 0.4, "g0": 0.0, "T": 1.0, "rho_p": 1000.0}),
        (granjax.shear_stress, {"e": 0.5, "nu": 0.4, "g0": 1.0, "T": -1.0, "rho_p": 1000.0, "d": 1e-3, "shear_rate": 1.0}),
        (granjax.flow_bagnold_number, {"nu": 0.4, "rho_p": 1000.0, "d": 1e-3, "shear_rate": 1.0, "viscosity": 0.0}),
    ],
)
def test_closed_forms_give_nan_out_of_domain(function, arguments):
    assert np.isnan(function(**arguments))


@pytest.mark.parametrize(
    "arguments,message",
    [
        ({"eps": 1.2}, "eps = 1.2 is outside its valid range (0, 1]"),
        ({"eps": 0.0}, "eps = 0 is outside its valid range (0, 1]"),
        ({"a": -1.0}, "a = -1 is outside its valid range (0, inf)"),
        ({"nu": 0.74}, "nu = 0.74 is outside its valid range (0, nu_max = 0.74)"),
        ({"nu": 0.6, "nu_max": 0.58}, "nu = 0.6 is outside its valid range (0, nu_max = 0.58)"),
        ({"N": [10.0, -3.0, 5.0]}, "N = -3 at index 1 is outside its valid range [0, inf) (1 of 3 values)"),
        ({"N": np.nan}, "N = nan is outside its valid range [0, inf)"),
        ({"e": 0.97, "eps": 0.95}, "e = 0.97 is outside its valid range [0, eps = 0.95]"),
        ({"nu_max": 0.0}, "nu_max = 0 is outside its valid range (0, 1]"),
        ({"viscosity": 0.0}, "viscosity = 0 is outside its valid range (0, inf)"),
    ],
)
def test_check_parameters_names_argument_value_and_range(arguments, message):
    with pytest.raises(ValueError) as error:
        granjax.check_parameters(**arguments)
    assert str(error.value) == message


def test_check_parameters_accepts_the_domain():
    granjax.check_parameters(N=[0.0, 1e300], eps=[1e-12, 1.0], a=1e-9, nu=[1e-9, 0.7399], nu_max=0.74, e=0.0)


def test_check_parameters_rejects_unknown_and_mismatched_arguments():
    with pytest.raises(TypeError, match="unknown argument"):
        granjax.check_parameters(epsilon=0.5)
    with pytest.raises(ValueError, match="does not broadcast"):
        granjax.check_parameters(nu=[0.1, 0.2, 0.3], nu_max=[0.7, 0.74])


def test_import_needs_only_jax_and_numpy():
    code = (
        "import sys, granjax\n"
        "heavy = [m for m in ('pandas', 'optax', 'matplotlib', 'scipy') if m in sys.modules]\n"
        "assert not heavy, heavy\n"
        "import jax\n"
        "assert not jax.config.jax_enable_x64, 'granjax turned on float64'\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_float32_by_default_when_x64_is_off():
    expected = float(granjax.restitution(1e4, 0.95, 5.0, 0.4))
    code = (
        "import granjax, jax.numpy as jnp\n"
        "e = granjax.restitution(1e4, 0.95, 5.0, 0.4)\n"
        "assert e.dtype == jnp.float32, e.dtype\n"
        f"assert abs(float(e) - {expected!r}) <= 1e-5 * {expected!r} + 4e-6, float(e)\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
