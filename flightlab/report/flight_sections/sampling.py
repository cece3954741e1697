"""Sampling regularity: the interval between logged sensor samples and the estimator's time slip."""
from __future__ import annotations

import numpy as np

from flightlab.io.ulog.topics import RawTopics
from flightlab.report.charts import Chart, Line, Panel, group_style
from flightlab.report.flight_sections.series import seconds, store


def sampling_section(s, raw: RawTopics, t0_us: int, dropouts: int, dropout_ms: float) -> None:
    """delta t between two logged sensor_combined samples [us] and the cumulative estimator time slip [us]."""
    s.heading("Sampling regularity of sensor data", "sampling")
    sensors = raw.table("sensor_combined")
    if sensors is None or len(sensors["timestamp"]) < 2:
        s.missing("No sensor samples in this log (sensor_combined).")
        return
    stamps = np.asarray(sensors["timestamp"]).astype(np.int64)
    delta = np.append(np.diff(stamps), 0).astype(np.float64)
    panels = [Panel("delta t [us]", [Line(store(s.book, "sampling/delta", seconds(stamps, t0_us), {"v": delta}),
                                          "t", "v", "delta t (between 2 logged samples)", group_style(0)[0])])]
    status = raw.table("estimator_status")
    if status is not None and "time_slip" in status:
        slip = np.asarray(status["time_slip"], dtype=np.float64) * 1e6
        panels.append(Panel("time slip [us]", [Line(store(s.book, "sampling/slip", seconds(status["timestamp"], t0_us),
                                                          {"v": slip}), "t", "v", "estimator time slip (cumulative)",
                                                    group_style(1)[0])]))
    s.chart(Chart("sampling", panels, panel_height=150), "Sampling regularity",
            f"Interval between logged sensor_combined samples (steady at the logging rate; spikes are lost "
            f"samples) and the estimator's cumulative time slip (estimator_status). The log has {dropouts} "
            f"logging dropouts ({dropout_ms:.0f} ms lost).")
