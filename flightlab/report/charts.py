"""Figures as data: charts, panels and lines over a shared store of columns.

Every renderer draws the same :class:`Chart`: :mod:`flightlab.report.svg` (a static page's SVG),
:mod:`flightlab.report.static` (matplotlib, for files) and :mod:`flightlab.report.interactive`
(Bokeh: zoom, pan, hover, linked x-axes, legend click to hide). Lines name their data by source and column in a :class:`Book`, so a
run's columns are stored once however many figures draw them.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

GROUP_STYLES = (("#1f4e79", "solid"), ("#c0392b", "dashed"), ("#2e7d32", "dashdot"),
                ("#8e44ad", "dotted"), ("#b9770e", "solid"), ("#34495e", "dashed"))
"""Colour and dash of controller group i (cycled): overlaid groups differ in both."""

REFERENCE_STYLE = ("#000000", "dotted")
SPREAD_COLOR = "#bfbfbf"

LINE_LEVELS = 65535
"""Quantisation levels of a drawn line's column (:func:`flightlab.report.interactive.pack_sources`):
a step of 1/65534 of its range, below a pixel at any zoom up to 90x of a 700-pixel figure."""

SPREAD_LEVELS = 4096
"""Quantisation levels of the thin grey lines of a group's other runs: they carry one point per
pixel column (:data:`flightlab.report.decimate.SPREAD_COLUMNS`) and no hover read-out. A step of
1/4095 of the range is a sixth of the spacing of those points in time, and below a pixel up to
9x zoom of the tallest panel (420 pixels) and 3.9x of the widest figure (1,056 pixels)."""


def group_style(index: int) -> tuple[str, str]:
    """(colour, dash) of the i-th controller group."""
    return GROUP_STYLES[index % len(GROUP_STYLES)]


@dataclass
class Line:
    """One series of a panel.

    Attributes
    ----------
    source, x, y : str
        Source in the :class:`Book` and its x and y columns.
    label : str or None
        Legend entry; lines of different panels with the same label toggle together.
    color : str
        CSS colour.
    dash : str
        ``solid``, ``dashed``, ``dotted`` or ``dashdot``.
    width : float
        Line width [px].
    hover : bool
        Whether the hover read-out reports this line.
    kind : str
        ``line`` (NaN breaks it into pieces), ``step`` (held values), ``points``, ``patch`` (a
        filled polygon) or ``image`` (a grid of cells coloured by ``z``: ``x`` and ``y`` hold the
        uniformly spaced cell centres, ``z`` the ``len(y) * len(x)`` values row by row).
    marker : str
        Marker of ``points``: ``circle`` or ``diamond``.
    key : str, optional
        Id of the drawn element (the SVG element's id, the Bokeh renderer's tag), for a reader of the page.
    z : str, optional
        The value column of an ``image``.
    """

    source: str
    x: str
    y: str
    label: str | None = None
    color: str = GROUP_STYLES[0][0]
    dash: str = "solid"
    width: float = 1.1
    hover: bool = True
    kind: str = "line"
    marker: str = "circle"
    key: str | None = None
    z: str | None = None


@dataclass
class Panel:
    """One set of axes: its y label, its lines, and fixed y ticks (categories) if any."""

    ylabel: str
    lines: list[Line] = field(default_factory=list)
    title: str = ""
    yticks: list[tuple[float, str]] | None = None


@dataclass
class Chart:
    """A figure: panels stacked in a column (x linked) or side by side in a row.

    Attributes
    ----------
    key : str
        Id of the figure on the page.
    panels : list of Panel
    xlabel : str
    layout : str
        ``column`` (shared, linked x-axis) or ``row`` (independent axes).
    equal_aspect : bool
        Same scale on x and y (maps of a path).
    xticks : list of (float, str), optional
        Fixed tick positions and labels (categories).
    panel_height : int
        Height of one panel [px].
    width : int, optional
        Width of a static figure [px] (default the page's width); interactive figures fill their box.
    """

    key: str
    panels: list[Panel]
    xlabel: str = "time [s]"
    layout: str = "column"
    equal_aspect: bool = False
    xticks: list[tuple[float, str]] | None = None
    panel_height: int = 170
    width: int | None = None


class Book:
    """The columns every chart of a page draws from, by source name."""

    def __init__(self) -> None:
        self.sources: dict[str, dict[str, np.ndarray]] = {}
        self.levels: dict[str, int] = {}

    def add(self, name: str, columns: dict[str, np.ndarray], levels: int = LINE_LEVELS) -> str:
        """Store a source (float32) and return its name; its drawn lines travel quantised to
        ``levels`` codes over each column's range (:data:`LINE_LEVELS`, :data:`SPREAD_LEVELS`)."""
        self.sources[name] = {k: np.asarray(v, dtype=np.float32) for k, v in columns.items()}
        self.levels[name] = levels
        return name

    def column(self, line: Line, axis: str) -> np.ndarray:
        """The x or y values of a line."""
        return self.sources[line.source][line.x if axis == "x" else line.y]

    def image(self, line: Line) -> tuple[np.ndarray, tuple[float, float, float, float]]:
        """The grid of an ``image`` line (rows along y) and its extent (x0, x1, y0, y1) to the cells' edges."""
        x, y = self.column(line, "x"), self.column(line, "y")
        grid = self.sources[line.source][line.z].reshape(len(y), len(x))
        dx = float(x[1] - x[0]) if len(x) > 1 else 1.0
        dy = float(y[1] - y[0]) if len(y) > 1 else 1.0
        return grid, (float(x[0]) - dx / 2, float(x[-1]) + dx / 2, float(y[0]) - dy / 2, float(y[-1]) + dy / 2)

    def used_by(self, charts: list[Chart]) -> Book:
        """A book with only the sources the charts draw, each with only the columns they read."""
        read: dict[str, set[str]] = {}
        for line in (ln for c in charts for p in c.panels for ln in p.lines):
            read.setdefault(line.source, set()).update(c for c in (line.x, line.y, line.z) if c)
        out = Book()
        out.sources = {n: {c: v for c, v in s.items() if c in read[n]} for n, s in self.sources.items() if n in read}
        out.levels = {n: self.levels[n] for n in out.sources}
        return out


OUTCOME_COLORS = {"supports": "#2e7d32", "contradicts": "#c0392b", "equivalent": "#1f4e79",
                  "inconclusive": "#7f7f7f", "difference": "#b9770e"}
"""Colour of a finding's interval in the forest plot, by its outcome."""

EQUIVALENCE_COLOR = "#d5ead5"
PUBLISHED_COLOR = "#000000"


def forest_label(finding: dict, pairs: int) -> str:
    """A forest-plot row's label: metric and state, the pair of groups when there are several, and
    the scenario of a finding that has one."""
    label = f"{finding['metric']}, {finding['state']}"
    label = label if pairs == 1 else f"{' vs '.join(finding['groups'])}: {label}"
    return f"[{finding['scenario']}] {label}" if finding.get("scenario") else label


def _bounded(values: list, limit: float) -> list[float]:
    """CI ends for drawing: an unbounded end (None, infinite) is drawn at the edge of the plot."""
    out = []
    for side, v in zip((-1.0, 1.0), values):
        out.append(side * limit if v is None or not np.isfinite(v) else float(v))
    return out


def forest_chart(key: str, book: Book, findings: list[dict]) -> Chart:
    """The findings' effects with their CIs: one panel per effect kind, one row per finding.

    Each finding's ``effect`` (:func:`flightlab.analysis.findings._effect`) is drawn as its
    interval (coloured by ``outcome``, element key ``<key>-ci-<i>`` for finding i), its
    estimate (a dot), the paper's value of the same effect (a black diamond) where it has one,
    and the equivalence band shaded, on one shared x axis [%].
    """
    finite = [abs(v) for f in findings for v in (*f["effect"]["ci"], f["effect"]["estimate"],
                                                f["effect"]["published"] or 0.0, *f["effect"]["equivalence"])
              if v is not None and np.isfinite(v)]
    limit = 1.1 * max(finite, default=10.0)
    pairs = len({tuple(f["groups"]) for f in findings})
    kinds: dict[str, list[int]] = {}
    for i, f in enumerate(findings):
        kinds.setdefault(f["effect"]["of"], []).append(i)
    panels = []
    for pi, (of, rows) in enumerate(kinds.items()):
        n = len(rows)
        ys = {i: float(n - 1 - r) for r, i in enumerate(rows)}
        low, high = findings[rows[0]]["effect"]["equivalence"]
        band = book.add(f"{key}/{pi}/band", {"x": [low, high, high, low], "y": [-0.5, -0.5, n - 0.5, n - 0.5]})
        lines = [Line(band, "x", "y", "equivalence band", EQUIVALENCE_COLOR,
                      kind="patch", hover=False, key=f"{key}-band-{pi}"),
                 Line(book.add(f"{key}/{pi}/zero", {"x": [0.0, 0.0], "y": [-0.5, n - 0.5]}), "x", "y", None,
                      "#888888", "dotted", 1.0, hover=False)]
        for i in rows:
            effect = findings[i]["effect"]
            source = book.add(f"{key}/ci/{i}", {"x": _bounded(effect["ci"], limit), "y": [ys[i], ys[i]]})
            outcome = findings[i]["outcome"]
            lines.append(Line(source, "x", "y", outcome, OUTCOME_COLORS.get(outcome, "#7f7f7f"), width=2.5,
                              key=f"{key}-ci-{i}"))
        estimates = book.add(f"{key}/{pi}/estimate", {"x": [findings[i]["effect"]["estimate"] for i in rows],
                                                      "y": [ys[i] for i in rows]})
        lines.append(Line(estimates, "x", "y", "estimate", "#222222", kind="points", key=f"{key}-estimate-{pi}"))
        published = [i for i in rows if findings[i]["effect"]["published"] is not None]
        if published:
            source = book.add(f"{key}/{pi}/published", {"x": [findings[i]["effect"]["published"] for i in published],
                                                        "y": [ys[i] for i in published]})
            lines.append(Line(source, "x", "y", "paper's effect", PUBLISHED_COLOR, kind="points", marker="diamond",
                              key=f"{key}-published-{pi}"))
        panels.append(Panel("", lines, title=f"effect on {of}",
                            yticks=[(ys[i], forest_label(findings[i], pairs)) for i in rows]))
    quantity = findings[0]["effect"]["quantity"] if pairs == 1 else "first / second group - 1"
    return Chart(key, panels, xlabel=f"{quantity} [%], 95 % CI", width=600, panel_height=max(22 * max(map(len, kinds.values()),
                                                                                            default=1) + 40, 120))
