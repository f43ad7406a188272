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


# Every public function, at a valid point, as (function, arguments by name).
PUBLIC = {
    "stress_ratio": (granjax.stress_ratio, {"e": 0.6}),
    "granular_temperature": (granjax.granular_temperature, {"e": 0.6, "d": 1.3e-3, "shear_rate": 40.0}),
    "pressure": (granjax.pressure, {"e": 0.6, "nu": 0.5, "g0": 3.0, "T": 1e-4, "rho_p": 1000.0}),
    "shear_stress": (granjax.shear_stress,
                     {"e": 0.6, "nu": 0.5, "g0": 3.0, "T": 1e-4, "rho_p": 1000.0, "d": 1.3e-3, "shear_rate": 40.0}),
    "linear_concentration": (granjax.linear_concentration, {"nu": 0.5}),
    "flow_bagnold_number": (granjax.flow_bagnold_number,
                            {"nu": 0.5, "rho_p": 1000.0, "d": 1.3e-3, "shear_rate": 40.0, "viscosity": 1e-3}),
    "bagnold_number": (granjax.bagnold_number, {"e": 0.6, "eps": 0.9, "a": 5.0, "nu": 0.5}),
    "restitution": (granjax.restitution, {"N": 2e3, "eps": 0.9, "a": 5.0, "nu": 0.5}),
    "mu": (granjax.mu, {"N": 2e3, "eps": 0.9, "a": 5.0, "nu": 0.5}),
}
# Per function, a value that puts an element out of range, and the argument it goes in.
SPOILERS = {"stress_ratio": ("e", 1.5), "granular_temperature": ("d", -1.0), "pressure": ("nu", 0.8),
            "shear_stress": ("T", -1.0), "linear_concentration": ("nu", 0.8), "flow_bagnold_number": ("nu", 0.8),
            "bagnold_number": ("e", 0.95), "restitution": ("nu", 0.8), "mu": ("N", np.nan)}


def _batch(name):
    """Three elements of the function's arguments, the middle one out of range."""
    function, arguments = PUBLIC[name]
    spoiled, value = SPOILERS[name]
    columns = {key: jnp.array([x, x, x]) for key, x in arguments.items()}
    columns[spoiled] = columns[spoiled].at[1].set(value)
    scale = jnp.array([1.0, 1.3, 0.9])  # so that the elements differ
    first = next(iter(arguments))
    if first != spoiled:
        columns[first] = columns[first] * scale
    return function, columns


@pytest.mark.parametrize("name", PUBLIC)
def test_masked_loss_has_the_same_gradient_in_reverse_and_forward_mode(name):
    """One bad element, masked out of a loss, leaves every gradient exact in both modes (the NaN never leaks).

    The gradients in every argument come from one reverse-mode and one forward-mode program; a
    shared (scalar) parameter per argument is a scale of that argument, all of them in one vector.
    """
    function, columns = _batch(name)
    spoiled = SPOILERS[name][0]
    valid = np.array([True, False, True])
    observed = jnp.asarray(np.asarray(function(**columns)) * 1.1)
    names = list(columns)

    def loss(*arrays):
        values = function(**dict(zip(names, arrays)))
        return jnp.sum(jnp.where(valid, (values - observed) ** 2, 0.0))

    every = tuple(range(len(names)))
    arrays = [columns[parameter] for parameter in names]
    shared = [parameter for parameter in names if parameter != spoiled]  # they see the valid elements only

    def scaled(scales):
        return loss(*(columns[p] * scales[shared.index(p)] if p in shared else columns[p] for p in names))

    @jax.jit  # one program for the four gradients
    def gradients(arrays, ones):
        return (jax.grad(loss, argnums=every)(*arrays), jax.jacfwd(loss, argnums=every)(*arrays),
                jax.grad(scaled)(ones), jax.jacfwd(scaled)(ones))

    reverse_all, forward_all, reverse, forward = gradients(arrays, jnp.ones(len(shared)))
    for parameter, reverse_one, forward_one in zip(names, reverse_all, forward_all):
        assert np.all(np.isfinite(reverse_one)), (parameter, reverse_one)
        np.testing.assert_allclose(reverse_one, forward_one, rtol=1e-13, atol=0, err_msg=parameter)
        assert reverse_one[1] == 0.0
    np.testing.assert_allclose(reverse, forward, rtol=1e-13, err_msg=str(shared))
    assert np.all(np.isfinite(reverse)), (shared, reverse)


