"""ULog message formats <-> ROS 2 message definitions, and the flat layouts of both.

A ULog format is a list of (type, array length, name) members, nested formats allowed; every
ULog format has a fixed size. The ROS 2 definition made from it keeps the same members in the
same order (padding members dropped), with names made valid for ROS 2 (``ICAO_address`` ->
``icao_address``) and the ULog spelling kept in a trailing ``# ulog: NAME`` comment, and each
definition's first line ``# ulog format: NAME`` names the ULog format, so a file converted
back gets the original names. Both sides flatten to the same column names as pyulog
(``esc[0].esc_rpm``): CDR aligns each primitive to its size from the payload start (nested
structures add no alignment of their own), ULog packs them without gaps.
"""
from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from flightlab.io.mcap.cdr import PRIMITIVES

ULOG_TO_ROS = {
    "int8_t": "int8", "uint8_t": "uint8", "int16_t": "int16", "uint16_t": "uint16", "int32_t": "int32",
    "uint32_t": "uint32", "int64_t": "int64", "uint64_t": "uint64", "float": "float32", "double": "float64",
    "bool": "bool", "char": "char",
}
"""ULog primitive -> ROS 2 primitive of the same size and meaning."""

ROS_TO_ULOG = {ros: ulog for ulog, ros in ULOG_TO_ROS.items()} | {"byte": "uint8_t"}

NUMPY_TYPES = {ulog: np.dtype(PRIMITIVES[ros]) for ulog, ros in ULOG_TO_ROS.items()} | {
    "bool": np.dtype("i1"), "char": np.dtype("i1")}
"""ULog primitive -> numpy dtype (little-endian); bool and char as raw bytes, as pyulog reads them."""

PACKAGE = "px4_msgs"
SEPARATOR = "=" * 80
_FORMAT_COMMENT = re.compile(r"^#\s*ulog format:\s*(\S+)")
_NAME_COMMENT = re.compile(r"#\s*ulog:\s*(\S+)")
_ROS_NAME = re.compile(r"^(?!.*__)(?!.*_$)[a-z][a-z0-9_]*$")
_FIELD = re.compile(r"^([A-Za-z0-9_/]+)(\[(\d*)\])?\s+([A-Za-z0-9_]+)(\s+.*)?$")
"""A field line: type, optional [size] (empty = sequence), name, optional default value."""
_CONSTANT = re.compile(r"^\S+\s+[A-Za-z0-9_]+\s*=")


@dataclass(frozen=True)
class Member:
    """One member of a message format.

    Attributes
    ----------
    type : str
        ULog primitive (``float``, ``uint8_t`` ...) or the name of a nested format.
    length : int
        Array length; 0 for a scalar.
    name : str
        Member name as ULog spells it.
    """

    type: str
    length: int
    name: str


Formats = dict[str, list[Member]]
"""ULog format name -> members (padding removed)."""


def formats_from_ulog(message_formats) -> Formats:
    """The formats of a parsed ULog (pyulog ``message_formats``), padding members dropped."""
    return {name: [Member(t, int(n), f) for t, n, f in fmt.fields if not f.startswith("_padding")]
            for name, fmt in message_formats.items()}


def type_name(ulog_format: str) -> str:
    """ROS 2 type name of a ULog format: ``esc_report`` -> ``EscReport``."""
    return "".join(part[:1].upper() + part[1:] for part in re.split(r"[^A-Za-z0-9]+", ulog_format) if part)


def snake_name(ros_type: str) -> str:
    """ULog format name of a ROS 2 type without a ``# ulog format`` comment: ``EscReport`` -> ``esc_report``."""
    stem = ros_type.rsplit("/", 1)[-1]
    return re.sub(r"(?<=[a-z0-9])(?=[A-Z])", "_", stem).lower()


def ros_field_name(name: str) -> str:
    """A ROS 2-valid field name for a ULog member name (lower case, single underscores)."""
    if _ROS_NAME.match(name):
        return name
    out = re.sub(r"_+", "_", re.sub(r"[^a-z0-9_]", "_", name.lower())).strip("_")
    return out if out[:1].isalpha() else f"f_{out}"


def _dependencies(root: str, formats: Formats) -> list[str]:
    order, stack = [], [root]
    while stack:
        name = stack.pop(0)
        for m in formats[name]:
            if m.type not in ULOG_TO_ROS and m.type not in order and m.type != root:
                order.append(m.type)
                stack.append(m.type)
    return order


