"""Chosen flights overlaid: ``flightlab report A.ulg B.ulg [C.ulg ...]``.

Two or more flights on one time base, aligned at take-off (the first climb) or at the first
position setpoint: positions with their references, velocities, attitude, tracking errors
and the thrust and torque setpoints, one colour and dash per flight; and a summary table per
flight (duration, alignment, firmware, controller, IAE per axis where the flight has a
reference) with the parameters whose values differ between the flights.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from html import escape
from pathlib import Path
from typing import Any

import numpy as np

from flightlab.analysis.metrics import flight_metrics
from flightlab.analysis.task import TaskSettings, settings_with
from flightlab.atomic import write_atomic
from flightlab.errors import ConfigError, FlightlabError
from flightlab.flight import Flight
from flightlab.io.cache import load_cached
from flightlab.report.charts import REFERENCE_STYLE, Book, Chart, Line, Panel, group_style
from flightlab.report.decimate import decimated_book
from flightlab.report.page import figure_html, page, provenance, provenance_html, render_charts

ALIGNMENTS = ("takeoff", "setpoint")
"""``--align``: the event every flight's time axis starts at (t = 0)."""

CLIMB_M = 0.5
"""A take-off is a climb of this much [m] above the lowest altitude so far."""

LIFT_M = 0.1
"""The take-off itself: the last sample before the climb still within this much [m] of the lowest altitude."""

FAMILIES = (
    ("positions", "Positions", [("x", "x_ref", "x [m]"), ("y", "y_ref", "y [m]"), ("z", "z_ref", "z [m]")],
     "Estimated position per axis (x North, y East, z up); each flight's reference dotted in its colour."),
    ("velocities", "Velocities", [("vx", None, "vx [m/s]"), ("vy", None, "vy [m/s]"), ("vz", None, "vz [m/s]")],
     "Estimated velocity per axis."),
    ("attitude", "Attitude", [("roll_deg", None, "roll [deg]"), ("pitch_deg", None, "pitch [deg]"),
                              ("yaw_deg", None, "yaw [deg]")], "Estimated attitude (PX4 roll, pitch, yaw)."),
    ("errors", "Tracking errors", [("e_x", None, "x error [m]"), ("e_y", None, "y error [m]"),
                                   ("e_z", None, "z error [m]")], "Estimated minus reference position."),
    ("controls", "Controls", [("thrust_sp", None, "thrust [0..1]"), ("torque_sp_x", None, "roll torque [-1..1]"),
                              ("torque_sp_y", None, "pitch torque [-1..1]"),
                              ("torque_sp_z", None, "yaw torque [-1..1]")],
     "Normalised collective thrust and body torque setpoints."),
)
"""Overlay figures: key, title, (column, reference column, y label) per panel, caption."""


def takeoff_time(flight: Flight) -> float | None:
    """Time [s] of the take-off: the start of the first climb of :data:`CLIMB_M` above the lowest
    altitude before it (the last sample within :data:`LIFT_M` of that low); None if it never climbs."""
    position = flight.streams["position"]
    t, z = position["t"].to_numpy(), position["z"].to_numpy(dtype=np.float64)
    keep = np.isfinite(z)
    t, z = t[keep], z[keep]
    if not len(z):
        return None
    height = z - np.minimum.accumulate(z)
    climbed = np.flatnonzero(height > CLIMB_M)
    if not len(climbed):
        return None
    low = np.flatnonzero(height[:climbed[0]] <= LIFT_M)
    return float(t[low[-1]] if len(low) else t[0])


def setpoint_time(flight: Flight) -> float | None:
    """Time [s] of the first full position setpoint; None without one."""
    reference = flight.streams.get("reference")
    if reference is None:
        return None
    full = np.isfinite(reference[["x_ref", "y_ref", "z_ref"]].to_numpy(dtype=np.float64)).all(axis=1)
    return float(reference["t"].to_numpy()[full][0]) if full.any() else None


