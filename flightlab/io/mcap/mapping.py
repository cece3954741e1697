"""User mappings: which MCAP channels and fields are position, attitude and reference.

The mapping is a small TOML file (format in docs/mcap-mapping.md). Messages are decoded
with the decoder their encoding needs (JSON, protobuf with the schema in the file, ROS 2
CDR), fields are found by dotted paths, and the values are converted from the mapping's
frame (``ned``, ``enu`` or ``paper``) and angle unit into PX4 topic tables for :func:`assemble`.
A mapping file named :data:`FOLDER_MAPPING` beside a log applies to it unless another is given.
Every key is checked: an unknown one is an error naming the closest valid key.
"""
from __future__ import annotations

import difflib
import json
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from flightlab.errors import ConfigError
from flightlab.flight import HOLD_LIMIT_S
from flightlab.frames import euler_to_quaternion, swap_enu_ned_quaternion
from flightlab.io.px4 import MAV_TYPES

SECTIONS = {
    "position": ("vehicle_local_position", ("x", "y", "z"), ("vx", "vy", "vz")),
    "attitude": ("vehicle_attitude", (), ("qw", "qx", "qy", "qz", "roll", "pitch", "yaw")),
    "reference": ("trajectory_setpoint", ("x", "y", "z"), ("yaw",)),
}
"""Mapping section -> (PX4 topic it becomes, required fields, optional fields)."""

TOP_KEYS = ("frame", "controller", "vehicle", "angle_unit", *SECTIONS)
SECTION_KEYS = ("topic", "time", "time_unit")
EXTRA_KEYS = {"attitude": ("angle_unit",), "reference": ("angle_unit", "hold_s")}
"""Keys a section takes besides its fields and :data:`SECTION_KEYS`."""

FOLDER_MAPPING = "flightlab-mapping.toml"
"""A mapping with this name applies to the logs in its folder."""

TIME_UNITS = {"s": 1e6, "ms": 1e3, "us": 1.0, "ns": 1e-3}
FRAMES = ("ned", "enu", "paper")
ANGLE_UNITS = {"rad": 1.0, "deg": np.pi / 180.0}
VEHICLES = {name: number for number, name in MAV_TYPES.items()}


@dataclass(frozen=True)
class Mapped:
    """What a mapping gives a reader.

    Attributes
    ----------
    topics : dict
        PX4 topic -> [table] built from the mapped channels.
    controller : str or None
        Group label for analyse and report.
    mav_type : int or None
        MAVLink vehicle type the mapping states (2 = quadrotor).
    reference_hold_s : float
        How long [s] a reference sample stays valid (published-on-change setpoints need more).
    """

    topics: dict[str, list[dict[str, np.ndarray]]]
    controller: str | None
    mav_type: int | None
    reference_hold_s: float


def folder_mapping(log: str | Path) -> Path | None:
    """The :data:`FOLDER_MAPPING` file beside ``log``, if there is one."""
    candidate = Path(log).parent / FOLDER_MAPPING
    return candidate if candidate.is_file() else None


def _reject_unknown(path: Path, keys, valid, where: str) -> None:
    for key in keys:
        if key not in valid:
            close = difflib.get_close_matches(key, valid, n=1, cutoff=0.5)
            hint = f" (did you mean {close[0]!r}?)" if close else f" (valid: {', '.join(valid)})"
            raise ConfigError(path, f"unknown key {key!r} in {where}{hint}")


def _choice(path: Path, where: str, key: str, value, choices) -> None:
    if value not in choices:
        raise ConfigError(path, f"{where} {key} = {value!r}: must be one of {', '.join(choices)}")


