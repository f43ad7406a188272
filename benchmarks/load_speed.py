"""Reading a big data file: granjax.data.load against pandas.read_csv.

    python -m benchmarks.load_speed [--rows 1000000] [--rounds 5] [--out benchmarks/results]

Writes a file of ``--rows`` points made by the model (N from 10 to 1e4 at Bagnold's three
concentrations, mu with 5 % log-normal noise, mu_err = 0.05 mu, a fluid label) to a temporary
folder, then times, in interleaved rounds, ``pandas.read_csv(path, comment="#")`` (pandas'
own reading, numbers and all, nothing validated) and ``granjax.data.load(path)`` (the same
tokenizer, then every check and Eq. 8's columns). The aim (issues 20 and 27): load within 3 times
read_csv. The same points are also written as a lab's spreadsheet export (cp1252, semicolons,
decimal commas, a units row with nu in %, a column of the lab's own) and timed against
``pandas.read_csv`` told its encoding, separator, decimal and rows to skip. The default command
on such a file is `benchmarks.command_scale`'s. Results: load_speed.json and load_speed.md in ``--out``.
"""

import argparse
import json
import pathlib
import statistics
import tempfile
import time

import numpy as np

from benchmarks import _common


def write_file(path, rows, seed=20, lab=False):
    import jax

    jax.config.update("jax_enable_x64", True)
    import granjax

    rng = np.random.default_rng(seed)
    N = 10 ** rng.uniform(1, 4, rows)
    nu = rng.choice([0.375, 0.45, 0.555], rows)
    mu = np.asarray(granjax.mu(N, 0.95, 5.0, nu)) * rng.lognormal(0.0, 0.05, rows)
    fluid = np.where(rng.random(rows) < 0.5, "water", "mixture")
    if lab:
        with open(path, "w", encoding="cp1252", newline="\r\n") as handle:
            handle.write("# SYNTHETIC: benchmarks/load_speed.py, Prüfstand 2, eps = 0.95, a = 5\n")
            handle.write("N;mu;nu;mu_err;fluid;Temperatur\n[-];[-];[%];[-];;[°C]\n")
            handle.writelines(f"{n:.6g};{m:.6g};{100 * v:g};{0.05 * m:.4g};{f};21,5\n".replace(".", ",")
                              for n, m, v, f in zip(N, mu, nu, fluid))
        return
    with open(path, "w") as handle:
        handle.write("# SYNTHETIC: benchmarks/load_speed.py, eps = 0.95, a = 5, 5 % noise\n# synthetic: true\n")
        handle.write("N,mu,nu,mu_err,fluid\n")
        handle.writelines(f"{n:.6g},{m:.6g},{v},{0.05 * m:.4g},{f}\n" for n, m, v, f in zip(N, mu, nu, fluid))


def time_loads(path, lab_path, rounds):
    import pandas

    from granjax import data

    calls = {"pandas.read_csv": lambda: pandas.read_csv(path, comment="#"), "granjax.data.load": lambda: data.load(path),
             "pandas.read_csv (lab export)": lambda: pandas.read_csv(lab_path, sep=";", decimal=",", encoding="cp1252",
                                                                     skiprows=[0, 2]),
             "granjax.data.load (lab export)": lambda: data.load(lab_path)}
    times = {key: [] for key in calls}
    for call in calls.values():
        call()  # warm: the file in the page cache, the modules imported
    for _ in range(rounds):
        for key, call in calls.items():
            start = time.perf_counter()
            call()
            times[key].append(time.perf_counter() - start)
    return {key: statistics.median(values) for key, values in times.items()}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rows", type=int, default=1_000_000)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--out", type=pathlib.Path, default=_common.RESULTS)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as folder:
        path, lab_path = pathlib.Path(folder) / "big.csv", pathlib.Path(folder) / "big_lab.csv"
        write_file(path, args.rows)
        write_file(lab_path, args.rows, lab=True)
        loads = time_loads(path, lab_path, args.rounds)
        size = path.stat().st_size
    ratio = loads["granjax.data.load"] / loads["pandas.read_csv"]
    lab_ratio = loads["granjax.data.load (lab export)"] / loads["pandas.read_csv (lab export)"]
    results = {"rows": args.rows, "bytes": size, "rounds": args.rounds, "median_seconds": loads,
               "ratio": ratio, "lab_export_ratio": lab_ratio, "machine": _common.machine()}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "load_speed.json").write_text(json.dumps(results, indent=1) + "\n")
    lines = [f"# Loading {args.rows:,} rows ({size / 1e6:.1f} MB)", "",
             "| reader | median of {} rounds, s |".format(args.rounds), "|---|---|",
             *(f"| `{key}` | {value:.3f} |" for key, value in loads.items()), "",
             f"granjax.data.load / pandas.read_csv = {ratio:.2f} (aim: at most 3); on the lab export "
             f"{lab_ratio:.2f}."]
    lines += ["", f"Measured on: {results['machine']}"]
    (args.out / "load_speed.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
