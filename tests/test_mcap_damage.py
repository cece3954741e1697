"""Damaged and hostile MCAP files: a warning naming the byte or a one-line error, never a
traceback, bounded time and memory, and no message that is not in the undamaged file."""
from __future__ import annotations

import os
import struct
import time
import tracemalloc
import zlib
from pathlib import Path

import lz4.frame
import numpy as np
import pytest
import zstandard
from mcap.opcode import Opcode
from mcap.writer import CompressionType, Writer
from typer.testing import CliRunner

import flightlab
from flightlab.cli import app
from flightlab.errors import FlightlabError, LogFormatError
from flightlab.io.mcap.scan import EXPANSION_FLOOR, scan_mcap
from flightlab.io.mcap.writer import encode_mcap
from flightlab.io.simlog import ulog_metadata, ulog_topics
from flightlab.sim.runner import simulate

SECONDS = 10.0
"""Longest a damaged read may take [s]."""


@pytest.fixture(scope="module")
def seed(tmp_path_factory) -> tuple[bytes, dict]:
    """A simulated px4_msgs MCAP (zstd chunks, message indexes, summary) and its messages."""
    result = simulate("bs-smc", seed=4)
    data = encode_mcap(ulog_topics(result), *ulog_metadata(result))
    path = tmp_path_factory.mktemp("seed") / "seed.mcap"
    path.write_bytes(data)
    return data, messages(scan_mcap(path))


def messages(content) -> dict[str, dict[int, bytes]]:
    """{topic: {log time: payload}} of a scan."""
    return {c.channel.topic: dict(zip(c.log_times.tolist(), c.payloads)) for c in content.channels.values()}


def records(data: bytes) -> list[tuple[int, int, int]]:
    """(opcode, record start, content length) of the top-level records, read independently."""
    out, pos = [], 8
    while pos + 9 <= len(data):
        opcode, length = struct.unpack_from("<BQ", data, pos)
        out.append((opcode, pos, length))
        pos += 9 + length
        if opcode == Opcode.FOOTER:
            break
    return out


def chunks(data: bytes) -> list[tuple[int, int]]:
    return [(pos, length) for opcode, pos, length in records(data) if opcode == Opcode.CHUNK]


def chunk_fields(data: bytes, pos: int) -> dict:
    start, end, size, crc, name_length = struct.unpack_from("<QQQII", data, pos + 9)
    head = pos + 9 + 32 + name_length
    (stored,) = struct.unpack_from("<Q", data, head)
    return dict(start=start, end=end, size=size, crc=crc, compression=data[pos + 41:head].decode(),
                data_at=head + 8, stored=stored)


def chunk_raw(data: bytes, pos: int) -> bytes:
    f = chunk_fields(data, pos)
    return zstandard.ZstdDecompressor().decompress(data[f["data_at"]:f["data_at"] + f["stored"]], f["size"])


def chunk_record(raw: bytes, start: int, end: int, compression: str = "zstd", *, size: int | None = None,
                 crc: int | None = None, compressed: bytes | None = None) -> bytes:
    """A chunk record holding ``raw`` (fields overridable to make damage)."""
    if compressed is None:
        compressed = {"zstd": zstandard.compress, "lz4": lz4.frame.compress, "": bytes}[compression](raw)
    name = compression.encode()
    content = struct.pack("<QQQII", start, end, len(raw) if size is None else size,
                          zlib.crc32(raw) if crc is None else crc, len(name)) + name + \
        struct.pack("<Q", len(compressed)) + compressed
    return struct.pack("<BQ", Opcode.CHUNK, len(content)) + content


def replace_chunk(data: bytes, k: int, record: bytes) -> bytes:
    pos, length = chunks(data)[k]
    return data[:pos] + record + data[pos + 9 + length:]


def inner_records(raw: bytes) -> list[tuple[int, int, int]]:
    """(opcode, record start, content length) of the records inside an uncompressed chunk."""
    return [(opcode, pos - 8, length) for opcode, pos, length in records(bytes(8) + raw)]


