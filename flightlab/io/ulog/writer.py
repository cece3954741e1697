"""Write ULog files from numpy structured arrays.

pyulog can only re-write a file it parsed, one ``struct.pack`` per field and sample;
this writer packs whole topics at once, which keeps simulating and writing 20
reference logs within seconds. The output follows the ULog v1 specification and
reads back with pyulog.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from flightlab.atomic import write_atomic
from flightlab.io.ulog.source import ULOG_MAGIC

_ULOG_TYPES = {
    np.dtype("int8"): "int8_t", np.dtype("uint8"): "uint8_t", np.dtype("int16"): "int16_t",
    np.dtype("uint16"): "uint16_t", np.dtype("int32"): "int32_t", np.dtype("uint32"): "uint32_t",
    np.dtype("int64"): "int64_t", np.dtype("uint64"): "uint64_t", np.dtype("float32"): "float",
    np.dtype("float64"): "double", np.dtype("bool"): "bool",
}


@dataclass
class Topic:
    """One topic instance to write.

    Attributes
    ----------
    name : str
        Topic (message format) name.
    data : ndarray
        Structured array; its first field must be ``timestamp`` (uint64 [us]).
        Sub-array fields (shape ``(n,)``) become ULog arrays ``type[n] name``.
    multi_id : int
        Instance number.
    """

    name: str
    data: np.ndarray
    multi_id: int = 0


def _format_string(name: str, dtype: np.dtype) -> str:
    if dtype.names[0] != "timestamp" or dtype["timestamp"] != np.dtype("uint64"):
        raise ValueError(f"topic {name}: the first field must be a uint64 'timestamp'")
    parts = []
    for field in dtype.names:
        sub = dtype[field]
        if sub.subdtype is not None:
            base, shape = sub.subdtype
            parts.append(f"{_ULOG_TYPES[base]}[{int(np.prod(shape))}] {field}")
        else:
            parts.append(f"{_ULOG_TYPES[sub]} {field}")
    return f"{name}:" + ";".join(parts) + ";"


def _message(msg_type: bytes, payload: bytes) -> bytes:
    return struct.pack("<HB", len(payload), msg_type[0]) + payload


def _key_value(name: str, value: Any) -> bytes:
    if isinstance(value, bool):
        value = int(value)
    if isinstance(value, int):
        key, raw = f"int32_t {name}", struct.pack("<i", value)
    elif isinstance(value, float):
        key, raw = f"float {name}", struct.pack("<f", value)
    else:
        raw = str(value).encode()
        key = f"char[{len(raw)}] {name}"
    return struct.pack("<B", len(key)) + key.encode() + raw


def encode_ulog(topics: list[Topic], info: dict[str, Any], parameters: dict[str, Any],
                start_us: int) -> bytes:
    """The bytes of a ULog file holding ``topics`` (data interleaved in time order).

    Parameters
    ----------
    topics : list of Topic
        Topic instances; instances of one name must share a dtype.
    info : dict
        Info messages (str, int or float values).
    parameters : dict
        Initial parameters (int -> int32, float -> float32).
    start_us : int
        File header timestamp [us].
    """
    out = [ULOG_MAGIC + b"\x01" + struct.pack("<Q", start_us)]
    out.append(_message(b"B", bytes(16) + bytes(24)))
    formats: dict[str, np.dtype] = {}
    for topic in topics:
        dtype = topic.data.dtype
        if formats.setdefault(topic.name, dtype) != dtype:
            raise ValueError(f"topic {topic.name}: instances with different layouts")
    for name, dtype in formats.items():
        out.append(_message(b"F", _format_string(name, dtype).encode()))
    for key, value in info.items():
        out.append(_message(b"I", _key_value(key, value)))
    for key, value in parameters.items():
        out.append(_message(b"P", _key_value(key, value)))
    for msg_id, topic in enumerate(topics):
        out.append(_message(b"A", struct.pack("<BH", topic.multi_id, msg_id) + topic.name.encode()))
    out.append(_data_section(topics))
    return b"".join(out)


def _data_section(topics: list[Topic]) -> bytes:
    """All data messages as one buffer, sorted by timestamp (stable across topics)."""
    records, stamps, sizes = [], [], []
    for msg_id, topic in enumerate(topics):
        n, width = len(topic.data), topic.data.dtype.itemsize
        rec = np.empty((n, 5 + width), dtype=np.uint8)
        rec[:, 0:2] = np.frombuffer(struct.pack("<H", width + 2), dtype=np.uint8)
        rec[:, 2] = ord("D")
        rec[:, 3:5] = np.frombuffer(struct.pack("<H", msg_id), dtype=np.uint8)
        rec[:, 5:] = np.ascontiguousarray(topic.data).view(np.uint8).reshape(n, width)
        records.append(rec)
        stamps.append(topic.data["timestamp"])
        sizes.append(np.full(n, 5 + width, dtype=np.int64))
    if not records:
        return b""
    all_stamps, all_sizes = np.concatenate(stamps), np.concatenate(sizes)
    order = np.argsort(all_stamps, kind="stable")
    offsets = np.empty(len(order), dtype=np.int64)
    offsets[order] = np.concatenate([[0], np.cumsum(all_sizes[order])[:-1]])
    buf = np.empty(int(all_sizes.sum()), dtype=np.uint8)
    start = 0
    for rec in records:
        n, width = rec.shape
        where = offsets[start:start + n, None] + np.arange(width)
        buf[where] = rec
        start += n
    return buf.tobytes()


def write_ulog(path: str | Path, topics: list[Topic], info: dict[str, Any],
               parameters: dict[str, Any], start_us: int = 0) -> Path:
    """Write a ULog file atomically; see :func:`encode_ulog`."""
    data = encode_ulog(topics, info, parameters, start_us)
    return write_atomic(path, lambda p: p.write_bytes(data))
