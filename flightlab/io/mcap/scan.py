"""Read the records of an MCAP file into per-channel message arrays, surviving damage.

The file is walked record by record (:mod:`flightlab.io.mcap.walk`); each chunk is
decompressed within a size bound and its message records are located by the chunk's
message index (checked against the chunk) or, without one, by walking the chunk. Message
headers and payloads are then gathered with numpy, one channel at a time, so no Python
object is made per message. Messages count from the moment their channel record has been
read, as in a sequential reader.

Damage never stops the read: a chunk that cannot be decompressed, fails its CRC or holds a
record that does not fit is skipped with a warning naming its byte position; a top-level
record whose length does not fit ends the walk (as a cut file does), and the walk resumes
at the next chunk the summary's chunk index names, when the file has an intact summary.
"""
from __future__ import annotations

import hashlib
import io
import struct
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Metadata, Schema

from flightlab.errors import LogFormatError
from flightlab.io.mcap.decompress import ChunkDataError, decompress
from flightlab.io.mcap.walk import HEADER_SIZE, RecordTable, Walker
from flightlab.io.source import read_regular_file

MCAP_MAGIC = b"\x89MCAP0\r\n"
KNOWN_OPCODES = frozenset(int(opcode) for opcode in Opcode)
"""Opcodes the MCAP specification defines; others are skipped with a warning."""
MESSAGE_HEADER = 22
"""Bytes of a message record's content before the payload: channel id, sequence, log and publish time."""
FOOTER_SIZE = HEADER_SIZE + 20
EXPANSION_LIMIT = 100
"""All chunks of a file may decompress to at most this many times the file size ..."""
EXPANSION_FLOOR = 256 * 2**20
"""... or this many bytes, whichever is larger [bytes]."""
NO_CHANNEL = np.iinfo(np.int64).max
BATCH_BYTES = 16 * 2**20
"""Decompressed chunk bytes taken together: amortises the per-chunk work [bytes]."""


@dataclass
class ChannelData:
    """The messages of one channel, payloads back to back.

    Attributes
    ----------
    channel, schema
        The channel record and its schema (None if the file has none for it).
    data : ndarray of uint8
        Every payload, in file order, one after the other.
    sizes : ndarray of int64
        Size of each payload [bytes].
    log_times : ndarray of uint64
        Log time of each message [ns].
    count : int
        Messages of the channel in the file (``data`` is empty for channels not asked for).
    """

    channel: Channel
    schema: Schema | None
    data: np.ndarray
    sizes: np.ndarray
    log_times: np.ndarray
    count: int

    @property
    def payloads(self) -> list[bytes]:
        """Each payload as bytes (for message-by-message decoders)."""
        ends = np.cumsum(self.sizes).tolist()
        raw = self.data.tobytes()
        return [raw[end - size:end] for end, size in zip(ends, self.sizes.tolist())]

    def rows(self, width: int) -> np.ndarray | None:
        """The first ``width`` bytes of every payload as an (n, width) array; None if one is shorter."""
        if (self.sizes < width).any():
            return None
        if (self.sizes == width).all():
            return self.data.reshape(len(self.sizes), width)
        starts = np.cumsum(self.sizes) - self.sizes
        return _gather(self.data, starts, np.full(len(starts), width, np.int64)).reshape(len(starts), width)

    def describe(self) -> str:
        name = self.schema.name if self.schema else "no schema"
        return f"{self.channel.topic} ({name}, {self.channel.message_encoding}, {self.count} messages)"


@dataclass
class McapContent:
    """Everything read from an MCAP file, before interpretation."""

    channels: dict[int, ChannelData]
    metadata: dict[str, dict[str, str]]
    warnings: list[str]
    sha256: str


@dataclass
class _PendingChunk:
    """A decompressed chunk waiting to be taken with others."""

    raw: bytes
    where: int
    """Position of the chunk record in the file [bytes]."""
    top: int
    """Its index among the top-level records."""
    index: tuple[np.ndarray, np.ndarray, np.ndarray] | None
    """Channel, log time and offset of each entry of its message index, if it has one."""


class RecordDamage(ValueError):
    """A record whose content cannot be read."""


