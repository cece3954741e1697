"""The raw topics of the flight page: GPS, sensors, estimator, system, radio, read only for it.

The ordinary load keeps only the topics a Flight maps (:func:`flightlab.io.px4.all_topics`), so
``analyse`` stays as fast as it is; the flight page reads the file a second time for the topics
of :data:`FLIGHT_PAGE_TOPICS`, from a ULog (:func:`flightlab.io.ulog.topics.read_topics`) or
from an MCAP file's px4_msgs channels.
"""
from __future__ import annotations

from collections.abc import Collection
from pathlib import Path

from flightlab.io.ulog.topics import RawTopics

FLIGHT_PAGE_TOPICS = (
    "vehicle_local_position", "vehicle_local_position_setpoint", "position_setpoint_triplet", "vehicle_gps_position",
    "vehicle_global_position", "vehicle_air_data", "rate_ctrl_status", "vehicle_visual_odometry", "airspeed",
    "airspeed_validated", "tecs_status", "manual_control_setpoint", "manual_control_switches", "input_rc",
    "rc_channels", "actuator_controls_0", "actuator_controls_1", "actuator_motors", "actuator_servos",
    "actuator_outputs", "esc_status", "vehicle_torque_setpoint", "vehicle_thrust_setpoint", "vehicle_angular_velocity",
    "vehicle_angular_acceleration", "sensor_combined", "sensor_accel", "sensor_baro", "sensor_accel_fifo",
    "sensor_gyro_fifo", "vehicle_imu_status", "vehicle_magnetometer", "distance_sensor", "battery_status",
    "system_power", "estimator_status", "estimator_status_flags", "vehicle_status", "failsafe_flags", "cpuload")
"""Every topic a section of the flight page reads."""


def read_flight_topics(path: str | Path, names: Collection[str] = FLIGHT_PAGE_TOPICS) -> RawTopics:
    """The named topics of a ULog (``.ulg``, ``.ulg.gz``) or MCAP file.

    Parameters
    ----------
    path : str or Path
    names : collection of str
        PX4 topic names (MCAP channels are matched by their PX4 topic, without namespace or version).

    Returns
    -------
    RawTopics
        For an MCAP file: its px4_msgs topic tables and its parameters; no logged strings.

    Raises
    ------
    LogFormatError
        Not a readable ULog or MCAP file.
    """
    path = Path(path)
    if path.suffix.lower() != ".mcap":
        from flightlab.io.ulog.topics import read_topics

        return read_topics(path, names)
    from flightlab.io.mcap.reader import _number, px4_topic_of, px4_topics
    from flightlab.io.mcap.scan import scan_mcap

    wanted = set(names)
    content = scan_mcap(path, lambda channel: px4_topic_of(channel) in wanted)
    topics = px4_topics(content, list(content.warnings), names=wanted)
    parameters = {k: _number(v) for k, v in content.metadata.get("parameters", {}).items()}
    return RawTopics(str(path), topics, dict(content.metadata.get("info", {})), parameters)
