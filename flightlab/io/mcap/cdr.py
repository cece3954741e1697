"""ROS 2 message definitions and fixed-size CDR layouts as numpy structured dtypes.

A message whose fields are all primitives or fixed-size arrays (every px4_msgs message
flightlab reads) has the same CDR layout for every sample: little-endian, each primitive
aligned to its size from the start of the payload (after the 4-byte encapsulation header).
One structured dtype then decodes a whole channel in one pass and encodes it the same way.
Messages with strings, sequences or nested types have no fixed layout (``layout`` is None).
"""
from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

PRIMITIVES = {
    "bool": "?", "byte": "u1", "char": "u1", "int8": "i1", "uint8": "u1", "int16": "<i2",
    "uint16": "<u2", "int32": "<i4", "uint32": "<u4", "int64": "<i8", "uint64": "<u8",
    "float32": "<f4", "float64": "<f8",
}
CDR_LE_HEADER = b"\x00\x01\x00\x00"
_FIELD = re.compile(r"^([A-Za-z0-9_/]+)(\[(\d*)\])?\s+([A-Za-z0-9_]+)(\s+.*)?$")


@dataclass(frozen=True)
class Field:
    """One top-level field: type name, array length (0 = scalar, None = unbounded) and name."""

    type: str
    length: int | None
    name: str


def parse_msgdef(text: str) -> list[Field]:
    """Top-level fields of a ROS 2 ``.msg`` text (the first definition if several are bundled)."""
    fields = []
    for raw in text.split("\n" + "=" * 80)[0].splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line or line.startswith("="):
            continue
        match = _FIELD.match(line)
        if not match:
            continue
        type_, bracket, size, name, rest = match.groups()
        if rest and rest.strip().startswith("="):
            continue  # a constant
        if "=" in name:
            continue
        fields.append(Field(type_, (int(size) if size else None) if bracket else 0, name))
    return fields


def layout(fields: list[Field]) -> np.dtype | None:
    """Structured dtype of the payload after the encapsulation header, or None if not fixed-size.

    Field names are flat as in ULog: array element i of ``f`` is ``f[i]``.
    """
    names, formats, offsets = [], [], []
    offset = 0
    for f in fields:
        if f.type not in PRIMITIVES or f.length is None:
            return None
        fmt = np.dtype(PRIMITIVES[f.type])
        align = min(fmt.itemsize, 8)
        count = f.length or 1
        offset = (offset + align - 1) // align * align
        for i in range(count):
            names.append(f"{f.name}[{i}]" if f.length else f.name)
            formats.append(fmt)
            offsets.append(offset + i * fmt.itemsize)
        offset += count * fmt.itemsize
    return np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": offset})


def decode_fixed(rows: np.ndarray, dtype: np.dtype) -> dict[str, np.ndarray] | None:
    """Decode equal-length CDR payloads, one per row of a uint8 array, with one dtype.

    None if they do not fit it (shorter than the layout, or not little-endian CDR).
    """
    if not len(rows):
        return {name: np.zeros(0, dtype[name]) for name in dtype.names}
    if rows.shape[1] < dtype.itemsize + 4 or (rows[:, :4] != np.frombuffer(CDR_LE_HEADER, np.uint8)).any():
        return None
    body = np.ascontiguousarray(rows[:, 4: 4 + dtype.itemsize])
    records = body.view(dtype).reshape(-1)
    return {name: records[name].copy() for name in dtype.names}


def encode_fixed(columns: dict[str, np.ndarray], dtype: np.dtype) -> list[bytes]:
    """CDR payloads (with the little-endian header) for columns named as in ``dtype``."""
    n = len(next(iter(columns.values())))
    records = np.zeros(n, dtype=dtype)
    for name in dtype.names:
        if name in columns:
            records[name] = columns[name]
    padded = (dtype.itemsize + 3) // 4 * 4  # serializers pad the payload to 4 bytes
    buf = np.zeros((n, padded), dtype=np.uint8)
    buf[:, : dtype.itemsize] = records.view(np.uint8).reshape(n, dtype.itemsize)
    return [CDR_LE_HEADER + row.tobytes() for row in buf]


def flatten_message(obj, fields: list[Field]) -> dict[str, object]:
    """A decoded message object as flat ``name`` / ``name[i]`` values (generic decoder path)."""
    out = {}
    for f in fields:
        value = getattr(obj, f.name, None)
        if f.length == 0:
            out[f.name] = value
        elif value is not None:
            for i, v in enumerate(value):
                out[f"{f.name}[{i}]"] = v
    return out
