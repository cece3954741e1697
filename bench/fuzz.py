"""Mutation fuzzing of the log readers: damaged ULog and MCAP files must never break flightlab.

Run:  python bench/fuzz.py --cases N --seconds S [--workers W] [--reader ulog|mcap|both]
      python bench/fuzz.py --write SEED CASE OUT      (write one mutated file to reproduce a case)
      add --failures FILE to save every failure as JSON

Seeds are a short simulated flight written as ULog and as MCAP (into a temporary folder),
the real logs below ``$FLIGHTLAB_REAL_LOGS`` (or ../shared/real_logs), a sample log, and each
of those PX4 ULogs converted to MCAP (the real MCAP files hold no PX4 data). When some seeds of
a reader load as a flight and others do not, every other case goes to a flight seed.
Each case applies one to three mutations (bit flips, insertions, deletions, truncations,
length-field edits, array-size edits in format definitions and schemas, edits of timestamps
and values, message splices, MCAP chunk-header edits and edits inside decompressed chunks) and
loads the result in a process of its own, forked from this one after every import, with a
:data:`TIMEOUT_S` limit of CPU time (the case's own work, so that a loaded machine does not turn
slow cases into hangs), a :data:`WALL_TIMEOUT_S` wall-time limit (a case that blocks) and an
address-space limit of :data:`MEMORY_BYTES` above what the process holds at the fork.

Every case ends in one of three accepted outcomes: ``clean`` (loads with the seed's warnings),
``warnings`` (loads with more warnings) or ``error`` (a one-line FlightlabError). Anything else
is a failure: ``traceback`` (any other exception), ``hang``, ``memory``, ``crash`` (killed by a
signal), ``stdout`` (the reader printed to stdout), ``multiline`` (an error message of more than
one line) or ``wrong-data``: the flight's time span leaves the seed's span by more than the
isolation limit of :mod:`flightlab.io.timestamps`, a value is infinite (damaged values must be
NaN, the missing-value flag), or the streams hold more samples than the file has bytes for.
"""
from __future__ import annotations

import argparse
import gc
import gzip
import json
import os
import random
import resource
import signal
import struct
import sys
import tempfile
import time
import traceback
import zlib
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import zstandard

import flightlab
from flightlab.errors import FlightlabError
from flightlab.io.timestamps import ISOLATION_S
from flightlab.summary import summary_dict

REPO = Path(__file__).resolve().parent.parent
TIMEOUT_S = 10
"""CPU time a case may take [s]."""

WALL_TIMEOUT_S = 60.0
"""Wall time a case may take [s] (catches a case that blocks without using the CPU)."""
MEMORY_BYTES = 1 << 30
"""Address space a case may add to what it inherits, and its largest resident set [bytes]
(a forked case counts only the pages it touches)."""
MIN_SAMPLE_BYTES = 13
"""Smallest ULog data message (3-byte header, uint16 msg_id, uint64 timestamp) [bytes]."""
SIM_SECONDS = 3.0
"""Length of the simulated seed flight [s]."""
ULOG_HEADER = 16
MCAP_MAGIC = b"\x89MCAP0\r\n"
OP_CHUNK, OP_MESSAGE, OP_SCHEMA, OP_DATA_END = 0x06, 0x05, 0x03, 0x0F
FAILURES = ("traceback", "hang", "memory", "crash", "stdout", "multiline", "wrong-data")


@dataclass
class Seed:
    """A valid log to mutate and what loading it gives."""

    name: str
    reader: str          # "ulog" or "mcap"
    data: bytes
    data_start: int      # offset of the first data message / chunk [bytes]
    plain_size: int      # bytes after decompressing MCAP chunks (= len(data) for ULog)
    span_us: tuple[int, int] | None = None   # (t0, t_end) of the seed's flight
    warnings: list[str] = field(default_factory=list)


# ----------------------------------------------------------------------------- file structure

def ulog_messages(data: bytes) -> list[tuple[int, int, int]]:
    """(offset, payload size, type byte) of every complete ULog message."""
    out, pos = [], ULOG_HEADER
    while pos + 3 <= len(data):
        size = data[pos] | (data[pos + 1] << 8)
        if pos + 3 + size > len(data):
            break
        out.append((pos, size, data[pos + 2]))
        pos += 3 + size
    return out


