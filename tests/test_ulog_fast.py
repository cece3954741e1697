"""The vectorised ULog reader against pyulog: same tables bit for bit, same Flight."""
from __future__ import annotations

import gzip
import io
import struct
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from pyulog import ULog

import flightlab
from flightlab.errors import LogFormatError
from flightlab.io.px4 import all_topics
from flightlab.io.ulog import fast, source
from flightlab.io.ulog.fast import parse_ulog, read_ulog_fast
from flightlab.io.ulog.format import SYNC_BYTES
from flightlab.io.ulog.reader import read_ulog
from flightlab.io.ulog.source import read_bytes
from flightlab.io.ulog.walk import walk
from flightlab.io.ulog.writer import Topic, encode_ulog

SAMPLES = Path(__file__).resolve().parent.parent / "sample_logs"


def _pyulog_topics(data: bytes, topics) -> tuple[ULog, dict[str, list[dict[str, np.ndarray]]]]:
    ulog = ULog(io.BytesIO(data), topics, disable_str_exceptions=True)
    tables: dict[str, list[dict[str, np.ndarray]]] = {}
    for d in sorted(ulog.data_list, key=lambda d: (d.name, d.multi_id)):
        tables.setdefault(d.name, []).append(d.data)
    return ulog, tables


def assert_same_contents(path: Path, data: bytes, topics=None) -> None:
    """Every field of every topic bit for bit, and the metadata pyulog reports."""
    fast = parse_ulog(path, data, topics)
    ulog, reference = _pyulog_topics(data, all_topics() if topics is None else list(topics))
    assert not ulog.file_corruption
    assert list(fast.topics) == list(reference)
    for name, instances in reference.items():
        assert len(fast.topics[name]) == len(instances), name
        for ref, got in zip(instances, fast.topics[name]):
            assert list(got) == list(ref), name
            for field, values in ref.items():
                assert got[field].dtype == values.dtype, (name, field)
                assert got[field].tobytes() == values.tobytes(), (name, field)
    assert fast.info == ulog.msg_info_dict
    assert fast.info_multiple == ulog.msg_info_multiple_dict
    assert fast.parameters == ulog.initial_parameters
    assert fast.default_parameters == ulog._default_parameters
    assert fast.changed_parameters == ulog.changed_parameters
    assert fast.dropouts == [(d.timestamp, d.duration) for d in ulog.dropouts]
    assert [(lv, t, m) for lv, tag, t, m in fast.log_lines if tag < 0] == \
        [(m.log_level, m.timestamp, m.message) for m in ulog.logged_messages]
    tagged = {}
    for lv, tag, t, m in fast.log_lines:
        if tag >= 0:
            tagged.setdefault(tag, []).append((lv, t, m))
    assert tagged == {tag: [(m.log_level, m.timestamp, m.message) for m in msgs]
                      for tag, msgs in ulog.logged_messages_tagged.items()}


def assert_same_flight(a: flightlab.Flight, b: flightlab.Flight) -> None:
    """Metadata (but the reader's name), every stream and the aligned table identical."""
    assert replace(a.meta, reader="") == replace(b.meta, reader="")
    assert list(a.streams) == list(b.streams)
    for name in a.streams:
        pd.testing.assert_frame_equal(a.streams[name], b.streams[name], check_exact=True)
    pd.testing.assert_frame_equal(a.table(), b.table(), check_exact=True)


def real_ulogs(real_logs: Path) -> list[Path]:
    return sorted((real_logs / "ulog").glob("*.ulg"))


def test_real_logs_match_pyulog_for_the_topics_flightlab_reads(real_logs):
    for path in real_ulogs(real_logs):
        assert_same_contents(path, read_bytes(path))


def test_real_logs_match_pyulog_for_every_topic(real_logs):
    """All topics: nested types, arrays of nested types, padding, multi-instance."""
    for path in real_ulogs(real_logs):
        data = read_bytes(path)
        every = {d.name for d in ULog(io.BytesIO(data), None, parse_header_only=True).message_formats.values()}
        assert_same_contents(path, data, every)


