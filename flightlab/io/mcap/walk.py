"""The MCAP record walk: where each record of a byte range starts, what it is, how long it is.

A record is an opcode byte, a little-endian ``uint64`` content length and the content. The
walk follows the lengths from a start position and stops at the end of the range, at a
record that would run past it (a cut or damaged length), or after a given opcode (the
footer). Short walks run as plain Python over ``bytes``; a long walk (the records inside
chunks without a message index, or a file without chunks) continues in compiled code over a
numpy view, so its cost is a few nanoseconds per record. numba is imported only then (and
never with ``FLIGHTLAB_NO_JIT`` set: every walk then runs in Python).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flightlab.jit import JIT_ENABLED, jit

HEADER_SIZE = 9
"""Bytes before a record's content: opcode (1) and content length (8)."""

BLOCK = 1 << 14
"""Records walked per call: bounds the index arrays of a walk [records]."""

PYTHON_RECORDS = 1 << 12
"""Records a walker steps through in Python before it switches to compiled code."""


def _walk(buf, start, end, stop_opcode, opcodes, offsets, lengths):
    """Fill ``opcodes``/``offsets``/``lengths`` with the records from ``start``; return (count, stop).

    ``offsets`` are content positions (after the 9-byte header). The walk ends before a record
    whose length does not fit in ``end``, when the arrays are full, or just after a record
    with ``stop_opcode``. ``stop`` is the position after the last record walked.
    """
    count = 0
    pos = start
    capacity = len(opcodes)
    while count < capacity and pos + 9 <= end:
        if buf[pos + 8] != 0:  # a length of 2**56 or more never fits a file
            break
        length = (int(buf[pos + 1]) | int(buf[pos + 2]) << 8 | int(buf[pos + 3]) << 16 | int(buf[pos + 4]) << 24
                  | int(buf[pos + 5]) << 32 | int(buf[pos + 6]) << 40 | int(buf[pos + 7]) << 48)
        if length > end - pos - 9:
            break
        opcode = int(buf[pos])
        opcodes[count] = opcode
        offsets[count] = pos + 9
        lengths[count] = length
        count += 1
        pos += 9 + length
        if opcode == stop_opcode:
            break
    return count, pos


_compiled = None


def _compiled_walk():
    global _compiled
    if _compiled is None:
        _compiled = jit(_walk)
    return _compiled


@dataclass
class RecordTable:
    """The records of one walk, in file order.

    Attributes
    ----------
    opcodes : ndarray of uint8
    offsets : ndarray of int64
        Content start of each record [bytes from the start of the buffer].
    lengths : ndarray of int64
        Content length of each record [bytes].
    stop : int
        Position after the last complete record [bytes]; less than the end of the range if
        the walk met a record that does not fit.
    """

    opcodes: np.ndarray
    offsets: np.ndarray
    lengths: np.ndarray
    stop: int


class Walker:
    """Walks record ranges of one file, in Python for the first records, compiled after."""

    def __init__(self) -> None:
        self.python_budget = PYTHON_RECORDS

    def walk(self, data: bytes, start: int, end: int, stop_opcode: int = -1) -> RecordTable:
        """The records of ``data[start:end]`` (positions relative to ``data``)."""
        pieces, pos, view = [], start, None
        while True:
            in_python = self.python_budget > 0 or not JIT_ENABLED  # without numba: always
            capacity = min(self.python_budget, BLOCK) if self.python_budget > 0 else BLOCK
            opcodes = np.empty(capacity, np.uint8)
            offsets = np.empty(capacity, np.int64)
            lengths = np.empty(capacity, np.int64)
            if in_python:
                count, pos = _walk(data, pos, end, stop_opcode, opcodes, offsets, lengths)
                self.python_budget -= count
            else:
                view = np.frombuffer(data, np.uint8) if view is None else view
                count, pos = _compiled_walk()(view, pos, end, stop_opcode, opcodes, offsets, lengths)
            pieces.append((opcodes[:count], offsets[:count], lengths[:count]))
            if count < capacity or pos >= end or opcodes[count - 1] == stop_opcode:
                break
        opcodes, offsets, lengths = (np.concatenate(p) for p in zip(*pieces))
        return RecordTable(opcodes, offsets, lengths, stop=pos)
