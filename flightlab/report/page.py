"""One self-contained HTML page: its Content-Security-Policy, style, figures and scripts.

Static pages carry no script at all. Interactive pages inline BokehJS and one script that
builds their figures; the policy allows exactly those scripts, by SHA-256 hash, and nothing
may be fetched from anywhere. A page of a site (:class:`Site`) loads the same scripts from one
shared file beside it instead (``script-src 'self'``), named by the hash of its content.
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
from flightlab.report.decimate import PLOT_COLUMNS, decimated_book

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
.scroll { overflow-x: auto; } .chart { min-height: 120px; } nav.site { font-size: 0.9rem; margin-top: 0.6rem; }
.glance { display: flex; flex-wrap: wrap; gap: 1rem; align-items: flex-start; }
.glance figure { flex: 1 1 34rem; min-width: 0; margin-top: 0; }
.glance table { flex: 0 1 25rem; margin-top: 0; font-size: 0.8rem; } .glance th { white-space: nowrap; }
.glance td, .glance th { padding: 0.2rem 0.4rem; } .glance td.test, .glance th.test { text-align: left; }
.outcome-supports { color: #2e7d32; } .outcome-contradicts { color: #c0392b; } .outcome-equivalent { color: #1f4e79; }
details summary { cursor: pointer; color: #333; margin: 0.4rem 0; } caption { text-align: left; font-weight: bold; }
@media print { body { max-width: none; font-size: 11pt; } h2 { page-break-after: avoid; } }
"""


def script_hash(source: str) -> str:
    """CSP source expression allowing one inline script: ``'sha256-<base64>'``."""
    digest = hashlib.sha256(source.encode("utf-8")).digest()
    return f"'sha256-{base64.b64encode(digest).decode()}'"


def csp(scripts: list[str], external: bool = False) -> str:
    """The page's policy: :data:`BASE_CSP`, plus exactly its inline scripts by hash, and with
    ``external`` the scripts of files beside the page (``'self'``)."""
    allowed = (["'self'"] if external else []) + [script_hash(s) for s in scripts]
    if not allowed:
        return BASE_CSP
    return BASE_CSP + "; script-src " + " ".join(allowed)


@dataclass(frozen=True)
class Site:
    """A page's place in a site of pages (``flightlab report DIR --pages``).

    Attributes
    ----------
    asset : str
        URL, relative to the page, of the shared script file (:func:`flightlab.report.interactive.write_asset`).
    links : tuple of (str, str)
        ``(href, text)`` of the links above the page's title (to the other pages of the site).
    columns : int
        Pixel columns every drawn line is reduced to (its min/max envelope,
        :func:`flightlab.report.decimate.decimated_book`), which bounds a page's size.
    """

    asset: str
    links: tuple[tuple[str, str], ...] = ()
    columns: int = PLOT_COLUMNS


@dataclass
class RenderedCharts:
    """Charts ready for a page: HTML per chart key, the inline scripts, a data block, and the URL
    of the script file that replaces the inline scripts on a site's page."""

    bodies: dict[str, str]
    scripts: list[str] = field(default_factory=list)
    data: str = ""
    asset: str | None = None


def render_charts(charts: list[Chart], book: Book, interactive: bool,
                  progress: Callable[[int, int], None] | None = None, site: Site | None = None) -> RenderedCharts:
    """Interactive (BokehJS, scripts and a JSON data block) or static (inline SVG, no script).

    On a ``site``'s page the interactive figures draw each line's min/max envelope of
    ``site.columns`` columns and load their scripts from ``site.asset``.
    """
    if interactive:
        from flightlab.report import interactive as bokeh_charts

        if site is None:
            return RenderedCharts(*bokeh_charts.render(charts, book))
        bodies, _, data = bokeh_charts.render(charts, decimated_book(book, charts, site.columns))
        return RenderedCharts(bodies, [], data, site.asset)
    from flightlab.report.svg import chart_svg

    drawn = decimated_book(book, charts, site.columns if site else PLOT_COLUMNS)
    out = {}
    for done, chart in enumerate(charts, start=1):
        out[chart.key] = chart_svg(chart, drawn)
        if progress:
            progress(done, len(charts))
    return RenderedCharts(out)


def figure_html(key: str, label: str, caption: str, body: str) -> str:
    """A figure with its caption (key, label and caption escaped)."""
    return (f"<figure id='{escape(key)}' class='figure'>{body}"
            f"<figcaption><b>{escape(label)}.</b> {escape(caption)}</figcaption></figure>")


def links_html(links: Sequence[tuple[str, str]]) -> str:
    """The site's links above a page's title (none: nothing)."""
    if not links:
        return ""
    return "<nav class='site'>" + " · ".join(f"<a href='{escape(href)}'>{escape(text)}</a>"
                                              for href, text in links) + "</nav>"


def page(title: str, intro: str, sections: list[str], rendered: RenderedCharts, site: Site | None = None) -> str:
    """The whole document: ``title`` is escaped here; ``intro`` and ``sections`` are HTML.

    The scripts come last, after the figures' placeholders and their data: the inline ones,
    then the script file of ``rendered.asset``. A ``site``'s links sit above the title.
    """
    scripts = rendered.scripts
    loaded = f"<script src='{escape(rendered.asset)}'></script>" if rendered.asset else ""
    return ("<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
            f"<meta http-equiv='Content-Security-Policy' content=\"{csp(scripts, bool(rendered.asset))}\">"
            "<meta name='viewport' content='width=device-width, initial-scale=1'>"
            f"<title>{escape(title)}</title><style>{CSS}</style></head><body>"
            + links_html(site.links if site else ()) + f"<h1>{escape(title)}</h1>{intro}" + "".join(sections)
            + rendered.data + "".join(f"<script>{s}</script>" for s in scripts) + loaded + "</body></html>")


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