def _definition(name: str, formats: Formats) -> str:
    lines = [f"# ulog format: {name}"]
    for m in formats[name]:
        base = ULOG_TO_ROS.get(m.type) or f"{PACKAGE}/{type_name(m.type)}"
        ros = ros_field_name(m.name)
        line = f"{base}{f'[{m.length}]' if m.length else ''} {ros}"
        lines.append(line if ros == m.name else f"{line}  # ulog: {m.name}")
    return "\n".join(lines) + "\n"


def ros2msg(name: str, formats: Formats) -> tuple[str, str]:
    """(ROS 2 type name, concatenated ``.msg`` text with every nested definition) of a format."""
    parts = [_definition(name, formats)]
    for dep in _dependencies(name, formats):
        parts.append(f"{SEPARATOR}\nMSG: {PACKAGE}/{type_name(dep)}\n{_definition(dep, formats)}")
    return f"{PACKAGE}/msg/{type_name(name)}", "\n".join(parts)


class SchemaError(ValueError):
    """A ROS 2 definition that has no fixed-size ULog equivalent."""


def formats_from_ros2msg(schema_name: str, text: str) -> tuple[str, Formats]:
    """(ULog format name of the main type, formats) of a ``ros2msg`` schema.

    Raises
    ------
    SchemaError
        A member is a string, an unbounded or bounded sequence, or a type not defined in the text.
    """
    sections = [(schema_name, text.split(f"\n{SEPARATOR}\n")[0])]
    for block in text.split(f"{SEPARATOR}\n")[1:]:
        header, _, body = block.partition("\n")
        sections.append((header.removeprefix("MSG:").strip(), body))
    names = {}
    for ros_type, body in sections:
        first = next((ln for ln in body.splitlines() if ln.strip()), "")
        match = _FORMAT_COMMENT.match(first.strip())
        names[ros_type.rsplit("/", 1)[-1]] = match.group(1) if match else snake_name(ros_type)
    formats: Formats = {}
    for ros_type, body in sections:
        members = []
        for raw in body.splitlines():
            code, _, comment = raw.partition("#")
            line = code.strip()
            if not line or _CONSTANT.match(line):
                continue
            match = _FIELD.match(line)
            if not match:
                raise SchemaError(f"{ros_type}: cannot read {line!r}")
            base, bracket, size, ros_name, rest = match.groups()
            if bracket and not size:
                raise SchemaError(f"{ros_type}.{ros_name} is a sequence (variable size)")
            stem = base.rsplit("/", 1)[-1]
            if base in ROS_TO_ULOG:
                ulog_type = ROS_TO_ULOG[base]
            elif stem in names:
                ulog_type = names[stem]
            else:
                raise SchemaError(f"{ros_type}.{ros_name} has type {base}, which has no fixed-size ULog form")
            original = _NAME_COMMENT.search("#" + comment) if comment else None
            members.append(Member(ulog_type, int(size) if size else 0, original.group(1) if original else ros_name))
        formats[names[ros_type.rsplit("/", 1)[-1]]] = members
    return names[schema_name.rsplit("/", 1)[-1]], formats


def flat_fields(name: str, formats: Formats, prefix: str = "") -> list[tuple[str, str]]:
    """(pyulog column name, ULog primitive) of every primitive in a format, in order."""
    out = []
    for m in formats[name]:
        indices = [f"[{i}]" for i in range(m.length)] if m.length else [""]
        for index in indices:
            if m.type in NUMPY_TYPES:
                out.append((f"{prefix}{m.name}{index}", m.type))
            else:
                out.extend(flat_fields(m.type, formats, f"{prefix}{m.name}{index}."))
    return out


def cdr_dtype(fields: list[tuple[str, str]]) -> np.dtype:
    """Structured dtype of the CDR payload (after the 4-byte header): each primitive aligned to its size."""
    offsets, offset = [], 0
    for _, ulog_type in fields:
        size = NUMPY_TYPES[ulog_type].itemsize
        offset = (offset + size - 1) // size * size
        offsets.append(offset)
        offset += size
    return np.dtype({"names": [n for n, _ in fields], "formats": [NUMPY_TYPES[t] for _, t in fields],
                     "offsets": offsets, "itemsize": offset})


def packed_dtype(fields: list[tuple[str, str]]) -> np.dtype:
    """Structured dtype of the ULog data payload: the primitives packed without gaps."""
    return np.dtype([(n, NUMPY_TYPES[t]) for n, t in fields])


def ulog_format_text(name: str, formats: Formats) -> str:
    """The ULog format message body: ``name:type[n] member;...``."""
    return f"{name}:" + "".join(f"{m.type}{f'[{m.length}]' if m.length else ''} {m.name};" for m in formats[name])
