# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#       format_version: '1.3'
#       jupytext_version: 1.19.8
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Where the data carry information about eps and a
#
# A fit of Berzi's theory gives two numbers, the dry coefficient of restitution eps and the constant a of the
# Stokes-number closure, and an uncertainty ellipse. This notebook shows why: which Bagnold numbers N tell us
# about eps and which about a, how the two trade off, how the real (profile-likelihood) uncertainty compares
# with the Gaussian ellipse, and where a new experiment would help most. Everything is computed from granjax
# functions and their exact Jacobians; no model equation is typed again here.
#
# The data set fitted in section 5 is the bundled **synthetic** one (made from the model at eps = 0.95, a = 5
# with 5 % noise, `data/make_synthetic.py`); it is not Bagnold's measurements.

# %%
import pathlib

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import granjax  # noqa: E402
from granjax import data, fit  # noqa: E402

DATA = pathlib.Path(granjax.__file__).resolve().parents[1] / "data"  # the clone's data/, from any folder
EPS, A = 0.95, 5.0  # the paper's values for Fig. 2
CONCENTRATIONS = (0.40, 0.56)
N = jnp.geomspace(1.0, 1e5, 600)
MACRO_VISCOUS, GRAIN_INERTIA = 40.0, 450.0


def regimes(axis):
    axis.axvspan(N[0], MACRO_VISCOUS, color="tab:blue", alpha=0.07, lw=0)
    axis.axvspan(GRAIN_INERTIA, N[-1], color="tab:red", alpha=0.07, lw=0)
    axis.set_xscale("log")
    axis.set_xlim(N[0], N[-1])
    axis.set_xlabel("Bagnold number $N$ (Eq. 8)")


# %% [markdown]
# ## 1. The model chain: e(N) and mu(N)
#
# Eq. (9) is inverted for the restitution coefficient e(N) and Eq. (6) turns it into the stress ratio mu.

# %%
figure, (left, right) = plt.subplots(1, 2, figsize=(11, 4), layout="constrained")
for nu, style in zip(CONCENTRATIONS, ("--", "-")):
    N0 = float(granjax.bagnold_number(0.0, EPS, A, nu))
    left.plot(N, granjax.restitution(N, EPS, A, nu), "k", ls=style, label=rf"$e(N)$, $\nu$ = {nu}")
    right.plot(N, granjax.mu(N, EPS, A, nu), "k", ls=style, label=rf"$\mu(N)$, $\nu$ = {nu}")
    for axis in (left, right):
        axis.axvline(N0, color="0.6", lw=0.8, ls=style)
    print(f"nu = {nu}: onset of the grain-inertia branch N0 = N(e = 0) = {N0:.6f}")
left.axhline(EPS, color="k", ls=":", label=r"$e = \varepsilon$")
left.set_ylabel("coefficient of restitution $e$")
right.axhline(float(granjax.stress_ratio(0.0)), color="k", ls="-.", label="$e$ = 0 (macro-viscous)")
right.axhline(float(granjax.stress_ratio(EPS)), color="k", ls=":", label=r"$e = \varepsilon$ (grain inertia)")
right.set_ylabel(r"stress ratio $\mu = s/p$")
for axis in (left, right):
    regimes(axis)
    axis.legend(fontsize=8)
figure.suptitle(r"$\varepsilon$ = 0.95, $a$ = 5; grey lines: the clamp at $N_0$; shaded: Bagnold's regimes "
                "$N$ < 40, $N$ > 450")
plt.show()

# %% [markdown]
# Below N0 Eq. (9) has no root with e >= 0: e is clamped to 0 and mu sits at its macro-viscous value
# 0.8195. Above N0, e climbs towards eps and mu falls to mu(eps) = 0.2177. The clamp falls inside Bagnold's
# transitional range, and the denser mixture (nu = 0.56) starts its descent later, at a larger N0.

# %% [markdown]
# ## 2. Sensitivity maps: d mu/d eps and d mu/d a

