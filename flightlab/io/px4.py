"""PX4 topic and field maps shared by the ULog and MCAP readers.

Each canonical stream has a list of :class:`TopicMap` alternatives, one per PX4
message generation, tried in order. Field names are flat: array element ``i`` of
field ``f`` is ``f[i]`` (ULog's own spelling; the MCAP reader flattens to match).
The maps give NED/FRD raw columns; :func:`to_paper_frame` converts them once.
"""
from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from flightlab.frames import quaternion_to_euler


@dataclass(frozen=True)
class TopicMap:
    """Where one canonical stream's raw columns live in one message generation.

    Attributes
    ----------
    topic : str
        PX4 topic name (without ROS 2 prefix or version suffix).
    fields : dict
        Raw column name -> field name in the message.
    required : tuple of str
        Raw columns that must exist for this alternative to apply.
    """

    topic: str
    fields: dict[str, str]
    required: tuple[str, ...] = field(default=())


def _xyz(prefix: str, base: str) -> dict[str, str]:
    return {f"{prefix}x": f"{base}[0]", f"{prefix}y": f"{base}[1]", f"{prefix}z": f"{base}[2]"}


STREAM_MAPS: dict[str, list[TopicMap]] = {
    "position": [
        TopicMap(
            "vehicle_local_position",
            {"x": "x", "y": "y", "z": "z", "vx": "vx", "vy": "vy", "vz": "vz",
             "xy_valid": "xy_valid", "z_valid": "z_valid",
             "v_xy_valid": "v_xy_valid", "v_z_valid": "v_z_valid"},
            required=("x", "y", "z"),
        ),
    ],
    "attitude": [
        TopicMap("vehicle_attitude", {"q0": "q[0]", "q1": "q[1]", "q2": "q[2]", "q3": "q[3]"},
                 required=("q0", "q1", "q2", "q3")),
    ],
    "rates": [
        TopicMap("vehicle_angular_velocity", {"p": "xyz[0]", "q": "xyz[1]", "r": "xyz[2]"},
                 required=("p", "q", "r")),
        TopicMap("vehicle_attitude", {"p": "rollspeed", "q": "pitchspeed", "r": "yawspeed"},
                 required=("p", "q", "r")),
    ],
    "reference": [
        TopicMap(
            "trajectory_setpoint",
            {**_xyz("", "position"), **_xyz("v", "velocity"), **_xyz("a", "acceleration"),
             "yaw": "yaw", "yawspeed": "yawspeed"},
            required=("x", "y", "z"),
        ),
        TopicMap(
            "trajectory_setpoint",
            {"x": "x", "y": "y", "z": "z", "vx": "vx", "vy": "vy", "vz": "vz",
             "ax": "acc_x", "ay": "acc_y", "az": "acc_z", "yaw": "yaw", "yawspeed": "yawspeed"},
            required=("x", "y", "z"),
        ),
        TopicMap(
            "vehicle_local_position_setpoint",
            {"x": "x", "y": "y", "z": "z", "vx": "vx", "vy": "vy", "vz": "vz",
             **_xyz("a", "acceleration"), "yaw": "yaw", "yawspeed": "yawspeed"},
            required=("x", "y", "z"),
        ),
        TopicMap(
            "vehicle_local_position_setpoint",
            {"x": "x", "y": "y", "z": "z", "vx": "vx", "vy": "vy", "vz": "vz",
             "ax": "acc_x", "ay": "acc_y", "az": "acc_z", "yaw": "yaw", "yawspeed": "yawspeed"},
            required=("x", "y", "z"),
        ),
    ],
    "thrust_setpoint": [
        TopicMap("vehicle_thrust_setpoint", _xyz("thrust_", "xyz"), required=("thrust_z",)),
    ],
    "torque_setpoint": [
        TopicMap("vehicle_torque_setpoint", _xyz("torque_", "xyz"), required=("torque_x",)),
    ],
    "controls": [
        TopicMap("actuator_controls_0",
                 {"torque_x": "control[0]", "torque_y": "control[1]", "torque_z": "control[2]",
                  "thrust": "control[3]"},
                 required=("thrust",)),
    ],
    "motors": [
        TopicMap("actuator_motors", {f"motor_{i + 1}": f"control[{i}]" for i in range(4)},
                 required=("motor_1",)),
    ],
    "status": [
        TopicMap("vehicle_status", {"nav_state": "nav_state", "arming_state": "arming_state"},
                 required=("nav_state",)),
    ],
    "attitude_setpoint": [
        TopicMap("vehicle_attitude_setpoint", {"q0": "q_d[0]", "q1": "q_d[1]", "q2": "q_d[2]", "q3": "q_d[3]"},
                 required=("q0", "q1", "q2", "q3")),
    ],
    "rates_setpoint": [
        TopicMap("vehicle_rates_setpoint", {"p": "roll", "q": "pitch", "r": "yaw"}, required=("p", "q", "r")),
    ],
    "battery": [
        TopicMap("battery_status", {"voltage": "voltage_v", "current": "current_a"}, required=("voltage",)),
        TopicMap("battery_status", {"voltage": "voltage_filtered_v", "current": "current_filtered_a"},
                 required=("voltage",)),
    ],
    "accel": [
        TopicMap("sensor_combined", {"ax": "accelerometer_m_s2[0]", "ay": "accelerometer_m_s2[1]",
                                     "az": "accelerometer_m_s2[2]"}, required=("ax", "ay", "az")),
    ],
    "estimator": [
        TopicMap("estimator_status", {"filter_fault_flags": "filter_fault_flags",
                                      "gps_check_fail_flags": "gps_check_fail_flags",
                                      "innovation_check_flags": "innovation_check_flags"},
                 required=("filter_fault_flags",)),
    ],
    "truth": [
        TopicMap(
            "flightlab_true_state",
            {"x": "position[0]", "y": "position[1]", "z": "position[2]",
             "vx": "velocity[0]", "vy": "velocity[1]", "vz": "velocity[2]",
             "q0": "q[0]", "q1": "q[1]", "q2": "q[2]", "q3": "q[3]",
             "p": "rates[0]", "q": "rates[1]", "r": "rates[2]"},
            required=("x", "y", "z"),
        ),
    ],
}
"""Canonical stream name -> alternatives in the order they are tried."""

