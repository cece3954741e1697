"""The single-flight report: what a PX4 user checks after every flight, for one log.

Tracking per axis with reference and error, attitude and rates against their setpoints, motor
PWM with the replayed PWM of a chosen controller, thrust and torque setpoints, battery,
vibration spectrum, flight modes, estimator flags and warnings, the metrics, and the
parameters that differ from their defaults. Every sample is drawn: zoom in to see chattering.
A section whose data the log lacks says so in one line.
"""
from __future__ import annotations

from html import escape
from pathlib import Path
from typing import Any

import numpy as np

import flightlab
from flightlab.analysis.task import TaskSettings, settings_with
from flightlab.analysis.window import Window
from flightlab.analysis.spectrum import welch_psd
from flightlab.atomic import write_atomic
from flightlab.flight import Flight
from flightlab.io.cache import load_cached
from flightlab.io.flight_topics import read_flight_topics
from flightlab.registry import controller_for
from flightlab.report.charts import REFERENCE_STYLE, Book, Chart, Line, Panel, group_style
from flightlab.report.flight_sections import flight_review_sections
from flightlab.report.page import Site, figure_html, page, provenance, provenance_html, render_charts
from flightlab.report.replay_section import replay_section

LOGGED, SETPOINT, REPLAYED = "#1f4e79", "#c0392b", "#2e7d32"

SECTION_PREFIX = "section-"
"""A section heading's id is this and the section's key: ``#section-tracking`` (page ids are unique)."""


class _Sections:
    """Collects charts and section HTML in page order; a chart is placed where it was added."""

    def __init__(self, book: Book) -> None:
        self.book = book
        self.items: list[tuple[str, object]] = []

    def heading(self, title: str, key: str) -> None:
        """A section's heading, id ``section-<key>`` (its first figure may carry ``key`` itself)."""
        self.items.append(("html", f"<h2 id='{SECTION_PREFIX}{key}'>{escape(title)}</h2>"))

    def html(self, text: str) -> None:
        self.items.append(("html", text))

    def has_data(self, source: str, column: str) -> bool:
        """Whether a stored column has a finite value to draw."""
        return bool(np.isfinite(self.book.sources[source][column]).any())

    def missing(self, what: str) -> None:
        self.items.append(("html", f"<p class='missing note'>{escape(what)}</p>"))

    def chart(self, chart: Chart, label: str, caption: str) -> None:
        """Place a chart, without the lines that have nothing to draw (and panels left empty)."""
        for panel in chart.panels:
            panel.lines = [ln for ln in panel.lines if self.has_data(ln.source, ln.y)]
        chart.panels = [p for p in chart.panels if p.lines]
        if chart.panels:
            self.items.append(("chart", (chart, label, caption)))
        else:
            self.missing(f"{label}: every value in the log is missing (NaN).")

    def charts(self) -> list[Chart]:
        return [item[0] for kind, item in self.items if kind == "chart"]

    def render(self, bodies: dict[str, str]) -> list[str]:
        out = []
        for kind, item in self.items:
            if kind == "html":
                out.append(item)
            else:
                chart, label, caption = item
                out.append(figure_html(chart.key, label, caption, bodies[chart.key]))
        return out


def _stream(book: Book, flight: Flight, name: str, columns: dict[str, str], scale: float = 1.0) -> str | None:
    """Store stream columns (renamed, scaled) in the book; None where the stream is absent."""
    df = flight.streams.get(name)
    if df is None or not any(c in df for c in columns):
        return None
    data = {"t": df["t"].to_numpy()}
    for src, dst in columns.items():
        if src in df:
            data[dst] = df[src].to_numpy(dtype=np.float64) * scale
    return book.add(f"{name}/{'/'.join(data)}", data)


