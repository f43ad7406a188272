"""Error against run time for the inverse e(N) and for the derivatives of mu, with throughput.

    python -m benchmarks.work_precision [--quick]

For the solve e(N), over N from just above N0 to 1e15 at several (eps, a, nu), against an
mpmath reference at 60 digits: the maximum and median relative error in e and in eps - e,
against the run time per point (after warm-up, block_until_ready), for
- granjax's solver at 0, 1, 2, ... Newton steps, in float64 and float32;
- plain bisection on e, 10 to 60 steps;
- Newton on e directly, without the reformulation;
- a scipy.optimize.brentq loop;
- optimistix.root_find with Newton and Bisection on e, if optimistix is installed (extra "bench").
For the exponential restitution law (law="exponential"), over N from 1e-3 to 1e15 at the
same (eps, a, nu), against tests.support.closure_reference: granjax's closure solver at
0, 1, 2, ... Newton steps (its default is 4 in float64, 3 in float32), and a brentq loop
on ln u. For d mu/d eps and d mu/d a: the implicit custom_jvp, autodiff through the unrolled
iterations, and central finite differences at several steps. Then the throughput of
granjax.mu against the explicit direction and the brentq loop, the cost of jacfwd, and
the exponential law's throughput and compile time against the default's.

Writes work_precision.{md,png,json} to --out (default benchmarks/results/; quick mode:
work_precision_quick.*).
"""

import argparse
import functools
import json
import math
import pathlib
import time

from benchmarks import _common
import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import mpmath as mp  # noqa: E402
import numpy as np  # noqa: E402

import granjax  # noqa: E402
from tests.support import closure_reference, reference  # noqa: E402
from tests.support import scipy_fit  # noqa: E402
from granjax import _closures  # noqa: E402
from granjax._inverse import restitution_and_complement  # noqa: E402
from granjax._solver import NEWTON_STEPS  # noqa: E402

PARAMETERS = [(0.5, 5.0, 0.4), (0.95, 5.0, 0.4), (1.0, 5.0, 0.4), (0.95, 1e-3, 0.7399), (1.0, 1e3, 1e-3)]
NU_MAX = 0.74


