"""The stiff and extreme cases of tests/test_stability.py, as a table.

    python -m benchmarks.stability

For each case: its points, the worst error in e (as a multiple of its target) and in mu
(relative) against the mpmath reference, the counts of NaN and inf, whether gradients and
Hessians are finite, whether the gradient in a agrees with a central difference, and
whether reverse mode over the whole batch, with out-of-range points masked out of the loss,
gives each point's own forward-mode gradient.
Writes benchmarks/results/stability.md.
"""

from benchmarks import _common
import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import granjax  # noqa: E402
from tests.support import stability_cases  # noqa: E402


def finite_difference_agreement(case, result):
    """How many gradients d mu/d a agree with a central difference to within the difference's own error.

    Step h = 1e-4 a. The difference carries a truncation error ~1e-8 (relative) and a
    rounding error ~ulp mu / h; stencils that straddle the kink at N0 (one end clamped)
    are left out, as no difference quotient is meaningful there.
    """
    N, eps, a, nu = case.arrays()
    h = 1e-4 * a
    nu_max = jnp.asarray(stability_cases.NU_MAX, case.dtype)
    mu = stability_cases.with_law(granjax.mu, case.law)
    restitution = stability_cases.with_law(granjax.restitution, case.law)
    up, down = (mu(N, eps, a + s * h, nu, nu_max) for s in (1, -1))
    clamped = [np.asarray(restitution(N, eps, a + s * h, nu, nu_max)) == 0 for s in (1, -1)]
    usable = (clamped[0] == clamped[1]) & np.isfinite(result["gradient"][:, 2])
    difference = np.asarray((up - down) / (2 * h), np.float64)
    gradient = result["gradient"][:, 2]
    allowed = 1e-6 * np.abs(gradient) + 10 * np.finfo(case.dtype).eps * result["mu"] / np.asarray(h, np.float64)
    agree = np.abs(difference - gradient) <= allowed
    return f"{int((agree & usable).sum())}/{int(usable.sum())}"


def masked_agreement(case, ref, gradients):
    """Whether a masked batch's reverse-mode gradient is each point's forward-mode one (as the test asks)."""
    same = (bool(stability_cases.masked_agreement(case, ref, gradients).all())
            and not gradients["reverse"][len(case.N):].any())
    return f"{'yes' if same else 'NO'} ({len(stability_cases.BAD_ELEMENTS)} bad points masked)"


def main():
    pairs = stability_cases.cases()
    case_list = [case for case, _ in pairs]
    results = stability_cases.evaluate(case_list + stability_cases.widened(case_list))
    representable = stability_cases.representable_hessian(case_list, results)
    results = results[:len(case_list)]
    masked = stability_cases.masked_gradients(case_list)
    lines = [f"Measured on: {_common.machine()}", "",
             "| case | points (N <= 1e15) | worst e error / target | worst rel. error mu | NaN | inf | "
             "finite gradients | finite Hessians | d mu/d a agrees with a difference | masked reverse = forward | verdict |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for (case, ref), result, fits, gradients in zip(pairs, results, representable, masked):
        verdict = stability_cases.check(case, ref, result)
        nan = int(np.isnan(result["e"]).sum() + np.isnan(result["mu"]).sum())
        inf = int(np.isinf(result["e"]).sum() + np.isinf(result["mu"]).sum())
        ok = verdict["e_ok"].all() and verdict["mu_ok"].all() and not verdict["nonfinite"].any()
        tier_one = verdict["tier_one"]
        ok &= bool(verdict["finite_gradient"][tier_one].all() and verdict["finite_hessian"][tier_one & fits].all())
        agreement = masked_agreement(case, ref, gradients)
        ok &= agreement.startswith("yes")
        hessians = f"{int(verdict['finite_hessian'].sum())}/{len(case.N)}"
        if not fits.all():
            hessians += f" ({int((~fits).sum())} overflow {case.dtype.name})"
        lines.append(
            f"| {case.name} | {len(case.N)} ({int(tier_one.sum())}) | {verdict['e_excess'].max():.2g} | "
            f"{np.max(verdict['mu_relative']):.2g} | {nan} | {inf} | "
            f"{int(verdict['finite_gradient'].sum())}/{len(case.N)} | {hessians} | "
            f"{finite_difference_agreement(case, result)} | {agreement} | {'pass' if ok else 'FAIL'} |"
        )
    report = "\n".join(lines) + "\n"
    print(report)
    _common.RESULTS.mkdir(parents=True, exist_ok=True)
    (_common.RESULTS / "stability.md").write_text(report)


if __name__ == "__main__":
    main()
