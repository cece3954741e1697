"""The fleet report: per-group quantile bands and distributions, Table 2, a paged run table.

For many runs (more than :data:`FLEET_THRESHOLD` by default, or ``--mode fleet``) the
comparison report's one line per run neither reads nor fits: this page draws, per group and
tracked quantity, the median across runs with its 25-75 % and 5-95 % bands over time, the
distribution of each run's IAE per axis, and the run table in pages of :data:`RUN_PAGE` rows
(HTML ``<details>``, no script). The flights are reduced on the workers
(:mod:`flightlab.report.fleet`); this process holds rows and bounded per-group samples only.
"""
from __future__ import annotations

from collections.abc import Callable
from html import escape
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from flightlab.analysis.analyse import Analysis, analyse, require_runs
from flightlab.analysis.task import TaskSettings, settings_and_engine
from flightlab.atomic import write_atomic
from flightlab.engine import Engine
from flightlab.registry import ordered
from flightlab.report.charts import REFERENCE_STYLE, SPREAD_COLOR, Book, Chart, Line, Panel, group_style
from flightlab.report.fleet import QUANTILES, FleetBands, fleet_columns
from flightlab.analysis.findings import table2_findings
from flightlab.report.html import RUN_COLUMNS, findings_html, fmt, table2_html, with_forest
from flightlab.report.page import Site, figure_html, page, provenance, provenance_html, render_charts
from flightlab.report.power_section import power_html
from flightlab.sources import Listing

FLEET_THRESHOLD = 100
"""``--mode auto`` writes the fleet report above this many logs, the comparison report up to it."""

RUN_PAGE = 100
"""Rows per page of the run table."""

HISTOGRAM_BINS = 30

FAMILIES = {
    "errors": [("e_x", None, "x error [m]"), ("e_y", None, "y error [m]"), ("e_z", None, "z error [m]")],
    "positions": [("x", "x_ref", "x [m]"), ("y", "y_ref", "y [m]"), ("z", "z_ref", "z [m]")],
    "attitude": [("roll_deg", None, "roll [deg]"), ("pitch_deg", None, "pitch [deg]"), ("yaw_deg", None, "yaw [deg]")],
    "controls": [("pct_altitude", None, "altitude [%]"), ("pct_pitch", None, "pitch [%]"),
                 ("pct_yaw", None, "yaw [%]"), ("pct_roll", None, "roll [%]")],
}
"""Band figures per group: the quantity, its reference (median drawn dotted) and the y label."""

DISTRIBUTED = (("iae_paper_x", "IAE x [cm s]"), ("iae_paper_y", "IAE y [cm s]"), ("iae_paper_z", "IAE z [cm s]"),
               ("mean_pwm_pct", "mean PWM [%]"))
"""Per-run metrics whose distribution per group is drawn."""


def band_chart(key: str, source: str, family: str, color: str) -> Chart:
    """One group's bands over time: median bold, 25-75 % and 5-95 % thinner, reference dotted."""
    panels = []
    for col, ref, ylabel in FAMILIES[family]:
        lines = [Line(source, "t", f"q5_{col}", "5-95 %", SPREAD_COLOR, "solid", 0.8, hover=False),
                 Line(source, "t", f"q95_{col}", "5-95 %", SPREAD_COLOR, "solid", 0.8, hover=False),
                 Line(source, "t", f"q25_{col}", "25-75 %", color, "dashed", 0.9),
                 Line(source, "t", f"q75_{col}", "25-75 %", color, "dashed", 0.9),
                 Line(source, "t", f"q50_{col}", "median", color, "solid", 1.4)]
        if ref:
            lines.append(Line(source, "t", f"q50_{ref}", "reference (median)", *REFERENCE_STYLE, 1.0))
        panels.append(Panel(ylabel, lines))
    return Chart(key, panels)


def _finite(runs: pd.DataFrame, column: str) -> np.ndarray:
    """The finite values of a metric column (none if the column is absent)."""
    if column not in runs:
        return np.empty(0)
    values = runs[column].to_numpy(dtype=np.float64)
    return values[np.isfinite(values)]


def distribution_chart(book: Book, runs: pd.DataFrame, labels: list[str]) -> Chart:
    """Histogram of each :data:`DISTRIBUTED` metric per group (runs per bin), on shared bins."""
    panels = []
    for column, label in DISTRIBUTED:
        finite = _finite(runs, column)
        if not len(finite):
            continue
        edges = np.histogram_bin_edges(finite, bins=HISTOGRAM_BINS)
        lines = []
        for gi, group in enumerate(labels):
            mine = runs.loc[runs.group == group, column].to_numpy(dtype=np.float64)
            counts, _ = np.histogram(mine[np.isfinite(mine)], bins=edges)
            name = book.add(f"hist/{column}/{group}", {"x": edges, "y": np.append(counts, counts[-1])})
            lines.append(Line(name, "x", "y", group, *group_style(gi), 1.4, kind="step"))
        panels.append(Panel("runs", lines, title=label))
    return Chart("distributions", panels, xlabel="value", layout="row", panel_height=200)


def summary_html(runs: pd.DataFrame, labels: list[str]) -> str:
    """Per group and metric: runs, median, 25-75 % and 5-95 % ranges."""
    rows = []
    for group in labels:
        frame = runs[runs.group == group]
        for column, label in DISTRIBUTED:
            values = _finite(frame, column)
            if not len(values):
                continue
            q = np.percentile(values, QUANTILES)
            rows.append(f"<tr><td class='name'>{escape(group)}</td><td class='name'>{escape(label)}</td>"
                        f"<td>{len(values)}</td><td>{fmt(q[2])}</td><td>{fmt(q[1])} to {fmt(q[3])}</td>"
                        f"<td>{fmt(q[0])} to {fmt(q[4])}</td></tr>")
    return ("<table id='distribution-summary'><tr><th class='name'>group</th><th class='name'>metric</th>"
            "<th>runs</th><th>median</th><th>25-75 %</th><th>5-95 %</th></tr>" + "".join(rows) + "</table>")