# %%
sensitivity = jax.jit(jax.vmap(jax.jacfwd(granjax.mu, argnums=(1, 2)), in_axes=(0, None, None, None)))
figure, axes = plt.subplots(1, 2, figsize=(11, 4), layout="constrained")
for nu, style in zip(CONCENTRATIONS, ("--", "-")):
    d_eps, d_a = sensitivity(N, EPS, A, nu)
    mu = granjax.mu(N, EPS, A, nu)
    axes[0].plot(N, d_eps, "C0", ls=style, label=rf"$\partial\mu/\partial\varepsilon$, $\nu$ = {nu}")
    axes[0].plot(N, 10 * d_a, "C1", ls=style, label=rf"$10\,\partial\mu/\partial a$, $\nu$ = {nu}")
    axes[1].plot(N, EPS / mu * d_eps, "C0", ls=style,
                 label=rf"$(\varepsilon/\mu)\,\partial\mu/\partial\varepsilon$, $\nu$ = {nu}")
    axes[1].plot(N, A / mu * d_a, "C1", ls=style, label=rf"$(a/\mu)\,\partial\mu/\partial a$, $\nu$ = {nu}")
axes[0].set_ylabel(r"sensitivity ($\partial\mu/\partial a$ scaled by 10)")
axes[1].set_ylabel(r"elasticity $(\theta/\mu)\,\partial\mu/\partial\theta$")
for axis in axes:
    regimes(axis)
    axis.axhline(0, color="k", lw=0.5)
    axis.legend(fontsize=7)
plt.show()

# %% [markdown]
# Neither parameter matters below N0: there mu is the constant mu(e = 0) and both derivatives are exactly
# zero. Just above N0, a matters most (it sets where the branch starts; its elasticity peaks near 0.85);
# far above it, only eps is felt, with an elasticity near -9.3: a 1 % change in eps moves mu by about 9 % as
# e -> eps. The elasticity of a fades like 1/N (0.02 at N = 1e4), so points at N >> N0 say almost nothing
# about a.

# %% [markdown]
# ## 3. Sensitivity to the measured concentration

# %%
d_mu_d_nu = jax.jit(jax.vmap(jax.grad(granjax.mu, argnums=3), in_axes=(0, None, None, None)))
figure, axis = plt.subplots(figsize=(6.5, 4), layout="constrained")
for nu, style in zip(CONCENTRATIONS, ("--", "-")):
    axis.plot(N, 0.01 * d_mu_d_nu(N, EPS, A, nu), "k", ls=style, label=rf"$\nu$ = {nu}")
regimes(axis)
axis.set_ylabel(r"change of $\mu$ for an error of 0.01 in $\nu$")
axis.legend()
plt.show()
worst = {nu: float(jnp.max(jnp.abs(0.01 * d_mu_d_nu(N, EPS, A, nu)))) for nu in CONCENTRATIONS}
print("largest shift of mu from a 0.01 error in nu:", {k: round(v, 4) for k, v in worst.items()})

# %% [markdown]
# An error in nu enters through the linear concentration lambda(nu) of Eq. (9), i.e. it shifts N0. Its effect
# is confined to the steep part of the curve just above N0, where an error of 0.01 in nu moves mu by a few
# hundredths, comparable to 5 % noise; it is much larger at nu = 0.56 than at 0.40 because lambda diverges
# as nu -> 0.74.

# %% [markdown]
# ## 4. Information along N: the Fisher matrix J^T W J

# %%
dataset = data.load(DATA / "synthetic_bagnold.csv")
result = fit.fit(dataset)
J = result.search.jacobian  # dr/d(eps, a) at the optimum, weighted by 1/sigma
order = np.argsort(dataset.N)
contributions = np.einsum("ij,ik->ijk", J, J)[order]  # each point's J_i^T J_i
cumulative = np.cumsum(contributions, axis=0)
determinant = np.linalg.det(cumulative)
condition = np.array([np.linalg.cond(m) if d > 0 else np.inf for m, d in zip(cumulative, determinant)])
figure, axes = plt.subplots(1, 2, figsize=(11, 4), layout="constrained")
axes[0].loglog(dataset.N[order], contributions[:, 0, 0], "C0o",
               label=r"$(\partial r/\partial\varepsilon)^2$: information on $\varepsilon$")
axes[0].loglog(dataset.N[order], contributions[:, 1, 1], "C1s", label=r"$(\partial r/\partial a)^2$: information on $a$")
axes[0].set_ylabel("Fisher information of one point")
axes[1].loglog(dataset.N[order], np.where(determinant > 0, determinant, np.nan), "k.-", label=r"$\det J^T W J$")
axes[1].loglog(dataset.N[order], condition, "C3.-", label="condition number")
axes[1].set_ylabel("of the points up to $N$")
for axis in axes:
    axis.set_xlabel("Bagnold number $N$ of the point")
    axis.legend(fontsize=8)