def alignment(flight: Flight, align: str) -> tuple[float, str]:
    """The time [s] that becomes t = 0 and how it was found (the log's start where the event is missing)."""
    found = takeoff_time(flight) if align == "takeoff" else setpoint_time(flight)
    if found is None:
        what = f"no climb of {CLIMB_M} m" if align == "takeoff" else "no position setpoint"
        return 0.0, f"{what}: at the log's start"
    return found, f"{'take-off' if align == 'takeoff' else 'first setpoint'} at {found:.2f} s"


@dataclass
class Overlaid:
    """One flight of the overlay: its name, flight, the time [s] that became t = 0, and why."""

    name: str
    flight: Flight
    offset: float
    note: str


def overlay_columns(flight: Flight, offset: float) -> dict[str, np.ndarray]:
    """The flight on its 100 Hz grid with time shifted by ``offset`` [s], angles in degrees and
    the tracking errors: every column :data:`FAMILIES` draws."""
    table = flight.table()
    out = {"t": table["t"].to_numpy() - offset}
    for _, _, panels, _ in FAMILIES:
        for column, reference, _ in panels:
            for name in (column, reference):
                if name is None or name in out:
                    continue
                if name.endswith("_deg"):
                    out[name] = np.degrees(table[name[:-4]].to_numpy(dtype=np.float64))
                elif name.startswith("e_"):
                    axis = name[2:]
                    out[name] = table[axis].to_numpy(dtype=np.float64) - table[f"{axis}_ref"].to_numpy(np.float64)
                elif name in table:
                    out[name] = table[name].to_numpy(dtype=np.float64)
    return out


def overlay_charts(book: Book, flights: list[Overlaid]) -> list[tuple[str, str, str, Chart]]:
    """The overlay figures (key, label, caption, chart), without panels no flight has data for."""
    sources = [book.add(f"flight{i}", overlay_columns(f.flight, f.offset)) for i, f in enumerate(flights)]
    out = []
    for key, title, panels, caption in FAMILIES:
        drawn = []
        for column, reference, ylabel in panels:
            lines = []
            for i, (f, source) in enumerate(zip(flights, sources)):
                color, dash = group_style(i)
                cols = book.sources[source]
                if column in cols and np.isfinite(cols[column]).any():
                    lines.append(Line(source, "t", column, f.name, color, dash, 1.2))
                if reference and reference in cols and np.isfinite(cols[reference]).any():
                    lines.append(Line(source, "t", reference, f"{f.name} reference", color, REFERENCE_STYLE[1], 0.9))
            if lines:
                drawn.append(Panel(ylabel, lines))
        if drawn:
            out.append((key, title, caption, Chart(key, drawn, xlabel="time since alignment [s]")))
    return out


def changed_parameters(flights: list[Overlaid]) -> list[tuple[str, list[Any]]]:
    """The parameters whose values differ between the flights (missing in a flight: None), by name."""
    names = sorted(set().union(*(f.flight.meta.parameters for f in flights)))
    rows = []
    for name in names:
        values = [f.flight.meta.parameters.get(name) for f in flights]
        if any(v != values[0] for v in values[1:]):
            rows.append((name, values))
    return rows


def _iae(flight: Flight, settings: TaskSettings) -> list[str]:
    """IAE per axis in the paper's convention, or a dash where the flight has no reference."""
    if settings.window.kind == "reference" and not flight.meta.reference_segments:
        return ["–"] * 3
    try:
        metrics = flight_metrics(flight, settings.window)
    except FlightlabError:
        return ["–"] * 3
    return [f"{metrics[f'iae_paper_{a}']:.1f}" if np.isfinite(metrics.get(f"iae_paper_{a}", np.nan)) else "–"
            for a in "xyz"]