def mcap_records(data: bytes) -> list[tuple[int, int, int]]:
    """(offset, opcode, content length) of every complete top-level MCAP record."""
    out, pos = [], len(MCAP_MAGIC)
    while pos + 9 <= len(data):
        opcode = data[pos]
        (length,) = struct.unpack_from("<Q", data, pos + 1)
        if pos + 9 + length > len(data):
            break
        out.append((pos, opcode, length))
        pos += 9 + length
    return out


@dataclass
class Chunk:
    """A parsed MCAP chunk record."""

    offset: int
    start: int
    end: int
    size: int
    crc: int
    compression: str
    records: bytes

    def plain(self) -> bytes:
        if self.compression == "zstd":
            return zstandard.ZstdDecompressor().decompress(self.records, max_output_size=min(self.size, 1 << 26))
        return self.records


def parse_chunk(data: bytes, offset: int, length: int) -> Chunk:
    start, end, size, crc = struct.unpack_from("<QQQI", data, offset + 9)
    pos = offset + 9 + 28
    (clen,) = struct.unpack_from("<I", data, pos)
    compression = data[pos + 4:pos + 4 + clen].decode()
    pos += 4 + clen
    (rlen,) = struct.unpack_from("<Q", data, pos)
    return Chunk(offset, start, end, size, crc, compression, data[pos + 8:pos + 8 + rlen])


def pack_chunk(c: Chunk) -> bytes:
    """The chunk record of ``c`` as its fields stand (size, CRC and records taken as they are)."""
    comp = c.compression.encode()
    body = (struct.pack("<QQQI", c.start, c.end, c.size, c.crc) + struct.pack("<I", len(comp)) + comp
            + struct.pack("<Q", len(c.records)) + c.records)
    return bytes([OP_CHUNK]) + struct.pack("<Q", len(body)) + body


def encode_chunk(c: Chunk, plain: bytes, fix_size: bool = True, fix_crc: bool = True) -> bytes:
    """The chunk record holding ``plain``, compressed as ``c`` says; size and CRC fixed up on request."""
    c.records = zstandard.ZstdCompressor().compress(plain) if c.compression == "zstd" else plain
    c.size = len(plain) if fix_size else c.size
    c.crc = zlib.crc32(plain) if fix_crc else c.crc
    return pack_chunk(c)


def data_start_of(reader: str, data: bytes) -> int:
    if reader == "ulog":
        return next((o for o, _, t in ulog_messages(data) if t == ord("D")), len(data))
    return next((o for o, op, _ in mcap_records(data) if op in (OP_CHUNK, OP_MESSAGE)), len(data))


def plain_size_of(reader: str, data: bytes) -> int:
    if reader == "ulog":
        return len(data)
    total = len(data)
    for offset, op, length in mcap_records(data):
        if op == OP_CHUNK:
            total += parse_chunk(data, offset, length).size
    return total


# ----------------------------------------------------------------------------- mutations

SPECIAL_FLOATS = (float("nan"), float("inf"), float("-inf"), 3.0e38, -1.0e30, 0.0)
ARRAY_SIZES = (0, 1, 2, 255, 4096, 65535, 1_000_000, 2**31 - 1)
TYPE_TOKENS = (b"int8_t", b"uint8_t", b"int16_t", b"uint16_t", b"int32_t", b"uint32_t", b"int64_t",
               b"uint64_t", b"float", b"double", b"bool", b"char", b"bogus_t")
LENGTHS = (0, 1, 2**63, 2**64 - 1, 2**40, 2**31)


def _pick_offset(rng: random.Random, data: bytes) -> int:
    return rng.randrange(len(data)) if data else 0


def flip_bit(rng, data, seed):
    at = _pick_offset(rng, data)
    out = bytearray(data)
    out[at] ^= 1 << rng.randrange(8)
    return bytes(out), at


def insert_bytes(rng, data, seed):
    at = _pick_offset(rng, data)
    return data[:at] + rng.randbytes(rng.choice((1, 2, 3, 8, 64, 300))) + data[at:], at


def delete_bytes(rng, data, seed):
    at = _pick_offset(rng, data)
    return data[:at] + data[at + rng.choice((1, 2, 3, 8, 64, 300)):], at


