"""A PX4 log's raw topics -> every identified quantity, and the best supported value per campaign key."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from flightlab.calibrate.baro import baro_model
from flightlab.calibrate.gps import gps_model
from flightlab.calibrate.imu import imu_noise, vibration
from flightlab.calibrate.quantity import ModelFit, Quantity, Unsupported
from flightlab.calibrate.segments import Segment, find_segments
from flightlab.calibrate.thrust import hover_thrust, rotational_model
from flightlab.calibrate.wind import wind_model
from flightlab.errors import MissingDataError
from flightlab.io.ulog.topics import read_topics

TOPICS = ("sensor_combined", "vehicle_land_detected", "vehicle_status", "vehicle_local_position", "vehicle_air_data",
          "vehicle_gps_position", "estimator_innovations", "estimator_innovation_variances", "ekf2_innovations",
          "estimator_sensor_bias", "hover_thrust_estimate", "actuator_motors", "actuator_controls_0",
          "vehicle_angular_velocity", "vehicle_torque_setpoint", "wind", "wind_estimate")
"""Raw topics read; ``ekf2_innovations``, ``actuator_controls_0`` and ``wind_estimate`` are the older logs' names."""

STEPS = (imu_noise, vibration, baro_model, gps_model, hover_thrust, rotational_model, wind_model)


@dataclass
class LogCalibration:
    """What one log supports.

    Attributes
    ----------
    log : str
    simulated : bool
        A SITL or flightlab log: labelled simulated, not real.
    segments : list of Segment
    quantities : list of Quantity
    unsupported : list of Unsupported
    fits : list of ModelFit
        The identified models against the log, axis by axis (the model-error figure).
    """

    log: str
    simulated: bool
    segments: list[Segment] = field(default_factory=list)
    quantities: list[Quantity] = field(default_factory=list)
    unsupported: list[Unsupported] = field(default_factory=list)
    fits: list[ModelFit] = field(default_factory=list)


def calibrate_log(path: str | Path) -> LogCalibration:
    """Identify every quantity one ULog supports.

    Raises
    ------
    LogFormatError
        Not a readable ULog.
    MissingDataError
        The log has none of the topics (``sensor_combined`` at least).
    """
    raw = read_topics(path, TOPICS)
    if raw.table("sensor_combined") is None:
        raise MissingDataError(path, "no sensor_combined: not a PX4 flight log flightlab can calibrate from "
                               "(simulated logs carry it with simulate --sensors)")
    hw = str(raw.info.get("ver_hw", ""))
    simulated = "SITL" in hw.upper() or str(raw.info.get("sys_name", "")).startswith("flightlab")
    segments = find_segments(raw)
    out = LogCalibration(str(path), simulated, segments)
    kinds = ((Quantity, out.quantities), (Unsupported, out.unsupported), (ModelFit, out.fits))
    for step in STEPS:
        for item in step(raw, segments):
            next(found for kind, found in kinds if isinstance(item, kind)).append(item)
    return out


def best_per_key(results: list[LogCalibration]) -> dict[str, Quantity]:
    """Per campaign key, the estimate with the narrowest relative interval over the logs (bounds only
    where no estimate); simulated logs count only where no real one is given."""
    best: dict[str, Quantity] = {}
    real = [r for r in results if not r.simulated]
    results = real or results

    def width(q: Quantity) -> tuple[int, float]:
        rel = (q.ci[1] - q.ci[0]) / abs(q.value) if q.value else float("inf")
        return (1 if q.bound else 0, rel)

    for r in results:
        for q in r.quantities:
            if q.key and (q.key not in best or width(q) < width(best[q.key])):
                best[q.key] = q
    return best
