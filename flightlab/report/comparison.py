"""The comparison report's figures as charts: Fig. 2-13 per group, overlays, IAE, replay."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from flightlab.registry import NAMES, controller
from flightlab.report.charts import REFERENCE_STYLE, SPREAD_COLOR, SPREAD_LEVELS, Book, Chart, Line, Panel, group_style
from flightlab.report.decimate import envelope, envelope_time
from flightlab.report.runs import QUANTITIES, GroupPlot, joined

PAPER_FIGURES = (
    ("positions", "Position in the x, y and z axes applying {ctrl}."),
    ("velocities", "Velocities of the vehicle during the mission ({ctrl})."),
    ("path", "Trajectory x vs y during the task, applying {ctrl}."),
    ("errors", "Signal of errors during the tracking of the trajectory ({ctrl})."),
    ("attitude", "Attitude of the vehicle during the mission ({ctrl})."),
    ("controls", "Control signals in percent for altitude, pitch, yaw and roll ({ctrl})."),
)
"""The paper's figure sequence per controller: Fig. 2-7 for the first group, 8-13 for the second, and so on."""


@dataclass
class FigureSpec:
    """A figure of the page: its chart, label and caption."""

    key: str
    label: str
    caption: str
    chart: Chart


def fill_book(book: Book, groups: list[GroupPlot]) -> None:
    """Each group's representative run, its other runs joined, and their paths."""
    for group in groups:
        rep = group.rep()
        book.add(f"{group.label}/rep", rep.series)
        book.add(f"{group.label}/rep-path", rep.path)
        if group.others():
            book.add(f"{group.label}/others", joined([r.spread for r in group.others()]), SPREAD_LEVELS)
            book.add(f"{group.label}/others-path", joined([r.spread_path for r in group.others()]), SPREAD_LEVELS)


def series_chart(key: str, groups: list[GroupPlot], quantity: str) -> Chart:
    """A quantity over time: one group (representative bold, other runs thin) or an overlay."""
    overlay = len(groups) > 1
    panels = []
    for col, ref, ylabel in QUANTITIES[quantity]:
        lines = []
        for gi, group in enumerate(groups):
            color, dash = group_style(gi)
            if not overlay and group.others():
                lines.append(Line(f"{group.label}/others", "t", col, f"other runs ({len(group.others())})",
                                  SPREAD_COLOR, "solid", 0.6, hover=False))
            name = f"{group.label}: {group.representative}" + ("" if overlay else " (median IAE)")
            lines.append(Line(f"{group.label}/rep", "t", col, name, color, dash if overlay else "solid", 1.3))
        if ref:
            lines.append(Line(f"{groups[0].label}/rep", "t", ref, "reference", *REFERENCE_STYLE, 1.1))
        panels.append(Panel(ylabel, lines))
    return Chart(key, panels)


def path_chart(key: str, groups: list[GroupPlot]) -> Chart:
    """The x-y path [m] against the reference path (Fig. 4/10)."""
    overlay = len(groups) > 1
    lines = []
    for gi, group in enumerate(groups):
        color, dash = group_style(gi)
        if not overlay and group.others():
            lines.append(Line(f"{group.label}/others-path", "y", "x", f"other runs ({len(group.others())})",
                              SPREAD_COLOR, "solid", 0.6, hover=False))
        lines.append(Line(f"{group.label}/rep-path", "y", "x", f"{group.label}: {group.representative}", color,
                          dash if overlay else "solid", 1.3))
    lines.append(Line(f"{groups[0].label}/rep-path", "y_ref", "x_ref", "reference", *REFERENCE_STYLE, 1.1))
    return Chart(key, [Panel("x (North) [m]", lines)], xlabel="y (East) [m]", equal_aspect=True, panel_height=420)


