"""The report as one self-contained HTML page: inline SVG figures, no scripts, no requests.

Every string that comes from a log (file names, labels, metadata, messages) is escaped.
"""
from __future__ import annotations

from html import escape

import numpy as np

from flightlab.analysis.compare import PUBLISHED, TABLE_AXES

CSP = "default-src 'none'; img-src data:; style-src 'unsafe-inline'; base-uri 'none'; form-action 'none'"
"""Content-Security-Policy: nothing may load from anywhere, and no script may run."""

CSS = """
body { font-family: "DejaVu Sans", Arial, sans-serif; color: #222; margin: 0 auto; max-width: 62rem;
       padding: 1rem 1.5rem 3rem; line-height: 1.45; font-size: 15px; }
h1 { font-size: 1.6rem; margin-bottom: 0.2rem; } h2 { font-size: 1.25rem; margin-top: 2.2rem;
  border-bottom: 1px solid #ccc; } h3 { font-size: 1.05rem; }
table { border-collapse: collapse; margin: 0.6rem 0; font-size: 0.86rem; }
th, td { border-bottom: 1px solid #ddd; padding: 0.25rem 0.6rem; text-align: right; }
th:first-child, td:first-child { text-align: left; } th { background: #f3f3f3; }
td.pub { color: #777; } .note { color: #555; font-size: 0.88rem; }
figure { margin: 1.2rem 0; page-break-inside: avoid; } figure svg { width: 100%; height: auto; }
figcaption { font-size: 0.88rem; color: #333; } code { font-size: 0.85rem; word-break: break-all; }
.scroll { overflow-x: auto; }
@media print { body { max-width: none; font-size: 11pt; } h2 { page-break-after: avoid; } }
"""


def _f(value, digits=1) -> str:
    return "–" if value is None or (isinstance(value, float) and not np.isfinite(value)) else f"{value:.{digits}f}"


def table2_html(data) -> str:
    """Table 2 as in the paper, with the published values beside it."""
    t2 = data.analysis.table2
    groups = list(t2.index)
    head = "".join(f"<th>{escape(g)}</th><th>published</th>" if g in PUBLISHED else f"<th>{escape(g)}</th>"
                   for g in groups)
    head += "".join(f"<th>σ {escape(g)}</th>" + ("<th>published</th>" if g in PUBLISHED else "") for g in groups)
    rows = []
    for axis in TABLE_AXES:
        cells = []
        for g in groups:
            cells.append(f"<td>{_f(t2.loc[g, f'iae_{axis}'])} ± {_f(t2.loc[g, f'ci95_{axis}'])}</td>")
            if g in PUBLISHED:
                cells.append(f"<td class='pub'>{PUBLISHED[g][f'iae_{axis}']:.2f}</td>")
        for g in groups:
            cells.append(f"<td>{_f(t2.loc[g, f'sigma_{axis}'], 3)}</td>")
            if g in PUBLISHED:
                cells.append(f"<td class='pub'>{PUBLISHED[g][f'sigma_{axis}']:.3f}</td>")
        rows.append(f"<tr><td>IAE {axis}</td>{''.join(cells)}</tr>")
    runs = ", ".join(f"{escape(g)}: {int(t2.loc[g, 'runs'])} runs" for g in groups)
    tests = ""
    if not data.analysis.tests.empty:
        items = "".join(f"<tr><td>IAE {escape(str(axis))}</td><td>{escape(row['groups'])}</td>"
                        f"<td>{row['welch_p']:.3g}</td><td>{row['mannwhitney_p']:.3g}</td></tr>"
                        for axis, row in data.analysis.tests.iterrows())
        tests = ("<h3>Statistical comparison</h3><table><tr><th>indicator</th><th>groups</th>"
                 f"<th>Welch t-test p</th><th>Mann-Whitney U p</th></tr>{items}</table>")
    return (f"<table id='table-2'><caption>Table 2. Comparison of IAE during the aerial mission ({runs})."
            f"</caption><tr><th>Indicator</th>{head}</tr>{''.join(rows)}</table>"
            "<p class='note'>IAE in the paper's convention: the sum of |e<sub>k</sub>| over the samples at "
            f"100 Hz (the integral of |e| dt in cm s), over {escape(data.analysis.window.describe())}; "
            "± is the 95 % confidence half-width of the mean across runs. σ is the standard deviation "
            "across runs of each run's mean absolute error [m] (the paper's \"standard deviation of the mean "
            "error\").</p>" + tests)