plt.show()
print(f"fitted correlation of eps and a: {result.correlation[0, 1]:+.3f}")

# %% [markdown]
# Points below N0 carry no information at all, so the determinant stays zero until the first point on the
# grain-inertia branch; with one such point the matrix has rank one, and it takes points at different
# distances above N0 to separate the two parameters. Information on a comes from the knee of the curve, on
# eps from the plateau. They are positively correlated because both a larger eps and a larger a raise N0
# (Eq. 9): the data pin N0, so raising one is partly compensated by raising the other.

# %% [markdown]
# ## 5. The fit to the bundled SYNTHETIC data: landscape, ellipses and profile likelihood

# %%
print(result.report(synthetic=dataset.synthetic))
eps_grid = np.linspace(result["eps"] - 5 * result.std["eps"], min(result["eps"] + 5 * result.std["eps"], 0.9999), 81)
a_grid = np.linspace(result["a"] - 5 * result.std["a"], result["a"] + 5 * result.std["a"], 81)
E, Agrid = np.meshgrid(eps_grid, a_grid)
problem = result.search.problem  # the fit's own residuals, through its compiled kernel
residuals, _ = problem.evaluate(problem.unconstrained(np.stack([E.ravel(), Agrid.ravel()], axis=1)))
surface = np.sum(residuals**2, axis=1).reshape(E.shape) - result.chi2
inverse = np.linalg.inv(np.asarray(result.covariance))
offset = np.stack([E - result["eps"], Agrid - result["a"]], axis=-1)
quadratic = np.einsum("...i,ij,...j->...", offset, inverse, offset)
levels = [2.2957, 5.9915]  # chi^2 quantiles with 2 degrees of freedom at 68.27 % and 95 %: joint regions
figure, axes = plt.subplots(1, 2, figsize=(11, 4.5), layout="constrained")
shade = axes[0].contourf(E, Agrid, np.log10(surface + 1e-3), 30, cmap="viridis")
figure.colorbar(shade, ax=axes[0], label=r"$\log_{10}(\chi^2 - \chi^2_\mathrm{min})$")
axes[0].set_title(r"loss landscape over $(\varepsilon, a)$")
for axis in axes:
    axis.contour(E, Agrid, quadratic, levels, colors="w" if axis is axes[0] else "C0", linestyles="--")
    axis.contour(E, Agrid, surface, levels, colors="r")
    axis.plot(result["eps"], result["a"], "k+", ms=12, label="fit (the optimum)")
    axis.plot(0.95, 5.0, "kx", ms=8, label=r"truth ($\varepsilon$ = 0.95, $a$ = 5)")
    axis.set_xlabel(r"$\varepsilon$")
    axis.set_ylabel("$a$")
axes[1].plot([], [], "C0--", label="Gauss-Newton ellipses")
axes[1].plot([], [], "r-", label="likelihood regions")
axes[1].legend(fontsize=8, loc="upper left")
axes[1].set_title("68 % and 95 % regions")
plt.show()
for name in result.names:
    value, std = result[name], result.std[name]
    low, high = result.intervals[name]["95%"]
    print(f"{name}: 95 % profile interval [{low:.5g}, {high:.5g}], Gaussian [{value - 1.96 * std:.5g}, "
          f"{value + 1.96 * std:.5g}]; asymmetry (high - value)/(value - low) = {(high - value) / (value - low):.3f}")

# %% [markdown]
# With 40 points at 5 % the likelihood is close to Gaussian, so the ellipses and the likelihood contours
# nearly coincide at 68 %. Towards 95 % they part slightly: the likelihood region is not symmetric, and the
# profile intervals reach a little further below the optimum than above it (asymmetry ratios near 0.97
# above). With fewer points, or data only just above N0, the difference grows; the profile intervals are
# the ones to report. The x marks the truth (0.95, 5), inside the 95 % region, as it should be for a
# synthetic set.

# %% [markdown]
# ## 6. Design of a new experiment: D-optimal Bagnold numbers
#
# A new point at (N, nu) with noise sigma = 5 % of mu adds g g^T / sigma^2 to the Fisher matrix, with
# g = (d mu/d eps, d mu/d a) from the same Jacobians. D-optimal design picks the N that maximise
# det J^T W J. Below N0 a point adds nothing (g = 0), and the objective has a kink at N0, so the points are
# chosen greedily on a fine grid of candidates rather than by a gradient step that could slide below N0.