def scan_mcap(path: Path, wanted: Callable[[Channel], bool] | None = None,
              data: bytes | None = None) -> McapContent:
    """Read all records of an MCAP file; damaged parts are skipped with warnings.

    Parameters
    ----------
    path : Path
    wanted : callable, optional
        Keeps the payloads of the channels (mcap ``Channel`` records) it accepts (all channels
        if None); other channels are counted only.
    data : bytes, optional
        The file's bytes if the caller has read them (otherwise read once here).

    Raises
    ------
    LogFormatError
        Not a regular file, unreadable, empty, or not MCAP.
    """
    if data is None:
        data = read_regular_file(path)
    if not data:
        raise LogFormatError(path, "empty file")
    if not data.startswith(MCAP_MAGIC):
        raise LogFormatError(path, "not an MCAP file (the header does not start with the MCAP magic bytes)")
    scan = _Scan(data, wanted)
    scan.run()
    return McapContent(scan.finish(), scan.metadata, scan.warnings, hashlib.sha256(data).hexdigest())


class _Scan:
    """The state of one read: records seen so far and the message pieces of each channel."""

    def __init__(self, data: bytes, wanted: Callable[[Channel], bool] | None) -> None:
        self.data = data
        self.view = np.frombuffer(data, np.uint8)
        self.wanted = wanted
        self.walker = Walker()
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.keep: dict[int, bool] = {}
        self.defined_top = np.full(1 << 16, NO_CHANNEL, np.int64)  # where each channel was defined:
        self.defined_inner = np.zeros(1 << 16, np.int64)           # top-level record, offset in its chunk
        self.counts = np.zeros(1 << 16, np.int64)
        self.pieces: dict[int, list[tuple[np.ndarray, np.ndarray, np.ndarray]]] = {}
        self.metadata: dict[str, dict[str, str]] = {}
        self.warnings: list[str] = []
        self.unknown: list[int] = []
        self.pending: list[_PendingChunk] = []
        self.pending_bytes = 0
        self.expansion_left = max(EXPANSION_FLOOR, EXPANSION_LIMIT * len(data))

    # -- top level ---------------------------------------------------------------------------

    def run(self) -> None:
        table, cut = self.top_level()
        self.index = _index_entries(self.view, table)
        opcodes, offsets, lengths = (a.tolist() for a in (table.opcodes, table.offsets, table.lengths))
        previous = -1
        for row in [*np.flatnonzero(table.opcodes != Opcode.MESSAGE).tolist(), len(opcodes)]:
            if row > previous + 1:  # a run of top-level message records
                self.flush()
                rows = np.arange(previous + 1, row)
                self.take_messages(self.view, table.offsets[rows], table.lengths[rows], rows,
                                   np.zeros(len(rows), np.int64))
            previous = row
            if row == len(opcodes):
                break
            opcode, offset, length = opcodes[row], offsets[row], lengths[row]
            if opcode == Opcode.CHUNK:
                last = row + 1
                while last < len(opcodes) and opcodes[last] == Opcode.MESSAGE_INDEX:
                    last += 1
                try:
                    self.chunk(offset, length, self.index.between(row + 1, last) if last > row + 1 else None, row)
                except RecordDamage as exc:
                    self.warnings.append(f"chunk at byte {offset - HEADER_SIZE}: {exc}; its messages are skipped")
            elif opcode != Opcode.MESSAGE_INDEX:
                self.flush()  # the records of earlier chunks come first
                if opcode == Opcode.FOOTER:
                    self.check_footer(table, offset, length)
                else:
                    self.record(self.data, opcode, offset, length, row, 0, offset - HEADER_SIZE)
        self.flush()
        if self.unknown:
            self.warnings.append(f"{len(self.unknown)} records with unknown opcodes skipped "
                                 f"(the first at byte {self.unknown[0]})")
        if cut is not None:
            size = len(self.data)
            self.warnings.append(f"file is truncated or damaged at byte {cut[0]} of {size} ({cut[1]}): "
                                 f"{size - cut[0]} bytes after the last complete record are lost; "
                                 f"{int(self.counts.sum())} messages kept")

    def top_level(self) -> tuple[RecordTable, tuple[int, str] | None]:
        """The top-level records up to the footer, and where and why the walk was cut, if it was.

        After a record that does not fit, the walk resumes at the next chunk that the summary's
        chunk index names, if the file has a readable summary.
        """
        size = len(self.data)
        tables, pos, cut, chunk_starts = [], len(MCAP_MAGIC), None, None
        while True:
            table = self.walker.walk(self.data, pos, size, int(Opcode.FOOTER))
            tables.append(table)
            if len(table.opcodes) and table.opcodes[-1] == Opcode.FOOTER:
                break
            reason = ("a record header is cut" if table.stop + HEADER_SIZE > size
                      else "a record length runs past the end of the file")
            if chunk_starts is None:
                chunk_starts = self.indexed_chunks()
            later = chunk_starts[chunk_starts > table.stop]
            if not len(later):
                cut = (table.stop, reason)
                break
            pos = int(later[0])
            self.warnings.append(f"file is damaged at byte {table.stop} of {size} ({reason}): "
                                 f"{pos - table.stop} bytes skipped, the records resume at byte {pos} "
                                 "(the next chunk in the summary's chunk index)")
        joined = RecordTable(*(np.concatenate([getattr(t, name) for t in tables])
                               for name in ("opcodes", "offsets", "lengths")), stop=tables[-1].stop)
        return joined, cut

    def indexed_chunks(self) -> np.ndarray:
        """Chunk record positions [bytes] from the summary's chunk index that hold a chunk record
        of the indexed length (empty without a readable summary)."""
        data, size = self.data, len(self.data)
        footer = size - len(MCAP_MAGIC) - FOOTER_SIZE
        if footer < len(MCAP_MAGIC) or not data.endswith(MCAP_MAGIC) or data[footer] != Opcode.FOOTER:
            return np.zeros(0, np.int64)
        (summary,) = struct.unpack_from("<Q", data, footer + HEADER_SIZE)
        if not len(MCAP_MAGIC) <= summary < footer:
            return np.zeros(0, np.int64)
        table = Walker().walk(data, summary, footer)
        starts = []
        for offset in table.offsets[(table.opcodes == Opcode.CHUNK_INDEX) & (table.lengths >= 32)].tolist():
            start, length = struct.unpack_from("<QQ", data, offset + 16)
            if start + HEADER_SIZE <= size and data[start] == Opcode.CHUNK and \
                    struct.unpack_from("<Q", data, start + 1)[0] + HEADER_SIZE == length:
                starts.append(start)
        return np.sort(np.array(starts, np.int64))

    def check_footer(self, table: RecordTable, offset: int, length: int) -> None:
        after = len(self.data) - len(MCAP_MAGIC) - (offset + length)
        if after > 0:
            self.warnings.append(f"footer at byte {offset - HEADER_SIZE} is not at the end of the file: "
                                 f"the {after} bytes after it are not read")
        if length < 20:
            self.warnings.append(f"footer at byte {offset - HEADER_SIZE} is damaged ({length} bytes, not 20)")
            return
        (summary,) = struct.unpack_from("<Q", self.data, offset)
        if summary and summary not in set((table.offsets - HEADER_SIZE).tolist()):
            self.warnings.append(f"footer at byte {offset - HEADER_SIZE}: the summary start {summary} "
                                 "is not a record position; the summary is not used")

    # -- records -----------------------------------------------------------------------------

    def record(self, buf: bytes, opcode: int, offset: int, length: int, top: int, inner: int, where: int) -> None:
        """Take a schema, channel or metadata record; skip the other record types."""
        if opcode not in (Opcode.SCHEMA, Opcode.CHANNEL, Opcode.METADATA):
            if opcode not in KNOWN_OPCODES:
                self.unknown.append(where)
            return
        stream = ReadDataStream(io.BytesIO(buf[offset:offset + length]))
        try:
            parsed = {Opcode.SCHEMA: Schema, Opcode.CHANNEL: Channel, Opcode.METADATA: Metadata}[opcode].read(stream)
        except (McapError, struct.error, UnicodeDecodeError) as exc:
            kind = {Opcode.SCHEMA: "schema", Opcode.CHANNEL: "channel", Opcode.METADATA: "metadata"}[opcode]
            self.warnings.append(f"{kind} record at byte {where} is damaged ({type(exc).__name__}), skipped")
            return
        if opcode == Opcode.SCHEMA:
            self.schemas.setdefault(parsed.id, parsed)
        elif opcode == Opcode.CHANNEL:
            if parsed.id not in self.channels:  # the summary section repeats channels: keep the first
                self.channels[parsed.id] = parsed
                self.keep[parsed.id] = self.wanted is None or self.wanted(parsed)
                self.defined_top[parsed.id], self.defined_inner[parsed.id] = top, inner
        else:
            self.metadata[parsed.name] = dict(parsed.metadata)

    def chunk(self, offset: int, length: int, index: tuple[np.ndarray, ...] | None, top: int) -> None:
        """Decompress a chunk within bounds and take its records."""
        data = self.data
        if length < 40:
            raise RecordDamage(f"the chunk record is {length} bytes, too short for its header")
        _, _, size, crc, name_length = struct.unpack_from("<QQQII", data, offset)
        head = offset + 32 + name_length
        if head + 8 > offset + length:
            raise RecordDamage("the compression name runs past the record")
        compression = data[offset + 32:head].decode("utf-8", "replace")
        (stored,) = struct.unpack_from("<Q", data, head)
        if stored > offset + length - head - 8:
            raise RecordDamage(f"its data ({stored} bytes) runs past the record")
        if size > self.expansion_left:
            raise RecordDamage(f"it declares {size} bytes uncompressed, more than the {self.expansion_left} "
                               "bytes this file may still expand to")
        try:
            raw = decompress(compression, data[head + 8:head + 8 + stored], size)
        except ChunkDataError as exc:
            raise RecordDamage(str(exc)) from None
        self.expansion_left -= len(raw)
        if crc and zlib.crc32(raw) != crc:
            raise RecordDamage(f"CRC mismatch (stored {crc:#010x}, computed {zlib.crc32(raw):#010x})")
        self.pending.append(_PendingChunk(raw, offset - HEADER_SIZE, top, index))
        self.pending_bytes += len(raw)
        if self.pending_bytes >= BATCH_BYTES:
            self.flush()

    def flush(self) -> None:
        """Take the records of the pending chunks, all at once."""
        if not self.pending:
            return
        chunks, self.pending, self.pending_bytes = self.pending, [], 0
        joined = b"".join(c.raw for c in chunks)
        view = np.frombuffer(joined, np.uint8)
        sizes = np.array([len(c.raw) for c in chunks], np.int64)
        base = np.concatenate([[0], np.cumsum(sizes)[:-1]])
        walked = np.array([c.index is None for c in chunks])
        records, walked = self.locate_by_index(joined, view, chunks, sizes, base, walked)
        for k in np.flatnonzero(walked):
            chunk = chunks[k]
            table = self.walker.walk(joined, int(base[k]), int(base[k] + sizes[k]))
            if chunk.index is not None:
                self.warnings.append(f"chunk at byte {chunk.where}: its message index does not match its records; "
                                     "the records were walked instead")
            if table.stop != base[k] + sizes[k]:
                self.warnings.append(f"chunk at byte {chunk.where}: the record at byte {table.stop - base[k]} of the "
                                     f"uncompressed chunk does not fit; the last {base[k] + sizes[k] - table.stop} "
                                     "bytes are skipped")
            records.append((table.opcodes, table.offsets, table.lengths, np.full(len(table.opcodes), k)))
        opcodes, offsets, lengths, owner = (np.concatenate(r) for r in zip(*records))
        order = np.argsort(offsets, kind="stable")
        opcodes, offsets, lengths, owner = opcodes[order], offsets[order], lengths[order], owner[order]
        top = np.array([c.top for c in chunks], np.int64)[owner]
        inner = offsets - base[owner]
        is_message = opcodes == Opcode.MESSAGE
        for k in np.flatnonzero(~is_message):
            self.record(joined, int(opcodes[k]), int(offsets[k]), int(lengths[k]), int(top[k]), int(inner[k]),
                        chunks[owner[k]].where)
        self.take_messages(view, offsets[is_message], lengths[is_message], top[is_message], inner[is_message])

    def locate_by_index(self, joined: bytes, view: np.ndarray, chunks: list[_PendingChunk], sizes: np.ndarray,
                        base: np.ndarray, walked: np.ndarray) -> tuple[list, np.ndarray]:
        """The records of the chunks with a message index: messages from the index, gaps walked.

        Returns record pieces ``(opcodes, offsets, lengths, chunk)`` (offsets in ``view``) and
        which chunks still need a walk: those whose index does not match the chunk exactly
        (an entry that is not a message of its channel, overlapping messages, or gaps that are not
        whole records).
        """
        indexed = np.flatnonzero(~walked)
        if not len(indexed):
            return [], walked
        walked = walked.copy()
        parts = [chunks[k].index for k in indexed]
        owner = np.repeat(indexed, [len(p[2]) for p in parts])
        channels, starts = (np.concatenate([p[i] for p in parts]) for i in (0, 2))
        limit = sizes - HEADER_SIZE - MESSAGE_HEADER
        fits = (limit[owner] >= 0) & (starts <= np.maximum(limit, 0).astype(np.uint64)[owner])
        walked[owner[~fits]] = True
        keep = ~walked[owner]  # from here on, every entry lies inside its chunk
        start = starts[keep].astype(np.int64) + base[owner[keep]]
        order = np.argsort(start, kind="stable")
        start, owner, channels = start[order], owner[keep][order], channels[keep][order]
        lengths = _u64(view, start + 1)
        good = (view[start] == Opcode.MESSAGE) & (lengths <= sizes[owner].astype(np.uint64))
        lengths = np.where(good, lengths, 0).astype(np.int64)
        ends = start + HEADER_SIZE + lengths
        chunk_end = base[owner] + sizes[owner]
        same = owner[:-1] == owner[1:]
        good &= (ends <= chunk_end) & (lengths >= MESSAGE_HEADER)
        good[:-1] &= ~same | (ends[:-1] <= start[1:])
        good &= _u16(view, start + 9) == channels
        walked[owner[~good]] = True
        keep = ~walked[owner]
        start, owner, lengths, ends = start[keep], owner[keep], lengths[keep], ends[keep]
        first = np.ones(len(owner), bool)
        first[1:] = owner[1:] != owner[:-1]
        last = np.ones(len(owner), bool)
        last[:-1] = first[1:]
        previous_end = np.where(first, base[owner], np.concatenate([[0], ends[:-1]]))
        empty = indexed[~np.isin(indexed, owner) & ~walked[indexed]]
        gap_owner = np.concatenate([owner, owner[last], empty])
        gap_start = np.concatenate([previous_end, ends[last], base[empty]])
        gap_end = np.concatenate([start, chunk_end[keep][last], base[empty] + sizes[empty]])
        pieces = [(np.full(len(start), Opcode.MESSAGE, np.uint8), start + HEADER_SIZE, lengths, owner)]
        open_gaps = gap_end > gap_start
        for k, a, b in zip(*(g[open_gaps].tolist() for g in (gap_owner, gap_start, gap_end))):
            gap = self.walker.walk(joined, a, b)
            if gap.stop != b:
                walked[k] = True
            pieces.append((gap.opcodes, gap.offsets, gap.lengths, np.full(len(gap.opcodes), k)))
        return [tuple(a[~walked[p[3]]] for a in p) for p in pieces], walked

    # -- messages ----------------------------------------------------------------------------

    def take_messages(self, view: np.ndarray, offsets: np.ndarray, lengths: np.ndarray,
                      top: np.ndarray, inner: np.ndarray) -> None:
        """Gather the message records at ``offsets`` of ``view`` into their channels' pieces.

        A message counts if its channel was defined before it (``top``, ``inner``: the
        message's top-level record and its offset in the chunk).
        """
        whole = lengths >= MESSAGE_HEADER
        if not whole.all():
            self.warnings.append(f"{int((~whole).sum())} message records too short for a message header skipped")
            offsets, lengths, top, inner = offsets[whole], lengths[whole], top[whole], inner[whole]
        if not len(offsets):
            return
        channel = _u16(view, offsets).astype(np.int64)
        defined_top = self.defined_top[channel]
        known = (defined_top < top) | ((defined_top == top) & (self.defined_inner[channel] < inner))
        channel = np.where(known, channel, -1)
        for cid in np.flatnonzero(np.bincount(channel[known], minlength=1)).tolist():
            rows = np.flatnonzero(channel == cid)
            self.counts[cid] += len(rows)
            if self.keep[cid]:
                sizes = lengths[rows] - MESSAGE_HEADER
                payload = _gather(view, offsets[rows] + MESSAGE_HEADER, sizes)
                self.pieces.setdefault(cid, []).append((payload, sizes, _u64(view, offsets[rows] + 6)))

    def finish(self) -> dict[int, ChannelData]:
        out = {}
        for cid, channel in self.channels.items():
            pieces = self.pieces.get(cid, [])
            data, sizes, times = ((np.concatenate(p) for p in zip(*pieces)) if pieces else
                                  (np.zeros(0, np.uint8), np.zeros(0, np.int64), np.zeros(0, np.uint64)))
            out[cid] = ChannelData(channel, self.schemas.get(channel.schema_id), data, sizes, times,
                                   int(self.counts[cid]))
        return out