def test_flights_identical_with_no_fallback(real_logs):
    paths = real_ulogs(real_logs) + sorted(SAMPLES.glob("*.ulg.gz"))
    assert len(paths) >= 27
    for path in paths:
        fast = flightlab.load(path)
        assert fast.meta.reader == "fast", fast.meta.warnings
        reference = flightlab.load(path, reader="pyulog")
        assert reference.meta.reader == "pyulog"
        assert_same_flight(fast, reference)


def test_sample_logs_match_pyulog_field_by_field():
    for path in sorted(SAMPLES.glob("*.ulg.gz"))[:3]:
        assert_same_contents(path, read_bytes(path))


# ---- crafted logs -------------------------------------------------------------------------

def _position(n: int, t0: int = 1_000_000) -> np.ndarray:
    data = np.zeros(n, dtype=[("timestamp", "u8"), ("x", "f4"), ("y", "f4"), ("z", "f4"),
                              ("vx", "f4"), ("vy", "f4"), ("vz", "f4")])
    data["timestamp"] = t0 + 10_000 * np.arange(n)
    data["x"] = np.sin(np.arange(n) / 10)
    data["z"] = -1.0
    return data


def _attitude(n: int, t0: int = 1_000_000) -> np.ndarray:
    data = np.zeros(n, dtype=[("timestamp", "u8"), ("q", "f4", (4,))])
    data["timestamp"] = t0 + 10_000 * np.arange(n)
    data["q"][:, 0] = 1.0
    return data


def _outputs(n: int, level: float) -> np.ndarray:
    data = np.zeros(n, dtype=[("timestamp", "u8"), ("noutputs", "u4"), ("output", "f4", (16,))])
    data["timestamp"] = 1_000_000 + 10_000 * np.arange(n)
    data["output"][:, :4] = level + 10 * np.sin(np.arange(n) / 7)[:, None]
    return data


def _log(tmp_path: Path, name: str, data: bytes) -> Path:
    path = tmp_path / name
    path.write_bytes(data)
    return path


def _message(kind: bytes, payload: bytes) -> bytes:
    return struct.pack("<HB", len(payload), kind[0]) + payload


def _basic() -> bytes:
    return encode_ulog([Topic("vehicle_local_position", _position(300)),
                        Topic("vehicle_attitude", _attitude(300))],
                       {"sys_name": "PX4", "ver_sw": "abc123"}, {"MAV_TYPE": 2}, 0)


def test_multi_instance_topics(tmp_path):
    data = encode_ulog([Topic("vehicle_local_position", _position(200)),
                        Topic("actuator_outputs", _outputs(200, 0.0), multi_id=0),
                        Topic("actuator_outputs", _outputs(200, 1500.0), multi_id=1),
                        Topic("actuator_outputs", _outputs(150, 1200.0), multi_id=2)],
                       {"sys_name": "PX4"}, {"MAV_TYPE": 2}, 0)
    path = _log(tmp_path, "multi.ulg", data)
    assert_same_contents(path, data)
    flight = read_ulog_fast(path)
    assert flight.meta.output_instance == 1
    assert_same_flight(flight, read_ulog(path))


def test_cut_last_message_is_reported_from_the_walk(tmp_path):
    whole = _basic()
    for cut in (1, 2, 3, 10):
        path = _log(tmp_path, f"cut{cut}.ulg", whole[:-cut])
        flight = flightlab.load(path)
        assert flight.meta.reader == "fast"
        assert any("truncated" in w for w in flight.meta.warnings)
        assert_same_flight(flight, flightlab.load(path, reader="pyulog"))
        assert_same_contents(path, whole[:-cut])


