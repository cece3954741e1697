"""The validation page: a real flight beside the simulator flying its setpoints on the calibrated
vehicle (``flightlab calibrate LOGS --validate LOG --report PAGE.html``).

The table of :func:`flightlab.calibrate.validate.validate`'s statistics with the ratio sim/real
and whether it lies in :data:`GOAL` (0.5-2x), then the two flights drawn on one time base (s from
the start of each flight): position against its setpoint, roll and pitch against theirs, the
collective thrust setpoint, and the roll and pitch rate spectra. Every series is the estimate
the controller saw (the real log's, and the simulated log's onboard estimator), as logged. Last,
the model error of each calibration log's identified rotational model: the measured angular
acceleration against the model's free run from the torque setpoint, on the held-out blocks.
"""
from __future__ import annotations

from html import escape
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from flightlab.analysis.spectrum import welch_psd
from flightlab.atomic import write_atomic
from flightlab.calibrate.quantity import ModelFit
from flightlab.calibrate.thrust import BLOCK
from flightlab.calibrate.validate import Validation
from flightlab.report.charts import Book, Chart, Line, Panel, group_style
from flightlab.report.page import figure_html, page, provenance, provenance_html, render_charts

GOAL = (0.5, 2.0)
"""The band of sim/real a statistic is to meet."""

REAL, SIM, SETPOINT = group_style(0), group_style(1), ("#888888", "dotted")
"""Styles (colour, dash) of the real flight, the simulated one and the setpoints."""


def _columns(series: dict[str, np.ndarray], names: tuple[str, ...]) -> dict[str, np.ndarray]:
    return {name: series[name] for name in ("t", *names) if name in series}


def _lines(book: Book, validation: Validation, key: str, column: str, setpoint: str | None) -> list[Line]:
    lines = []
    for who, series, (color, dash) in (("real", validation.real, REAL), ("simulated", validation.sim, SIM)):
        if column in series:
            source = book.add(f"{who}/{key}", _columns(series, (column, setpoint or column)))
            lines.append(Line(source, "t", column, who, color, dash, 1.3, key=f"{key}-{who}"))
            if setpoint and setpoint in series and who == "real":
                lines.append(Line(source, "t", setpoint, "setpoint (real)", *SETPOINT, 1.0, key=f"{key}-setpoint"))
    return lines


def _time_chart(book: Book, validation: Validation, key: str, rows: list[tuple[str, str, str | None]]) -> Chart | None:
    panels = [Panel(label, lines) for label, column, setpoint in rows
              if (lines := _lines(book, validation, key + "-" + column, column, setpoint))]
    return Chart(key, panels, xlabel="time from the flight's start [s]") if panels else None


def _spectrum_chart(book: Book, validation: Validation) -> Chart | None:
    panels = []
    for axis in ("roll", "pitch"):
        lines = []
        for who, series, (color, dash) in (("real", validation.real, REAL), ("simulated", validation.sim, SIM)):
            column = f"{axis}_rate"
            if column not in series or len(series[column]) < 64:
                continue
            frequency, psd = welch_psd(series["t_rate"], series[column])
            keep = frequency > 0
            source = book.add(f"{who}/psd-{axis}", {"f": frequency[keep], "psd": np.log10(np.maximum(psd[keep], 1e-12))})
            lines.append(Line(source, "f", "psd", who, color, dash, 1.3, key=f"psd-{axis}-{who}"))
        if lines:
            panels.append(Panel(f"{axis} rate PSD [log10 (rad/s)^2/Hz]", lines))
    return Chart("rate-spectra", panels, xlabel="frequency [Hz]") if panels else None


def _model_error_chart(book: Book, log: str, fits: list[ModelFit], index: int) -> Chart:
    """One calibration log's model error: per axis, measured and predicted angular acceleration on
    the held-out samples (the fitted ones left blank)."""
    panels = []
    for fit in fits:
        blank = np.where(fit.held_out, 1.0, np.nan)
        source = book.add(f"model-{index}/{fit.axis}", {"t": fit.t, "measured": fit.measured * blank,
                                                        "predicted": fit.predicted * blank})
        panels.append(Panel(f"{fit.axis} [rad/s^2], held-out R^2 {fit.r2:.2f}", [
            Line(source, "t", "measured", "measured", *REAL, 1.0, key=f"model-{index}-{fit.axis}-measured"),
            Line(source, "t", "predicted", "model, free run", *SIM, 1.0, key=f"model-{index}-{fit.axis}-predicted")]))
    return Chart(f"model-error-{index}", panels, xlabel=f"time in {Path(log).name} [s]")


