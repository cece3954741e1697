"""The study report: one self-contained page of a flown study (``flightlab report DIR``).

Effect against each factor per metric (the fitted curve with its simultaneous band, the cells'
estimates with their Sidak-simultaneous intervals), the per-cell forest plot, heat maps of the
effect for two factors (non-significant cells marked), the crash map, power curves from the
study's own variances, the findings in words, the study file itself and the provenance. The
figures use the report machinery (:mod:`flightlab.report.charts`, both renderers, the page's
CSP); heat maps are HTML tables, so a static page stays script-free.
"""
from __future__ import annotations

import json
from html import escape
from pathlib import Path

import numpy as np
import pandas as pd

from flightlab.analysis.power import log_effect, paired_t_power, signed_rank_curve, welch_power
from flightlab.analysis.stats import ALPHA, EQUIVALENCE_MARGIN
from flightlab.atomic import write_atomic
from flightlab.report.charts import OUTCOME_COLORS, SPREAD_COLOR, Book, Chart, Line, Panel, forest_chart, group_style
from flightlab.report.html import fmt
from flightlab.report.page import figure_html, page, provenance, provenance_html, render_charts
from flightlab.study.effects import StudyEffects, crossover_text, power_samples, study_effects
from flightlab.study.run import PROVENANCE, STUDY_FILE, read_study_rows
from flightlab.study.spec import Study, parse_study

POWER_EFFECT = 8.2
"""The effect of the power curves [%]: the paper's difference in x, as a magnitude."""

POWER_MAX_PAIRS = 200


def is_study(source: str | Path) -> bool:
    """Whether ``source`` is a study folder (``flightlab study -o DIR``)."""
    folder = Path(source)
    return folder.is_dir() and (folder / STUDY_FILE).is_file()


def _verdict_outcome(verdict: str) -> str:
    return {"lower": "difference", "equivalent": "equivalent"}.get(verdict, "inconclusive")


def _cell_label(row: pd.Series, study: Study) -> str:
    return ", ".join(f"{f.name}={row['f_' + f.name]:g}" for f in study.factors)


def cell_findings(effects: StudyEffects, study: Study) -> list[dict]:
    """The shown cells' effects as findings the forest plot draws: one panel per metric, one row per cell."""
    out = []
    for _, row in effects.cells[effects.cells["shown"].astype(bool)].iterrows():
        of = row["metric"] + (f" ({row['state']} state)" if row["state"] != "-" else "")
        out.append({"metric": _cell_label(row, study), "state": f"Holm p {row['p_holm']:.2g}",
                    "groups": [effects.a, effects.b], "outcome": _verdict_outcome(row["verdict"]),
                    "effect": {"quantity": f"{effects.a} / {effects.b} - 1", "of": of, "unit": "%",
                               "estimate": float(row["pct"]), "ci": [float(row["pct_low"]), float(row["pct_high"])],
                               "confidence": 1.0 - ALPHA, "published": None,
                               "equivalence": [100.0 * (1.0 / (1.0 + EQUIVALENCE_MARGIN) - 1.0),
                                               100.0 * EQUIVALENCE_MARGIN]}})
    return out


def effect_chart(key: str, book: Book, effects: StudyEffects, study: Study, factor) -> Chart:
    """Effect [%] against one factor, one panel per metric: the fitted curve and its band, the
    cells' estimates and their simultaneous intervals."""
    panels = []
    for mi, curve in enumerate(c for c in effects.curves if c["factor"] == factor.name):
        name = f"{key}/{mi}"
        grid, low, high = curve["grid"], curve["band_low"], curve["band_high"]
        band = book.add(f"{name}/band", {"x": grid + grid[::-1], "y": high + low[::-1]})
        fit = book.add(f"{name}/fit", {"x": grid, "y": curve["pct"]})
        zero = book.add(f"{name}/zero", {"x": [grid[0], grid[-1]], "y": [0.0, 0.0]})
        lines = [Line(band, "x", "y", "simultaneous band of the fit", SPREAD_COLOR, kind="patch", hover=False,
                      key=f"{key}-band-{mi}"),
                 Line(zero, "x", "y", None, "#888888", "dotted", 1.0, hover=False),
                 Line(fit, "x", "y", "spline fit", group_style(0)[0], width=1.6, key=f"{key}-fit-{mi}")]
        cells = effects.cells[(effects.cells.metric == curve["metric"]) & (effects.cells.state == curve["state"])
                              & effects.cells["shown"].astype(bool)]
        for ci, (_, row) in enumerate(cells.iterrows()):
            x = float(row[f"f_{factor.name}"])
            source = book.add(f"{name}/cell/{ci}", {"x": [x, x], "y": [row["band_low"], row["band_high"]]})
            lines.append(Line(source, "x", "y", "cell (simultaneous CI)",
                              OUTCOME_COLORS[_verdict_outcome(row["verdict"])], width=2.0, hover=False))
        points = book.add(f"{name}/points", {"x": cells[f"f_{factor.name}"].to_numpy(float),
                                             "y": cells["pct"].to_numpy(float)})
        lines.append(Line(points, "x", "y", "cell estimate", "#222222", kind="points"))
        if curve["crossover"] is not None:
            cross = book.add(f"{name}/cross", {"x": [curve["crossover"]], "y": [0.0]})
            lines.append(Line(cross, "x", "y", "crossover", "#c0392b", kind="points", marker="diamond"))
        title = curve["metric"] + (f", {curve['state']} state" if curve["state"] != "-" else "")
        panels.append(Panel(f"{effects.a} / {effects.b} - 1 [%]", lines, title=title))
    return Chart(key, panels, xlabel=factor.label, panel_height=190)


