"""Figures drawn in a process of their own (fits/_cli.Figures, granjax.plot.serve).

The same bytes as drawn in the command, no JAX there, and every failure drawn in the command.
"""

import importlib.util
import io
import pathlib
import pickle
import subprocess
import sys

import numpy as np
import pytest

from granjax import data, fit, plot

ROOT = pathlib.Path(__file__).resolve().parents[1]


def _cli():
    spec = importlib.util.spec_from_file_location("_cli_under_test", ROOT / "fits" / "_cli.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def jobs():
    """The default command's three figures, from a fit of the bundled data."""
    dataset = data.load(ROOT / "data" / "synthetic_bagnold.csv")
    result = fit.fit(dataset)
    grid = np.geomspace(0.5 * dataset.N.min(), 2 * dataset.N.max(), 120)
    sensitivity = fit.sensitivities(result, N=grid)
    summary = {"chi2": result.chi2, "tolerance": result.tolerance, "optimizer": result.optimizer,
               "iterations": result.iterations, "scan": result.timings["scan"]}
    return {
        "figure2": dict(data=dataset, values=result.values, curves=sensitivity.curves, paper=sensitivity.curves[:1],
                        limits={"$e$ = 0": 0.6, r"$e = \varepsilon$": 0.3}),
        "convergence": dict(history=result.history, fit=summary, synthetic=dataset.synthetic),
        "sensitivities": dict(sensitivity=sensitivity, data=dataset),
    }


def test_plain_keeps_every_field_and_leaves_only_builtins_and_numpy(jobs):
    plain = plot.plain(jobs["sensitivities"])
    sensitivity = jobs["sensitivities"]["sensitivity"]
    assert plain["sensitivity"].names == sensitivity.names
    np.testing.assert_array_equal(plain["sensitivity"].dmu, sensitivity.dmu)
    np.testing.assert_array_equal(plain["data"].N, jobs["sensitivities"]["data"].N)
    assert plain["sensitivity"].curves[0].labels == sensitivity.curves[0].labels

    def modules(value):
        if isinstance(value, dict):
            return set().union(*map(modules, value.values()), set())
        if isinstance(value, (list, tuple)):
            return set().union(*map(modules, value), set())
        if hasattr(value, "__dict__") and type(value).__module__ == "types":
            return modules(vars(value))
        return {type(value).__module__}

    assert modules(plain) <= {"builtins", "numpy", "pathlib"}, modules(plain)


def test_the_figure_processes_draw_the_same_bytes_as_this_one(jobs, tmp_path):
    here, there = tmp_path / "here", tmp_path / "there"
    here.mkdir(), there.mkdir()
    for name, arguments in jobs.items():
        plot.render(name, {**arguments, "path": here / f"{name}.png"})
    with _cli().Figures() as figures:
        assert figures.process is not None
        figures.render([(name, {**arguments, "path": there / f"{name}.png"}) for name, arguments in jobs.items()])
        # A second set of figures from the same process.
        figures.render([("convergence", {**jobs["convergence"], "path": there / "again.png"})])
    assert (there / "again.png").read_bytes() == (here / "convergence.png").read_bytes()
    for name in jobs:
        assert (there / f"{name}.png").read_bytes() == (here / f"{name}.png").read_bytes(), name


def test_the_figure_process_imports_neither_granjax_nor_jax(jobs, tmp_path):
    """What the command's figure process runs: plot.py from its file, arguments made plain, the figures forked
    (on Linux), a failure reported and the rest drawn."""
    job = ("convergence", plot.plain({**jobs["convergence"], "path": tmp_path / "c.png"}))
    request = pickle.dumps([("no such figure", {"path": tmp_path / "x.png"}), job, job])
    program = (
        "import importlib.util, io, pickle, sys\n"
        f"spec = importlib.util.spec_from_file_location('_granjax_plot', {plot.__file__!r})\n"
        "plot = importlib.util.module_from_spec(spec); spec.loader.exec_module(plot)\n"
        "replies = io.BytesIO()\n"
        "plot.serve(io.BytesIO(sys.stdin.buffer.read()), replies, exit_at_the_end=False)\n"
        "replies.seek(0)\n"
        "assert pickle.load(replies)[0] == 'ready'\n"
        "replies = pickle.load(replies)\n"
        "assert [status for status, _ in replies] == ['error', 'ok', 'ok'], replies\n"
        "assert 'no such figure' in replies[0][1]\n"
        "heavy = sorted(name for name in sys.modules if name.split('.')[0] in ('jax', 'jaxlib', 'granjax', 'optax'))\n"
        "assert not heavy, heavy\n"
    )
    completed = subprocess.run([sys.executable, "-c", program], input=request, capture_output=True, cwd=tmp_path)
    assert completed.returncode == 0, completed.stderr.decode()
    assert (tmp_path / "c.png").stat().st_size > 10_000


def test_a_figure_that_fails_there_is_drawn_here_and_raises_as_it_would_here(jobs, tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    with _cli().Figures() as figures:
        with pytest.raises(OSError):
            figures.render([("convergence", {**jobs["convergence"], "path": blocker / "c.png"}),
                            ("convergence", {**jobs["convergence"], "path": tmp_path / "c.png"})])
    assert (tmp_path / "c.png").exists()


def test_without_processes_this_one_draws_everything(jobs, tmp_path, monkeypatch):
    cli = _cli()
    monkeypatch.setattr(subprocess, "Popen", lambda *args, **kwargs: (_ for _ in ()).throw(OSError("no process")))
    with cli.Figures() as figures:
        assert figures.process is None
        figures.render([(name, {**arguments, "path": tmp_path / f"{name}.png"}) for name, arguments in jobs.items()])
    assert sorted(path.name for path in tmp_path.glob("*.png")) == sorted(f"{name}.png" for name in jobs)


def test_a_process_that_dies_leaves_its_figures_to_this_one(jobs, tmp_path):
    with _cli().Figures() as figures:
        figures.process.kill()
        figures.process.wait()
        figures.render([("convergence", {**jobs["convergence"], "path": tmp_path / "c.png"})])
    assert (tmp_path / "c.png").stat().st_size > 10_000


def test_serve_reports_a_failure_and_goes_on(jobs, tmp_path):
    """One by one, in this process (which runs JAX's threads, and so must not fork); forked in the next test."""
    convergence = ("convergence", plot.plain({**jobs["convergence"], "path": tmp_path / "c.png"}))
    requests = io.BytesIO(pickle.dumps([("no such figure", {"path": tmp_path / "x.png"}), convergence])
                          + pickle.dumps([convergence]))
    replies = io.BytesIO()
    plot.serve(requests, replies, exit_at_the_end=False, fork=False)
    replies.seek(0)
    assert pickle.load(replies) == ("ready", None)
    (status, text), drawn = pickle.load(replies)
    assert status == "error" and "no such figure" in text
    assert drawn == ("ok", str(tmp_path / "c.png"))
    assert pickle.load(replies) == [("ok", str(tmp_path / "c.png"))]



def test_closing_before_any_figure_ends_the_process():
    figures = _cli().Figures()
    process = figures.process
    figures.close()
    assert process.returncode is not None and figures.process is None


def test_submit_returns_at_once_and_wait_collects_every_batch(jobs, tmp_path):
    with _cli().Figures() as figures:
        figures.wait()  # nothing submitted: the process stays
        figures.submit([("convergence", {**jobs["convergence"], "path": tmp_path / "a.png"})])
        figures.submit([("sensitivities", {**jobs["sensitivities"], "path": tmp_path / "b.png"}),
                        ("convergence", {**jobs["convergence"], "path": tmp_path / "c.png"})])
        assert [len(batch) for batch in figures.sent] == [1, 2] and figures.unsent == [], "not sent to the process"
        figures.wait()
        assert figures.process is not None and figures.process.poll() is None, "the process ended"
        assert figures.sent == [] and figures.unsent == []
    assert all((tmp_path / name).stat().st_size > 10_000 for name in ("a.png", "b.png", "c.png"))


def test_figures_drawn_for_an_optimum_that_a_restart_replaced_are_drawn_again(tmp_path, monkeypatch):
    """fit_bagnold.py draws while the profile runs; where the fit returns another optimum, it draws that one."""
    import dataclasses

    spec = importlib.util.spec_from_file_location("fit_bagnold_under_test", ROOT / "fits" / "fit_bagnold.py")
    sys.path.insert(0, str(ROOT / "fits"))
    try:
        command = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(command)
    finally:
        sys.path.remove(str(ROOT / "fits"))
    real_fit, shown = fit.fit, []

    def restarted(*args, before_intervals, **kwargs):
        def elsewhere(optimum):  # as if the profile had then found a lower chi^2 at other values
            before_intervals(dataclasses.replace(optimum, values={**optimum.values, "a": 4.0}))
        return real_fit(*args, before_intervals=elsewhere, **kwargs)

    real_shown = command._shown
    monkeypatch.setattr(command, "_shown", lambda *a: shown.append(a[1].values) or real_shown(*a))
    assert command.run(["--no-cache", "--out", str(tmp_path / "plain")]) == 0
    assert len(shown) == 1
    monkeypatch.setattr(fit, "fit", restarted)
    assert command.run(["--no-cache", "--out", str(tmp_path / "restarted")]) == 0
    assert len(shown) == 3 and shown[1]["a"] == 4.0 and shown[2] == shown[0]
    for name in ("figure2.png", "sensitivities.png"):
        assert (tmp_path / "restarted" / name).read_bytes() == (tmp_path / "plain" / name).read_bytes(), name
