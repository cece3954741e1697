"""The MCAP reader and writer: real files of other writers, round trips, truncation, mappings."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer
from typer.testing import CliRunner

import flightlab
from flightlab.cli import app
from flightlab.errors import MissingDataError
from flightlab.frames import euler_to_quaternion
from flightlab.io.mcap.reader import decode_px4_channel, scan_mcap
from flightlab.io.mcap.writer import encode_mcap
from flightlab.io.px4 import canonical_topic
from flightlab.io.simlog import ulog_metadata, ulog_topics, write_sim_mcap, write_sim_ulog
from flightlab.sim.runner import simulate

EXAMPLES = Path(__file__).resolve().parent.parent / "docs" / "examples"
MAPPED = {"simple_protobuf_vec3.mcap": "vec3-points.toml", "simple-protobuf.mcap": "foxglove-pose.toml"}


@pytest.fixture(scope="module")
def sim_pair(tmp_path_factory):
    folder = tmp_path_factory.mktemp("mcap")
    result = simulate("bs-smc", seed=4)
    return result, write_sim_mcap(result, folder / "run.mcap"), write_sim_ulog(result, folder / "run.ulg")


def test_every_real_mcap_opens_or_says_why(real_logs):
    files = sorted((real_logs / "mcap").glob("*.mcap"))
    assert len(files) == 12
    for path in files:
        if path.name in MAPPED:
            continue
        with pytest.raises(MissingDataError) as info:
            flightlab.load(path)
        message = str(info.value)
        assert message.startswith(f"{path}: holds no flight data flightlab can use") and "\n" not in message
        with path.open("rb") as fh:
            for channel in make_reader(fh).get_summary().channels.values():
                assert channel.topic in message
        result = CliRunner().invoke(app, ["info", str(path)])
        assert result.exit_code == 2 and "Traceback" not in result.output


def test_real_protobuf_files_with_a_mapping(real_logs):
    points = flightlab.load(real_logs / "mcap" / "simple_protobuf_vec3.mcap", EXAMPLES / MAPPED["simple_protobuf_vec3.mcap"])
    pos = points.streams["position"]
    # Vec3 (x, y, z) = (1, 2, 3), (4, 5, 6), ... in ENU: North = y, East = x, up = z
    np.testing.assert_allclose(pos[["x", "y", "z"]].to_numpy()[:2], [[2, 1, 3], [5, 4, 6]])
    assert points.meta.controller == "mocap" and points.meta.duration_s == pytest.approx(0.4)
    pose = flightlab.load(real_logs / "mcap" / "simple-protobuf.mcap", EXAMPLES / MAPPED["simple-protobuf.mcap"])
    att = pose.streams["attitude"]
    # identity ENU/FLU orientation = facing East, level: yaw 90 deg in NED/FRD
    np.testing.assert_allclose(att[["roll", "pitch", "yaw"]].to_numpy()[0], [0, 0, np.pi / 2], atol=1e-12)


def test_undecodable_channel_is_skipped(real_logs, sim_pair, tmp_path):
    """A PX4-named channel whose schema is raw .srv text (rosbag2 service events) is skipped."""
    result, _, _ = sim_pair
    with (real_logs / "mcap" / "bag_with_topics_and_service_events.mcap").open("rb") as fh:
        summary = make_reader(fh).get_summary()
    bad = next(s for s in summary.schemas.values() if s.name.endswith("_Event"))
    data = encode_mcap(ulog_topics(result), *ulog_metadata(result))
    path = tmp_path / "mixed.mcap"
    with path.open("wb") as out:
        writer = Writer(out)
        writer.start(profile="ros2")
        content = scan_mcap_bytes(data, tmp_path)
        ids = {}
        for c in content.channels.values():
            sid = writer.register_schema(c.schema.name, "ros2msg", c.schema.data)
            ids[c.channel.id] = writer.register_channel(c.channel.topic, "cdr", sid)
        bad_id = writer.register_channel("/fmu/out/vehicle_status_v1",
                                         "cdr", writer.register_schema(bad.name, bad.encoding, bad.data))
        for c in content.channels.values():
            if c.channel.topic.endswith("vehicle_status"):
                continue
            for payload, t in zip(c.payloads, c.log_times):
                writer.add_message(ids[c.channel.id], log_time=t, publish_time=t, data=payload)
        writer.add_message(bad_id, log_time=0, publish_time=0, data=b"\x00\x01\x00\x00junk")
        writer.finish()
    flight = flightlab.load(path)
    assert any(w.startswith("channel /fmu/out/vehicle_status_v1: skipped") for w in flight.meta.warnings)
    assert "status" not in flight.streams and flight.meta.duration_s == pytest.approx(73.0)


def scan_mcap_bytes(data: bytes, folder: Path):
    path = folder / "source.mcap"
    path.write_bytes(data)
    return scan_mcap(path)


def test_versioned_and_namespaced_topic_names():
    assert canonical_topic("/fmu/out/vehicle_local_position_v1") == "vehicle_local_position"
    assert canonical_topic("/fmu/out/vehicle_odometry") == "vehicle_odometry"
    assert canonical_topic("/flightlab/true_state") == "flightlab_true_state"


def test_mcap_round_trip_equals_ulog(sim_pair):
    result, mcap_path, ulog_path = sim_pair
    via_mcap, via_ulog = flightlab.load(mcap_path), flightlab.load(ulog_path)
    assert sorted(via_mcap.streams) == sorted(via_ulog.streams)
    pd.testing.assert_frame_equal(via_mcap.table(), via_ulog.table())
    assert via_mcap.meta.controller == "bs-smc" and via_mcap.meta.info["flightlab_seed"] == 4
    assert via_mcap.meta.warnings == via_ulog.meta.warnings == []
    np.testing.assert_array_equal(via_mcap.table()["x"].to_numpy(), result.seen[:, 0])


def test_numpy_path_equals_generic_decoder(sim_pair):
    content = scan_mcap(sim_pair[1])
    for data in content.channels.values():
        fast, generic = decode_px4_channel(data, fast=True), decode_px4_channel(data, fast=False)
        assert fast.keys() == generic.keys()
        for key in fast:
            np.testing.assert_array_equal(fast[key], generic[key].astype(fast[key].dtype), err_msg=key)


@pytest.mark.parametrize("fraction", np.linspace(0.05, 0.95, 10).round(2))
def test_truncated_file_keeps_complete_chunks(sim_pair, tmp_path, fraction):
    _, mcap_path, _ = sim_pair
    data = mcap_path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * fraction)])
    full = flightlab.load(mcap_path).streams["position"]
    flight = flightlab.load(cut)  # never raises
    warning = next(w for w in flight.meta.warnings if w.startswith("file is truncated"))
    assert f"of {int(len(data) * fraction)}" in warning and "bytes after the last complete record are lost" in warning
    pos = flight.streams["position"]
    assert 0.5 * fraction < len(pos) / len(full) <= fraction + 0.02  # what the complete chunks held
    pd.testing.assert_frame_equal(pos, full.iloc[: len(pos)])


def test_json_mapping_in_enu(tmp_path):
    """A JSON mocap channel in ENU maps to the paper frame (x North, y East, z up)."""
    t = np.arange(200) * 0.02
    north, east, up = np.sin(t), 2 * np.cos(t), 1 + 0.1 * t
    yaw_ned = 0.3 * np.sin(t)
    # the same attitude in ENU/FLU: heading measured from East, counter-clockwise
    q_enu = euler_to_quaternion(0.0, 0.0, np.pi / 2 - yaw_ned)
    path = tmp_path / "mocap.mcap"
    with path.open("wb") as out:
        writer = Writer(out)
        writer.start()
        schema = writer.register_schema("Pose", "jsonschema", b"{}")
        channel = writer.register_channel("/mocap/pose", "json", schema)
        for k in range(len(t)):
            msg = {"stamp": {"sec": int(t[k]), "nanosec": int(round((t[k] % 1) * 1e9))},
                   "p": {"x": east[k], "y": north[k], "z": up[k]},
                   "q": {"w": q_enu[k, 0], "x": q_enu[k, 1], "y": q_enu[k, 2], "z": q_enu[k, 3]}}
            writer.add_message(channel, log_time=k, publish_time=k, data=json.dumps(msg).encode())
        writer.finish()
    mapping = tmp_path / "map.toml"
    mapping.write_text('frame = "enu"\ncontroller = "mocap"\n'
                       '[position]\ntopic = "/mocap/pose"\ntime = "stamp"\nx = "p.x"\ny = "p.y"\nz = "p.z"\n'
                       '[attitude]\ntopic = "/mocap/pose"\ntime = "stamp"\n'
                       'qw = "q.w"\nqx = "q.x"\nqy = "q.y"\nqz = "q.z"\n')
    flight = flightlab.load(path, mapping)
    pos, att = flight.streams["position"], flight.streams["attitude"]
    np.testing.assert_allclose(pos["t"], t, atol=1e-6)
    np.testing.assert_allclose(pos[["x", "y", "z"]].to_numpy(), np.column_stack([north, east, up]), atol=1e-12)
    np.testing.assert_allclose(att["yaw"], yaw_ned, atol=1e-9)
    np.testing.assert_allclose(att[["roll", "pitch"]].to_numpy(), 0.0, atol=1e-9)


def test_simulate_writes_mcap(tmp_path):
    result = CliRunner().invoke(app, ["simulate", "-c", "pd", "--runs", "1", "--format", "mcap", "-o", str(tmp_path)])
    assert result.exit_code == 0, result.output
    flight = flightlab.load(tmp_path / "pd_paper-calibrated_run00.mcap")
    assert flight.meta.format == "mcap" and flight.meta.controller == "pd"
    export = CliRunner().invoke(app, ["export", str(tmp_path / "pd_paper-calibrated_run00.mcap"), "--to", "csv",
                                      "-o", str(tmp_path / "t.csv")])
    assert export.exit_code == 0 and len(pd.read_csv(tmp_path / "t.csv")) == 7301


def test_a_calibration_log_in_mcap_carries_every_topic_of_its_ulog(tmp_path):
    """simulate --sensors --format mcap: the raw sensors and the estimator's innovations get their
    px4_msgs channels, each message equal to the ULog's sample."""
    from flightlab.io.ulog.topics import read_topics
    from flightlab.sim.runner import fly_run, prepare_run

    result = fly_run("pd", None, prepare_run(campaign="paper-outdoor", seed=1), keep_sensors=True)
    content = scan_mcap(write_sim_mcap(result, tmp_path / "s.mcap"))
    checked = {"estimator_innovations": ("gps_hpos[0]", "gps_hvel[1]", "gps_vvel", "baro_vpos"),
               "estimator_innovation_variances": ("gps_hpos[1]", "baro_vpos"),
               "sensor_combined": ("gyro_rad[1]", "accelerometer_m_s2[2]", "gyro_integral_dt"),
               "vehicle_air_data": ("baro_alt_meter",), "vehicle_gps_position": ("latitude_deg", "vel_d_m_s", "fix_type"),
               "vehicle_land_detected": ("landed", "ground_contact")}
    raw = read_topics(write_sim_ulog(result, tmp_path / "s.ulg"), list(checked))
    by_topic = {canonical_topic(c.channel.topic): c for c in content.channels.values()}
    for topic, fields in checked.items():
        decoded = decode_px4_channel(by_topic[topic], fast=True)
        for field in fields:
            np.testing.assert_array_equal(decoded[field], raw.table(topic)[field], err_msg=f"{topic}.{field}")
        assert np.any(np.asarray(raw.table(topic)[fields[0]]) != 0), topic   # a field that exists, not zero-filled
    assert by_topic["estimator_innovation_variances"].schema.name == "px4_msgs/msg/EstimatorInnovations"
