"""Write ROS 2-profile MCAP files with px4_msgs schemas (CDR, zstd chunks).

Topics come as the same structured arrays the ULog writer takes; each becomes a
``/fmu/out/<topic>`` channel with the message definition flightlab keeps in ``io/mcap/msg``.
"""
from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from mcap.writer import CompressionType, Writer

import flightlab
from flightlab.atomic import write_atomic
from flightlab.io.mcap.cdr import encode_fixed, layout, parse_msgdef
from flightlab.io.ulog.writer import Topic

MESSAGE_TYPES = {
    "vehicle_local_position": "px4_msgs/msg/VehicleLocalPosition",
    "vehicle_attitude": "px4_msgs/msg/VehicleAttitude",
    "vehicle_angular_velocity": "px4_msgs/msg/VehicleAngularVelocity",
    "trajectory_setpoint": "px4_msgs/msg/TrajectorySetpoint",
    "vehicle_thrust_setpoint": "px4_msgs/msg/VehicleThrustSetpoint",
    "vehicle_torque_setpoint": "px4_msgs/msg/VehicleTorqueSetpoint",
    "vehicle_rates_setpoint": "px4_msgs/msg/VehicleRatesSetpoint",
    "vehicle_attitude_setpoint": "px4_msgs/msg/VehicleAttitudeSetpoint",
    "rate_ctrl_status": "px4_msgs/msg/RateCtrlStatus",
    "vehicle_local_position_setpoint": "px4_msgs/msg/VehicleLocalPositionSetpoint",
    "actuator_motors": "px4_msgs/msg/ActuatorMotors",
    "actuator_outputs": "px4_msgs/msg/ActuatorOutputs",
    "vehicle_status": "px4_msgs/msg/VehicleStatus",
    "battery_status": "px4_msgs/msg/BatteryStatus",
    "estimator_innovations": "px4_msgs/msg/EstimatorInnovations",
    "estimator_innovation_variances": "px4_msgs/msg/EstimatorInnovations",
    "sensor_combined": "px4_msgs/msg/SensorCombined",
    "vehicle_air_data": "px4_msgs/msg/VehicleAirData",
    "vehicle_gps_position": "px4_msgs/msg/SensorGps",
    "vehicle_land_detected": "px4_msgs/msg/VehicleLandDetected",
    "flightlab_true_state": "flightlab_msgs/msg/TrueState",
}
"""PX4 topic -> ROS 2 message type written for it."""

CHUNK_SIZE = 64 * 1024
"""Uncompressed chunk size [bytes]: small chunks keep most of a cut file readable."""


def message_definition(datatype: str) -> str:
    """The ``.msg`` text flightlab keeps for a message type."""
    stem = datatype.rsplit("/", 1)[1]
    name = "FlightlabTrueState" if datatype.startswith("flightlab_msgs/") else stem
    return resources.files("flightlab.io.mcap").joinpath(f"msg/{name}.msg").read_text()


def ros_topic(topic: str) -> str:
    """ROS 2 topic name of a PX4 topic (the uXRCE-DDS bridge's ``/fmu/out/`` namespace)."""
    return "/flightlab/true_state" if topic == "flightlab_true_state" else f"/fmu/out/{topic}"


def _flat_columns(data: np.ndarray) -> dict[str, np.ndarray]:
    out = {}
    for name in data.dtype.names:
        values = data[name]
        if values.ndim == 2:
            for i in range(values.shape[1]):
                out[f"{name}[{i}]"] = values[:, i]
        else:
            out[name] = values
    return out


def start_writer(stream) -> Writer:
    """An MCAP writer on ``stream``, started with the ROS 2 profile and zstd chunks of :data:`CHUNK_SIZE`."""
    writer = Writer(stream, chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD)
    writer.start(profile="ros2", library=f"flightlab {flightlab.__version__}")
    return writer


def encode_mcap(topics: list[Topic], info: dict[str, Any], parameters: dict[str, Any]) -> bytes:
    """The bytes of an MCAP file with ``topics`` as time-ordered CDR messages."""
    import io

    buffer = io.BytesIO()
    writer = start_writer(buffer)
    stamps, channel_ids, payloads = [], [], []
    for topic in topics:
        datatype = MESSAGE_TYPES[topic.name]
        text = message_definition(datatype)
        schema_id = writer.register_schema(datatype, "ros2msg", text.encode())
        channel_id = writer.register_channel(ros_topic(topic.name), "cdr", schema_id)
        encoded = encode_fixed(_flat_columns(topic.data), layout(parse_msgdef(text)))
        stamps.append(topic.data["timestamp"].astype(np.int64))
        channel_ids.append(np.full(len(encoded), channel_id))
        payloads.extend(encoded)
    all_stamps = np.concatenate(stamps)
    all_channels = np.concatenate(channel_ids)
    for k in np.argsort(all_stamps, kind="stable"):
        ns = int(all_stamps[k]) * 1000
        writer.add_message(int(all_channels[k]), log_time=ns, publish_time=ns, data=payloads[k])
    writer.add_metadata("flightlab", {k[len("flightlab_"):]: str(v) for k, v in info.items()
                                      if k.startswith("flightlab_")})
    writer.add_metadata("info", {k: str(v) for k, v in info.items() if not k.startswith("flightlab_")})
    writer.add_metadata("parameters", {k: str(v) for k, v in parameters.items()})
    writer.finish()
    return buffer.getvalue()


def write_mcap(path: str | Path, topics: list[Topic], info: dict[str, Any], parameters: dict[str, Any]) -> Path:
    """Write an MCAP file atomically; see :func:`encode_mcap`."""
    data = encode_mcap(topics, info, parameters)
    return write_atomic(path, lambda p: p.write_bytes(data))