def crash_chart(key: str, book: Book, effects: StudyEffects, study: Study, factor) -> Chart:
    """Each controller's crash share against one factor (mean over the other factors' levels)."""
    crashes = effects.crashes.groupby(f"f_{factor.name}")[["crash_a", "crash_b"]].mean().reset_index()
    source = book.add(f"{key}/crash", {"x": crashes[f"f_{factor.name}"].to_numpy(float),
                                       "a": 100.0 * crashes["crash_a"].to_numpy(float),
                                       "b": 100.0 * crashes["crash_b"].to_numpy(float)})
    lines = [Line(source, "x", "a", effects.a, *group_style(0), 1.6),
             Line(source, "x", "b", effects.b, *group_style(1), 1.6)]
    return Chart(key, [Panel("crashed pairs [%]", lines)], xlabel=factor.label, panel_height=170)


def power_chart(key: str, book: Book, rows: list[dict], study: Study) -> Chart:
    """Power against the number of pairs (runs per controller for unpaired) for :data:`POWER_EFFECT`,
    one panel per metric, from the study's within-cell variances."""
    n = np.arange(2, POWER_MAX_PAIRS + 1)
    delta = log_effect(POWER_EFFECT)
    panels = []
    for mi, (name, a, b) in enumerate(power_samples(rows, study)):
        if len(a) < 3:
            continue
        d = np.log(a / b)
        sd, sd_a, sd_b = (float(np.std(v, ddof=1)) for v in (d, np.log(a), np.log(b)))
        rank = signed_rank_curve(d, delta)
        source = book.add(f"{key}/{mi}", {"n": n, "t": [100 * paired_t_power(delta, sd, k) for k in n],
                                          "rank": [100 * rank(k) for k in n],
                                          "welch": [100 * welch_power(delta, sd_a, sd_b, k) for k in n]})
        target = book.add(f"{key}/{mi}/80", {"n": [2, POWER_MAX_PAIRS], "p": [80.0, 80.0]})
        panels.append(Panel("power [%]", [Line(source, "n", "t", "paired t", *group_style(0), 1.5),
                                          Line(source, "n", "rank", "signed-rank", *group_style(1), 1.5),
                                          Line(source, "n", "welch", "unpaired (Welch)", *group_style(2), 1.5),
                                          Line(target, "n", "p", None, "#888888", "dotted", 1.0, hover=False)],
                            title=name))
    return Chart(key, panels, xlabel="pairs (unpaired: runs per controller)", panel_height=150)


def _color(pct: float, limit: float) -> str:
    """Diverging colour of an effect: blue where the first controller is lower, red where higher."""
    share = min(abs(pct) / limit, 1.0) if limit > 0 else 0.0
    base = (31, 78, 121) if pct < 0 else (192, 57, 43)
    rgb = [round(255 - share * (255 - c)) for c in base]
    return f"#{rgb[0]:02x}{rgb[1]:02x}{rgb[2]:02x}"


