"""ROS 2 MCAP (px4_msgs or any fixed-size message) -> ULog.

Every CDR channel whose ``ros2msg`` schema has a fixed size and a ``timestamp`` field becomes a
ULog topic: its name from the channel metadata ``ulog_topic`` (files flightlab converted) or the
PX4 name of the ROS topic (``/fmu/out/vehicle_status_v1`` -> ``vehicle_status``), its format from
the schema. ``/rosout`` records become ULog logging messages. Info and parameters come from the
``info``, ``flightlab`` and ``parameters`` metadata records, typed by the ``ulog`` record where the
file has one (else integers as int32, other numbers as float, the rest as text). Channels of
other encodings, with strings or sequences, or without a timestamp are listed as not converted.
"""
from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np

from flightlab.atomic import write_atomic
from flightlab.convert.result import Conversion
from flightlab.convert.schema import (Formats, SchemaError, cdr_dtype, flat_fields, formats_from_ros2msg,
                                      packed_dtype, ulog_format_text)
from flightlab.convert.to_mcap import LOG_TOPIC
from flightlab.io.mcap.cdr import decode_fixed
from flightlab.io.mcap.reader import scan_mcap
from flightlab.io.px4 import canonical_topic
from flightlab.io.ulog.format import MAGIC
from flightlab.io.ulog.writer import Topic, data_records, interleave, typed_key_value, ulog_message

ROS_TO_ULOG_LEVEL = {10: 7, 20: 6, 30: 4, 40: 3, 50: 0}
"""ROS 2 log level -> ULog (syslog) level: DEBUG 7, INFO 6, WARN 4, ERROR 3, FATAL 0 (PX4's panic)."""


def _infer_type(text: str) -> tuple[str, object]:
    for type_, cast in (("int32_t", int), ("float", float)):
        try:
            value = cast(text)
        except ValueError:
            continue
        if type_ == "float" or -2**31 <= value < 2**31:
            return type_, value
    return "char", text


def _typed(text: str, type_: str | None) -> tuple[str, object]:
    if type_ is None:
        return _infer_type(text)
    if type_.startswith("char"):
        return type_, text
    if "[" in type_:
        return type_, bytes.fromhex(text)
    if type_ in ("float", "double"):
        return type_, float(text)
    if type_ == "bool":
        return type_, text in ("True", "1")
    return type_, int(text)


def _decode_log(data) -> list[tuple[int, int, str, str]]:
    """(timestamp [us], ULog level, logger name, text) of each ``/rosout`` record."""
    from mcap_ros2.decoder import DecoderFactory

    decode = DecoderFactory().decoder_for("cdr", data.schema)
    out = []
    for payload in data.payloads:
        m = decode(payload)
        stamp = int(m.stamp.sec) * 1_000_000 + int(m.stamp.nanosec) // 1000
        out.append((stamp, ROS_TO_ULOG_LEVEL.get(int(m.level), 6), str(m.name), str(m.msg)))
    return out


def mcap_to_ulog(source: Path, target: Path) -> Conversion:
    """Convert an MCAP file to ULog; see the module docstring. Returns what was written."""
    content = scan_mcap(source)
    result = Conversion(source, target)
    formats: Formats = {}
    topics: list[tuple[str, int, np.ndarray]] = []
    instances: dict[str, int] = {}
    logs: list[tuple[int, int, str, str]] = []
    for cid in sorted(content.channels):
        data = content.channels[cid]
        topic = data.channel.topic
        schema = data.schema
        if schema is None or schema.encoding != "ros2msg" or data.channel.message_encoding != "cdr":
            result.skipped.append((topic, f"{data.channel.message_encoding} messages, not ROS 2 CDR"))
            continue
        if topic == LOG_TOPIC and schema.name.endswith("Log"):
            try:
                logs.extend(_decode_log(data))
            except Exception as exc:  # the library raises bare exceptions on schemas it cannot parse
                result.skipped.append((topic, f"cannot decode log records ({exc})"))
            continue
        try:
            main, defs = formats_from_ros2msg(schema.name, schema.data.decode())
        except (SchemaError, UnicodeDecodeError) as exc:
            result.skipped.append((topic, str(exc)))
            continue
        name = data.channel.metadata.get("ulog_topic") or canonical_topic(topic)
        if main != name:
            defs[name] = defs.pop(main)
        clash = [k for k, v in defs.items() if k in formats and formats[k] != v]
        fields = flat_fields(name, defs)
        if clash:
            result.skipped.append((topic, f"format {clash[0]} differs from another channel's"))
            continue
        if "timestamp" not in dict(fields):
            result.skipped.append((topic, "no timestamp field"))
            continue
        dtype = cdr_dtype(fields)
        rows = data.rows(dtype.itemsize + 4)  # 4: the CDR header
        columns = decode_fixed(rows, dtype) if rows is not None else None
        if columns is None:
            result.skipped.append((topic, "messages do not have the schema's fixed size"))
            continue
        formats.update(defs)
        table = np.zeros(len(data.sizes), dtype=packed_dtype(fields))
        for column, _ in fields:
            table[column] = columns[column]
        multi_id = int(data.channel.metadata.get("multi_id", instances.get(name, 0)))
        instances[name] = multi_id + 1
        topics.append((name, multi_id, table))
        result.topics.append((name if multi_id == 0 else f"{name} (instance {multi_id})", len(table)))
    result.log_messages = len(logs)
    data = encode(content.metadata, formats, topics, logs)
    write_atomic(target, lambda p: p.write_bytes(data))
    return result


