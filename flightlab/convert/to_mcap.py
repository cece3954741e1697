"""ULog -> ROS 2 MCAP: every topic, the ULog's own message formats as schemas, metadata, log records.

Each topic instance becomes a CDR channel ``/fmu/out/<topic>`` (instance k > 0: ``<topic>_<k>``)
with channel metadata ``ulog_topic`` and ``multi_id``; its schema (``ros2msg``) is generated from
the format definitions in the file, so it matches the PX4 version that wrote it. Messages are
timed by their ``timestamp`` field (log time = publish time = timestamp [us] as ns).
Logged text messages go to ``/rosout`` (``rcl_interfaces/msg/Log``). Metadata records:
``info`` and ``parameters`` (values as text, byte arrays in hex) and ``ulog`` (JSON: value types, changed parameters,
parameter defaults, multi-part info, dropouts, the file's start time), which the conversion back
uses to restore the ULog exactly.
"""
from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np

from flightlab.atomic import write_atomic
from flightlab.convert.result import Conversion
from flightlab.convert.ros_messages import ROS_LOG_LEVELS, definition, encoder, ros_time
from flightlab.convert.schema import cdr_dtype, flat_fields, formats_from_ulog, ros2msg
from flightlab.io.mcap.cdr import encode_fixed
from flightlab.io.mcap.writer import ros_topic, start_writer
from flightlab.io.ulog.reader import parse_ulog

ULOG_TO_ROS_LEVEL = {0: "FATAL", 1: "FATAL", 2: "FATAL", 3: "ERROR", 4: "WARN", 5: "INFO", 6: "INFO", 7: "DEBUG"}
"""ULog (syslog) level -> ROS 2 log level; PX4 emits 0 (panic), 3, 4, 6 and 7."""

LOG_TOPIC = "/rosout"


def channel_topic(name: str, multi_id: int) -> str:
    """MCAP topic of a ULog topic instance."""
    base = ros_topic(name)
    return base if multi_id == 0 else f"{base}_{multi_id}"


def ulog_level(raw: int) -> int:
    """Syslog level 0-7 of a ULog logging message (PX4 writes it as an ASCII digit)."""
    return raw - ord("0") if raw >= ord("0") else raw


def metadata_text(value) -> str:
    """An info value as metadata text: byte arrays in hex, everything else as ``str``."""
    return value.hex() if isinstance(value, (bytes, bytearray)) else str(value)


def _ulog_metadata(ulog) -> dict[str, str]:
    """The ``ulog`` metadata record: everything the conversion back needs beyond topics and text values."""
    parameter_types = {k: "int32_t" if isinstance(v, int) else "float" for k, v in ulog.initial_parameters.items()}
    return {
        "start_timestamp": str(ulog.start_timestamp),
        "info_types": json.dumps(ulog._msg_info_dict_types),
        "parameter_types": json.dumps(parameter_types),
        "changed_parameters": json.dumps([[int(t), k, v] for t, k, v in ulog.changed_parameters]),
        "parameter_defaults": json.dumps({str(bits): values for bits, values in ulog._default_parameters.items()}),
        "info_multiple": json.dumps({k: [[metadata_text(c) for c in parts] for parts in v]
                                     for k, v in ulog.msg_info_multiple_dict.items()}),
        "info_multiple_types": json.dumps(ulog._msg_info_multiple_dict_types),
        "dropouts": json.dumps([[int(d.timestamp), int(d.duration)] for d in ulog.dropouts]),
    }


def _log_records(ulog) -> list[tuple[int, dict]]:
    records = [(m.timestamp, "px4", m) for m in ulog.logged_messages]
    for tag, messages in ulog.logged_messages_tagged.items():
        records.extend((m.timestamp, f"px4.tag{tag}", m) for m in messages)
    return [(int(t), {"stamp": ros_time(t), "level": ROS_LOG_LEVELS[ULOG_TO_ROS_LEVEL.get(ulog_level(m.log_level), "INFO")],
                      "name": name, "msg": m.message, "file": "", "function": "", "line": 0})
            for t, name, m in sorted(records, key=lambda r: r[0])]


