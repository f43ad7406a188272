"""Every figure of granjax.plot, drawn on a lab's file as a user makes one: 50 series, fluids and labels full of
mathtext specials, a long file name, more concentrations than colours. Each PNG is written, every user text is
drawn literally (never parsed as mathtext), every title names the file, and the legends stay short."""

import dataclasses
import types

import numpy as np
import pytest
from matplotlib.figure import Figure
from matplotlib.text import Text

import granjax
from granjax import data, fit, plot
from granjax.plot._style import LEGEND_ENTRIES

FLUIDS = ("Glycerin 30%", r"#3 $oil$ a_{b}^c \ {x}")
SERIES = [rf"run {k:02d} $\alpha$_{k}% #{{{k}}}" for k in range(50)]
CONCENTRATIONS = np.linspace(0.35, 0.6, 10)
NAME = "Lab 2026 #3 $x^2$ {final} 100% runs_of_the_rheometer_campaign_" + "with_a_very_long_name_" * 3 + ".csv"


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    """The lab's file, its shared fit, and its fit with a per fluid."""
    rng = np.random.default_rng(30)
    rows = []
    for k, series in enumerate(SERIES):
        fluid, nu = FLUIDS[k % 2], CONCENTRATIONS[k % len(CONCENTRATIONS)]
        N = np.geomspace(20, 2e4, 4) * rng.uniform(0.8, 1.2, 4)
        mu = np.asarray(granjax.mu(N, 0.95, 5.0 + k % 2, nu)) * rng.lognormal(0, 0.03, 4)
        quoted = '"' + series.replace('"', '""') + '"', '"' + fluid + '"'
        rows += [f"{quoted[0]},{quoted[1]},{nu:.4f},{n:.6g},{m:.6g},{0.03 * m:.4g}" for n, m in zip(N, mu)]
    path = tmp_path_factory.mktemp("lab") / NAME
    path.write_text("# a lab's own file\nseries,fluid,nu,N,mu,mu_err\n" + "\n".join(rows) + "\n")
    dataset = data.load(path)
    return dataset, fit.fit(dataset), fit.fit(dataset, per={"a": "fluid"})


@pytest.fixture()
def drawn(monkeypatch):
    """The figures as they are saved: each one's texts are checked before its PNG is written."""
    figures = []
    save = Figure.savefig

    def checked(figure, path, **options):
        figures.append(figure)
        save(figure, path, **options)

    monkeypatch.setattr(Figure, "savefig", checked)
    return figures


def _texts(figure):
    return [text for text in figure.findobj(Text) if text.get_visible() and text.get_text()]


def _check(figure, path, user_texts=(*FLUIDS, "a[Glycerin 30%]")):
    """The PNG is written; each text that shows a user's text is drawn literally; the title names the file."""
    assert path.stat().st_size > 20_000, path.name
    texts = _texts(figure)
    shown = "".join(text.get_text().replace("\n", "") for text in texts)
    for user_text in user_texts:
        holders = [text for text in texts if user_text in text.get_text().replace("\n", "")]
        for text in holders:
            assert not text.get_parse_math(), (path.name, text.get_text())
    assert NAME.replace(" ", "") in shown.replace(" ", ""), f"{path.name} does not name the data file"
    legends = [child for axis in figure.axes for child in [axis.get_legend()] if child is not None]
    assert sum(len(legend.get_texts()) for legend in legends) <= LEGEND_ENTRIES, path.name
    inside(figure, path.name)


def inside(figure, name):
    """Nothing cut at the image's edge: every legend and every other text lies inside the figure (but the tick
    labels, which matplotlib keeps for ticks outside the view too, and places itself)."""
    renderer = figure.canvas.get_renderer()
    legends = [child for axis in figure.axes for child in [axis.get_legend()] if child is not None]
    placed = {id(text) for made in legends for text in made.findobj(Text)} | {
        id(label) for axis in figure.axes for label in (*axis.get_xticklabels(which="both"),
                                                        *axis.get_yticklabels(which="both"))}
    for made in (*legends, *(text for text in _texts(figure) if id(text) not in placed)):
        box = made.get_window_extent(renderer)
        assert box.x0 >= -1 and box.y0 >= -1 and box.x1 <= figure.bbox.x1 + 1 and box.y1 <= figure.bbox.y1 + 1, (
            name, made.get_text() if isinstance(made, Text) else "legend")


