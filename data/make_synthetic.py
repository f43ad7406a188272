"""Make data/synthetic_bagnold.csv: a SYNTHETIC data set, drawn from the model itself.

No numeric table of Bagnold's (1954) measurements is available to this project (see
data/README.md), so the default data set of fits/fit_bagnold.py is made here, at Bagnold's
conditions as the seed paper states them, from the model at known parameters. Fitting it
shows that the machinery recovers those parameters; it says nothing about the experiments.

Recipe (shared/DATA.md): four series, nu in {0.375, 0.555} x fluid in {water,
eta = 0.001 Pa s; mixture of glycerine, water and alcohol, eta = 0.007 Pa s}, wax spheres
of rho_p = 1000 kg/m^3 and d = 0.0013 m; ten shear rates per series, log-spaced from 20 to
2000 1/s, so that N of Eq. (8) spans about 10 to 1e4 overall; mu from Eqs. (6) and (9) at
eps = 0.95 and a = 5, times log-normal noise of 5 % (fixed seed); mu_err = 0.05 mu.

Usage: python data/make_synthetic.py [--out PATH] [--force]
"""

import argparse
import pathlib
import sys

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)

import granjax  # noqa: E402

EPS, A = 0.95, 5.0
SEED = 1954
NOISE = 0.05
RHO_P, D = 1000.0, 0.0013
FLUIDS = {"water": 0.001, "mixture": 0.007}
CONCENTRATIONS = (0.375, 0.555)
SHEAR_RATES = np.geomspace(20.0, 2000.0, 10)
DEFAULT_OUT = pathlib.Path(__file__).with_name("synthetic_bagnold.csv")


def synthetic_table(seed=SEED):
    """Rows (series, fluid, nu, shear_rate, viscosity, mu, mu_err) of the synthetic set."""
    rng = np.random.default_rng(seed)
    rows = []
    for nu in CONCENTRATIONS:
        for fluid, viscosity in FLUIDS.items():
            N = granjax.flow_bagnold_number(nu, RHO_P, D, SHEAR_RATES, viscosity)
            mu_model = np.asarray(granjax.mu(N, EPS, A, nu))
            mu = mu_model * rng.lognormal(0.0, NOISE, size=mu_model.shape)
            series = f"nu{nu:g}-{fluid}"
            rows += [(series, fluid, nu, rate, viscosity, m, NOISE * m) for rate, m in zip(SHEAR_RATES, mu)]
    return rows


def header():
    return [
        "SYNTHETIC DATA - NOT MEASUREMENTS.",
        "synthetic: true",
        f"generator: data/make_synthetic.py (granjax {granjax.__version__}), seed {SEED}",
        f"model: mu(N) of Eqs. (6) and (9) of Berzi's seed paper at eps = {EPS}, a = {A}, nu_max = 0.74",
        f"noise: mu = model x lognormal(0, {NOISE}); mu_err = {NOISE} x mu",
        "conditions: Bagnold (1954) as stated in the seed paper: neutrally buoyant wax spheres,",
        f"  rho_p = {RHO_P:g} kg/m^3, d = {D} m, in water (eta = 0.001 Pa s) or a glycerine-water-alcohol",
        "  mixture (eta = 0.007 Pa s), nu = 0.375 and 0.555; N follows from the flow columns by Eq. (8).",
        "Fitting this file tests that granjax recovers known parameters; it says nothing about",
        "Bagnold's experiments, of which no numeric table is available (data/README.md).",
    ]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=pathlib.Path, default=DEFAULT_OUT, help="where to write the CSV")
    parser.add_argument("--force", action="store_true", help="overwrite an existing file")
    args = parser.parse_args(argv)
    if args.out.exists() and not args.force:
        print(f"error: {args.out} exists; pass --force to overwrite it", file=sys.stderr)
        return 2
    lines = [f"# {line}" for line in header()]
    lines.append("series,fluid,nu,shear_rate,viscosity,rho_p,d,mu,mu_err")
    for series, fluid, nu, rate, viscosity, mu, mu_err in synthetic_table():
        lines.append(f"{series},{fluid},{nu:g},{rate:.6g},{viscosity:g},{RHO_P:g},{D:g},{mu:.6g},{mu_err:.6g}")
    args.out.write_text("\n".join(lines) + "\n")
    print(f"wrote {len(lines) - len(header()) - 1} synthetic points to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
