"""The vectorised ULog reader: one header walk, one numpy row gather per read topic.

:func:`parse_ulog` reduces a file's bytes to the same raw topic tables, info fields,
parameters and dropouts that pyulog gives for the topics flightlab reads (multi-instance
topics, nested types, arrays, padding, appended data sections, dropouts, logging
messages, multi-info, default parameters, incompat flags, a cut last message). Where
pyulog would report corruption or recover by searching for sync bytes, it raises
:class:`~flightlab.io.ulog.definitions.ReaderRefused` instead and the caller reads the
file with pyulog; zero-filled or garbage regions over 1 MiB are skipped instead, with a
warning (:mod:`flightlab.io.ulog.damage`).
"""
from __future__ import annotations

import threading
from collections.abc import Collection
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from flightlab.errors import LogFormatError
from flightlab.flight import Flight
from flightlab.io.assemble import assemble
from flightlab.io.px4 import all_topics
from flightlab.io.files import release_pages, sha256_hex
from flightlab.io.ulog import definitions as defs
from flightlab.io.ulog.definitions import ReaderRefused, Subscription
from flightlab.io.ulog.metadata import info_fields, truncation_warning
from flightlab.io.ulog.file import check_header, read_log
from flightlab.io.ulog.gather import FILTERED, Events, Routed, byte_rows, route
from flightlab.io.ulog.damage import skipped_warning, walk_messages, without
from flightlab.io.ulog.format import (CORRUPT_SIZE, DATA, DATA_SECTION_TYPES, DEFINITION_TYPES, DROPOUT,
                                      FILE_HEADER_BYTES, FLAG_BITS, FORMAT, INFO, INFO_MULTIPLE, LOGGING,
                                      LOGGING_TAGGED, PARAMETER, PARAMETER_DEFAULT, SUBSCRIBE, SYNC, SYNC_BYTES)

SYNC_WORD = np.frombuffer(SYNC_BYTES, "<u8")[0]

THREADED_HASH_BYTES = 1 << 20
"""Files at least this large [bytes] are hashed in a thread while they are parsed (hashing
1 MiB takes about 0.65 ms here, starting and joining a thread 0.1 ms)."""

DECODED_IN_DEFINITIONS = np.frombuffer(DEFINITION_TYPES, np.uint8)
"""Message types decoded in the definitions section; any other is checked as unknown."""

DECODED_IN_DATA = np.frombuffer(DATA_SECTION_TYPES, np.uint8)
"""Message types decoded in a data section; data and sync messages are skipped, any other is
checked as unknown."""

SCAN_BYTES = 1 << 20
"""Bytes searched for sync bytes at a time (bounds the search's memory)."""

CHUNK_MESSAGES = 1 << 16
"""Messages turned into Python values at a time (bounds the memory of a file of many tiny messages)."""


@dataclass
class ULogContents:
    """What the fast reader extracts from a ULog file.

    Attributes
    ----------
    topics : dict
        Topic name -> list of instance tables (field -> samples), ordered by instance as
        pyulog orders its data list; only topics with data.
    info : dict
        Info messages (the last value of each key), as pyulog's ``msg_info_dict``.
    info_multiple : dict
        Multi-part info messages: key -> list of lists of values.
    parameters : dict
        Initial parameters.
    default_parameters : dict
        Default type (0 system, 1 current setup, as pyulog numbers them) -> {parameter: default}.
    changed_parameters : list
        (timestamp [us], name, value) of parameter changes in the data section.
    log_lines : list
        (level, tag (-1 if untagged), timestamp [us], text) of logged strings.
    dropouts : list
        (timestamp [us], duration [ms]) of logging dropouts.
    incomplete_bytes : int
        Bytes missing from a cut last message (0 if the file ends on a boundary).
    appended_offsets : list of int
        Byte offsets of appended data sections.
    subscribed : set of str
        Every topic the file subscribes, read or not (for error messages).
    skipped : list of (int, int)
        Byte spans [start, stop) of the damaged regions skipped (docs/ulog-reader.md).
    damage : list of str
        A warning for each skipped region, and for a decompression stopped in a damaged tail.
    """

    topics: dict[str, list[dict[str, np.ndarray]]] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)
    info_multiple: dict[str, list[list[Any]]] = field(default_factory=dict)
    parameters: dict[str, Any] = field(default_factory=dict)
    default_parameters: dict[int, dict[str, Any]] = field(default_factory=dict)
    changed_parameters: list[tuple[int, str, Any]] = field(default_factory=list)
    log_lines: list[tuple[int, int, int, str]] = field(default_factory=list)
    dropouts: list[tuple[int, int]] = field(default_factory=list)
    incomplete_bytes: int = 0
    appended_offsets: list[int] = field(default_factory=list)
    subscribed: set[str] = field(default_factory=set)
    skipped: list[tuple[int, int]] = field(default_factory=list)
    damage: list[str] = field(default_factory=list)


