"""Time-series sections described as data: which topic fields each panel draws, and how.

A :class:`SeriesSection` lists panels of :class:`Series` (topic, field, label, scale); a series
whose topic or field the log lacks is left out, so one description covers every PX4 generation
by listing each generation's field. :func:`draw_series` stores the fields (time in seconds from
the flight's first state sample, decimated to their min/max envelope when longer than a figure
can show) and places the chart, or the section's one-line reason when nothing is left.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flightlab.io.ulog.topics import RawTopics
from flightlab.report.charts import Book, Chart, Line, Panel, group_style
from flightlab.report.decimate import PLOT_COLUMNS, envelope, envelope_time


@dataclass(frozen=True)
class Series:
    """One line: a field of a topic instance, scaled.

    Attributes
    ----------
    topic : str
    field : str or tuple of str
        The field as the file spells it (``xyz[0]``); a tuple: the Euclidean norm of those fields.
    label : str
        Legend entry.
    scale : float
        Factor to the panel's unit.
    instance : int
        Topic instance (multi_id).
    varying : bool
        Left out when its value never changes (unused channels of an array: outputs, ESCs, RC).
    """

    topic: str
    field: str | tuple[str, ...]
    label: str
    scale: float = 1.0
    instance: int = 0
    varying: bool = False


@dataclass(frozen=True)
class SeriesPanel:
    """A panel: its y label, its series, and the line kind (``line``, or ``step`` for states and flags)."""

    ylabel: str
    series: tuple[Series, ...]
    kind: str = "line"


@dataclass(frozen=True)
class SeriesSection:
    """A section of the flight page drawn from topic fields.

    Attributes
    ----------
    key : str
        Heading and figure id.
    title, caption : str
    absent : str
        The one line shown when the log has none of the series.
    panels : tuple of SeriesPanel
    panel_height : int
        [px]
    """

    key: str
    title: str
    caption: str
    absent: str
    panels: tuple[SeriesPanel, ...]
    panel_height: int = 150


def seconds(raw_us: np.ndarray, t0_us: int) -> np.ndarray:
    """Timestamps [us] as seconds from the flight's first state sample."""
    return (np.asarray(raw_us).astype(np.int64) - t0_us) / 1e6


def store(book: Book, name: str, t: np.ndarray, columns: dict[str, np.ndarray]) -> str:
    """Store columns over time ``t`` [s], reduced to their min/max envelope beyond a figure's columns."""
    if len(t) > 2 * PLOT_COLUMNS:
        return book.add(name, {"t": envelope_time(t), **{k: envelope(v) for k, v in columns.items()}})
    return book.add(name, {"t": t, **columns})


def series_values(raw: RawTopics, series: Series) -> tuple[np.ndarray, np.ndarray] | None:
    """(timestamps [us], scaled values) of a series, or None where the log lacks it or it never varies
    (for a ``varying`` series)."""
    table = raw.table(series.topic, series.instance)
    fields = series.field if isinstance(series.field, tuple) else (series.field,)
    if table is None or not len(table["timestamp"]) or any(f not in table for f in fields):
        return None
    values = [np.asarray(table[f], dtype=np.float64) for f in fields]
    value = np.sqrt(sum(v * v for v in values)) if isinstance(series.field, tuple) else values[0]
    if series.varying and np.all(value == value[0]):
        return None
    return table["timestamp"], value * series.scale


def source_name(series: Series) -> str:
    """The name of a series' source in the book (``topic/instance/field``)."""
    field = "|".join(series.field) if isinstance(series.field, tuple) else series.field
    return f"{series.topic}/{series.instance}/{field}*{series.scale:g}"


def draw_series(s, raw: RawTopics, t0_us: int, section: SeriesSection) -> None:
    """Place a section: its heading, then its chart or its one-line reason.

    ``s`` is the page's section list (:class:`flightlab.report.single._Sections`).
    """
    s.heading(section.title, section.key)
    panels = []
    for panel in section.panels:
        lines = []
        for series in panel.series:
            found = series_values(raw, series)
            if found is None:
                continue
            source = store(s.book, source_name(series), seconds(found[0], t0_us), {"v": found[1]})
            color, dash = group_style(len(lines))
            lines.append(Line(source, "t", "v", series.label, color, dash, kind=panel.kind))
        if lines:
            panels.append(Panel(panel.ylabel, lines))
    if not panels:
        s.missing(section.absent)
        return
    s.chart(Chart(section.key, panels, panel_height=section.panel_height), section.title, section.caption)
