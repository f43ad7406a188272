"""Figures of a posterior: the corner plot beside the profile likelihood, and Fig. 2 with the posterior band.

Reads results only (draws, intervals, `granjax.posterior.Band`): the numbers drawn are
computed before, by ``granjax.posterior`` and ``granjax.fit``. Symbols, legends and titles
follow ``_style`` (colour: concentration; marker: fluid; user text literal; the data file
named). Each band is labelled with its own level.
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.ticker import MaxNLocator

from ._style import (DPI, PNG, N_axis, Symbols, canvas, data_points, data_title, legend, logarithmic, mark_synthetic,
                     mu_range, residual_panel, shade_regimes, short, symbol, title_lines,
                     with_fallback_fonts)

__all__ = ["corner", "predictive"]

INTERVAL_SHADES = {"68.27%": 0.42, "95%": 0.18}
"""Opacity of each profile-likelihood interval's band in the corner plot."""


def _highest_density_levels(x, y, bins, masses):
    """A lightly smoothed histogram of (x, y) and, per mass, the count above which its fullest bins hold that
    share of the draws (the highest-density regions, as corner plots draw them)."""
    counts, x_edges, y_edges = np.histogram2d(x, y, bins=bins)
    for axis in (0, 1):  # a [1, 2, 1] / 4 pass along each axis takes off the histogram's bin-to-bin noise
        padded = np.moveaxis(np.pad(np.moveaxis(counts, axis, 0), ((1, 1), (0, 0))), 0, axis)
        counts = (np.take(padded, range(counts.shape[axis]), axis=axis)
                  + 2 * np.take(padded, range(1, counts.shape[axis] + 1), axis=axis)
                  + np.take(padded, range(2, counts.shape[axis] + 2), axis=axis)) / 4
    ordered = np.sort(counts.ravel())[::-1]
    held = np.cumsum(ordered) / ordered.sum()
    levels = [ordered[min(np.searchsorted(held, mass), len(ordered) - 1)] for mass in masses]
    return counts, x_edges, y_edges, levels


def _spans_decades(values):
    return values.min() > 0 and values.max() / values.min() > 10


LABEL_WIDTH = 26
"""Characters of a corner panel's axis label per line: a panel's width at the label's size."""
TICK_CHARS = 8
"""A corner panel's linear axis holds 4 tick labels up to this many characters (0.999994), 3 beyond."""


def _tick_chars(low, high):
    """The characters of the longest tick label of a linear axis from low to high, its values in full."""
    decimals = max(0, -math.floor(math.log10((high - low) / 4))) if high > low else 0
    return max(len(f"{value:.{decimals}f}") for value in (low, high))


