"""Write a simulated flight as a PX4 v1.14+-style ULog (same topics and field names, float32)."""
from __future__ import annotations

import gzip
from pathlib import Path

import numpy as np

import flightlab
from flightlab.atomic import write_atomic
from flightlab.estimator.params import to_px4
from flightlab.io.px4 import NAV_STATES
from flightlab.io.ulog.writer import Topic, encode_ulog
from flightlab.sim.runner import SimResult
from flightlab.vehicle import GRAVITY, motor_pwm, thrust_to_command

BOOT_US = 20_000_000
"""Timestamp of t = 0 [us since boot]."""

NAV_OFFBOARD, NAV_TAKEOFF = (next(k for k, v in NAV_STATES.items() if v == name) for name in ("OFFBOARD", "AUTO_TAKEOFF"))
ARMED, STANDBY = 2, 1

GZIP_LEVEL = 1
"""gzip level of ``.ulg.gz`` logs: a simulated log is 2 % larger than at level 6, written in half the time."""

TRUTH_DECIMATION = 2
"""The true state is logged every second control period (50 Hz)."""

BATTERY_DECIMATION = 10
"""``battery_status`` is logged every tenth control period (10 Hz)."""

STATUS_DECIMATION = 100
"""``vehicle_status`` is logged every 100th control period (1 Hz), and when the take-off ends."""


def _topic(name: str, stamps: np.ndarray, **fields: np.ndarray) -> Topic:
    dtype = [("timestamp", "u8")]
    for key, value in fields.items():
        value = np.asarray(value)
        dtype.append((key, value.dtype.str, value.shape[1:]) if value.ndim > 1 else (key, value.dtype.str))
    data = np.zeros(len(stamps), dtype=dtype)
    data["timestamp"] = stamps
    for key, value in fields.items():
        data[key] = value
    return Topic(name, data)


def ulog_topics(sim: SimResult) -> list[Topic]:
    """The ULog topics of a simulated flight (estimate, reference, commands, outputs, truth; the raw
    sensors where the flight kept them)."""
    f4 = np.float32
    stamps = BOOT_US + np.round(sim.t * 1e6).astype(np.uint64)
    n = len(stamps)
    seen, ref, veh = sim.seen, sim.reference, sim.vehicle
    ned = np.array([1.0, 1.0, -1.0])
    torque, thrust = _wrench_setpoint(sim)
    # a rate loop's outputs carry the time of its last run in the period, as timestamp and timestamp_sample
    inner = stamps + np.round(sim.inner_offset * 1e6).astype(np.uint64)
    sample = {"timestamp_sample": inner} if flown_by_px4(sim) else {}  # what PX4's stage replay matches by
    command = thrust_to_command(sim.motor_thrust / veh.thrust_max, veh.thr_mdl_fac)
    motors = np.full((n, 12), np.nan, dtype=f4)
    motors[:, :4] = command
    outputs = np.zeros((n, 16), dtype=f4)
    outputs[:, :4] = motor_pwm(sim.motor_thrust, veh)
    valid = np.ones(n, dtype=bool)
    takeoff = ~sim.mission_span
    status_idx = np.union1d(np.arange(0, n, STATUS_DECIMATION), np.flatnonzero(np.diff(takeoff)) + 1)
    truth_idx = np.arange(0, n, TRUTH_DECIMATION)
    battery_idx = np.arange(0, n, BATTERY_DECIMATION)
    volts, amps, soc = (sim.battery[battery_idx, i] for i in range(3))
    truth = sim.truth[truth_idx]
    return [
        _topic("vehicle_local_position", stamps,
               x=seen[:, 0].astype(f4), y=seen[:, 1].astype(f4), z=(-seen[:, 2]).astype(f4),
               vx=seen[:, 3].astype(f4), vy=seen[:, 4].astype(f4), vz=(-seen[:, 5]).astype(f4),
               xy_valid=valid, z_valid=valid, v_xy_valid=valid, v_z_valid=valid),
        _topic("vehicle_attitude", stamps, q=sim.q_seen.astype(f4)),
        _angular_velocity(sim, stamps, inner),
        _topic("trajectory_setpoint", stamps,
               position=(ref[:, 0:3] * ned).astype(f4), velocity=(ref[:, 3:6] * ned).astype(f4),
               acceleration=(ref[:, 6:9] * ned).astype(f4), jerk=np.zeros((n, 3), f4),
               yaw=ref[:, 9].astype(f4), yawspeed=ref[:, 10].astype(f4)),
        _topic("vehicle_thrust_setpoint", inner, **sample, xyz=thrust),
        _topic("vehicle_torque_setpoint", inner, **sample, xyz=torque),
        _topic("actuator_motors", inner, **sample, control=motors),
        _topic("actuator_outputs", inner, noutputs=np.full(n, 4, np.uint32), output=outputs),
        _topic("vehicle_status", stamps[status_idx],
               nav_state=np.where(takeoff[status_idx], NAV_TAKEOFF, NAV_OFFBOARD).astype(np.uint8),
               arming_state=np.full(len(status_idx), ARMED, np.uint8)),
        _topic("battery_status", stamps[battery_idx], connected=np.ones(len(battery_idx), dtype=bool),
               voltage_v=volts.astype(f4), current_a=amps.astype(f4), remaining=soc.astype(f4)),
        _topic("flightlab_true_state", stamps[truth_idx], position=truth[:, 0:3].astype(f4),
               velocity=truth[:, 3:6].astype(f4), q=truth[:, 6:10].astype(f4),
               rates=truth[:, 10:13].astype(f4)),
    ] + _px4_setpoints(sim, stamps, inner, thrust) + (
        sensor_topics(sim) + _innovation_topics(sim, stamps) if sim.sensors is not None else [])


