"""Route a data section's messages to their subscriptions and gather each topic's rows, with numpy.

A data message's payload is the uint16 id of its subscription and one row of the topic.
Ids start feeding a subscription at an ``A`` message, so the section is cut into segments
at those messages and each segment is routed with one table lookup (:func:`route`). Each
subscription's rows are then copied out in one fancy-indexing gather over an overlapping view
of the file (element ``k`` of the view is the ``width`` bytes from offset ``k``;
:meth:`Routed.rows`), so no per-message Python runs.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flightlab.io.ulog.format import DATA, DATA_ROW_OFFSET


FILTERED = -2
"""Subscription event marker: the message id belongs to a topic that is not read."""


@dataclass
class Events:
    """Subscription events of one section in file order: at message ``index[e]`` the id
    ``msg_id[e]`` starts feeding subscription ``sub[e]`` (or, for :data:`FILTERED`, is
    marked as a topic that is not read)."""

    index: list[int]
    msg_id: list[int]
    sub: list[int]


@dataclass
class Routed:
    """One data section's data messages, routed to their subscriptions.

    Attributes
    ----------
    row_starts : ndarray of int64
        Byte offset of each routed message's row, grouped by subscription, in file order within
        each group.
    first, counts : list of int
        Per subscription: where its rows start in ``row_starts``, and how many there are.
    row_bytes : list of int
        Per subscription: bytes of a row.
    corrupt : int
        Data messages with an unknown id or a payload size that does not match the format
        (not counted when some are short).
    short : int
        Data messages too short to hold an id (the section is not routed).
    stamps : ndarray of uint64
        The running largest data timestamp at each message asked for (pyulog stamps dropouts
        and parameter changes with it) [us].
    last_timestamp : int
        Largest data timestamp at the end of the section [us].
    """

    row_starts: np.ndarray
    first: list[int]
    counts: list[int]
    row_bytes: list[int]
    corrupt: int
    short: int
    stamps: np.ndarray
    last_timestamp: int

    def rows(self, buf: np.ndarray, sub: int) -> np.ndarray | None:
        """Subscription ``sub``'s rows in file order, as raw bytes (numpy void items of the row
        size, to be viewed with the topic's dtype); None without data."""
        start, count = self.first[sub], self.counts[sub]
        return byte_rows(buf, self.row_starts[start:start + count], self.row_bytes[sub]) if count else None


def byte_rows(buf: np.ndarray, starts: np.ndarray, width: int) -> np.ndarray:
    """Copies of ``buf[s:s + width]`` for each ``s`` in ``starts``: an array of ``width``-byte voids.

    One fancy index over a 1-D view whose items overlap (stride 1 byte): numpy copies each
    item whole, about twice as fast as gathering the rows of a 2-D (offset, byte) view.
    """
    item = np.dtype((np.void, width))
    if len(starts) == 0:
        return np.zeros(0, item)
    windows = np.ndarray(shape=(len(buf) - width + 1,), dtype=item, buffer=buf, strides=(1,))
    return windows[starts]