@pytest.mark.parametrize("name", PUBLIC)
def test_jacobians_agree_element_by_element_and_the_bad_element_is_nan(name):
    function, columns = _batch(name)

    @jax.jit  # every argument's two Jacobians in one program: eagerly, each is a compilation of its own
    def jacobians(columns):
        def along(parameter):
            def values(x):
                return function(**dict(columns, **{parameter: x}))

            return jax.jacfwd(values)(columns[parameter]), jax.jacrev(values)(columns[parameter])

        return {parameter: along(parameter) for parameter in columns}

    for parameter, (forward, reverse) in jacobians(columns).items():
        forward, reverse = np.asarray(forward), np.asarray(reverse)
        np.testing.assert_array_equal(np.isnan(forward), np.isnan(reverse), err_msg=parameter)
        good = ~np.isnan(forward)
        np.testing.assert_allclose(forward[good], reverse[good], rtol=1e-13, atol=0)
        # The bad element's own derivative is NaN where it depends on the argument at all; it
        # never reaches another element.
        assert np.all(good[[0, 2]][:, [0, 2]])
        assert np.all(forward[[0, 2], 1] == 0) and np.all(forward[1, [0, 2]] == 0)


@pytest.mark.parametrize("name", PUBLIC)
def test_lists_and_tuples_are_accepted_like_arrays(name):
    function, arguments = PUBLIC[name]
    first = next(iter(arguments))
    as_array = function(**dict(arguments, **{first: jnp.array([arguments[first], arguments[first] * 0.9])}))
    as_list = function(**dict(arguments, **{first: [arguments[first], arguments[first] * 0.9]}))
    as_tuple = function(**dict(arguments, **{first: (arguments[first], arguments[first] * 0.9)}))
    np.testing.assert_array_equal(as_list, as_array)
    np.testing.assert_array_equal(as_tuple, as_array)
    mixed = function(**{key: [value, value] for key, value in arguments.items()})
    assert mixed.shape == (2,)


@pytest.mark.parametrize("name", PUBLIC)
def test_complex_input_is_a_type_error_that_says_so(name):
    function, arguments = PUBLIC[name]
    first = next(iter(arguments))
    for value in (arguments[first] + 0.5j, np.array([arguments[first] + 0j]), [arguments[first], 1j]):
        with pytest.raises(TypeError, match="complex numbers are not supported"):
            function(**dict(arguments, **{first: value}))


@pytest.mark.parametrize("name", PUBLIC)
def test_text_or_an_object_for_a_number_is_a_type_error_that_names_the_argument(name):
    """Before jit, whose own error would name a private function and speak of abstract arrays."""
    function, arguments = PUBLIC[name]
    last = list(arguments)[-1]
    for value, shown in (("1e3", "str '1e3'"), (b"1", "bytes b'1'"), ([1.0, "2"], "str '2'"), (object(), "object")):
        with pytest.raises(TypeError, match=rf"^{last} must be a real number or an array of them, not {shown}"):
            function(**dict(arguments, **{last: value}))
    if name in ("mu", "restitution"):
        with pytest.raises(TypeError, match="^N must be a real number or an array of them, not str '1e3'$"):
            function(**dict(arguments, N="1e3"), law="exponential")


def test_check_parameters_says_complex_numbers_are_not_supported():
    with pytest.raises(TypeError, match=r"N = \(1000\+5j\) is complex.*complex numbers are not supported"):
        granjax.check_parameters(N=1e3 + 5j)
    with pytest.raises(TypeError, match="complex numbers are not supported"):
        granjax.check_parameters(eps=[0.5, 0.9 + 1j])


@pytest.mark.parametrize("function", [granjax.pressure, granjax.shear_stress])
def test_pressure_and_shear_stress_check_nu_against_the_given_nu_max(function):
    arguments = dict(PUBLIC[function.__name__][1], nu=0.8)
    assert np.isnan(function(**arguments))
    value = function(**arguments, nu_max=0.9)
    assert np.isfinite(value) and value > 0
    # Eqs. (1) and (2) do not depend on nu_max beyond its bound on nu.
    arguments["nu"] = 0.5
    assert function(**arguments, nu_max=0.9) == function(**arguments)
