"""The single-flight report's "Controller replay" section: PX4's cascade replayed stage by stage.

For a ULog, each stage of :func:`flightlab.analysis.px4_replay.replay_px4` (position -> thrust,
attitude -> rates setpoint, rates -> torque, allocation -> actuator_motors, mapping ->
actuator_outputs, the hover thrust estimator) is drawn as
logged against replayed per channel, its worst segment shaded where it is a finding; a table gives
each stage's agreement (NRMSE, correlation, matched share) and the per-motor ESC comparison; a
stage that did not run says why in one line.
"""
from __future__ import annotations

from html import escape
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

import numpy as np

from flightlab.errors import FlightlabError
from flightlab.registry import PX4_CASCADE
from flightlab.report.charts import REFERENCE_STYLE, Book, Chart, Line, Panel, group_style

if TYPE_CHECKING:  # the replay (and PX4's laws) are imported only for a log PX4's cascade flew
    from flightlab.analysis.px4_motors import MotorDivergence
    from flightlab.analysis.px4_replay import Px4Replay
    from flightlab.analysis.px4_stages import Stage

LOGGED, REPLAYED, DIVERGING = "#1f4e79", "#2e7d32", "#f5c6c6"

STAGE_TITLES = {"position": "position -> thrust", "attitude": "attitude -> rates setpoint", "rate": "rates -> torque",
                "allocation": "allocation -> actuator_motors", "output": "mapping -> actuator_outputs",
                "hover_thrust": "hover thrust estimator"}

UNITS = {"attitude": "rad/s", "rate": "normalised", "allocation": "0..1", "output": "us", "velocity": "m/s",
         "acceleration": "m/s²", "thrust": "normalised", "hover": "normalised", "accel": "m/s²"}
"""Unit of a stage's channels, or of a position or hover thrust channel by its first word."""


class Sections(Protocol):
    """What the section writes to (:class:`flightlab.report.single._Sections`)."""

    book: Book

    def heading(self, title: str, key: str) -> None: ...
    def html(self, text: str) -> None: ...
    def missing(self, what: str) -> None: ...
    def chart(self, chart: Chart, label: str, caption: str) -> None: ...


def _percent(value: float | None) -> str:
    return "–" if value is None or not np.isfinite(value) else f"{100 * value:.2f} %"


def agreement_table(result: Px4Replay) -> str:
    from flightlab.analysis.px4_stages import SEGMENT_S

    """One row per stage and channel: samples, NRMSE, correlation, matched share, worst segment;
    a stage that did not run gets one row with its note."""
    rows = []
    for stage in result.stages:
        title = escape(STAGE_TITLES[stage.name])
        if not stage.channels:
            rows.append(f"<tr><td class='name'>{title}</td><td colspan='6' style='text-align:left'>"
                        f"{escape(stage.note)}</td></tr>")
            continue
        for name, c in stage.channels.items():
            rows.append(f"<tr><td class='name'>{title}</td><td>{escape(name)}</td><td>{c.samples}</td>"
                        f"<td>{_percent(c.nrmse)}</td><td>{c.correlation:.4f}</td><td>{_percent(stage.matched)}</td>"
                        f"<td>{c.worst_t:.1f}-{c.worst_t + SEGMENT_S:.1f} s ({_percent(c.worst_nrmse)})</td></tr>")
    return ("<table id='px4-replay'><tr><th class='name'>stage</th><th>channel</th><th>samples</th><th>NRMSE</th>"
            "<th>correlation</th><th>matched</th><th>worst segment</th></tr>" + "".join(rows) + "</table>")


def _diverging(stage: Stage, name: str, goal: float) -> bool:
    fit = stage.channels.get(name)
    return fit is not None and fit.worst_nrmse > 2 * goal