def route(buf: np.ndarray, offsets: np.ndarray, types: np.ndarray, sizes: np.ndarray, events: Events,
          row_bytes: list[int], stamp_at: list[int], filtered: np.ndarray, last_timestamp: int,
          stamped: list[int] | None) -> Routed:
    """Route one section's data messages: where each subscription's rows are.

    The result holds one offset per data message and no reference to the message arrays,
    which the caller can free before it copies the rows (:meth:`Routed.rows`).

    Parameters
    ----------
    buf : ndarray of uint8
        The file's bytes.
    offsets, types, sizes : ndarray
        The section's messages, from :func:`flightlab.io.ulog.walk.walk`.
    events : Events
        The section's subscription events.
    row_bytes, stamp_at : list of int
        Per subscription: row bytes (a data message's payload after the id must have exactly
        this size, as in pyulog, whose trailing padding is dropped), and the byte offset of
        the uint64 timestamp in a row.
    filtered : ndarray of bool, 65536 entries
        Ids of topics not read; updated in place (the set outlives a data section).
    last_timestamp : int
        Largest data timestamp before this section [us] (dropouts are stamped with it).
    stamped : list of int or None
        Messages (indices into ``offsets``) to stamp with the running largest
        timestamp: parameter changes and dropouts; None when neither these nor a later
        section need timestamps.

    Returns
    -------
    Routed
        Without rows when any message is corrupt or short (the reader refuses the file).
    """
    no_stamps = np.zeros(0, np.uint64)
    unrouted = Routed(np.zeros(0, np.int64), [0] * len(row_bytes), [0] * len(row_bytes), row_bytes, 0, 0,
                      no_stamps, last_timestamp)
    data_index = np.flatnonzero(types == DATA)
    payload = sizes[data_index]
    short = int(np.count_nonzero(payload < 2))
    if short:
        unrouted.short = short
        return unrouted
    starts = offsets[data_index]
    msg_id = byte_rows(buf, starts + 3, 2).view("<u2")
    sub, corrupt = _subscriptions(data_index, msg_id, events, filtered)
    del msg_id  # long sections: free the per-message temporaries as soon as they are spent
    expected = np.array(row_bytes + [0], np.int32)[sub]  # sub -1 picks the 0, masked below
    corrupt += int(np.count_nonzero((payload != expected + 2) & (sub >= 0)))
    del payload, expected
    if corrupt:
        unrouted.corrupt = corrupt
        return unrouted
    stamps, last = no_stamps, last_timestamp
    if stamped is not None:
        stamps, last = _running_stamps(buf, data_index, starts, sub, stamp_at, last_timestamp,
                                       np.asarray(stamped, np.int64))
    del data_index
    counts = np.bincount(sub[sub >= 0], minlength=len(row_bytes))
    first = len(sub) - int(counts.sum()) + np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
    # subscriptions are few: a 16-bit key lets the stable sort run as a radix sort
    order = np.argsort(sub.astype(np.int16 if len(row_bytes) < np.iinfo(np.int16).max else np.int32),
                       kind="stable")
    del sub
    row_starts = starts[order]
    del starts, order
    row_starts += DATA_ROW_OFFSET
    return Routed(row_starts, first.tolist(), counts.tolist(), row_bytes, 0, 0, stamps, last)


def _subscriptions(data_index: np.ndarray, msg_id: np.ndarray, events: Events,
                   filtered: np.ndarray) -> tuple[np.ndarray, int]:
    """Subscription of each data message (-1: none), and the count of unknown ids."""
    sub = np.full(len(msg_id), -1, np.int32)
    current = np.full(65536, -1, np.int32)
    bounds = np.searchsorted(data_index, events.index).tolist() + [len(msg_id)]
    corrupt, lo = 0, 0
    for e, hi in enumerate(bounds):
        if hi > lo:
            ids = msg_id[lo:hi]
            segment = current[ids]
            sub[lo:hi] = segment
            corrupt += int(np.count_nonzero((segment < 0) & ~filtered[ids]))
            lo = hi
        if e < len(events.index):
            if events.sub[e] == FILTERED:
                filtered[events.msg_id[e]] = True
            else:
                current[events.msg_id[e]] = events.sub[e]
    return sub, corrupt


def _running_stamps(buf: np.ndarray, data_index: np.ndarray, starts: np.ndarray, sub: np.ndarray,
                    stamp_at: list[int], last_timestamp: int, stamped: np.ndarray) -> tuple[np.ndarray, int]:
    """The largest data timestamp so far at each message of ``stamped``, and at the end."""
    routed = np.flatnonzero(sub >= 0)
    at = starts[routed] + DATA_ROW_OFFSET + np.asarray(stamp_at, np.int64)[sub[routed]]
    stamps = byte_rows(buf, at, 8).view("<u8")
    running = np.maximum.accumulate(np.maximum(stamps, np.uint64(last_timestamp)))
    before = np.searchsorted(data_index[routed], stamped)
    padded = np.concatenate([np.array([last_timestamp], np.uint64), running])
    return padded[before], int(padded[-1])