@dataclass
class _IndexEntries:
    """The entries of every message index record at the top level, in file order."""

    channels: np.ndarray
    times: np.ndarray
    starts: np.ndarray
    first: np.ndarray
    """Per top-level record: its first entry (the records' entries are consecutive)."""
    broken: np.ndarray
    """Per top-level record: a message index whose entry list does not fit the record."""

    def between(self, first: int, last: int) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """Channel, log time [ns] and chunk offset of the entries of records ``first:last``."""
        if self.broken[first:last].any():
            return None
        rows = slice(self.first[first], self.first[last])
        return self.channels[rows], self.times[rows], self.starts[rows]


def _index_entries(view: np.ndarray, table: RecordTable) -> _IndexEntries:
    is_index = table.opcodes == Opcode.MESSAGE_INDEX
    rows = np.flatnonzero(is_index & (table.lengths >= 6))
    offsets = table.offsets[rows]
    entry_bytes = _gather(view, offsets + 2, np.full(len(rows), 4, np.int64)).view("<u4").astype(np.int64)
    fits = (entry_bytes <= table.lengths[rows] - 6) & (entry_bytes % 16 == 0)
    offsets, entry_bytes = offsets[fits], entry_bytes[fits]
    counts = np.zeros(len(table.opcodes), np.int64)
    counts[rows[fits]] = entry_bytes // 16
    broken = is_index.copy()
    broken[rows[fits]] = False
    entries = entry_bytes // 16
    first = np.cumsum(entries) - entries
    pair_at = np.repeat(offsets + 6 - 16 * first, entries) + 16 * np.arange(int(entries.sum()))
    pairs = _gather(view, pair_at, np.full(len(pair_at), 16, np.int64)).view("<u8").reshape(-1, 2)
    return _IndexEntries(np.repeat(_u16(view, offsets).astype(np.int64), entries), pairs[:, 0], pairs[:, 1],
                         np.concatenate([[0], np.cumsum(counts)]), broken)