def _appended(extra_sections: int) -> bytes:
    """A log whose flag bits announce appended data sections, each re-subscribing topics."""
    base = bytearray(_basic())
    offsets = []
    for k in range(extra_sections):
        offsets.append(len(base))
        position = _position(50, t0=5_000_000 + 1_000_000 * k)
        base += _message(b"A", struct.pack("<BH", 0, 20 + k) + b"vehicle_local_position")
        rows = position.tobytes()
        width = position.dtype.itemsize
        for i in range(len(position)):
            base += _message(b"D", struct.pack("<H", 20 + k) + rows[i * width:(i + 1) * width])
        base += _message(b"O", struct.pack("<H", 35))
    flags = bytes(8) + bytes([1]) + bytes(7) + struct.pack("<3Q", *(offsets + [0] * (3 - len(offsets))))
    assert base[16:19] == struct.pack("<HB", 40, ord("B"))
    base[19:59] = flags
    return bytes(base)


@pytest.mark.parametrize("sections", [1, 2])
def test_appended_data_sections(tmp_path, sections):
    data = _appended(sections)
    path = _log(tmp_path, "appended.ulg", data)
    assert_same_contents(path, data)
    fast = parse_ulog(path, data)
    assert len(fast.topics["vehicle_local_position"]) == 1 + sections
    assert len(fast.dropouts) == sections
    flight = flightlab.load(path)
    assert flight.meta.reader == "fast" and flight.meta.dropouts == sections
    assert_same_flight(flight, flightlab.load(path, reader="pyulog"))


def test_corrupt_messages_fall_back_to_pyulog_with_a_warning(tmp_path):
    data = _basic() + _message(b"D", struct.pack("<H", 99) + bytes(30))  # no such subscription
    path = _log(tmp_path, "corrupt.ulg", data)
    flight = flightlab.load(path)
    assert flight.meta.reader == "pyulog"
    assert any("fast ULog reader" in w and "read with pyulog" in w for w in flight.meta.warnings)
    assert flight.meta.duration_s == pytest.approx(2.99)



@pytest.mark.parametrize("extra, refused", [
    (_message(b"X", b"any payload"), False),  # unknown types are skipped, as pyulog skips them
    (_message(b"S", SYNC_BYTES), False),  # sync messages carry the sync bytes
    (_message(b"X", b"ab" + SYNC_BYTES + b"cd"), True),  # pyulog resynchronises here
    (b"\x00\x00X", True),  # an unknown message of size 0 is corruption to pyulog
])
def test_unknown_messages_in_a_data_section(tmp_path, extra, refused):
    data = _basic() + extra
    path = _log(tmp_path, "unknown.ulg", data)
    flight = flightlab.load(path)
    assert flight.meta.reader == ("pyulog" if refused else "fast")
    if not refused:
        assert_same_flight(flight, flightlab.load(path, reader="pyulog"))


def test_skipped_and_unknown_messages_never_reach_the_python_loop(tmp_path, monkeypatch):
    """A million sync and unknown messages are checked in numpy passes: only the messages that
    carry definitions, subscriptions or log lines become Python values."""
    head = _basic()
    data = head + (_message(b"S", SYNC_BYTES) + _message(b"X", b"?")) * 500_000
    path = _log(tmp_path, "tiny.ulg", data)
    seen = []
    messages = fast._messages

    def counted(chosen, *arrays):
        seen.append(len(chosen))
        return messages(chosen, *arrays)

    monkeypatch.setattr(fast, "_messages", counted)
    flight = flightlab.load(path)
    assert flight.meta.reader == "fast" and len(flight.streams["position"]) == 300
    buf = np.frombuffer(head, np.uint8)
    types = walk(head, buf, 16, len(head))[1]
    assert sum(seen) == int(np.count_nonzero((types != ord("D")) & (types != ord("S"))))


def _first_subscription(data: bytes) -> int:
    pos = 16
    while data[pos + 2] != ord("A"):
        pos += 3 + (data[pos] | (data[pos + 1] << 8))
    return pos


