"""Interactive figures with BokehJS: zoom, pan, hover read-out, x-axes linked across the panels of
a figure, and legend entries that hide their series on click.

Python writes only data: each chart's description and the page's sources as one JSON block
(:func:`chart_data`). ``charts.js`` builds the figures from it with BokehJS's plotting API in the
browser, so a page of sixty panels costs milliseconds here rather than seconds of Bokeh model
building. Everything is inline; BokehJS needs no ``eval`` but inserts ``<style>`` elements.

The sources travel packed (:func:`pack_sources`): each long column quantised to at most 16 bits
over its own range, delta-coded, byte-shuffled and deflated: a quarter of their float32 size. The
quantisation step, 1/65534 of a column's range (:data:`~flightlab.report.charts.LINE_LEVELS`), is
below a pixel at any zoom up to 90x of a figure 700 pixels wide, and far below what the min/max
envelope of a decimated line resolves (:mod:`flightlab.report.decimate`); the hover read-out shows
the cursor's position, not a datum. The thin lines of other runs use fewer levels
(:data:`~flightlab.report.charts.SPREAD_LEVELS`).
"""
from __future__ import annotations

import base64
import hashlib
import json
import zlib
from dataclasses import asdict
from importlib import resources
from html import escape
from pathlib import Path

import numpy as np

from flightlab.atomic import write_atomic
from flightlab.report.charts import LINE_LEVELS, Book, Chart

LIBRARY_FILES = ("bokeh.min.js", "bokeh-api.min.js")
"""BokehJS core and its plotting API (no widgets, tables, WebGL or MathJax)."""


def library_scripts() -> list[str]:
    """The inline scripts every interactive page needs: BokehJS and the chart builder."""
    js = resources.files("bokeh").joinpath("server", "static", "js")
    sources = [js.joinpath(name).read_text(encoding="utf-8") for name in LIBRARY_FILES]
    return sources + [resources.files("flightlab.report").joinpath("charts.js").read_text(encoding="utf-8")]


DATA_ELEMENT = "flightlab-charts"
"""The id of the ``<script type='application/json'>`` element that holds a page's chart data."""

GAP = 0xFFFF
"""The 16-bit code of a missing value (NaN or infinite: a gap in the line); values use at most 0-65534."""

EXACT_UP_TO = 1024
"""Columns of at most this many values travel exactly (float32): markers, intervals, box plots
and short series, whose single values a reader compares. Longer ones are drawn lines, quantised."""


def _quantised(values: np.ndarray, levels: int) -> tuple[np.ndarray, float, float]:
    """Codes 0 to ``levels - 1`` of ``values`` (:data:`GAP` where not finite) and the ``(low, step)``
    that map a code back: low + code * step."""
    values = np.asarray(values, dtype=np.float64)
    finite = np.isfinite(values)
    codes = np.full(len(values), GAP, dtype=np.uint16)
    if not finite.any():
        return codes, 0.0, 0.0
    low, high = float(values[finite].min()), float(values[finite].max())
    step = (high - low) / (levels - 1)
    codes[finite] = np.rint((values[finite] - low) / step) if step > 0 else 0
    return codes, low, step


def pack_sources(sources: dict[str, dict[str, np.ndarray]], levels: dict[str, int] | None = None,
                 ) -> tuple[dict[str, dict[str, list]], int, str]:
    """The sources as the chart builder reads them.

    Parameters
    ----------
    sources : dict
        Columns by source name.
    levels : dict, optional
        Quantisation levels per source name, at most 65535 (default for every source:
        :data:`~flightlab.report.charts.LINE_LEVELS`).

    Returns
    -------
    layout : dict
        Per source and column ``[offset, count, low, step]``: a quantised column (:func:`_quantised`)
        at ``offset`` codes into the code section, or with ``step`` None an exact one at ``offset``
        values into the float32 section.
    codes : int
        Length of the code section [values].
    data : str
        Base64 of the deflated bytes: the code section (each column's codes as differences from
        the previous code, modulo 2**16, the first from 0; all the low bytes, then all the high
        bytes), then the float32 section (little-endian).
    """
    layout: dict[str, dict[str, list]] = {}
    deltas: list[np.ndarray] = []
    exact: list[np.ndarray] = []
    codes = values_exact = 0
    for name, columns in sources.items():
        layout[name] = {}
        for column, values in columns.items():
            if len(values) <= EXACT_UP_TO:
                layout[name][column] = [values_exact, len(values), 0.0, None]
                exact.append(np.asarray(values, dtype="<f4"))
                values_exact += len(values)
                continue
            quantised, low, step = _quantised(values, (levels or {}).get(name, LINE_LEVELS))
            deltas.append(np.diff(quantised, prepend=np.uint16(0)))  # uint16 arithmetic wraps modulo 2**16
            layout[name][column] = [codes, len(values), low, step]
            codes += len(values)
    packed = np.concatenate(deltas) if deltas else np.zeros(0, dtype=np.uint16)
    shuffled = np.concatenate([packed & 0xFF, packed >> 8]).astype(np.uint8).tobytes()
    floats = np.concatenate(exact).tobytes() if exact else b""
    return layout, codes, base64.b64encode(zlib.compress(shuffled + floats, 6)).decode("ascii")