OUTPUTS_TOPIC = "actuator_outputs"
"""Multi-instance topic of actuator outputs in natural units (PWM microseconds)."""

EXTRA_TOPICS = ("vehicle_gps_position", "sensor_gps")
"""Topics read only for the UTC start time."""


def all_topics() -> list[str]:
    """Every PX4 topic any stream map can read (for pyulog's message filter)."""
    names = {m.topic for maps in STREAM_MAPS.values() for m in maps}
    return sorted(names | {OUTPUTS_TOPIC, *EXTRA_TOPICS})


_ROS_PREFIX = re.compile(r"^/?(fmu/(out|in)/)?")
_VERSION_SUFFIX = re.compile(r"_v\d+$")


def canonical_topic(name: str) -> str:
    """PX4 topic name of a ROS 2 topic: ``/fmu/out/vehicle_status_v1`` -> ``vehicle_status``.

    The ``/fmu/out/`` (or ``/fmu/in/``) prefix and a ``_vN`` version suffix go; other
    namespaces join with underscores (``/flightlab/true_state`` -> ``flightlab_true_state``).
    """
    return _VERSION_SUFFIX.sub("", _ROS_PREFIX.sub("", name)).replace("/", "_")


NAV_STATES = {
    0: "MANUAL", 1: "ALTCTL", 2: "POSCTL", 3: "AUTO_MISSION", 4: "AUTO_LOITER", 5: "AUTO_RTL",
    6: "AUTO_RCRECOVER", 7: "AUTO_RTGS", 8: "AUTO_LANDENGFAIL", 9: "AUTO_LANDGPSFAIL",
    10: "ACRO", 11: "UNUSED", 12: "DESCEND", 13: "TERMINATION", 14: "OFFBOARD", 15: "STAB",
    16: "RATTITUDE", 17: "AUTO_TAKEOFF", 18: "AUTO_LAND", 19: "AUTO_FOLLOW_TARGET",
    20: "AUTO_PRECLAND", 21: "ORBIT", 22: "AUTO_VTOL_TAKEOFF",
}
"""PX4 ``vehicle_status.nav_state`` values and their names."""