def heat_maps_html(effects: StudyEffects, study: Study) -> str:
    """For two factors: per metric, a table of the cells' effect [%] coloured by size and sign;
    cells whose Holm-adjusted test is not significant are marked (ns, struck through), cells
    not shown (too many crashes) left blank."""
    if len(study.factors) != 2 or study.design == "lhs":
        return ""
    f1, f2 = study.factors
    out = []
    for (metric, state), group in effects.cells.groupby(["metric", "state"], sort=False):
        limit = float(np.nanmax(np.abs(group["pct"]))) if group["pct"].notna().any() else 1.0
        head = "".join(f"<th>{escape(f2.name)} = {v:g}</th>" for v in f2.levels)
        body = []
        for v1 in f1.levels:
            cells = []
            for v2 in f2.levels:
                row = group[(group[f"f_{f1.name}"] == v1) & (group[f"f_{f2.name}"] == v2)]
                if row.empty or not bool(row["shown"].iloc[0]):
                    cells.append("<td class='heat' title='not shown'>–</td>")
                    continue
                r = row.iloc[0]
                significant = r["p_holm"] < ALPHA
                text = f"{r['pct']:+.1f}" + ("" if significant else " ns")
                style = f"background:{_color(r['pct'], limit)}" + (
                    "" if significant else ";text-decoration:line-through")
                cells.append(f"<td class='heat' style='{style}' title='Holm p {r['p_holm']:.3g}'>{text}</td>")
            body.append(f"<tr><th class='name'>{escape(f1.name)} = {v1:g}</th>{''.join(cells)}</tr>")
        title = metric + (f", {state} state" if state != "-" else "")
        out.append(f"<table class='heatmap'><caption>{escape(title)}: {escape(effects.a)} / {escape(effects.b)} - 1 "
                   f"[%]</caption><tr><th></th>{head}</tr>{''.join(body)}</table>")
    return ("<h2>Heat maps</h2><p class='note'>Blue: " + escape(effects.a) + " lower; red: higher. "
            "<i>ns</i> (struck through): not significant after Holm's correction; –: not shown "
            "(fewer than 80 % of the pairs flew).</p><div class='glance'>" + "".join(out) + "</div>")


def cells_table_html(effects: StudyEffects, study: Study) -> str:
    """Every cell and metric: pairs flown, effect with CI, simultaneous band, Holm p, verdict."""
    rows = []
    for _, r in effects.cells.iterrows():
        metric = r["metric"] + (f" ({r['state']})" if r["state"] != "-" else "")
        rows.append(f"<tr><td class='name'>{escape(_cell_label(r, study))}</td><td class='name'>{escape(metric)}</td>"
                    f"<td>{r['flown']}/{r['pairs']}</td><td>{fmt(r.get('pct'))}</td>"
                    f"<td>{fmt(r.get('pct_low'))} to {fmt(r.get('pct_high'))}</td>"
                    f"<td>{fmt(r.get('band_low'))} to {fmt(r.get('band_high'))}</td>"
                    f"<td>{fmt(r.get('hl'), 1)}</td><td>{'–' if pd.isna(r.get('p_holm')) else f'{r.p_holm:.3g}'}</td>"
                    f"<td class='name'>{escape(r['verdict'])}</td></tr>")
    return ("<div class='scroll'><table id='cells'><tr><th class='name'>cell</th><th class='name'>metric</th>"
            "<th>pairs flown</th><th>effect %</th><th>95 % CI</th><th>simultaneous</th><th>HL a - b</th>"
            "<th>Holm p</th><th class='name'>verdict</th></tr>" + "".join(rows) + "</table></div>")


def crash_table_html(effects: StudyEffects, study: Study) -> str:
    rows = "".join(f"<tr><td class='name'>{escape(_cell_label(r, study))}</td><td>{r['pairs']}</td>"
                   f"<td>{100 * r['crash_a']:.0f}</td><td>{100 * r['crash_b']:.0f}</td>"
                   f"<td>{r['mcnemar_p']:.3g}</td></tr>"
                   for _, r in effects.crashes.iterrows())
    return (f"<table id='crashes'><tr><th class='name'>cell</th><th>pairs</th><th>{escape(effects.a)} crashed %</th>"
            f"<th>{escape(effects.b)} crashed %</th><th>McNemar p</th></tr>{rows}</table>")


