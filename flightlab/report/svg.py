"""A page's static figures: a :class:`~flightlab.report.charts.Chart` written straight to SVG.

A static page draws every chart of an interactive one (70 panels on a flight page). Building
matplotlib figures costs about 0.1 s a chart, most of it axes and tick objects, so this module
writes the SVG elements itself: the frames, nice ticks, grid, labels and legend, and each line as
one path in pixel coordinates. A page's charts take milliseconds each. Text stays text (the
browser's fonts draw it). :mod:`flightlab.report.static` draws the same charts with matplotlib
for files (``replay --plot``: PNG, PDF).

Lines are expected reduced to what a figure can show (:func:`flightlab.report.decimate.decimated_book`);
what remains is written as relative steps of 0.1 px, and consecutive points within the same half
pixel collapse into one.
"""
from __future__ import annotations

import base64
import functools
import hashlib
import io
import math
import re
from dataclasses import dataclass
from html import escape

import numpy as np

from flightlab.report.charts import Book, Chart, Line, Panel

WIDTH_PX = 768
MAP_WIDTH_PX = 576
"""Width of a figure and of an equal-aspect map [px] (8 and 6 in at 96 per inch)."""

MARGINS_PX = {"left": 82, "right": 16, "top": 10, "bottom": 46, "gap": 18, "title": 20, "legend_row": 17}
"""Margins [px]: room for the y tick labels and label, above the panels, for the x label; the gap
between stacked panels; and the height a panel title or a row of the legend adds."""

ROW_GAP = 0.35
"""Gap between panels side by side, as a fraction of a panel's width."""

ROW_HEIGHT = 1.3
"""Height of a row of panels, as a multiple of the chart's panel height."""

FONT_PX = {"tick": 10.5, "label": 12.0, "legend": 10.5}
CHAR_EM = 0.6
"""Font sizes [px], and the mean advance of a DejaVu Sans character [em] used to lay out text."""

LEGEND_COLUMNS = 3
GRID_COLOR = "#d0d0d0"
AXIS_COLOR = "#333333"
DASHES = {"solid": None, "dashed": (5.0, 2.5), "dotted": (1.0, 1.6), "dashdot": (6.0, 2.0, 1.5, 2.0)}
"""Dash patterns of the chart dash names, in multiples of the line width."""

MARKER_RADIUS_PX = {"circle": 3.0, "diamond": 4.5}
DATA_MARGIN = 0.05
"""Room left beyond the data on each side of an axis, as a fraction of its span."""

NICE_STEPS = (1.0, 2.0, 2.5, 5.0, 10.0)
TICK_SPACING_PX = {"x": 60, "y": 28}
"""Tick steps are these multiples of a power of ten, at least this far apart [px]."""

Z_ORDER = {"image": 0, "patch": 0, "step": 1, "line": 1, "points": 4}

DOT = "h0"
"""The path data of a lone point of a line (a step of length zero)."""

UNSAFE_IN_ID = re.compile(r"[^A-Za-z0-9_-]")
"""Characters a clip path's id leaves out, so that ``url(#...)`` can name it."""