MAV_TYPES = {
    0: "generic", 1: "fixed wing", 2: "quadrotor", 3: "coaxial helicopter", 4: "helicopter",
    13: "hexarotor", 14: "octorotor", 15: "tricopter", 19: "VTOL tailsitter duorotor",
    20: "VTOL tailsitter quadrotor", 21: "VTOL tiltrotor", 22: "VTOL standard (quadrotor + fixed wing)",
}
"""MAVLink ``MAV_TYPE`` values (PX4 parameter ``MAV_TYPE``) flightlab names."""

MULTICOPTER_TYPES = frozenset({2, 3, 4, 13, 14, 15})


def to_paper_frame(stream: str, raw: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Convert a stream's raw NED/FRD columns to canonical paper-frame columns.

    Parameters
    ----------
    stream : str
        Canonical stream name (a key of :data:`STREAM_MAPS`).
    raw : mapping of str to ndarray
        Column ``t`` [s] plus the raw columns of that stream's map.

    Returns
    -------
    dict of str to ndarray
        Canonical columns (see docs/flight-format.md).
    """
    out = {"t": np.asarray(raw["t"])}
    n = len(out["t"])

    def col(name: str) -> np.ndarray:
        return np.asarray(raw[name], dtype=np.float64) if name in raw else np.full(n, np.nan)

    if stream in ("position", "truth"):
        sfx = "_true" if stream == "truth" else ""
        out["x" + sfx], out["y" + sfx], out["z" + sfx] = col("x"), col("y"), -col("z")
        out["vx" + sfx], out["vy" + sfx], out["vz" + sfx] = col("vx"), col("vy"), -col("vz")
        if stream == "truth":
            out["roll_true"], out["pitch_true"], out["yaw_true"] = quaternion_to_euler(
                col("q0"), col("q1"), col("q2"), col("q3"))
            for axis in "pqr":
                out[axis + "_true"] = col(axis)
        for flag in ("xy_valid", "z_valid", "v_xy_valid", "v_z_valid"):
            if flag in raw:
                out[flag] = np.asarray(raw[flag]).astype(bool)
    elif stream == "attitude":
        out["roll"], out["pitch"], out["yaw"] = quaternion_to_euler(
            col("q0"), col("q1"), col("q2"), col("q3"))
    elif stream == "rates":
        for axis in "pqr":
            out[axis] = col(axis)
    elif stream == "attitude_setpoint":
        out["roll_sp"], out["pitch_sp"], out["yaw_sp"] = quaternion_to_euler(
            col("q0"), col("q1"), col("q2"), col("q3"))
    elif stream == "rates_setpoint":
        for axis in "pqr":
            out[f"{axis}_sp"] = col(axis)
    elif stream == "battery":
        out["voltage"], out["current"] = col("voltage"), col("current")
    elif stream == "accel":
        for axis in ("ax", "ay", "az"):
            out[axis] = col(axis)
    elif stream == "estimator":
        for flag in ("filter_fault_flags", "gps_check_fail_flags", "innovation_check_flags"):
            if flag in raw:
                out[flag] = np.asarray(raw[flag]).astype(np.int64)
    elif stream == "reference":
        out["x_ref"], out["y_ref"], out["z_ref"] = col("x"), col("y"), -col("z")
        out["vx_ref"], out["vy_ref"], out["vz_ref"] = col("vx"), col("vy"), -col("vz")
        out["ax_ref"], out["ay_ref"], out["az_ref"] = col("ax"), col("ay"), -col("az")
        out["yaw_ref"], out["yawrate_ref"] = col("yaw"), col("yawspeed")
    elif stream == "thrust_setpoint":
        out["thrust_sp"] = -col("thrust_z")
    elif stream == "torque_setpoint":
        for axis in "xyz":
            out[f"torque_sp_{axis}"] = col(f"torque_{axis}")
    elif stream == "controls":
        out["thrust_sp"] = col("thrust")
        for axis in "xyz":
            out[f"torque_sp_{axis}"] = col(f"torque_{axis}")
    elif stream == "motors":
        for name in raw:
            if name != "t":
                out[name] = col(name)
    elif stream == "status":
        out["nav_state"] = np.asarray(raw["nav_state"]).astype(np.int64)
        if "arming_state" in raw:
            out["arming_state"] = np.asarray(raw["arming_state"]).astype(np.int64)
    else:
        raise KeyError(stream)
    return out
