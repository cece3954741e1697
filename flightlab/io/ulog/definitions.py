"""ULog definition messages: formats, info, parameters, subscriptions, log lines.

Each function decodes one message payload exactly as pyulog does, so that both readers
agree field by field; a payload pyulog would treat as corruption raises
:class:`ReaderRefused` and the file goes to pyulog. Message layouts flatten to numpy
structured dtypes; their size is bounded before any field name is built, so a format
bomb (huge arrays of nested types) fails at once with a one-line error.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from flightlab.errors import LogFormatError
from flightlab.io.ulog.format import MAX_ARRAY_SIZE, MAX_ROW_BYTES, SCALAR_TYPES

_UNPACKERS = {name: struct.Struct("<" + code).unpack for name, (code, _, _) in SCALAR_TYPES.items()}

Field = tuple[str, int, str]
"""One format field: (type name, array size or 0, field name)."""


class ReaderRefused(LogFormatError):
    """The fast reader does not handle this input exactly as pyulog does; pyulog reads it.

    Attributes
    ----------
    without_damage : bytes or None
        The file's bytes with the damaged regions the fast reader skipped cut out (what pyulog
        is given), or None when none were skipped.
    skipped : list of str
        A warning for each skipped region.
    """

    without_damage: bytes | None = None
    skipped: list[str] = []


def text(raw: bytes) -> str:
    """A ULog string (UTF-8, undecodable bytes dropped)."""
    return raw.decode("utf-8", "ignore")


def _refuse(path: Path, what: str) -> ReaderRefused:
    return ReaderRefused(path, f"fast ULog reader: {what}")


def parse_format(path: Path, payload: bytes) -> tuple[str, list[Field]]:
    """A format message ``name:type field;type[n] field;...``."""
    try:
        parts = payload.decode("utf-8", "ignore").split(":")
        name, body = parts[0], parts[1]
        fields = []
        append = fields.append
        for item in body.split(";"):
            if not item:
                continue
            type_str, space, field_name = item.partition(" ")
            if not space:
                raise IndexError(item)
            if " " in field_name:
                field_name = field_name.split(" ")[0]
            if "[" not in type_str:
                append((type_str, 0, field_name))
                continue
            bracket = type_str.find("[")
            size = int(type_str[bracket + 1:type_str.find("]")])
            if size < 0 or size > MAX_ARRAY_SIZE:
                raise ValueError(size)
            append((type_str[:bracket], size, field_name))
    except (IndexError, ValueError):
        raise _refuse(path, "malformed format message") from None
    return name, fields


def parse_key_value(path: Path, payload: bytes) -> tuple[str, str, Any]:
    """An info or parameter payload ``uint8 key length, "type name", value``.

    Returns
    -------
    type, key, value
        Strings for ``char[n]``, numbers for scalar types, raw bytes otherwise.
    """
    try:
        key_len = payload[0]
        words = payload[1:1 + key_len].decode("utf-8", "ignore").split(" ")
        value_type, key = words[0], words[1]
        raw = payload[1 + key_len:]
        unpack = _UNPACKERS.get(value_type)
        if unpack is not None:
            value, = unpack(raw)
        elif value_type.startswith("char["):
            value: Any = raw.decode("utf-8", "ignore")
        else:
            value = raw
    except (IndexError, struct.error):
        raise _refuse(path, "malformed info or parameter message") from None
    return value_type, key, value


def parse_flag_bits(path: Path, payload: bytes) -> tuple[list[int], list[int], list[int]]:
    """Compat flags, incompat flags and appended-data offsets (trailing zeros dropped)."""
    if len(payload) < 40:
        raise _refuse(path, "short flag-bits message")
    compat, incompat = list(payload[0:8]), list(payload[8:16])
    offsets = list(struct.unpack("<3Q", payload[16:40]))
    while offsets and offsets[-1] == 0:
        offsets.pop()
    if incompat[0] & ~1 or any(incompat[1:]):
        raise _refuse(path, "unknown incompatible flag")
    return compat, incompat, offsets


def parse_log_line(path: Path, payload: bytes, tagged: bool) -> tuple[int, int, int, str]:
    """A logged string: (level, tag or -1, timestamp [us], message)."""
    head = 11 if tagged else 9
    if len(payload) < head:
        raise _refuse(path, "short logging message")
    if tagged:
        level, tag, stamp = struct.unpack("<BHQ", payload[:11])
    else:
        (level, stamp), tag = struct.unpack("<BQ", payload[:9]), -1
    return level, tag, stamp, text(payload[head:])


@dataclass
class Subscription:
    """One ``A`` message: a topic instance and the layout of its data rows.

    Attributes
    ----------
    name : str
        Topic (format) name.
    multi_id, msg_id : int
        Instance number and the id its data messages carry.
    dtype : numpy.dtype or None
        Row layout, fields flattened (``a.b[2].c``), trailing padding dropped; None for a
        topic that is not read.
    timestamp_offset : int
        Byte offset of ``timestamp`` in a row.
    """

    name: str
    multi_id: int
    msg_id: int
    dtype: np.dtype | None = None
    timestamp_offset: int = 0


def parse_subscription(path: Path, payload: bytes) -> Subscription:
    """An ``A`` message (instance, id, topic name); the layout is added by :func:`layout`."""
    if len(payload) < 3:
        raise _refuse(path, "short subscription message")
    return Subscription(text(payload[3:]), payload[0], payload[1] | (payload[2] << 8))


def row_bytes(path: Path, type_name: str, formats: dict[str, list[Field]],
              memo: dict[str, int], stack: tuple[str, ...] = ()) -> int:
    """Bytes of one ``type_name`` row, nested types included, without building names."""
    if type_name in memo:
        return memo[type_name]
    if type_name not in formats:
        raise _refuse(path, f"format {type_name!r} is not defined")
    if type_name in stack:
        raise _refuse(path, f"format {type_name!r} contains itself")
    total = 0
    for field_type, size, _ in formats[type_name]:
        if field_type in SCALAR_TYPES:
            one = SCALAR_TYPES[field_type][1]
        else:
            one = row_bytes(path, field_type, formats, memo, stack + (type_name,))
        total += one * max(size, 1)
    memo[type_name] = total
    return total


def layout(path: Path, sub: Subscription, formats: dict[str, list[Field]],
           memo: dict[str, int]) -> None:
    """Give ``sub`` its flattened row dtype and timestamp offset, as pyulog builds them.

    Raises
    ------
    LogFormatError
        The format flattens to more bytes than a ULog message can hold (a format bomb).
    ReaderRefused
        Undefined or self-referencing formats, duplicate names, no timestamp.
    """
    size = row_bytes(path, sub.name, formats, memo)
    if size > MAX_ROW_BYTES:
        raise LogFormatError(path, f"format of topic {sub.name!r} flattens to {size} bytes per "
                                   f"message, more than a ULog message can hold ({MAX_ROW_BYTES})")
    flat: list[tuple[str, str]] = []
    _flatten("", sub.name, formats, flat)
    while flat and flat[-1][0].startswith("_padding"):
        flat.pop()
    offset = 0
    for name, type_name in flat:
        if name == "timestamp":
            break
        offset += SCALAR_TYPES[type_name][1]
    try:
        dtype = np.dtype([(name, SCALAR_TYPES[t][2]) for name, t in flat]).newbyteorder("<")
    except ValueError:
        raise _refuse(path, f"topic {sub.name!r} has duplicate field names") from None
    if offset + 8 > dtype.itemsize:
        raise _refuse(path, f"topic {sub.name!r} has no timestamp")
    sub.dtype, sub.timestamp_offset = dtype, offset


def _flatten(prefix: str, type_name: str, formats: dict[str, list[Field]],
             out: list[tuple[str, str]]) -> None:
    for field_type, size, name in formats[type_name]:
        if field_type in SCALAR_TYPES:
            if size > 0:
                out.extend((f"{prefix}{name}[{i}]", field_type) for i in range(size))
            else:
                out.append((prefix + name, field_type))
        elif size > 0:
            for i in range(size):
                _flatten(f"{prefix}{name}[{i}].", field_type, formats, out)
        else:
            _flatten(f"{prefix}{name}.", field_type, formats, out)
