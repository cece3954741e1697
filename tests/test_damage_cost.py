"""Damaged ULogs cost what reading them costs: zero-filled and garbage regions are skipped by a
numpy search with their byte span in a warning, a gzipped zero tail stops inflating, pyulog is
never handed a skipped region, and a child process running `flightlab info` stays within its
memory bound (docs/ulog-reader.md, bench/bench_damage.py at full size)."""
from __future__ import annotations

import gzip
import os
import struct
import subprocess
import sys
import time
import tracemalloc
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import flightlab
import flightlab.io.ulog.reader
from flightlab.errors import LogFormatError
from flightlab.io.ulog.damage import SKIP_BYTES, find_resume, skipped_warning
from flightlab.io.ulog.file import QUIET_BYTES, read_log
from flightlab.io.ulog.walk import walk

REPO = Path(__file__).resolve().parent.parent
SAMPLE = REPO / "sample_logs" / "pd_paper-calibrated_run00.ulg.gz"
MIB = 1 << 20


@pytest.fixture(scope="module")
def clean(tmp_path_factory) -> tuple[bytes, int, flightlab.Flight]:
    """A sample log's bytes, the offset of a data message halfway through, and its Flight."""
    data = gzip.decompress(SAMPLE.read_bytes())
    offsets, types, _, _ = walk(data, np.frombuffer(data, np.uint8), 16, len(data))
    middle = len(offsets) // 2
    middle += int(np.argmax(types[middle:] == ord("D")))
    path = tmp_path_factory.mktemp("clean") / "clean.ulg"
    path.write_bytes(data)
    return data, int(offsets[middle]), flightlab.load(path)


def assert_same_data(flight: flightlab.Flight, reference: flightlab.Flight) -> None:
    """Every stream and the aligned table identical, and the metadata but for source, hash
    and warnings."""
    ignored = dict(source="", sha256="", warnings=[], reader="")
    assert replace(flight.meta, **ignored) == replace(reference.meta, **ignored)
    assert list(flight.streams) == list(reference.streams)
    for name in reference.streams:
        pd.testing.assert_frame_equal(flight.streams[name], reference.streams[name], check_exact=True)
    pd.testing.assert_frame_equal(flight.table(), reference.table(), check_exact=True)


def garbage(size: int, seed: int = 3) -> bytes:
    return np.random.default_rng(seed).integers(0, 256, size, np.uint8).tobytes()


def write_gzip(path: Path, head: bytes, zeros: int) -> Path:
    """A .gz of ``head`` and ``zeros`` zero bytes, compressed as a stream."""
    block = bytes(16 * MIB)
    with gzip.open(path, "wb", compresslevel=1) as out:
        out.write(head)
        for lo in range(0, zeros, len(block)):
            out.write(block[:min(len(block), zeros - lo)])
    return path


@pytest.mark.parametrize("where", ["tail", "inside"])
@pytest.mark.parametrize("fill", ["zeros", "garbage"])
def test_a_damaged_region_is_skipped_with_its_span_and_nothing_else_is_lost(tmp_path, clean, where, fill):
    data, cut, reference = clean
    size = 8 * MIB
    region = bytes(size) if fill == "zeros" else garbage(size)
    at = len(data) if where == "tail" else cut
    path = tmp_path / "damaged.ulg"
    path.write_bytes(data[:at] + region + data[at:])
    start = time.perf_counter()
    flight = flightlab.load(path)
    assert time.perf_counter() - start < 3.0  # pyulog moves through 8 MiB one byte at a time: minutes
    assert flight.meta.reader == "fast"
    assert flight.meta.warnings[0] == skipped_warning(at, at + size, where == "tail")
    assert "8.0 MiB" in flight.meta.warnings[0]
    assert flight.meta.warnings[1:] == reference.meta.warnings
    assert_same_data(flight, reference)


def test_two_regions_and_a_gzipped_file_are_skipped_alike(tmp_path, clean):
    data, cut, reference = clean
    path = tmp_path / "twice.ulg.gz"
    path.write_bytes(gzip.compress(data[:cut] + garbage(2 * MIB) + data[cut:] + bytes(3 * MIB), 1))
    flight = flightlab.load(path)
    assert flight.meta.reader == "fast"
    assert flight.meta.warnings[:2] == [skipped_warning(cut, cut + 2 * MIB, False),
                                        skipped_warning(len(data) + 2 * MIB, len(data) + 5 * MIB, True)]
    assert_same_data(flight, reference)