def truncate(rng, data, seed):
    at = _pick_offset(rng, data)
    return data[:at], at


def _edit_type_text(rng, text: bytes) -> bytes:
    """Change one array size ``[N]`` or one type name in a definition text."""
    sizes = [i for i in range(len(text)) if text[i:i + 1] == b"["]
    if sizes and rng.random() < 0.6:
        i = rng.choice(sizes)
        j = text.find(b"]", i)
        if j > i:
            return text[:i + 1] + str(rng.choice(ARRAY_SIZES)).encode() + text[j:]
    for token in rng.sample(TYPE_TOKENS, len(TYPE_TOKENS)):
        k = text.find(token)
        if k >= 0:
            return text[:k] + rng.choice(TYPE_TOKENS) + text[k + len(token):]
    return text


def ulog_length_edit(rng, data, seed):
    msgs = ulog_messages(data)
    if not msgs:
        return flip_bit(rng, data, seed)
    offset, size, _ = rng.choice(msgs)
    new = rng.choice((0, 1, 2, 0xFFFF, size + 1, max(size - 1, 0), rng.randrange(0x10000)))
    return data[:offset] + struct.pack("<H", new) + data[offset + 2:], offset


def ulog_definition_edit(rng, data, seed):
    """Array size or type edit in a format, info or parameter message (header size kept consistent)."""
    msgs = [m for m in ulog_messages(data) if m[2] in b"FIMPQ"]
    if not msgs:
        return flip_bit(rng, data, seed)
    offset, size, kind = rng.choice(msgs)
    payload = data[offset + 3:offset + 3 + size]
    if kind == ord("F"):
        payload = _edit_type_text(rng, payload)
    else:  # key length byte (+ multi flags for 'M'), key text "type name", value
        skip = 2 if kind == ord("M") else 1
        key_len = payload[skip - 1]
        key = _edit_type_text(rng, payload[skip:skip + key_len])
        payload = payload[:skip - 1] + bytes([min(len(key), 255)]) + key[:255] + payload[skip + key_len:]
    payload = payload[:0xFFFF]
    return data[:offset] + struct.pack("<HB", len(payload), kind) + payload + data[offset + 3 + size:], offset


def _ulog_data_message(rng, data):
    msgs = [m for m in ulog_messages(data) if m[2] == ord("D") and m[1] >= 10]
    return rng.choice(msgs) if msgs else None


def ulog_timestamp_edit(rng, data, seed):
    msg = _ulog_data_message(rng, data)
    if msg is None:
        return flip_bit(rng, data, seed)
    offset = msg[0]
    at = offset + 5 + rng.choice((rng.randrange(8), 7, 6, 5, 4))
    out = bytearray(data)
    out[at] ^= 1 << rng.randrange(8)
    return bytes(out), at


def ulog_value_edit(rng, data, seed):
    msg = _ulog_data_message(rng, data)
    if msg is None or msg[1] < 14:
        return flip_bit(rng, data, seed)
    offset, size, _ = msg
    at = offset + 13 + rng.randrange(0, size - 10 - 3, 1) if size > 14 else offset + 13
    value = struct.pack("<f", rng.choice(SPECIAL_FLOATS))
    return data[:at] + value + data[at + 4:], at


def ulog_splice(rng, data, seed):
    """Duplicate, drop or move a run of whole messages."""
    msgs = ulog_messages(data)
    if len(msgs) < 4:
        return flip_bit(rng, data, seed)
    i = rng.randrange(len(msgs))
    j = min(len(msgs) - 1, i + rng.choice((0, 1, 5, 50)))
    a, b = msgs[i][0], msgs[j][0] + 3 + msgs[j][1]
    block = data[a:b]
    action = rng.choice(("duplicate", "drop", "move"))
    if action == "drop":
        return data[:a] + data[b:], a
    rest = data[:a] + data[b:] if action == "move" else data
    k = rng.choice(msgs)[0]
    k = min(k, len(rest))
    return rest[:k] + block + rest[k:], min(a, k)


def mcap_length_edit(rng, data, seed):
    recs = mcap_records(data)
    if not recs:
        return flip_bit(rng, data, seed)
    offset, _, length = rng.choice(recs)
    new = rng.choice(LENGTHS + (length + 1, max(length - 1, 0)))
    return data[:offset + 1] + struct.pack("<Q", new) + data[offset + 9:], offset


