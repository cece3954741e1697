"""Flag sections: the estimator's health, timeout and check flags, and the failsafe flags.

Only flags set at some point are drawn (as in PX4 Flight Review), so a clean flight shows a
short chart that says so rather than dozens of zero lines.
"""
from __future__ import annotations

import numpy as np

from flightlab.io.ulog.topics import RawTopics
from flightlab.report.charts import Chart, Line, Panel, group_style
from flightlab.report.flight_sections.series import seconds, store

INNOVATION_BITS = (("velocity check", 0, 0x1), ("horizontal position check", 1, 0x1),
                   ("vertical position check", 2, 0x1), ("mag x, y, z checks", 3, 0x7), ("yaw check", 6, 0x1),
                   ("airspeed check", 7, 0x1), ("sideslip check", 8, 0x1), ("height to ground check", 9, 0x1),
                   ("optical flow x, y checks", 10, 0x3))
"""estimator_status.innovation_check_flags (older PX4): (label, first bit, mask)."""

ALWAYS_SET_IGNORED = ("auto_mission_missing", "offboard_control_signal_lost")
"""failsafe_flags fields left out when they are set throughout (no mission, no offboard link)."""


def _flag_chart(s, key: str, title: str, caption: str, name: str, stamps, t0_us: int,
                flags: list[tuple[str, np.ndarray]]) -> None:
    source = store(s.book, name, seconds(stamps, t0_us), {f"f{i}": v for i, (_, v) in enumerate(flags)})
    lines = [Line(source, "t", f"f{i}", label, *group_style(i), kind="step") for i, (label, _) in enumerate(flags)]
    s.chart(Chart(key, [Panel("flag value", lines)], panel_height=190), title, caption)


def estimator_flags(s, raw: RawTopics, t0_us: int) -> None:
    """Health and timeout flags (velocity, position, height bits) and, in older logs, the innovation
    check bits of estimator_status; the fault flags of estimator_status_flags set at some point."""
    s.heading("Estimator flags", "estimator-flags")
    status = raw.table("estimator_status")
    if status is None or "health_flags" not in status:
        s.missing("No estimator health flags in this log (estimator_status.health_flags).")
        return
    candidates = [("health flags (vel, pos, hgt)", status["health_flags"]),
                  ("timeout flags (vel, pos, hgt)", status.get("timeout_flags"))]
    if "innovation_check_flags" in status:
        bits = np.asarray(status["innovation_check_flags"]).astype(np.int64)
        candidates += [(label, (bits >> shift) & mask) for label, shift, mask in INNOVATION_BITS]
    flags = [(label, np.asarray(v, dtype=np.float64)) for label, v in candidates if v is not None and np.max(v) > 0]
    caption = ("Estimator health and timeout bits (1: velocity, 2: horizontal position, 4: height) and the "
               "innovation-check bits of older logs that are set at some point (estimator_status).")
    if not flags:
        flags = [(candidates[0][0], np.asarray(candidates[0][1], dtype=np.float64))]
        caption = "No estimator health, timeout or innovation-check flag is set in this flight (estimator_status)."
    _flag_chart(s, "estimator-flags", "Estimator flags", caption, "estimator_status/flags", status["timestamp"],
                t0_us, flags)
    faults = raw.table("estimator_status_flags")
    if faults is None:
        return
    set_faults = [(f, np.asarray(v, dtype=np.float64)) for f, v in faults.items()
                  if f.startswith(("fs_", "reject_")) and np.max(v) > 0]
    if set_faults:
        _flag_chart(s, "estimator-faults", "Estimator faults and rejections",
                    "Fault and measurement-rejection flags of the estimator set at some point "
                    "(estimator_status_flags).",
                    "estimator_status_flags/set", faults["timestamp"], t0_us, set_faults)
    else:
        s.missing("No estimator fault or rejection flag is set in this flight (estimator_status_flags).")


def failsafe_flags(s, raw: RawTopics, t0_us: int) -> None:
    """In failsafe, user took over (vehicle_status) and every failsafe_flags field set at some point."""
    s.heading("Failsafe flags", "failsafe-flags")
    status = raw.table("vehicle_status")
    charts = 0
    if status is not None and "failsafe" in status:
        flags = [(label, np.asarray(status[f], dtype=np.float64)) for f, label in
                 (("failsafe", "in failsafe"), ("failsafe_and_user_took_over", "user took over")) if f in status]
        _flag_chart(s, "failsafe-state", "Failsafe state", "Whether the vehicle is in failsafe and whether the user "
                    "took over (vehicle_status).", "vehicle_status/failsafe", status["timestamp"], t0_us, flags)
        charts += 1
    table = raw.table("failsafe_flags")
    if table is not None:
        set_flags = []
        for f, v in table.items():
            if f in ("timestamp",) or f.startswith("mode_req_") or np.max(v) < 1:
                continue
            if f in ALWAYS_SET_IGNORED and np.min(v) >= 1:
                continue
            set_flags.append((f.replace("_", " "), np.asarray(v, dtype=np.float64)))
        if set_flags:
            _flag_chart(s, "failsafe-flags", "Failsafe flags", "The failsafe conditions set at some point "
                        "(failsafe_flags).", "failsafe_flags/set", table["timestamp"], t0_us, set_flags)
            charts += 1
        else:
            s.missing("No failsafe condition is set in this flight (failsafe_flags).")
    elif charts:
        s.missing("No failsafe conditions in this log (failsafe_flags, PX4 1.14 and later).")
    if not charts and table is None:
        s.missing("No failsafe state in this log (vehicle_status.failsafe, failsafe_flags).")