def _tracking(s: _Sections, flight: Flight) -> None:
    s.heading("Tracking", "tracking")
    table = flight.table()
    if "reference" not in flight.streams:
        s.missing("No position setpoints in this log: tracking against a reference cannot be shown.")
    pos = _stream(s.book, flight, "position", {"x": "x", "y": "y", "z": "z"})
    ref = _stream(s.book, flight, "reference", {"x_ref": "x", "y_ref": "y", "z_ref": "z"})
    errors = s.book.add("errors", {"t": table["t"].to_numpy(), **{
        axis: table[axis].to_numpy() - table[f"{axis}_ref"].to_numpy() for axis in "xyz"}})
    panels = []
    for axis in "xyz":
        lines = [Line(pos, "t", axis, "estimated", LOGGED)]
        if ref:
            lines.append(Line(ref, "t", axis, "reference", *REFERENCE_STYLE, 1.2))
        panels.append(Panel(f"{axis} [m]", lines))
        if ref:
            panels.append(Panel(f"{axis} error [m]", [Line(errors, "t", axis, "error", SETPOINT)]))
    s.chart(Chart("tracking", panels, panel_height=140), "Tracking",
            "Estimated position per axis (x North, y East, z up) with its reference and the error "
            "(estimated - reference, on the 100 Hz grid).")


def _against_setpoint(s: _Sections, flight: Flight, key: str, title: str, state: str, setpoint: str,
                      names: tuple[tuple[str, str, str], ...], unit: str, topic: str) -> None:
    s.heading(title, key)
    st = _stream(s.book, flight, state, {a: a for a, _, _ in names}, scale=180.0 / np.pi)
    sp = _stream(s.book, flight, setpoint, {b: a for a, b, _ in names}, scale=180.0 / np.pi)
    if st is None:
        s.missing(f"No {title.lower()} data in this log.")
        return
    if sp is None:
        s.missing(f"No setpoints ({topic}) in this log: the estimate alone is shown.")
    panels = []
    for a, _, label in names:
        lines = [Line(st, "t", a, "estimated", LOGGED)]
        if sp:
            lines.append(Line(sp, "t", a, "setpoint", SETPOINT, "dashed"))
        panels.append(Panel(f"{label} [{unit}]", lines))
    s.chart(Chart(key, panels), title, f"{title} against the setpoints ({topic}).")


def _motors(s: _Sections, flight: Flight, controller: str, cache_dir: Path | None) -> dict | None:
    from flightlab.analysis.replay_cache import cached_replay

    s.heading("Motor outputs", "motors")
    logged = _stream(s.book, flight, "pwm", {f"pwm_{i}": f"pwm_{i}" for i in range(1, 5)})
    if logged is None:
        s.missing(f"No motor PWM in this log ({flight.meta.output_choice or 'no actuator_outputs'}).")
    try:
        result = cached_replay(flight, controller, cache_dir)
    except flightlab.FlightlabError as exc:
        result = None
        s.missing(f"No replay of {controller}: {exc.problem}.")
    replayed = None
    if result is not None:
        replayed = s.book.add("replay", {c: result.table[c].to_numpy() for c in
                                         ["t"] + [f"pwm_{i}" for i in range(1, 5)]})
    if logged is None and replayed is None:
        return None
    panels = []
    for i in range(1, 5):
        lines = []
        if logged:
            lines.append(Line(logged, "t", f"pwm_{i}", "logged", LOGGED))
        if replayed:
            lines.append(Line(replayed, "t", f"pwm_{i}", f"replayed ({controller})", REPLAYED, "dashed"))
        panels.append(Panel(f"motor {i} [us]", lines))
    note = f" {result.note}." if result else ""
    s.chart(Chart("motors", panels), "Motor outputs",
            f"Motor PWM: logged ({escape(flight.meta.output_choice)}) and rebuilt by replaying {controller} "
            f"offline on the logged states.{note}")
    return result.summary() if result else None


