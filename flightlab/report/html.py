"""The comparison report as one self-contained HTML page.

Every string that comes from a log (file names, labels, metadata, messages) is escaped.
"""
from __future__ import annotations

from collections.abc import Callable
from html import escape

import numpy as np

from flightlab.paper import PUBLISHED, TABLE_AXES
from flightlab.report.charts import Book
from flightlab.report.page import figure_html, page, provenance_html, render_charts


def fmt(value, digits=1) -> str:
    """A number for a table cell; an en dash where there is none."""
    return "–" if value is None or (isinstance(value, float) and not np.isfinite(value)) else f"{value:.{digits}f}"


def _table2_columns(t2) -> list[tuple[str, dict]]:
    """(column heading, row of values) per Table 2 row; rows labelled by state say it."""
    columns = []
    for record in t2.reset_index().to_dict(orient="records"):
        group = str(record["group"])
        state = record.get("state")
        heading = group if not state else f"{group} ({state})"
        columns.append((heading, {**record, "group": group}))
    return columns


def table2_html(analysis) -> str:
    """Table 2 as in the paper, with the published values beside it."""
    columns = _table2_columns(analysis.table2)
    head = "".join(f"<th>{escape(h)}</th>" + ("<th>published</th>" if r["group"] in PUBLISHED else "")
                   for h, r in columns)
    head += "".join(f"<th>σ {escape(h)}</th>" + ("<th>published</th>" if r["group"] in PUBLISHED else "")
                    for h, r in columns)
    rows = []
    for axis in TABLE_AXES:
        cells = []
        for _, r in columns:
            cells.append(f"<td>{fmt(r[f'iae_{axis}'])} ± {fmt(r[f'ci95_{axis}'])}</td>")
            if r["group"] in PUBLISHED:
                cells.append(f"<td class='pub'>{PUBLISHED[r['group']][f'iae_{axis}']:.2f}</td>")
        for _, r in columns:
            cells.append(f"<td>{fmt(r[f'sigma_{axis}'], 3)}</td>")
            if r["group"] in PUBLISHED:
                cells.append(f"<td class='pub'>{PUBLISHED[r['group']][f'sigma_{axis}']:.3f}</td>")
        rows.append(f"<tr><td>IAE {axis}</td>{''.join(cells)}</tr>")
    runs = ", ".join(f"{escape(h)}: {int(r['runs'])} runs" for h, r in columns)
    tests = ""
    if not analysis.tests.empty:
        items = "".join(f"<tr><td>IAE {escape(str(axis))}</td><td>{escape(str(row['groups']))}</td>"
                        f"<td>{row['welch_p']:.3g}</td><td>{row['mannwhitney_p']:.3g}</td></tr>"
                        for axis, row in analysis.tests.iterrows())
        tests = ("<h3>Statistical comparison</h3><table><tr><th>indicator</th><th>groups</th>"
                 f"<th>Welch t-test p</th><th>Mann-Whitney U p</th></tr>{items}</table>")
    return (f"<table id='table-2'><caption>Table 2. Comparison of IAE during the aerial mission ({runs})."
            f"</caption><tr><th>Indicator</th>{head}</tr>{''.join(rows)}</table>"
            "<p class='note'>IAE in the paper's convention: the sum of |e<sub>k</sub>| over the samples at "
            f"100 Hz (the integral of |e| dt in cm s), over {escape(analysis.window.describe())}; "
            "± is the 95 % confidence half-width of the mean across runs. σ is the standard deviation "
            "across runs of each run's mean absolute error [m] (the paper's \"standard deviation of the mean "
            "error\").</p>" + tests)


RUN_COLUMNS = [("iae_paper_x", "IAE x", 1), ("iae_paper_y", "IAE y", 1), ("iae_paper_z", "IAE z", 1),
               ("true_iae_paper_x", "true IAE x", 1), ("true_iae_paper_y", "true IAE y", 1),
               ("true_iae_paper_z", "true IAE z", 1), ("rmse_x", "RMSE x [m]", 3), ("max_z", "max |e z| [m]", 3),
               ("chattering_altitude", "chattering alt. [%/s]", 1), ("mean_pwm_pct", "mean PWM [%]", 1)]


