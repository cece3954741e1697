"""The walk over ULog message headers: where each message starts, its type and payload size.

A ULog message is a 3-byte header (uint16 payload size, uint8 type) and its payload. The walk
follows the sizes from a start offset; it is the only per-message loop of the reader
(:mod:`flightlab.io.ulog.gather` does the rest with numpy). It runs as plain Python over
``bytes`` (about 0.25 us per message, 5 ms per MB here) or compiled over a numpy view (about
1 ns per byte), and importing numba and loading its compiled code costs about 0.6 s once.
So a process walks in Python until that would have cost as much as the start-up (ski
rental: never much more than twice the cheaper choice), and compiled from then on, or
right away when numba is already loaded.
"""
from __future__ import annotations

import sys
from contextlib import contextmanager

import numpy as np

from flightlab.io.ulog.gather import byte_rows

HEADER_BYTES = 3
"""Bytes of a message header before the payload."""

PYTHON_WALK_BUDGET = 128 << 20
"""Bytes a process walks in Python before it switches to the compiled walk: at 5 ms per MB,
about numba's start-up."""

_walked_in_python = 0


def _walk_python(data: bytes, start: int, stop: int) -> tuple[list[int], int]:
    """Header offsets of the whole messages in ``data[start:stop]``, and where the walk stopped."""
    offsets = []
    append = offsets.append
    pos = start
    last_header = stop - HEADER_BYTES
    while pos <= last_header:
        append(pos)
        pos += HEADER_BYTES + (data[pos] | (data[pos + 1] << 8))
    if pos > stop:  # the last message runs past the end: the walk stops at its header
        pos = offsets.pop()
    return offsets, pos


def _walk_compiled_kernel(buf, start, stop):  # pragma: no cover - compiled
    """As :func:`_walk_python`, over a uint8 array: counts first, then fills an int64 array."""
    count = 0
    pos = start
    while pos + HEADER_BYTES <= stop:
        after = pos + HEADER_BYTES + (np.int64(buf[pos]) | (np.int64(buf[pos + 1]) << 8))
        if after > stop:
            break
        pos = after
        count += 1
    offsets = np.empty(count, np.int64)
    pos = start
    for i in range(count):
        offsets[i] = pos
        pos += HEADER_BYTES + (np.int64(buf[pos]) | (np.int64(buf[pos + 1]) << 8))
    return offsets, pos


_compiled = None


def _compiled_walk():
    """The compiled walk (numba is imported on the first call)."""
    global _compiled
    if _compiled is None:
        with _without_blas_probe():
            from flightlab.control._jit import jit

            _compiled = jit(_walk_compiled_kernel)
            _compiled(np.zeros(0, np.uint8), 0, 0)  # numba's target and this kernel, from the cache
    return _compiled


def walk(data: bytes, buf: np.ndarray, start: int, stop: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Message boundaries from ``start``: every whole message that ends at or before ``stop``.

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
    sizes : ndarray of int32
        Payload size of each message [bytes].
    end : int
        Offset of the first message that does not fit (``stop`` if all do).
    """
    global _walked_in_python
    stop = min(len(data), stop)
    if "numba" in sys.modules or _walked_in_python + (stop - start) > PYTHON_WALK_BUDGET:
        offsets, end = _compiled_walk()(buf, start, stop)
    else:
        _walked_in_python += stop - start
        found, end = _walk_python(data, start, stop)
        offsets = np.array(found, dtype=np.int64)
    headers = byte_rows(buf, offsets, HEADER_BYTES).view(np.uint8).reshape(-1, HEADER_BYTES)
    sizes = headers[:, :2].copy().view("<u2")[:, 0].astype(np.int32)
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