@with_fallback_fonts
def corner(names, draws, path, intervals=None, estimate=None, synthetic=False, title="", data=None) -> None:
    """The posterior's marginals (diagonal) and joint densities (below it), with the profile-likelihood intervals.

    Diagonal: each parameter's histogram, its 5 and 95 % quantiles (dotted), its median, and its
    profile-likelihood intervals as bands (darker 68.27 %, lighter 95 %; an open end runs to
    the panel's edge). Below: the regions that hold 68.27 % and 95 % of the draws, and the
    fit's optimum (+). On the diagonal the posterior median is drawn in red dashes over the
    optimum's broader black line (marked by a triangle above the panel), so that both show
    where they coincide. A parameter whose draws span more than a decade is drawn on a log axis.

    **Arguments:** the parameters' ``names`` (k); ``draws``, an (n, k) array in natural units;
    the file; ``intervals``, {name: {level: (low, high)}} of the profile likelihood (an end
    None where it reaches the bound); ``estimate``, {name: value}, the fit's optimum;
    ``synthetic``; a ``title``; ``data``, the `BagnoldData` sampled, which the title names
    (its own synthetic flag then marks the figure).
    """

    draws = np.asarray(draws, np.float64).reshape(len(draws), -1)
    k = len(names)
    # A lab's long labels wrap to a panel's width, two lines at most; the margins make room for them and for the
    # tick labels, turned as corner plots turn them, so that neighbouring panels' do not run together.
    labels = [short(symbol(name), LABEL_WIDTH) for name in names]
    label_lines = max(label.count("\n") for label in labels) + 1
    spans = [_spans_decades(draws[:, j]) for j in range(k)]
    ranges = []
    for j in range(k):
        low, high = np.quantile(draws[:, j], [0.0005, 0.9995])
        if spans[j]:
            low, high = low / 1.3, high * 1.3
        else:
            low, high = low - 0.08 * (high - low), high + 0.08 * (high - low)
        ranges.append((low, high))
    # A narrow range near 1 (eps = 0.999994) is labelled in full, not by an offset that matplotlib sets under the
    # axis' label: longer tick labels take fewer ticks, and the margins grow with them.
    chars = [0 if spans[j] else _tick_chars(*ranges[j]) for j in range(k)]
    extra = 0.06 * max(0, max(chars) - TICK_CHARS)
    panel, left, bottom, top, gap = 2.4, 1.0 + 0.17 * label_lines + extra, 0.85 + 0.17 * label_lines + extra, 0.75, 0.12
    legend = 2.7 if k == 1 else 0.0  # one parameter: the legend beside its panel, else above the diagonal
    grid = k * panel + (k - 1) * gap
    width, height = left + grid + 0.25 + legend, bottom + grid + top
    text = title or "posterior and profile likelihood"
    if data is not None:
        synthetic = data.synthetic
        text = f"{data_title(data)}: {text}"
    elif synthetic:
        text = "SYNTHETIC DATA: " + text
    text, lines = title_lines(text, width - 0.3, 9)
    top += 0.15 * (lines - 1)
    height = bottom + grid + top
    figure = canvas(width, height)
    figure.subplots_adjust(left=left / width, right=(left + grid) / width, bottom=bottom / height,
                           top=1 - top / height, wspace=gap / panel, hspace=gap / panel)
    axes = figure.subplots(k, k, squeeze=False)

    def edges(j, count):
        low, high = ranges[j]
        return np.geomspace(low, high, count + 1) if spans[j] else np.linspace(low, high, count + 1)

    def centres(e, j):
        return np.sqrt(e[1:] * e[:-1]) if spans[j] else (e[1:] + e[:-1]) / 2

    # The edge ticks are pruned: one panel's last tick label would run into its neighbour's first.
    for i in range(k):
        for j in range(k):
            axis = axes[i, j]
            if j > i:
                axis.set_axis_off()
                continue
            if spans[j]:
                logarithmic(axis, "x")
            else:
                axis.xaxis.set_major_locator(MaxNLocator(4 if chars[j] <= TICK_CHARS else 3, prune="both"))
                axis.ticklabel_format(axis="x", useOffset=False)
            axis.set_xlim(*ranges[j])
            if i == j:
                values = draws[:, j]
                axis.hist(values, bins=edges(j, 40), histtype="stepfilled", color="C0", alpha=0.35)
                axis.hist(values, bins=edges(j, 40), histtype="step", color="C0", lw=1.0)
                low_q, median, high_q = np.quantile(values, [0.05, 0.5, 0.95])
                for q in (low_q, high_q):
                    axis.axvline(q, color="C0", ls=":", lw=1.3)
                # The median and the optimum often coincide: red dashes on top of a broader black line show both.
                axis.axvline(median, color="C3", ls=(0, (3, 2)), lw=1.3, zorder=5)
                for level, alpha in INTERVAL_SHADES.items():
                    ends = (intervals or {}).get(names[j], {}).get(level)
                    # Both ends open (None, None) is an interval over the whole range; no entry is none drawn.
                    if ends is not None:
                        low, high = ends
                        axis.axvspan(ranges[j][0] if low is None else low, ranges[j][1] if high is None else high,
                                     color="C1", alpha=alpha, lw=0, zorder=0)
                if estimate and names[j] in estimate:
                    axis.axvline(estimate[names[j]], color="k", lw=2.4, zorder=4)
                    axis.plot(estimate[names[j]], 1.0, "v", color="k", ms=7, transform=axis.get_xaxis_transform(),
                              clip_on=False, zorder=6)
                axis.set_yticks([])
            else:
                if spans[i]:
                    logarithmic(axis, "y")
                else:
                    axis.yaxis.set_major_locator(MaxNLocator(4 if chars[i] <= TICK_CHARS else 3, prune="both"))
                    axis.ticklabel_format(axis="y", useOffset=False)
                axis.set_ylim(*ranges[i])
                counts, x_edges, y_edges, levels = _highest_density_levels(
                    draws[:, j], draws[:, i], (edges(j, 30), edges(i, 30)), (0.9545, 0.6827))
                shown = draws[np.linspace(0, len(draws) - 1, min(len(draws), 1500)).astype(int)]
                axis.plot(shown[:, j], shown[:, i], ".", color="C0", ms=1.2, alpha=0.3, zorder=1)
                levels = sorted(set(levels))
                if counts.max() > levels[0]:
                    for level in levels:  # the two regions overlap: the inner one shows darker
                        axis.contourf(centres(x_edges, j), centres(y_edges, i), counts.T, levels=[level, counts.max()],
                                      colors=["C0"], alpha=0.22, zorder=2)
                    axis.contour(centres(x_edges, j), centres(y_edges, i), counts.T, levels=levels, colors=["C0"],
                                 linewidths=1.0, zorder=3)
                if estimate and names[i] in estimate and names[j] in estimate:
                    axis.plot(estimate[names[j]], estimate[names[i]], "+", color="k", ms=11, mew=1.6, zorder=4)
            if synthetic:
                mark_synthetic(axis, fontsize=13)
            if i == k - 1:
                axis.set_xlabel(labels[j], parse_math=False)
                # Turned about their right end, at the tick: a long label runs down and left, not into the next panel.
                axis.tick_params(axis="x", labelrotation=45)
                for label in axis.get_xticklabels():
                    label.set(ha="right", rotation_mode="anchor")
            else:
                axis.set_xticklabels([])
            if j == 0 and i > 0:
                axis.set_ylabel(labels[i], parse_math=False)
                axis.tick_params(axis="y", labelrotation=45 if chars[i] <= TICK_CHARS else 0)
            elif j > 0:
                axis.set_yticklabels([])
            axis.tick_params(labelsize=8)
    handles = [Patch(color="C0", alpha=0.35, label="posterior (NUTS draws);\ndotted: 5 and 95 % quantiles"),
               Line2D([], [], color="C3", ls=(0, (3, 2)), lw=1.3, label="posterior median"),
               Patch(color="C1", alpha=INTERVAL_SHADES["68.27%"], label="profile likelihood,\n68.27 % interval"),
               Patch(color="C1", alpha=INTERVAL_SHADES["95%"], label="profile likelihood,\n95 % interval")]
    if k > 1:
        handles.append(Patch(color="C0", alpha=0.3, label="regions holding 68.27 %\nand 95 % of the draws"))
    if estimate:
        handles.append(Line2D([], [], color="k", lw=2.4, marker="v", ms=7,
                              label="the fit's optimum\n(broad line, triangle, +)"))
    if k > 1:
        axes[0, k - 1].legend(handles=handles, loc="upper right", fontsize=8, frameon=False, borderaxespad=0)
    else:
        figure.legend(handles=handles, loc="upper left", fontsize=8, frameon=False,
                      bbox_to_anchor=((left + grid + 0.2) / width, 1 - top / height))
    figure.suptitle(text, fontsize=9, y=1 - 0.1 / height, va="top", parse_math=False)
    figure.savefig(path, dpi=DPI, pil_kwargs=PNG)


