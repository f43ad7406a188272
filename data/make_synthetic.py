"""Make the SYNTHETIC data sets data/synthetic_bagnold.csv and data/synthetic_exponential.csv, drawn from models.

No numeric table of Bagnold's (1954) measurements is available to this project (see
data/README.md), so the default data set of fits/fit_bagnold.py is made here, at Bagnold's
conditions as the seed paper states them, from the model at known parameters. Fitting it
shows that the machinery recovers those parameters; it says nothing about the experiments.

Recipe (shared/DATA.md): four series, nu in {0.375, 0.555} x fluid in {water,
eta = 0.001 Pa s; mixture of glycerine, water and alcohol, eta = 0.007 Pa s}, wax spheres
of rho_p = 1000 kg/m^3 and d = 0.0013 m; ten shear rates per series, log-spaced from 20 to
2000 1/s, so that N of Eq. (8) spans about 10 to 1e4 overall; mu times log-normal noise of
5 % (fixed seed); mu_err = 0.05 mu. The law (``--law``):
- barnocki-davis (default, synthetic_bagnold.csv): mu from Eqs. (6) and (9) at eps = 0.95
  and a = 5, the paper's values; seed 1954;
- exponential (synthetic_exponential.csv): e = eps exp(-a/St) (Legendre, Daniel and
  Guiraud 2005) through Eqs. (6) and (8), at eps = 0.95 and a = 12.5, which puts its fall
  of mu where the paper's model has it (its best fit to synthetic_bagnold.csv has
  a = 12.8); seed 2005. A second set, so that fits/compare_models.py can be shown to pick
  the law that made each.

Usage: python data/make_synthetic.py [--law barnocki-davis|exponential] [--out PATH] [--force]
"""

import argparse
import dataclasses
import pathlib
import sys

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)

import granjax  # noqa: E402

@dataclasses.dataclass(frozen=True)
class Recipe:
    law: str
    eps: float
    a: float
    seed: int
    out: pathlib.Path
    model: str


HERE = pathlib.Path(__file__).parent
RECIPES = {
    "barnocki-davis": Recipe("barnocki-davis", 0.95, 5.0, 1954, HERE / "synthetic_bagnold.csv",
                             "mu(N) of Eqs. (6) and (9) of Berzi's seed paper"),
    "exponential": Recipe("exponential", 0.95, 12.5, 2005, HERE / "synthetic_exponential.csv",
                          "mu(N) of Eqs. (6) and (8) of Berzi's seed paper with e = eps exp(-a/St) "
                          "(Legendre, Daniel & Guiraud 2005) in place of Eq. (7),"),
}
NOISE = 0.05
RHO_P, D = 1000.0, 0.0013
FLUIDS = {"water": 0.001, "mixture": 0.007}
CONCENTRATIONS = (0.375, 0.555)
SHEAR_RATES = np.geomspace(20.0, 2000.0, 10)


def synthetic_table(recipe=RECIPES["barnocki-davis"]):
    """Rows (series, fluid, nu, shear_rate, viscosity, mu, mu_err) of a synthetic set."""
    rng = np.random.default_rng(recipe.seed)
    rows = []
    for nu in CONCENTRATIONS:
        for fluid, viscosity in FLUIDS.items():
            N = granjax.flow_bagnold_number(nu, RHO_P, D, SHEAR_RATES, viscosity)
            mu_model = np.asarray(granjax.mu(N, recipe.eps, recipe.a, nu, law=recipe.law))
            mu = mu_model * rng.lognormal(0.0, NOISE, size=mu_model.shape)
            series = f"nu{nu:g}-{fluid}"
            rows += [(series, fluid, nu, rate, viscosity, m, NOISE * m) for rate, m in zip(SHEAR_RATES, mu)]
    return rows


def header(recipe=RECIPES["barnocki-davis"]):
    return [
        "SYNTHETIC DATA - NOT MEASUREMENTS.",
        "synthetic: true",
        f"generator: data/make_synthetic.py{'' if recipe.law == 'barnocki-davis' else ' --law ' + recipe.law} "
        f"(granjax {granjax.__version__}), seed {recipe.seed}",
        f"model: {recipe.model} at eps = {recipe.eps}, a = {recipe.a}, nu_max = 0.74",
        f"noise: mu = model x lognormal(0, {NOISE}); mu_err = {NOISE} x mu",
        "conditions: Bagnold (1954) as stated in the seed paper: neutrally buoyant wax spheres,",
        f"  rho_p = {RHO_P:g} kg/m^3, d = {D} m, in water (eta = 0.001 Pa s) or a glycerine-water-alcohol",
        "  mixture (eta = 0.007 Pa s), nu = 0.375 and 0.555; N follows from the flow columns by Eq. (8).",
        "Fitting this file tests that granjax recovers known parameters; it says nothing about",
        "Bagnold's experiments, of which no numeric table is available (data/README.md).",
    ]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--law", choices=tuple(RECIPES), default="barnocki-davis",
                        help="the restitution law that makes the set (default: the paper's, Eq. 7)")
    parser.add_argument("--out", type=pathlib.Path, default=None,
                        help="where to write the CSV (default: data/synthetic_bagnold.csv for barnocki-davis, "
                             "data/synthetic_exponential.csv for exponential)")
    parser.add_argument("--force", action="store_true", help="overwrite an existing file")
    args = parser.parse_args(argv)
    recipe = RECIPES[args.law]
    out = recipe.out if args.out is None else args.out
    if out.exists() and not args.force:
        print(f"error: {out} exists; pass --force to overwrite it", file=sys.stderr)
        return 2
    lines = [f"# {line}" for line in header(recipe)]
    lines.append("series,fluid,nu,shear_rate,viscosity,rho_p,d,mu,mu_err")
    for series, fluid, nu, rate, viscosity, mu, mu_err in synthetic_table(recipe):
        lines.append(f"{series},{fluid},{nu:g},{rate:.6g},{viscosity:g},{RHO_P:g},{D:g},{mu:.6g},{mu_err:.6g}")
    out.write_text("\n".join(lines) + "\n")
    print(f"wrote {len(lines) - len(header(recipe)) - 1} synthetic points to {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