def stage_chart(book: Book, stage: Stage, goals: dict) -> Chart:
    from flightlab.analysis.px4_stages import SEGMENT_S

    """Logged and replayed per channel over the in-air samples; a channel's worst segment shaded
    where it is a finding (more than twice the stage's goal)."""
    panels = []
    for name, (t, replayed, logged) in stage.series.items():
        key = f"px4/{stage.name}/{name}"
        source = book.add(key, {"t": t, "logged": logged, "replayed": replayed})
        lines = []
        goal = goals[stage.name][name] if isinstance(goals[stage.name], dict) else goals[stage.name]
        if _diverging(stage, name, goal):
            t0 = stage.channels[name].worst_t
            finite = np.concatenate([logged[np.isfinite(logged)], replayed[np.isfinite(replayed)]])
            lo, hi = (float(finite.min()), float(finite.max())) if len(finite) else (0.0, 1.0)
            band = book.add(f"{key}/worst", {"x": [t0, t0 + SEGMENT_S, t0 + SEGMENT_S, t0], "y": [lo, lo, hi, hi]})
            lines.append(Line(band, "x", "y", "diverging segment", DIVERGING, kind="patch", hover=False,
                              key=f"px4-{stage.name}-{name}-worst"))
        lines += [Line(source, "t", "logged", "logged", LOGGED),
                  Line(source, "t", "replayed", "replayed", REPLAYED, "dashed")]
        panels.append(Panel(f"{name} [{UNITS.get(stage.name) or UNITS[name.split('_')[0]]}]", lines))
    return Chart(f"px4-{stage.name}", panels, panel_height=130)


def motor_chart(book: Book, motors: MotorDivergence) -> Chart:
    from flightlab.analysis.px4_motors import SPEED_LIMITS

    """Each motor's relative speed per window with the divergence limits."""
    columns = {"t": motors.t, **{f"motor_{m}": motors.speed[:, i] for i, m in enumerate(motors.labels)}}
    source = book.add("px4/motors", columns)
    span = [float(motors.t.min()), float(motors.t.max())] if len(motors.t) else [0.0, 1.0]
    limits = book.add("px4/motors/limits", {"t": span, "lo": [SPEED_LIMITS[0]] * 2, "hi": [SPEED_LIMITS[1]] * 2})
    lines = [Line(source, "t", f"motor_{m}", f"motor {m}", *group_style(i), kind="step")
             for i, m in enumerate(motors.labels)]
    lines += [Line(limits, "t", bound, "limit", *REFERENCE_STYLE, hover=False) for bound in ("lo", "hi")]
    return Chart("px4-motors", [Panel("speed per command / peers' median", lines)], panel_height=200)


def replay_section(s: Sections, log: Path, controller: str | None = None) -> None:
    """Write the "Controller replay" section of one log into ``s`` (PX4 ULogs; one line otherwise,
    also for a simulated log of another ``controller``, without loading the replay)."""
    s.heading("Controller replay", "controller-replay")
    if controller and controller != PX4_CASCADE:
        s.missing(f"No PX4 stage replay: not compared (simulated with {controller}, not PX4's cascade).")
        return
    from flightlab.analysis.px4_motors import WINDOW_S
    from flightlab.analysis.px4_replay import GOALS, replay_px4

    try:
        result = replay_px4(log)
    except FlightlabError as exc:
        s.missing(f"No PX4 stage replay: {exc.problem}.")
        return
    s.html(f"<p class='note'>PX4's cascade ({escape(result.version)}) re-run stage by stage on each stage's logged "
           "inputs and compared with its logged output, over the in-air samples; NRMSE and correlation over the "
           "samples whose inputs were all logged, the matched share of those among the in-air samples "
           "(docs/px4-replay.md).</p>")
    s.html(agreement_table(result))
    for stage in result.stages:
        if not stage.series:
            s.missing(f"{STAGE_TITLES[stage.name]}: {stage.note}.")
            continue
        findings = "".join(f"<li>{escape(f)}</li>" for f in stage.findings)
        s.chart(stage_chart(s.book, stage, GOALS), STAGE_TITLES[stage.name],
                f"Logged ({stage.compared_with}) and replayed, per channel; {escape(stage.note)}.")
        if findings:
            s.html(f"<ul class='findings' id='px4-{stage.name}-findings'>{findings}</ul>")
    motors = result.motors
    if not len(motors.t):
        s.missing(f"Per-motor divergence: {motors.text()}.")
        return
    s.chart(motor_chart(s.book, motors), "Per-motor divergence",
            f"Each motor's ESC speed per command over its peers' median, per {WINDOW_S:g}-s window; "
            f"outside the limits a motor gives less than half or more than twice its peers' thrust. "
            f"{escape(motors.text())}.")
    items = "".join(f"<li>{escape(f)}</li>" for f in motors.findings) or "<li>no motor diverges</li>"
    s.html(f"<ul class='findings' id='px4-motor-findings'>{items}</ul>")
