"""A :class:`~flightlab.report.charts.Chart` drawn with matplotlib, for files (PNG, PDF, SVG).

Pages draw their static figures with :mod:`flightlab.report.svg`, which writes the SVG itself;
this module serves the files a user asks for (``replay --plot``) and pixel comparisons. Fixed
margins instead of constrained layout (the layout solver costs more than the drawing).
"""
from __future__ import annotations

from importlib import resources

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402

from flightlab.report.charts import Book, Chart  # noqa: E402

STYLE = str(resources.files("flightlab.report").joinpath("flightlab.mplstyle"))

DASHES = {"solid": "-", "dashed": (0, (5.0, 2.5)), "dotted": (0, (1.0, 1.6)), "dashdot": (0, (6.0, 2.0, 1.5, 2.0))}
"""Matplotlib line styles of the chart dash names."""

MARKERS = {"circle": "o", "diamond": "D"}
"""Matplotlib markers of the chart marker names."""

WIDTH_IN = 8.0
MARGINS_IN = {"left": 0.85, "right": 0.15, "top": 0.45, "bottom": 0.5, "gap": 0.18}
"""Figure margins [in]: room for the y labels, the legend above the panels, the x label."""


def draw(chart: Chart, book: Book):
    """The chart as a matplotlib Figure."""
    n = len(chart.panels)
    column = chart.layout == "column"
    panel_in = chart.panel_height / 96.0
    titled = any(p.title for p in chart.panels)
    m = dict(MARGINS_IN, top=MARGINS_IN["top"] + (0.2 if titled else 0.0),
             gap=MARGINS_IN["gap"] + (0.25 if titled and column else 0.0))
    longest = max((len(label) for p in chart.panels for _, label in p.yticks or ()), default=0)
    m["left"] = max(m["left"], 0.3 + 0.075 * longest)   # room for category labels on the y axis
    if column:
        height = m["top"] + m["bottom"] + n * panel_in + (n - 1) * m["gap"]
        width = WIDTH_IN if not chart.equal_aspect else 6.0
    else:
        height = m["top"] + m["bottom"] + panel_in * 1.3
        width = WIDTH_IN
    width = chart.width / 96.0 if chart.width else width
    with plt.style.context(STYLE):
        plt.rcParams["figure.constrained_layout.use"] = False
        fig, axes = plt.subplots(n if column else 1, 1 if column else n, sharex=column and not chart.equal_aspect,
                                 figsize=(width, height), squeeze=False)
        axes = axes.ravel()
        fig.subplots_adjust(left=m["left"] / width, right=1 - m["right"] / width, bottom=m["bottom"] / height,
                            top=1 - m["top"] / height,
                            hspace=m["gap"] / panel_in if column else 0.2, wspace=0.35)
        handles = {}
        for ax, panel in zip(axes, chart.panels):
            for line in panel.lines:
                x, y = book.column(line, "x"), book.column(line, "y")
                kw = dict(color=line.color, lw=line.width, zorder=3 if line.hover else 1)
                if line.kind == "points":
                    artist = ax.scatter(x, y, s=10 if line.marker == "circle" else 28, color=line.color, zorder=4,
                                        marker=MARKERS[line.marker])
                elif line.kind == "image":
                    grid, extent = book.image(line)
                    artist = ax.imshow(grid, extent=extent, origin="lower", aspect="auto", cmap="viridis",
                                       interpolation="nearest", zorder=0)
                elif line.kind == "patch":
                    (artist,) = ax.fill(x, y, color=line.color, lw=0, zorder=0)
                elif line.kind == "step":
                    (artist,) = ax.step(x, y, where="post", ls=DASHES[line.dash], **kw)
                else:
                    (artist,) = ax.plot(x, y, ls=DASHES[line.dash], **kw)
                if line.key:
                    artist.set_gid(line.key)
                if line.label and line.label not in handles:
                    handles[line.label] = artist
            ax.set_ylabel(panel.ylabel)
            if panel.title:
                ax.set_title(panel.title)
            if chart.equal_aspect:
                ax.set_aspect("equal", adjustable="datalim")
            if panel.yticks:
                ax.set_yticks([p for p, _ in panel.yticks], [lab for _, lab in panel.yticks])
                ax.set_ylim(min(p for p, _ in panel.yticks) - 0.5, max(p for p, _ in panel.yticks) + 0.5)
            if chart.xticks:
                ax.set_xticks([p for p, _ in chart.xticks], [lab for _, lab in chart.xticks])
            if not column or ax is axes[-1]:
                ax.set_xlabel(chart.xlabel)
        if handles:
            fig.legend(list(handles.values()), list(handles), loc="upper center", ncols=min(len(handles), 3),
                       bbox_to_anchor=(0.5, 1.0), handlelength=3.0)
    return fig


def chart_png(chart: Chart, book: Book, path) -> None:
    """A chart as a PNG file (for pixel comparisons)."""
    fig = draw(chart, book)
    fig.savefig(path, dpi=100)
    plt.close(fig)

