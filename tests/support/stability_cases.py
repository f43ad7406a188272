"""The grid of stiff and extreme cases, shared by tests/test_stability.py and benchmarks/stability.py.

Each case is a batch of points (N, eps, a, nu) in one dtype, with the mpmath reference of
e, eps - e and mu at exactly those floats. The checks follow the two tiers of the issue:
up to N = 1e15 the accuracy targets of the core; beyond, e within the same targets and mu
finite and close (relative where eps - e is a normal float, absolute where it underflows).

A case has a restitution law: the paper's (Eq. 7), against `reference`, or the exponential
law e = eps exp(-a/St), against `closure_reference`. For the exponential law e's target
is widened by its conditioning: e = eps exp(-u), u = a/St, turns a relative error of u
into u times that error in e, so that no evaluation from a float N is better than about
u ulp where u is large (tests/test_closures.py measures 1.7 u ulp at worst); e's target
there is max(target, 4 u ulp). mu keeps the core's targets.
"""

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

import granjax
from tests.support import closure_reference, reference

NU_MAX = 0.74
TIER_ONE_N = 1e15
TARGETS = {  # mu relative (tier 1), e relative and absolute, mu relative (tier 2), mu absolute (underflow)
    np.dtype(np.float64): dict(mu=1e-14, e_rel=1e-14, e_abs=4e-15, mu_far=1e-10, mu_underflow=1e-290),
    np.dtype(np.float32): dict(mu=1e-5, e_rel=1e-5, e_abs=4e-6, mu_far=1e-5, mu_underflow=1e-20),
    # Half precision is computed in float32 and rounded once: within two of its own ulps.
    np.dtype(jnp.float16): dict(mu=2 * 2.0**-10, e_rel=2 * 2.0**-10, e_abs=2 * 2.0**-11, mu_far=2 * 2.0**-10,
                                mu_underflow=0.0),
    np.dtype(jnp.bfloat16): dict(mu=2 * 2.0**-7, e_rel=2 * 2.0**-7, e_abs=2 * 2.0**-8, mu_far=2 * 2.0**-7,
                                 mu_underflow=0.0),
}
BAD_ELEMENTS = [(1e3, 0.95, 5.0, 0.8), (np.nan, 0.95, 5.0, 0.4), (1e3, 1.5, 5.0, 0.4), (1e3, 0.95, -1.0, 0.4)]
"""Out-of-range points (nu > nu_max, N = NaN, eps > 1, a < 0) mixed into every case for the masked tests."""


@dataclasses.dataclass(frozen=True)
class Case:
    name: str
    N: np.ndarray
    eps: np.ndarray
    a: np.ndarray
    nu: np.ndarray
    dtype: np.dtype  # the dtype of the result (mixed inputs promote)
    N_dtype: np.dtype = None  # for the mixed case: N given in another dtype
    law: str = "barnocki-davis"

    def arrays(self):
        N = self.N.astype(self.N_dtype or self.dtype)
        return jnp.asarray(N), *(jnp.asarray(x.astype(self.dtype)) for x in (self.eps, self.a, self.nu))


def _onset(eps, a, nu):
    return float(reference.bagnold_number(0, eps, a, nu))


def _case(name, rows, dtype=np.float64, N_dtype=None, law="barnocki-davis"):
    rows = np.array(rows, dtype=np.float64)
    # Round the inputs to their dtypes first: the reference sees exactly the same floats.
    N = rows[:, 0].astype(N_dtype or dtype).astype(np.float64)
    rest = rows[:, 1:].astype(dtype).astype(np.float64)
    return Case(name, N, rest[:, 0], rest[:, 1], rest[:, 2], np.dtype(dtype), N_dtype and np.dtype(N_dtype), law)


def _exponential(name, eps_a_nu, N, dtype=np.float64):
    return _case(f"exponential: {name}", [(n, eps, a, nu) for eps, a, nu in eps_a_nu for n in N], dtype=dtype,
                 law="exponential")