def chunk_messages(data: bytes, k: int) -> int:
    """Message records in chunk ``k``."""
    return sum(opcode == Opcode.MESSAGE for opcode, _, _ in inner_records(chunk_raw(data, chunks(data)[k][0])))


def read(path: Path):
    """Scan and load, timed; returns (content, flight or the error, seconds)."""
    start = time.perf_counter()
    content = scan_mcap(path)
    try:
        outcome = flightlab.load(path)
    except FlightlabError as exc:
        outcome = exc
    return content, outcome, time.perf_counter() - start


def check(path: Path, full: dict, lost_at_most: int, before: int | None = None):
    """Read a damaged file: only true messages, at most ``lost_at_most`` lost, and every message
    with a log time before ``before`` [ns] kept. Returns the scan's warnings."""
    content, outcome, seconds = read(path)
    assert seconds < SECONDS
    got = messages(content)
    lost = 0
    for topic, table in full.items():
        mine = got.get(topic, {})
        assert all(full[topic].get(t) == payload for t, payload in mine.items()), topic  # nothing invented
        assert list(mine) == [t for t in table if t in mine], topic  # in file order
        lost += len(table) - len(mine)
        if before is not None:
            assert all(t in mine for t in table if t < before), topic
    assert 0 <= lost <= lost_at_most
    if isinstance(outcome, FlightlabError):
        assert "\n" not in str(outcome)
    else:
        assert outcome.meta.warnings[:len(content.warnings)] == content.warnings
    return content.warnings


def write(tmp_path: Path, data: bytes, name: str = "damaged.mcap") -> Path:
    path = tmp_path / name
    path.write_bytes(data)
    return path


def total(full: dict) -> int:
    return sum(len(t) for t in full.values())


# -- damaged chunks -----------------------------------------------------------------------------

def test_corrupt_zstd_data_skips_only_that_chunk(seed, tmp_path):
    data, full = seed
    pos, _ = chunks(data)[10]
    f = chunk_fields(data, pos)
    middle = f["data_at"] + f["stored"] // 2
    bad = data[:middle] + bytes(b ^ 0x5A for b in data[middle:middle + 64]) + data[middle + 64:]
    warnings = check(write(tmp_path, bad), full, chunk_messages(data, 10), before=f["start"])
    assert any(w.startswith(f"chunk at byte {pos}:") and "skipped" in w for w in warnings), warnings


def test_broken_zstd_frame_header(seed, tmp_path):
    data, full = seed
    pos, _ = chunks(data)[3]
    at = chunk_fields(data, pos)["data_at"]
    bad = data[:at] + b"\x00\x00\x00\x00" + data[at + 4:]
    warnings = check(write(tmp_path, bad), full, chunk_messages(data, 3), before=chunk_fields(data, pos)["start"])
    assert any(f"chunk at byte {pos}: corrupt zstd data" in w for w in warnings), warnings


def test_crc_mismatch(seed, tmp_path):
    data, full = seed
    pos, _ = chunks(data)[20]
    crc_at = pos + 9 + 24
    bad = data[:crc_at] + struct.pack("<I", struct.unpack_from("<I", data, crc_at)[0] ^ 1) + data[crc_at + 4:]
    warnings = check(write(tmp_path, bad), full, chunk_messages(data, 20), before=chunk_fields(data, pos)["start"])
    assert any(w.startswith(f"chunk at byte {pos}: CRC mismatch") for w in warnings), warnings