def test_a_gzipped_zero_tail_stops_inflating_and_keeps_the_log(tmp_path, clean):
    data, _, reference = clean
    path = write_gzip(tmp_path / "tail.ulg.gz", data, 6 * QUIET_BYTES)
    start = time.perf_counter()
    flight = flightlab.load(path)
    assert time.perf_counter() - start < 5.0
    assert flight.meta.reader == "fast"
    kept = 16 * MIB  # the first 16 MiB inflated hold the log; the next 64 MiB none
    assert flight.meta.warnings[:2] == [
        skipped_warning(len(data), kept, True),
        f"decompression stopped at byte {kept}: the next 64 MiB hold no valid ULog message "
        "(zero-filled or garbage); the rest of the file is not read"]
    assert_same_data(flight, reference)


def test_a_gzip_of_zeros_after_the_header_fails_at_once(tmp_path, clean):
    path = write_gzip(tmp_path / "zeros.ulg.gz", clean[0][:16], 8 * QUIET_BYTES)
    start = time.perf_counter()
    with pytest.raises(LogFormatError, match="no data section; decompression stopped at byte 16: ") as caught:
        flightlab.load(path)
    assert time.perf_counter() - start < 5.0
    assert "\n" not in str(caught.value)


def test_a_short_damaged_region_still_goes_to_pyulog(tmp_path, clean):
    """Damage up to SKIP_BYTES is a corruption class pyulog handles (docs/ulog-reader.md)."""
    data, cut, _ = clean
    path = tmp_path / "short.ulg"
    path.write_bytes(data[:cut] + bytes(SKIP_BYTES // 16) + data[cut:])
    flight = flightlab.load(path)
    assert flight.meta.reader == "pyulog"
    assert f"fast ULog reader: corrupt message header at byte {cut}; read with pyulog instead" in flight.meta.warnings


def test_pyulog_is_not_handed_a_skipped_region(tmp_path, clean):
    """Short damage sends the file to pyulog; the long zero tail is cut out first."""
    data, cut, _ = clean
    short = data[:cut] + bytes(4096) + data[cut:]
    (tmp_path / "short.ulg").write_bytes(short)
    reference = flightlab.load(tmp_path / "short.ulg", reader="pyulog")
    path = tmp_path / "both.ulg"
    path.write_bytes(short + bytes(16 * MIB))
    start = time.perf_counter()
    flight = flightlab.load(path)
    assert time.perf_counter() - start < 5.0  # pyulog on the zeros: minutes
    assert flight.meta.reader == "pyulog"
    assert flight.meta.warnings[0] == skipped_warning(len(short), len(short) + 16 * MIB, True)
    assert flight.meta.warnings[-1] == (f"fast ULog reader: corrupt message header at byte {cut}; "
                                        "read with pyulog instead")
    assert_same_data(flight, reference)


def test_the_search_finds_nothing_in_zeros_or_random_bytes():
    for region in (np.zeros(64 * MIB, np.uint8), np.frombuffer(garbage(64 * MIB, seed=11), np.uint8)):
        start = time.perf_counter()
        assert find_resume(region, 0, len(region)) == len(region)
        assert time.perf_counter() - start < 64 * MIB / 200e6  # >= 200 MB/s here, about 800 unloaded


def test_messages_resume_on_a_message_boundary_in_every_real_log(real_logs):
    rng = np.random.default_rng(5)
    for path in sorted((real_logs / "ulog").glob("*.ulg")):
        data = path.read_bytes()
        buf = np.frombuffer(data, np.uint8)
        offsets, types, _, _ = walk(data, buf, 16, len(data))
        first_data = int(offsets[np.argmax(types == ord("D"))])
        for start in rng.integers(first_data, len(data) - 1, 50).tolist():
            resume = find_resume(buf, start, len(data))
            index = int(np.searchsorted(offsets, resume))
            assert resume == len(data) or offsets[index] == resume, (path.name, start)
            assert index - np.searchsorted(offsets, start) < 64, (path.name, start)  # few messages passed over


PEAK = """
import resource, subprocess, sys
code = "import sys; from flightlab.cli import run; sys.argv = ['flightlab', 'info', sys.argv[1]]; run()"
done = subprocess.run([sys.executable, "-c", code, sys.argv[1]], capture_output=True, text=True, timeout=60)
print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss * 1024, done.returncode)
print(done.stdout.strip().splitlines()[-1] if done.returncode == 0 else done.stderr.strip())
"""


def info_peak(path: Path) -> tuple[int, int, str]:
    """Peak resident set [bytes] and exit code of `flightlab info` in a child, and its last line."""
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    out = subprocess.run([sys.executable, "-c", PEAK, str(path)], capture_output=True, text=True, env=env,
                         timeout=120).stdout.splitlines()
    peak, code = out[0].split()
    return int(peak), int(code), out[1]


@pytest.mark.parametrize("case", ["zero tail", "zero region inside", "garbage inside", "gzip of zeros"])
def test_info_on_a_damaged_log_stays_within_its_memory_bound(tmp_path, clean, case):
    """ru_maxrss of a child running `flightlab info` <= 2 x the bytes of valid messages + 150 MiB."""
    data, cut, _ = clean
    if case != "gzip of zeros":
        path = tmp_path / "damaged.ulg"
        at = len(data) if case == "zero tail" else cut
        with open(path, "wb") as out:  # zeros as a sparse file
            out.write(data[:at])
            if case == "garbage inside":
                for _ in range(8):
                    out.write(garbage(16 * MIB, seed=len(data) + out.tell()))
            else:
                out.seek(128 * MIB, os.SEEK_CUR)
            out.write(data[at:])
            out.truncate()
        valid, expected = len(data), 0
    else:
        path = write_gzip(tmp_path / "zeros.ulg.gz", data[:16], 16 * QUIET_BYTES)
        valid, expected = 16, 2
    start = time.perf_counter()
    peak, code, last = info_peak(path)
    assert time.perf_counter() - start < 30
    assert code == expected, last
    assert peak <= 2 * valid + 150 * MIB, f"{peak / MIB:.0f} MiB"
    if expected:
        assert last.startswith("flightlab: error: ") and "no data section" in last


def test_inflation_keeps_the_chunks_before_a_quiet_run(tmp_path, clean):
    data, _, _ = clean
    path = write_gzip(tmp_path / "tail.ulg.gz", data, 2 * QUIET_BYTES)
    decoded = read_log(path)
    assert decoded.cut_at == 16 * MIB and decoded.data == data + bytes(16 * MIB - len(data))
    short = write_gzip(tmp_path / "short.ulg.gz", data, QUIET_BYTES - 16 * MIB)  # the stream ends first
    decoded = read_log(short)
    assert decoded.cut_at is None and decoded.data == data + bytes(QUIET_BYTES - 16 * MIB)


@pytest.mark.parametrize("compression", ["zstd", "lz4", ""])
def test_an_mcap_chunk_declaring_more_than_its_bytes_can_hold_is_refused_before_inflating(compression):
    import lz4.frame
    import zstandard

    from flightlab.io.mcap.decompress import ChunkDataError, decompress, most_output

    raw = bytes(MIB)
    data = {"zstd": lambda: zstandard.ZstdCompressor().compress(raw), "lz4": lambda: lz4.frame.compress(raw),
            "": lambda: raw}[compression]()
    assert decompress(compression, data, len(raw)) == raw  # an honest chunk
    declared = 200 * MIB  # inside a small file's expansion budget (EXPANSION_FLOOR)
    assert most_output(compression, len(data)) < declared
    tracemalloc.start()
    with pytest.raises(ChunkDataError, match=f"declares {declared} bytes uncompressed, more than {len(data)} bytes"):
        decompress(compression, data, declared)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 4 * MIB


def _edit(data: bytes, at: int, new: bytes) -> bytes:
    return data[:at] + new + data[at + len(new):]


def _definition_classes(data: bytes) -> dict[str, bytes]:
    """A file of each corruption class of the definitions section that goes to pyulog."""
    offsets, types, _, _ = walk(data, np.frombuffer(data, np.uint8), 16, len(data))
    flags = int(offsets[np.argmax(types == ord("B"))]) + 3  # payload: compat[8], incompat[8], offsets[3]
    info = int(offsets[np.argmax(types == ord("I"))]) + 3
    last_format = int(offsets[len(types) - 1 - np.argmax(types[::-1] == ord("F"))])
    return {
        "malformed info or parameter message": _edit(data, info, b"\x01"),  # a key without its type
        "unknown incompatible flag": _edit(data, flags + 9, b"\x01"),
        "appended-data offsets outside the data section": _edit(
            _edit(data, flags + 8, b"\x01"), flags + 16, struct.pack("<Q", len(data) + 100)),
        "the file ends inside the definitions section": data[:last_format + 5],
    }


@pytest.mark.parametrize("what", ["malformed info or parameter message", "unknown incompatible flag",
                                  "appended-data offsets outside the data section",
                                  "the file ends inside the definitions section"])
def test_each_definitions_class_of_docs_goes_to_pyulog(tmp_path, clean, what, monkeypatch):
    """The corruption classes docs/ulog-reader.md lists for the definitions section: refused by
    the fast reader with their reason, then read (or refused in one line) by pyulog."""
    path = tmp_path / "class.ulg"
    path.write_bytes(_definition_classes(clean[0])[what])
    from flightlab.io.ulog import fast

    with pytest.raises(fast.ReaderRefused, match=what):
        fast.read_ulog_fast(path)
    seen = []
    real_read = flightlab.io.ulog.reader.read_ulog
    monkeypatch.setattr(flightlab.io.ulog.reader, "read_ulog", lambda *a, **k: seen.append(a) or real_read(*a, **k))
    try:
        flight = flightlab.load(path)
    except LogFormatError as exc:  # pyulog's own one-line refusal
        assert "\n" not in str(exc)
    else:
        assert flight.meta.reader == "pyulog"
        assert f"fast ULog reader: {what}; read with pyulog instead" in flight.meta.warnings
    assert len(seen) == 1


def test_the_search_near_the_end_of_the_bytes(clean):
    """Chains that reach the end, and data-type headers too close to it to hold an id."""
    data = clean[0]
    offsets = walk(data, np.frombuffer(data, np.uint8), 16, len(data))[0]
    for k in (1, 2, 40):
        end = int(offsets[-k])
        for tail in (b"", b"D", b"\x02D", b"\x02\x00D", b"\x02\x00D\x00"):
            buf = np.frombuffer(data[:end] + tail, np.uint8)
            for start in range(end - 200, end + 1, 7):
                assert find_resume(buf, start, len(buf)) in (len(buf), *offsets.tolist())


ANALYSE_PEAK = """
import resource, subprocess, sys
code = "import sys; from flightlab.cli import run; sys.argv = ['flightlab', 'analyse', sys.argv[1], '--jobs', '1']; run()"
done = subprocess.run([sys.executable, "-c", code, sys.argv[1]], capture_output=True, text=True, timeout=120)
print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss * 1024, done.returncode)
"""


def analyse_peak(folder: Path, cache: Path) -> tuple[int, int]:
    """Peak resident set [bytes] and exit code of `flightlab analyse FOLDER --jobs 1` (through the parse cache)."""
    env = {**os.environ, "PYTHONPATH": str(REPO), "FLIGHTLAB_CACHE": str(cache)}
    peak, code = subprocess.run([sys.executable, "-c", ANALYSE_PEAK, str(folder)], capture_output=True, text=True,
                                env=env, timeout=240).stdout.split()
    return int(peak), int(code)


def test_analyse_through_the_cache_does_not_hold_a_zero_tail_in_memory(tmp_path, clean):
    """The parse cache hashes and parses a large log mapped, its pages released: 256 MiB of zeros
    cost analyse no more memory than the clean log does (on main it read the whole file)."""
    data = clean[0]
    peaks = {}
    for name, zeros in (("clean", 0), ("damaged", 256 * MIB)):
        folder = tmp_path / name
        folder.mkdir()
        with open(folder / "bs-smc_run.ulg", "wb") as out:
            out.write(data)
            out.seek(zeros, os.SEEK_CUR)
            out.truncate()
        peaks[name], code = analyse_peak(folder, tmp_path / f"cache-{name}")
        assert code == 0, name
    assert peaks["damaged"] <= peaks["clean"] + 48 * MIB, {k: f"{v / MIB:.0f} MiB" for k, v in peaks.items()}