def _along_N(eps, a, nu, top=TIER_ONE_N, count=8):
    N0 = _onset(eps, a, nu)
    return [(N, eps, a, nu) for N in np.geomspace(N0 * 1.001, max(top, N0 * 10), count)]


@functools.cache
def cases():
    """The named cases, each with its reference (computed once per process)."""
    return [(case, _reference(case)) for case in built_cases()]


@functools.cache
def built_cases():
    """The named cases, without their references: cheap, for collecting tests (the references, by mpmath, take
    seconds, paid only where the cases run)."""
    largest = float(np.finfo(np.float64).max)
    largest32 = float(np.finfo(np.float32).max)
    N0 = _onset(0.95, 5.0, 0.4)
    built = [
        _case("eps -> 1", [p for eps in (1 - 1e-6, 1 - 1e-12, 1 - 2.0**-52) for p in _along_N(eps, 5.0, 0.4)]),
        _case("eps = 1 (elastic limit)", [p for a, nu in ((5.0, 0.4), (1e-3, 0.7399), (1e3, 1e-3))
                                          for p in _along_N(1.0, a, nu)]),
        _case("eps -> 0", [p for eps in (1e-6, 1e-9, 1e-12, 1e-15) for p in _along_N(eps, 5.0, 0.4, top=1e20, count=6)]),
        _case("e -> eps, N to 1e300", [(N, eps, 5.0, 0.4) for eps in (0.5, 0.95, 1 - 1e-12, 1.0)
                                       for N in np.geomspace(1e15, 1e300, 12)]),
        _case("e -> eps = 1, N to the largest float", [(N, 1.0, a, 0.4) for a in (1e-3, 5.0, 1e3)
                                                      for N in (1e305, 1e307, largest)]),
        _case("N -> N0 from above", [(N0 * (1 + x), 0.95, 5.0, 0.4) for x in (2.3e-16, 1e-15, 1e-14, 1e-12, 1e-9, 1e-6)]),
        _case("N -> N0 from below", [(N0 * (1 - x), 0.95, 5.0, 0.4) for x in (1.2e-16, 1e-15, 1e-12, 1e-6, 0.5, 1.0)]),
        _case("nu -> 0", [p for nu in (1e-3, 1e-6, 1e-12, 1e-100) for p in _along_N(0.95, 5.0, nu, count=6)]),
        _case("nu -> nu_max", [p for nu in (NU_MAX * (1 - 1e-4), NU_MAX * (1 - 1e-8), NU_MAX * (1 - 1e-12),
                                            float(np.nextafter(NU_MAX, 0)))
                               for p in _along_N(0.95, 5.0, nu, top=1e20, count=6)]),
        _case("a from 1e-6 to 1e6", [p for a in (1e-6, 1e-3, 1.0, 1e3, 1e6) for p in _along_N(0.95, a, 0.4, top=1e20, count=6)]),
        _case("float32", [p for eps, a, nu in ((0.95, 5.0, 0.4), (1.0, 1e-3, 0.7399), (1 - 2.0**-20, 1e3, 1e-3))
                          for p in _along_N(eps, a, nu, top=largest32 / 2, count=10)], dtype=np.float32),
        _case("mixed float32 N, float64 parameters", _along_N(1.0, 5.0, 0.4, count=10), N_dtype=np.float32),
        _case("nu down to the smallest normal float64", [p for nu in (1e-200, 1e-300, float(np.finfo(np.float64).tiny))
                                                         for p in _along_N(0.95, 5.0, nu, count=6)]),
        _case("nu down to the smallest normal float32", [p for nu in (1e-30, float(np.finfo(np.float32).tiny))
                                                         for p in _along_N(0.95, 5.0, nu, count=6)], dtype=np.float32),
        _case("float16", [p for eps, a, nu in ((0.95, 5.0, 0.4), (0.5, 1.0, 0.56))
                          for p in _along_N(eps, a, nu, top=6e4, count=8)], dtype=jnp.float16),
        _case("bfloat16", [p for eps, a, nu in ((0.95, 5.0, 0.4), (0.5, 1.0, 0.56))
                           for p in _along_N(eps, a, nu, top=1e15, count=8)], dtype=jnp.bfloat16),
        _case("clamped and unclamped mixed in one batch",
              [(N0 * f, 0.95, 5.0, 0.4) for f in (0.0, 0.3, 1.0, 1 + 1e-12, 2.0, 1e6)]
              + [(N, 1.0, 5.0, 0.4) for N in (1.0, 1e3, 1e15, 1e300)]),
        # The exponential law over the domain, and at its own edges.
        _exponential("N from 1e-3 to 1e15, corners of eps, a, nu",
                     [(eps, a, nu) for eps, a, nu in ((1e-6, 5.0, 0.4), (0.5, 1e-3, 1e-3), (0.95, 5.0, 0.4),
                                                      (1 - 1e-12, 1e3, 0.7399), (1.0, 1e3, 1e-3), (1.0, 1e-3, 0.7399))],
                     np.geomspace(1e-3, 1e15, 10)),
        _exponential("N -> 0 (e -> 0 smoothly, then below the smallest float)",
                     [(0.95, 5.0, 0.4), (1.0, 1e3, 0.7399)], [0.0, 1e-300, 1e-100, 1e-20, 1e-8, 1e-5, 1e-2]),
        _exponential("e -> eps = 1, N to 1e300", [(eps, 5.0, 0.4) for eps in (0.5, 1 - 1e-12, 1.0)],
                     np.geomspace(1e15, 1e300, 8)),
        _exponential("float32", [(0.95, 5.0, 0.4), (1.0, 1e-3, 0.7399), (1 - 2.0**-20, 1e3, 1e-3)],
                     np.geomspace(1e-3, 1e15, 10), dtype=np.float32),
        _exponential("float16", [(0.95, 5.0, 0.4), (0.5, 1.0, 0.56)], np.geomspace(1e-2, 6e4, 8),
                     dtype=jnp.float16),
        _exponential("bfloat16", [(0.95, 5.0, 0.4), (0.5, 1.0, 0.56)], np.geomspace(1e-3, 1e15, 8),
                     dtype=jnp.bfloat16),
    ]
    return built