def encode(metadata: dict[str, dict[str, str]], formats: Formats, topics, logs) -> bytes:
    """The bytes of the ULog file: header, definitions from the metadata, then the data in time order."""
    ulog = metadata.get("ulog", {})
    info_types = json.loads(ulog.get("info_types", "{}"))
    parameter_types = json.loads(ulog.get("parameter_types", "{}"))
    stamps = [int(t["timestamp"][0]) for _, _, t in topics if len(t)]
    start = int(ulog.get("start_timestamp", min(stamps, default=0)))
    out = [MAGIC + b"\x01" + struct.pack("<Q", start), ulog_message(b"B", bytes(40))]
    for name in formats:
        out.append(ulog_message(b"F", ulog_format_text(name, formats).encode()))
    info = {f"flightlab_{k}": v for k, v in metadata.get("flightlab", {}).items()} | metadata.get("info", {})
    for key, text in info.items():
        type_, value = _typed(text, info_types.get(key))
        out.append(ulog_message(b"I", typed_key_value(type_, key, value)))
    multi_types = json.loads(ulog.get("info_multiple_types", "{}"))
    for key, messages in json.loads(ulog.get("info_multiple", "{}")).items():
        for chunks in messages:
            for k, chunk in enumerate(chunks):
                type_, value = _typed(chunk, multi_types.get(key, "char"))
                out.append(ulog_message(b"M", struct.pack("<B", int(k > 0)) + typed_key_value(type_, key, value)))
    for key, text in metadata.get("parameters", {}).items():
        type_, value = _typed(text, parameter_types.get(key))
        out.append(ulog_message(b"P", typed_key_value(type_, key, value)))
    for bits, values in json.loads(ulog.get("parameter_defaults", "{}")).items():
        for key, value in values.items():
            type_ = parameter_types.get(key, "int32_t" if isinstance(value, int) else "float")
            out.append(ulog_message(b"Q", struct.pack("<B", 1 << int(bits)) + typed_key_value(type_, key, value)))
    for msg_id, (name, multi_id, _) in enumerate(topics):
        out.append(ulog_message(b"A", struct.pack("<BH", multi_id, msg_id) + name.encode()))
    out.append(interleave(data_records([Topic(n, t, m) for n, m, t in topics]) + _extra_groups(ulog, parameter_types, logs)))
    return b"".join(out)


def _single(stamp: int, message: bytes) -> tuple[np.ndarray, np.ndarray]:
    return np.array([stamp], dtype=np.uint64), np.frombuffer(message, dtype=np.uint8)[None, :]


def _extra_groups(ulog: dict[str, str], parameter_types, logs) -> list[tuple[np.ndarray, np.ndarray]]:
    """Logging, changed-parameter and dropout messages, placed after the data of their timestamp."""
    groups = []
    for stamp, level, name, text in logs:
        body = text.encode()
        if name.startswith("px4.tag") and name[len("px4.tag"):].isdigit():
            payload = struct.pack("<BHQ", ord("0") + level, int(name[len("px4.tag"):]), stamp) + body
            groups.append(_single(stamp, ulog_message(b"C", payload)))
        else:
            groups.append(_single(stamp, ulog_message(b"L", struct.pack("<BQ", ord("0") + level, stamp) + body)))
    for stamp, key, value in json.loads(ulog.get("changed_parameters", "[]")):
        type_ = parameter_types.get(key, "int32_t" if isinstance(value, int) else "float")
        groups.append(_single(stamp, ulog_message(b"P", typed_key_value(type_, key, value))))
    for stamp, duration in json.loads(ulog.get("dropouts", "[]")):
        groups.append(_single(stamp, ulog_message(b"O", struct.pack("<H", duration))))
    return groups