def _pick_chunk(rng, data):
    chunks = [(o, n) for o, op, n in mcap_records(data) if op == OP_CHUNK]
    return parse_chunk(data, *rng.choice(chunks)) if chunks else None


def mcap_chunk_header_edit(rng, data, seed):
    c = _pick_chunk(rng, data)
    if c is None:
        return flip_bit(rng, data, seed)
    what = rng.choice(("size", "crc", "compression", "records"))
    if what == "size":
        c.size = rng.choice((0, 1, 2**40, 2**63, 2**64 - 1, c.size + 1, max(c.size - 1, 0)))
    elif what == "crc":
        c.crc = rng.randrange(2**32)
    elif what == "compression":  # the compressed bytes stay, now mislabelled
        c.compression = rng.choice(("", "lz4", "bogus", "zstd "))
    elif c.records:
        out = bytearray(c.records)
        out[rng.randrange(len(out))] ^= 1 << rng.randrange(8)
        c.records = bytes(out)
    new = pack_chunk(c)
    end = c.offset + 9 + struct.unpack_from("<Q", data, c.offset + 1)[0]
    return data[:c.offset] + new + data[end:], c.offset


def _inner_records(plain: bytes) -> list[tuple[int, int, int]]:
    out, pos = [], 0
    while pos + 9 <= len(plain):
        (length,) = struct.unpack_from("<Q", plain, pos + 1)
        if pos + 9 + length > len(plain):
            break
        out.append((pos, plain[pos], length))
        pos += 9 + length
    return out


def mcap_inner_edit(rng, data, seed):
    """Edit the records inside a decompressed chunk and compress it again (header fixed up)."""
    c = _pick_chunk(rng, data)
    if c is None:
        return flip_bit(rng, data, seed)
    plain = c.plain()
    recs = _inner_records(plain)
    if not recs:
        return flip_bit(rng, data, seed)
    what = rng.choice(("timestamp", "value", "length", "schema", "flip", "splice"))
    messages = [r for r in recs if r[1] == OP_MESSAGE and r[2] > 22 + 12]
    schemas = [r for r in recs if r[1] == OP_SCHEMA]
    out = bytearray(plain)
    if what == "timestamp" and messages:
        pos = rng.choice(messages)[0] + 9 + 22 + 4  # CDR header, then uint64 timestamp
        out[pos + rng.choice((rng.randrange(8), 7, 6, 5))] ^= 1 << rng.randrange(8)
    elif what == "value" and messages:
        pos, _, length = rng.choice(messages)
        at = pos + 9 + 22 + 12 + rng.randrange(max(length - 22 - 12 - 4, 1))
        out[at:at + 4] = struct.pack("<f", rng.choice(SPECIAL_FLOATS))
    elif what == "length":
        pos, _, length = rng.choice(recs)
        out[pos + 1:pos + 9] = struct.pack("<Q", rng.choice(LENGTHS + (length + 1, max(length - 1, 0))))
    elif what == "schema" and schemas:
        pos, _, length = rng.choice(schemas)
        body = plain[pos + 9:pos + 9 + length]
        (name_len,) = struct.unpack_from("<I", body, 2)
        enc_at = 6 + name_len
        (enc_len,) = struct.unpack_from("<I", body, enc_at)
        text_at = enc_at + 4 + enc_len
        text = body[text_at + 4:]
        text = _edit_type_text(rng, text)
        body = body[:text_at] + struct.pack("<I", len(text)) + text
        out = bytearray(plain[:pos] + bytes([OP_SCHEMA]) + struct.pack("<Q", len(body)) + body
                        + plain[pos + 9 + length:])
    elif what == "splice" and len(recs) > 2:
        a = rng.choice(recs)
        block = plain[a[0]:a[0] + 9 + a[2]]
        k = rng.choice(recs)[0]
        out = bytearray(plain[:k] + block + plain[k:])
    else:
        if out:
            out[rng.randrange(len(out))] ^= 1 << rng.randrange(8)
    new = encode_chunk(c, bytes(out), fix_crc=rng.random() < 0.8)
    end = c.offset + 9 + struct.unpack_from("<Q", data, c.offset + 1)[0]
    return data[:c.offset] + new + data[end:], c.offset