def _reference(case):
    e, gap, mu = [], [], []
    nu_max = float(np.asarray(NU_MAX, case.dtype))
    for N, eps, a, nu in zip(case.N, case.eps, case.a, case.nu):
        if case.law == "exponential":
            e_ref, mu_ref, _ = closure_reference.inverse(N, eps, nu, closure_reference.exponential,
                                                         law_parameters={"a": a}, nu_max=nu_max)
            delta = eps - e_ref
        else:
            e_ref, mu_ref, delta = reference.inverse(N, eps, a, nu, nu_max)
        e.append(float(e_ref))
        gap.append(float(delta))
        mu.append(float(mu_ref))
    return {"e": np.array(e), "gap": np.array(gap), "mu": np.array(mu)}


def _batched(case_list, columns, program):
    """``program`` on the cases, one compiled call per group of cases of one dtype signature and law.

    ``columns(case)`` gives a case's input arrays; a group's are concatenated, ``program``
    (jitted, ``law`` static) runs once on them, and its outputs are split back per case.
    """
    groups = {}
    for index, case in enumerate(case_list):
        groups.setdefault((case.dtype, case.N_dtype, case.law), []).append(index)
    results = [None] * len(case_list)
    for (dtype, _, law), members in groups.items():
        parts = [columns(case_list[k]) for k in members]
        batch = program(*(jnp.concatenate(column) for column in zip(*parts)), jnp.asarray(NU_MAX, dtype), law=law)
        batch = {key: np.asarray(value, np.float64) for key, value in batch.items()}
        start = 0
        for k, part in zip(members, parts):
            stop = start + part[0].shape[0]
            results[k] = {key: value[start:stop] for key, value in batch.items()}
            start = stop
    return results