@dataclass
class Frame:
    """A panel's plotting box [px] and the data ranges it maps."""

    left: float
    top: float
    width: float
    height: float
    x: tuple[float, float]
    y: tuple[float, float]

    def px(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Data to pixel coordinates (y grows downwards)."""
        (x0, x1), (y0, y1) = self.x, self.y
        return (self.left + (np.asarray(x, float) - x0) * (self.width / (x1 - x0)),
                self.top + self.height - (np.asarray(y, float) - y0) * (self.height / (y1 - y0)))


def _number(v: float) -> str:
    """A coordinate to 0.1 px."""
    return f"{v:.1f}".rstrip("0").rstrip(".")


def nice_ticks(low: float, high: float, length_px: float, spacing_px: float) -> tuple[np.ndarray, float]:
    """Tick values of an axis at a nice step.

    Parameters
    ----------
    low, high : float
        The axis' view range (data units), ``low < high``.
    length_px : float
        The axis' length [px].
    spacing_px : float
        Least distance between ticks [px].

    Returns
    -------
    values : ndarray
        Every multiple of the step inside [low, high].
    step : float
        The smallest step of 1, 2, 2.5 or 5 times a power of ten whose ticks are at least
        ``spacing_px`` apart.
    """
    span = high - low
    wanted = max(span * spacing_px / max(length_px, 1.0), span * 1e-12, 1e-300)
    power = 10.0 ** math.floor(math.log10(wanted))
    step = next(s * power for s in NICE_STEPS if s * power >= wanted * (1 - 1e-9))
    first = math.ceil(low / step - 1e-9)
    values = (first + np.arange(int(math.floor(high / step + 1e-9)) - first + 1)) * step
    return values, step


def tick_labels(values: np.ndarray, step: float) -> list[str]:
    """Labels of ticks ``step`` apart (a :func:`nice_ticks` step), with a minus sign for negatives.

    Fixed-point with the decimals the step needs (2.5e-3: 4), or, for values of 1e12 and more
    or steps below 1e-6, as many significant digits as tell ticks one step apart.
    """
    exponent = math.floor(math.log10(step) + 1e-9)
    mantissa = step / 10.0 ** exponent
    biggest = float(np.max(np.abs(values))) if len(values) else 0.0
    if biggest >= 1e12 or step < 1e-6:
        digits = min(17, max(3, math.ceil(math.log10(max(biggest, step) / step)) + 2))
        texts = [f"{v:.{digits}g}" for v in values]
    else:
        decimals = max(0, -exponent + (1 if math.isclose(mantissa, 2.5) else 0))
        texts = [f"{0.0 if abs(v) < step * 1e-9 else v:.{decimals}f}" for v in values]
    return [t.replace("-", "\u2212") for t in texts]


def _span(values: list[np.ndarray]) -> tuple[float, float] | None:
    """The finite extent of some arrays (None: no finite value)."""
    finite = [v[np.isfinite(v)] for v in values]
    finite = [v for v in finite if len(v)]
    if not finite:
        return None
    return float(min(v.min() for v in finite)), float(max(v.max() for v in finite))


def _padded(span: tuple[float, float] | None, tight: bool = False) -> tuple[float, float]:
    """A view range around a data extent: the margin on both sides, a unit around one value."""
    if span is None:
        return 0.0, 1.0
    low, high = span
    if high - low <= 1e-12 * max(abs(low), abs(high), 1.0):
        pad = max(abs(low) * 0.05, 0.5)
        return low - pad, high + pad
    pad = 0.0 if tight else DATA_MARGIN * (high - low)
    return low - pad, high + pad


def _extent(book: Book, panel: Panel, axis: str) -> tuple[tuple[float, float] | None, bool]:
    """The data extent of a panel along an axis, and whether an image fixes it (no margin)."""
    images = [ln for ln in panel.lines if ln.kind == "image"]
    if images:
        edges = [book.image(ln)[1] for ln in images]
        side = slice(0, 2) if axis == "x" else slice(2, 4)
        return _span([np.asarray(e[side]) for e in edges]), True
    return _span([book.column(ln, axis) for ln in panel.lines]), False


def _ranges(chart: Chart, book: Book, frames: list[tuple[float, float, float, float]]) -> list[Frame]:
    """Each panel's frame with its data ranges: x shared down a column, fixed by category ticks."""
    shared = chart.layout == "column" and not chart.equal_aspect
    extents = [_extent(book, p, "x") for p in chart.panels]
    if shared:
        joint = _span([np.asarray(e) for e, _ in extents if e is not None])
        tight = any(t for _, t in extents)
        extents = [(joint, tight)] * len(extents)
    out = []
    for panel, (x_extent, x_tight), (left, top, width, height) in zip(chart.panels, extents, frames):
        x = _padded(x_extent, x_tight)
        if chart.xticks:
            ticks = [p for p, _ in chart.xticks]
            x = (min(x[0], min(ticks) - 0.5), max(x[1], max(ticks) + 0.5))
        if panel.yticks:
            ticks = [p for p, _ in panel.yticks]
            y = (min(ticks) - 0.5, max(ticks) + 0.5)
        else:
            y = _padded(*_extent(book, panel, "y"))
        if chart.equal_aspect:
            per_px = max((x[1] - x[0]) / width, (y[1] - y[0]) / height)
            cx, cy = (x[0] + x[1]) / 2, (y[0] + y[1]) / 2
            x = (cx - per_px * width / 2, cx + per_px * width / 2)
            y = (cy - per_px * height / 2, cy + per_px * height / 2)
        out.append(Frame(left, top, width, height, x, y))
    return out


def _text_px(text: str, size: float) -> float:
    """Estimated width of a line of text [px]."""
    return len(text) * size * CHAR_EM


def _legend(chart: Chart) -> dict[str, Line]:
    """The first line of each legend label, in order."""
    entries: dict[str, Line] = {}
    for line in (ln for p in chart.panels for ln in p.lines):
        if line.label and line.label not in entries:
            entries[line.label] = line
    return entries


def _layout(chart: Chart, legend_rows: int) -> tuple[float, float, list[tuple[float, float, float, float]]]:
    """The figure's width and height and each panel's box (left, top, width, height) [px]."""
    m = MARGINS_PX
    n = len(chart.panels)
    titled = any(p.title for p in chart.panels)
    longest = max((_text_px(label, FONT_PX["tick"]) for p in chart.panels for _, label in p.yticks or ()), default=0)
    left = max(m["left"], longest + 30)
    top = m["top"] + legend_rows * m["legend_row"] + (m["title"] if titled else 0)
    width = chart.width or (MAP_WIDTH_PX if chart.equal_aspect else WIDTH_PX)
    plot_width = width - left - m["right"]
    if chart.layout == "column":
        gap = m["gap"] + (m["title"] if titled else 0)
        height = top + n * chart.panel_height + (n - 1) * gap + m["bottom"]
        boxes = [(left, top + i * (chart.panel_height + gap), plot_width, chart.panel_height) for i in range(n)]
    else:
        each = plot_width / (n + (n - 1) * ROW_GAP)
        row_height = chart.panel_height * ROW_HEIGHT
        height = top + row_height + m["bottom"]
        boxes = [(left + i * each * (1 + ROW_GAP), top, each, row_height) for i in range(n)]
    return width, height, boxes


def _path_data(px: np.ndarray, py: np.ndarray, closed: bool = False) -> str:
    """SVG path data through pixel points: each piece an absolute move, then relative steps, all
    to 0.1 px (a step is the difference of rounded positions, so no rounding error adds up).

    A non-finite point breaks the path (each piece is closed with ``closed``). A point within
    the same half pixel as the one before is left out, except at the end of a piece. A piece of
    one point is a step of length zero (:data:`DOT`), which a round cap draws as a dot.
    """
    finite = np.isfinite(px) & np.isfinite(py)
    before = np.concatenate([[False], finite[:-1]])
    after = np.concatenate([finite[1:], [False]])
    q = np.rint(np.column_stack([px, py]) * 2)
    repeat = np.concatenate([[False], (q[1:] == q[:-1]).all(axis=1)]) & before & after
    keep = finite & ~repeat
    tenths = np.rint(np.column_stack([px[keep], py[keep]]) * 10).astype(np.int64)
    bounds = np.flatnonzero((finite & ~before)[keep]).tolist() + [len(tenths)]
    close = "Z" if closed else ""
    pieces = []
    for a, b in zip(bounds[:-1], bounds[1:]):
        if b - a > 1:
            steps = " ".join(map(str, (np.diff(tenths[a:b], axis=0).ravel() / 10).tolist()))
            steps = f"l{steps} ".replace(".0 ", " ").replace(" -", "-").strip()
        else:
            steps = "" if closed else DOT
        pieces.append(f"M{_number(tenths[a, 0] / 10)} {_number(tenths[a, 1] / 10)}{steps}{close}")
    return "".join(pieces)


def _stroke(line: Line) -> str:
    """Stroke attributes of a drawn line."""
    dash = DASHES[line.dash]
    pattern = f" stroke-dasharray='{','.join(_number(d * line.width) for d in dash)}'" if dash else ""
    return (f"fill='none' stroke='{escape(line.color)}' stroke-width='{_number(line.width)}'"
            f" stroke-linejoin='round'{pattern}")


def _markers(px: np.ndarray, py: np.ndarray, marker: str) -> str:
    """Path data of a marker at each finite point."""
    r = MARKER_RADIUS_PX[marker]
    finite = np.isfinite(px) & np.isfinite(py)
    if marker == "diamond":
        shape = f"m0 {-r:g}l{r:g} {r:g}l{-r:g} {r:g}l{-r:g} {-r:g}z"
    else:
        shape = f"m{-r:g} 0a{r:g} {r:g} 0 1 0 {2 * r:g} 0a{r:g} {r:g} 0 1 0 {-2 * r:g} 0"
    return "".join(f"M{_number(x)} {_number(y)}{shape}" for x, y in zip(px[finite].tolist(), py[finite].tolist()))


@functools.cache
def _viridis() -> np.ndarray:
    """(256, 4) RGBA of BokehJS's viridis palette, the interactive page's image colours."""
    from bokeh.palettes import Viridis256

    return np.array([[int(c[i:i + 2], 16) for i in (1, 3, 5)] + [255] for c in Viridis256], dtype=np.uint8)


def _image(book: Book, line: Line, frame: Frame) -> str:
    """An ``image`` line as an embedded PNG stretched over its cells, in BokehJS's viridis."""
    from PIL import Image

    grid, (x0, x1, y0, y1) = book.image(line)
    finite = np.isfinite(grid)
    low, high = (float(grid[finite].min()), float(grid[finite].max())) if finite.any() else (0.0, 1.0)
    palette = _viridis()
    index = np.clip(np.nan_to_num((grid - low) / ((high - low) or 1.0) * 255.0), 0, 255).astype(np.int64)
    rgba = palette[index]
    rgba[~finite] = 0
    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(rgba[::-1])).save(buf, format="PNG")
    (left, right), (bottom, top) = frame.px(np.array([x0, x1]), np.array([y0, y1]))
    data = base64.b64encode(buf.getvalue()).decode("ascii")
    return (f"<image x='{_number(left)}' y='{_number(top)}' width='{_number(right - left)}' "
            f"height='{_number(bottom - top)}' preserveAspectRatio='none' image-rendering='pixelated' "
            f"href='data:image/png;base64,{data}'/>")


