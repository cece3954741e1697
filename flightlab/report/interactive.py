"""Interactive figures with BokehJS: zoom, pan, hover read-out, x-axes linked across the panels of
a figure, and legend entries that hide their series on click.

Python writes only data: each chart's description and the page's sources (float32, base64) as
one JSON block. ``charts.js`` builds the figures from it with BokehJS's plotting API in the
browser, so a page of sixty panels costs milliseconds here rather than seconds of Bokeh model
building. Everything is inline; BokehJS needs no ``eval`` but inserts ``<style>`` elements.
"""
from __future__ import annotations

import base64
import hashlib
import json
from dataclasses import asdict
from importlib import resources
from html import escape
from pathlib import Path

from flightlab.atomic import write_atomic
from flightlab.report.charts import Book, Chart

LIBRARY_FILES = ("bokeh.min.js", "bokeh-api.min.js")
"""BokehJS core and its plotting API (no widgets, tables, WebGL or MathJax)."""


def library_scripts() -> list[str]:
    """The inline scripts every interactive page needs: BokehJS and the chart builder."""
    js = resources.files("bokeh").joinpath("server", "static", "js")
    sources = [js.joinpath(name).read_text(encoding="utf-8") for name in LIBRARY_FILES]
    return sources + [resources.files("flightlab.report").joinpath("charts.js").read_text(encoding="utf-8")]


def _b64(values) -> str:
    return base64.b64encode(values.astype("<f4").tobytes()).decode("ascii")


def chart_data(charts: list[Chart], book: Book) -> str:
    """The JSON block the chart builder reads, safe inside a ``<script>`` element."""
    used = book.used_by(charts)
    doc = {"charts": [asdict(c) for c in charts],
           "sources": {name: {col: _b64(v) for col, v in cols.items()} for name, cols in used.sources.items()}}
    text = json.dumps(doc, separators=(",", ":"), allow_nan=False)
    return text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


def render(charts: list[Chart], book: Book) -> tuple[dict[str, str], list[str], str]:
    """Placeholders per chart key, the inline scripts, and the data block to place before them."""
    divs = {c.key: f"<div class='chart' id='{escape(c.key)}-chart'></div>" for c in charts}
    data = f"<script type='application/json' id='flightlab-charts'>{chart_data(charts, book)}</script>"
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
