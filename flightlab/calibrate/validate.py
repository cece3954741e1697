"""Validation: a real log beside the simulator flying its own setpoints on the calibrated vehicle.

The simulator flies the log's ``trajectory_setpoint`` sequence over its flight (positions the
log leaves unset, velocity-controlled stretches of POSCTL, are the vehicle's own estimated
track) with the ``px4`` controller and the log's own PX4 parameters, on the campaign calibrated
from the other logs (leave one out), with the raw sensors kept. Both logs then go through the
same statistics (:func:`flight_statistics`), and each is shown with the ratio sim/real.
"""
from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import signal

from flightlab.calibrate.segments import find_segments, held, seconds
from flightlab.errors import MissingDataError
from flightlab.io.ulog.topics import RawTopics, read_topics
from flightlab.mission import Mission, sampled_mission

TOPICS = ("trajectory_setpoint", "vehicle_local_position", "vehicle_attitude", "vehicle_angular_velocity",
          "vehicle_thrust_setpoint", "actuator_motors", "actuator_controls_0", "estimator_innovations",
          "ekf2_innovations", "vehicle_land_detected", "vehicle_status", "sensor_combined")

SETPOINT = {"new": ("position[0]", "position[1]", "position[2]", "yaw"), "old": ("x", "y", "z", "yaw")}


@dataclass(frozen=True)
class Statistic:
    """One statistic of the real and the simulated flight (None where a log lacks its topic)."""

    name: str
    unit: str
    real: float | None
    sim: float | None

    @property
    def ratio(self) -> float | None:
        """sim / real."""
        return self.sim / self.real if self.real and self.sim is not None else None


MANUAL_MODES = {0: "MANUAL", 1: "ALTCTL", 10: "ACRO", 15: "STAB"}
"""``vehicle_status.nav_state`` of modes flown on attitude setpoints, which the simulator cannot replay."""


def _window(raw: RawTopics) -> tuple[float, float]:
    flying = [s for s in find_segments(raw) if s.kind in ("hover", "manoeuvre")]
    if not flying:
        raise MissingDataError(raw.source, "no flight (hover or manoeuvre segment) to validate against")
    start, end = flying[0].start, flying[-1].end
    status = raw.table("vehicle_status")
    if status is not None:
        nav = held(np.arange(start, end, 0.1), status, "nav_state").astype(int)
        manual = sorted({MANUAL_MODES[n] for n in nav if n in MANUAL_MODES})
        if np.isin(nav, list(MANUAL_MODES)).mean() > 0.5:
            raise MissingDataError(raw.source, f"flown in {'/'.join(manual)} on attitude setpoints: flying them is not "
                                   "supported, only position setpoints are validated")
    return start, end


def setpoint_mission(raw: RawTopics, start: float, end: float) -> Mission:
    """The log's position setpoints over [start, end] as a mission (paper frame, t = 0 at ``start``)."""
    sp, lpos = raw.table("trajectory_setpoint"), raw.table("vehicle_local_position")
    if sp is None or lpos is None:
        raise MissingDataError(raw.source, "no trajectory_setpoint or vehicle_local_position: no setpoints to fly")
    fields = SETPOINT["new"] if "position[0]" in sp else SETPOINT["old"]
    t = np.arange(start, end, 0.01)
    own = np.column_stack([held(t, lpos, k).astype(float) for k in ("x", "y", "z")])
    pos = np.column_stack([held(t, sp, k).astype(float) for k in fields[:3]])
    pos = np.where(np.isfinite(pos), pos, own) * np.array([1.0, 1.0, -1.0])
    yaw = held(t, sp, fields[3]).astype(float)
    yaw0 = float(yaw[np.isfinite(yaw)][0]) if np.any(np.isfinite(yaw)) else 0.0
    return sampled_mission(f"setpoints of {Path(raw.source).name}", t, pos, yaw0)


def _band_power(x: np.ndarray, dt: float, low: float, high: float) -> float:
    f, p = signal.welch(x - x.mean(), fs=1.0 / dt, nperseg=min(256, len(x)))
    band = (f >= low) & (f <= high)
    return float(np.sum(p[band]) * (f[1] - f[0]))