def test_every_fit_figure_draws_a_labs_file(lab, drawn, tmp_path):
    dataset, shared, per_fluid = lab
    assert len(set(dataset.series.tolist())) == 50
    for name, result in (("shared", shared), ("per_fluid", per_fluid)):
        sensitivity = fit.sensitivities(result)
        bands = [fit.predicted(result, curve) for curve in sensitivity.curves]
        paper = fit.curves(fit.Problem(dataset), {"eps": 0.95, "a": 5.0}, sensitivity.curves[0].N,
                           groups=[(0.40, {}), (0.56, {})])
        paths = [tmp_path / f"{name}_{figure}.png" for figure in ("figure2", "convergence", "sensitivities")]
        plot.figure2(dataset, result, sensitivity, paths[0], paper=paper, limits={"e = 0": 0.82}, bands=bands)
        plot.convergence(result, paths[1], data=dataset)
        plot.sensitivities(sensitivity, dataset, paths[2])
        for figure, path in zip(drawn[-3:], paths):
            _check(figure, path, FLUIDS if name == "shared" else (*FLUIDS, f"a[{FLUIDS[1]}]"))
            assert not any("NO RESULT TO TRUST" in text.get_text() for text in _texts(figure)), path.name
        _fit_keys_unlike_the_papers(drawn[-3], 2 if name == "per_fluid" else 1)
        # A limit is named on its line, not in the legend, whose room is the fluids'.
        legend_texts = [text.get_text() for text in drawn[-3].axes[0].get_legend().get_texts()]
        assert "e = 0, Eq. (6)" in [text.get_text() for text in drawn[-3].axes[0].texts]
        assert not any("Eq. (6)" in text for text in legend_texts)
    # A fit that gives no result to trust says so, and why, in the title of every figure of it; so does one whose
    # chi^2 is improbable under mu_err (a finding about the model).
    for name, changed, said in (
            ("stalled", {"status": fit.Status.STALLED}, [f"NO RESULT TO TRUST ({fit.Status.STALLED.message})"]),
            ("misfit", {"p_value": 1e-81}, ["MISFIT: chi2 = ", "the model does not describe the data within mu_err"])):
        result = dataclasses.replace(shared, **changed)
        sensitivity = fit.sensitivities(result)
        paths = [tmp_path / f"{name}_{figure}.png" for figure in ("figure2", "convergence", "sensitivities")]
        plot.figure2(dataset, result, sensitivity, paths[0])
        plot.convergence(result, paths[1], data=dataset)
        plot.sensitivities(sensitivity, dataset, paths[2], result=result)
        for figure, path in zip(drawn[-3:], paths):
            _check(figure, path)
            shown = " ".join(text.get_text().replace("\n", " ") for text in _texts(figure))
            assert all(words in shown for words in said), path.name
    # A polish that stopped where it started, J^T W J singular: a distance that is inf at its only iterate.
    singular = dataclasses.replace(per_fluid, search=dataclasses.replace(
        per_fluid.search, history={"seconds": [1e-3], "chi2": [per_fluid.chi2], "distance": [np.inf]}))
    plot.convergence(singular, tmp_path / "singular_convergence.png", data=dataset)
    _check(drawn[-1], tmp_path / "singular_convergence.png")
    assert "not finite at any iterate" in [text.get_text() for text in _texts(drawn[-1])]
    # Each stage of the polish is a series of its own; scipy's trust region on a sparse Jacobian has no distance.
    staged = dataclasses.replace(per_fluid, search=dataclasses.replace(per_fluid.search, iterations=1, history={
        "seconds": [1e-3, 2e-3, 3e-3, 4e-3], "chi2": per_fluid.chi2 * np.array([2.0, 1.1, 1.0, 1.0]),
        "distance": [np.nan, np.nan, 1e-6, 1e-9], "stage": ["least_squares"] * 2 + ["lbfgs"] * 2}))
    plot.convergence(staged, tmp_path / "staged_convergence.png", data=dataset)
    _check(drawn[-1], tmp_path / "staged_convergence.png")
    loss, distance = ([text.get_text().replace("\n", " ") for text in axis.get_legend().get_texts()]
                      for axis in drawn[-1].axes[:2])
    assert loss == ["scipy least_squares (trf), 2 evaluations", "optax L-BFGS, 1 iteration"]
    assert distance == ["optax L-BFGS", "tolerance"]
    models = [{"name": f"barnocki-davis, {label} 100% $x$", "curves": fit.curves(result.search.problem, result.values,
                                                                                  np.geomspace(1, 1e5, 100)),
               "residuals": result.residuals, "aicc": result.aicc, "best": label == "shared", "tied": False}
              for label, result in (("shared", shared), ("a per fluid", per_fluid))]
    plot.comparison(dataset, models, tmp_path / "comparison.png")
    _check(drawn[-1], tmp_path / "comparison.png", (*FLUIDS, "100% $x$"))