def runs_html(runs) -> str:
    """Per-run table; the true-IAE note only where the table has true-IAE columns."""
    cols = [c for c in RUN_COLUMNS if c[0] in runs]
    head = "".join(f"<th>{label}</th>" for _, label, _ in cols)
    body = "".join(
        f"<tr><td class='name'>{escape(str(r['file']))}</td><td class='name'>{escape(str(r['group']))}</td>"
        + "".join(f"<td>{fmt(r[c], d)}</td>" for c, _, d in cols) + "</tr>"
        for _, r in runs.iterrows())
    note = ("<p class='note'>True IAE: against the simulator's noise-free state, where the log carries one.</p>"
            if any(c[0].startswith("true_") for c in cols) else "")
    return (f"<div class='scroll'><table id='runs'><tr><th class='name'>file</th><th class='name'>group</th>"
            f"{head}</tr>{body}</table></div>{note}")


def findings_html(findings: list[dict]) -> str:
    """The analysis' findings, one sentence each."""
    items = "".join(f"<li>{escape(str(f.get('text', '')))}</li>" for f in findings)
    return f"<h2>Findings</h2><ul id='findings'>{items}</ul>"


def comparison_page(data, book: Book, interactive: bool,
                    progress: Callable[[int, int], None] | None = None) -> str:
    """The whole comparison page."""
    a = data.analysis
    rendered = render_charts([s.chart for s in data.figures], book, interactive, progress)

    def fig(spec):
        return figure_html(spec.key, spec.label, spec.caption, rendered.bodies[spec.key])

    sections = [findings_html(a.findings)] if getattr(a, "findings", None) else []
    sections.append(f"<h2>Table 2</h2>{table2_html(a)}" if not a.table2.empty else
                    "<h2>Table 2</h2><p>No log could be analysed.</p>")
    paper = [s for s in data.figures if s.key.startswith("fig-")]
    for gi, group in enumerate(data.groups):
        first = 2 + 6 * gi
        figs = "".join(fig(s) for s in paper[6 * gi:6 * gi + 6])
        sections.append(f"<h2>Figures {first}-{first + 5}: {escape(group.label)} "
                        f"({len(group.runs)} runs)</h2>{figs}")
    extra = [s for s in data.figures if not s.key.startswith("fig-")]
    if extra:
        sections.append("<h2>Beyond the paper</h2>" + "".join(fig(s) for s in extra))
    if data.replays:
        rows = "".join(
            f"<tr><td class='name'>{escape(label)}</td><td class='name'>{escape(r['run'])}</td>"
            f"<td class='name'>{escape(r['controller'])}</td>"
            f"<td>{fmt(100 * r['summary'].get('within_0p1pct_all', np.nan), 2)}</td>"
            f"<td>{fmt(100 * r['summary'].get('within_1pct_all', np.nan), 2)}</td><td>{escape(r['note'])}</td></tr>"
            for label, r in data.replays.items())
        sections.append("<h2>Offline replay</h2><table id='replay'><tr><th>group</th><th>run</th>"
                        "<th>controller</th><th>PWM within 0.1 % [%]</th><th>within 1 % [%]</th><th>meaning</th>"
                        f"</tr>{rows}</table>")
    sections.append(f"<h2>Runs</h2>{runs_html(a.runs)}" if not a.runs.empty else "")
    skipped = "".join(f"<li><code>{escape(f)}</code>: {escape(r)}</li>" for f, r in a.skipped)
    sections.append(f"<h2>Skipped files</h2><ul id='skipped'>{skipped or '<li>none</li>'}</ul>")
    p = data.provenance
    files = "".join(f"<tr><td>{escape(str(r['file']))}</td><td><code>{escape(str(r['sha256']))}</code></td></tr>"
                    for _, r in a.runs.iterrows()) if not a.runs.empty else ""
    settings = "".join(f"<li>{escape(g)}: {escape('; '.join(v))}</li>" for g, v in p["settings"].items())
    sections.append(provenance_html(p, [
        f"folder: <code>{escape(p['folder'])}</code>",
        f"simulation settings and gain sets found in the logs: <ul>{settings or '<li>none</li>'}</ul>",
        f"MCAP channel mappings: {escape(', '.join(p['mappings'])) or 'none'}"])
        + f"<table><tr><th>file</th><th>sha256</th></tr>{files}</table>")
    intro = ("<p class='note'>Backstepping + terminal sliding mode vs PD, after “Backstepping and Robust Control "
             "for a Quadrotor in Outdoors Environments”. Controllers as corrected in flightlab's "
             "docs/paper-errata.md.</p>")
    return page(f"flightlab report: {p['folder']}", intro, sections, rendered)