def _setpoints(s: _Sections, flight: Flight) -> None:
    s.heading("Thrust and torque setpoints", "setpoints")
    thrust = _stream(s.book, flight, "thrust_setpoint", {"thrust_sp": "thrust"}) or \
        _stream(s.book, flight, "controls", {"thrust_sp": "thrust"})
    torque_stream = "torque_setpoint" if "torque_setpoint" in flight.streams else "controls"
    torque = _stream(s.book, flight, torque_stream, {f"torque_sp_{a}": a for a in "xyz"})
    if thrust is None and torque is None:
        s.missing("No thrust or torque setpoints in this log (vehicle_thrust_setpoint, vehicle_torque_setpoint).")
        return
    panels = []
    if thrust:
        panels.append(Panel("thrust [0..1]", [Line(thrust, "t", "thrust", "thrust", LOGGED)]))
    if torque:
        for axis, name in zip("xyz", ("roll", "pitch", "yaw")):
            panels.append(Panel(f"{name} torque [-1..1]", [Line(torque, "t", axis, f"{name} torque",
                                                                group_style("xyz".index(axis))[0])]))
    s.chart(Chart("setpoints", panels), "Thrust and torque setpoints",
            "Normalised collective thrust (up) and body torque setpoints.")


def _battery(s: _Sections, flight: Flight) -> None:
    s.heading("Battery", "battery")
    battery = _stream(s.book, flight, "battery", {"voltage": "voltage", "current": "current"})
    if battery is None:
        s.missing("No battery data in this log (battery_status).")
        return
    s.chart(Chart("battery", [Panel("voltage [V]", [Line(battery, "t", "voltage", "voltage", LOGGED)]),
                              Panel("current [A]", [Line(battery, "t", "current", "current", SETPOINT)])]),
            "Battery", "Battery voltage and current (battery_status).")


def _vibration(s: _Sections, flight: Flight) -> None:
    s.heading("Vibration", "vibration")
    accel = flight.streams.get("accel")
    if accel is None or len(accel) < 16:
        s.missing("No accelerometer data in this log (sensor_combined).")
        return
    columns, lines = {}, []
    for gi, axis in enumerate(("ax", "ay", "az")):
        freq, psd = welch_psd(accel["t"].to_numpy(), accel[axis].to_numpy())
        columns["f"] = freq
        columns[axis] = 10.0 * np.log10(np.maximum(psd, 1e-12))
        lines.append(Line("spectrum", "f", axis, f"{axis[1]} (FRD)", *group_style(gi)))
    s.book.add("spectrum", columns)
    s.chart(Chart("vibration", [Panel("PSD [dB (m/s²)²/Hz]", lines)], xlabel="frequency [Hz]", panel_height=240),
            "Vibration", "Accelerometer power spectral density per body axis (sensor_combined, Welch, Hann "
            "window): peaks show propeller and frame vibration.")


def _modes(s: _Sections, flight: Flight) -> None:
    s.heading("Flight modes", "modes")
    status = _stream(s.book, flight, "status", {"nav_state": "nav_state", "arming_state": "arming_state"})
    if status is None or not flight.meta.modes:
        s.missing("No flight-mode data in this log (vehicle_status).")
        return
    s.chart(Chart("mode-timeline", [Panel("nav_state", [Line(status, "t", "nav_state", "nav_state", LOGGED,
                                                              kind="step")])], panel_height=130),
            "Flight-mode timeline", "PX4 vehicle_status.nav_state over time (the table lists the names).")
    rows = "".join(f"<tr><td class='name'>{escape(m.name)}</td><td>{m.nav_state}</td><td>{m.start:.2f}</td>"
                   f"<td>{m.end:.2f}</td><td>{m.end - m.start:.2f}</td></tr>" for m in flight.meta.modes)
    s.html("<table id='modes'><tr><th class='name'>mode</th><th>nav_state</th><th>from [s]</th><th>to [s]</th>"
           f"<th>duration [s]</th></tr>{rows}</table>")


