"""Damaged regions of a ULog file: found, measured and skipped at the cost of reading them.

An SD card that loses power leaves zero-filled preallocated space after the last message, and
a damaged card leaves garbage. The header walk (:mod:`flightlab.io.ulog.walk`) stops at a zero
header; a header that pyulog's rules call corrupt (type 0, or an unknown type of size 0 or
above 10000) marks damage too. From there :func:`find_resume` searches, with numpy a block at
a time, for the next offset where :data:`CHAIN` valid message headers follow one another (or
valid messages end exactly at the end of the file). A region longer than :data:`SKIP_BYTES`
is skipped with a warning naming its byte span; a shorter one is walked as it always was, and
the reader refuses the file, which pyulog then reads (docs/ulog-reader.md).
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from flightlab.io.ulog.format import CORRUPT_SIZE, DATA, DATA_ROW_OFFSET, MESSAGE_HEADER_BYTES
from flightlab.io.ulog.walk import walk

SKIP_BYTES = 1 << 20
"""Damaged regions longer than this [bytes] are skipped by the fast reader and never handed to
pyulog, which moves through them one byte at a time."""

CHAIN = 32
"""Valid headers in a row that mark where messages resume (a random byte passes as a header
about once in 25)."""

SEARCH_BYTES = 1 << 22
"""Bytes searched at a time (bounds the search's temporaries) ..."""

FIRST_SEARCH_BYTES = 1 << 16
"""... after a first block this long, each twice the last (messages that resume soon are found
at once)."""

WALK_WINDOW_BYTES = 16 << 20
"""Bytes walked before the walk's headers are checked for damage (the walk does not stop at a
garbage header, so this bounds what of a garbage region it touches) [bytes]."""


def _size_bounds() -> tuple[np.ndarray, np.ndarray]:
    """Per message type, the smallest and largest payload [bytes] a real message can have
    (0, -1 for a type that is not one of the format's)."""
    low, high = np.zeros(256, np.int64), np.full(256, -1, np.int64)
    for kind, smallest, largest in ((b"A", 4, 65535), (b"B", 40, 65535), (b"C", 11, 65535), (b"D", 2, 65535),
                                    (b"F", 2, 65535), (b"I", 2, 65535), (b"L", 9, 65535), (b"M", 3, 65535),
                                    (b"O", 2, 2), (b"P", 2, 65535), (b"Q", 3, 65535), (b"R", 2, 2),
                                    (b"S", 8, 8)):
        low[kind[0]], high[kind[0]] = smallest, largest
    return low, high


LOW_SIZE, HIGH_SIZE = _size_bounds()
VALID_TYPE = HIGH_SIZE >= 0


@dataclass
class Walked:
    """The messages of a walk, with the damaged regions it skipped.

    Attributes
    ----------
    offsets, types, sizes : ndarray
        As :func:`flightlab.io.ulog.walk.walk`, without the skipped regions.
    end : int
        Offset of a cut last message, else the walk's stop.
    skipped : list of (int, int)
        Byte span [start, stop) of each skipped region.
    """

    offsets: np.ndarray
    types: np.ndarray
    sizes: np.ndarray
    end: int
    skipped: list[tuple[int, int]] = field(default_factory=list)


def corrupt_headers(types: np.ndarray, sizes: np.ndarray) -> np.ndarray:
    """Which headers pyulog's rules call corrupt: type 0, or a type the format does not define
    with size 0 or above :data:`CORRUPT_SIZE`."""
    unknown = ~VALID_TYPE[types]
    return unknown & ((types == 0) | (sizes == 0) | (sizes > CORRUPT_SIZE))


def find_resume(buf: np.ndarray, start: int, stop: int, release: Callable[[int, int], None] | None = None) -> int:
    """The first offset at or after ``start`` where messages resume; ``stop`` if none does.

    Messages resume at a data message that starts a chain of :data:`CHAIN` valid headers (a
    type of the format, a payload size a real message of that type can have, each message
    inside ``stop``; or valid headers leading exactly to ``stop``) in which another data
    message has its subscription id and size. A chain must start at a data message because a
    random header that jumps into real messages would start a valid chain about once in a
    thousand offsets; its id and size do not recur. Blocks of zeros are passed over whole;
    in other blocks every offset holding the data type is followed, all at once, with numpy.

    Parameters
    ----------
    buf : ndarray of uint8
        The file's bytes.
    start, stop : int
        Where the search starts, and the end of the bytes that may hold messages.
    release : callable, optional
        Called with each searched span [lo, hi) that holds no start (its pages may go).
    """
    lo, block = start, FIRST_SEARCH_BYTES
    while lo + MESSAGE_HEADER_BYTES <= stop:
        hi = min(lo + block, stop - MESSAGE_HEADER_BYTES + 1)  # candidate headers start in [lo, hi)
        block = min(2 * block, SEARCH_BYTES)
        types = buf[lo + 2:hi + 2]
        if types.any():
            lead = int(np.argmax(types != 0)) if hi - lo > FIRST_SEARCH_BYTES else 0
            if lead >= FIRST_SEARCH_BYTES:  # zeros, then bytes: search those from a short block again
                lo, block = lo + lead, FIRST_SEARCH_BYTES
                continue
            found = _first_chain(buf, lo + np.flatnonzero(types == DATA), stop)
            if found >= 0:
                return found
        if release is not None:
            release(lo, hi)
        lo = hi
    return stop


def _first_chain(buf: np.ndarray, candidates: np.ndarray, stop: int) -> int:
    """The first of ``candidates`` (ascending offsets of data-message headers) that starts a
    chain of valid headers in which its id and size recur; -1 if none.

    The chains are followed all at once, a hop at a time, keeping only those still valid."""
    alive, at, ended = np.arange(len(candidates)), candidates, []
    first_id = first_size = recurred = None
    for hop in range(CHAIN):
        if hop:
            finished = at == stop
            if finished.any():
                ended.append(alive[finished & recurred])
                keep = ~finished
                alive, at, first_id, first_size, recurred = (
                    alive[keep], at[keep], first_id[keep], first_size[keep], recurred[keep])
        fits = at + DATA_ROW_OFFSET <= stop
        alive, at = alive[fits], at[fits]
        kind = buf[at + 2]
        size = buf[at].astype(np.int64) | (buf[at + 1].astype(np.int64) << 8)
        msg_id = buf[at + 3].astype(np.int64) | (buf[at + 4].astype(np.int64) << 8)
        after = at + MESSAGE_HEADER_BYTES + size
        good = VALID_TYPE[kind] & (size >= LOW_SIZE[kind]) & (size <= HIGH_SIZE[kind]) & (after <= stop)
        if hop == 0:
            first_id, first_size, recurred = msg_id, size, np.zeros(len(at), np.bool_)
        else:
            first_id, first_size, recurred = first_id[fits], first_size[fits], recurred[fits]
            recurred |= (kind == DATA) & (msg_id == first_id) & (size == first_size)
        alive, at = alive[good], after[good]
        first_id, first_size, recurred = first_id[good], first_size[good], recurred[good]
        if not len(alive):
            break
    winners = [alive[recurred], *ended]
    first = min((int(w[0]) for w in winners if len(w)), default=-1)
    return int(candidates[first]) if first >= 0 else -1


def holds_messages(chunk: bytes, start: int = 0) -> bool:
    """Whether valid messages start anywhere in ``chunk[start:]`` (:func:`find_resume`)."""
    return find_resume(np.frombuffer(chunk, np.uint8), start, len(chunk)) < len(chunk)


def all_zero(chunk: bytes) -> bool:
    """Whether every byte of ``chunk`` is zero."""
    return not np.frombuffer(chunk, np.uint8).any()


def _zero_triplets(buf: np.ndarray, pos: int, stop: int) -> int:
    """Zero headers in a row from ``pos``, each 3 bytes after the last (as a walk that takes
    them for empty messages goes)."""
    lo = pos
    while lo < stop:
        hi = min(lo + SEARCH_BYTES, stop)
        nonzero = np.flatnonzero(buf[lo:hi])
        if len(nonzero):
            return (lo + int(nonzero[0]) - pos) // MESSAGE_HEADER_BYTES
        lo = hi
    return (stop - pos) // MESSAGE_HEADER_BYTES


def walk_messages(data: bytes, buf: np.ndarray, start: int, stop: int, cut_tail: bool = False,
                  release: Callable[[int, int], None] | None = None) -> Walked:
    """Every message from ``start`` to ``stop``, damaged regions over :data:`SKIP_BYTES` skipped.

    Shorter damaged regions are walked as a walk that does not look for damage goes (a zero
    header is an empty message, three bytes long), so that the reader refuses the file for
    the damage pyulog's rules see.

    Parameters
    ----------
    data : bytes
        The file's bytes.
    buf : ndarray of uint8
        The same bytes as a numpy view.
    start, stop : int
        Offset of the first message header, and the offset no message may pass.
    cut_tail : bool
        The bytes end where decompression was stopped inside damage: a region that reaches
        ``stop`` is skipped whatever its length.
    release : callable, optional
        As :func:`find_resume`.
    """
    stop = min(len(data), stop)
    pieces: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    skipped: list[tuple[int, int]] = []
    pos = trusted = start  # damage before ``trusted`` has been measured and walked
    while True:
        limit = min(stop, pos + WALK_WINDOW_BYTES)
        offsets, types, sizes, end = walk(data, buf, pos, limit)
        at_zero = end + MESSAGE_HEADER_BYTES <= limit and not buf[end:end + MESSAGE_HEADER_BYTES].any()
        bad = np.flatnonzero(corrupt_headers(types, sizes) & (offsets >= trusted))
        if len(bad):
            first = int(bad[0])
            while first > 0 and not VALID_TYPE[types[first - 1]]:  # garbage the walk took for messages
                first -= 1
            damage = int(offsets[first])
        elif at_zero:
            first, damage = len(offsets), end
        else:
            pieces.append((offsets, types, sizes))
            if limit == stop:
                break
            pos = end
            continue
        resume = find_resume(buf, damage, stop, release)
        if resume - damage > SKIP_BYTES or (cut_tail and resume == stop):
            pieces.append((offsets[:first], types[:first], sizes[:first]))
            skipped.append((damage, resume))
            if release is not None:  # what the walk touched of it
                release(damage, min(resume, limit))
            pos = trusted = end = resume
            if resume == stop:
                break
            continue
        pieces.append((offsets, types, sizes))
        trusted = max(trusted, resume)
        if limit == stop and not at_zero:
            break
        if len(bad) or not at_zero:  # a zero header the walk stopped at is measured on its own
            pos = end
            continue
        count = _zero_triplets(buf, end, stop)
        pieces.append((end + MESSAGE_HEADER_BYTES * np.arange(count, dtype=np.int64),
                       np.zeros(count, np.uint8), np.zeros(count, np.uint16)))
        pos = end = end + MESSAGE_HEADER_BYTES * count
    if len(pieces) == 1:
        offsets, types, sizes = pieces[0]
    else:
        offsets, types, sizes = (np.concatenate([p[k] for p in pieces]) for k in range(3))
    return Walked(offsets, types, sizes, int(end), skipped)


def without(data: bytes, skipped: list[tuple[int, int]]) -> bytes:
    """``data`` with the ``skipped`` regions cut out (the messages on either side joined)."""
    kept, pos = [], 0
    for lo, hi in sorted(set(skipped)):
        kept.append(data[pos:lo])
        pos = hi
    kept.append(data[pos:])
    return b"".join(kept)


def skipped_warning(lo: int, hi: int, at_end: bool) -> str:
    """The warning for a skipped region."""
    where = "to the end of the file" if at_end else "before the next valid message"
    return (f"bytes {lo}-{hi} ({(hi - lo) / 2**20:.1f} MiB) hold no valid ULog messages "
            f"(zero-filled or garbage) and were skipped {where}")