# %%
NU_NEW, NEW_POINTS, NOISE = 0.40, 3, 0.05
fisher_now = J.T @ J
candidates = np.geomspace(10.0, 1e5, 2000)
gradient = jax.jit(jax.vmap(jax.grad(granjax.mu, argnums=(1, 2)), in_axes=(0, None, None, None)))
g = np.stack([np.asarray(x) for x in gradient(jnp.asarray(candidates), result["eps"], result["a"], NU_NEW)], axis=1)
g /= NOISE * np.asarray(granjax.mu(jnp.asarray(candidates), result["eps"], result["a"], NU_NEW))[:, None]


def log_det(fisher):
    return np.linalg.slogdet(fisher)[1]


chosen, fisher = [], fisher_now.copy()
gains = []
for _ in range(NEW_POINTS):
    gain = np.array([log_det(fisher + np.outer(x, x)) for x in g]) - log_det(fisher)
    gains.append(gain)
    best = int(np.argmax(gain))
    chosen.append(candidates[best])
    fisher = fisher + np.outer(g[best], g[best])

figure, axis = plt.subplots(figsize=(6.5, 4), layout="constrained")
for k, gain in enumerate(gains):
    axis.semilogx(candidates, gain, label=f"gain of new point {k + 1}")
    axis.axvline(chosen[k], color=f"C{k}", ls="--")
axis.axvline(float(granjax.bagnold_number(0.0, result["eps"], result["a"], NU_NEW)), color="0.5", lw=0.8, label="$N_0$")
axis.set_xlabel(rf"Bagnold number $N$ of the new point ($\nu$ = {NU_NEW})")
axis.set_ylabel(r"increase of $\log\det J^T W J$")
axis.legend(fontsize=8)
plt.show()


def standard_errors(fisher):
    return np.sqrt(np.diag(np.linalg.inv(fisher)))


plateau = fisher_now + 3 * np.outer(g[-1], g[-1])
for label, matrix in (("now", fisher_now), ("with the D-optimal points", fisher), ("with 3 points at N = 1e5", plateau)):
    eps_error, a_error = standard_errors(matrix)
    print(f"{label:>28}: standard errors eps {eps_error:.3e}, a {a_error:.4f}")
print("D-optimal Bagnold numbers at nu = 0.40:", np.round(chosen, 1))

# %% [markdown]
# The best new points sit on the knee just above N0 (all three at the same N here: repeating the most
# informative measurement beats spreading it), where mu depends on both parameters with different weights,
# so they shrink the ellipse along its long axis: a's standard error drops by about a fifth, eps's by a few
# per cent. Points on the plateau would instead tighten eps (by about a tenth) and leave a almost as it is.
# Which is better depends on which parameter one cares about; D-optimality weighs both by the volume of the
# ellipse.
#
# **Why the points sit just above N0, and what that assumes.** g / sigma is largest where mu falls most
# steeply with N: just above the onset N0, where e leaves 0 and mu drops from its e = 0 plateau. There a
# small change of a moves the whole knee along N, so mu changes by a large fraction of itself. The criterion
# is the Fisher information at the fitted parameters, so the choice assumes
# - that the model is right, including its sharp onset (the Barnocki-Davis law has one; the exponential law,
#   and perhaps the real fluid, has none);
# - that the parameters are close to the fitted ones: N0 itself moves with them (next cell), so a point
#   planned a few per cent above N0 may in fact lie below it, where it adds nothing;
# - that N can be set to within a few per cent, and that sigma is 5 % of mu there as elsewhere;
# - that a linearised (local) information describes the gain, while at N0 mu has a kink.
#
# A design that does not stake everything on these spreads the points over the knee (say 1.2 to 3 N0), or
# averages the criterion over the posterior of (eps, a) (Bayesian design).

