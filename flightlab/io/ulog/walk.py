"""The walk over ULog message headers: where each message starts, its type and payload size.

A ULog message is a 3-byte header (uint16 payload size, uint8 type) and its payload. The walk
follows the sizes from a start offset; it is the only per-message loop of the reader
(:mod:`flightlab.io.ulog.gather` does the rest with numpy). It runs as plain Python over
``bytes`` (about 0.17 us per message, under 3 ms per MB of a PX4 log here) or compiled over a
numpy view (about 1 ns per byte), and importing numba and loading its compiled code costs
0.4-0.7 s once. So a process walks its first :data:`PYTHON_WALK_MESSAGES` messages in Python,
about what the start-up costs (ski rental: never much more than twice the cheaper choice),
and the rest compiled, or all of them compiled when numba is already loaded. The budget
counts messages, not bytes, so a file of tiny messages bounds the Python walk's time and
memory too. Both walks stop at a zero header (three zero bytes), so a zero-filled region is
never walked three bytes at a time. With ``FLIGHTLAB_NO_JIT`` set, every walk runs in Python.
"""
from __future__ import annotations

import sys
from array import array
from contextlib import contextmanager

import numpy as np

from flightlab.jit import JIT_ENABLED, jit
from flightlab.io.ulog.format import MESSAGE_HEADER_BYTES
from flightlab.io.ulog.gather import byte_rows

PYTHON_WALK_MESSAGES = 2_500_000
"""Messages a process walks in Python before it switches to the compiled walk: at 0.17 us a
message, about 0.4 s, numba's start-up."""

_python_budget = PYTHON_WALK_MESSAGES


def _walk_python(data: bytes, start: int, stop: int, limit: int) -> tuple[array, int]:
    """Header offsets of the whole messages in ``data[start:stop]``, at most ``limit`` of them,
    and where the walk stopped (at a message that does not fit, or at a zero header)."""
    offsets = array("q")
    append = offsets.append
    pos = start
    last_header = stop - MESSAGE_HEADER_BYTES
    for _ in range(limit):
        if pos > last_header:
            break
        size = data[pos] | (data[pos + 1] << 8)
        if not size and not data[pos + 2]:  # zero header: damage, see flightlab.io.ulog.damage
            break
        append(pos)
        pos += MESSAGE_HEADER_BYTES + size
    if pos > stop:  # the last message runs past the end: the walk stops at its header
        pos = offsets.pop()
    return offsets, pos


def _walk_compiled_kernel(buf, start, stop):  # pragma: no cover - compiled
    """As :func:`_walk_python`, over a uint8 array: counts first, then fills an int64 array."""
    count = 0
    pos = start
    while pos + MESSAGE_HEADER_BYTES <= stop:
        size = np.int64(buf[pos]) | (np.int64(buf[pos + 1]) << 8)
        if size == 0 and buf[pos + 2] == 0:
            break
        after = pos + MESSAGE_HEADER_BYTES + size
        if after > stop:
            break
        pos = after
        count += 1
    offsets = np.empty(count, np.int64)
    pos = start
    for i in range(count):
        offsets[i] = pos
        pos += MESSAGE_HEADER_BYTES + (np.int64(buf[pos]) | (np.int64(buf[pos + 1]) << 8))
    return offsets, pos


_compiled = None


def _compiled_walk():
    """The compiled walk (numba is imported on the first call)."""
    global _compiled
    if _compiled is None:
        with _without_blas_probe():
            _compiled = jit(_walk_compiled_kernel)
            _compiled(np.zeros(0, np.uint8), 0, 0)  # numba's target and this kernel, from the cache
    return _compiled


def walk(data: bytes, buf: np.ndarray, start: int, stop: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Message boundaries from ``start``: every whole message that ends at or before ``stop``,
    up to the first zero header (three zero bytes: a size-0 message of type 0, which only
    damage writes; :mod:`flightlab.io.ulog.damage` decides what follows it).

    Parameters
    ----------
    data : bytes
        The file's bytes.
    buf : ndarray of uint8
        The same bytes as a numpy view.
    start, stop : int
        Byte offset of the first message header, and the offset no message may pass.

    Returns
    -------
    offsets : ndarray of int64
        Byte offset of each message header.
    types : ndarray of uint8
        Message type of each message.
    sizes : ndarray of uint16
        Payload size of each message [bytes].
    end : int
        Offset of the first message that does not fit or the first zero header (``stop`` if
        neither comes first).
    """
    global _python_budget
    stop = min(len(data), stop)
    pieces, pos = [], start
    compiled = JIT_ENABLED and ("numba" in sys.modules or _python_budget <= 0)
    if not compiled:
        found, pos = _walk_python(data, start, stop, _python_budget if JIT_ENABLED else stop)
        _python_budget -= len(found)
        pieces.append(np.frombuffer(found, np.int64))
        compiled = JIT_ENABLED and _python_budget <= 0 and pos + MESSAGE_HEADER_BYTES <= stop  # stopped by the budget
    if compiled:
        rest, pos = _compiled_walk()(buf, pos, stop)
        pieces.append(rest)
    offsets, end = (pieces[0] if len(pieces) == 1 else np.concatenate(pieces)), pos
    headers = byte_rows(buf, offsets, MESSAGE_HEADER_BYTES).view(np.uint8).reshape(-1, MESSAGE_HEADER_BYTES)
    sizes = headers[:, :2].copy().view("<u2")[:, 0]
    return offsets, headers[:, 2].copy(), sizes, int(end)


@contextmanager
def _without_blas_probe():
    """Keep numba's start-up from importing scipy.linalg.

    When numba's CPU target first loads, it imports ``scipy.linalg`` only to see whether
    BLAS is there for ``np.correlate`` / ``np.convolve`` in compiled code (flightlab uses
    neither); that import costs as much as importing numba. Inside this block it fails, so
    numba records "no BLAS" for those two functions; ``np.dot`` and ``np.linalg`` in
    compiled code still import scipy when they compile. No effect once scipy.linalg or
    numba's target is loaded.
    """
    blocked = "scipy.linalg" not in sys.modules
    if blocked:
        sys.modules["scipy.linalg"] = None
    try:
        yield
    finally:
        if blocked and sys.modules.get("scipy.linalg", 0) is None:
            del sys.modules["scipy.linalg"]