def _ratio_cell(ratio: float | None) -> str:
    if ratio is None:
        return "<td>–</td><td>not compared</td>"
    inside = GOAL[0] <= ratio <= GOAL[1]
    verdict = "<td class='outcome-supports'>within</td>" if inside else "<td class='outcome-contradicts'>missed</td>"
    return f"<td>{ratio:.2f}</td>{verdict}"


def _number(value: float | None) -> str:
    return "–" if value is None else f"{value:.4g}"


def statistics_table(validation: Validation) -> str:
    """The statistics as an HTML table: real, simulated, sim/real and the goal's verdict."""
    rows = "".join(f"<tr><td>{escape(s.name)} [{escape(s.unit)}]</td><td>{_number(s.real)}</td><td>{_number(s.sim)}</td>"
                   f"{_ratio_cell(s.ratio)}</tr>" for s in validation.statistics)
    return ("<table id='validation-statistics'><thead><tr><th>statistic</th><th>real</th><th>simulated</th>"
            f"<th>sim / real</th><th>{GOAL[0]:g}-{GOAL[1]:g}x</th></tr></thead><tbody>{rows}</tbody></table>")


def validation_page(validation: Validation, interactive: bool = True, command_line: str | None = None,
                    fits: Sequence[ModelFit] = ()) -> str:
    """The whole page (module docstring); ``fits``: the calibration logs' rotational model, axis by axis."""
    book = Book()
    figures = [
        (_time_chart(book, validation, "position", [(f"{a} [m]", a, f"sp_{a}") for a in "xyz"]),
         "Position", "Estimated position (North, East, up) against the real flight's setpoint."),
        (_time_chart(book, validation, "attitude", [("roll [deg]", "roll", "sp_roll"), ("pitch [deg]", "pitch", "sp_pitch")]),
         "Attitude", "Estimated roll and pitch against the real flight's attitude setpoint."),
        (_time_chart(book, validation, "thrust", [("thrust setpoint [normalised]", "thrust", None)]),
         "Thrust", "The collective thrust setpoint (vehicle_thrust_setpoint, -z)."),
        (_spectrum_chart(book, validation), "Rate spectra", "Welch spectra of the roll and pitch rates the rate loop ran on."),
    ]
    by_log: dict[str, list[ModelFit]] = {}
    for fit in fits:
        by_log.setdefault(fit.log, []).append(fit)
    figures += [(_model_error_chart(book, log, axes, i), f"Model error: {Path(log).name}",
                 "The identified rotational model (alpha = B lag(u(t - D)) + c) of a calibration log run free from "
                 f"its torque setpoint alone, against the measured angular acceleration, on every third "
                 f"{BLOCK:g} s block (held out before the fit).") for i, (log, axes) in enumerate(by_log.items())]
    charts = [chart for chart, _, _ in figures if chart is not None]
    rendered = render_charts(charts, book.used_by(charts), interactive)
    met = [s for s in validation.statistics if s.ratio is not None]
    inside = sum(GOAL[0] <= s.ratio <= GOAL[1] for s in met)
    crashed = ("" if validation.crashed_at is None else
               f"<p class='note'>The simulated flight crashed at {validation.crashed_at:.2f} s: its statistics "
               "and series cover that part.</p>")
    intro = (f"<p>The real flight <code>{escape(validation.log.name)}</code> beside the simulator flying its own "
             f"{escape(validation.flown)} with <code>px4</code> and the log's parameters, on the campaign "
             f"<code>{escape(str(validation.campaign or 'paper-outdoor'))}</code> (calibrated with the real log left "
             f"out). {inside} of {len(met)} compared statistics lie within {GOAL[0]:g}-{GOAL[1]:g}x. Every series is the "
             "estimate the controller saw.</p>" + crashed)
    sections = ["<h2 id='section-statistics'>Statistics</h2>" + statistics_table(validation)]
    sections += [figure_html(chart.key, label, caption, rendered.bodies[chart.key])
                 for chart, label, caption in figures if chart is not None]
    sections.append(provenance_html(provenance(command_line),
                                    [f"simulated log: <code>{escape(str(validation.sim_path))}</code>"]))
    return page(f"Validation: {validation.log.name}", intro, sections, rendered)


def write_validation_page(validation: Validation, path: str | Path, interactive: bool = True,
                          fits: Sequence[ModelFit] = ()) -> Path:
    """Write :func:`validation_page` to ``path`` (atomically)."""
    text = validation_page(validation, interactive, fits=fits)
    return write_atomic(Path(path), lambda p: p.write_text(text, encoding="utf-8"))