# %%
onset_gradient = jax.grad(granjax.bagnold_number, argnums=(1, 2))(0.0, result["eps"], result["a"], NU_NEW)
onset = float(granjax.bagnold_number(0.0, result["eps"], result["a"], NU_NEW))
onset_g = np.array([float(x) for x in onset_gradient])
onset_error = float(np.sqrt(onset_g @ result.covariance @ onset_g))
print(f"N0 at nu = {NU_NEW}: {onset:.1f} +/- {onset_error:.1f} ({100 * onset_error / onset:.1f} %, delta method)")
print("D-optimal points relative to N0:", np.round(np.array(chosen) / onset, 3),
      f"= {np.round((np.array(chosen) / onset - 1) / (onset_error / onset), 1)} standard errors of N0 above it")

# %% [markdown]
# ## 7. Check: the implicit Jacobians against finite differences

# %%
check_points = [(120.0, 0.40), (500.0, 0.40), (3000.0, 0.56), (2e4, 0.56)]
for n, nu in check_points:
    exact = np.array(jax.grad(granjax.mu, argnums=(1, 2, 3))(n, result["eps"], result["a"], nu))
    steps = np.array([1e-6, 1e-6 * result["a"], 1e-6])
    base = np.array([result["eps"], result["a"], nu])
    difference = []
    for k in range(3):
        up, down = base.copy(), base.copy()
        up[k] += steps[k]
        down[k] -= steps[k]
        difference.append((float(granjax.mu(n, *up)) - float(granjax.mu(n, *down))) / (2 * steps[k]))
    relative = np.abs(exact - np.array(difference)) / np.abs(exact)
    print(f"N = {n:>7g}, nu = {nu}: relative difference (eps, a, nu) = {np.array2string(relative, precision=2)}")

# %% [markdown]
# The implicit derivatives agree with central differences to about 1e-10, the accuracy of a central
# difference with step 1e-6 in double precision (rounding ~1e-16/1e-6): the Jacobians used throughout are
# exact to the differences' own error.

# %% [markdown]
# ## 8. Closures: the paper's law against the exponential law, and where data tell them apart
#
# The paper's restitution law, Eq. (7), eps - e = a (1 + eps)/St, clamps e to 0 below an onset N0. The
# exponential law of Legendre, Daniel and Guiraud (2005), e = eps exp(-a/St), has no onset: e falls smoothly
# to 0 as N -> 0. Both enter the same chain (`granjax.mu(..., law=...)`), with the same implicit derivatives.
# The exponential curve drawn is the one that best fits the paper's curve (eps = 0.95, a = 5) under 5 % noise
# at 200 values of N: the pair a reader could not tell apart where the curves coincide.

# %%
N_dense = np.geomspace(3.0, 3e4, 200)
laws = {}
for nu in CONCENTRATIONS:
    paper_mu = np.asarray(granjax.mu(N_dense, EPS, A, nu))
    laws[nu] = data.BagnoldData.from_arrays(N=N_dense, mu=paper_mu, nu=np.full_like(N_dense, nu),
                                            mu_err=0.05 * paper_mu, provenance="the paper's model, no noise")
both = data.BagnoldData.from_arrays(
    N=np.concatenate([laws[nu].N for nu in CONCENTRATIONS]), mu=np.concatenate([laws[nu].mu for nu in CONCENTRATIONS]),
    nu=np.concatenate([laws[nu].nu for nu in CONCENTRATIONS]),
    mu_err=np.concatenate([laws[nu].mu_err for nu in CONCENTRATIONS]), provenance="the paper's model, no noise")
closest = fit.fit(both, model=fit.EXPONENTIAL, intervals=False)  # its values only
eps_x, a_x = closest["eps"], closest["a"]
print(f"exponential law closest to the paper's curves: eps = {eps_x:.4f}, a = {a_x:.3f}")

exponential_sensitivity = jax.jit(jax.vmap(jax.jacfwd(lambda n, e, a, nu: granjax.mu(n, e, a, nu, law="exponential"),
                                                      argnums=(1, 2)), in_axes=(0, None, None, None)))
