"""The comparison report as one self-contained HTML page.

Every string that comes from a log (file names, labels, metadata, messages) is escaped.
"""
from __future__ import annotations

from collections.abc import Callable
from html import escape

import numpy as np

from flightlab.analysis.analyse import CONTROLLER_COLUMNS, STATE_LABELS, controller_summary, crash_note
from flightlab.analysis.findings import table2_findings
from flightlab.paper import PUBLISHED, TABLE_AXES
from flightlab.report.charts import Book, forest_chart, forest_label
from flightlab.report.page import Site, figure_html, page, provenance_html, render_charts
from flightlab.report.power_section import power_html


def fmt(value, digits=1) -> str:
    """A number for a table cell; an en dash where there is none."""
    return "–" if value is None or (isinstance(value, float) and not np.isfinite(value)) else f"{value:.{digits}f}"


def _p(value) -> str:
    """A p-value for a table cell; an en dash where the test gives none."""
    return "–" if value is None or not np.isfinite(value) else f"{value:.3g}"


def _table2_state(t2, prefix: str, label: str) -> str:
    """Table 2 on one state: per group mean IAE ± 95 % CI and sigma, each beside the published value."""
    groups = [str(g) for g in t2.index]
    published = [g in PUBLISHED for g in groups]
    head = "".join(f"<th>{escape(g)}</th>" + ("<th>published</th>" if pub else "") for g, pub in zip(groups, published))
    head += "".join(f"<th>σ {escape(g)}</th>" + ("<th>published</th>" if pub else "")
                    for g, pub in zip(groups, published))
    rows = []
    for axis in TABLE_AXES:
        cells = []
        for g, pub in zip(groups, published):
            cells.append(f"<td>{fmt(t2.loc[g, f'{prefix}iae_{axis}'])} ± {fmt(t2.loc[g, f'{prefix}ci95_{axis}'])}</td>")
            if pub:
                cells.append(f"<td class='pub'>{PUBLISHED[g][f'iae_{axis}']:.2f}</td>")
        for g, pub in zip(groups, published):
            cells.append(f"<td>{fmt(t2.loc[g, f'{prefix}sigma_{axis}'], 3)}</td>")
            if pub:
                cells.append(f"<td class='pub'>{PUBLISHED[g][f'sigma_{axis}']:.3f}</td>")
        rows.append(f"<tr><td>IAE {axis}</td>{''.join(cells)}</tr>")
    runs = ", ".join(f"{escape(g)}: {int(t2.loc[g, 'runs'])} runs" for g in groups)
    key = "table-2" + (f"-{prefix.rstrip('_')}" if prefix else "")
    return (f"<table id='{key}' class='table-2' data-state='{escape(label.split()[0])}'><caption>Table 2, "
            f"{escape(label)}: IAE during the aerial mission ({runs}).</caption><tr><th>Indicator</th>{head}</tr>"
            f"{''.join(rows)}</table>")


def statistics_html(findings: list[dict]) -> str:
    """One row per finding: groups, metric, state, the test the finding rests on, p, Holm p, effect."""
    if not findings:
        return ""
    rows = []
    for f in findings:
        e = f["effect"]
        published = "–" if e["published"] is None else f"{e['published']:+.1f}"
        groups = " vs ".join(f["groups"]) + (f" [{f['scenario']}]" if f.get("scenario") else "")
        rows.append(f"<tr><td class='name'>{escape(groups)}</td><td>{escape(f['metric'])}</td>"
                    f"<td class='name'>{escape(f['state'])}</td><td class='name'>{escape(f['test'])}</td>"
                    f"<td>{_p(f['p'])}</td><td>{_p(f['p_holm'])}</td>"
                    f"<td>{fmt(e['estimate'])} ({fmt(e['ci'][0])} to {fmt(e['ci'][1])})</td>"
                    f"<td class='pub'>{published}</td><td class='name'>{escape(f['outcome'])}</td></tr>")
    pairing = sorted({f["pairing"] for f in findings if f.get("pairing")})
    return ("<h3>Statistical comparison</h3>" + "".join(f"<p class='note'>{escape(p)}</p>" for p in pairing)
            + "<table id='statistics'><tr><th class='name'>groups</th><th>indicator</th><th class='name'>state</th>"
            "<th class='name'>test</th><th>p</th><th>Holm p</th><th>effect [%] (95 % CI)</th><th>published [%]</th>"
            f"<th class='name'>outcome</th></tr>{''.join(rows)}</table>"
            "<p class='note'>Effect: 100 (first / second group - 1) of the geometric mean IAE, or of sigma; "
            "Holm p over the IAE tests of all axes and states. These are the tests the findings rest on.</p>")