def test_the_posterior_figures_draw_a_labs_file(lab, drawn, tmp_path):
    dataset, _, per_fluid = lab
    names = per_fluid.names
    draws = np.random.default_rng(1).multivariate_normal([per_fluid[name] for name in names], per_fluid.covariance,
                                                         4000)
    intervals = {name: {"68.27%": (per_fluid[name] - per_fluid.std[name], None), "95%": (None, None)}
                 for name in names}
    plot.corner(names, draws, tmp_path / "corner.png", intervals=intervals, estimate=per_fluid.values,
                title="posterior of a lab's file", data=dataset)
    _check(drawn[-1], tmp_path / "corner.png", (f"a[{FLUIDS[1]}]",))
    # Along the bottom row and up the first column, no panel's tick label runs into its neighbour's.
    renderer = drawn[-1].canvas.get_renderer()
    shown = [axis for axis in drawn[-1].axes if axis.axison]
    for ticks in ([label for axis in shown for label in axis.get_xticklabels()],
                  [label for axis in shown for label in axis.get_yticklabels()]):
        boxes = [label.get_window_extent(renderer) for label in ticks if label.get_visible() and label.get_text()]
        assert not any(first.overlaps(second) for k, first in enumerate(boxes) for second in boxes[k + 1:])
    bands = []
    for curve in fit.sensitivities(per_fluid).curves:
        low, high = fit.predicted(per_fluid, curve).band(1.645)
        bands.append(types.SimpleNamespace(nu=curve.nu, labels=curve.labels, columns={"a": "fluid"}, N=curve.N,
                                           median=curve.mu, low=low, high=high, level=0.9))
    plot.predictive(dataset, bands, tmp_path / "predictive.png", residuals=per_fluid.residuals,
                    title="Fig. 2 with the posterior")
    _check(drawn[-1], tmp_path / "predictive.png")
    assert any("90 % central band" in text.get_text() for text in _texts(drawn[-1])), "the band's level is named"
    # The middle panel: the residuals given, (mu - median)/sigma at each point drawn.
    middle = next(axis for axis in drawn[-1].axes if "median" in axis.get_ylabel())
    plotted = np.concatenate([line.get_ydata() for line in middle.get_lines() if line.get_linestyle() == "None"])
    np.testing.assert_array_equal(np.sort(plotted), np.sort(per_fluid.residuals))


def test_one_series_of_water_draws_open_circles(tmp_path, drawn):
    """Markers follow the order of the fluids, whatever their language: the first fluid is open."""
    N = np.geomspace(30, 3e4, 12)
    dataset = data.BagnoldData.from_arrays(N=N, mu=np.asarray(granjax.mu(N, 0.95, 5.0, 0.5)) * 1.01, nu=0.5,
                                           mu_err=0.02, fluid=np.array(["Wasser"] * 6 + ["Glyzerin"] * 6))
    result = fit.fit(dataset)
    sensitivity = fit.sensitivities(result)
    plot.figure2(dataset, result, sensitivity, tmp_path / "figure2.png")
    assert (tmp_path / "figure2.png").stat().st_size > 20_000
    axis = drawn[-1].axes[0]
    fills = {}
    for line in axis.get_lines():
        if line.get_marker() in ("o", "s") and len(line.get_xdata()):
            fills[float(line.get_xdata()[0])] = line.get_markerfacecolor()
    assert fills[float(N[0])] == "white" and fills[float(N[6])] != "white"