figure, axes = plt.subplots(1, 3, figsize=(15, 4), layout="constrained")
for nu, style in zip(CONCENTRATIONS, ("--", "-")):
    paper_mu = granjax.mu(N, EPS, A, nu)
    other_mu = granjax.mu(N, eps_x, a_x, nu, law="exponential")
    axes[0].plot(N, paper_mu, "k", ls=style, label=rf"Eq. (7), $\nu$ = {nu}")
    axes[0].plot(N, other_mu, "C3", ls=style, label=rf"exponential, $\nu$ = {nu}")
    for (d_eps, d_a), colour, name in ((sensitivity(N, EPS, A, nu), "k", "Eq. (7)"),
                                       (exponential_sensitivity(N, eps_x, a_x, nu), "C3", "exponential")):
        axes[1].plot(N, A / paper_mu * d_a if name == "Eq. (7)" else a_x / other_mu * d_a, colour, ls=style,
                     label=rf"{name}, $\nu$ = {nu}")
    axes[2].plot(N, np.abs(other_mu - paper_mu) / (0.05 * paper_mu), "C2", ls=style, label=rf"$\nu$ = {nu}")
axes[0].set_ylabel(r"stress ratio $\mu$")
axes[1].set_ylabel(r"elasticity in $a$: $(a/\mu)\,\partial\mu/\partial a$")
axes[2].set_ylabel(r"$|\mu_\mathrm{exp} - \mu_\mathrm{Eq.7}|$ / (5 % noise)")
axes[2].axhline(1.0, color="k", lw=0.8, ls=":")
for axis in axes:
    regimes(axis)
    axis.legend(fontsize=7)
figure.suptitle("the two restitution laws at their closest; right: where one point at 5 % noise tells them apart")
plt.show()
for nu in CONCENTRATIONS:
    gap = np.abs(np.asarray(granjax.mu(N, eps_x, a_x, nu, law="exponential")) - np.asarray(granjax.mu(N, EPS, A, nu)))
    gap /= 0.05 * np.asarray(granjax.mu(N, EPS, A, nu))
    telling = np.asarray(N)[gap > 1]
    where = f"N in [{telling.min():.3g}, {telling.max():.3g}]" if telling.size else "nowhere"
    print(f"nu = {nu}: the laws differ by more than the noise at {where}; largest difference "
          f"{gap.max():.2f} noise widths at N = {float(N[int(np.argmax(gap))]):.4g}")

# %% [markdown]
# The two laws agree on both plateaus: mu(e = 0) below and mu(eps) above are the same functions of e. They
# part at the knee. Eq. (7) keeps e at 0 up to N0 and then turns sharply; the exponential law has already
# begun to lift e below N0 and bends more gently. So only points around the knee, from about 0.6 N0 to 4 N0,
# tell them apart by more than the noise, and by at most about 3 noise widths, right at N0: a few points
# there choose the law, points on the plateaus cannot. The exponential law also spreads its sensitivity to a
# over a wider range of N, with a lower peak. On the bundled sets, `fits/compare_models.py` (or
# `granjax.fit.compare`) picks the law that made each:

# %%
for name in ("synthetic_bagnold.csv", "synthetic_exponential.csv"):
    bundled = data.load(DATA / name)
    comparison = fit.compare(bundled, {law: {"model": model} for law, model in fit.MODELS.items()})
    print(name)
    print(comparison.table(synthetic=bundled.synthetic), end="\n\n")

# %% [markdown]
# ## 9. The posterior beside the profile-likelihood regions
#
# The profile likelihood answers "which (eps, a) fit the data within Delta chi^2"; the posterior answers
# "how probable is each (eps, a) given the data and a prior". With the default prior (eps uniform on (0, 1),
# ln a uniform on [ln 1e-3, ln 1e3]) and Gaussian errors mu_err, the posterior is exp(-chi^2/2) times the
# prior, so where the data pin both parameters the two should nearly agree, and any difference is the
# prior's and the non-Gaussian shape's. `granjax.posterior.sample` draws from it by NUTS (blackjax, the
# `bayes` extra), in the fit's own coordinates (logit eps, ln a) with the transform's Jacobian, on the fit's
# own `Problem`.

# %%
from granjax import posterior  # blackjax: the "bayes" extra

profile = result  # section 4's fit of the same data
draws = posterior.sample(profile.search.problem, samples=1000, chains=4, seed=0, progress=False)
print(draws.report(synthetic=dataset.synthetic))
for name in draws.names:
    low, high = draws.quantile(name, [0.025, 0.975])
    p_low, p_high = profile.intervals[name]["95%"]
    print(f"{name}: posterior 95 % [{low:.5g}, {high:.5g}], median {draws.quantile(name, 0.5):.5g};  "
          f"profile likelihood 95 % [{p_low:.5g}, {p_high:.5g}], optimum {profile.values[name]:.5g}")