def _bomb(topic: str) -> bytes:
    """``topic`` holds 65535 nested structs of 65535 floats each: 17 GB per message."""
    head = _basic()
    flags_end = 16 + 3 + 40
    first_a = _first_subscription(head)
    formats = (_message(b"F", b"bomb_t:float[65535] a;")
               + _message(b"F", f"{topic}:uint64_t timestamp;bomb_t[65535] b;".encode()))
    subscribe = _message(b"A", struct.pack("<BH", 0, 50) + topic.encode())
    return head[:flags_end] + formats + head[flags_end:first_a] + subscribe + head[first_a:]


def test_format_bomb_is_one_line_error_at_once(tmp_path):
    path = _log(tmp_path, "bomb.ulg", _bomb("trajectory_setpoint"))
    start = time.perf_counter()
    with pytest.raises(LogFormatError, match="flattens to 17179344908 bytes") as info:
        flightlab.load(path)
    assert time.perf_counter() - start < 1.0
    assert "\n" not in str(info.value) and str(path) in str(info.value)


def test_format_bomb_fails_first_when_the_section_is_also_corrupt(tmp_path):
    """A corrupt unknown message would send the file to pyulog, which expands the bomb."""
    path = _log(tmp_path, "bomb.ulg", _bomb("trajectory_setpoint") + _message(b"\x00", b""))
    start = time.perf_counter()
    with pytest.raises(LogFormatError, match="flattens to 17179344908 bytes"):
        flightlab.load(path)
    assert time.perf_counter() - start < 1.0


@pytest.mark.parametrize("payload", [b"", b"\x00"])
@pytest.mark.parametrize("sections", [0, 1])
def test_data_messages_too_short_for_an_id_go_to_pyulog(tmp_path, payload, sections):
    data = (_appended(sections) if sections else _basic()) + _message(b"D", payload)
    path = _log(tmp_path, "short.ulg", data)
    flight, reference = flightlab.load(path), flightlab.load(path, reader="pyulog")
    assert flight.meta.reader == "pyulog"
    refusal = "fast ULog reader: 1 corrupt data messages; read with pyulog instead"
    assert [w for w in flight.meta.warnings if w != refusal] == reference.meta.warnings
    for name in reference.streams:
        pd.testing.assert_frame_equal(flight.streams[name], reference.streams[name], check_exact=True)


def test_the_sync_search_keeps_to_the_unknown_messages(tmp_path):
    """Rows full of the sync pattern's first byte, and one harmless unknown message: the search
    for sync bytes inside unknown messages adds little memory to the parse."""
    import tracemalloc

    positions = _position(100_000)
    for name in ("x", "y", "z", "vx", "vy", "vz"):
        positions[name] = np.frombuffer(b"\x2f" * 4, "<f4")[0]
    data = encode_ulog([Topic("vehicle_local_position", positions), Topic("vehicle_attitude", _attitude(10))],
                       {"sys_name": "PX4"}, {"MAV_TYPE": 2}, 0)
    peaks = []
    for variant in (data, data + _message(b"X", b"hi")):
        tracemalloc.start()
        contents = parse_ulog(Path("sync.ulg"), variant)
        peaks.append(tracemalloc.get_traced_memory()[1])
        tracemalloc.stop()
        assert len(contents.topics["vehicle_local_position"][0]["x"]) == 100_000
    assert peaks[1] - peaks[0] < len(data) // 4, peaks


def test_format_bomb_in_a_topic_not_read_is_ignored(tmp_path):
    path = _log(tmp_path, "bomb.ulg", _bomb("bomb_topic"))
    start = time.perf_counter()
    flight = flightlab.load(path)
    assert time.perf_counter() - start < 1.0
    assert flight.meta.reader == "fast" and len(flight.streams["position"]) == 300


def test_gzip_bomb_is_bounded(tmp_path, monkeypatch):
    monkeypatch.setattr(source, "MAX_DECOMPRESSED_BYTES", 8 << 20)
    path = tmp_path / "bomb.ulg.gz"
    path.write_bytes(gzip.compress(_basic() + bytes(64 << 20), compresslevel=1))
    with pytest.raises(LogFormatError, match="decompression bomb"):
        flightlab.load(path)
    small = tmp_path / "ok.ulg.gz"
    small.write_bytes(gzip.compress(_basic()))
    assert flightlab.load(small).meta.reader == "fast"