def test_the_corner_plot_draws_a_parameter_that_spans_decades_on_a_log_axis(drawn, tmp_path):
    rng = np.random.default_rng(2)
    # a spans three decades (a weakly determined parameter), eps does not.
    draws = np.column_stack([rng.uniform(0.90, 0.99, 2000), np.exp(rng.uniform(np.log(0.1), np.log(100.0), 2000))])
    plot.corner(["eps", "a"], draws, tmp_path / "corner.png")
    assert (tmp_path / "corner.png").stat().st_size > 0
    axes = [axis for axis in drawn[-1].axes if axis.axison]
    # The grid's lower row: eps's column linear, a's column logarithmic.
    scales = sorted((axis.get_position().x0, axis.get_xscale()) for axis in axes if axis.get_position().y0 < 0.3)
    assert [scale for _, scale in scales] == ["linear", "log"]


def test_the_corner_plot_shades_an_interval_open_at_both_ends_over_the_whole_panel(drawn, tmp_path):
    """a's [None, None] (the data leave it free) is as wide as its range, as eps's [None, 1] is to its edge."""
    rng = np.random.default_rng(3)
    draws = np.column_stack([rng.uniform(0.5, 0.99, 2000), rng.uniform(1.0, 5.0, 2000)])
    open_ends = {"68.27%": (None, None), "95%": (None, None)}
    plot.corner(["eps", "a"], draws, tmp_path / "corner.png", intervals={"eps": {"68.27%": (None, 1.0)},
                                                                          "a": open_ends})
    diagonal = [axis for axis in drawn[-1].axes if axis.axison and not axis.get_yticks().size]
    shaded = [[patch for patch in axis.patches if patch.get_facecolor()[:3] == pytest.approx((1.0, 0.498, 0.055),
                                                                                              abs=1e-2)]
              for axis in diagonal]
    assert [len(spans) for spans in shaded] == [1, 2], "eps's one level, a's two, each drawn"
    for span in shaded[1]:
        x0, x1 = (span.get_x(), span.get_x() + span.get_width()) if hasattr(span, "get_x") else \
            (np.min(span.get_xy()[:, 0]), np.max(span.get_xy()[:, 0]))
        assert (x0, x1) == pytest.approx(diagonal[1].get_xlim())


@pytest.mark.parametrize("width", [3e-6, 3e-12])
def test_the_corner_plot_labels_eps_near_1_in_full_and_clear_of_its_axis_label(drawn, tmp_path, width):
    """Draws of eps within a few 1e-6 (or 1e-12) of the elastic limit: matplotlib would label the axis by an offset
    (1e-5+9.9999e-1) set under the axis' label. The ticks say the values in full, no offset is drawn, and no tick
    label meets an axis label."""
    rng = np.random.default_rng(3)
    draws = np.column_stack([1 - np.abs(rng.normal(0, width, 3000)), 1 - np.abs(rng.normal(0, width, 3000)),
                             rng.normal(5.0, 0.1, 3000)])
    plot.corner(["eps", "b", "a"], draws, tmp_path / "corner.png", estimate={"eps": 1 - width, "a": 5.0})
    figure = drawn[-1]
    inside(figure, "corner.png")
    figure.canvas.draw()  # the axis labels placed again at the figure's own dpi, at which the boxes are measured
    renderer = figure.canvas.get_renderer()
    axes = [axis for axis in figure.axes if axis.axison]
    for axis in axes:
        for which in (axis.xaxis, axis.yaxis):
            assert which.get_offset_text().get_text() == ""
            if which.label.get_text():
                label = which.label.get_window_extent(renderer)
                # A turned label's box is wider than its ink: a box is tested where the label is level, or on x.
                for tick in which.get_ticklabels():
                    if tick.get_text() and (which is axis.xaxis or tick.get_rotation() == 0):
                        assert not tick.get_window_extent(renderer).overlaps(label), tick.get_text()
    near_one = [float(tick.get_text()) for axis in axes for tick in axis.get_xticklabels() if tick.get_text()
                and axis.get_xlim()[1] < 1.1]
    assert near_one and all(1 - 4 * width < value <= 1 for value in near_one), near_one