def _u16(view: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Little-endian uint16 values at byte ``offsets`` of ``view`` (any alignment)."""
    if not len(offsets):
        return np.zeros(0, np.uint16)
    return np.ndarray((len(view) - 1,), "<u2", view, 0, (1,))[offsets]


def _u64(view: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Little-endian uint64 values at byte ``offsets`` of ``view`` (any alignment)."""
    if not len(offsets):
        return np.zeros(0, np.uint64)
    return np.ndarray((len(view) - 7,), "<u8", view, 0, (1,))[offsets]


def _gather(view: np.ndarray, starts: np.ndarray, sizes: np.ndarray) -> np.ndarray:
    """The byte ranges ``view[start:start + size]`` back to back, as one uint8 array."""
    if not len(sizes):
        return np.zeros(0, np.uint8)
    size = int(sizes[0])
    if (sizes == size).all():
        if size == 0:
            return np.zeros(0, np.uint8)
        # every window of ``size`` bytes as one opaque item: a row gather is one memcpy per row
        windows = np.ndarray((len(view) - size + 1,), f"V{size}", view, 0, (1,))
        return windows[starts].view(np.uint8)
    ends = np.cumsum(sizes)
    index = np.repeat(starts - (ends - sizes), sizes) + np.arange(int(ends[-1]))
    return view[index]
