"""User mappings: which MCAP channels and fields are position, attitude and reference.

The mapping is a small TOML file (format in docs/mcap-mapping.md). Messages are decoded
with the decoder their encoding needs (JSON, protobuf with the schema in the file, ROS 2
CDR), fields are found by dotted paths, and the values are converted from the mapping's
frame (``ned``, ``enu`` or ``paper``) into PX4 topic tables for :func:`assemble`.
"""
from __future__ import annotations

import json
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from flightlab.errors import ConfigError
from flightlab.frames import euler_to_quaternion

SECTIONS = {
    "position": ("vehicle_local_position", ("x", "y", "z"), ("vx", "vy", "vz")),
    "attitude": ("vehicle_attitude", (), ("qw", "qx", "qy", "qz", "roll", "pitch", "yaw")),
    "reference": ("trajectory_setpoint", ("x", "y", "z"), ("yaw",)),
}
"""Mapping section -> (PX4 topic it becomes, required fields, optional fields)."""

TIME_UNITS = {"s": 1e6, "ms": 1e3, "us": 1.0, "ns": 1e-3}
FRAMES = ("ned", "enu", "paper")
_ENU_TO_NED_Q = np.array([0.0, np.sqrt(0.5), np.sqrt(0.5), 0.0])   # 180 deg about (1, 1, 0)
_FLU_TO_FRD_Q = np.array([0.0, 1.0, 0.0, 0.0])                     # 180 deg about x


def load_mapping(path: str | Path) -> dict[str, Any]:
    """Read and check a mapping file."""
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(path, f"cannot read mapping ({exc})") from None
    if doc.get("frame", "ned") not in FRAMES:
        raise ConfigError(path, f"frame must be one of {', '.join(FRAMES)}")
    if "position" not in doc:
        raise ConfigError(path, "a mapping needs a [position] section")
    for name, section in doc.items():
        if name in ("frame", "controller"):
            continue
        if name not in SECTIONS:
            raise ConfigError(path, f"unknown section [{name}] (position, attitude, reference)")
        if "topic" not in section:
            raise ConfigError(path, f"[{name}] needs a topic")
        missing = [f for f in SECTIONS[name][1] if f not in section]
        if name == "attitude" and not ({"qw", "qx", "qy", "qz"} <= set(section)
                                       or {"roll", "pitch", "yaw"} <= set(section)):
            missing = ["qw, qx, qy, qz or roll, pitch, yaw"]
        if missing:
            raise ConfigError(path, f"[{name}] lacks {', '.join(missing)}")
        if section.get("time_unit", "s") not in TIME_UNITS:
            raise ConfigError(path, f"[{name}] time_unit must be one of {', '.join(TIME_UNITS)}")
    return doc


def _decoder(data):
    encoding = data.channel.message_encoding
    if encoding == "json":
        return lambda payload: json.loads(payload)
    if encoding == "protobuf":
        from mcap_protobuf.decoder import DecoderFactory
    elif encoding == "cdr":
        from mcap_ros2.decoder import DecoderFactory
    else:
        raise ValueError(f"message encoding {encoding!r} is not supported")
    decoder = DecoderFactory().decoder_for(encoding, data.schema)
    if decoder is None:
        raise ValueError(f"no decoder for schema {data.schema.name if data.schema else None}")
    return decoder


def _get(message, path: str):
    value = message
    for part in path.split("."):
        if isinstance(value, dict):
            value = value.get(part)
        else:
            value = getattr(value, part, None)
        if value is None:
            return None
    return value


def _seconds(value) -> float | None:
    """A time value: a number, a ROS stamp (sec, nanosec) or a protobuf Timestamp (seconds, nanos)."""
    for sec, nsec in (("sec", "nanosec"), ("seconds", "nanos")):
        s = _get(value, sec)
        if s is not None and not isinstance(value, (int, float)):
            return float(s) + float(_get(value, nsec) or 0) * 1e-9
    return None if value is None else float(value)


def _quat_multiply(a, b):
    w1, x1, y1, z1 = np.moveaxis(a, -1, 0)
    w2, x2, y2, z2 = np.moveaxis(b, -1, 0)
    return np.stack([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2], axis=-1)


def _to_ned(frame: str, x, y, z):
    if frame == "enu":
        return y, x, -z
    if frame == "paper":
        return x, y, -z
    return x, y, z


def _quat_to_ned(frame: str, q):
    if frame == "enu":  # ENU/FLU (ROS REP 103) -> NED/FRD
        return _quat_multiply(_quat_multiply(_ENU_TO_NED_Q, q), _FLU_TO_FRD_Q)
    return q


def apply_mapping(content, mapping: str | Path, warnings: list[str]):
    """PX4 topic tables built from the mapped channels, and the controller label if given."""
    doc = load_mapping(mapping)
    frame = doc.get("frame", "ned")
    by_topic = {c.channel.topic: c for c in content.channels.values()}
    topics = {}
    for name, (px4_topic, required, optional) in SECTIONS.items():
        section = doc.get(name)
        if section is None:
            continue
        data = by_topic.get(section["topic"])
        if data is None:
            raise ConfigError(mapping, f"[{name}] topic {section['topic']!r} is not in the file "
                                       f"(channels: {', '.join(sorted(by_topic))})")
        try:
            decode = _decoder(data)
            messages = [decode(p) for p in data.payloads]
        except Exception as exc:
            raise ConfigError(mapping, f"[{name}] cannot decode {section['topic']}: {exc}") from None
        time_field = section.get("time", "log_time")
        if time_field == "log_time":
            stamps = np.asarray(data.log_times, dtype=np.float64) / 1e3
        else:
            scale = TIME_UNITS[section.get("time_unit", "s")]
            seconds = [_seconds(_get(m, time_field)) for m in messages]
            stamps = np.array([np.nan if s is None else s * scale for s in seconds])
        columns = {key: np.array([np.nan if (v := _get(m, section[key])) is None else float(v)
                                  for m in messages]) for key in required + optional if key in section}
        keep = np.isfinite(stamps)
        if not keep.all():
            warnings.append(f"{section['topic']}: {int((~keep).sum())} messages without a time, dropped")
        table: dict[str, np.ndarray] = {"timestamp": np.round(stamps[keep]).astype(np.uint64)}
        cols = {k: v[keep] for k, v in columns.items()}
        if name in ("position", "reference"):
            table["x"], table["y"], table["z"] = _to_ned(frame, cols["x"], cols["y"], cols["z"])
            if name == "position" and {"vx", "vy", "vz"} <= set(cols):
                table["vx"], table["vy"], table["vz"] = _to_ned(frame, cols["vx"], cols["vy"], cols["vz"])
            if name == "reference":
                table = {"timestamp": table["timestamp"], "position[0]": table["x"],
                         "position[1]": table["y"], "position[2]": table["z"],
                         "yaw": cols.get("yaw", np.full(len(table["x"]), np.nan))}
        else:
            if "qw" in cols:
                q = np.stack([cols["qw"], cols["qx"], cols["qy"], cols["qz"]], axis=-1)
                q = _quat_to_ned(frame, q)
            else:
                if frame == "enu":
                    raise ConfigError(mapping, "[attitude] in the enu frame needs a quaternion")
                q = euler_to_quaternion(cols["roll"], cols["pitch"], cols["yaw"])
            for i in range(4):
                table[f"q[{i}]"] = q[:, i]
        order = np.argsort(table["timestamp"], kind="stable")
        topics[px4_topic] = [{k: np.asarray(v)[order] for k, v in table.items()}]
    return topics, doc.get("controller")
