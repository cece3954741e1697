"""Validation: a real log beside the simulator flying its own setpoints on the calibrated vehicle.

The simulator flies the log's ``trajectory_setpoint`` sequence over its flight (positions the
log leaves unset, velocity-controlled stretches of POSCTL, are the vehicle's own estimated
track), or for a flight in a manual mode (STAB, ALTCTL, MANUAL) its attitude setpoints with the
altitude held on its own track, with the ``px4`` controller and the log's own PX4 parameters, on
the campaign calibrated from the other logs (leave one out), with the raw sensors kept. Both logs
then go through the same statistics (:func:`flight_statistics`), and each is shown with the ratio
sim/real.
"""
from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flightlab.analysis.spectrum import band_power
from flightlab.calibrate.gps import innovation_samples
from flightlab.calibrate.segments import find_segments, held, seconds
from flightlab.control.px4.attitude import dcm_z
from flightlab.errors import MissingDataError
from flightlab.frames import quaternion_to_euler, wrap_angle
from flightlab.io.ulog.topics import RawTopics, read_topics
from flightlab.mission import Mission, attitude_mission, sampled_mission
from flightlab.vehicle import GRAVITY

TOPICS = ("trajectory_setpoint", "vehicle_local_position", "vehicle_attitude", "vehicle_attitude_setpoint",
          "vehicle_angular_velocity",
          "vehicle_thrust_setpoint", "actuator_motors", "actuator_controls_0", "estimator_innovations",
          "estimator_innovation_variances", "ekf2_innovations", "vehicle_land_detected", "vehicle_status",
          "sensor_combined")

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


ATTITUDE_MODES = {0: "MANUAL", 1: "ALTCTL", 15: "STAB"}
"""``vehicle_status.nav_state`` of the modes whose sticks give an attitude setpoint: flown as an
attitude mission (:func:`attitude_setpoint_mission`)."""

RATE_MODES = {10: "ACRO"}
"""``vehicle_status.nav_state`` of the modes whose sticks give rate setpoints, which are not flown."""


def _window(raw: RawTopics) -> tuple[float, float, bool]:
    """The flight's span [s] and whether it was flown on attitude setpoints (most of it in
    :data:`ATTITUDE_MODES`)."""
    flying = [s for s in find_segments(raw) if s.kind in ("hover", "manoeuvre")]
    if not flying:
        raise MissingDataError(raw.source, "no flight (hover or manoeuvre segment) to validate against")
    start, end = flying[0].start, flying[-1].end
    status = raw.table("vehicle_status")
    if status is None:
        return start, end, False
    nav = held(np.arange(start, end, 0.1), status, "nav_state").astype(int)
    if np.isin(nav, list(RATE_MODES)).mean() > 0.5:
        raise MissingDataError(raw.source, "flown in ACRO on rate setpoints: flying them is not supported, only "
                               "position and attitude setpoints are flown")
    return start, end, bool(np.isin(nav, list(ATTITUDE_MODES)).mean() > 0.5)


def _sampled(t: np.ndarray, table: dict, field: str) -> np.ndarray:
    """``field`` of ``table`` linearly interpolated at ``t`` [s] between the samples' own times
    (a log keeps one in several of a topic's samples: holding them would make a staircase)."""
    return np.interp(t, seconds(table), np.asarray(table[field], dtype=np.float64))


def setpoint_mission(raw: RawTopics, start: float, end: float) -> Mission:
    """The log's position setpoints over [start, end] as a mission (paper frame, t = 0 at ``start``).

    Position and velocity feed-forward are the logged ``trajectory_setpoint`` (no feed-forward where
    its velocity is NaN); where its position is NaN (a velocity-controlled stretch of POSCTL), the
    vehicle's own estimated track and velocity."""
    sp, lpos = raw.table("trajectory_setpoint"), raw.table("vehicle_local_position")
    if sp is None or lpos is None:
        raise MissingDataError(raw.source, "no trajectory_setpoint or vehicle_local_position: no setpoints to fly")
    new = "position[0]" in sp
    fields = SETPOINT["new" if new else "old"]
    speeds = tuple(f"velocity[{a}]" for a in range(3)) if new else ("vx", "vy", "vz")
    t = np.arange(start, end, 0.01)
    flip = np.array([1.0, 1.0, -1.0])
    own = np.column_stack([_sampled(t, lpos, k) for k in ("x", "y", "z")])
    own_velocity = np.column_stack([_sampled(t, lpos, k) for k in ("vx", "vy", "vz")])
    pos = np.column_stack([_sampled(t, sp, k) for k in fields[:3]])
    feed = np.column_stack([_sampled(t, sp, k) if k in sp else np.full(len(t), np.nan) for k in speeds])
    given = np.isfinite(pos)
    pos = np.where(given, pos, own) * flip
    velocity = np.where(given, np.nan_to_num(feed), own_velocity) * flip
    yaw = held(t, sp, fields[3]).astype(float)
    yaw0 = float(yaw[np.isfinite(yaw)][0]) if np.any(np.isfinite(yaw)) else 0.0
    return sampled_mission(f"setpoints of {Path(raw.source).name}", t, pos, yaw0, velocity)