def evaluate(case_list):
    """granjax on the cases, under vmap: e, mu, and the gradient and Hessian of mu, per case.

    Cases of one input dtype signature are evaluated as one batch (one compilation each).
    """
    return _batched(case_list, Case.arrays, _evaluate_batch)


def with_law(function, law):
    """``function`` (granjax.mu or granjax.restitution) with the case's law, positional arguments only."""
    if law == "barnocki-davis":
        return function
    return lambda N, eps, a, nu, nu_max=NU_MAX: function(N, eps, a, nu, nu_max, law=law)


@functools.partial(jax.jit, static_argnames="law")
def _evaluate_batch(N, eps, a, nu, nu_max, law="barnocki-davis"):
    mu, restitution = with_law(granjax.mu, law), with_law(granjax.restitution, law)

    def at(N, eps, a, nu):
        # mu, its gradient and its Hessian in (eps, a) from one pass: forward mode (along eps, then a) over
        # reverse mode. jax.hessian beside jax.grad traced and compiled the reverse pass twice.
        def gradient(eps, a):
            return jax.value_and_grad(mu, argnums=(0, 1, 2, 3))(N, eps, a, nu, nu_max)

        one, zero = jnp.ones_like(eps), jnp.zeros_like(eps)
        (value, grad), (_, columns) = jax.vmap(lambda along: jax.jvp(gradient, (eps, a), along), out_axes=(None, 0))(
            (jnp.stack([one, zero]), jnp.stack([zero, one])))
        return {"e": restitution(N, eps, a, nu, nu_max), "mu": value,
                "gradient": jnp.stack([g.astype(jnp.float64) for g in grad]),
                "hessian": jnp.stack([columns[1], columns[2]], axis=-2)}  # [i, j]: d2 mu / d theta_i d theta_j

    return jax.vmap(at)(N, eps, a, nu)


def check(case, ref, result):
    """Per point: which tier, whether e and mu meet their targets, and what went wrong (for reports)."""
    target = TARGETS[case.dtype]
    tier_one = case.N <= TIER_ONE_N
    e_rel = np.full(len(case.N), target["e_rel"])
    if case.law == "exponential":  # the conditioning of e = eps exp(-u) (module docstring)
        u = np.log(case.eps / np.where(ref["e"] > 0, ref["e"], case.eps))
        e_rel = np.maximum(e_rel, 4 * u * float(jnp.finfo(case.dtype).eps))
    e_ok = np.abs(result["e"] - ref["e"]) <= e_rel * np.abs(ref["e"]) + target["e_abs"]
    relative = np.abs(result["mu"] - ref["mu"]) / np.where(ref["mu"] > 0, ref["mu"], 1.0)
    normal_gap = ref["gap"] >= float(jnp.finfo(case.dtype).tiny)
    # Beyond N = 1e15: relative where eps - e is a normal float; where it underflows, the
    # issue asks for an absolute floor, and granjax in fact keeps the relative target there
    # too, so either passes.
    far_ok = relative <= target["mu_far"]
    mu_ok = np.where(
        tier_one,
        relative <= target["mu"],
        np.where(normal_gap, far_ok, far_ok | (np.abs(result["mu"] - ref["mu"]) <= target["mu_underflow"])),
    )
    finite_reference = np.isfinite(ref["mu"])
    return {
        "tier_one": tier_one,
        "e_ok": e_ok,
        "mu_ok": mu_ok,
        "nonfinite": finite_reference & ~(np.isfinite(result["e"]) & np.isfinite(result["mu"])),
        "mu_relative": relative,
        "e_excess": np.abs(result["e"] - ref["e"]) / (e_rel * np.abs(ref["e"]) + target["e_abs"]),
        "finite_gradient": np.all(np.isfinite(result["gradient"]), axis=1),
        "finite_hessian": np.all(np.isfinite(result["hessian"].reshape(len(case.N), -1)), axis=1),
        "normal_gap": normal_gap,
    }


