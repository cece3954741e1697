"""The wind the estimator saw: ``wind`` (v1.14+) or ``wind_estimate`` in flight."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from flightlab.calibrate.gps import effective_dof
from flightlab.calibrate.quantity import Quantity, Unsupported
from flightlab.calibrate.segments import Segment, seconds
from flightlab.io.ulog.topics import RawTopics


def wind_model(raw: RawTopics, segments: list[Segment]) -> list[Quantity | Unsupported]:
    """Mean wind speed and the direction it blows from, in flight."""
    topic = "wind" if raw.table("wind") is not None else "wind_estimate"
    w = raw.table(topic)
    flying = [s for s in segments if s.kind in ("hover", "manoeuvre")]
    if w is None or not flying:
        return [Unsupported("wind", raw.source, "no wind or wind_estimate" if w is None else "no flight", "wind.mean_speed")]
    t = seconds(w)
    use = np.zeros(len(t), bool)
    for s in flying:
        use |= s.mask(t)
    n, e = (np.asarray(w[k], float)[use] for k in ("windspeed_north", "windspeed_east"))
    if len(n) < 5 or np.all(n == 0) and np.all(e == 0):
        return [Unsupported("wind", raw.source, f"{topic} holds no estimate in flight (no airspeed or drag fusion)",
                            "wind.mean_speed")]
    speed = np.hypot(n, e)
    m = float(speed.mean())
    se = float(speed.std() / np.sqrt(effective_dof(speed)))
    direction = float(np.degrees(np.arctan2(-e.mean(), -n.mean())) % 360.0)
    src = f"{Path(raw.source).name} flight, {topic}"
    return [Quantity("mean wind speed", m, (max(m - 1.96 * se, 0.0), m + 1.96 * se), "m/s", src, "wind.mean_speed"),
            Quantity("wind direction (blowing from)", direction, (direction, direction), "deg", src, "wind.direction")]
