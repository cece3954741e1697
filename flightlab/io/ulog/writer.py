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
from flightlab.io.ulog.format import MAGIC, SCALAR_TYPES

_ULOG_TYPES = {np.dtype(numpy_type): name for name, (_, _, numpy_type) in SCALAR_TYPES.items()
               if name not in ("bool", "char")} | {np.dtype(bool): "bool"}
"""numpy dtype of a column -> the ULog type it is written as."""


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


def ulog_message(msg_type: bytes, payload: bytes) -> bytes:
    """One ULog message: uint16 payload size, uint8 type, payload."""
    return struct.pack("<HB", len(payload), msg_type[0]) + payload


VALUE_FORMATS = {name: "<" + code for name, (code, _, _) in SCALAR_TYPES.items() if name != "char"}
"""ULog primitive -> struct format of one value."""


def typed_key_value(type_: str, name: str, value: Any) -> bytes:
    """Key and value of an info or parameter message with an explicit ULog type.

    Text goes as ``char[n]`` (n from the encoded text); arrays of other primitives are given as bytes.
    """
    if type_.startswith("char"):
        raw = str(value).encode()
        type_ = f"char[{len(raw)}]"
    elif isinstance(value, bytes):  # an array of another primitive, e.g. uint8_t[n], given as its bytes
        raw = value
        base = type_.split("[", 1)[0]
        type_ = f"{base}[{len(raw) // struct.calcsize(VALUE_FORMATS[base])}]"
    else:
        raw = struct.pack(VALUE_FORMATS[type_], value)
    key = f"{type_} {name}".encode()
    return struct.pack("<B", len(key)) + key + raw


def _key_value(name: str, value: Any) -> bytes:
    if isinstance(value, bool):
        value = int(value)
    if isinstance(value, int):
        return typed_key_value("int32_t", name, value)
    if isinstance(value, float):
        return typed_key_value("float", name, value)
    return typed_key_value("char", name, value)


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
    out = [MAGIC + b"\x01" + struct.pack("<Q", start_us)]
    out.append(ulog_message(b"B", bytes(16) + bytes(24)))
    formats: dict[str, np.dtype] = {}
    for topic in topics:
        dtype = topic.data.dtype
        if formats.setdefault(topic.name, dtype) != dtype:
            raise ValueError(f"topic {topic.name}: instances with different layouts")
    for name, dtype in formats.items():
        out.append(ulog_message(b"F", _format_string(name, dtype).encode()))
    for key, value in info.items():
        out.append(ulog_message(b"I", _key_value(key, value)))
    for key, value in parameters.items():
        out.append(ulog_message(b"P", _key_value(key, value)))
    for msg_id, topic in enumerate(topics):
        out.append(ulog_message(b"A", struct.pack("<BH", topic.multi_id, msg_id) + topic.name.encode()))
    out.append(interleave(data_records(topics)))
    return b"".join(out)


def data_records(topics: list[Topic]) -> list[tuple[np.ndarray, np.ndarray]]:
    """Each topic's data messages as (timestamps, one row of bytes per message); msg id = list index."""
    groups = []
    for msg_id, topic in enumerate(topics):
        n, width = len(topic.data), topic.data.dtype.itemsize
        rec = np.empty((n, 5 + width), dtype=np.uint8)
        rec[:, 0:2] = np.frombuffer(struct.pack("<H", width + 2), dtype=np.uint8)
        rec[:, 2] = ord("D")
        rec[:, 3:5] = np.frombuffer(struct.pack("<H", msg_id), dtype=np.uint8)
        rec[:, 5:] = np.ascontiguousarray(topic.data).view(np.uint8).reshape(n, width)
        groups.append((np.asarray(topic.data["timestamp"]), rec))
    return groups


def interleave(groups: list[tuple[np.ndarray, np.ndarray]]) -> bytes:
    """Messages of all groups as one buffer, sorted by timestamp (stable: earlier groups first on ties).

    Parameters
    ----------
    groups : list of (ndarray, ndarray)
        Timestamps [us] and a 2-D uint8 array of equally long encoded messages, one row each.
    """
    groups = [(stamps, rec) for stamps, rec in groups if len(rec)]
    if not groups:
        return b""
    all_stamps = np.concatenate([stamps for stamps, _ in groups])
    all_sizes = np.concatenate([np.full(len(rec), rec.shape[1], dtype=np.int64) for _, rec in groups])
    order = np.argsort(all_stamps, kind="stable")
    offsets = np.empty(len(order), dtype=np.int64)
    offsets[order] = np.concatenate([[0], np.cumsum(all_sizes[order])[:-1]])
    buf = np.empty(int(all_sizes.sum()), dtype=np.uint8)
    start = 0
    for _, rec in groups:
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