def ulog_to_mcap(source: Path, target: Path, profile: str | None = None) -> Conversion:
    """Convert a ULog file to MCAP; see the module docstring. Returns what was written."""
    ulog, _ = parse_ulog(source)
    formats = formats_from_ulog(ulog.message_formats)
    result = Conversion(source, target)
    buffer = io.BytesIO()
    writer = start_writer(buffer)
    schema_ids: dict[str, int] = {}
    stamps, channel_ids, payloads = [], [], []
    tables = {}
    for d in sorted(ulog.data_list, key=lambda d: (d.name, d.multi_id)):
        fields = flat_fields(d.name, formats)
        missing = [n for n, _ in fields if n not in d.data]
        if missing or "timestamp" not in d.data:
            result.skipped.append((d.name, f"fields {', '.join(missing[:3]) or 'timestamp'} not in the data"))
            continue
        if d.name not in schema_ids:
            schema_name, text = ros2msg(d.name, formats)
            schema_ids[d.name] = writer.register_schema(schema_name, "ros2msg", text.encode())
        channel = writer.register_channel(channel_topic(d.name, d.multi_id), "cdr", schema_ids[d.name],
                                          metadata={"ulog_topic": d.name, "multi_id": str(d.multi_id)})
        encoded = encode_fixed({n: d.data[n] for n, _ in fields}, cdr_dtype(fields))
        stamps.append(np.asarray(d.data["timestamp"], dtype=np.int64))
        channel_ids.append(np.full(len(encoded), channel))
        payloads.extend(encoded)
        result.topics.append((channel_topic(d.name, d.multi_id), len(encoded)))
        tables[(d.name, d.multi_id)] = d.data
    logs = _log_records(ulog)
    if logs:
        log_schema = writer.register_schema("rcl_interfaces/msg/Log", "ros2msg", definition("rcl_interfaces/msg/Log").encode())
        log_channel = writer.register_channel(LOG_TOPIC, "cdr", log_schema)
        encode = encoder("rcl_interfaces/msg/Log")
        stamps.append(np.array([t for t, _ in logs], dtype=np.int64))
        channel_ids.append(np.full(len(logs), log_channel))
        payloads.extend(bytes(encode(m)) for _, m in logs)
        result.log_messages = len(logs)
    if profile == "foxglove":
        from flightlab.convert.foxglove import pose_messages

        for topic, schema_name, times, messages in pose_messages(tables):
            sid = writer.register_schema(schema_name, "ros2msg", definition(schema_name).encode())
            cid = writer.register_channel(topic, "cdr", sid)
            encode = encoder(schema_name)
            stamps.append(np.asarray(times, dtype=np.int64))
            channel_ids.append(np.full(len(messages), cid))
            payloads.extend(bytes(encode(m)) for m in messages)
            result.extra.append(f"{topic} ({schema_name}, {len(messages)} messages)")
    if stamps:
        all_stamps, all_channels = np.concatenate(stamps), np.concatenate(channel_ids)
        order = np.argsort(all_stamps, kind="stable")
        add = writer.add_message
        for k, ns, channel in zip(order.tolist(), (all_stamps[order] * 1000).tolist(), all_channels[order].tolist()):
            add(channel, log_time=ns, publish_time=ns, data=payloads[k])
    writer.add_metadata("info", {k: metadata_text(v) for k, v in ulog.msg_info_dict.items()})
    writer.add_metadata("parameters", {k: str(v) for k, v in ulog.initial_parameters.items()})
    writer.add_metadata("ulog", _ulog_metadata(ulog))
    writer.finish()
    data = buffer.getvalue()
    write_atomic(target, lambda p: p.write_bytes(data))
    return result