def unpack_sources(layout: dict[str, dict[str, list]], codes: int, data: str) -> dict[str, dict[str, np.ndarray]]:
    """The columns of :func:`pack_sources` (float32; NaN in the gaps), as ``charts.js`` decodes them."""
    raw = zlib.decompress(base64.b64decode(data))
    shuffled = np.frombuffer(raw[:2 * codes], dtype=np.uint8)
    packed = shuffled[:codes].astype(np.uint16) | (shuffled[codes:].astype(np.uint16) << 8)
    floats = np.frombuffer(raw[2 * codes:], dtype="<f4")
    out: dict[str, dict[str, np.ndarray]] = {}
    for name, columns in layout.items():
        out[name] = {}
        for column, (offset, count, low, step) in columns.items():
            if step is None:
                out[name][column] = floats[offset:offset + count].astype(np.float32)
                continue
            quantised = np.cumsum(packed[offset:offset + count], dtype=np.uint16)
            out[name][column] = np.where(quantised == GAP, np.nan, low + quantised * step).astype(np.float32)
    return out


def chart_data(charts: list[Chart], book: Book) -> str:
    """The JSON block the chart builder reads (the charts, the sources' layout and their packed
    data), safe inside a ``<script>`` element."""
    drawn = book.used_by(charts)
    layout, codes, data = pack_sources(drawn.sources, drawn.levels)
    doc = {"charts": [asdict(c) for c in charts], "sources": layout, "codes": codes, "data": data}
    text = json.dumps(doc, separators=(",", ":"), allow_nan=False)
    return text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


def read_chart_data(html: str) -> tuple[list[dict], dict[str, dict[str, np.ndarray]]]:
    """The charts and the decoded sources of an interactive page's ``html``.

    Raises
    ------
    ValueError
        The page has no chart data.
    """
    opening = f"<script type='application/json' id='{DATA_ELEMENT}'>"
    if opening not in html:
        raise ValueError("the page has no chart data")
    doc = json.loads(html.split(opening, 1)[1].split("</script>", 1)[0])
    return doc["charts"], unpack_sources(doc["sources"], doc["codes"], doc["data"])


def render(charts: list[Chart], book: Book) -> tuple[dict[str, str], list[str], str]:
    """Placeholders per chart key, the inline scripts, and the data block to place before them."""
    divs = {c.key: f"<div class='chart' id='{escape(c.key)}-chart'></div>" for c in charts}
    data = f"<script type='application/json' id='{DATA_ELEMENT}'>{chart_data(charts, book)}</script>"
    return divs, library_scripts(), data


def asset_text() -> str:
    """The shared script file of a site's pages: :func:`library_scripts` in order, one file."""
    return "\n;\n".join(library_scripts())


def asset_name(text: str) -> str:
    """The script file's name, pinned by its content: ``flightlab-<first 16 hex of its SHA-256>.js``."""
    return f"flightlab-{hashlib.sha256(text.encode('utf-8')).hexdigest()[:16]}.js"


def write_asset(folder: Path) -> str:
    """Write the shared script file into ``folder`` unless it is there already; its file name.

    Raises
    ------
    OutputError
        The file system refused the write.
    """
    text = asset_text()
    name = asset_name(text)
    target = Path(folder) / name
    if not target.is_file():
        target.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(target, lambda p: p.write_text(text, encoding="utf-8"))
    return name