def test_a_per_label_curve_carries_the_marker_of_its_datas_one_fluid():
    from types import SimpleNamespace

    from granjax.plot import _fit, _style

    fluids = np.repeat([f"fluid {k}" for k in range(5)], 2)
    made = data.BagnoldData.from_arrays(N=np.geomspace(10, 1e4, 10), mu=0.5, nu=0.4, fluid=fluids,
                                        series=[f"run {k // 3}" for k in range(10)])
    symbols = _style.Symbols(made)
    N = np.geomspace(1, 1e5, 300)

    def curve(label, nu):
        return SimpleNamespace(labels={"a": label}, nu=nu, N=N)

    marks = _fit._curve_marks(curve("fluid 3", 0.4), made, {"a": "fluid"}, symbols, 2)
    shape, filled = symbols.marker("fluid 3")
    assert (marks["marker"], marks["mfc"] != "white") == (shape, filled)
    # Smaller than the data's, every CURVE_MARKS points from the 6th of its data's span of N, and only there: a
    # mark where there are no data would read as a measurement.
    span = np.flatnonzero((N >= made.N[6]) & (N <= made.N[7]))
    assert marks["ms"] < 6 and marks["markevery"] == span[6::_fit.CURVE_MARKS].tolist() and marks["markevery"]
    # A label whose points hold two fluids (run 1: fluids 1 and 2), or a concentration it has no points at: none.
    assert _fit._curve_marks(curve("run 1", 0.4), made, {"a": "series"}, symbols, 0) == {}
    assert _fit._curve_marks(curve("fluid 3", 0.5), made, {"a": "fluid"}, symbols, 0) == {}