GENERIC = (flip_bit, insert_bytes, delete_bytes, truncate)
MUTATIONS = {
    "ulog": GENERIC + (ulog_length_edit, ulog_definition_edit, ulog_timestamp_edit, ulog_timestamp_edit,
                       ulog_value_edit, ulog_splice),
    "mcap": GENERIC + (mcap_length_edit, mcap_chunk_header_edit, mcap_inner_edit, mcap_inner_edit,
                       mcap_inner_edit),
}


def mutate(seed: Seed, case: int) -> tuple[bytes, list[str], int]:
    """The mutated bytes of one case, the mutations applied, and the first mutation's offset."""
    rng = random.Random(f"{seed.name}/{case}")
    data, names, first = seed.data, [], None
    for _ in range(rng.choice((1, 1, 1, 2, 3))):
        op = rng.choice(MUTATIONS[seed.reader])
        try:
            data, at = op(rng, data, seed)
        except (ValueError, IndexError, OverflowError, struct.error, zstandard.ZstdError, UnicodeDecodeError):
            op = flip_bit  # the structure an edit needs is already damaged by an earlier one
            data, at = op(rng, data, seed)
        names.append(op.__name__)
        first = at if first is None else first
    return data, names, first


# ----------------------------------------------------------------------------- one case

def check_flight(flight, seed: Seed, size: int) -> str | None:
    """Why a loaded flight is silently wrong, or None."""
    meta = flight.meta
    slack = int(ISOLATION_S * 1e6) + 1
    if seed.span_us is not None:
        lo, hi = seed.span_us
        end = meta.t0_us + meta.duration_s * 1e6
        if meta.t0_us < lo - slack or end > hi + slack or meta.duration_s < 0:
            return f"time span {meta.t0_us}..{end:.0f} us outside the seed's {lo}..{hi} us"
    rows = sum(len(df) for df in flight.streams.values())
    if rows > size / MIN_SAMPLE_BYTES * 2:  # position and rates may come from one topic
        return f"{rows} samples in a file of {size} bytes"
    for name, df in flight.streams.items():
        for col in df.columns:
            values = df[col].to_numpy()
            if values.dtype.kind == "f" and np.isinf(values).any():
                return f"infinite values in {name}.{col} not flagged"
    table = flight.table()
    if len(table) > flight.meta.duration_s * 100 + 2:
        return "aligned table longer than the duration"
    return None


def run_case(seed: Seed, case: int, folder: Path) -> dict:
    """Load one mutated file here and classify the outcome (called in the forked child)."""
    data, names, at = mutate(seed, case)
    path = folder / f"case{case}.{'mcap' if seed.reader == 'mcap' else 'ulg'}"
    path.write_bytes(data)
    result = {"seed": seed.name, "case": case, "mutations": names,
              "in_data": at is not None and at >= seed.data_start}
    try:
        flight = flightlab.load(path)
        summary_dict(flight)
        wrong = check_flight(flight, seed, max(len(data), seed.plain_size))
        if wrong:
            result.update(outcome="wrong-data", detail=wrong)
        else:
            extra = [w for w in flight.meta.warnings if w not in seed.warnings]
            result.update(outcome="warnings" if extra else "clean", detail="; ".join(extra)[:300])
    except FlightlabError as exc:
        text = str(exc)
        result.update(outcome="multiline" if "\n" in text else "error", detail=text[:300])
    except MemoryError:
        result.update(outcome="memory", detail="MemoryError")
    except Exception as exc:  # noqa: BLE001 - every other exception is the failure being looked for
        frame = traceback.extract_tb(exc.__traceback__)[-1]
        result.update(outcome="traceback",
                      detail=f"{type(exc).__name__}: {str(exc)[:200]} at {frame.filename}:{frame.lineno}")
    finally:
        path.unlink(missing_ok=True)
    return result


def _status_bytes(name: str) -> int:
    """A memory figure of this process from /proc/self/status (``VmSize``, ``VmRSS``) [bytes]."""
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith(name + ":"):
                return int(line.split()[1]) * 1024
    return 0


