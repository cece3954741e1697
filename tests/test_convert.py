"""flightlab convert: ULog -> MCAP -> ULog keeps every topic and field; MCAP (px4_msgs) -> ULog; foxglove profile."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pandas as pd
import pytest
from mcap_ros2.decoder import DecoderFactory
from pyulog import ULog
from typer.testing import CliRunner

import flightlab
from flightlab.cli import app
from flightlab.convert import convert
from flightlab.convert.schema import formats_from_ros2msg, formats_from_ulog, ros2msg
from flightlab.frames import quaternion_to_euler, swap_enu_ned_quaternion
from flightlab.io.mcap.reader import scan_mcap
from flightlab.io.simlog import write_sim_mcap, write_sim_ulog
from flightlab.sim.runner import simulate

REAL_ULOGS = ["battery_brownout.ulg", "motor_failure.ulg", "quadrotor_local.ulg", "sample.ulg",
              "sample_appended_multiple.ulg", "sample_log_small.ulg", "sample_px4_events.ulg"]


def _columns(ulog: ULog) -> dict[tuple[str, int], dict[str, np.ndarray]]:
    """Every topic instance's fields; padding bytes (``_padding*``) carry nothing and are left out."""
    return {(d.name, d.multi_id): {k: v for k, v in d.data.items() if "_padding" not in k} for d in ulog.data_list}


def _same_flight(a, b) -> None:
    assert sorted(a.streams) == sorted(b.streams)
    for name in a.streams:
        pd.testing.assert_frame_equal(a.streams[name], b.streams[name], check_exact=True)
    pd.testing.assert_frame_equal(a.table(), b.table(), check_exact=True)
    assert replace(a.meta, source="", sha256="") == replace(b.meta, source="", sha256="")


def test_every_real_ulog_survives_a_round_trip(real_logs, tmp_path):
    assert sorted(p.name for p in (real_logs / "ulog").glob("*.ulg")) == REAL_ULOGS
    for name in REAL_ULOGS:
        source = real_logs / "ulog" / name
        there = convert(source, tmp_path / f"{name}.mcap")
        back = convert(tmp_path / f"{name}.mcap", tmp_path / name)
        assert there.skipped == [] and back.skipped == []
        original, copy = ULog(str(source)), ULog(str(tmp_path / name))
        before, after = _columns(original), _columns(copy)
        assert sorted(before) == sorted(after) and len(there.topics) == len(before)
        for key, fields in before.items():
            assert sorted(fields) == sorted(after[key]), key
            for field, values in fields.items():  # bit for bit, in the original order
                assert after[key][field].dtype == values.dtype and after[key][field].tobytes() == values.tobytes()
        assert copy.msg_info_dict == original.msg_info_dict
        assert copy.msg_info_multiple_dict == original.msg_info_multiple_dict
        assert copy.initial_parameters == original.initial_parameters
        assert copy.changed_parameters == original.changed_parameters
        assert copy._default_parameters == original._default_parameters
        assert [(d.timestamp, d.duration) for d in copy.dropouts] == [(d.timestamp, d.duration) for d in original.dropouts]
        assert [(m.timestamp, m.log_level, m.message) for m in copy.logged_messages] == \
            [(m.timestamp, m.log_level, m.message) for m in original.logged_messages]
        assert there.log_messages == len(original.logged_messages)
        _same_flight(flightlab.load(source), flightlab.load(tmp_path / name))
        # flightlab reads the MCAP itself into the same streams (all instances, by channel metadata)
        via_mcap = flightlab.load(tmp_path / f"{name}.mcap")
        for stream, frame in flightlab.load(source).streams.items():
            pd.testing.assert_frame_equal(via_mcap.streams[stream], frame, check_exact=True)


def test_schemas_are_valid_ros2_and_read_back_to_the_ulog_formats(real_logs, tmp_path):
    ulog = ULog(str(real_logs / "ulog" / "sample.ulg"))
    formats = formats_from_ulog(ulog.message_formats)
    for name in formats:  # every definition in the file, logged or not (transponder_report has ICAO_address)
        schema_name, text = ros2msg(name, formats)
        main, back = formats_from_ros2msg(schema_name, text)
        assert main == name and all(back[k] == formats[k] for k in back)
    _, text = ros2msg("transponder_report", formats)
    assert "uint32 icao_address  # ulog: ICAO_address" in text
    convert(real_logs / "ulog" / "sample.ulg", tmp_path / "s.mcap")
    content = scan_mcap(tmp_path / "s.mcap")
    factory = DecoderFactory()
    position = next(c for c in content.channels.values() if c.channel.topic == "/fmu/out/vehicle_local_position")
    message = factory.decoder_for("cdr", position.schema)(position.payloads[10])  # ROS 2's own CDR decoder
    data = next(d for d in ulog.data_list if d.name == "vehicle_local_position").data
    assert message.timestamp == data["timestamp"][10] and message.x == pytest.approx(float(data["x"][10]), abs=0)
    assert position.schema.name == "px4_msgs/msg/VehicleLocalPosition" and position.channel.metadata["multi_id"] == "0"
    assert content.metadata["parameters"]["MAV_TYPE"] == str(ulog.initial_parameters["MAV_TYPE"])
    assert content.metadata["info"]["sys_name"] == "PX4"