INNOVATION_FIELDS = {"gps_hpos": (0, 1), "gps_hvel": (2, 3), "gps_vvel": (4,), "baro_vpos": (5,)}
"""estimator_innovations fields -> rows of the simulated estimator's innovations."""


def _innovation_topics(sim: SimResult, stamps: np.ndarray) -> list[Topic]:
    """``estimator_innovations`` and ``estimator_innovation_variances`` of a flight with the
    onboard estimator, every control period, each measurement's last innovation held until the
    next, with EKF2's sign (prediction minus measurement; the filter keeps measurement minus
    prediction)."""
    topics = []
    for name, column, sign in (("estimator_innovations", 0, -1.0), ("estimator_innovation_variances", 1, 1.0)):
        fields = {}
        for field, rows in INNOVATION_FIELDS.items():
            values = (sign * sim.innovations[:, list(rows), column]).astype(np.float32)
            fields[field] = values if len(rows) > 1 else values[:, 0]
        topics.append(_topic(name, stamps, **fields))
    return topics


def flown_by_px4(sim: SimResult) -> bool:
    """Whether the flight was flown by the px4 cascade (its gain set has a ``px4`` section)."""
    return sim.gains is not None and getattr(sim.gains, "px4", None) is not None


def _wrench_setpoint(sim: SimResult) -> tuple[np.ndarray, np.ndarray]:
    """(n, 3) normalised torque and thrust setpoints (float32, FRD): for a flight of the px4
    cascade its rate loop's own (what mc_rate_control publishes, before allocation); for the
    other controllers their command over the vehicle's full differential authority and its
    collective thrust over 4 motors' maximum."""
    n = len(sim.t)
    if flown_by_px4(sim):
        signal = _signals(sim)
        torque = np.column_stack([signal[f"torque_setpoint_{a}"] for a in ("roll", "pitch", "yaw")])
        collective = signal["thrust_setpoint"]
    else:
        rp_max, yaw_max = sim.vehicle.max_torques()
        torque = sim.control[:, 1:4] / np.array([rp_max, rp_max, yaw_max])
        collective = sim.control[:, 0] / (4 * sim.vehicle.thrust_max)
    thrust = np.column_stack([np.zeros(n), np.zeros(n), -collective])
    return torque.astype(np.float32), thrust.astype(np.float32)