@with_fallback_fonts
def predictive(data, bands, path, *, residuals, title="") -> None:
    """The paper's Fig. 2 with the posterior: data, and the posterior median and central band of mu(N).

    Above, mu against N as in Fig. 2; in the middle, the residuals (mu - median)/sigma at the
    data, as figure2 draws the fit's; below, the band alone, in % of the median, where it shows
    however narrow it is. Symbols as in `granjax.plot.figure2`; the legend names the band's
    level (the posterior's, which need not be figure2's 95 %).

    **Arguments:** the `BagnoldData`; ``bands``, one per concentration (and labels), each with
    ``nu``, ``labels`` {parameter: label}, ``columns`` {parameter: the data column of its
    labels}, ``N``, ``median``, ``low``, ``high`` and ``level`` (arrays along N;
    `granjax.posterior.Band`); the file; ``residuals`` at the data (`granjax.posterior.residuals`; NaN at a
    point not drawn); a ``title``, after the data's name.
    """
    text, lines = title_lines(f"{data_title(data)}: {title or 'Fig. 2 of the seed paper with the posterior of mu(N)'}",
                              6.4, 10)
    width, height = 10.3, 8.0 + 0.17 * lines
    figure = canvas(width, height)
    figure.subplots_adjust(left=0.9 / width, right=1 - 3.3 / width, bottom=0.6 / height,
                           top=1 - (0.25 + 0.17 * lines) / height, hspace=0.1)
    axis, relative, width_axis = figure.subplots(3, 1, sharex=True, gridspec_kw={"height_ratios": [3, 1.5, 1.1]})
    N = np.concatenate([band.N for band in bands])
    N_axis(axis, N, data.N)
    symbols = Symbols(data)
    label_sets = list(dict.fromkeys(tuple(band.labels.items()) for band in bands))
    styles = dict(zip(label_sets, ("-", "--", ":") if 1 < len(label_sets) <= 3 else ("-",) * len(label_sets)))
    for band in bands:
        colour, style = symbols.colour(band.nu), styles[tuple(band.labels.items())]
        lower, upper = 100 * (band.low / band.median - 1), 100 * (band.high / band.median - 1)
        axis.fill_between(band.N, band.low, band.high, color=colour, alpha=0.35, lw=0, zorder=2)
        axis.plot(band.N, band.median, color=colour, lw=1.5, ls=style, zorder=3)
        width_axis.fill_between(band.N, lower, upper, color=colour, alpha=0.3, lw=0, zorder=2)
        width_axis.plot(band.N, lower, band.N, upper, color=colour, lw=0.8, ls=style, zorder=3)
    residual_panel(relative, data, residuals, symbols, data.mu_err is not None, model=r"\mu_\mathrm{median}")
    data_points(axis, data, symbols)
    for panel in (axis, relative, width_axis):
        shade_regimes(panel, labels=panel is axis)
    width_axis.axhline(0.0, color="k", lw=0.6)
    width_axis.set_xlabel(r"Bagnold number $N$, Eq. (8)")
    width_axis.set_ylabel("the band alone,\n% of the median", fontsize=8)
    axis.set_ylabel(r"stress ratio $\mu = s/p$")
    if data.synthetic:
        mark_synthetic(axis)
        mark_synthetic(relative, fontsize=14)
    axis.set_title(text, fontsize=10, parse_math=False)
    colour_handles, colour_labels = symbols.colour_keys("data and posterior")
    lines = len(styles) if 1 < len(label_sets) <= 3 else 1
    levels = sorted({float(band.level) for band in bands})
    handles, labels = symbols.fluid_keys(beside=len(colour_labels) + lines + len(levels))
    handles += colour_handles
    labels += colour_labels
    for labels_of, style in (styles.items() if 1 < len(label_sets) <= 3 else [((), "-")]):
        handles.append(Line2D([], [], color="0.3", lw=1.5, ls=style))
        labels.append(", ".join(["posterior median", *(f"{name} of {label}" for name, label in labels_of)]))
    for level in levels:
        handles.append(Patch(color="0.5", alpha=0.35, lw=0))
        labels.append(f"{100 * level:g} % central band of the posterior")
    legend(axis, handles, labels, fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    symbols.colour_bar(figure, relative)
    mu_range(axis, data)
    figure.savefig(path, dpi=DPI, pil_kwargs=PNG)