def study_page(study: Study, rows: list[dict], made: dict, interactive: bool) -> str:
    """The whole study page."""
    effects = study_effects(rows, study)
    book = Book()
    charts, specs = [], []
    findings = cell_findings(effects, study)
    if findings:
        charts.append(forest_chart("forest", book, findings))
    for fi, factor in enumerate(study.factors):
        key = f"effect-{fi}"
        charts.append(effect_chart(key, book, effects, study, factor))
        specs.append((key, f"Effect against {factor.name}",
                      f"{effects.a} / {effects.b} - 1 of the geometric mean metric against {factor.label}"
                      + (" (averaged over the other factor's levels)" if len(study.factors) > 1 else "")
                      + ": the cubic smoothing spline of the mean paired log-ratio (GCV) with its simultaneous "
                        "95 % band (max-|t| over the factor, from resampling the pairs, which share their seeds "
                        "across cells), and each cell's estimate with its Sidak-simultaneous 95 % interval over "
                        "the cells (coloured by its Holm verdict: difference, equivalent, inconclusive); a red "
                        "diamond marks a crossover."))
    for fi, factor in enumerate(study.factors):
        key = f"crash-{fi}"
        charts.append(crash_chart(key, book, effects, study, factor))
        specs.append((key, f"Crash map: {factor.name}", f"Share of pairs in which each controller crashed, against "
                      f"{factor.label}. A crashed pair leaves the metric's effect; a cell's effect is shown only "
                      "when at least 80 % of its pairs flew."))
    power = power_chart("power", book, rows, study)
    if power.panels:
        charts.append(power)
        specs.append(("power", "Power curves", f"Power of each two-sided test at 5 % to detect a {POWER_EFFECT} % "
                      "difference of the geometric mean, against the number of pairs, from the study's within-cell "
                      "variances (docs/statistics.md, Power); dotted: 80 %."))
    rendered = render_charts(charts, book, interactive)
    sections = [f"<h2>Findings</h2><p class='note'>{escape(effects.holm_family)}. Bands over a factor are "
                "simultaneous: the cells' intervals at the Sidak level over the cells of a metric, the fitted "
                "curve's band by the maximum |t| over the factor.</p><ul id='crossovers'>"
                + "".join(f"<li>{escape(crossover_text(c, effects.a, effects.b))}</li>" for c in effects.curves)
                + "</ul>"]
    if findings:
        sections.append(figure_html("forest", "Per-cell effects", "Each shown cell's effect with its 95 % CI "
                                    "(not adjusted), per metric; colour: its Holm verdict; shaded: the ±5 % "
                                    "equivalence band.", rendered.bodies["forest"]))
    sections.append("<h2>Effect against the factors</h2>" + "".join(
        figure_html(k, label, caption, rendered.bodies[k]) for k, label, caption in specs if k.startswith("effect")))
    sections.append(heat_maps_html(effects, study))
    sections.append("<h2>Crashes</h2>" + "".join(figure_html(k, label, caption, rendered.bodies[k])
                                                 for k, label, caption in specs if k.startswith("crash"))
                    + crash_table_html(effects, study))
    if power.panels:
        sections.append("<h2>Power</h2>" + figure_html("power", *[s[1:] for s in specs if s[0] == "power"][0],
                                                       rendered.bodies["power"]))
    sections.append(f"<h2>Cells</h2>{cells_table_html(effects, study)}")
    sections.append(f"<h2>Study file</h2><pre id='study-file'>{escape(study.text)}</pre>")
    recorded = made.get("study", {})
    sections.append(provenance_html(made, [
        f"study file sha256 <code>{escape(study.digest)}</code>; flown by flightlab "
        f"{escape(str(recorded.get('flightlab_version', '?')))}, code digest "
        f"<code>{escape(str(recorded.get('code_digest', '?'))[:16])}</code>",
        f"seeds {study.seeds[0]}-{study.seeds[-1]} in every cell; {len(rows)} flights"]))
    (a, ga), (b, gb) = study.controllers
    intro = (f"<p class='note'>Study <b>{escape(study.name)}</b>: {escape(study.description)}. {escape(a)} "
             f"({escape(ga or 'default gains')}) against {escape(b)} ({escape(gb or 'default gains')}) in "
             f"{len(effects.crashes)} cells of the campaign {escape(study.campaign.name)}, {study.runs} pairs each "
             "(both controllers fly run i of a cell with seed i: the same conditions and noise).</p>")
    return page(f"flightlab study report: {study.name}", intro, sections, rendered)


def build_study_report(folder: Path, output: Path, *, interactive: bool = True,
                       command_line: str | None = None) -> Path:
    """Write the study report of a study folder.

    Raises
    ------
    ConfigError
        The folder's study file or dataset cannot be read.
    """
    study = parse_study((folder / STUDY_FILE).read_text(encoding="utf-8"), str(folder / STUDY_FILE))
    rows = read_study_rows(folder, study)
    recorded = json.loads((folder / PROVENANCE).read_text()) if (folder / PROVENANCE).is_file() else {}
    html = study_page(study, rows, provenance(command_line) | {"study": recorded}, interactive)
    return write_atomic(Path(output), lambda p: p.write_text(html, encoding="utf-8"))
