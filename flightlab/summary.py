"""Human-readable and JSON summaries of a Flight (what ``flightlab info`` prints)."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from flightlab.flight import Flight


def summary_dict(flight: Flight) -> dict[str, Any]:
    """Metadata plus streams with their sample counts and rates, JSON-ready."""
    out = flight.meta.to_dict()
    rates = flight.stream_rates()
    out["streams"] = {name: {"samples": len(flight.columns(name)["t"]), "rate_hz": round(rates[name], 2),
                             "columns": [c for c in flight.columns(name) if c != "t"]}
                      for name in sorted(flight.stream_names)}
    return out


def summary_text(flight: Flight) -> str:
    """A readable multi-line summary of one flight."""
    m = flight.meta
    rates = flight.stream_rates()
    rows: list[tuple[str, str]] = [
        ("format", f"{m.format} (read by {m.reader}), sha256 {m.sha256[:16]}"),
        ("vehicle", f"{m.vehicle_type}" + (f" ({m.hardware})" if m.hardware else "")),
        ("firmware", m.firmware or "unknown"),
        ("start", f"{m.start_time_utc} UTC" if m.start_time_utc else "unknown (no GPS time)"),
        ("duration", f"{m.duration_s:.2f} s"),
    ]
    if m.controller:
        rows.append(("controller", m.controller))
    if m.mapping:
        rows.append(("mapping", m.mapping))
    sim = {k[len("flightlab_"):]: v for k, v in m.info.items()
           if k.startswith("flightlab_") and k != "flightlab_controller"}
    conditions = sim.pop("conditions", None)
    if sim:
        rows.append(("simulation", ", ".join(f"{k}={v}" for k, v in sorted(sim.items()))))
    if conditions:
        rows.append(("conditions", _conditions_line(conditions)))
    rows.append(("streams", ", ".join(f"{n} {len(flight.columns(n)['t'])} @ {rates[n]:.1f} Hz"
                                      for n in sorted(flight.stream_names))))
    rows.append(("modes", ", ".join(f"{s.name} {s.start:.1f}-{s.end:.1f} s" for s in m.modes) or "none logged"))
    rows.append(("setpoints", ", ".join(f"{a:.1f}-{b:.1f} s" for a, b in m.reference_segments)
                 or "no position-setpoint segments"))
    rows.append(("pwm outputs", m.output_choice or "none"))
    lines = [Path(m.source).name]
    lines += [f"  {k:<12} {v}" for k, v in rows]
    if m.info.get("mcap_channels"):
        lines.append("  channels")
        lines += [f"    - {c}" for c in m.info["mcap_channels"]]
    if m.warnings:
        lines.append("  warnings")
        lines += [f"    - {w}" for w in m.warnings]
    return "\n".join(lines)


def _conditions_line(text: str) -> str:
    """The drawn campaign conditions that matter most, in one line (the full set is in --json)."""
    try:
        c = json.loads(text)
        wind, gps, bat = c.get("wind", {}), c.get("gps", {}), c.get("battery", {})
        parts = [f"wind {wind.get('mean_speed', 0):.2f} m/s from {wind.get('direction', 0):.0f} deg",
                 f"{len(c.get('gusts', []))} gusts",
                 f"GPS jitter {gps.get('jitter', 0):.2f} m, slow error {gps.get('bias', 0):.2f} m",
                 f"battery {bat.get('resting_voltage', 0):.2f} V/cell, {1000 * bat.get('resistance', 0):.1f} mOhm"]
        if "airframe" in c:
            parts.append(f"airframe {c['airframe']}")
        parts += [f"{e.get('type', '?').replace('_', ' ')} at {e.get('time', 0):g} s "
                  f"({', '.join(f'{k} {v:g}' for k, v in e.items() if k not in ('type', 'time'))})"
                  for e in c.get("events", [])]
        return ", ".join(parts)
    except (ValueError, TypeError, AttributeError):
        return "unreadable"
