"""ROS 2 message definitions and fixed-size CDR layouts as numpy structured dtypes.

A message whose fields are all primitives or fixed-size arrays (every px4_msgs message
flightlab reads) has the same CDR layout for every sample: little-endian, each primitive
aligned to its size from the start of the payload (after the 4-byte encapsulation header).
One structured dtype then decodes a whole channel in one pass and encodes it the same way.
Messages with strings, sequences or nested types have no fixed layout (``layout`` is None).

Schemas come from the file, so they are bounded before anything is built from them
(:func:`check_schema`): a fixed array may not exceed ``MAX_ARRAY`` elements, nesting may
not exceed ``MAX_DEPTH`` levels, and a message may not flatten to more than ``MAX_FIELDS``
values.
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
_ANY_FIELD = re.compile(r"^([A-Za-z0-9_/]+)(?:<=\d+)?(?:\[(<=)?(\d*)\])?\s+[A-Za-z0-9_]+(\s+.*)?$")
_SEPARATOR = "=" * 80
MAX_ARRAY = 65536
"""Largest fixed or bounded array a schema may declare [elements]."""
MAX_DEPTH = 32
"""Deepest nesting of message types a schema may declare [levels]."""
MAX_FIELDS = 100_000
"""Most values one message may flatten to (fixed arrays expanded) [values]."""
SCALARS = set(PRIMITIVES) | {"string", "wstring", "time", "duration"}


class SchemaError(ValueError):
    """A message definition beyond the bounds a decoder will build."""


def check_schema(text: str) -> None:
    """Refuse a ROS 2 message definition (with its bundled sub-definitions) beyond the bounds.

    Raises
    ------
    SchemaError
        A fixed array above ``MAX_ARRAY``, nesting deeper than ``MAX_DEPTH``, or more than
        ``MAX_FIELDS`` flattened values.
    """
    sections = text.split("\n" + _SEPARATOR)
    definitions = {"": sections[0]}
    for section in sections[1:]:
        body = section.lstrip("=").lstrip("\n")
        header, _, rest = body.partition("\n")
        if header.startswith("MSG:"):
            name = header[4:].strip()
            definitions[name] = rest
            definitions.setdefault(name.rsplit("/", 1)[-1], rest)
    sizes: dict[str, int] = {}

    def size(name: str, depth: int) -> int:
        if depth > MAX_DEPTH:
            raise SchemaError(f"message types nest deeper than {MAX_DEPTH} levels")
        if name in sizes:
            return sizes[name]
        total = 0
        for raw in definitions.get(name, "").splitlines():
            match = _ANY_FIELD.match(raw.split("#", 1)[0].strip())
            if not match or (match.group(4) or "").strip().startswith("="):
                continue
            type_, _, length = match.group(1), match.group(2), match.group(3)
            count = int(length) if length else 1
            if count > MAX_ARRAY:
                raise SchemaError(f"an array of {count} elements exceeds the limit of {MAX_ARRAY}")
            base = type_.split("<=")[0]
            if base in SCALARS:
                inner = 1
            else:
                key = base if base in definitions else base.replace("/msg/", "/").rsplit("/", 1)[-1]
                inner = size(key, depth + 1) if key in definitions else 1
            total += count * inner
            if total > MAX_FIELDS:
                raise SchemaError(f"the message flattens to more than {MAX_FIELDS} values")
        sizes[name] = total
        return total

    size("", 0)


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
    """Decode CDR payloads, one per row of a uint8 array (at least their first
    ``dtype.itemsize + 4`` bytes), with one dtype.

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