def runs_html(data) -> str:
    """Per-run table."""
    runs = data.analysis.runs
    cols = [("iae_paper_x", "IAE x", 1), ("iae_paper_y", "IAE y", 1), ("iae_paper_z", "IAE z", 1),
            ("true_iae_paper_x", "true IAE x", 1), ("true_iae_paper_y", "true IAE y", 1),
            ("true_iae_paper_z", "true IAE z", 1), ("rmse_x", "RMSE x [m]", 3), ("max_z", "max |e z| [m]", 3),
            ("chattering_altitude", "chattering alt. [%/s]", 1), ("mean_pwm_pct", "mean PWM [%]", 1)]
    cols = [c for c in cols if c[0] in runs]
    head = "".join(f"<th>{label}</th>" for _, label, _ in cols)
    body = "".join(
        f"<tr><td>{escape(str(r['file']))}</td><td>{escape(str(r['group']))}</td>"
        + "".join(f"<td>{_f(r[c], d)}</td>" for c, _, d in cols) + "</tr>"
        for _, r in runs.iterrows())
    return (f"<div class='scroll'><table id='runs'><tr><th>file</th><th>group</th>{head}</tr>{body}</table></div>"
            "<p class='note'>True IAE: against the simulator's noise-free state, where the log carries one.</p>")


def figure_html(spec, svg: str) -> str:
    return (f"<figure id='{escape(spec.key)}' class='figure'>{svg}"
            f"<figcaption><b>{escape(spec.label)}.</b> {escape(spec.caption)}</figcaption></figure>")


def render_html(data) -> str:
    """The whole page."""
    a = data.analysis
    sections = [f"<h2>Table 2</h2>{table2_html(data)}" if not a.table2.empty else
                "<h2>Table 2</h2><p>No log could be analysed.</p>"]
    paper = [s for s in data.figures if s.key.startswith("fig-")]
    for gi, group in enumerate(data.groups):
        first = 2 + 6 * gi
        figs = "".join(figure_html(s, data.svgs[s.key]) for s in paper[6 * gi:6 * gi + 6])
        sections.append(f"<h2>Figures {first}-{first + 5}: {escape(group.label)} "
                        f"({len(group.runs)} runs)</h2>{figs}")
    extra = [s for s in data.figures if not s.key.startswith("fig-")]
    if extra:
        sections.append("<h2>Beyond the paper</h2>" + "".join(figure_html(s, data.svgs[s.key]) for s in extra))
    if data.replays:
        rows = "".join(
            f"<tr><td>{escape(label)}</td><td>{escape(r['run'])}</td><td>{escape(r['controller'])}</td>"
            f"<td>{_f(100 * r['summary'].get('within_0p1pct_all', np.nan), 2)}</td>"
            f"<td>{_f(100 * r['summary'].get('within_1pct_all', np.nan), 2)}</td><td>{escape(r['note'])}</td></tr>"
            for label, r in data.replays.items())
        sections.append("<h2>Offline replay</h2><table id='replay'><tr><th>group</th><th>run</th>"
                        "<th>controller</th><th>PWM within 0.1 % [%]</th><th>within 1 % [%]</th><th>meaning</th>"
                        f"</tr>{rows}</table>")
    sections.append(f"<h2>Runs</h2>{runs_html(data)}" if not a.runs.empty else "")
    skipped = "".join(f"<li><code>{escape(f)}</code>: {escape(r)}</li>" for f, r in a.skipped)
    sections.append(f"<h2>Skipped files</h2><ul id='skipped'>{skipped or '<li>none</li>'}</ul>")
    p = data.provenance
    files = "".join(f"<tr><td>{escape(str(r['file']))}</td><td><code>{escape(str(r['sha256']))}</code></td></tr>"
                    for _, r in a.runs.iterrows()) if not a.runs.empty else ""
    settings = "".join(f"<li>{escape(g)}: {escape('; '.join(v))}</li>" for g, v in p["settings"].items())
    sections.append(
        "<h2>Provenance</h2><ul id='provenance'>"
        f"<li>flightlab {escape(p['flightlab_version'])}, generated {escape(p['generated_utc'])}</li>"
        f"<li>command: <code>{escape(p['command_line'])}</code></li>"
        f"<li>folder: <code>{escape(p['folder'])}</code></li>"
        f"<li>simulation settings and gain sets found in the logs: <ul>{settings or '<li>none</li>'}</ul></li>"
        f"<li>MCAP channel mappings: {escape(', '.join(p['mappings'])) or 'none'}</li>"
        f"</ul><table><tr><th>file</th><th>sha256</th></tr>{files}</table>")
    title = f"flightlab report: {escape(p['folder'])}"
    return (
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
        f"<meta http-equiv='Content-Security-Policy' content=\"{CSP}\">"
        "<meta name='viewport' content='width=device-width, initial-scale=1'>"
        f"<title>{title}</title><style>{CSS}</style></head><body>"
        f"<h1>{title}</h1><p class='note'>Backstepping + terminal sliding mode vs PD, after "
        "“Backstepping and Robust Control for a Quadrotor in Outdoors Environments”. Controllers as "
        "corrected in flightlab's docs/paper-errata.md.</p>"
        + "".join(sections) + "</body></html>")