def _line(book: Book, line: Line, frame: Frame) -> str:
    """One line of a panel as SVG elements."""
    ident = f" id='{escape(line.key)}'" if line.key else ""
    if line.kind == "image":
        return _image(book, line, frame).replace("<image", f"<image{ident}", 1)
    x, y = book.column(line, "x"), book.column(line, "y")
    if line.kind == "step" and len(x) > 1:
        x, y = np.repeat(x, 2)[1:], np.repeat(y, 2)[:-1]
    px, py = frame.px(x, y)
    if line.kind == "points":
        return f"<path{ident} d='{_markers(px, py, line.marker)}' fill='{escape(line.color)}'/>"
    if line.kind == "patch":
        return f"<path{ident} d='{_path_data(px, py, closed=True)}' fill='{escape(line.color)}'/>"
    d = _path_data(px, py)
    caps = " stroke-linecap='round'" if DOT in d else ""
    return f"<path{ident} d='{d}' {_stroke(line)}{caps}/>"


def _ticks(fixed: list[tuple[float, str]] | None, view: tuple[float, float], length_px: float,
           spacing_px: float) -> tuple[np.ndarray, list[str]]:
    """An axis' tick values and labels: the fixed (category) ones, else nice ticks of its view range."""
    if fixed:
        return np.array([p for p, _ in fixed], float), [label for _, label in fixed]
    values, step = nice_ticks(*view, length_px, spacing_px)
    return values, tick_labels(values, step)