def summary_html(flights: list[Overlaid], settings: TaskSettings) -> str:
    """Per flight: duration, alignment, firmware, controller, IAE per axis; then the changed parameters."""
    heads = ["flight", "duration [s]", "aligned", "firmware", "controller", "IAE x", "IAE y", "IAE z"]
    rows = []
    for i, f in enumerate(flights):
        m = f.flight.meta
        color, _ = group_style(i)
        cells = [f"<span style='color:{color}'>■</span> {escape(f.name)}", f"{m.duration_s:.1f}", escape(f.note),
                 escape(m.firmware or "–"), escape(m.controller or "own"), *_iae(f.flight, settings)]
        rows.append("<tr>" + "".join(f"<td class='name'>{c}</td>" if j in (0, 2, 3, 4) else f"<td>{c}</td>"
                                     for j, c in enumerate(cells)) + "</tr>")
    table = ("<table id='flights'><tr>" + "".join(f"<th>{h}</th>" for h in heads) + "</tr>" + "".join(rows)
             + "</table>")
    changed = changed_parameters(flights)
    if not changed:
        params = "<p class='note' id='parameters'>Every parameter has the same value in every flight.</p>"
    else:
        body = "".join("<tr><td class='name'>" + escape(name) + "</td>"
                       + "".join(f"<td>{'–' if v is None else escape(f'{v:.6g}' if isinstance(v, float) else str(v))}"
                                 "</td>" for v in values) + "</tr>" for name, values in changed)
        head = "".join(f"<th>{escape(f.name)}</th>" for f in flights)
        params = (f"<details{' open' if len(changed) <= 30 else ''}><summary>{len(changed)} parameters differ "
                  f"between the flights</summary><div class='scroll'><table id='parameters'><tr><th>parameter</th>"
                  f"{head}</tr>{body}</table></div></details>")
    return f"<h2>Flights</h2>{table}<h2>Changed parameters</h2>{params}"


def build_overlay_report(logs: Sequence[str | Path], output: str | Path, *, align: str = "takeoff",
                         settings: TaskSettings | None = None, interactive: bool = True,
                         command_line: str | None = None, **overrides: Any) -> Path:
    """Overlay two or more flights on one time base and write the page.

    Parameters
    ----------
    logs : sequence of str or Path
        ULog (``.ulg``, ``.ulg.gz``) or MCAP files, at least two.
    output : str or Path
        HTML file.
    align : {"takeoff", "setpoint"}
        The event at t = 0 of every flight (:data:`ALIGNMENTS`): the take-off (:func:`takeoff_time`)
        or the first position setpoint; a flight without it starts at its log's start (the table says so).
    settings : TaskSettings, optional
        Its ``window`` (of the IAE), ``cache_dir``, ``mapping`` and ``reader``.
    interactive : bool
        Bokeh figures; False: static SVG and no script.
    command_line : str, optional
        Shown under provenance.
    **overrides
        Fields of ``settings`` to replace.

    Returns
    -------
    Path
        The page written.

    Raises
    ------
    ConfigError
        Fewer than two logs, or an unknown ``align``.
    FlightlabError
        A log that cannot be read (naming it).
    """
    if align not in ALIGNMENTS:
        raise ConfigError(None, f"unknown alignment {align!r} (use {', '.join(ALIGNMENTS)})")
    if len(logs) < 2:
        raise ConfigError(None, "overlaying flights needs at least two logs")
    settings = settings_with(settings, **overrides)
    flights = []
    for log in logs:
        flight = load_cached(Path(log), settings.cache_dir, settings.mapping, settings.reader)
        flights.append(Overlaid(Path(log).name, flight, *alignment(flight, align)))
    book = Book()
    figures = overlay_charts(book, flights)
    charts = [chart for *_, chart in figures]
    rendered = render_charts(charts, decimated_book(book, charts), interactive)
    sections = [summary_html(flights, settings), "<h2>Overlays</h2>"]
    sections += [figure_html(key, label, caption, rendered.bodies[key]) for key, label, caption, _ in figures]
    files = "".join(f"<li><code>{escape(str(log))}</code>: sha256 <code>{escape(f.flight.meta.sha256)}</code></li>"
                    for log, f in zip(logs, flights))
    sections.append(provenance_html(provenance(command_line), [f"aligned at: {escape(align)}", f"<ul>{files}</ul>"]))
    event = "take-off (the first climb)" if align == "takeoff" else "the first position setpoint"
    intro = (f"<p class='note'>{len(flights)} flights on one time base: t = 0 at each flight's {event}; the "
             "legend names the flights (click an entry to hide it).</p>")
    html = page(f"flightlab flights overlaid: {', '.join(f.name for f in flights)}", intro, sections, rendered)
    return write_atomic(Path(output), lambda p: p.write_text(html, encoding="utf-8"))