def test_unknown_reader_is_a_config_error(tmp_path):
    path = _log(tmp_path, "ok.ulg", _basic())
    with pytest.raises(flightlab.ConfigError, match="unknown ULog reader"):
        flightlab.load(path, reader="fastest")


def test_nested_padding_resubscription_and_rare_messages(tmp_path):
    """Nested arrays of structs with padding, a re-used id, tagged lines, multi-info, defaults."""
    head = _basic()
    flags_end = 16 + 3 + 40
    first_a = _first_subscription(head)
    formats = (_message(b"F", b"inner_t:float a;uint8_t[3] b;uint8_t[1] _padding0;")
               + _message(b"F", b"nested_t:uint64_t timestamp;inner_t[2] c;uint8_t[4] _padding0;"))
    data = bytearray(head[:flags_end] + formats + head[flags_end:first_a] + head[first_a:])
    rows = np.zeros(30, dtype=[("timestamp", "u8"), ("c", [("a", "f4"), ("b", "u1", (3,)), ("p", "u1")], (2,))])
    rows["timestamp"] = 1_000_000 + 100_000 * np.arange(30)
    rows["c"]["a"] = np.arange(60, dtype=np.float32).reshape(30, 2) / 7
    rows["c"]["b"] = np.arange(180).reshape(30, 2, 3) % 251
    for first, last, msg_id in ((0, 10, 40), (10, 30, 40)):  # the second subscription replaces the first
        data += _message(b"A", struct.pack("<BH", 0, msg_id) + b"nested_t")
        for row in rows[first:last]:
            data += _message(b"D", struct.pack("<H", msg_id) + row.tobytes())
    data += _message(b"C", struct.pack("<BHQ", ord("6"), 3, 2_000_000) + b"tagged line")
    data += _message(b"L", struct.pack("<BQ", ord("4"), 2_100_000) + b"plain line")
    data += _message(b"M", b"\x00" + bytes([len(b"char[3] crash")]) + b"char[3] crashabc")
    data += _message(b"M", b"\x01" + bytes([len(b"char[3] crash")]) + b"char[3] crashdef")
    data += _message(b"Q", b"\x05" + bytes([len(b"float MPC_XY_P")]) + b"float MPC_XY_P" + struct.pack("<f", 0.95))
    data += _message(b"P", bytes([len(b"int32_t COM_ARM")]) + b"int32_t COM_ARM" + struct.pack("<i", 1))
    data += _message(b"O", struct.pack("<H", 12))
    path = _log(tmp_path, "nested.ulg", bytes(data))
    assert_same_contents(path, bytes(data), {"nested_t", "vehicle_local_position", "vehicle_attitude"})
    fast = parse_ulog(path, bytes(data), {"nested_t"})
    table = fast.topics["nested_t"][0]
    assert list(table)[:6] == ["timestamp", "c[0].a", "c[0].b[0]", "c[0].b[1]", "c[0].b[2]", "c[0]._padding0[0]"]
    assert len(table["timestamp"]) == 20  # rows before the re-subscription are dropped, as in pyulog
    assert fast.default_parameters == {0: {"MPC_XY_P": pytest.approx(0.95)}, 3: {"MPC_XY_P": pytest.approx(0.95)}}
    assert fast.info_multiple == {"crash": [["abc", "def"]]}


def test_reader_option_on_the_command_line(tmp_path):
    import json

    from typer.testing import CliRunner

    from flightlab.cli import app

    path = _log(tmp_path, "ok.ulg", _basic())
    for reader in ("fast", "pyulog"):
        result = CliRunner().invoke(app, ["info", "--json", "--reader", reader, str(path)])
        assert result.exit_code == 0, result.output
        assert json.loads(result.output)[0]["reader"] == reader
    result = CliRunner().invoke(app, ["info", "--reader", "fastest", str(path)])
    assert result.exit_code == 2