def test_set(per_triple, dtype=np.float64):
    """Points from just above N0 to 1e15, rounded to ``dtype``, with the reference at exactly those floats."""
    rows = []
    for eps, a, nu in PARAMETERS:
        N0 = float(reference.bagnold_number(0, eps, a, nu))
        near = N0 * (1 + np.geomspace(1e-12, 1e-1, per_triple // 3))
        far = np.geomspace(N0 * 1.2, 1e15, per_triple - per_triple // 3)
        rows += [(N, eps, a, nu) for N in np.concatenate([near, far])]
    points = np.array(rows).astype(dtype).astype(np.float64)
    nu_max = float(np.asarray(NU_MAX, dtype))
    e_ref, gap_ref = [], []
    for N, eps, a, nu in points:
        gap = reference.gap(N, eps, a, nu, nu_max)
        gap_ref.append(float(gap))
        e_ref.append(float(mp.mpf(eps) - gap))
    return points, np.array(e_ref), np.array(gap_ref)


def exponential_test_set(per_triple, dtype=np.float64):
    """Points from N = 1e-3 to 1e15 for the exponential law, with closure_reference's e and eps - e."""
    rows = [(N, eps, a, nu) for eps, a, nu in PARAMETERS for N in np.geomspace(1e-3, 1e15, per_triple)]
    points = np.array(rows).astype(dtype).astype(np.float64)
    nu_max = float(np.asarray(NU_MAX, dtype))
    e_ref, gap_ref = [], []
    for N, eps, a, nu in points:
        e, _, _ = closure_reference.inverse(N, eps, nu, closure_reference.exponential, law_parameters={"a": a},
                                            nu_max=nu_max)
        e_ref.append(float(e))
        gap_ref.append(float(mp.mpf(eps) - e))
    return points, np.array(e_ref), np.array(gap_ref)


def errors(e, gap, e_ref, gap_ref, dtype=np.float64):
    """Max and median relative errors in e (where e_ref is a normal number of ``dtype``) and in eps - e.

    A NaN counts as infinite. e_ref = 0 where the rounded input falls below N0, and for the
    exponential law e_ref falls below the smallest normal float as N -> 0: no relative error
    in the dtype is defined there (the absolute error is counted everywhere).
    """
    e, gap = np.asarray(e, np.float64), np.asarray(gap, np.float64)
    e_absolute = np.abs(e - e_ref)
    positive = e_ref >= float(jnp.finfo(dtype).tiny)
    e_error = e_absolute[positive] / e_ref[positive]
    gap_error = np.abs(gap - gap_ref) / gap_ref
    e_error[~np.isfinite(e_error)] = np.inf
    gap_error[~np.isfinite(gap_error)] = np.inf
    e_absolute[~np.isfinite(e_absolute)] = np.inf
    return {"max_e": float(e_error.max()), "median_e": float(np.median(e_error)), "max_abs_e": float(e_absolute.max()),
            "max_gap": float(gap_error.max()), "median_gap": float(np.median(gap_error))}


def tiled(points, size, dtype):
    """The points repeated to ``size`` rows; as they are where ``size`` is None (a quick run times the shapes it
    compiled for, rather than compiling every method twice)."""
    size = len(points) if size is None else size
    reps = math.ceil(size / len(points))
    big = np.tile(points, (reps, 1))[:size]
    return [jnp.asarray(column.astype(dtype)) for column in big.T]


# The methods: each maps (N, eps, a, nu) arrays to (e, eps - e).

def granjax_method(steps):
    def solve(N, eps, a, nu):
        e, _, _, gap, _ = restitution_and_complement(N, eps, a, nu, jnp.asarray(NU_MAX, N.dtype), steps)
        return e, gap
    return jax.jit(solve)


def exponential_method(steps):
    """granjax's closure solver for e = eps exp(-u) at a fixed number of Newton steps; eps - e = eps (1 - e^-u)."""
    law = _closures.LAWS["exponential"]

    def solve(N, eps, a, nu):
        s = jnp.sqrt(granjax.linear_concentration(nu, jnp.asarray(NU_MAX, N.dtype))) / N
        named = {"a": a, "nu": nu}
        H = _closures._solve(s, eps, named, law, _closures.unit_length, steps)
        e = _closures._state(H, s, eps, law, _closures.unit_length, named)[0]
        return e, -eps * jnp.expm1(-a * s * H)
    return jax.jit(solve)


def exponential_brentq_method(N, eps, a, nu):
    e = np.array([scipy_fit.exponential_restitution(*p) for p in zip(N, eps, a, nu)])
    return e, eps - e


def _log_residual(e, N, eps, a, nu):
    return jnp.log(granjax.bagnold_number(e, eps, a, nu)) - jnp.log(N)


def bisection_method(steps):
    def solve(N, eps, a, nu):
        low, high = jnp.zeros_like(eps), eps

        def step(_, bracket):
            low, high = bracket
            middle = 0.5 * (low + high)
            above = _log_residual(middle, N, eps, a, nu) > 0
            return jnp.where(above, low, middle), jnp.where(above, middle, high)

        low, high = jax.lax.fori_loop(0, steps, step, (low, high))
        e = 0.5 * (low + high)
        return e, eps - e
    return jax.jit(solve)


def newton_on_e_method(steps):
    def solve(N, eps, a, nu):
        def step(_, e):
            value, slope = jax.jvp(lambda e: _log_residual(e, N, eps, a, nu), (e,), (jnp.ones_like(e),))
            return jnp.clip(e - value / slope, 0.0, eps)  # keeps e in [0, eps]; at eps itself N is infinite
        e = jax.lax.fori_loop(0, steps, step, 0.5 * eps)
        return e, eps - e
    return jax.jit(solve)


def brentq_method(N, eps, a, nu):
    e = np.array([scipy_fit.restitution(*p) for p in zip(N, eps, a, nu)])
    return e, eps - e


def optimistix_methods():
    try:
        import optimistix as optx
    except ImportError:
        return {}

    def make(solver_name):
        def solve(N, eps, a, nu):
            def one(N, eps, a, nu):
                fn = lambda e, _: _log_residual(e, N, eps, a, nu)  # noqa: E731
                if solver_name == "Newton":
                    solver = optx.Newton(rtol=1e-14, atol=1e-14)
                    options = {}
                else:
                    solver = optx.Bisection(rtol=1e-14, atol=1e-14)
                    options = {"lower": 0.0, "upper": eps}
                solution = optx.root_find(fn, solver, 0.5 * eps, options=options, max_steps=256, throw=False)
                return solution.value
            e = jax.vmap(one)(N, eps, a, nu)
            return e, eps - e
        return jax.jit(solve)

    return {"optimistix Newton (on e)": make("Newton"), "optimistix Bisection (on e)": make("Bisection")}


def derivative_reference(points):
    """d mu/d eps and d mu/d a of the mpmath reference by mpmath's high-precision differences."""
    rows = []
    for N, eps, a, nu in points:
        def mu_of(eps, a):
            return reference.mu(N, eps, a, nu, NU_MAX)
        at = (mp.mpf(eps), mp.mpf(a))
        direction = (-1 if eps == 1 else 0)
        d_eps = mp.diff(lambda x: mu_of(x, at[1]), at[0], direction=direction)
        d_a = mp.diff(lambda x: mu_of(at[0], x), at[1])
        rows.append((float(d_eps), float(d_a)))
    return np.array(rows)


def derivative_methods(steps):
    def jac(implicit):
        def mu_of(N, eps, a, nu):
            return restitution_and_complement(N, eps, a, nu, NU_MAX, implicit=implicit)[4]
        return jax.jit(jax.vmap(jax.jacfwd(mu_of, argnums=(1, 2))))

    methods = {"implicit custom_jvp (granjax)": jac(True), "autodiff through the iterations": jac(False)}
    for step in steps:
        def central(N, eps, a, nu, step=step):
            # Relative steps; one-sided (backward) in eps at eps = 1, where eps + h leaves the domain.
            h_eps, h_a = step * eps, step * a
            forward = jnp.where(eps + h_eps > 1, eps, eps + h_eps)
            d_eps = (granjax.mu(N, forward, a, nu) - granjax.mu(N, eps - h_eps, a, nu)) / (forward - eps + h_eps)
            d_a = (granjax.mu(N, eps, a + h_a, nu) - granjax.mu(N, eps, a - h_a, nu)) / (2 * h_a)
            return d_eps, d_a
        methods[f"central difference, step {step:g}"] = jax.jit(central)
    return methods


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a small smoke run (used by the test suite)")
    parser.add_argument("--out", type=pathlib.Path, default=_common.RESULTS, help="folder for the table and figure")
    args = parser.parse_args()
    started = time.perf_counter()
    per_triple, batch, derivative_points = (12, None, 10) if args.quick else (60, 1 << 17, 40)
    throughput_points = 1 << 14 if args.quick else 1_000_000
    # A quick run shows that every measurement runs; its timings are not kept, so one repeat does.
    seconds = functools.partial(_common.seconds, repeats=1 if args.quick else 9)
    ratio = functools.partial(_common.ratio, rounds=1 if args.quick else 15)

    test_sets = {np.float64: test_set(per_triple), np.float32: test_set(per_triple, np.float32),
                 ("exponential", np.float64): exponential_test_set(per_triple),
                 ("exponential", np.float32): exponential_test_set(per_triple, np.float32)}
    points, e_ref, gap_ref = test_sets[np.float64]
    rows = []

    def measure(name, family, dtype, method, work, size=batch, python_loop=False, law=None):
        points, e_ref, gap_ref = test_sets[dtype if law is None else (law, dtype)]
        if python_loop:
            subset = points[: min(len(points), 60 if args.quick else 300)]
            start = time.perf_counter()
            e, gap = method(*subset.T)
            per_point = (time.perf_counter() - start) / len(subset)
            result = errors(e, gap, e_ref[: len(subset)], gap_ref[: len(subset)], dtype)
            compile_seconds = 0.0
        else:
            arguments = [jnp.asarray(c.astype(dtype)) for c in points.T]
            start = time.perf_counter()
            compiled = method.lower(*arguments).compile()
            e, gap = jax.block_until_ready(compiled(*arguments))
            compile_seconds = time.perf_counter() - start
            result = errors(e, gap, e_ref, gap_ref, dtype)
            big = tiled(points, size, dtype)
            # The compiled program serves the test set's shape only; jit compiles the tiled batch's.
            per_point = seconds(compiled if size is None else method, *big) / len(big[0])
        rows.append(dict(method=name, family=family, dtype=np.dtype(dtype).name, work=work, law=law or "barnocki-davis",
                         seconds_per_point=per_point, compile_seconds=compile_seconds, **result))

    def granjax_steps(dtype):
        """Steps 0 to 6 (the table shows that the default is the fewest that reach full precision); in a quick run,
        which shows that each measurement runs, the default alone."""
        return (NEWTON_STEPS[jnp.dtype(dtype)],) if args.quick else range(0, 7)

    for dtype in (np.float64, np.float32):
        for steps in granjax_steps(dtype):
            measure(f"granjax, {steps} Newton steps", f"granjax ({np.dtype(dtype).name})", dtype,
                    granjax_method(steps), steps)
    for steps in (60,) if args.quick else (10, 20, 30, 40, 50, 60):
        measure(f"bisection on e, {steps} steps", "bisection on e", np.float64, bisection_method(steps), steps)
    for steps in (5,) if args.quick else (5, 10, 20, 40):
        measure(f"Newton on e, {steps} steps", "Newton on e", np.float64, newton_on_e_method(steps), steps)
    measure("scipy brentq loop", "scipy brentq", np.float64, brentq_method, 0, python_loop=True)
    for name, method in optimistix_methods().items():
        measure(name, name, np.float64, method, 0, size=None if batch is None else batch // 8)
    for dtype in (np.float64, np.float32):
        for steps in granjax_steps(dtype):
            measure(f"exponential law, granjax, {steps} Newton steps", f"exponential, granjax ({np.dtype(dtype).name})",
                    dtype, exponential_method(steps), steps, law="exponential")
    measure("exponential law, scipy brentq loop", "exponential, scipy brentq", np.float64, exponential_brentq_method,
            0, python_loop=True, law="exponential")

    # Derivatives.
    subset = points[np.linspace(0, len(points) - 1, derivative_points).astype(int)]
    exact = derivative_reference(subset)
    derivative_rows = []
    for name, method in derivative_methods(steps=(1e-6,) if args.quick else (1e-2, 1e-4, 1e-6, 1e-8, 1e-10)).items():
        arguments = [jnp.asarray(c) for c in subset.T]
        d_eps, d_a = (np.asarray(x) for x in method(*arguments))
        relative = np.abs(np.stack([d_eps, d_a], axis=1) - exact) / np.abs(exact)
        nonfinite = int((~np.isfinite(relative)).any(axis=1).sum())
        relative[~np.isfinite(relative)] = np.inf
        big = tiled(subset, batch, np.float64)
        per_point = seconds(method, *big) / len(big[0])
        finite = np.isfinite(relative).all(axis=1)
        derivative_rows.append(dict(method=name, seconds_per_point=per_point, nonfinite=nonfinite,
                                    max_eps=float(relative[finite, 0].max()), max_a=float(relative[finite, 1].max()),
                                    median=float(np.median(relative))))

    # Throughput.
    rng = np.random.default_rng(0)
    n = throughput_points
    eps = rng.uniform(0.5, 1.0, n)
    a = 10 ** rng.uniform(-1, 1, n)
    nu = rng.uniform(0.3, 0.7, n)
    e_given = eps * rng.uniform(0, 1, n)
    N = np.asarray(granjax.bagnold_number(e_given, eps, a, nu)) * 10 ** rng.uniform(-0.5, 0.5, n)
    N, eps, a, nu, e_given = (jnp.asarray(x) for x in (N, eps, a, nu, e_given))
    inverse = jax.jit(granjax.mu)
    explicit = jax.jit(lambda e, eps, a, nu: (granjax.stress_ratio(e), granjax.bagnold_number(e, eps, a, nu)))
    # As in a fit: one (eps, a) for all points, d mu_i/d(eps, a) at every point by jacfwd.
    jacobian = jax.jit(jax.jacfwd(granjax.mu, argnums=(1, 2)))
    t_inverse = seconds(inverse, N, eps, a, nu)
    t_explicit = seconds(explicit, e_given, eps, a, nu)
    jacobian_over_mu = ratio(jacobian, inverse, N, 0.95, 5.0, nu)
    # The brentq loop on the same kind of points (a subset: it runs at microseconds per point).
    subset = slice(0, 200 if args.quick else 2000)
    start = time.perf_counter()
    brentq_method(*(np.asarray(x)[subset] for x in (N, eps, a, nu)))
    brentq_per_point = (time.perf_counter() - start) / len(np.asarray(N)[subset])
    # The exponential law against the default on the same points: throughput, jacfwd, compile time.
    def exponential_mu(N, eps, a, nu):
        return granjax.mu(N, eps, a, nu, law="exponential")

    exponential = jax.jit(exponential_mu)
    exponential_jacobian = jax.jit(jax.jacfwd(exponential_mu, argnums=(1, 2)))
    compile_seconds = {}
    # A fresh trace and compilation of each (the library's own jit caches are bypassed by the new outer function).
    for key, function in (("default", lambda *x: granjax.mu(*x)), ("exponential", lambda *x: exponential_mu(*x))):
        start = time.perf_counter()
        jax.jit(function).lower(N, eps, a, nu).compile()
        compile_seconds[key] = time.perf_counter() - start
    t_exponential = seconds(exponential, N, eps, a, nu)
    throughput_exponential = {
        "points_per_second": n / t_exponential,
        "over_default": ratio(exponential, inverse, N, eps, a, nu),
        "jacfwd_over_mu": ratio(exponential_jacobian, exponential, N, 0.95, 5.0, nu),
        "compile_seconds": compile_seconds["exponential"],
        "default_compile_seconds": compile_seconds["default"],
    }
    throughput = {
        "exponential": throughput_exponential,
        "points": n,
        "mu_points_per_second": n / t_inverse,
        "explicit_points_per_second": n / t_explicit,
        "fraction_of_explicit": t_explicit / t_inverse,
        "brentq_seconds_per_point": brentq_per_point,
        "speedup_over_brentq": brentq_per_point / (t_inverse / n),
        "jacfwd_over_mu": jacobian_over_mu,
    }

    suffix = "_quick" if args.quick else ""
    machine = _common.machine()
    report = render(rows, derivative_rows, throughput, machine, time.perf_counter() - started, derivative_points)
    print(report)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / f"work_precision{suffix}.md").write_text(report)
    (args.out / f"work_precision{suffix}.json").write_text(json.dumps(
        {"machine": machine, "solve": rows, "derivatives": derivative_rows, "throughput": throughput}, indent=1))
    figure(rows, derivative_rows, args.out / f"work_precision{suffix}.png", machine)


def render(rows, derivative_rows, throughput, machine, elapsed, derivative_points):
    lines = [f"Measured on: {machine} (benchmark ran {elapsed:.0f} s)", "",
             "Solve e(N): relative errors against mpmath (60 digits), N from N0(1+1e-12) to 1e15 (the paper's "
             "law) or from 1e-3 to 1e15 (the exponential law), "
             f"{len(PARAMETERS)} (eps, a, nu) triples", "",
             "| method | dtype | max rel err e | median rel err e | max abs err e | max rel err eps-e | "
             "median rel err eps-e | ns/point | compile s |",
             "|---|---|---|---|---|---|---|---|---|"]
    for row in rows:
        lines.append(f"| {row['method']} | {row['dtype']} | {row['max_e']:.2g} | {row['median_e']:.2g} | "
                     f"{row['max_abs_e']:.2g} | {row['max_gap']:.2g} | {row['median_gap']:.2g} | {1e9 * row['seconds_per_point']:.1f} | "
                     f"{row['compile_seconds']:.2f} |")
    lines += ["", "Derivatives of mu against mpmath's differences of the reference", "",
              "| method | max err d mu/d eps | max err d mu/d a | median err | points with NaN or inf | ns/point |",
              "|---|---|---|---|---|---|"]
    for row in derivative_rows:
        lines.append(f"| {row['method']} | {row['max_eps']:.2g} | {row['max_a']:.2g} | {row['median']:.2g} | "
                     f"{row['nonfinite']} of {derivative_points} | {1e9 * row['seconds_per_point']:.1f} |")
    t = throughput
    lines += ["", f"Throughput on {t['points']:,} points", "",
              f"- granjax.mu: {t['mu_points_per_second']:.3g} points/s",
              f"- explicit direction (stress_ratio and bagnold_number at given e): {t['explicit_points_per_second']:.3g} "
              f"points/s; granjax.mu runs at {t['fraction_of_explicit']:.2f} of it (aim: >= 0.25)",
              f"- scipy brentq loop: {1e6 * t['brentq_seconds_per_point']:.1f} us per point on the same kind of points; "
              f"granjax.mu is {t['speedup_over_brentq']:.3g}x faster (aim: >= 1000x)",
              f"- jacfwd of mu in (eps, a) (one eps, a for all points, as in a fit) costs {t['jacfwd_over_mu']:.2f}x mu "
              "(median of 15 interleaved timings) "
              "(aim: <= 2x)"]
    x = t["exponential"]
    lines += [f"- law=\"exponential\": {x['points_per_second']:.3g} points/s, {x['over_default']:.2f}x the time of the "
              f"default law (median of 15 interleaved timings); jacfwd in (eps, a) costs {x['jacfwd_over_mu']:.2f}x its mu; "
              f"compiling mu for these points takes {x['compile_seconds']:.2f} s against {x['default_compile_seconds']:.2f} s "
              "for the default", ""]
    return "\n".join(lines)


def figure(rows, derivative_rows, path, machine):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(12, 5), layout="constrained")
    FigureCanvasAgg(fig)
    solve_axis, derivative_axis = fig.subplots(1, 2)
    floor = 1e-17
    families = dict.fromkeys(row["family"] for row in rows)
    for k, family in enumerate(families):
        members = [row for row in rows if row["family"] == family]
        x = [1e9 * row["seconds_per_point"] for row in members]
        y = [min(max(row["max_gap"], floor), 1e3) for row in members]
        solve_axis.loglog(x, y, "o-", color=f"C{k}", label=family, ms=4)
        if "granjax" in family:
            for row, xi, yi in zip(members, x, y):
                solve_axis.annotate(str(row["work"]), (xi, yi), fontsize=7, xytext=(3, 3), textcoords="offset points")
    solve_axis.set_xlabel("run time per point, ns (after warm-up)")
    solve_axis.set_ylabel("max relative error in eps - e (clipped to [1e-17, 1e3])")
    solve_axis.set_title("solve e(N): error against run time (labels: Newton steps)", fontsize=10)
    solve_axis.legend(fontsize=7)
    solve_axis.grid(True, alpha=0.3)
    for k, row in enumerate(derivative_rows):
        error = min(max(row["max_eps"], row["max_a"], floor), 1e3) if not row["nonfinite"] else 1e3
        derivative_axis.loglog(1e9 * row["seconds_per_point"], error, "s", color=f"C{k}", label=row["method"])
    derivative_axis.set_xlabel("run time per point, ns")
    derivative_axis.set_ylabel("max relative error in d mu/d eps, d mu/d a (1e3: NaN somewhere)")
    derivative_axis.set_title("derivatives of mu", fontsize=10)
    derivative_axis.legend(fontsize=7)
    derivative_axis.grid(True, alpha=0.3)
    fig.suptitle(f"granjax work-precision: {machine}", fontsize=9)
    fig.savefig(path, dpi=140)


if __name__ == "__main__":
    main()
