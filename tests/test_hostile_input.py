"""Hostile and damaged input, one class per test: special files, impossible timestamps, bad
metadata, parser chatter on stdout, cache corruption and races, non-PX4 topics."""
from __future__ import annotations

import hashlib
import json
import os
import socket
import threading

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

import flightlab
from flightlab.analysis.compare import analyse, group_of
from flightlab.cli import app
from flightlab.errors import LogFormatError, MissingDataError
from flightlab.io import cache, find_logs
from flightlab.io.mcap.writer import write_mcap
from flightlab.io.timestamps import ISOLATION_S, isolated, ordered_mask
from flightlab.io.ulog.reader import parser_messages
from flightlab.io.ulog.writer import Topic, encode_ulog, write_ulog

START_US = 1_000_000
RATE_HZ = 100
SECONDS = 12.0


def flight_topics(seconds: float = SECONDS, gap: tuple[float, float] | None = None) -> list[Topic]:
    """Position and attitude at 100 Hz from t = 1 s; samples inside ``gap`` [s] left out."""
    t = START_US + np.arange(int(seconds * RATE_HZ) + 1) * (1_000_000 // RATE_HZ)
    if gap:
        rel = (t - START_US) / 1e6
        t = t[(rel < gap[0]) | (rel >= gap[1])]
    pos = np.zeros(len(t), dtype=[("timestamp", "u8"), ("x", "f4"), ("y", "f4"), ("z", "f4"),
                                  ("vx", "f4"), ("vy", "f4"), ("vz", "f4")])
    pos["timestamp"] = t
    pos["x"] = np.linspace(0.0, 10.0, len(t))
    pos["z"] = -2.0
    att = np.zeros(len(t), dtype=[("timestamp", "u8"), ("q", "f4", (4,))])
    att["timestamp"] = t + 500
    att["q"][:, 0] = 1.0
    return [Topic("vehicle_local_position", pos), Topic("vehicle_attitude", att)]


def with_reference(topics: list[Topic]) -> list[Topic]:
    """``topics`` plus a position setpoint 1 m ahead of the position at every sample."""
    pos = topics[0].data
    ref = np.zeros(len(pos), dtype=[("timestamp", "u8"), ("position", "f4", (3,))])
    ref["timestamp"] = pos["timestamp"]
    ref["position"][:, 0] = pos["x"] + 1.0
    ref["position"][:, 2] = pos["z"]
    return topics + [Topic("trajectory_setpoint", ref)]


def write_flight(path, topics=None, info=None, params=None):
    topics = flight_topics() if topics is None else topics
    info = {"sys_name": "PX4"} if info is None else info
    params = {"MAV_TYPE": 2} if params is None else params
    if path.suffix == ".mcap":
        return write_mcap(path, topics, info, params)
    return write_ulog(path, topics, info, params)


# ----------------------------------------------------------------------------- special files

@pytest.fixture
def special_files(tmp_path):
    fifo = tmp_path / "pipe.ulg"
    os.mkfifo(fifo)
    sock_path = tmp_path / "sock.mcap"
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    sock.bind(str(sock_path))
    zero = tmp_path / "zero.ulg"
    zero.symlink_to("/dev/zero")
    random_ = tmp_path / "random.mcap"
    random_.symlink_to("/dev/urandom")
    yield {"FIFO": fifo, "socket": sock_path, "character device": zero, "random": random_}
    sock.close()


def _within(seconds, fn):
    """Run ``fn`` in a thread; fail if it has not returned after ``seconds``."""
    out = {}
    thread = threading.Thread(target=lambda: out.setdefault("value", fn()), daemon=True)
    thread.start()
    thread.join(seconds)
    assert not thread.is_alive(), "blocked on a special file"
    return out.get("value")


def test_special_files_are_refused_without_blocking(special_files, tmp_path):
    kinds = {"FIFO": "a FIFO", "socket": "a socket", "character device": "a character device",
             "random": "a character device"}
    for key, path in special_files.items():
        def attempt(path=path):
            with pytest.raises(LogFormatError) as info:
                flightlab.load(path)
            return str(info.value)
        message = _within(5, attempt)
        assert message == f"{path}: not a regular file ({kinds[key]})"
        message = _within(5, lambda path=path: pytest.raises(
            LogFormatError, cache.load_cached, path, tmp_path / "cache").value.problem)
        assert message.startswith("not a regular file")
    for command in (["info"], ["export"], ["replay"]):
        result = _within(20, lambda command=command: CliRunner().invoke(
            app, command + [str(special_files["FIFO"])]))
        assert result.exit_code == 2 and "not a regular file (a FIFO)" in result.output
        assert "Traceback" not in result.output


def test_folder_scan_reports_special_files(special_files, tmp_path):
    write_flight(tmp_path / "real.ulg")
    assert [p.name for p in find_logs(tmp_path)] == ["pipe.ulg", "random.mcap", "real.ulg", "sock.mcap",
                                                     "zero.ulg"]
    result = _within(60, lambda: analyse(tmp_path, jobs=1))
    assert sorted(s for s in result.skipped if s[0] != "real.ulg") == [
        ("pipe.ulg", "not a regular file (a FIFO)"), ("random.mcap", "not a regular file (a character device)"),
        ("sock.mcap", "not a regular file (a socket)"), ("zero.ulg", "not a regular file (a character device)")]


# ----------------------------------------------------------------------------- timestamps

def _flip(topics, topic_index, sample, bit):
    data = topics[topic_index].data.copy()
    data["timestamp"][sample] ^= np.uint64(1 << bit)
    topics[topic_index] = Topic(topics[topic_index].name, data)
    return topics


FLIPS = [(".ulg", -1, 40), (".ulg", -1, 63), (".ulg", 0, 45), (".ulg", 600, 33), (".ulg", 600, 62),
         (".mcap", -1, 40), (".mcap", 0, 45), (".mcap", 600, 33), (".mcap", 600, 50)]
"""(format, sample, bit): MCAP log times are in ns, so its timestamps stay below 2^54 us."""


@pytest.mark.parametrize("suffix, sample, bit", FLIPS)
def test_a_flipped_timestamp_bit_does_not_change_the_duration(tmp_path, suffix, sample, bit):
    clean = flightlab.load(write_flight(tmp_path / f"clean{suffix}"))
    bad = flightlab.load(write_flight(tmp_path / f"bad{suffix}", _flip(flight_topics(), 0, sample, bit)))
    assert clean.meta.duration_s == pytest.approx(SECONDS + 0.0005)
    period = 1.0 / RATE_HZ  # losing the first sample moves t = 0 to the next one
    assert abs(bad.meta.duration_s - clean.meta.duration_s) <= period
    assert abs(bad.meta.t0_us - clean.meta.t0_us) <= period * 1e6
    assert len(bad.streams["position"]) == len(clean.streams["position"]) - 1
    assert ("vehicle_local_position (instance 0): dropped 1 of 1201 samples whose timestamp is out of "
            "time order or isolated from all other data") in bad.meta.warnings
    assert abs(len(bad.table()) - len(clean.table())) <= 1


def test_other_topics_do_not_hold_a_damaged_state_sample_in_place(tmp_path):
    topics = with_reference(flight_topics())  # damage gives attitude and setpoint one wrong time
    for k in (1, 2):
        data = topics[k].data.copy()
        data["timestamp"][-1] = 10**12
        topics[k] = Topic(topics[k].name, data)
    flight = flightlab.load(write_flight(tmp_path / "shared.ulg", topics))
    assert flight.meta.t0_us == START_US and flight.meta.duration_s == pytest.approx(SECONDS)
    assert [w for w in flight.meta.warnings if "dropped" in w] == [
        "vehicle_attitude (instance 0): dropped 1 of 1201 samples whose timestamp is out of time order "
        "or isolated from all other data"]


@pytest.mark.parametrize("suffix", [".ulg", ".mcap"])
def test_span_topics_at_one_wrong_time_do_not_vouch_for_each_other(tmp_path, suffix):
    """A damaged block that gives position, attitude and the setpoint one sample each at the
    same wrong time (found by the MCAP fuzz campaign: the duration became 1,100 years)."""
    topics = with_reference(flight_topics())
    for k in (0, 1, 2):
        data = topics[k].data.copy()
        data["timestamp"][-1] = 10**15
        topics[k] = Topic(topics[k].name, data)
    flight = flightlab.load(write_flight(tmp_path / f"block{suffix}", topics))
    assert flight.meta.t0_us == START_US and abs(flight.meta.duration_s - SECONDS) <= 1.0 / RATE_HZ
    assert sorted(w for w in flight.meta.warnings if "dropped" in w) == [
        f"{name} (instance 0): dropped 1 of 1201 samples whose timestamp is out of time order "
        "or isolated from all other data" for name in ("vehicle_attitude", "vehicle_local_position")]


def test_a_flipped_bit_in_the_file_drops_the_sample_out_of_order(tmp_path):
    data = bytearray(encode_ulog(flight_topics(), {"sys_name": "PX4"}, {"MAV_TYPE": 2}, 0))
    pos, position_messages = 16, []
    while pos + 3 <= len(data):  # data messages of msg_id 0 (vehicle_local_position)
        size = data[pos] | (data[pos + 1] << 8)
        if data[pos + 2] == ord("D") and data[pos + 3:pos + 5] == b"\0\0":
            position_messages.append(pos)
        pos += 3 + size
    data[position_messages[600] + 5 + 2] ^= 1 << 5  # timestamp bit 21: +2.1 s
    path = tmp_path / "flip.ulg"
    path.write_bytes(bytes(data))
    flight = flightlab.load(path)
    assert flight.meta.duration_s == pytest.approx(SECONDS + 0.0005)
    t = flight.streams["position"]["t"].to_numpy()
    assert len(t) == 1200 and np.all(np.diff(t) > 0) and 6.0 not in np.round(t, 4)


@pytest.mark.parametrize("suffix", [".ulg", ".mcap"])
def test_real_gaps_and_late_sections_are_kept(tmp_path, suffix):
    gap = flightlab.load(write_flight(tmp_path / f"gap{suffix}", flight_topics(gap=(4.0, 9.0))))
    assert gap.meta.duration_s == pytest.approx(SECONDS + 0.0005)
    assert len(gap.streams["position"]) == 1201 - 500
    late = flight_topics(seconds=2.0)
    shifted = flight_topics(seconds=2.0)
    for topic in shifted:  # a second section of 201 samples, 100 s later
        topic.data["timestamp"] += np.uint64(100_000_000)
    topics = [Topic(a.name, np.concatenate([a.data, b.data])) for a, b in zip(late, shifted)]
    both = flightlab.load(write_flight(tmp_path / f"late{suffix}", topics))
    assert both.meta.duration_s == pytest.approx(102.0005)
    assert len(both.streams["position"]) == 402
    for flight in (gap, both):
        assert not any("dropped" in w for w in flight.meta.warnings)


def test_isolation_by_clusters():
    flight = [np.array([0.0, 1e4, 2e4, 1e15]), np.array([0.0, 1e4, 1e15])]
    assert [m.tolist() for m in isolated(flight)] == [[False, False, False, True], [False, False, True]]
    near = [np.array([0.0, 1e4, 2e4, 5e6]), np.array([5.5e6, 6e6])]   # attitude holds its cluster
    assert not any(m.any() for m in isolated(near))
    assert [m.tolist() for m in isolated([near[0], near[1][:1]])] == [[False, False, False, True], [True]]
    tiny = [np.array([5e6]), np.array([5e6])]   # a file of single samples has nothing better to trust
    assert not any(m.any() for m in isolated(tiny)) and isolated([]) == []


def test_longest_ordered_subsequence():
    t = np.array([1, 2, 3, 10**12, 5, 6, 0, 8, 9])
    np.testing.assert_array_equal(ordered_mask(t), [1, 1, 1, 0, 1, 1, 0, 1, 1])
    assert ordered_mask(np.array([3, 3, 4])).all()
    assert ISOLATION_S == 2.0


REAL_ULOG_SAMPLES = {  # position samples per real log: nothing real is dropped
    "battery_brownout.ulg": 762, "motor_failure.ulg": 315, "quadrotor_local.ulg": 926, "sample.ulg": 678,
    "sample_appended_multiple.ulg": 95, "sample_log_small.ulg": 636, "sample_px4_events.ulg": 313,
}


@pytest.mark.parametrize("name", sorted(REAL_ULOG_SAMPLES))
def test_no_real_sample_is_dropped(real_logs, name):
    flight = flightlab.load(real_logs / "ulog" / name)
    assert len(flight.streams["position"]) == REAL_ULOG_SAMPLES[name]
    assert [w for w in flight.meta.warnings if "dropped" in w or "ignored" in w or "parser" in w] == []


def test_infinite_values_become_nan_with_a_warning(tmp_path):
    topics = flight_topics()
    topics[0].data["x"][[3, 700]] = np.inf
    flight = flightlab.load(write_flight(tmp_path / "inf.ulg", topics))
    x = flight.streams["position"]["x"].to_numpy()
    assert np.isnan(x[[3, 700]]).all() and np.isfinite(np.delete(x, [3, 700])).all()
    assert "position: 2 infinite values set to NaN (damaged data)" in flight.meta.warnings


# ----------------------------------------------------------------------------- metadata

def test_parameters_of_unexpected_type_are_ignored(tmp_path):
    params = {"MAV_TYPE": float("nan"), "PWM_MAIN_FUNC1": float("inf"), "PWM_MAIN_FUNC2": 102,
              "MC_ROLL_P": 6.5}
    data = encode_ulog(flight_topics(), {"sys_name": "PX4"}, params, 0)
    path = tmp_path / "params.ulg"
    path.write_bytes(data.replace(b"int32_t PWM_MAIN_FUNC2", b"int32_u PWM_MAIN_FUNC2"))  # bytes value
    flight = flightlab.load(path)
    assert flight.meta.parameters == {"MC_ROLL_P": 6.5}
    assert flight.meta.vehicle_type == "unknown"
    assert ("3 parameters of unexpected type or non-finite value ignored: MAV_TYPE, PWM_MAIN_FUNC1, "
            "PWM_MAIN_FUNC2") in flight.meta.warnings


def test_non_text_labels_are_coerced_or_ignored(tmp_path):
    folder = tmp_path / "logs"
    write_flight(folder / "int_label.ulg", with_reference(flight_topics()),
                 info={"sys_name": "PX4", "flightlab_controller": 5})
    write_flight(folder / "float_label.ulg", with_reference(flight_topics()),
                 info={"sys_name": "PX4", "flightlab_controller": 1.5, "ver_hw": 3.25})
    as_int = flightlab.load(folder / "int_label.ulg")
    assert as_int.meta.controller == "5" and as_int.meta.info["flightlab_controller"] == "5"
    as_float = flightlab.load(folder / "float_label.ulg")
    assert as_float.meta.controller is None and as_float.meta.hardware is None
    assert ("2 info fields of unexpected type or non-finite value ignored: flightlab_controller, ver_hw"
            in as_float.meta.warnings)
    assert group_of(folder / "x.ulg", folder, 7, {}) == ("7", "log metadata")
    assert group_of(folder / "x.ulg", folder, None, {"x.ulg": 3}) == ("3", "manifest")
    runs = analyse(folder, jobs=1).runs
    assert sorted(runs["group"]) == ["5", "unlabelled"]
    for command in ("analyse", "report"):
        result = CliRunner().invoke(app, [command, str(folder)] + (["-o", str(tmp_path / "r.html")]
                                                                   if command == "report" else []))
        assert "Traceback" not in result.output and "unexpected error" not in result.output
        assert result.exception is None or isinstance(result.exception, SystemExit)


# ----------------------------------------------------------------------------- parser output

def test_parser_messages_become_warnings_not_stdout(tmp_path, capfd):
    data = encode_ulog(flight_topics(), {"sys_name": "PX4"}, {"MAV_TYPE": 2}, 0)
    stray = b"\x0a\x00D" + (77).to_bytes(2, "little") + bytes(8)  # data for msg_id 77, never subscribed
    path = tmp_path / "stray.ulg"
    path.write_bytes(data + stray + stray)
    capfd.readouterr()
    flight = flightlab.load(path)
    assert capfd.readouterr().out == ""
    assert ("ULog parser: Warning: no subscription found for message id 77. Continuing, but file is "
            "most likely corrupt") in flight.meta.warnings
    assert parser_messages("File corruption detected\n\nFile corruption detected\nother\n") == [
        "ULog parser: File corruption detected (2 times)", "ULog parser: other"]
    result = CliRunner().invoke(app, ["info", "--json", str(path)])
    assert result.exit_code == 0
    assert "no subscription found" in " ".join(json.loads(result.stdout)[0]["warnings"])


# ----------------------------------------------------------------------------- cache

@pytest.fixture
def cached(tmp_path):
    log = write_flight(tmp_path / "run.ulg")
    entry = tmp_path / "cache" / f"{cache.cache_key(log)}.parquet"
    plain = flightlab.load(log)
    cache.load_cached(log, tmp_path / "cache")
    assert entry.is_file()
    return log, entry, plain


def _same(a, b):
    assert a.meta == b.meta
    for name, df in a.streams.items():
        pd.testing.assert_frame_equal(df, b.streams[name])


def test_cache_entry_with_a_changed_value_is_a_miss(cached):
    log, entry, plain = cached
    table = pq.read_table(entry)
    column = table.column("position/x").to_numpy().copy()
    column[5] += 0.011  # the kind of error one flipped bit makes
    damaged = table.set_column(table.column_names.index("position/x"), "position/x", [column])
    pq.write_table(damaged.replace_schema_metadata(table.schema.metadata), entry)
    with pytest.raises(cache.DamagedEntry, match="column position/x checksum mismatch"):
        cache.read_flight(entry)
    _same(cache.load_cached(log, entry.parent), plain)
    _same(cache.read_flight(entry), plain)  # replaced by a good entry


def test_cache_entry_with_edited_metadata_is_a_miss(cached):
    log, entry, plain = cached
    table = pq.read_table(entry)
    metadata = dict(table.schema.metadata)
    metadata[b"flightlab_meta"] = metadata[b"flightlab_meta"].replace(b'"duration_s": 12', b'"duration_s": 13')
    pq.write_table(table.replace_schema_metadata(metadata), entry)
    with pytest.raises(cache.DamagedEntry, match="metadata checksum"):
        cache.read_flight(entry)
    _same(cache.load_cached(log, entry.parent), plain)


def test_random_corruption_of_cache_entries_never_returns_wrong_data(cached):
    log, entry, plain = cached
    good = entry.read_bytes()
    rng = np.random.default_rng(3)
    for _ in range(40):
        damaged = bytearray(good)
        at = int(rng.integers(len(damaged)))
        damaged[at] ^= 1 << int(rng.integers(8))
        entry.write_bytes(bytes(damaged))
        _same(cache.load_cached(log, entry.parent), plain)
    assert entry.read_bytes() == good or cache.read_flight(entry).meta == plain.meta


def test_cache_hashes_and_parses_the_same_bytes(tmp_path, monkeypatch):
    first = write_flight(tmp_path / "run.ulg")
    first_bytes = first.read_bytes()
    other = write_flight(tmp_path / "other.ulg", flight_topics(seconds=5.0))
    original_key = cache.content_key

    def key_then_replace(data, *key_parts):  # the log is replaced right after the cache has read it
        os.replace(other, first)
        return original_key(data, *key_parts)

    monkeypatch.setattr(cache, "content_key", key_then_replace)
    flight = cache.load_cached(first, tmp_path / "cache")
    assert flight.meta.sha256 == hashlib.sha256(first_bytes).hexdigest()
    assert flight.meta.duration_s == pytest.approx(SECONDS + 0.0005)
    entry = tmp_path / "cache" / f"{original_key(first_bytes)}.parquet"
    assert cache.read_flight(entry).meta.sha256 == flight.meta.sha256


# ----------------------------------------------------------------------------- non-PX4 topics

def test_no_position_lists_every_topic_in_the_file(tmp_path):
    rows = np.zeros(10, dtype=[("timestamp", "u8"), ("value", "f4")])
    rows["timestamp"] = np.arange(10) * 1000
    path = write_ulog(tmp_path / "other.ulg", [Topic("my_sensor", rows), Topic("wheel_odometry", rows)],
                      {"sys_name": "PX4"}, {})
    with pytest.raises(MissingDataError) as info:
        flightlab.load(path)
    assert str(info.value) == (f"{path}: no position data (vehicle_local_position); "
                               "topics found: my_sensor, wheel_odometry")


def _double_timestamp(data: bytes, topic: str) -> bytes:
    """The ULog bytes with ``topic``'s format declaring its timestamp a double (a damaged definition)."""
    old = f"{topic}:uint64_t timestamp;".encode()
    at = data.index(old)                  # the format message's payload starts here
    size = int.from_bytes(data[at - 3:at - 1], "little") - 2
    return (data[:at - 3] + size.to_bytes(2, "little") + data[at - 1:at]
            + f"{topic}:double timestamp;".encode() + data[at + len(old):])


def test_a_timestamp_field_that_is_not_an_integer_is_ignored(tmp_path):
    clean = write_flight(tmp_path / "clean.ulg", with_reference(flight_topics())).read_bytes()
    setpoint = tmp_path / "setpoint.ulg"
    setpoint.write_bytes(_double_timestamp(clean, "trajectory_setpoint"))
    flight = flightlab.load(setpoint)
    assert flight.meta.t0_us == START_US and flight.meta.duration_s == pytest.approx(SECONDS + 0.0005)
    assert ("trajectory_setpoint (instance 0): timestamp field of type float64, not integer microseconds: "
            "instance ignored") in flight.meta.warnings
    position = tmp_path / "position.ulg"
    position.write_bytes(_double_timestamp(clean, "vehicle_local_position"))
    with pytest.raises(MissingDataError, match="no position data"):
        flightlab.load(position)