def test_corrupt_lz4_chunk(tmp_path):
    path = tmp_path / "lz4.mcap"
    with path.open("wb") as out:
        writer = Writer(out, chunk_size=1024, compression=CompressionType.LZ4)
        writer.start()
        channel = writer.register_channel("/data", "json", writer.register_schema("S", "jsonschema", b"{}"))
        for k in range(400):
            writer.add_message(channel, log_time=k, publish_time=k, data=b'{"value": %d}' % k)
        writer.finish()
    data = path.read_bytes()
    full = messages(scan_mcap(path))
    pos, _ = chunks(data)[2]
    at = chunk_fields(data, pos)["data_at"]
    bad = data[:at] + b"\xff" * 8 + data[at + 8:]
    lost = len(full["/data"]) - sum(1 for t in full["/data"] if t < chunk_fields(data, pos)["start"])
    warnings = check(write(tmp_path, bad), full, lost, before=chunk_fields(data, pos)["start"])
    assert any(f"chunk at byte {pos}: corrupt lz4 data" in w for w in warnings), warnings


def test_unknown_compression(seed, tmp_path):
    data, full = seed
    pos, _ = chunks(data)[5]
    raw = chunk_raw(data, pos)
    f = chunk_fields(data, pos)
    bad = replace_chunk(data, 5, chunk_record(raw, f["start"], f["end"], "brotli", compressed=zstandard.compress(raw)))
    warnings = check(write(tmp_path, bad), full, chunk_messages(data, 5), before=f["start"])
    assert any("unknown compression 'brotli'" in w for w in warnings), warnings


def test_chunk_data_length_past_the_record(seed, tmp_path):
    data, full = seed
    pos, _ = chunks(data)[7]
    f = chunk_fields(data, pos)
    at = f["data_at"] - 8
    bad = data[:at] + struct.pack("<Q", f["stored"] + 10**6) + data[at + 8:]
    warnings = check(write(tmp_path, bad), full, chunk_messages(data, 7), before=f["start"])
    assert any(f"chunk at byte {pos}: its data" in w and "runs past the record" in w for w in warnings), warnings


@pytest.mark.parametrize("size", [2**40, 2**63, 2**64 - 1])
def test_huge_declared_uncompressed_size_fails_fast(seed, tmp_path, size):
    data, full = seed
    pos, _ = chunks(data)[0]
    at = pos + 9 + 16
    bad = data[:at] + struct.pack("<Q", size) + data[at + 8:]
    tracemalloc.start()
    warnings = check(write(tmp_path, bad), full, total(full))
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 200 * 2**20
    assert any(w.startswith(f"chunk at byte {pos}: it declares {size} bytes uncompressed") for w in warnings), warnings


@pytest.mark.parametrize("delta", [-1, +1])
def test_declared_size_off_by_one(seed, tmp_path, delta):
    data, full = seed
    pos, _ = chunks(data)[15]
    f = chunk_fields(data, pos)
    at = pos + 9 + 16
    bad = data[:at] + struct.pack("<Q", f["size"] + delta) + data[at + 8:]
    warnings = check(write(tmp_path, bad), full, chunk_messages(data, 15), before=f["start"])
    assert any(w.startswith(f"chunk at byte {pos}: the data decompresses to") for w in warnings), warnings


def zero_bomb(gigabytes: int) -> bytes:
    """zstd frames that expand to ``gigabytes`` GiB of zeros (one 1 GiB frame, repeated)."""
    compressor = zstandard.ZstdCompressor(level=1).compressobj()
    zeros = bytes(1 << 24)
    frame = b"".join(compressor.compress(zeros) for _ in range(64)) + compressor.flush()
    return frame * gigabytes


@pytest.mark.parametrize("declared", ["honest", "small"])
def test_six_gigabyte_zero_chunk_fails_fast_with_bounded_memory(seed, tmp_path, declared):
    data, full = seed
    bomb = zero_bomb(6)
    size = 6 * 2**30 if declared == "honest" else 64 * 1024
    record = chunk_record(b"", 0, 0, size=size, crc=0, compressed=bomb)
    first_chunk = chunks(data)[0][0]
    bad = data[:first_chunk] + record + data[first_chunk:]
    tracemalloc.start()
    start = time.perf_counter()
    content = scan_mcap(write(tmp_path, bad))
    seconds = time.perf_counter() - start
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert seconds < 5 and peak < EXPANSION_FLOOR // 2
    assert messages(content) == full
    expected = "uncompressed, more than" if declared == "honest" else "decompresses to more than the declared 65536"
    assert any(w.startswith(f"chunk at byte {first_chunk}:") and expected in w for w in content.warnings)