def load_mapping(path: str | Path) -> dict[str, Any]:
    """Read and check a mapping file.

    Raises
    ------
    ConfigError
        Unreadable TOML, an unknown key (naming the closest valid one), a missing section or
        field, or a value outside its choices.
    """
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text())
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(path, f"cannot read mapping ({exc})") from None
    _reject_unknown(path, doc, TOP_KEYS, "the mapping")
    _choice(path, "the mapping's", "frame", doc.get("frame", "ned"), FRAMES)
    _choice(path, "the mapping's", "angle_unit", doc.get("angle_unit", "rad"), tuple(ANGLE_UNITS))
    _choice(path, "the mapping's", "vehicle", doc.get("vehicle", "quadrotor"), tuple(VEHICLES))
    if "position" not in doc:
        raise ConfigError(path, "a mapping needs a [position] section")
    for name in SECTIONS:
        section = doc.get(name)
        if section is None:
            continue
        if not isinstance(section, dict):
            raise ConfigError(path, f"{name} must be a [{name}] section")
        _, required, optional = SECTIONS[name]
        _reject_unknown(path, section, SECTION_KEYS + EXTRA_KEYS.get(name, ()) + required + optional, f"[{name}]")
        if "topic" not in section:
            raise ConfigError(path, f"[{name}] needs a topic")
        missing = [f for f in required if f not in section]
        if name == "attitude" and not ({"qw", "qx", "qy", "qz"} <= set(section)
                                       or {"roll", "pitch", "yaw"} <= set(section)):
            missing = ["qw, qx, qy, qz or roll, pitch, yaw"]
        if missing:
            raise ConfigError(path, f"[{name}] lacks {', '.join(missing)}")
        _choice(path, f"[{name}]", "time_unit", section.get("time_unit", "s"), tuple(TIME_UNITS))
        _choice(path, f"[{name}]", "angle_unit", section.get("angle_unit", "rad"), tuple(ANGLE_UNITS))
        hold = section.get("hold_s", HOLD_LIMIT_S)
        if isinstance(hold, bool) or not isinstance(hold, (int, float)) or not hold > 0:
            raise ConfigError(path, f"[{name}] hold_s = {hold!r}: must be a positive number of seconds")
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


def _to_ned(frame: str, x, y, z):
    if frame == "enu":
        return y, x, -z
    if frame == "paper":
        return x, y, -z
    return x, y, z


def _attitude_quaternion(frame: str, cols: dict[str, np.ndarray], scale: float) -> np.ndarray:
    """FRD-to-NED quaternions from mapped quaternion or Euler columns (Euler scaled to radians)."""
    if "qw" in cols:
        q = np.stack([cols["qw"], cols["qx"], cols["qy"], cols["qz"]], axis=-1)
    else:  # ZYX Euler angles of the mapping's body frame relative to its world frame
        q = euler_to_quaternion(cols["roll"] * scale, cols["pitch"] * scale, cols["yaw"] * scale)
    return swap_enu_ned_quaternion(q) if frame == "enu" else q


def apply_mapping(content, mapping: str | Path, warnings: list[str]) -> Mapped:
    """PX4 topic tables built from the mapped channels, and the mapping's other settings."""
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
        angle_scale = ANGLE_UNITS[section.get("angle_unit", doc.get("angle_unit", "rad"))]
        if name in ("position", "reference"):
            table["x"], table["y"], table["z"] = _to_ned(frame, cols["x"], cols["y"], cols["z"])
            if name == "position" and {"vx", "vy", "vz"} <= set(cols):
                table["vx"], table["vy"], table["vz"] = _to_ned(frame, cols["vx"], cols["vy"], cols["vz"])
            if name == "reference":
                yaw = cols.get("yaw", np.full(len(table["x"]), np.nan)) * angle_scale
                if frame == "enu":  # heading counter-clockwise from East -> clockwise from North
                    yaw = (np.pi / 2 - yaw + np.pi) % (2 * np.pi) - np.pi
                table = {"timestamp": table["timestamp"], "position[0]": table["x"],
                         "position[1]": table["y"], "position[2]": table["z"], "yaw": yaw}
        else:
            q = _attitude_quaternion(frame, cols, angle_scale)
            for i in range(4):
                table[f"q[{i}]"] = q[:, i]
        order = np.argsort(table["timestamp"], kind="stable")
        topics[px4_topic] = [{k: np.asarray(v)[order] for k, v in table.items()}]
    vehicle = doc.get("vehicle")
    return Mapped(topics, doc.get("controller"), VEHICLES[vehicle] if vehicle else None,
                  float(doc.get("reference", {}).get("hold_s", HOLD_LIMIT_S)))
