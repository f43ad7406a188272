"""The default command on a big lab file, against the bare start of a JAX program, measured in the same run.

    python -m benchmarks.command_scale [--rows 1000000] [--rounds 3] [--out benchmarks/results]

Writes a file of ``--rows`` points made by the model (`benchmarks.load_speed.write_file`), runs
``python fits/fit_bagnold.py --data FILE`` once to fill a compilation cache, then times in
interleaved rounds the bare start (python, import jax, one jitted operation;
`benchmarks._common.BARE`) and the command with that cache: the fit, its intervals, fit.json,
points.csv, curves.csv and the three figures. The aim (issue 30): the command within 5 times
the bare start. Results: command_scale.json and command_scale.md in ``--out``.
"""

import argparse
import json
import os
import pathlib
import statistics
import sys
import tempfile

from benchmarks import _common
from benchmarks.load_speed import write_file

AIM = 5.0


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rows", type=int, default=1_000_000)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--out", type=pathlib.Path, default=_common.RESULTS)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as folder:
        folder = pathlib.Path(folder)
        path = folder / "big.csv"
        write_file(path, args.rows)
        command = [sys.executable, str(_common.ROOT / "fits" / "fit_bagnold.py"), "--data", str(path), "--out",
                   str(folder / "out")]
        cached = dict(os.environ, GRANJAX_CACHE_DIR=str(folder / "cache"))
        _common.wall(command, cached)
        times = {"bare": [], "command": []}
        for _ in range(args.rounds):
            times["bare"].append(_common.wall([sys.executable, "-c", _common.BARE], dict(os.environ)))
            times["command"].append(_common.wall(command, cached))
        record = json.loads((folder / "out" / "fit.json").read_text())
        sizes = {name: (folder / "out" / name).stat().st_size
                 for name in ("fit.json", "points.csv", "curves.csv", "figure2.png", "convergence.png",
                              "sensitivities.png")}
    median = {key: statistics.median(values) for key, values in times.items()}
    ratio = median["command"] / median["bare"]
    results = {"rows": args.rows, "rounds": args.rounds, "seconds": times, "median": median, "ratio": ratio,
               "aim": AIM, "status": record["status"], "timings_of_the_last_run": record["timings"],
               "bytes": sizes, "machine": _common.machine()}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "command_scale.json").write_text(json.dumps(results, indent=1) + "\n")
    lines = [f"# The default command on {args.rows:,} rows, against the bare start", "",
             f"| run | median of {args.rounds} rounds, s |", "|---|---|",
             f"| bare start (python, import jax, one jitted operation) | {median['bare']:.2f} |",
             f"| `fits/fit_bagnold.py --data FILE` (warm cache, figures and tables) | {median['command']:.2f} |", "",
             f"command / bare start = {ratio:.1f} (aim: at most {AIM:g}); fit status {record['status']}.", "",
             "fit.json's timings of the last run (s, up to the results written): "
             + ", ".join(f"{key} {value:.2f}" for key, value in record["timings"].items()) + ".", "",
             "Files written (bytes): " + ", ".join(f"{name} {size:,}" for name, size in sizes.items()) + ".", "",
             f"Measured on: {results['machine']}"]
    (args.out / "command_scale.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