class _Parser:
    """State of one parse: formats and subscriptions across the file's data sections."""

    def __init__(self, path: Path, buf: np.ndarray, data: bytes, wanted: Collection[str],
                 stopped: str | None = None) -> None:
        self.path, self.buf, self.data, self.stopped = path, buf, data, stopped
        self.wanted = frozenset(wanted)
        self.out = ULogContents()
        self.formats: dict[str, list[defs.Field]] = {}
        self.row_memo: dict[str, int] = {}
        self.filtered = np.zeros(65536, dtype=np.bool_)
        self.last_timestamp = int.from_bytes(data[8:16], "little")
        self.finished: list[tuple[Subscription, np.ndarray]] = []

    def payload(self, pos: int) -> bytes:
        return self.data[pos + 3:pos + 3 + (self.data[pos] | (self.data[pos + 1] << 8))]

    def refuse(self, what: str) -> ReaderRefused:
        return ReaderRefused(self.path, f"fast ULog reader: {what}")

    def key_value(self, payload: bytes, multiple: bool) -> None:
        if multiple:
            if not payload:
                raise self.refuse("empty multi-info message")
            continued, payload = payload[0], payload[1:]
        value_type, key, value = defs.parse_key_value(self.path, payload)
        if not multiple:
            self.out.info[key] = value
        elif key in self.out.info_multiple and continued:
            self.out.info_multiple[key][-1].append(value)
        else:
            self.out.info_multiple.setdefault(key, []).append([value])

    def default_parameter(self, payload: bytes) -> None:
        if not payload:
            raise self.refuse("empty default-parameter message")
        bits = payload[0]
        _, key, value = defs.parse_key_value(self.path, payload[1:])
        for bit in range(8):
            if bits & (1 << bit):  # pyulog keys a default by its bit's value minus one
                self.out.default_parameters.setdefault((1 << bit) - 1, {})[key] = value

    def check_unknown(self, offsets: np.ndarray, types: np.ndarray, sizes: np.ndarray, in_data: bool) -> None:
        """Refuse unknown messages that pyulog treats as corruption: type 0, size 0 or above
        :data:`CORRUPT_SIZE`, or (in a data section) the sync bytes inside the payload."""
        bad = (types == 0) | (sizes == 0) | (sizes > CORRUPT_SIZE)
        if bad.any():
            raise self.refuse(f"corrupt message header at byte {int(offsets[bad][0])}")
        if in_data and len(offsets):
            inside = _sync_bytes_inside(self.buf, offsets, sizes)
            if inside is not None:
                raise self.refuse(f"sync bytes inside a message at byte {inside}")

    def definitions(self, offsets: np.ndarray, types: np.ndarray, sizes: np.ndarray) -> int:
        """Read the definitions section; index of the first data-section message."""
        # the definitions end at the first subscription or logged string, as in pyulog
        starts = (types == SUBSCRIBE) | (types == LOGGING) | (types == LOGGING_TAGGED)
        first_data = int(starts.argmax()) if starts.any() else len(offsets)
        offsets, types, sizes = offsets[:first_data], types[:first_data], sizes[:first_data]
        known = np.isin(types, DECODED_IN_DEFINITIONS)
        self.check_unknown(offsets[~known], types[~known], sizes[~known], in_data=False)
        data = self.data
        for _, pos, msg_type, size in _messages(np.flatnonzero(known), offsets, types, sizes):
            payload = data[pos + 3:pos + 3 + size]
            if msg_type == INFO:
                self.key_value(payload, multiple=False)
            elif msg_type == INFO_MULTIPLE:
                self.key_value(payload, multiple=True)
            elif msg_type == FORMAT:
                name, fields = defs.parse_format(self.path, payload)
                self.formats[name] = fields
            elif msg_type == PARAMETER:
                _, key, value = defs.parse_key_value(self.path, payload)
                self.out.parameters[key] = value
            elif msg_type == PARAMETER_DEFAULT:
                self.default_parameter(payload)
            elif msg_type == FLAG_BITS:
                _, incompat, offsets_ = defs.parse_flag_bits(self.path, payload)
                if incompat[0] & 1:
                    self.out.appended_offsets = offsets_
        return first_data

    def section(self, offsets: np.ndarray, types: np.ndarray, sizes: np.ndarray
                ) -> tuple[list[tuple[int, Subscription]], Routed]:
        """Read one data section (up to an appended offset, or to the end): the subscriptions
        whose rows pyulog keeps, each with its number in the routing, and the routing of the
        data messages (the rows are copied by :meth:`keep_rows`, once the caller has freed the
        message arrays)."""
        events = Events([], [], [])
        subs: list[Subscription] = []
        changed: list[tuple[int, tuple[str, Any]]] = []
        dropouts: list[tuple[int, int]] = []
        known = np.isin(types, DECODED_IN_DATA)
        data = self.data
        for index, pos, msg_type, size in _messages(np.flatnonzero(known), offsets, types, sizes):
            payload = data[pos + 3:pos + 3 + size]
            if msg_type == SUBSCRIBE:
                sub = defs.parse_subscription(self.path, payload)
                defs.row_bytes(self.path, sub.name, self.formats, self.row_memo)
                self.out.subscribed.add(sub.name)
                events.index.append(index)
                events.msg_id.append(sub.msg_id)
                if sub.name in self.wanted:
                    defs.layout(self.path, sub, self.formats, self.row_memo)
                    events.sub.append(len(subs))
                    subs.append(sub)
                else:
                    events.sub.append(FILTERED)
            elif msg_type == INFO:
                self.key_value(payload, multiple=False)
            elif msg_type == INFO_MULTIPLE:
                self.key_value(payload, multiple=True)
            elif msg_type == PARAMETER:
                _, key, value = defs.parse_key_value(self.path, payload)
                changed.append((index, (key, value)))
            elif msg_type == PARAMETER_DEFAULT:
                self.default_parameter(payload)
            elif msg_type in (LOGGING, LOGGING_TAGGED):
                self.out.log_lines.append(defs.parse_log_line(self.path, payload, msg_type == LOGGING_TAGGED))
            elif msg_type == DROPOUT:
                if len(payload) != 2:
                    raise self.refuse(f"dropout message of {len(payload)} bytes at byte {pos}")
                dropouts.append((index, pos))
        # after the layouts, so that a format bomb fails with its own error, not a refusal
        unknown = ~known & (types != DATA) & (types != SYNC)
        self.check_unknown(offsets[unknown], types[unknown], sizes[unknown], in_data=True)
        stamped = [index for index, _ in changed] + [index for index, _ in dropouts]
        routed = route(self.buf, offsets, types, sizes, events, [s.dtype.itemsize for s in subs],
                       [s.timestamp_offset for s in subs], self.filtered, self.last_timestamp,
                       stamped if stamped or self.out.appended_offsets else None)
        if routed.corrupt or routed.short:
            raise self.refuse(f"{routed.corrupt + routed.short} corrupt data messages")
        stamp_of = dict(zip(stamped, routed.stamps.tolist()))
        for index, (key, value) in changed:
            self.out.changed_parameters.append((stamp_of[index], key, value))
        for index, pos in dropouts:
            self.out.dropouts.append((stamp_of[index], int.from_bytes(self.payload(pos), "little")))
        self.last_timestamp = routed.last_timestamp
        alive: dict[int, int] = {}
        for msg_id, k in zip(events.msg_id, events.sub):
            if k != FILTERED:
                alive[msg_id] = k
        # pyulog keeps the latest subscription of each id and hands them over newest id first.
        return [(alive[msg_id], subs[alive[msg_id]]) for msg_id in reversed(list(alive))], routed

    def keep_rows(self, kept: list[tuple[int, Subscription]], routed: Routed) -> None:
        """Copy the rows of a section's ``kept`` subscriptions out of the file."""
        for k, sub in kept:
            rows = routed.rows(self.buf, k)
            if rows is not None:
                self.finished.append((sub, rows.view(sub.dtype)))

    def walk(self, start: int, stop: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
        """The messages from ``start`` to ``stop``, damaged regions skipped and recorded."""
        walked = walk_messages(self.data, self.buf, start, stop, self.stopped is not None,
                               partial(release_pages, self.data))
        self.out.skipped.extend(s for s in walked.skipped if s not in self.out.skipped)
        return walked.offsets, walked.types, walked.sizes, walked.end

    def parse(self) -> ULogContents:
        try:
            self._parse()
        except ReaderRefused as exc:
            if self.out.skipped:  # pyulog is handed the messages only, never the damaged regions
                exc.without_damage = without(self.data, self.out.skipped)
            exc.skipped = self.damage_warnings()
            raise
        self.out.damage = self.damage_warnings()
        return self.out

    def damage_warnings(self) -> list[str]:
        """A warning for each skipped region, and for a stopped decompression."""
        n = len(self.data)
        said = [skipped_warning(lo, hi, hi == n) for lo, hi in sorted(self.out.skipped)]
        return said + [self.stopped] if self.stopped else said

    def _parse(self) -> None:
        n = len(self.data)
        offsets, types, sizes, end = self.walk(FILE_HEADER_BYTES, n)
        self.out.incomplete_bytes = _incomplete(self.buf, end)
        first_data = self.definitions(offsets, types, sizes)
        if first_data == len(offsets) and (self.out.skipped or self.stopped):
            raise LogFormatError(self.path, "corrupt ULog: no data section; " + "; ".join(self.damage_warnings()))
        if first_data == len(offsets) and end != n:
            raise self.refuse("the file ends inside the definitions section")
        section_start = int(offsets[first_data]) if first_data < len(offsets) else n
        bounds = self.out.appended_offsets
        if any(b < section_start or b > n for b in bounds) or bounds != sorted(bounds):
            raise self.refuse("appended-data offsets outside the data section")
        if not bounds:
            section = self.section(offsets[first_data:], types[first_data:], sizes[first_data:])
            del offsets, types, sizes  # spent: freed before the rows are copied
            self.keep_rows(*section)
        else:
            del offsets, types, sizes  # each section is walked again on its own
            starts, stops = [section_start, *bounds], [*bounds, n]
            for start, stop in zip(starts, stops):
                self.keep_rows(*self.section(*self.walk(start, stop)[:3]))
        ordered = sorted(self.finished, key=lambda item: (item[0].name, item[0].multi_id))
        for sub, table in ordered:
            self.out.topics.setdefault(sub.name, []).append({f: table[f] for f in table.dtype.names})


def _messages(chosen: np.ndarray, offsets: np.ndarray, types: np.ndarray, sizes: np.ndarray):
    """(index, offset, type, size) of the messages ``chosen``, as Python ints, a chunk at a time."""
    for lo in range(0, len(chosen), CHUNK_MESSAGES):
        picked = chosen[lo:lo + CHUNK_MESSAGES]
        yield from zip(picked.tolist(), offsets[picked].tolist(), types[picked].tolist(), sizes[picked].tolist())


def _sync_bytes_inside(buf: np.ndarray, offsets: np.ndarray, sizes: np.ndarray) -> int | None:
    """Offset of the first message (of ``offsets``, ascending) whose payload holds the sync bytes,
    if any. Only the bytes from the first payload to the end of the last are scanned, a block of
    :data:`SCAN_BYTES` at a time."""
    if len(offsets) == 0:
        return None
    width = len(SYNC_BYTES)
    last_start = int(offsets[-1]) + 3 + int(sizes[-1]) - width  # the last place the bytes can start
    for lo in range(int(offsets[0]) + 3, last_start + 1, SCAN_BYTES):
        candidates = lo + np.flatnonzero(buf[lo:min(lo + SCAN_BYTES, last_start + 1)] == SYNC_BYTES[0])
        hits = candidates[byte_rows(buf, candidates, width).view("<u8") == SYNC_WORD]
        owner = np.searchsorted(offsets, hits, side="right") - 1
        inside = (hits >= offsets[owner] + 3) & (hits + width <= offsets[owner] + 3 + sizes[owner])
        if inside.any():
            return int(offsets[owner[inside][0]])
    return None


def _incomplete(buf: np.ndarray, end: int) -> int:
    """Bytes missing from the message at ``end``, where the walk over the whole file stopped."""
    n = len(buf)
    if end == n:
        return 0
    if end + 3 > n:
        return 3 - (n - end)
    return end + 3 + (int(buf[end]) | (int(buf[end + 1]) << 8)) - n


def parse_ulog(path: Path, data: bytes, topics: Collection[str] | None = None,
               stopped: str | None = None) -> ULogContents:
    """Parse a ULog file's bytes.

    Parameters
    ----------
    path : Path
        The file (for messages).
    data : bytes
        Its (decompressed) bytes, starting with the ULog header.
    topics : collection of str, optional
        Topics to read; default every topic flightlab maps.
    stopped : str, optional
        The warning of a decompression stopped inside a damaged tail, where the bytes end
        (:class:`~flightlab.io.ulog.file.Decoded`).

    Raises
    ------
    ReaderRefused
        The file needs pyulog's corruption handling.
    LogFormatError
        A format bomb (a layout larger than any ULog message).
    """
    buf = np.frombuffer(data, dtype=np.uint8)
    return _Parser(path, buf, data, all_topics() if topics is None else topics, stopped).parse()


def read_ulog_fast(path: str | Path, data: bytes | None = None) -> Flight:
    """Read a PX4 ULog file (``.ulg`` or ``.ulg.gz``) with the vectorised reader; ``data``: the
    file's stored bytes if already read (otherwise the file is read here, and its bytes are
    released before the Flight is assembled).

    Raises
    ------
    ReaderRefused
        The file needs pyulog (the caller falls back).
    LogFormatError, MissingDataError
        As :func:`flightlab.io.ulog.reader.read_ulog`.
    """
    path = Path(path)
    contents, sha256 = _parse_file(path, data)
    del data
    warnings = list(contents.damage)
    if contents.incomplete_bytes:
        warnings.append(truncation_warning(contents.incomplete_bytes))
    return assemble(
        contents.topics, source=str(path), fmt="ulog", sha256=sha256,
        info=info_fields(contents.info), parameters=dict(contents.parameters), warnings=warnings,
        dropouts=[(int(t), float(d)) for t, d in contents.dropouts],
        file_topics=sorted(contents.subscribed), parameter_defaults=contents.default_parameters.get(0, {}),
    )


def _parse_file(path: Path, stored: bytes | None) -> tuple[ULogContents, str]:
    """The file's contents (which hold no reference to its bytes) and the SHA-256 of its bytes."""
    decoded = read_log(path, data=stored)
    data, stopped = decoded.data, decoded.warning()
    del decoded
    check_header(path, data)
    if len(data) < THREADED_HASH_BYTES:
        return parse_ulog(path, data, stopped=stopped), sha256_hex(data)
    digests: list[str] = []
    hashing = threading.Thread(target=lambda: digests.append(sha256_hex(data)))
    try:
        hashing.start()  # hashlib releases the GIL
    except RuntimeError:  # no thread to be had: hashed below
        pass
    try:
        contents = parse_ulog(path, data, stopped=stopped)
    finally:
        if hashing.ident is not None:
            hashing.join()
    return contents, digests[0] if digests else sha256_hex(data)