def flight_statistics(raw: RawTopics, start: float, end: float) -> dict[str, float | None]:
    """Tracking, attitude, rate, thrust, motor and innovation statistics over [start, end] of a log."""
    out: dict[str, float | None] = {}
    t = np.arange(start, end, 0.02)
    sp, lpos = raw.table("trajectory_setpoint"), raw.table("vehicle_local_position")
    fields = SETPOINT["new"] if sp is not None and "position[0]" in sp else SETPOINT["old"]
    for a, axis in enumerate("xyz"):
        if sp is None or lpos is None:
            out[f"position error std {axis}"] = None
            continue
        e = held(t, lpos, axis).astype(float) - held(t, sp, fields[a]).astype(float)
        out[f"position error std {axis}"] = float(np.std(e[np.isfinite(e)])) if np.isfinite(e).sum() > 10 else None
    att = raw.table("vehicle_attitude")
    if att is not None:
        q = np.column_stack([held(t, att, f"q[{i}]").astype(float) for i in range(4)])
        roll = np.arctan2(2 * (q[:, 0] * q[:, 1] + q[:, 2] * q[:, 3]), 1 - 2 * (q[:, 1] ** 2 + q[:, 2] ** 2))
        pitch = np.arcsin(np.clip(2 * (q[:, 0] * q[:, 2] - q[:, 3] * q[:, 1]), -1, 1))
        out["roll std"], out["pitch std"] = float(np.std(roll)), float(np.std(pitch))
    rate = raw.table("vehicle_angular_velocity")
    if rate is not None:
        tr = seconds(rate)
        inside = (tr >= start) & (tr < end)
        dt = float(np.median(np.diff(tr)))
        for a, axis in enumerate(("roll", "pitch")):
            out[f"{axis} rate power 1-10 Hz"] = _band_power(np.asarray(rate[f"xyz[{a}]"], float)[inside], dt, 1.0, 10.0)
    thrust = raw.table("vehicle_thrust_setpoint")
    if thrust is not None:
        th = -held(t, thrust, "xyz[2]").astype(float)
        out["thrust mean"] = float(np.mean(th))
        out["thrust power 1-10 Hz"] = _band_power(th, 0.02, 1.0, 10.0)
    motors = raw.table("actuator_motors")
    if motors is not None:
        m = np.mean([held(t, motors, f"control[{i}]").astype(float) for i in range(4)], axis=0)
        d = np.std([held(t, motors, f"control[{i}]").astype(float) for i in range(4)], axis=0)
        out["motor command power 1-10 Hz"] = _band_power(m, 0.02, 1.0, 10.0)
        out["motor differential std"] = float(np.mean(d))
    innov = raw.table("estimator_innovations")
    if innov is not None and "gps_hpos[0]" in innov:
        x = np.asarray(innov["gps_hpos[0]"], float)
        x = x[(seconds(innov) >= start) & (seconds(innov) < end) & (x != 0)]
        out["GPS position innovation std"] = float(np.std(x)) if len(x) > 10 else None
    return out


UNITS = {"position error std": "m", "roll std": "rad", "pitch std": "rad", "rate power": "(rad/s)^2",
         "thrust mean": "normalised", "thrust power": "normalised^2", "motor command power": "normalised^2",
         "motor differential std": "normalised", "GPS position innovation std": "m"}


def log_mission(log: str | Path) -> Mission:
    """The position setpoints of ``log``'s flight as a mission (``simulate --setpoints LOG``)."""
    raw = read_topics(log, TOPICS)
    return setpoint_mission(raw, *_window(raw))


def validate(log: str | Path, campaign: str | Path | None,
             seed: int = 0) -> tuple[list[Statistic], Path, float | None]:
    """Fly ``log``'s setpoints with px4 and its parameters on ``campaign``; the statistics side by side.

    Returns the statistics, the simulated log (kept in a temporary folder) and the time the
    simulated flight crashed [s] (None if it flew to the end; the statistics then cover the part flown).
    """
    from flightlab.io.px4_gains import gains_from_log
    from flightlab.io.simlog import write_sim_log
    from flightlab.sim.runner import fly_run, prepare_run

    raw = read_topics(log, TOPICS)
    start, end = _window(raw)
    mission = setpoint_mission(raw, start, end)
    run = prepare_run(mission=mission, campaign=str(campaign) if campaign else "paper-outdoor", seed=seed)
    result = fly_run("px4", gains_from_log(log), run, keep_sensors=True)
    sim_path = Path(tempfile.mkdtemp(prefix="flightlab-validate-")) / f"sim-{Path(log).name.split('.')[0]}.ulg"
    write_sim_log(result, sim_path)
    sim_raw = read_topics(sim_path, TOPICS)
    real = flight_statistics(raw, start, end)
    s0 = float(seconds(sim_raw.table("vehicle_local_position"))[0])
    sim = flight_statistics(sim_raw, s0, s0 + float(result.t[-1]))
    stats = []
    for name in real:
        unit = next((u for k, u in UNITS.items() if k in name), "")
        stats.append(Statistic(name, unit, real[name], sim.get(name)))
    return stats, sim_path, result.crashed_at