def widened(case_list):
    """The cases not in float64, again in float64 (for `representable_hessian`)."""
    return [dataclasses.replace(case, dtype=np.dtype(np.float64), N_dtype=None)
            for case in case_list if case.dtype != np.float64]


def representable_hessian(case_list, results):
    """Per case: True where the Hessian, computed in float64 at the same inputs, fits the case's dtype.

    Near eps = 1 the second derivative in eps grows like (eps - e)^(-3/2): in float32 it
    overflows (~1e38) at N ~ 1e13, and no float32 computation can return it. ``results``
    are those of `evaluate` for ``case_list + widened(case_list)`` (one call, so that the
    widened cases join their float64 batches): cases already in float64 reuse their own.
    """
    widened_results = iter(results[len(case_list):])
    float64_results = [result if case.dtype == np.float64 else next(widened_results)
                       for case, result in zip(case_list, results)]
    return [
        np.max(np.abs(result["hessian"]), axis=(1, 2)) < 1e-3 * float(jnp.finfo(case.dtype).max)
        for case, result in zip(case_list, float64_results)
    ]


def masked_gradients(case_list):
    """Reverse mode over a whole masked batch against forward mode point by point, per case.

    Each case gets `BAD_ELEMENTS` mixed in, and the loss sum(where(valid, (mu - 1)^2, 0)), the
    naive mask a user writes. Its gradient in each element's eps and a by one jax.grad of the
    whole batch (all the cases of one dtype signature and law together, bad elements and all)
    must be each element's own derivative, which forward mode gives point by point (a
    batch-wide jacfwd would not do: one infinite slope times another direction's zero
    tangent is NaN in every direction).

    **Returns:** per case, {"reverse", "forward": (n, 2) float64 arrays, columns eps and a},
    the case's points followed by its bad elements.
    """
    return _batched(case_list, _masked_columns, _masked_batch)


def _masked_columns(case):
    N, eps, a, nu = (jnp.concatenate([x, jnp.asarray(np.array(b, np.float64), x.dtype)])
                     for x, b in zip(case.arrays(), zip(*BAD_ELEMENTS)))
    return N, eps, a, nu, jnp.asarray(np.arange(len(N)) < len(case.N))


@functools.partial(jax.jit, static_argnames="law")
def _masked_batch(N, eps, a, nu, valid, nu_max, law="barnocki-davis"):
    mu = with_law(granjax.mu, law)

    def losses(eps, a, N, nu, valid):
        values = mu(N, eps, a, nu, nu_max)
        return jnp.where(valid, (values - 1) ** 2, jnp.zeros_like(values))

    reverse = jax.grad(lambda eps, a: jnp.sum(losses(eps, a, N, nu, valid)), argnums=(0, 1))(eps, a)
    forward = jax.vmap(jax.jacfwd(losses, argnums=(0, 1)))(eps, a, N, nu, valid)
    return {"reverse": jnp.stack([x.astype(jnp.float64) for x in reverse], axis=1),
            "forward": jnp.stack([x.astype(jnp.float64) for x in forward], axis=1)}


def masked_agreement(case, ref, gradients):
    """Per element and parameter: whether reverse mode is within rounding of forward mode (`masked_gradients`).

    8 ulp, times the conditioning u of e = eps exp(-u) for the exponential law (module
    docstring); below 100 times the smallest normal float either may be flushed to zero.
    """
    reverse, forward = gradients["reverse"], gradients["forward"]
    info = jnp.finfo(case.dtype)
    tolerance = np.full(forward.shape, 8 * float(info.eps))
    if case.law == "exponential":
        u = np.log(case.eps / np.where(ref["e"] > 0, ref["e"], case.eps))
        tolerance[:len(case.N)] *= np.maximum(1.0, u)[:, None]
    finite = np.isfinite(forward)
    close = np.abs(reverse - forward) <= tolerance * np.abs(forward) + 100 * float(info.tiny)
    return np.where(finite, close, ~np.isfinite(reverse))

