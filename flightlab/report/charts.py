"""Figures as data: charts, panels and lines over a shared store of columns.

Both renderers draw the same :class:`Chart`: :mod:`flightlab.report.static` (matplotlib, SVG
for print) and :mod:`flightlab.report.interactive` (Bokeh: zoom, pan, hover, linked x-axes,
legend click to hide). Lines name their data by source and column in a :class:`Book`, so a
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
        ``line``, ``step`` (held values) or ``points``.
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


@dataclass
class Panel:
    """One set of axes: its y label and its lines."""

    ylabel: str
    lines: list[Line] = field(default_factory=list)
    title: str = ""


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
    """

    key: str
    panels: list[Panel]
    xlabel: str = "time [s]"
    layout: str = "column"
    equal_aspect: bool = False
    xticks: list[tuple[float, str]] | None = None
    panel_height: int = 170


class Book:
    """The columns every chart of a page draws from, by source name."""

    def __init__(self) -> None:
        self.sources: dict[str, dict[str, np.ndarray]] = {}

    def add(self, name: str, columns: dict[str, np.ndarray]) -> str:
        """Store a source (float32, the precision a figure needs) and return its name."""
        self.sources[name] = {k: np.asarray(v, dtype=np.float32) for k, v in columns.items()}
        return name

    def column(self, line: Line, axis: str) -> np.ndarray:
        """The x or y values of a line."""
        return self.sources[line.source][line.x if axis == "x" else line.y]

    def used_by(self, charts: list[Chart]) -> Book:
        """A book with only the sources the charts draw."""
        names = {ln.source for c in charts for p in c.panels for ln in p.lines}
        out = Book()
        out.sources = {n: s for n, s in self.sources.items() if n in names}
        return out
