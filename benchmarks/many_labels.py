"""The command with one a per label (`--per a=series`) on 10, 50, 200 and 1000 labels, against the bare start.

    python -m benchmarks.many_labels [--labels 10 50 200 1000] [--rounds 1] [--plot] [--out benchmarks/results]

Each file has that many series of 3-10 points, each series with its own a and one shared eps
(`tests.support.synthetic.write_labels_csv`). The command, ``python fits/fit_bagnold.py --data
FILE --per a=series --no-plot`` (figures with ``--plot``), runs from a new process with an empty
compilation cache, under a limit of 600 s, beside the bare start (python, import jax, one
jitted operation; `benchmarks._common.BARE`) in the same rounds. Recorded per count: wall
time, the ratio to the bare start, the exit status, the fit's status and its own timings, and
how many of the labels' a lie within two standard errors of the truth, how many copies the fit names as not
quadratic within two standard errors (their standard errors misstate what the data allow), and how many of the
others lie within two. The aims (issue 28):
200 labels within 60 s, 1000 labels a result or a message within 120 s. Results:
many_labels.json and many_labels.md in ``--out`` (many_labels_figures.* with ``--plot``).
"""

import argparse
import json
import os
import pathlib
import statistics
import subprocess
import sys
import tempfile
import time

from benchmarks import _common

LIMIT = 600


def _run(command, environment):
    start = time.perf_counter()
    try:
        done = subprocess.run(command, capture_output=True, text=True, env=environment, cwd=_common.ROOT,
                              timeout=LIMIT)
        status, tail = done.returncode, (done.stderr.strip().splitlines() or [""])[-1]
    except subprocess.TimeoutExpired:
        status, tail = None, f"killed after {LIMIT} s"
    return time.perf_counter() - start, status, tail


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--labels", type=int, nargs="+", default=[10, 50, 200, 1000])
    parser.add_argument("--rounds", type=int, default=1)
    parser.add_argument("--plot", action="store_true", help="draw the figures too (default: --no-plot)")
    parser.add_argument("--out", type=pathlib.Path, default=_common.RESULTS)
    args = parser.parse_args(argv)
    import jax

    jax.config.update("jax_enable_x64", True)
    from tests.support.synthetic import write_labels_csv

    rows = []
    with tempfile.TemporaryDirectory() as folder:
        folder = pathlib.Path(folder)
        for labels in args.labels:
            path = folder / f"labels{labels}.csv"
            truth = write_labels_csv(path, labels)
            bare, runs = [], []
            for round_ in range(args.rounds):
                bare.append(_common.wall([sys.executable, "-c", _common.BARE], dict(os.environ)))
                out = folder / f"out{labels}-{round_}"
                command = [sys.executable, str(_common.ROOT / "fits" / "fit_bagnold.py"), "--data", str(path),
                           "--per", "a=series", "--out", str(out)] + ([] if args.plot else ["--no-plot"])
                cold = dict(os.environ, GRANJAX_CACHE_DIR=str(folder / f"cache{labels}-{round_}"))
                runs.append(_run(command, cold) + (out,))
            seconds = [run[0] for run in runs]
            seconds_, status, tail, out = runs[-1]
            row = {"labels": labels, "points": sum(1 for _ in path.open()) - 1, "seconds": seconds,
                   "bare": bare, "ratio": statistics.median(seconds) / statistics.median(bare),
                   "exit_status": status, "stderr_last_line": tail}
            record = out / "fit.json"
            if record.exists():
                result = json.loads(record.read_text())
                row.update(status=result["status"], trusted=result["trusted"], timings=result["timings"],
                           eps=result["eps"])
                covered = {label: abs(result[f"a[{label}]"] - a) <= 2 * result[f"a[{label}]_std"]
                           for label, a in truth.items() if result.get(f"a[{label}]_std") is not None}
                row["a_within_two_std"] = f"{sum(covered.values())} of {len(truth)}"
                # Copies the fit names as not quadratic within two standard errors (`granjax.fit.tangent_rises`).
                named = {label for label in truth if any(f"a[{label}] (" in note for note in result["notes"])}
                row["named_not_quadratic"] = len(named)
                row["others_within_two_std"] = (f"{sum(v for label, v in covered.items() if label not in named)} of "
                                                f"{len(truth) - len(named)}")
            rows.append(row)
            print(json.dumps({key: row[key] for key in ("labels", "seconds", "ratio", "exit_status")}), flush=True)
    results = {"rounds": args.rounds, "figures": args.plot, "limit_s": LIMIT, "rows": rows,
               "machine": _common.machine()}
    args.out.mkdir(parents=True, exist_ok=True)
    name = "many_labels_figures" if args.plot else "many_labels"
    (args.out / f"{name}.json").write_text(json.dumps(results, indent=1) + "\n")
    figures = "with figures" if args.plot else "--no-plot"
    lines = [f"# `fits/fit_bagnold.py --per a=series` ({figures}) on many labels, against the bare start", "",
             "Each label: 3-10 points of its own a, eps shared; a new process with an empty compilation cache.", "",
             "| labels | points | wall, s (median) | / bare start | exit | fit status | a within 2 std | named not "
             "quadratic | the others' a within 2 std |", "|---|---|---|---|---|---|---|---|---|"]
    for row in rows:
        lines.append(f"| {row['labels']} | {row['points']} | {statistics.median(row['seconds']):.1f} | "
                     f"{row['ratio']:.1f} | {row['exit_status']} | {row.get('status', row['stderr_last_line'])} | "
                     f"{row.get('a_within_two_std', '-')} | {row.get('named_not_quadratic', '-')} | "
                     f"{row.get('others_within_two_std', '-')} |")
    bare = statistics.median(b for row in rows for b in row["bare"])
    lines += ["", f"Bare start (python, import jax, one jitted operation): median {bare:.2f} s.", "",
              f"Machine: {results['machine']}."]
    (args.out / f"{name}.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