# %% [markdown]
# The joint draws against the likelihood's own regions: the red contours are Delta chi^2 = 2.30 and 5.99
# (the joint 68.27 % and 95 % likelihood regions of two parameters), the blue ones enclose 68.27 % and 95 %
# of the posterior draws (highest-density regions of a histogram smoothed by a binomial kernel). The marginals carry the 95 %
# profile-likelihood interval (red band) and the posterior's central 95 % interval (dashed lines).

# %%
eps_draws, a_draws = draws["eps"], draws["a"]
span = [np.quantile(eps_draws, [0.0005, 0.9995]), np.quantile(a_draws, [0.0005, 0.9995])]
E, A = np.meshgrid(np.linspace(*span[0], 121), np.linspace(*span[1], 121))
problem = profile.search.problem
residuals, _ = problem.evaluate(problem.unconstrained(np.stack([E.ravel(), A.ravel()], axis=1)))
delta_chi2 = np.sum(residuals**2, axis=1).reshape(E.shape) - profile.chi2

counts, eps_edges, a_edges = np.histogram2d(eps_draws, a_draws, bins=30, range=span)
counts = counts.T
kernel = np.array([1.0, 4.0, 6.0, 4.0, 1.0]) / 16  # a binomial smoothing, twice along each axis
for axis_index in (0, 1, 0, 1):
    counts = np.apply_along_axis(lambda row: np.convolve(row, kernel, mode="same"), axis_index, counts)
order = np.sort(counts.ravel())[::-1]
cumulative = np.cumsum(order) / order.sum()
# The count above which a cell lies inside the region holding 68.27 % (95 %) of the draws.
levels = sorted({order[np.searchsorted(cumulative, p)] for p in (0.95, 0.6827)})
centres = [(eps_edges[1:] + eps_edges[:-1]) / 2, (a_edges[1:] + a_edges[:-1]) / 2]

figure, axes = plt.subplots(1, 3, figsize=(14, 4.2), layout="constrained")
axes[0].plot(eps_draws[::4], a_draws[::4], ".", ms=1.5, color="C0", alpha=0.3)
axes[0].contour(*centres, counts, levels=levels + [counts.max() + 1], colors="C0")
axes[0].contour(E, A, delta_chi2, levels=[2.2957, 5.9915], colors="r")
axes[0].plot(profile.values["eps"], profile.values["a"], "k+", ms=12, label="fit optimum")
axes[0].plot([], [], "C0-", label="posterior, 68 % and 95 %")
axes[0].plot([], [], "r-", label="likelihood, 68 % and 95 %")
axes[0].legend(fontsize=8, loc="upper left")
axes[0].set_xlabel(r"$\varepsilon$")
axes[0].set_ylabel("$a$")
axes[0].set_title("posterior draws (blue) and likelihood regions (red)")
for axis, name, values in ((axes[1], "eps", eps_draws), (axes[2], "a", a_draws)):
    axis.hist(values, bins=50, density=True, histtype="stepfilled", alpha=0.4, color="C0", label="posterior")
    low, high = profile.intervals[name]["95%"]
    axis.axvspan(low, high, color="r", alpha=0.12, label="profile likelihood, 95 %")
    for q in draws.quantile(name, [0.025, 0.975]):
        axis.axvline(q, color="C0", ls="--")
    axis.axvline(profile.values[name], color="k", lw=1, label="fit optimum")
    axis.set_xlabel(r"$\varepsilon$" if name == "eps" else "$a$")
    axis.legend(fontsize=8)
plt.show()
print(f"posterior correlation {draws.correlation[0, 1]:+.3f}, the fit's (Gauss-Newton) "
      f"{profile.correlation[0, 1]:+.3f}; R-hat {max(draws.rhat.values()):.4f}, "
      f"smallest ESS {min(draws.ess.values()):.0f}")

# %% [markdown]
# On the bundled 40 points the posterior's central 95 % intervals and the 95 % profile-likelihood
# intervals nearly coincide, and so do the two correlations: with this much data the likelihood is close
# to Gaussian and the flat priors hardly matter. They part where the data leave a parameter loose (points
# mostly below N0, say): the profile interval may then run into a bound and have no end, while the
# posterior stays proper and its quantiles then reflect the prior's range as much as the data.
# `tests/test_posterior.py` checks the sampler against the exact posterior on a grid in both regimes.