def attitude_setpoint_mission(raw: RawTopics, start: float, end: float) -> Mission:
    """A manual-mode flight's attitude setpoints over [start, end] as a mission (t = 0 at ``start``).

    The tilt of each ``vehicle_attitude_setpoint.q_d`` is the horizontal acceleration that gives
    it (``a = -g (z_N, z_E) / z_D`` for the setpoint's body z axis ``z``, as PositionControl turns
    an acceleration into a tilt), its yaw the heading; the altitude is held on the log's own
    estimated altitude, its climb rate the feed-forward, as ALTCTL holds it (a pilot's thrust stick
    does not carry over to another vehicle). Each is interpolated between its logged samples;
    samples that set no quaternion are left out.
    """
    att_sp, lpos = raw.table("vehicle_attitude_setpoint"), raw.table("vehicle_local_position")
    if att_sp is None or lpos is None or "q_d[0]" not in att_sp:
        raise MissingDataError(raw.source, "no vehicle_attitude_setpoint quaternion or vehicle_local_position: no "
                               "attitude setpoints to fly")
    valid = quaternions_set(att_sp)
    if valid.sum() < 2:
        raise MissingDataError(raw.source, "vehicle_attitude_setpoint sets no quaternion over the flight")
    q = np.column_stack([np.asarray(att_sp[f"q_d[{i}]"], dtype=np.float64)[valid] for i in range(4)])
    ts, q = seconds(att_sp)[valid], q / np.linalg.norm(q, axis=1, keepdims=True)
    body_z = dcm_z(q)
    acceleration = -GRAVITY * body_z[:, 0:2] / body_z[:, 2:3]
    yaw = np.unwrap(quaternion_to_euler(*q.T)[2])
    t = np.arange(start, end, 0.01)
    tilt = np.column_stack([np.interp(t, ts, acceleration[:, a]) for a in range(2)])
    return attitude_mission(f"attitude setpoints of {Path(raw.source).name}", t, tilt, -_sampled(t, lpos, "z"),
                            np.interp(t, ts, yaw), -_sampled(t, lpos, "vz"))


def flight_mission(raw: RawTopics) -> tuple[Mission, float, float]:
    """The mission a log's flight is flown as (its position setpoints, or its attitude setpoints in a
    manual mode) and the flight's span [s]."""
    start, end, attitude = _window(raw)
    build = attitude_setpoint_mission if attitude else setpoint_mission
    return build(raw, start, end), start, end


def log_mission(log: str | Path) -> Mission:
    """The setpoints of ``log``'s flight as a mission (``simulate --setpoints LOG``)."""
    return flight_mission(read_topics(log, TOPICS))[0]