def table2_html(analysis) -> str:
    """Table 2 per state (estimated, and true for simulated logs), with the published values beside
    each, and the statistics of the findings."""
    t2 = analysis.table2
    tables = "".join(_table2_state(t2, prefix, label) for prefix, label in STATE_LABELS.items()
                     if f"{prefix}iae_x" in t2)
    crashes = crash_note(t2)
    tables += f"<p class='note'>{escape(crashes)}</p>" if crashes else ""
    return (tables + "<p class='note'>IAE in the paper's convention: the sum of |e<sub>k</sub>| over the samples at "
            f"100 Hz (the integral of |e| dt in cm s), over {escape(analysis.window.describe())}; "
            "± is the 95 % confidence half-width of the mean across runs. σ is the standard deviation "
            "across runs of each run's mean absolute error [m] (the paper's \"standard deviation of the mean "
            "error\"). Published values (grey) are the paper's, measured on its estimated state.</p>"
            + statistics_html(table2_findings(getattr(analysis, "findings", []) or [])))


RUN_COLUMNS = [("iae_paper_x", "IAE x", 1), ("iae_paper_y", "IAE y", 1), ("iae_paper_z", "IAE z", 1),
               ("true_iae_paper_x", "true IAE x", 1), ("true_iae_paper_y", "true IAE y", 1),
               ("true_iae_paper_z", "true IAE z", 1), ("rmse_x", "RMSE x [m]", 3), ("max_z", "max |e z| [m]", 3),
               ("chattering_altitude", "chattering alt. [%/s]", 1), ("chatter_motors", "motor power 10-50 Hz [%²]", 4),
               ("mean_pwm_pct", "mean PWM [%]", 1), ("crashed_at", "crashed at [s]", 2)]


def controller_html(analysis) -> str:
    """What the controllers did: chattering power per group and the sliding-mode regime ("" without
    those metrics)."""
    from flightlab.analysis.control_metrics import CHATTER_BAND_HZ

    summary = controller_summary(analysis.runs)
    if summary.empty:
        return ""
    shown = [(c, h, f) for c, h, f in CONTROLLER_COLUMNS if c in summary]
    head = "".join(f"<th>{escape(h)}</th>" for _, h, _ in shown)
    body = "".join(f"<tr><td class='name'>{escape(str(g))}</td>"
                   + "".join(f"<td>{'–' if not np.isfinite(row[c]) else escape(f.format(row[c]))}</td>"
                             for c, _, f in shown) + "</tr>" for g, row in summary.iterrows())
    regimes = "".join(f"<li>{escape(f['text'])}</li>" for f in getattr(analysis, "findings", []) or []
                      if f.get("kind") in ("regime", "chattering"))
    return (f"<h2>What the controllers did</h2><table id='controller-metrics'><tr><th class='name'>group</th>"
            f"{head}</tr>{body}</table><p class='note'>Mean over runs. Chattering: power of each motor command "
            f"(percent of the 1000-2000 us range) in {CHATTER_BAND_HZ[0]:g}-{CHATTER_BAND_HZ[1]:g} Hz of its power "
            "spectral density (Hann-windowed segments), mean of the four motors [%<sup>2</sup>]. |S| &gt; Phi: share of samples where the "
            "sliding variable, replayed from the logged states with the log's gains, lies outside the boundary "
            "layer (where sign(S) acts); S sign changes per second.</p>"
            + (f"<ul id='regime'>{regimes}</ul>" if regimes else ""))


