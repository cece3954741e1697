"""One self-contained HTML page: its Content-Security-Policy, style, figures and scripts.

Static pages carry no script at all. Interactive pages inline BokehJS and one script that
builds their figures; the policy allows exactly those scripts, by SHA-256 hash, and nothing
may be fetched from anywhere.
"""
from __future__ import annotations

import base64
import hashlib
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from datetime import datetime, timezone
from html import escape

import flightlab
from flightlab.report.charts import Book, Chart

BASE_CSP = "default-src 'none'; img-src data:; style-src 'unsafe-inline'; base-uri 'none'; form-action 'none'"
"""Nothing may load from anywhere; inline styles (the page's own, and those BokehJS inserts)."""

CSS = """
body { font-family: "DejaVu Sans", Arial, sans-serif; color: #222; margin: 0 auto; max-width: 66rem;
       padding: 1rem 1.5rem 3rem; line-height: 1.45; font-size: 15px; }
h1 { font-size: 1.6rem; margin-bottom: 0.2rem; } h2 { font-size: 1.25rem; margin-top: 2.2rem;
  border-bottom: 1px solid #ccc; } h3 { font-size: 1.05rem; }
table { border-collapse: collapse; margin: 0.6rem 0; font-size: 0.86rem; }
th, td { border-bottom: 1px solid #ddd; padding: 0.25rem 0.6rem; text-align: right; }
th:first-child, td:first-child { text-align: left; } th { background: #f3f3f3; }
td.pub { color: #777; } td.name, th.name { white-space: nowrap; text-align: left; } .note { color: #555; font-size: 0.88rem; }
figure { margin: 1.2rem 0; page-break-inside: avoid; } figure svg { width: 100%; height: auto; }
figcaption { font-size: 0.88rem; color: #333; } code { font-size: 0.85rem; word-break: break-all; }
.scroll { overflow-x: auto; } .chart { min-height: 120px; }
@media print { body { max-width: none; font-size: 11pt; } h2 { page-break-after: avoid; } }
"""


def script_hash(source: str) -> str:
    """CSP source expression allowing one inline script: ``'sha256-<base64>'``."""
    digest = hashlib.sha256(source.encode("utf-8")).digest()
    return f"'sha256-{base64.b64encode(digest).decode()}'"


def csp(scripts: list[str]) -> str:
    """The page's policy: :data:`BASE_CSP`, plus exactly its inline scripts by hash."""
    if not scripts:
        return BASE_CSP
    return BASE_CSP + "; script-src " + " ".join(script_hash(s) for s in scripts)


@dataclass
class RenderedCharts:
    """Charts ready for a page: HTML per chart key, the inline scripts, and a data block."""

    bodies: dict[str, str]
    scripts: list[str] = field(default_factory=list)
    data: str = ""


def render_charts(charts: list[Chart], book: Book, interactive: bool,
                  progress: Callable[[int, int], None] | None = None) -> RenderedCharts:
    """Interactive (BokehJS, scripts and a JSON data block) or static (inline SVG, no script)."""
    if interactive:
        from flightlab.report import interactive as bokeh_charts

        return RenderedCharts(*bokeh_charts.render(charts, book))
    from flightlab.report.static import chart_svg

    out = {}
    for done, chart in enumerate(charts, start=1):
        out[chart.key] = chart_svg(chart, book)
        if progress:
            progress(done, len(charts))
    return RenderedCharts(out)


def figure_html(key: str, label: str, caption: str, body: str) -> str:
    """A figure with its caption (key, label and caption escaped)."""
    return (f"<figure id='{escape(key)}' class='figure'>{body}"
            f"<figcaption><b>{escape(label)}.</b> {escape(caption)}</figcaption></figure>")


def page(title: str, intro: str, sections: list[str], rendered: RenderedCharts) -> str:
    """The whole document: ``title`` is escaped here; ``intro`` and ``sections`` are HTML.

    The scripts come last, after the figures' placeholders and their data.
    """
    scripts = rendered.scripts
    return ("<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
            f"<meta http-equiv='Content-Security-Policy' content=\"{csp(scripts)}\">"
            "<meta name='viewport' content='width=device-width, initial-scale=1'>"
            f"<title>{escape(title)}</title><style>{CSS}</style></head><body>"
            f"<h1>{escape(title)}</h1>{intro}" + "".join(sections) + rendered.data
            + "".join(f"<script>{s}</script>" for s in scripts) + "</body></html>")


def provenance(command_line: str | None = None) -> dict[str, str]:
    """What every report states about how it was made: flightlab's version, the time [UTC] and the
    command line (default: this process's arguments)."""
    return {"flightlab_version": flightlab.__version__,
            "generated_utc": datetime.now(timezone.utc).isoformat(timespec="seconds"),
            "command_line": command_line if command_line is not None else " ".join(sys.argv)}


def provenance_html(made: dict, items: Sequence[str] = ()) -> str:
    """The provenance section: :func:`provenance`'s fields, then ``items`` (HTML, escaped already)."""
    lines = [f"flightlab {escape(made['flightlab_version'])}, generated {escape(made['generated_utc'])}",
             f"command: <code>{escape(made['command_line'])}</code>", *items]
    return "<h2>Provenance</h2><ul id='provenance'>" + "".join(f"<li>{li}</li>" for li in lines) + "</ul>"