def _signals(sim: SimResult) -> dict[str, np.ndarray]:
    """The controller's logged signals by name (float32)."""
    return {name: sim.control[:, 4 + i].astype(np.float32) for i, name in enumerate(sim.signal_names)}


def _angular_velocity(sim: SimResult, stamps: np.ndarray, inner: np.ndarray) -> Topic:
    """``vehicle_angular_velocity``: for a flight of the px4 cascade, as PX4 publishes it, the gyro
    sample its rate loop last ran on in each period (at ``inner`` [us]), filtered, with its
    filtered derivative; for the other controllers the body rates of the estimate they saw (at
    the period's ``stamps``)."""
    if not flown_by_px4(sim):
        return _topic("vehicle_angular_velocity", stamps, xyz=sim.seen[:, 9:12].astype(np.float32))
    signal = _signals(sim)
    axes = ("roll", "pitch", "yaw")
    return _topic("vehicle_angular_velocity", inner, timestamp_sample=inner,
                  xyz=np.column_stack([signal[f"gyro_filtered_{a}"] for a in axes]),
                  xyz_derivative=np.column_stack([signal[f"gyro_derivative_{a}"] for a in axes]))


def _px4_setpoints(sim: SimResult, stamps: np.ndarray, inner: np.ndarray, thrust: np.ndarray) -> list[Topic]:
    """What PX4's cascade publishes besides the torque and thrust setpoints, for a flight it flew
    (its signals, :data:`~flightlab.registry.PX4_SIGNALS`): vehicle_rates_setpoint,
    vehicle_attitude_setpoint, rate_ctrl_status (at the rate loop's last run, ``inner`` [us]) and
    vehicle_local_position_setpoint (at the period's ``stamps``), with the collective ``thrust``
    (:func:`_wrench_setpoint`). None for the other controllers."""
    if not flown_by_px4(sim):
        return []
    f4 = np.float32
    column = _signals(sim)

    def vector(*names: str) -> np.ndarray:
        return np.column_stack([column[name] for name in names])

    ref = sim.reference

    return [
        _topic("vehicle_rates_setpoint", stamps, roll=column["roll_rate_setpoint"],
               pitch=column["pitch_rate_setpoint"], yaw=column["yaw_rate_setpoint"], thrust_body=thrust),
        _topic("vehicle_attitude_setpoint", stamps, yaw_sp_move_rate=ref[:, 10].astype(f4),
               q_d=vector(*(f"attitude_setpoint_{c}" for c in "wxyz")), thrust_body=thrust),
        _topic("rate_ctrl_status", inner, rollspeed_integ=column["rate_integral_roll"],
               pitchspeed_integ=column["rate_integral_pitch"], yawspeed_integ=column["rate_integral_yaw"]),
        _topic("vehicle_local_position_setpoint", stamps,
               x=ref[:, 0].astype(f4), y=ref[:, 1].astype(f4), z=(-ref[:, 2]).astype(f4),
               **{f"v{a}": column[f"velocity_setpoint_{c}"] for a, c in zip("xyz", "ned")},
               acceleration=vector(*(f"acceleration_setpoint_{c}" for c in "ned")),
               thrust=vector(*(f"thrust_{c}" for c in "ned")),
               yaw=ref[:, 9].astype(f4), yawspeed=ref[:, 10].astype(f4)),
    ]