def roll_pitch(t: np.ndarray, table: dict, field: str) -> tuple[np.ndarray, np.ndarray]:
    """Roll and pitch [rad] of the quaternion ``field[0..3]`` (w, x, y, z) of ``table``, held at
    ``t`` (NaN where the quaternion is all zero)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        roll, pitch, _ = quaternion_to_euler(*(held(t, table, f"{field}[{i}]") for i in range(4)))
    return roll, pitch


def quaternions_set(att_sp: dict) -> np.ndarray:
    """Per logged attitude setpoint, whether it is a quaternion at all: older firmware logs an
    all-zero ``q_d`` (with ``q_d_valid`` false) where only the Euler setpoints were set."""
    q = np.column_stack([np.asarray(att_sp[f"q_d[{i}]"], dtype=np.float64) for i in range(4)])
    valid = np.linalg.norm(q, axis=1) > 0.5
    if "q_d_valid" in att_sp:
        valid &= np.asarray(att_sp["q_d_valid"]).astype(bool)
    return valid


def set_quaternion(t: np.ndarray, att_sp: dict) -> np.ndarray:
    """Where the attitude setpoint held at ``t`` is a quaternion at all (:func:`quaternions_set`)."""
    return held(t, {"timestamp": att_sp["timestamp"], "set": quaternions_set(att_sp)}, "set")


def flight_statistics(raw: RawTopics, start: float, end: float, series: dict[str, np.ndarray]) -> dict[str, float | None]:
    """Tracking, attitude, rate, thrust, motor and innovation statistics over [start, end] of a log,
    the time series among them from ``series`` (its :func:`flight_series`)."""
    out: dict[str, float | None] = {}
    for axis in "xyz":
        e = series[axis] - series[f"sp_{axis}"] if axis in series and f"sp_{axis}" in series else np.zeros(0)
        out[f"position error std {axis}"] = float(np.std(e[np.isfinite(e)])) if np.isfinite(e).sum() > 10 else None
    for axis in ("roll", "pitch"):
        if axis not in series:
            continue
        angle = np.radians(series[axis])
        out[f"{axis} std"] = float(np.std(angle))
        if f"sp_{axis}" in series:
            e = wrap_angle(angle - np.radians(series[f"sp_{axis}"]))
            e = e[np.isfinite(e)]
            out[f"{axis} tracking error std"] = float(np.std(e)) if len(e) > 10 else None
    for axis in ("roll", "pitch"):
        if f"{axis}_rate" in series:
            out[f"{axis} rate power 1-10 Hz"] = band_power(series["t_rate"], series[f"{axis}_rate"], 1.0, 10.0)
    if "thrust" in series:
        out["thrust mean"] = float(np.mean(series["thrust"]))
        out["thrust power 1-10 Hz"] = band_power(series["t"], series["thrust"], 1.0, 10.0)
    motors = raw.table("actuator_motors")
    if motors is not None:
        t = series["t"] + start
        m = np.mean([held(t, motors, f"control[{i}]").astype(float) for i in range(4)], axis=0)
        d = np.std([held(t, motors, f"control[{i}]").astype(float) for i in range(4)], axis=0)
        out["motor command power 1-10 Hz"] = band_power(t, m, 1.0, 10.0)
        out["motor differential std"] = float(np.mean(d))
    for group, label in (("position", "GPS position"), ("velocity", "GPS velocity"), ("baro", "baro")):
        found = innovation_samples(raw, group, start, end)
        enough = found is not None and len(found[0]) > 10
        out[f"{label} innovation std"] = float(np.std(found[0])) if enough else None
        out[f"{label} normalised innovation std"] = (float(np.std(found[0] / np.sqrt(found[1])))
                                                     if enough and found[1] is not None else None)
    return out


UNITS = {"position error std": "m", "roll std": "rad", "pitch std": "rad", "tracking error std": "rad",
         "rate power": "(rad/s)^2",
         "thrust mean": "normalised", "thrust power": "normalised^2", "motor command power": "normalised^2",
         "motor differential std": "normalised", "normalised innovation std": "-", "GPS position innovation std": "m",
         "GPS velocity innovation std": "m/s", "baro innovation std": "m"}


SERIES_DT = 0.02
"""Grid of the compared time series [s] (50 Hz)."""


def flight_series(raw: RawTopics, start: float, end: float) -> dict[str, np.ndarray]:
    """The time series a validation compares and its page draws, on a :data:`SERIES_DT` grid over
    [start, end]:
    ``t`` [s from start]; estimated position ``x y z`` and its setpoint ``sp_x sp_y sp_z``
    [m, paper frame: North, East, up]; ``roll pitch`` and their setpoints ``sp_roll sp_pitch``
    [deg]; the collective ``thrust`` setpoint [normalised]; ``roll_rate pitch_rate`` [rad/s] on
    their own grid ``t_rate``. Columns a log lacks are left out."""
    t = np.arange(start, end, SERIES_DT)
    out: dict[str, np.ndarray] = {"t": t - start}
    sp, lpos = raw.table("trajectory_setpoint"), raw.table("vehicle_local_position")
    up = np.array([1.0, 1.0, -1.0])
    if lpos is not None:
        for a, axis in enumerate("xyz"):
            out[axis] = up[a] * held(t, lpos, axis).astype(float)
    if sp is not None:
        fields = SETPOINT["new"] if "position[0]" in sp else SETPOINT["old"]
        for a, axis in enumerate("xyz"):
            out[f"sp_{axis}"] = up[a] * held(t, sp, fields[a]).astype(float)
    att, att_sp = raw.table("vehicle_attitude"), raw.table("vehicle_attitude_setpoint")
    if att is not None:
        out["roll"], out["pitch"] = (np.degrees(v) for v in roll_pitch(t, att, "q"))
    if att_sp is not None and "q_d[0]" in att_sp:
        valid = set_quaternion(t, att_sp)
        out["sp_roll"], out["sp_pitch"] = (np.where(valid, np.degrees(v), np.nan) for v in roll_pitch(t, att_sp, "q_d"))
    thrust = raw.table("vehicle_thrust_setpoint")
    if thrust is not None:
        out["thrust"] = -held(t, thrust, "xyz[2]").astype(float)
    rate = raw.table("vehicle_angular_velocity")
    if rate is not None:
        tr = seconds(rate)
        inside = (tr >= start) & (tr < end)
        out["t_rate"] = tr[inside] - start
        out["roll_rate"], out["pitch_rate"] = (np.asarray(rate[f"xyz[{a}]"], float)[inside] for a in (0, 1))
    return out


@dataclass
class Validation:
    """A validation: the statistics side by side and what produced them.

    Attributes
    ----------
    log : Path
        The real log.
    campaign : Path or None
        The calibrated campaign the simulator flew.
    statistics : list of Statistic
    sim_path : Path
        The simulated log (in a temporary folder).
    crashed_at : float or None
        When the simulated flight crashed [s from its start] (None: it flew to the end).
    real, sim : dict
        :func:`flight_series` of each flight, over the compared span.
    flown : str
        What the simulator flew: the log's ``position setpoints``, or a manual flight's ``attitude
        setpoints`` (its altitude held on its own track).
    """

    log: Path
    campaign: Path | None
    statistics: list[Statistic]
    sim_path: Path
    crashed_at: float | None
    real: dict[str, np.ndarray]
    sim: dict[str, np.ndarray]
    flown: str = "position setpoints"


def validate(log: str | Path, campaign: str | Path | None, seed: int = 0) -> Validation:
    """Fly ``log``'s setpoints with px4 and its parameters on ``campaign``, the onboard estimator
    set from its EKF2 parameters (:func:`flightlab.estimator.params.from_px4`: both filters assume
    the same baro noise; for GPS, EKF2 takes the larger of its parameter and the receiver's
    reported accuracy, the simulated filter the parameter); the statistics side by side (over the
    part flown, where the simulated flight crashed)."""
    from dataclasses import replace

    from flightlab.estimator.params import from_px4
    from flightlab.io.px4_gains import gains_from_log
    from flightlab.io.simlog import write_sim_log
    from flightlab.sim.runner import fly_run, prepare_run

    raw = read_topics(log, TOPICS)
    mission, start, end = flight_mission(raw)
    run = prepare_run(mission=mission, campaign=str(campaign) if campaign else "paper-outdoor", seed=seed)
    run = replace(run, filter=from_px4(raw.parameters))
    result = fly_run("px4", gains_from_log(log), run, keep_sensors=True)
    sim_path = Path(tempfile.mkdtemp(prefix="flightlab-validate-")) / f"sim-{Path(log).name.split('.')[0]}.ulg"
    write_sim_log(result, sim_path)
    sim_raw = read_topics(sim_path, TOPICS)
    s0 = float(seconds(sim_raw.table("vehicle_local_position"))[0])
    s1 = s0 + float(result.t[-1])
    real_series, sim_series = flight_series(raw, start, end), flight_series(sim_raw, s0, s1)
    real = flight_statistics(raw, start, end, real_series)
    sim = flight_statistics(sim_raw, s0, s1, sim_series)
    stats = []
    for name in real:
        unit = next((u for k, u in UNITS.items() if k in name), "")
        stats.append(Statistic(name, unit, real[name], sim.get(name)))
    return Validation(Path(log), Path(campaign) if campaign else None, stats, sim_path, result.crashed_at,
                      real_series, sim_series, "attitude setpoints" if mission.attitude else "position setpoints")