def test_record_inside_a_chunk_that_does_not_fit(seed, tmp_path):
    """A message length inside a chunk (CRC recomputed, so only the framing tells)."""
    data, full = seed
    pos, _ = chunks(data)[30]
    raw = bytearray(chunk_raw(data, pos))
    inner = inner_records(bytes(raw))
    victim = inner[len(inner) // 2][1]
    raw[victim + 1:victim + 9] = struct.pack("<Q", 2**63)
    f = chunk_fields(data, pos)
    bad = replace_chunk(data, 30, chunk_record(bytes(raw), f["start"], f["end"]))
    warnings = check(write(tmp_path, bad), full, chunk_messages(data, 30), before=f["start"])
    assert any(f"chunk at byte {pos}: the record at byte {victim} of the uncompressed chunk does not fit" in w
               for w in warnings), warnings


def test_unknown_opcode_inside_a_chunk(seed, tmp_path):
    data, full = seed
    pos, _ = chunks(data)[40]
    raw = bytearray(chunk_raw(data, pos))
    victim = inner_records(bytes(raw))[3][1]
    raw[victim] = 0x42
    f = chunk_fields(data, pos)
    bad = replace_chunk(data, 40, chunk_record(bytes(raw), f["start"], f["end"]))
    warnings = check(write(tmp_path, bad), full, 1, before=f["start"])
    assert any(w.startswith("1 records with unknown opcodes skipped") and f"at byte {pos}" in w for w in warnings)


def test_damaged_channel_record_inside_a_chunk(seed, tmp_path):
    data, full = seed
    pos, _ = chunks(data)[0]
    raw = bytearray(chunk_raw(data, pos))
    channel = next(p for op, p, _ in inner_records(bytes(raw)) if op == Opcode.CHANNEL)
    raw[channel + 9 + 4:channel + 9 + 8] = struct.pack("<I", 10**6)  # topic length past the record
    f = chunk_fields(data, pos)
    bad = replace_chunk(data, 0, chunk_record(bytes(raw), f["start"], f["end"]))
    content, _, _ = read(write(tmp_path, bad))
    assert any(w.startswith(f"channel record at byte {pos} is damaged") for w in content.warnings)
    got = messages(content)  # the channel is known from the summary only, after its messages
    assert sorted(got) == sorted(full)
    assert sum(got[topic] != full[topic] for topic in full) == 1
    assert sum(got[topic] == {} for topic in full) == 1


def test_message_index_pointing_elsewhere_falls_back_to_the_walk(seed, tmp_path):
    data, full = seed
    index = next(p for op, p, _ in records(data) if op == Opcode.MESSAGE_INDEX)
    entry = index + 9 + 6 + 8  # offset of the first entry
    bad = data[:entry] + struct.pack("<Q", struct.unpack_from("<Q", data, entry)[0] + 3) + data[entry + 8:]
    warnings = check(write(tmp_path, bad), full, 0)
    assert any("its message index does not match its records; the records were walked instead" in w
               for w in warnings), warnings


def test_message_index_with_a_broken_entry_list(seed, tmp_path):
    data, full = seed
    index = next(p for op, p, _ in records(data) if op == Opcode.MESSAGE_INDEX)
    at = index + 9 + 2
    bad = data[:at] + struct.pack("<I", 2**32 - 1) + data[at + 4:]
    check(write(tmp_path, bad), full, 0)


# -- top-level framing, summary, footer ---------------------------------------------------------

@pytest.mark.parametrize("length", [2**63, 2**64 - 1, 2**40])
def test_huge_record_length_resumes_at_the_next_indexed_chunk(seed, tmp_path, length):
    data, full = seed
    pos, _ = chunks(data)[50]
    bad = data[:pos + 1] + struct.pack("<Q", length) + data[pos + 9:]
    warnings = check(write(tmp_path, bad), full, chunk_messages(data, 50), before=chunk_fields(data, pos)["start"])
    resumed = chunks(data)[51][0]
    assert any(w.startswith(f"file is damaged at byte {pos} of {len(bad)}") and f"resume at byte {resumed}" in w
               for w in warnings), warnings


def test_huge_record_length_without_a_summary_keeps_what_came_before(seed, tmp_path):
    data, full = seed
    pos, _ = chunks(data)[50]
    bad = (data[:pos + 1] + struct.pack("<Q", 2**63) + data[pos + 9:])[:-40]  # no footer either
    warnings = check(write(tmp_path, bad), full, total(full), before=chunk_fields(data, pos)["start"])
    assert any(w.startswith(f"file is truncated or damaged at byte {pos} of {len(bad)}") for w in warnings)


def test_unknown_top_level_opcode(seed, tmp_path):
    data, full = seed
    pos, _ = chunks(data)[60]
    bad = data[:pos] + b"\x42" + data[pos + 1:]
    warnings = check(write(tmp_path, bad), full, chunk_messages(data, 60), before=chunk_fields(data, pos)["start"])
    assert f"1 records with unknown opcodes skipped (the first at byte {pos})" in warnings


@pytest.mark.parametrize("fraction", [0.3, 0.77])
def test_cut_inside_a_record(seed, tmp_path, fraction):
    data, full = seed
    cut = int(len(data) * fraction)
    warnings = check(write(tmp_path, data[:cut]), full, total(full))
    assert any(w.startswith("file is truncated or damaged at byte") and f"of {cut}" in w for w in warnings)


def test_cut_inside_a_record_header(seed, tmp_path):
    data, full = seed
    pos, _ = chunks(data)[12]
    warnings = check(write(tmp_path, data[:pos + 4]), full, total(full), before=chunk_fields(data, pos)["start"])
    assert any(w.startswith(f"file is truncated or damaged at byte {pos} of {pos + 4} (a record header is cut)")
               for w in warnings), warnings


def test_footer_with_a_bad_summary_start(seed, tmp_path):
    data, full = seed
    footer = len(data) - 8 - 29
    at = footer + 9
    bad = data[:at] + struct.pack("<Q", 12345) + data[at + 8:]
    warnings = check(write(tmp_path, bad), full, 0)
    assert any(w.startswith(f"footer at byte {footer}: the summary start 12345 is not a record position")
               for w in warnings), warnings


def test_damaged_summary_record_keeps_all_data(seed, tmp_path):
    data, full = seed
    footer = len(data) - 8 - 29
    (summary,) = struct.unpack_from("<Q", data, footer + 9)
    bad = data[:summary + 1] + struct.pack("<Q", 2**62) + data[summary + 9:]
    warnings = check(write(tmp_path, bad), full, 0)
    assert any(w.startswith(f"file is truncated or damaged at byte {summary}") for w in warnings), warnings


def test_short_footer(seed, tmp_path):
    data, full = seed
    footer = len(data) - 8 - 29
    bad = data[:footer + 1] + struct.pack("<Q", 4) + data[footer + 9:footer + 13]
    warnings = check(write(tmp_path, bad), full, 0)
    assert any(w.startswith(f"footer at byte {footer} is damaged") for w in warnings), warnings


# -- schema bombs -------------------------------------------------------------------------------

SEPARATOR = "\n" + "=" * 80 + "\n"
BOMBS = {
    "huge fixed array": "uint64 timestamp\nfloat32[1000000000] x",
    "nested fixed arrays": "uint64 timestamp\nbomb_t[65535] b" + SEPARATOR + "MSG: px4_msgs/bomb_t\nfloat32[65535] a",
    "deep nesting": "uint64 timestamp\nt0 a" + "".join(f"{SEPARATOR}MSG: p/t{k}\nt{k + 1} a" for k in range(200)),
    "self reference": "uint64 timestamp\nloop_t a" + SEPARATOR + "MSG: p/loop_t\nloop_t a",
}


def with_schema(data: bytes, topic: str, text: str, tmp_path: Path) -> Path:
    """The seed file rewritten with ``text`` as the schema of ``topic``."""
    source = write(tmp_path, data, "source.mcap")
    content = scan_mcap(source)
    path = tmp_path / "bomb.mcap"
    with path.open("wb") as out:
        writer = Writer(out)
        writer.start(profile="ros2")
        ids = {}
        for c in content.channels.values():
            schema = text.encode() if c.channel.topic == topic else c.schema.data
            ids[c.channel.id] = writer.register_channel(
                c.channel.topic, "cdr", writer.register_schema(c.schema.name, "ros2msg", schema))
        for c in content.channels.values():
            for payload, t in zip(c.payloads, c.log_times.tolist()):
                writer.add_message(ids[c.channel.id], log_time=t, publish_time=t, data=payload)
        for name, values in content.metadata.items():
            writer.add_metadata(name, values)
        writer.finish()
    return path


@pytest.mark.parametrize("bomb", sorted(BOMBS))
def test_schema_bomb_is_refused_in_one_line(seed, tmp_path, bomb):
    data, _ = seed
    path = with_schema(data, "/fmu/out/vehicle_attitude", BOMBS[bomb], tmp_path)
    start = time.perf_counter()
    flight = flightlab.load(path)
    assert time.perf_counter() - start < SECONDS
    refusal = [w for w in flight.meta.warnings if w.startswith("channel /fmu/out/vehicle_attitude: skipped")]
    assert len(refusal) == 1 and "\n" not in refusal[0]
    assert any(word in refusal[0] for word in ("exceeds the limit", "more than 100000 values", "nest deeper"))
    assert "position" in flight.streams and "attitude" not in flight.streams


def test_schema_bomb_on_the_position_channel_is_one_line_error(seed, tmp_path):
    data, _ = seed
    path = with_schema(data, "/fmu/out/vehicle_local_position", BOMBS["huge fixed array"], tmp_path)
    result = CliRunner().invoke(app, ["info", str(path)])
    assert result.exit_code == 2 and "Traceback" not in result.output
    assert str(path) in result.output


# -- not an MCAP --------------------------------------------------------------------------------

@pytest.mark.parametrize("content", [b"", b"\x89MCAP", os.urandom(4096), b"\x89MCAP0\r\n" + bytes(100)])
def test_not_mcap_or_nothing_after_the_magic(tmp_path, content):
    path = write(tmp_path, content, "x.mcap")
    try:
        flight = flightlab.load(path)
    except FlightlabError as exc:
        assert str(exc).startswith(str(path)) and "\n" not in str(exc)
    else:  # pragma: no cover - no content can make a flight
        pytest.fail(f"loaded {flight}")
    result = CliRunner().invoke(app, ["info", str(path)])
    assert result.exit_code == 2 and "Traceback" not in result.output


def test_fifo_is_not_a_regular_file(tmp_path):
    path = tmp_path / "pipe.mcap"
    os.mkfifo(path)
    with pytest.raises(LogFormatError, match="not a regular file"):
        scan_mcap(path)


def test_cli_reports_a_damaged_file_without_a_traceback(seed, tmp_path):
    data, _ = seed
    pos, _ = chunks(data)[10]
    bad = data[:pos + 1] + struct.pack("<Q", 2**63) + data[pos + 9:]
    path = write(tmp_path, bad)
    result = CliRunner().invoke(app, ["info", str(path)])
    assert result.exit_code == 0 and "Traceback" not in result.output
    assert f"file is damaged at byte {pos}" in result.output


def test_undamaged_seed_reads_without_warnings(seed, tmp_path):
    data, full = seed
    assert check(write(tmp_path, data), full, 0) == []
    np.testing.assert_equal(total(full), 62864)
