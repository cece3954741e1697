"""The ULog file format's constants: every module that reads or writes ULog takes them from here.

The layout is PX4's "ULog File Format" specification: a 16-byte file header, then messages of a
3-byte header (uint16 payload size, uint8 type) and their payload, the definitions section first
and the data section after it. The limits marked "pyulog's" are the rules of the reference
parser, which the fast reader follows so that both agree on what a damaged file holds.
"""
from __future__ import annotations

import numpy as np

MAGIC = b"ULog\x01\x12\x35"
"""The file's first 7 bytes; the 8th is the format version."""

FILE_HEADER_BYTES = 16
"""File header [bytes]: magic (7), version (1), start timestamp [us] (uint64)."""

MESSAGE_HEADER_BYTES = 3
"""Message header before the payload [bytes]: payload size (uint16), type (uint8)."""

DATA_ROW_OFFSET = MESSAGE_HEADER_BYTES + 2
"""Bytes from a data message's header to its row: the header and the uint16 subscription id."""

SYNC_BYTES = b"\x2F\x73\x13\x20\x25\x0C\xBB\x12"
"""Payload of a synchronisation message: a reader that lost its place searches for them."""

CORRUPT_SIZE = 10000
"""A message of an unknown type with a larger payload [bytes] (or none) is corruption (pyulog's rule)."""

MAX_ARRAY_SIZE = 0xFFFF
"""Largest array length in a format field (pyulog's bound)."""

MAX_ROW_BYTES = 0xFFFF - 2
"""Largest row of a data message [bytes]: the uint16 payload size less the subscription id."""

SUBSCRIBE = ord("A")
"""Add logged message: uint8 multi_id, uint16 msg_id, char[] message name."""
FLAG_BITS = ord("B")
"""Flag bits: compatible and incompatible flags, appended-data offsets (definitions section)."""
LOGGING_TAGGED = ord("C")
"""Tagged logged string: level, tag, timestamp, text."""
DATA = ord("D")
"""Data: uint16 msg_id, then the row of that subscription's format."""
FORMAT = ord("F")
"""Format definition: ``name:type field;...``."""
INFO = ord("I")
"""Information: a typed key and its value."""
LOGGING = ord("L")
"""Logged string: level, timestamp, text."""
INFO_MULTIPLE = ord("M")
"""Multi-message information: continued flag, typed key and a value piece."""
DROPOUT = ord("O")
"""Dropout: uint16 duration [ms] of data the logger lost."""
PARAMETER = ord("P")
"""Parameter: a typed key and its value (initial in the definitions, a change in the data)."""
PARAMETER_DEFAULT = ord("Q")
"""Parameter default: default types, a typed key and its value."""
UNSUBSCRIBE = ord("R")
"""Remove logged message: uint16 msg_id."""
SYNC = ord("S")
"""Synchronisation: :data:`SYNC_BYTES`."""

DEFINITION_TYPES = b"BFIMPQ"
"""Message types of the definitions section."""

SECTION_END_TYPES = b"ALC"
"""Message types that end the definitions section (a subscription, a logged string)."""

DATA_SECTION_TYPES = b"AIMPQLCO"
"""Message types a data section holds besides data and sync messages."""

SCALAR_TYPES: dict[str, tuple[str, int, type]] = {
    "int8_t": ("b", 1, np.int8), "uint8_t": ("B", 1, np.uint8),
    "int16_t": ("h", 2, np.int16), "uint16_t": ("H", 2, np.uint16),
    "int32_t": ("i", 4, np.int32), "uint32_t": ("I", 4, np.uint32),
    "int64_t": ("q", 8, np.int64), "uint64_t": ("Q", 8, np.uint64),
    "float": ("f", 4, np.float32), "double": ("d", 8, np.float64),
    "bool": ("?", 1, np.int8), "char": ("c", 1, np.int8),
}
"""ULog scalar type -> (struct code, bytes, numpy type as pyulog reads it)."""