def px4_log_parameters(sim: SimResult) -> dict[str, float]:
    """PX4's parameters of a flight flown by the px4 cascade: its gain set (PX4 units, with
    MPC_THR_HOVER the hover thrust its position loop used) and the bundled vehicle's rotors as
    CA_ROTORi_* (:func:`flightlab.control.px4.kernel.vehicle_rotors`); none for the other controllers."""
    from flightlab.control.controllers import CONTROL_PERIOD
    from flightlab.control.px4.kernel import K_HOVER, px4_parameters, vehicle_rotors
    from flightlab.registry import PX4_GAINS

    if not flown_by_px4(sim):
        return {}
    params = {name: float(getattr(sim.gains.px4, name)) for name in PX4_GAINS}
    # the hover thrust the position loop used: MPC_THR_HOVER, or with MPC_USE_HTE what PX4's
    # estimator converges to on the vehicle flown (no hover_thrust_estimate is logged)
    params["MPC_THR_HOVER"] = float(px4_parameters(sim.gains, sim.vehicle, CONTROL_PERIOD, sim.plant)[K_HOVER])
    params.update({"CA_AIRFRAME": 0, "CA_ROTOR_COUNT": 4})
    for i, rotor in enumerate(vehicle_rotors(sim.vehicle)):
        params.update({f"CA_ROTOR{i}_{k}": float(v) for k, v in zip(("PX", "PY", "PZ", "AX", "AY", "AZ", "CT", "KM"),
                                                                     rotor)})
    return params


GROUND_ALTITUDE = 100.0
"""Altitude above mean sea level of the take-off point of a simulated flight [m]."""

ORIGIN = (47.0, 8.0)
"""Latitude and longitude of the local origin [deg]."""

EARTH_RADIUS = 6_371_000.0


def _specific_force(truth: np.ndarray, dt: float) -> np.ndarray:
    """Body-frame specific force R^T (a - g) [m/s^2] of NED truth rows (position, velocity, quaternion, rates)."""
    a = np.gradient(truth[:, 3:6], dt, axis=0) - np.array([0.0, 0.0, GRAVITY])
    w, x, y, z = truth[:, 6], truth[:, 7], truth[:, 8], truth[:, 9]
    r = np.stack([np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
                  np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
                  np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], -2)
    return np.einsum("nji,nj->ni", r, a)


def sensor_topics(sim: SimResult) -> list[Topic]:
    """Raw sensor topics of a flight flown with ``keep_sensors``: the preflight on the ground (landed,
    disarmed) and the flight, one sample per control period (GPS at its rate, on arrival). Such a
    log also carries the estimator's innovations (:func:`_innovation_topics`) and its filter's
    EKF2 parameters.

    ``sensor_combined`` (period means: true body rate and specific force plus the IMU errors),
    ``vehicle_air_data`` (height plus the barometer error, above GROUND_ALTITUDE),
    ``vehicle_gps_position`` (the true state ``gps_delay`` periods old plus the GPS errors),
    ``vehicle_land_detected`` and the preflight's ``vehicle_status`` (disarmed).
    """
    f4, series, pre = np.float32, sim.sensors, sim.preflight
    n = len(sim.t)
    dt = float(sim.t[1] - sim.t[0])
    rest = sim.truth[0].copy()
    rest[3:6], rest[6:10], rest[10:13] = 0.0, (1.0, 0.0, 0.0, 0.0), 0.0
    truth = np.vstack([np.tile(rest, (pre, 1)), sim.truth])
    total = pre + n
    t = (np.arange(total) - pre) * dt
    stamps = (BOOT_US + np.round(t * 1e6)).astype(np.int64)
    keep = stamps > 0
    force = np.vstack([np.tile([0.0, 0.0, -GRAVITY], (pre, 1)), _specific_force(sim.truth, dt)])
    gyro = truth[:, 10:13] + series.gyro[:total]
    accel = force + series.accel[:total]
    period_us = np.full(total, int(round(dt * 1e6)), np.uint32)
    gps_i = np.flatnonzero((np.arange(total) % series.gps_period == 0) & keep)
    src = np.maximum(gps_i - series.gps_delay, 0)
    pos = truth[src, 0:3] + series.gps_pos[src]
    vel = truth[src, 3:6] + series.gps_vel[src]
    lat = ORIGIN[0] + np.degrees(pos[:, 0] / EARTH_RADIUS)
    lon = ORIGIN[1] + np.degrees(pos[:, 1] / (EARTH_RADIUS * np.cos(np.radians(ORIGIN[0]))))
    m = len(gps_i)
    land_i = np.flatnonzero(keep)[::10]
    status_i = np.flatnonzero(keep & (t < 0))[::100]
    u = lambda idx: stamps[idx].astype(np.uint64)  # noqa: E731
    return [
        _topic("sensor_combined", u(keep), **{"gyro_rad": gyro[keep].astype(f4), "gyro_integral_dt": period_us[keep],
               "accelerometer_timestamp_relative": np.zeros(int(keep.sum()), np.int32),
               "accelerometer_m_s2": accel[keep].astype(f4), "accelerometer_integral_dt": period_us[keep]}),
        _topic("vehicle_air_data", u(keep),
               baro_alt_meter=(GROUND_ALTITUDE - truth[keep, 2] + series.baro[:total][keep]).astype(f4)),
        _topic("vehicle_gps_position", u(gps_i), latitude_deg=lat, longitude_deg=lon,
               altitude_msl_m=GROUND_ALTITUDE - pos[:, 2], eph=np.full(m, 0.9, f4), epv=np.full(m, 1.5, f4),
               vel_m_s=np.linalg.norm(vel, axis=1).astype(f4), vel_n_m_s=vel[:, 0].astype(f4),
               vel_e_m_s=vel[:, 1].astype(f4), vel_d_m_s=vel[:, 2].astype(f4),
               fix_type=np.full(m, 3, np.uint8), vel_ned_valid=np.ones(m, bool), satellites_used=np.full(m, 12, np.uint8)),
        _topic("vehicle_land_detected", u(land_i), landed=t[land_i] < 0, maybe_landed=t[land_i] < 0,
               ground_contact=t[land_i] < 0),
        _topic("vehicle_status", u(status_i), nav_state=np.full(len(status_i), NAV_OFFBOARD, np.uint8),
               arming_state=np.full(len(status_i), STANDBY, np.uint8)),
    ]