def _estimator(s: _Sections, flight: Flight) -> None:
    s.heading("Estimator flags and warnings", "estimator")
    meta = flight.meta
    items = [escape(w) for w in meta.warnings]
    if meta.dropouts and not any("dropout" in w for w in meta.warnings):
        items.append(f"{meta.dropouts} logging dropouts, {meta.dropout_ms:.0f} ms lost")
    s.html("<ul id='warnings'>" + ("".join(f"<li>{w}</li>" for w in items) or "<li>none</li>") + "</ul>")
    position = flight.streams["position"]
    valid = {f: f for f in ("xy_valid", "z_valid", "v_xy_valid", "v_z_valid") if f in position}
    panels = []
    if valid:
        src = _stream(s.book, flight, "position", valid)
        panels.append(Panel("valid (1) / invalid (0)", [Line(src, "t", f, f, group_style(i)[0], kind="step")
                                                        for i, f in enumerate(valid)]))
    est = flight.streams.get("estimator")
    if est is not None:
        flags = {f: f for f in ("filter_fault_flags", "gps_check_fail_flags", "innovation_check_flags") if f in est}
        src = _stream(s.book, flight, "estimator", flags)
        panels.append(Panel("flags (bit field)", [Line(src, "t", f, f, group_style(i)[0], kind="step")
                                                  for i, f in enumerate(flags)]))
    else:
        s.missing("No estimator status in this log (estimator_status).")
    if not panels:
        s.missing("No estimator validity flags in this log (vehicle_local_position.xy_valid ...).")
        return
    s.chart(Chart("estimator", panels, panel_height=130), "Estimator flags",
            "Position and velocity validity (vehicle_local_position) and the estimator's fault, GPS-check and "
            "innovation-check bit fields (estimator_status; 0 = no fault).")


def _metrics(s: _Sections, flight: Flight, window: Window) -> None:
    from flightlab.analysis.metrics import flight_metrics

    s.heading("Metrics", "metrics")
    if window.kind == "reference" and not flight.meta.reference_segments:
        s.missing("No position-setpoint segment in this log: no tracking metrics.")
        return
    metrics = flight_metrics(flight, window)
    rows = "".join(f"<tr><td class='name'>{escape(k)}</td><td>{v:.4g}</td></tr>" for k, v in metrics.items()
                   if isinstance(v, (int, float)) and np.isfinite(v))
    s.html(f"<p class='note'>Over {escape(window.describe())}; IAE in the paper's convention (sum of "
           f"|e<sub>k</sub>| at 100 Hz).</p><table id='metrics'><tr><th class='name'>metric</th><th>value</th></tr>"
           f"{rows}</table>")


def _value(value) -> str:
    """A parameter value as PX4 shows it (floats to 6 significant digits)."""
    return f"{value:.6g}" if isinstance(value, float) else str(value)


def _parameters(s: _Sections, flight: Flight) -> None:
    s.heading("Parameters that differ from their defaults", "parameters")
    params, defaults = flight.meta.parameters, flight.meta.parameter_defaults
    if not defaults:
        s.missing(f"Defaults not in log. The log carries no default parameter values (older PX4 or another writer): "
                  f"{len(params)} parameters logged, none can be compared.")
        return
    changed = [(k, _value(v), _value(defaults[k])) for k, v in sorted(params.items())
               if k in defaults and defaults[k] != v]
    if not changed:
        s.missing("Every logged parameter has its default value.")
        return
    rows = "".join(f"<tr><td class='name'>{escape(k)}</td><td>{escape(v)}</td><td>{escape(d)}</td></tr>"
                   for k, v, d in changed)
    s.html(f"<table id='parameters'><tr><th class='name'>parameter</th><th>value</th><th>default</th></tr>"
           f"{rows}</table>")


OWN_CONTROLLER = "the vehicle's own controller"


def pwm_match(flight: Flight, controller: str, replay_summary: dict) -> str:
    """The share of replayed motor PWM within 1 % of the logged, or why the two are not compared:
    no PWM logged, outputs that are not PWM (DShot, UAVCAN ranges), a flight flown by another
    controller than the replayed one, or no sample where both exist."""
    m = flight.meta
    if "pwm" not in flight.streams:
        if not m.output_choice or m.output_choice.startswith("no actuator_outputs"):
            return "not compared: no PWM logged"
        return f"not compared: outputs are not PWM ({m.output_choice})"
    if m.controller != controller:
        return f"not compared: flown by another controller ({m.controller or OWN_CONTROLLER})"
    value = replay_summary.get("within_1pct_all")
    if value is None or not np.isfinite(value):
        return "not compared: no sample with both the replayed and the logged PWM"
    return f"{100 * value:.1f} %"