def test_foxglove_profile_poses_in_enu_flu(real_logs, tmp_path):
    source = real_logs / "ulog" / "sample_px4_events.ulg"
    result = convert(source, tmp_path / "f.mcap", profile="foxglove")
    assert {e.split(" ")[0] for e in result.extra} == {"/tf", "/flightlab/pose", "/flightlab/path", "/flightlab/reference_path"}
    content = scan_mcap(tmp_path / "f.mcap")
    by_topic = {c.channel.topic: c for c in content.channels.values()}
    factory = DecoderFactory()
    tf = by_topic["/tf"]
    decode = factory.decoder_for("cdr", tf.schema)
    flight = flightlab.load(source)
    position = flight.streams["position"]
    for k in (0, len(tf.payloads) // 2, len(tf.payloads) - 1):
        transform = decode(tf.payloads[k]).transforms[0]
        assert (transform.header.frame_id, transform.child_frame_id) == ("map", "base_link")
        t = (transform.header.stamp.sec * 1_000_000 + transform.header.stamp.nanosec // 1000 - flight.meta.t0_us) / 1e6
        row = position.iloc[int(np.argmin(np.abs(position["t"].to_numpy() - t)))]
        # ENU: x East = paper y, y North = paper x, z up = paper z
        v = transform.transform.translation
        assert (v.x, v.y, v.z) == pytest.approx((row["y"], row["x"], row["z"]), abs=1e-5)
        r = transform.transform.rotation
        roll, pitch, yaw = quaternion_to_euler(*swap_enu_ned_quaternion([r.w, r.x, r.y, r.z]))
        attitude = flight.streams["attitude"]
        near = attitude.iloc[max(int(np.searchsorted(attitude["t"].to_numpy(), t + 1e-9)) - 1, 0)]
        assert (roll, pitch, yaw) == pytest.approx((near["roll"], near["pitch"], near["yaw"]), abs=1e-5)
    path = factory.decoder_for("cdr", by_topic["/flightlab/path"].schema)(by_topic["/flightlab/path"].payloads[0])
    assert len(by_topic["/flightlab/path"].payloads) == 1 and len(path.poses) > 10
    assert path.header.frame_id == "map"


def test_known_attitudes_in_enu_flu():
    # level, nose North (NED identity) is yaw 90 deg in ENU; level, nose East is ENU identity
    np.testing.assert_allclose(np.abs(swap_enu_ned_quaternion([1.0, 0, 0, 0])), [np.sqrt(0.5), 0, 0, np.sqrt(0.5)], atol=1e-12)
    east = [np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)]
    np.testing.assert_allclose(np.abs(swap_enu_ned_quaternion(east)), [1.0, 0, 0, 0], atol=1e-12)


def test_px4_msgs_mcap_to_ulog_gives_the_same_flight(tmp_path):
    sim = simulate("pd", seed=2, wind="none")
    mcap_path, ulog_path = write_sim_mcap(sim, tmp_path / "run.mcap"), write_sim_ulog(sim, tmp_path / "run.ulg")
    result = convert(mcap_path, tmp_path / "back.ulg")
    assert result.skipped == [] and len(result.topics) == 11
    direct, back = flightlab.load(ulog_path), flightlab.load(tmp_path / "back.ulg")
    _same_flight(direct, back)
    assert back.meta.controller == "pd" and back.meta.info["flightlab_seed"] == 2


def test_channels_that_cannot_be_converted_are_listed(real_logs, tmp_path):
    result = CliRunner().invoke(app, ["convert", str(real_logs / "mcap" / "talker.mcap"), str(tmp_path / "t.ulg")])
    assert result.exit_code == 0, result.output
    assert "not converted: /topic: std_msgs/msg/String.data has type string" in result.output
    assert "10 log messages" in result.output  # /rosout records became ULog logging messages
    copy = ULog(str(tmp_path / "t.ulg"))
    assert len(copy.logged_messages) == 10 and copy.logged_messages[0].message.startswith("Publishing")


def test_convert_refuses_other_pairs(tmp_path):
    result = CliRunner().invoke(app, ["convert", "a.ulg", str(tmp_path / "b.csv")])
    assert result.exit_code == 2 and result.output.count("\n") == 1 and "cannot convert a.ulg to b.csv" in result.output
    result = CliRunner().invoke(app, ["convert", str(tmp_path / "missing.ulg"), str(tmp_path / "b.mcap")])
    assert result.exit_code == 2 and "missing.ulg" in result.output and "Traceback" not in result.output