def ulog_metadata(sim: SimResult) -> tuple[dict, dict]:
    """Info fields and parameters of a simulated log."""
    info = {"sys_name": "flightlab-sim", "ver_hw": "SITL", "ver_sw": f"flightlab {flightlab.__version__}"}
    info.update({f"flightlab_{k}": v for k, v in sim.settings.items()})
    info["flightlab_crashed_at"] = "none" if sim.crashed_at is None else f"{sim.crashed_at:.2f}"
    params = {"MAV_TYPE": 2, "THR_MDL_FAC": float(sim.vehicle.thr_mdl_fac)}
    params.update({f"PWM_MAIN_FUNC{i}": 100 + i for i in range(1, 5)})
    params.update(px4_log_parameters(sim))
    if sim.sensors is not None and sim.filter is not None:   # the logs calibrate and validate read
        params.update(to_px4(sim.filter))
    return info, params


def write_sim_mcap(sim: SimResult, path: str | Path) -> Path:
    """Write ``sim`` to ``path`` as a ROS 2 MCAP (px4_msgs, CDR, zstd chunks)."""
    from flightlab.io.mcap.writer import write_mcap

    info, params = ulog_metadata(sim)
    return write_mcap(path, ulog_topics(sim), info, params)


def write_sim_log(sim: SimResult, path: str | Path) -> Path:
    """Write ``sim`` as MCAP for ``.mcap`` paths, else as ULog (``.ulg`` or ``.ulg.gz``)."""
    return write_sim_mcap(sim, path) if Path(path).suffix == ".mcap" else write_sim_ulog(sim, path)


def write_sim_ulog(sim: SimResult, path: str | Path) -> Path:
    """Write ``sim`` to ``path`` (``.ulg``, or ``.ulg.gz`` gzipped at a fast level, reproducibly)."""
    info, params = ulog_metadata(sim)
    data = encode_ulog(ulog_topics(sim), info, params, BOOT_US)
    path = Path(path)
    if path.suffix == ".gz":
        data = gzip.compress(data, compresslevel=GZIP_LEVEL, mtime=0)
    return write_atomic(path, lambda p: p.write_bytes(data))