def _axes(panel: Panel, frame: Frame, chart: Chart, xlabel: bool) -> list[str]:
    """A panel's grid, spines, ticks, tick labels, axis labels and title; the x tick labels and
    label only with ``xlabel`` (the last of panels stacked on one x axis)."""
    left, top, width, height = frame.left, frame.top, frame.width, frame.height
    bottom = top + height
    out = []
    xs, xtexts = _ticks(chart.xticks, frame.x, width, TICK_SPACING_PX["x"])
    ys, ytexts = _ticks(panel.yticks, frame.y, height, TICK_SPACING_PX["y"])
    px, py = frame.px(xs, ys)
    inside_x = (px >= left - 0.05) & (px <= left + width + 0.05)
    inside_y = (py >= top - 0.05) & (py <= bottom + 0.05)
    grid = "".join(f"M{_number(x)} {_number(top)}V{_number(bottom)}" for x in px[inside_x].tolist())
    grid += "".join(f"M{_number(left)} {_number(y)}H{_number(left + width)}" for y in py[inside_y].tolist())
    out.append(f"<path d='{grid}' stroke='{GRID_COLOR}' stroke-width='0.6' fill='none'/>")
    ticks = "".join(f"M{_number(x)} {_number(bottom)}v4" for x in px[inside_x].tolist())
    ticks += "".join(f"M{_number(left)} {_number(y)}h-4" for y in py[inside_y].tolist())
    out.append(f"<path d='M{_number(left)} {_number(top)}V{_number(bottom)}H{_number(left + width)}{ticks}' "
               f"stroke='{AXIS_COLOR}' stroke-width='1' fill='none'/>")
    size = FONT_PX["tick"]
    labels = [f"<text x='{_number(x)}' y='{_number(bottom + 6 + size)}' text-anchor='middle'>{escape(t)}</text>"
              for x, t, keep in zip(px.tolist(), xtexts, inside_x.tolist()) if keep and xlabel]
    labels += [f"<text x='{_number(left - 7)}' y='{_number(y + size * 0.35)}' text-anchor='end'>{escape(t)}</text>"
               for y, t, keep in zip(py.tolist(), ytexts, inside_y.tolist()) if keep]
    out.append(f"<g font-size='{size}' fill='{AXIS_COLOR}'>{''.join(labels)}</g>")
    size = FONT_PX["label"]
    widest = max((_text_px(t, FONT_PX["tick"]) for t, keep in zip(ytexts, inside_y.tolist()) if keep), default=0)
    label_x, middle = left - widest - 14, top + height / 2
    out.append(f"<text x='{_number(label_x)}' y='{_number(middle)}' font-size='{size}' text-anchor='middle' "
               f"transform='rotate(-90 {_number(label_x)} {_number(middle)})'>{escape(panel.ylabel)}</text>")
    if xlabel:
        out.append(f"<text x='{_number(left + width / 2)}' y='{_number(bottom + 20 + size)}' font-size='{size}' "
                   f"text-anchor='middle'>{escape(chart.xlabel)}</text>")
    if panel.title:
        out.append(f"<text x='{_number(left + width / 2)}' y='{_number(top - 6)}' font-size='{size}' "
                   f"text-anchor='middle'>{escape(panel.title)}</text>")
    return out