def _child(seed: Seed, case: int, folder: Path, write_fd: int) -> None:
    os.setsid()
    gc.disable()
    limit = _status_bytes("VmSize") + MEMORY_BYTES
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    resource.setrlimit(resource.RLIMIT_CPU, (TIMEOUT_S, TIMEOUT_S + 1))  # SIGXCPU, then SIGKILL
    capture = os.open(folder / f"stdout{case}", os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
    os.dup2(capture, 1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 2)
    try:
        result = run_case(seed, case, folder)
        sys.stdout.flush()
        printed = os.path.getsize(folder / f"stdout{case}")
        if printed and result["outcome"] not in FAILURES:
            with open(folder / f"stdout{case}", errors="replace") as fh:
                result.update(outcome="stdout", detail=fh.read(200))
    except BaseException as exc:  # noqa: BLE001 - report and leave, whatever happened
        result = {"seed": seed.name, "case": case, "mutations": [], "in_data": False,
                  "outcome": "traceback", "detail": f"harness: {type(exc).__name__}: {exc}"}
    os.write(write_fd, json.dumps(result).encode()[:60000])
    os._exit(0)


# ----------------------------------------------------------------------------- the campaign

@dataclass
class Campaign:
    """Outcomes of a campaign."""

    results: list[dict] = field(default_factory=list)
    peak_rss: int = 0        # largest resident set of a case [bytes]
    parent_rss: int = 0      # resident set of the process the cases are forked from [bytes]
    seconds: float = 0.0

    def failures(self) -> list[dict]:
        return [r for r in self.results if r["outcome"] in FAILURES]

    def distribution(self, flight_seeds: bool | None = None) -> dict[str, Counter]:
        """Outcome counts per reader (only cases on seeds that load as a flight, or only the
        others, when ``flight_seeds`` is given)."""
        out: dict[str, Counter] = {}
        for r in self.results:
            if flight_seeds is None or r["flight_seed"] == flight_seeds:
                out.setdefault(r["reader"], Counter())[r["outcome"]] += 1
        return out

    def data_share(self) -> float:
        return sum(r["in_data"] for r in self.results) / max(len(self.results), 1)


def case_order(seeds: list[Seed]) -> list[Seed]:
    """The seeds in the order cases take them: when some seeds load as a flight and others do
    not (real MCAP files of other stacks), every other case goes to a flight seed, so that at
    least half the cases reach decoding and assembly; otherwise plain round robin."""
    flights = [s for s in seeds if s.span_us is not None]
    others = [s for s in seeds if s.span_us is None]
    if not flights or not others:
        return list(seeds)
    n = max(len(flights), len(others))
    return [s for k in range(n) for s in (flights[k % len(flights)], others[k % len(others)])]


def run_campaign(seeds: list[Seed], cases: int, seconds: float, workers: int = 2,
                 first_case: int = 0) -> Campaign:
    """Run up to ``cases`` cases (round robin over :func:`case_order`) for at most ``seconds``."""
    campaign = Campaign()
    order = case_order(seeds)
    gc.collect()
    gc.freeze()  # children then do not copy the whole heap page by page when the collector runs
    folder = Path(tempfile.mkdtemp(prefix="flightlab-fuzz-"))
    campaign.parent_rss = _status_bytes("VmRSS")
    running: dict[int, tuple[dict, int, float]] = {}
    started = time.monotonic()
    next_case = 0

    def finish(pid: int, status: int, usage) -> None:
        info, read_fd, _ = running.pop(pid)
        chunks = []
        while True:
            part = os.read(read_fd, 65536)
            if not part:
                break
            chunks.append(part)
        os.close(read_fd)
        campaign.peak_rss = max(campaign.peak_rss, usage.ru_maxrss * 1024)
        if chunks:
            result = json.loads(b"".join(chunks))
        elif os.WIFSIGNALED(status) and info.get("timed_out"):
            result = {**info, "outcome": "hang", "detail": f"killed after {WALL_TIMEOUT_S:.0f} s of wall time"}
        elif os.WIFSIGNALED(status) and (os.WTERMSIG(status) == signal.SIGXCPU
                                         or usage.ru_utime + usage.ru_stime >= TIMEOUT_S):
            result = {**info, "outcome": "hang", "detail": f"killed after {TIMEOUT_S} s of CPU time"}
        else:
            sig = os.WTERMSIG(status) if os.WIFSIGNALED(status) else None
            result = {**info, "outcome": "crash", "detail": f"exit status {status}, signal {sig}"}
        if usage.ru_maxrss * 1024 > MEMORY_BYTES and result["outcome"] not in FAILURES:
            result.update(outcome="memory", detail=f"peak RSS {usage.ru_maxrss // 1024} MiB")
        result["reader"], result["flight_seed"] = info["reader"], info["flight_seed"]
        campaign.results.append(result)
        (folder / f"stdout{info['case']}").unlink(missing_ok=True)

    while True:
        now = time.monotonic()
        while (len(running) < workers and next_case < cases and now - started < seconds):
            seed = order[next_case % len(order)]
            case = first_case + next_case
            read_fd, write_fd = os.pipe()
            pid = os.fork()
            if pid == 0:
                os.close(read_fd)
                _child(seed, case, folder, write_fd)
            os.close(write_fd)
            running[pid] = ({"seed": seed.name, "case": case, "reader": seed.reader,
                             "flight_seed": seed.span_us is not None, "mutations": [], "in_data": False},
                             read_fd, time.monotonic())
            next_case += 1
        if not running:
            break
        pid, status, usage = os.wait4(-1, os.WNOHANG)
        if pid:
            finish(pid, status, usage)
            continue
        for pid, (info, _, began) in list(running.items()):
            if time.monotonic() - began > WALL_TIMEOUT_S and not info.get("timed_out"):
                info["timed_out"] = True
                try:
                    os.killpg(pid, signal.SIGKILL)
                except ProcessLookupError:  # not yet its own group leader
                    os.kill(pid, signal.SIGKILL)
        time.sleep(0.002)
    campaign.seconds = time.monotonic() - started
    for leftover in folder.iterdir():
        leftover.unlink()
    folder.rmdir()
    return campaign


# ----------------------------------------------------------------------------- seeds

def simulated_seeds(folder: Path) -> list[Seed]:
    """A short simulated flight as ULog and as MCAP bytes."""
    from flightlab.io.mcap.writer import encode_mcap
    from flightlab.io.ulog.writer import Topic, encode_ulog
    from flightlab.io.simlog import BOOT_US, ulog_metadata, ulog_topics
    from flightlab.sim.runner import simulate

    sim = simulate("bs-smc", seed=7)
    info, params = ulog_metadata(sim)
    topics = []
    for topic in ulog_topics(sim):
        t = topic.data["timestamp"]
        keep = t < t.min() + SIM_SECONDS * 1e6
        topics.append(Topic(topic.name, topic.data[keep], topic.multi_id))
    return [make_seed("sim.ulg", "ulog", encode_ulog(topics, info, params, BOOT_US), folder),
            make_seed("sim.mcap", "mcap", encode_mcap(topics, info, params), folder)]


def make_seed(name: str, reader: str, data: bytes, folder: Path) -> Seed:
    """A seed with the span and warnings of its unmutated load."""
    seed = Seed(name, reader, data, data_start_of(reader, data), plain_size_of(reader, data))
    path = folder / f"seed.{'mcap' if reader == 'mcap' else 'ulg'}"
    path.write_bytes(data)
    try:
        flight = flightlab.load(path)
        seed.span_us = (flight.meta.t0_us, flight.meta.t0_us + round(flight.meta.duration_s * 1e6))
        seed.warnings = list(flight.meta.warnings)
    except FlightlabError:
        pass  # a seed without flight data still exercises the reader up to that check
    finally:
        path.unlink()
    return seed


def real_logs_dir() -> Path:
    env = os.environ.get("FLIGHTLAB_REAL_LOGS")
    return Path(env) if env else REPO.parent / "shared" / "real_logs"


def all_seeds(folder: Path, max_bytes: int = 1_500_000, sample_log: bool = True) -> list[Seed]:
    """Simulated seeds, the real ULogs and MCAPs up to ``max_bytes`` and (optionally) a sample log."""
    seeds = simulated_seeds(folder)
    real = real_logs_dir()
    for sub, reader in (("ulog", "ulog"), ("mcap", "mcap")):
        for path in sorted((real / sub).glob(f"*.{'ulg' if reader == 'ulog' else 'mcap'}")):
            if path.stat().st_size <= max_bytes:
                seeds.append(make_seed(path.name, reader, path.read_bytes(), folder))
    samples = sorted((REPO / "sample_logs").glob("*.ulg.gz"))
    if sample_log and samples:
        seeds.append(make_seed(samples[0].name[:-3], "ulog", gzip.decompress(samples[0].read_bytes()), folder))
    seeds += converted_seeds([s for s in seeds if s.reader == "ulog" and s.name != "sim.ulg"], folder)
    return seeds


def converted_seeds(ulog_seeds: list[Seed], folder: Path) -> list[Seed]:
    """PX4 MCAP seeds with real flight data: each ULog seed that loads, converted by
    ``flightlab convert`` (the real MCAP files hold no PX4 data, so without these only the
    simulated seed would take a damaged MCAP through decoding and assembly)."""
    from flightlab.convert import convert

    out = []
    for seed in ulog_seeds:
        if seed.span_us is None:
            continue
        source, target = folder / "convert.ulg", folder / "convert.mcap"
        source.write_bytes(seed.data)
        try:
            convert(source, target)
        except FlightlabError:
            continue
        finally:
            source.unlink()
        out.append(make_seed(f"{seed.name.rsplit('.', 1)[0]}-converted.mcap", "mcap", target.read_bytes(), folder))
        target.unlink()
    return out


def _shares(counts: Counter) -> str:
    total = sum(counts.values())
    return f"{total} cases: " + ", ".join(f"{k} {v} ({100 * v / total:.1f} %)" for k, v in counts.most_common())


def report(campaign: Campaign) -> str:
    lines = [f"{len(campaign.results)} cases in {campaign.seconds:.0f} s; "
             f"mutation in the data section: {100 * campaign.data_share():.0f} %; "
             f"largest case resident set {campaign.peak_rss / 2**20:.0f} MiB "
             f"(forked from {campaign.parent_rss / 2**20:.0f} MiB)"]
    for reader, counts in sorted(campaign.distribution().items()):
        lines.append(f"  {reader}: {_shares(counts)}")
        for which, title in ((True, "on seeds that load as a flight"),
                             (False, "on seeds without flight data (whose own load is an error)")):
            part = campaign.distribution(which).get(reader)
            if part and sum(part.values()) < sum(counts.values()):
                lines.append(f"    {title}: {_shares(part)}")
    failures = campaign.failures()
    lines.append(f"failures: {len(failures)}")
    for r in failures[:50]:
        lines.append(f"  {r['outcome']}: seed {r['seed']} case {r['case']} {'+'.join(r['mutations'])}: {r['detail']}"
                     f"  [reproduce: python bench/fuzz.py --write {r['seed']} {r['case']} OUT]")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--cases", type=int, default=2000, help="cases per reader")
    parser.add_argument("--seconds", type=float, default=600.0, help="time budget per reader [s]")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--reader", choices=("ulog", "mcap", "both"), default="both")
    parser.add_argument("--first-case", type=int, default=0, help="number of the first case")
    parser.add_argument("--failures", type=Path, help="write every failure to this JSON file")
    parser.add_argument("--write", nargs=3, metavar=("SEED", "CASE", "OUT"),
                        help="write the mutated file of one case and exit")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="flightlab-seeds-") as tmp:
        seeds = all_seeds(Path(tmp))
    if args.write:
        name, case, out = args.write
        seed = next(s for s in seeds if s.name == name)
        data, names, at = mutate(seed, int(case))
        Path(out).write_bytes(data)
        print(f"{out}: {'+'.join(names)} at byte {at}")
        return
    total = Campaign()
    for reader in ("ulog", "mcap") if args.reader == "both" else (args.reader,):
        part = run_campaign([s for s in seeds if s.reader == reader], args.cases, args.seconds,
                            args.workers, args.first_case)
        total.results += part.results
        total.seconds += part.seconds
        total.peak_rss = max(total.peak_rss, part.peak_rss)
        total.parent_rss = max(total.parent_rss, part.parent_rss)
    print(report(total))
    if args.failures:
        args.failures.write_text(json.dumps(total.failures(), indent=1))
    sys.exit(1 if total.failures() else 0)


if __name__ == "__main__":
    main()