def iae_chart(book: Book, runs: pd.DataFrame, labels: list[str]) -> Chart:
    """IAE per axis and run, per group: the runs as points and their quartiles as a box."""
    rng = np.random.default_rng(0)
    panels = []
    for axis in "xyz":
        lines = []
        for gi, label in enumerate(labels):
            values = runs.loc[runs.group == label, f"iae_paper_{axis}"].to_numpy(dtype=np.float64)
            q1, med, q3 = np.percentile(values, [25, 50, 75])
            x0, x1 = gi + 0.75, gi + 1.25
            box_x = [x0, x1, x1, x0, x0, np.nan, x0, x1]
            box_y = [q1, q1, q3, q3, q1, np.nan, med, med]
            book.add(f"iae/{axis}/{label}", {"x": gi + 1 + rng.uniform(-0.12, 0.12, len(values)), "y": values})
            book.add(f"iae/{axis}/{label}/box", {"x": np.array(box_x), "y": np.array(box_y)})
            color, _ = group_style(gi)
            lines.append(Line(f"iae/{axis}/{label}/box", "x", "y", None, "#555555", "solid", 1.0, hover=False))
            lines.append(Line(f"iae/{axis}/{label}", "x", "y", label, color, kind="points"))
        panels.append(Panel("IAE [cm s]", lines, title=f"IAE {axis}"))
    return Chart("iae-distribution", panels, xlabel="group", layout="row",
                 xticks=[(i + 1.0, label) for i, label in enumerate(labels)], panel_height=200)


def replay_source(book: Book, name: str, table: pd.DataFrame) -> str:
    """Store a replay table's motor PWM, replayed and logged, as its min/max envelope."""
    columns = {"t": envelope_time(table["t"].to_numpy())}
    for i in range(1, 5):
        for col in (f"pwm_{i}", f"pwm_logged_{i}"):
            values = table[col].to_numpy(dtype=np.float64) if col in table else np.full(len(table), np.nan)
            columns[col] = envelope(values)
    return book.add(f"replay/{name}", columns)


def replay_chart(key: str, source: str, title: str = "") -> Chart:
    """Replayed against logged PWM per motor [us] over time [s]."""
    panels = [Panel(f"motor {i} [us]", [Line(source, "t", f"pwm_logged_{i}", "logged", "#999999", "solid", 2.0),
                                        Line(source, "t", f"pwm_{i}", "replayed", group_style(0)[0], "solid", 0.9)])
              for i in range(1, 5)]
    panels[0].title = title
    return Chart(key, panels)


def figure_specs(book: Book, groups: list[GroupPlot], runs: pd.DataFrame, replays: dict[str, dict]) -> list[FigureSpec]:
    """Figures 2-13 (six per group), the overlays, the IAE distribution and the replay figures."""
    specs = []
    for gi, group in enumerate(groups):
        ctrl = controller(group.label).phrase if group.label in NAMES else f"controller group {group.label}"
        for k, (quantity, caption) in enumerate(PAPER_FIGURES):
            number = 2 + 6 * gi + k
            key = f"fig-{number}"
            chart = path_chart(key, [group]) if quantity == "path" else series_chart(key, [group], quantity)
            specs.append(FigureSpec(key, f"Figure {number}", caption.format(ctrl=ctrl)
                                    + f" Bold: {group.representative} (median IAE); thin: the other "
                                    f"{len(group.runs) - 1} runs.", chart))
    if len(groups) > 1:
        styles = "; ".join(f"{g.label}: {group_style(i)[1]}" for i, g in enumerate(groups))
        for quantity, _ in PAPER_FIGURES:
            key = f"overlay-{quantity}"
            chart = path_chart(key, groups) if quantity == "path" else series_chart(key, groups, quantity)
            specs.append(FigureSpec(key, f"Overlay: {quantity}", f"{quantity.capitalize()}: the median-IAE run of "
                                    f"each controller group ({styles}; reference dotted).", chart))
    if not runs.empty:
        specs.append(FigureSpec("iae-distribution", "IAE across runs",
                                "IAE per axis and run (sum of |e_k| at 100 Hz), quartile box and individual runs "
                                "per group.", iae_chart(book, runs, [g.label for g in groups])))
    for label, result in replays.items():
        specs.append(FigureSpec(f"replay-{label}", f"Replay: {label}",
                                f"Motor PWM of {result['run']}: logged and rebuilt by replaying "
                                f"{result['controller']} offline. {result['note']}.",
                                replay_chart(f"replay-{label}", result["source"])))
    return specs