def _legend_svg(entries: dict[str, Line], width: float) -> list[str]:
    """The legend: rows of up to :data:`LEGEND_COLUMNS` entries, each row centred above the panels."""
    size, sample, space = FONT_PX["legend"], 30.0, 24.0
    labels = list(entries)
    out = []
    for row in range(0, len(labels), LEGEND_COLUMNS):
        chosen = labels[row:row + LEGEND_COLUMNS]
        widths = [sample + 6 + _text_px(label, size) for label in chosen]
        x = max((width - sum(widths) - space * (len(chosen) - 1)) / 2, 2.0)
        y = MARGINS_PX["top"] + (row // LEGEND_COLUMNS) * MARGINS_PX["legend_row"] + size * 0.6
        for label, entry_width in zip(chosen, widths):
            line = entries[label]
            if line.kind == "points":
                mark = _markers(np.array([x + sample / 2]), np.array([y]), line.marker)
                out.append(f"<path d='{mark}' fill='{escape(line.color)}'/>")
            elif line.kind in ("patch", "image"):
                out.append(f"<rect x='{_number(x)}' y='{_number(y - 4)}' width='{sample:g}' height='8' "
                           f"fill='{escape(line.color)}'/>")
            else:
                out.append(f"<path d='M{_number(x)} {_number(y)}h{sample:g}' {_stroke(line)}/>")
            out.append(f"<text x='{_number(x + sample + 6)}' y='{_number(y + size * 0.35)}' "
                       f"font-size='{size}'>{escape(label)}</text>")
            x += entry_width + space
    return out


def _clip_id(key: str, index: int) -> str:
    """The id of panel ``index``'s clip path: ``<key>-clip-<index>``, a key with characters an
    id reference cannot hold replaced by ``_`` and told apart by a digest of it."""
    safe = UNSAFE_IN_ID.sub("_", key)
    if safe != key:
        safe += "-" + hashlib.sha256(key.encode()).hexdigest()[:8]
    return f"{safe}-clip-{index}"


def chart_svg(chart: Chart, book: Book) -> str:
    """A chart as an inline ``<svg>`` element that scales to its container's width.

    Parameters
    ----------
    chart : Chart
        Its key names the ids inside the SVG (clip paths ``<key>-clip-<i>``, see
        :func:`_clip_id`); a line with a ``key`` is the element of that id.
    book : Book
        The columns the chart's lines draw (reduced to what a figure shows:
        :func:`flightlab.report.decimate.decimated_book`).

    Returns
    -------
    str
        The ``<svg>`` element (its user units are CSS pixels).
    """
    entries = _legend(chart)
    rows = math.ceil(len(entries) / LEGEND_COLUMNS)
    width, height, boxes = _layout(chart, rows)
    frames = _ranges(chart, book, boxes)
    body = _legend_svg(entries, width)
    for i, (panel, frame) in enumerate(zip(chart.panels, frames)):
        last = chart.layout != "column" or i == len(chart.panels) - 1
        body += _axes(panel, frame, chart, xlabel=last)
        clip = _clip_id(chart.key, i)
        lines = sorted(panel.lines, key=lambda ln: Z_ORDER[ln.kind] + (2 if ln.hover and ln.kind != "points" else 0))
        body.append(f"<clipPath id='{escape(clip)}'><rect x='{_number(frame.left)}' y='{_number(frame.top)}' "
                    f"width='{_number(frame.width)}' height='{_number(frame.height)}'/></clipPath>"
                    f"<g clip-path='url(#{escape(clip)})'>" + "".join(_line(book, ln, frame) for ln in lines) + "</g>")
    return (f"<svg xmlns='http://www.w3.org/2000/svg' viewBox='0 0 {_number(width)} {_number(height)}' "
            f"width='{_number(width)}' height='{_number(height)}' font-family='DejaVu Sans, Arial, sans-serif' "
            f"fill='#222'>" + "".join(body) + "</svg>")