def paged_runs_html(runs: pd.DataFrame) -> str:
    """The run table in pages of :data:`RUN_PAGE` rows, each a ``<details>`` element (the first open)."""
    cols = [c for c in RUN_COLUMNS if c[0] in runs]
    head = ("<tr><th class='name'>file</th><th class='name'>group</th>"
            + "".join(f"<th>{label}</th>" for _, label, _ in cols) + "<th class='name'>sha256</th></tr>")
    records = runs.to_dict(orient="records")
    pages = []
    for start in range(0, len(records), RUN_PAGE):
        chunk = records[start:start + RUN_PAGE]
        body = "".join(
            f"<tr><td class='name'>{escape(str(r['file']))}</td><td class='name'>{escape(str(r['group']))}</td>"
            + "".join(f"<td>{fmt(r[c], d)}</td>" for c, _, d in cols)
            + f"<td class='name'><code>{escape(str(r['sha256'])[:12])}</code></td></tr>" for r in chunk)
        pages.append(f"<details class='runs-page'{' open' if not start else ''}><summary>runs {start + 1}-"
                     f"{start + len(chunk)} of {len(records)}</summary><div class='scroll'><table>{head}{body}"
                     "</table></div></details>")
    return "".join(pages)


def fleet_page(analysis: Analysis, bands: FleetBands, labels: list[str], provenance: dict, interactive: bool,
               progress: Callable[[int, int], None] | None = None, site: Site | None = None) -> str:
    """The whole fleet page (``site``: its place in a site of pages)."""
    book = Book()
    specs = []
    for gi, group in enumerate(labels):
        if group not in bands.groups:
            continue
        data = bands.groups[group]
        source = book.add(f"bands/{group}", data.bands())
        for family in FAMILIES:
            key = f"bands-{gi}-{family}"
            specs.append((key, f"{group}: {family}", f"{family.capitalize()} of {data.runs} runs of {group} over time "
                          f"(bins of {provenance['bin_s']} s): median across runs (bold), 25-75 % (dashed) and "
                          "5-95 % (grey) of the runs.", band_chart(key, source, family, group_style(gi)[0])))
    specs.append(("distributions", "Distributions", "Runs per bin of each run's metric, per group.",
                  distribution_chart(book, analysis.runs, labels)))
    findings = table2_findings(analysis.findings)
    rendered = render_charts(with_forest([c for *_, c in specs], book, findings), book, interactive,
                             progress, site)
    figures = "".join(figure_html(key, label, caption, rendered.bodies[key]) for key, label, caption, _ in specs)
    sections = [findings_html(findings, rendered.bodies["forest"])] if findings else []
    sections.append(f"<h2>Table 2</h2>{table2_html(analysis)}")
    sections.append(power_html(analysis.runs))
    sections.append(f"<h2>Distributions</h2>{summary_html(analysis.runs, labels)}")
    sections.append(f"<h2>Quantile bands</h2>{figures}")
    sections.append(f"<h2>Runs</h2>{paged_runs_html(analysis.runs)}")
    skipped = "".join(f"<li><code>{escape(f)}</code>: {escape(r)}</li>" for f, r in analysis.skipped)
    sections.append(f"<h2>Skipped files</h2><ul id='skipped'>{skipped or '<li>none</li>'}</ul>")
    p = provenance
    sections.append(provenance_html(p, [
        f"source: <code>{escape(p['folder'])}</code> ({p['logs']} logs, engine {escape(p['engine'])})",
        f"bands from at most {p['reservoir']} runs per group (a uniform sample beyond that)"]))
    intro = (f"<p class='note'>Fleet report: {len(analysis.runs)} runs in {len(labels)} groups. Per-run content "
             "hashes are in the run table; the figures show the spread across runs.</p>")
    return page(f"flightlab fleet report: {p['folder']}", intro, sections, rendered, site)


def build_fleet_report(listing: Listing, output: str | Path, *, settings: TaskSettings | None = None,
                       engine: Engine | str | None = None, progress: Callable[[str, int, int], None] | None = None,
                       command_line: str | None = None, interactive: bool = True, site: Site | None = None,
                       **overrides: Any) -> Path:
    """Analyse a listing, reducing each flight on its worker, and write the fleet report.

    Parameters are those of :func:`flightlab.report.build.build_report`; ``listing`` is the
    resolved SOURCE, ``output`` the HTML file.

    Raises
    ------
    MissingDataError
        No log could be analysed.
    """
    from flightlab.report.fleet import BIN_S, RESERVOIR_RUNS

    settings, engine = settings_and_engine(settings, engine, overrides)
    step = progress or (lambda *_: None)
    bands = FleetBands()
    total = len(listing.entries)
    done = [0]

    def advance(_):
        done[0] += 1
        step("analysing", done[0], total)

    analysis = require_runs(analyse(listing, settings=settings, engine=engine, progress=advance, extract=fleet_columns,
                                    on_result=lambda result: bands.add(result.row["group"], result.extra)),
                            listing.root)
    labels = ordered(analysis.runs["group"].unique())
    made = provenance(command_line) | {
        "folder": listing.root, "logs": total, "engine": engine.name if engine is not None else settings.engine,
        "bin_s": BIN_S, "reservoir": RESERVOIR_RUNS}
    html = fleet_page(analysis, bands, labels, made, interactive, lambda d, t: step("figures", d, t), site)
    return write_atomic(Path(output), lambda p: p.write_text(html, encoding="utf-8"))