def runs_html(runs) -> str:
    """Per-run table; the true-IAE note only where the table has true-IAE columns."""
    cols = [c for c in RUN_COLUMNS if c[0] in runs and runs[c[0]].notna().any()]
    head = "".join(f"<th>{label}</th>" for _, label, _ in cols)
    body = "".join(
        f"<tr><td class='name'>{escape(str(r['file']))}</td><td class='name'>{escape(str(r['group']))}</td>"
        + "".join(f"<td>{fmt(r[c], d)}</td>" for c, _, d in cols) + "</tr>"
        for _, r in runs.iterrows())
    note = ("<p class='note'>True IAE: against the simulator's noise-free state, where the log carries one.</p>"
            if any(c[0].startswith("true_") for c in cols) else "")
    return (f"<div class='scroll'><table id='runs'><tr><th class='name'>file</th><th class='name'>group</th>"
            f"{head}</tr>{body}</table></div>{note}")


def verdicts_html(findings: list[dict]) -> str:
    """The findings at a glance: row, outcome, effect and the test, one line each."""
    pairs = len({tuple(f["groups"]) for f in findings})
    rows = "".join(
        f"<tr><td class='name'>{escape(forest_label(f, pairs))}</td>"
        f"<td class='name outcome-{escape(f['outcome'])}'>{escape(f['outcome'])}</td>"
        f"<td>{fmt(f['effect']['estimate'])}</td><td class='test'>{escape(f['test'])}</td></tr>" for f in findings)
    return ("<table id='verdicts'><tr><th class='name'>finding</th><th class='name'>verdict</th>"
            f"<th>effect [%]</th><th class='test'>test</th></tr>{rows}</table>")


def findings_html(findings: list[dict], forest: str) -> str:
    """The findings first as a picture (the forest plot, HTML ``forest``) with the verdict table beside
    it, and the full sentences folded below."""
    items = "".join(f"<li>{escape(str(f.get('text', '')))}</li>" for f in findings)
    low, high = findings[0]["effect"]["equivalence"]
    caption = ("Each finding's effect with its 95 % CI (coloured by verdict), its estimate (dot), the paper's "
               f"effect where it has one (diamond) and the equivalence band of the equivalence tests (shaded, "
               f"{low:+.1f} to {high:+.1f} %: a ratio within 1 / 1.05 to 1.05).")
    return ("<h2>Findings</h2><div class='glance'>" + figure_html("forest", "Findings", caption, forest)
            + verdicts_html(findings) + "</div>"
            f"<details id='findings-text'><summary>The findings in full ({len(findings)})</summary>"
            f"<ul id='findings'>{items}</ul></details>")


def with_forest(charts: list, book: Book, findings: list[dict]) -> list:
    """``charts`` with the forest plot of ``findings`` first, where there are findings."""
    return ([forest_chart("forest", book, findings)] if findings else []) + list(charts)


def comparison_page(data, book: Book, interactive: bool,
                    progress: Callable[[int, int], None] | None = None, site: Site | None = None) -> str:
    """The whole comparison page (``site``: its place in a site of pages)."""
    a = data.analysis
    findings = table2_findings(getattr(a, "findings", None) or [])
    rendered = render_charts(with_forest([s.chart for s in data.figures], book, findings), book, interactive,
                             progress, site)

    def fig(spec):
        return figure_html(spec.key, spec.label, spec.caption, rendered.bodies[spec.key])

    sections = [findings_html(findings, rendered.bodies["forest"])] if findings else []
    sections.append(f"<h2>Table 2</h2>{table2_html(a)}" if not a.table2.empty else
                    "<h2>Table 2</h2><p>No log could be analysed.</p>")
    sections.append(power_html(a.runs))
    paper = [s for s in data.figures if s.key.startswith("fig-")]
    for gi, group in enumerate(data.groups):
        first = 2 + 6 * gi
        figs = "".join(fig(s) for s in paper[6 * gi:6 * gi + 6])
        sections.append(f"<h2>Figures {first}-{first + 5}: {escape(group.label)} "
                        f"({len(group.runs)} runs)</h2>{figs}")
    sections.append(controller_html(a))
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
    return page(f"flightlab report: {p['folder']}", intro, sections, rendered, site)