def test_the_legend_names_each_fluid_while_it_has_room_and_no_two_fluids_look_alike():
    from granjax.plot import _style

    def keys(fluids, beside):
        made = data.BagnoldData.from_arrays(N=np.geomspace(10, 1e4, len(fluids)), mu=0.5, nu=0.4, fluid=fluids)
        return _style.Symbols(made).fluid_keys(beside=beside)

    five = [f"fluid {k}" for k in range(5)]
    handles, labels = keys(five, beside=7)
    assert labels == [f"data, {fluid}" for fluid in five]
    # Each listed fluid shows its own marker: open, filled, then the next shape open and filled.
    assert [(handle.get_marker(), handle.get_markerfacecolor() == "white") for handle in handles] == [
        (_style.SHAPES[k // 2], k % 2 == 0) for k in range(5)]
    twenty = [f"fluid {k}" for k in range(20)]
    handles, labels = keys(twenty, beside=11)
    assert labels[:3] == [f"data, {fluid}" for fluid in twenty[:3]]
    # Some of the rest have markers of their own: their entry shows none.
    assert labels[3] == "and 17 more fluids: " + ", ".join(twenty[3:]) and handles[3].get_marker() == "None"
    handles, labels = keys(twenty, beside=0)
    assert len(labels) == _style.LEGEND_ENTRIES == 12
    # Of 20 fluids, the first 11 keep a marker each, none alike; the other 9 share the rest's entry and its marker.
    symbols = _style.Symbols(data.BagnoldData.from_arrays(N=np.geomspace(10, 1e4, 20), mu=0.5, nu=0.4, fluid=twenty))
    markers = [symbols.marker(fluid) for fluid in twenty]
    assert len(set(markers[:11])) == 11 and set(markers[11:]) == {(_style.SHARED_SHAPE, False)}
    assert (_style.SHARED_SHAPE, False) not in markers[:11]
    assert labels[11] == "and 9 more fluids: " + ", ".join(twenty[11:])
    assert handles[11].get_marker() == _style.SHARED_SHAPE
    # Twelve fluids: each its own marker, all listed.
    assert len({symbols_of for symbols_of in map(_style.Symbols(data.BagnoldData.from_arrays(
        N=np.geomspace(10, 1e4, 12), mu=0.5, nu=0.4, fluid=twenty[:12])).marker, twenty[:12])}) == 12


def _fit_keys_unlike_the_papers(figure, count):
    """figure2's legend entries of the fitted curves are grey, the paper's black, and no fitted curve's dashes (as
    drawn: matplotlib scales a pattern by the line's width) are within a third of a paper line's."""
    legend = figure.axes[0].get_legend()
    keys = {text.get_text(): handle for text, handle in zip(legend.get_texts(), legend.legend_handles)}
    fitted = [handle for text, handle in keys.items() if text.startswith("fit")]
    paper = [handle for text, handle in keys.items() if text.startswith("paper")]
    assert len(fitted) == count and len(paper) == 2
    for ours in fitted:
        dashes = ours._dash_pattern[1]
        for theirs in paper:
            assert ours.get_color() != theirs.get_color()
            assert dashes is None or theirs._dash_pattern[1] is None or len(dashes) != len(theirs._dash_pattern[1]) \
                or not np.allclose(dashes, theirs._dash_pattern[1], rtol=1 / 3)


def test_six_concentrations_and_five_fluids_keep_the_legend_to_a_dozen_and_the_panels_clear(drawn, tmp_path):
    """2,500 points of five fluids at six concentrations (a colour each): figure2's legend holds the fluids it can
    name within `LEGEND_ENTRIES`, the paper's two lines in one entry and the band in its title; the sensitivities
    say once, in the title, which points they draw, and nothing lies inside a panel over the points."""
    rng = np.random.default_rng(6)
    fluids = [f"fluid {k} ({k * 10}% glycerol)" for k in range(5)]
    nu = np.tile(np.repeat([0.3, 0.35, 0.4, 0.45, 0.5, 0.55], 5), 84)[:2500]
    N = 10 ** rng.uniform(0.5, 4.5, 2500)
    mu = np.asarray(granjax.mu(N, 0.93, 4.0, nu)) * rng.lognormal(0, 0.03, 2500)
    dataset = data.BagnoldData.from_arrays(N=N, mu=mu, nu=nu, mu_err=0.03 * mu, fluid=np.resize(fluids, 2500),
                                           name="six concentrations.csv")
    result = fit.fit(dataset, intervals=False)
    sensitivity = fit.sensitivities(result)
    paper = fit.curves(fit.Problem(dataset), {"eps": 0.95, "a": 5.0}, sensitivity.curves[0].N,
                       groups=[(0.40, {}), (0.56, {})])
    plot.figure2(dataset, result, sensitivity, tmp_path / "figure2.png", paper=paper,
                 bands=[fit.predicted(result, curve) for curve in sensitivity.curves])
    plot.sensitivities(sensitivity, dataset, tmp_path / "sensitivities.png")
    made = drawn[-2].axes[0].get_legend()
    labels = [text.get_text().replace("\n", " ") for text in made.get_texts()]
    assert len(labels) == LEGEND_ENTRIES
    assert labels[:3] == [f"data, {fluid}" for fluid in fluids[:3]] and labels[3].startswith("and 2 more fluids")
    assert [label for label in labels if label.startswith("paper")] == [
        "paper (\u03b5 = 0.95, a = 5), \u03bd = 0.40, 0.56 (dashes in that order)"]
    assert made.get_title().get_text().endswith("shaded: 95 % band of the fit (delta method)")
    title = drawn[-1].texts[-1].get_text().replace("\n", " ")
    assert "2,000 of the 2,500 data points shown, spread evenly" in title
    assert not [text for axis in drawn[-1].axes for text in axis.texts if "shown" in text.get_text()]
    for figure, name in zip(drawn[-2:], ("figure2", "sensitivities")):
        inside(figure, name)


def test_long_labels_stay_inside_and_every_point_is_on_its_axis(drawn, tmp_path):
    """Labels of 150 characters, fitted per label: the legend's title wraps each fitted value, an axis label is cut
    to two lines; mu up to 1.4 (above the theory's 0.82, as a mis-scaled column gives) is drawn, not clipped."""
    long = [f"Versuchsreihe {k} - Glaskugeln 1,3 mm in Glycerin/Wasser 60 % (T = 21 C), " + "lange Beschreibung " * 4
            for k in range(3)]
    N = np.geomspace(20, 2e4, 12)
    mu = np.array(granjax.mu(N, 0.95, 5.0, 0.5))
    mu[:2] = [1.3, 1.4]
    dataset = data.BagnoldData.from_arrays(N=np.tile(N, 3), mu=np.tile(mu, 3), nu=0.5, mu_err=0.03 * np.tile(mu, 3),
                                           fluid=np.repeat(long, 12), name="long labels.csv")
    result = fit.fit(dataset, per={"a": "fluid"})
    sensitivity = fit.sensitivities(result)
    plot.figure2(dataset, result, sensitivity, tmp_path / "figure2.png")
    plot.sensitivities(sensitivity, dataset, tmp_path / "sensitivities.png")
    for figure, name in zip(drawn[-2:], ("figure2", "sensitivities")):
        inside(figure, name)
    assert drawn[-2].axes[0].get_ylim()[1] >= 1.4 * 1.03