def _summary(flight: Flight, controller: str, replay_summary: dict | None) -> str:
    m = flight.meta
    rows = [("file", Path(m.source).name), ("format", m.format), ("vehicle", m.vehicle_type),
            ("firmware", m.firmware or "–"), ("hardware", m.hardware or "–"),
            ("start (UTC)", m.start_time_utc or "–"), ("duration", f"{m.duration_s:.1f} s"),
            ("flown by", m.controller or OWN_CONTROLLER), ("replayed controller", controller),
            ("sha256", m.sha256)]
    if replay_summary is not None:
        rows.append(("replayed PWM within 1 % of logged", pwm_match(flight, controller, replay_summary)))
    body = "".join(f"<tr><td class='name'>{escape(k)}</td><td style='text-align:left'>{escape(str(v))}</td></tr>"
                   for k, v in rows)
    return f"<table id='summary'>{body}</table>"


def build_flight_report(log: str | Path | Flight, output: str | Path | None = None, controller: str | None = None, *,
                        settings: TaskSettings | None = None, interactive: bool = True,
                        command_line: str | None = None, site: Site | None = None, **overrides: Any) -> Path:
    """Write the single-flight report of one log.

    Parameters
    ----------
    log : str, Path or Flight
        ULog (``.ulg``, ``.ulg.gz``) or MCAP file, or its flight read already.
    output : str or Path, optional
        HTML file (default ``reports/<log name>-report.html``).
    controller : str, optional
        Controller to replay (a name of :mod:`flightlab.registry`); default: the log's own,
        else the registry's fallback.
    settings : TaskSettings, optional
        Its ``window`` (of the metrics), ``cache_dir`` (of parses and replays; None: parse the file
        and replay), ``mapping`` (default: the folder's ``flightlab-mapping.toml``) and ``reader``.
    interactive : bool
        Bokeh figures; False: static SVG and no script.
    command_line : str, optional
        Shown under provenance.
    site : Site, optional
        The page's place in a site of pages (shared script file, links, decimation).
    **overrides
        Fields of ``settings`` to replace (:func:`flightlab.analysis.task.settings_with`).

    Returns
    -------
    Path
        The report written.
    """
    settings = settings_with(settings, **overrides)
    cache_dir = settings.cache_dir
    if isinstance(log, Flight):
        flight, log = log, Path(log.meta.source)
    else:
        log = Path(log)
        flight = load_cached(log, cache_dir, settings.mapping, settings.reader)
    # before the replay imports numba, after which a ULog walk starts numba's compiled code
    raw = read_flight_topics(log)
    controller = controller or controller_for(flight.meta.controller)
    output = Path(output) if output else Path("reports") / f"{log.name}-report.html"
    s = _Sections(Book())
    _tracking(s, flight)
    _against_setpoint(s, flight, "attitude", "Attitude", "attitude", "attitude_setpoint",
                      (("roll", "roll_sp", "roll"), ("pitch", "pitch_sp", "pitch"), ("yaw", "yaw_sp", "yaw")),
                      "deg", "vehicle_attitude_setpoint")
    _against_setpoint(s, flight, "rates", "Rates", "rates", "rates_setpoint",
                      (("p", "p_sp", "roll rate"), ("q", "q_sp", "pitch rate"), ("r", "r_sp", "yaw rate")),
                      "deg/s", "vehicle_rates_setpoint")
    replay_summary = _motors(s, flight, controller, cache_dir)
    replay_section(s, log, flight.meta.controller)
    _setpoints(s, flight)
    _battery(s, flight)
    _vibration(s, flight)
    _modes(s, flight)
    _estimator(s, flight)
    flight_review_sections(s, flight, raw)
    _metrics(s, flight, settings.window)
    _parameters(s, flight)
    rendered = render_charts(s.charts(), s.book, interactive, site=site)
    made = provenance_html(provenance(command_line))
    intro = _summary(flight, controller, replay_summary)
    html = page(f"flightlab flight report: {log.name}", intro, s.render(rendered.bodies) + [made], rendered,
                site)
    return write_atomic(output, lambda p: p.write_text(html, encoding="utf-8"))
