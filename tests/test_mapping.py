"""Channel mappings: key checking, angle units, Euler angles in ENU, the reference hold limit,
the shipped examples, per-folder mappings and mapped non-PX4 folders through analyse and report."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from mcap.writer import Writer
from mcap_ros2.writer import Writer as Ros2Writer
from typer.testing import CliRunner

import flightlab
from flightlab.cli import app
from flightlab.convert.ros_messages import SEPARATOR, _BASE
from flightlab.errors import ConfigError
from flightlab.frames import euler_to_quaternion

EXAMPLES = Path(__file__).resolve().parent.parent / "docs" / "examples"
T = np.arange(0, 20, 0.02)
NORTH, EAST, UP = np.sin(0.3 * T), 2 * np.cos(0.3 * T), 1 + 0.05 * T
ROLL, PITCH, YAW_ENU = 0.2 * np.sin(T), -0.15 * np.cos(0.7 * T), 0.5 + 2.5 * np.sin(0.2 * T)


def _json_mcap(path: Path, channels: dict[str, list[tuple[float, dict]]]) -> Path:
    with path.open("wb") as out:
        writer = Writer(out)
        writer.start()
        schema = writer.register_schema("Sample", "jsonschema", b"{}")
        for topic, messages in channels.items():
            channel = writer.register_channel(topic, "json", schema)
            for t, msg in messages:
                ns = int(round(t * 1e9))
                writer.add_message(channel, log_time=ns, publish_time=ns, data=json.dumps(msg).encode())
        writer.finish()
    return path


def _mocap(path: Path, unit: str = "deg", reference_every: int = 150, east_offset: float = 0.0,
           east: np.ndarray = EAST) -> Path:
    """Mocap rigid-body poses (ENU, Euler angles in ``unit``) and targets every ``reference_every`` samples."""
    scale = 180 / np.pi if unit == "deg" else 1.0
    body = [(t, {"t": t, "x": east[k] + east_offset, "y": NORTH[k], "z": UP[k], "roll": ROLL[k] * scale,
                 "pitch": PITCH[k] * scale, "yaw": YAW_ENU[k] * scale}) for k, t in enumerate(T)]
    targets = [(T[k], {"t": T[k], "x": east[k], "y": NORTH[k], "z": UP[k], "yaw": 90.0})
               for k in range(0, len(T), reference_every)]
    return _json_mcap(path, {"/mocap/rigid_body": body, "/planner/target": targets})


def _mapping(tmp_path: Path, text: str, name: str = "map.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


POSITION = '[position]\ntopic = "/mocap/rigid_body"\ntime = "t"\nx = "x"\ny = "y"\nz = "z"\n'


@pytest.mark.parametrize("text, message", [
    ('contoller = "x"\n' + POSITION, "unknown key 'contoller' in the mapping (did you mean 'controller'?)"),
    (POSITION + 'tme = "t"\n', "unknown key 'tme' in [position] (did you mean 'time'?)"),
    (POSITION + '[attitude]\ntopic = "a"\nroll = "r"\npitch = "p"\nyaw = "y"\nangle_units = "deg"\n',
     "unknown key 'angle_units' in [attitude] (did you mean 'angle_unit'?)"),
    (POSITION + '[reference]\ntopic = "a"\nx = "x"\ny = "y"\nz = "z"\nhold = 3\n',
     "unknown key 'hold' in [reference] (did you mean 'hold_s'?)"),
    ('angle_unit = "degrees"\n' + POSITION, "the mapping's angle_unit = 'degrees': must be one of rad, deg"),
    (POSITION + '[reference]\ntopic = "a"\nx = "x"\ny = "y"\nz = "z"\nhold_s = 0\n',
     "[reference] hold_s = 0: must be a positive number of seconds"),
])
def test_bad_keys_and_values_are_one_line_errors(tmp_path, text, message):
    log = _mocap(tmp_path / "m.mcap")
    mapping = _mapping(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        flightlab.load(log, mapping)
    assert str(info.value) == f"{mapping}: {message}"
    result = CliRunner().invoke(app, ["info", str(log), "--mapping", str(mapping)])
    assert result.exit_code == 2 and result.output.strip().endswith(message) and result.output.count("\n") == 1


def test_degrees_give_the_same_angles_as_radians(tmp_path):
    base = 'frame = "enu"\n' + POSITION + ('[attitude]\ntopic = "/mocap/rigid_body"\ntime = "t"\n'
                                          'roll = "roll"\npitch = "pitch"\nyaw = "yaw"\n')
    degrees = flightlab.load(_mocap(tmp_path / "deg.mcap", "deg"), _mapping(tmp_path, 'angle_unit = "deg"\n' + base, "d.toml"))
    radians = flightlab.load(_mocap(tmp_path / "rad.mcap", "rad"), _mapping(tmp_path, base, "r.toml"))
    a, b = degrees.streams["attitude"], radians.streams["attitude"]
    np.testing.assert_allclose(a[["roll", "pitch", "yaw"]].to_numpy(), b[["roll", "pitch", "yaw"]].to_numpy(), atol=1e-12)
    # and the values are right: ENU/FLU (roll, pitch, yaw) -> PX4 (roll, -pitch, 90 deg - yaw)
    np.testing.assert_allclose(a["roll"], ROLL, atol=1e-9)
    np.testing.assert_allclose(a["pitch"], -PITCH, atol=1e-9)
    np.testing.assert_allclose(np.angle(np.exp(1j * (a["yaw"] - (np.pi / 2 - YAW_ENU)))), 0, atol=1e-9)


def test_euler_in_enu_matches_the_quaternion_path(tmp_path):
    rng = np.random.default_rng(3)
    n = 300
    roll, pitch, yaw = rng.uniform(-1.2, 1.2, n), rng.uniform(-1.2, 1.2, n), rng.uniform(-3.1, 3.1, n)
    q = euler_to_quaternion(roll, pitch, yaw)  # an ENU/FLU attitude and its ZYX Euler angles
    messages = [(0.01 * k, {"t": 0.01 * k, "x": 0.0, "y": 0.0, "z": 1.0, "roll": roll[k], "pitch": pitch[k],
                            "yaw": yaw[k], "qw": q[k, 0], "qx": q[k, 1], "qy": q[k, 2], "qz": q[k, 3]})
                for k in range(n)]
    log = _json_mcap(tmp_path / "enu.mcap", {"/mocap/rigid_body": messages})
    head = 'frame = "enu"\n' + POSITION + '[attitude]\ntopic = "/mocap/rigid_body"\ntime = "t"\n'
    by_euler = flightlab.load(log, _mapping(tmp_path, head + 'roll = "roll"\npitch = "pitch"\nyaw = "yaw"\n', "e.toml"))
    by_quat = flightlab.load(log, _mapping(tmp_path, head + 'qw = "qw"\nqx = "qx"\nqy = "qy"\nqz = "qz"\n', "q.toml"))
    e, r = by_euler.streams["attitude"], by_quat.streams["attitude"]
    np.testing.assert_allclose(e[["roll", "pitch"]].to_numpy(), r[["roll", "pitch"]].to_numpy(), atol=1e-9)
    np.testing.assert_allclose(np.angle(np.exp(1j * (e["yaw"] - r["yaw"]))), 0, atol=1e-9)


@pytest.mark.parametrize("enu_deg, px4_deg", [
    ((0, 0, 0), (0, 0, 90)),        # nose East, level
    ((0, 0, 90), (0, 0, 0)),        # nose North
    ((5, 10, 30), (5, -10, 60)),    # FLU pitch up is nose down; right wing down is roll + in both
])
def test_known_enu_euler_angles(tmp_path, enu_deg, px4_deg):
    r, p, y = enu_deg
    log = _json_mcap(tmp_path / "one.mcap", {"/mocap/rigid_body": [
        (t, {"t": t, "x": 0, "y": 0, "z": 1, "roll": r, "pitch": p, "yaw": y}) for t in (0.0, 0.1)]})
    mapping = _mapping(tmp_path, 'frame = "enu"\nangle_unit = "deg"\n' + POSITION +
                       '[attitude]\ntopic = "/mocap/rigid_body"\ntime = "t"\nroll = "roll"\npitch = "pitch"\nyaw = "yaw"\n')
    att = flightlab.load(log, mapping).streams["attitude"]
    np.testing.assert_allclose(np.degrees(att[["roll", "pitch", "yaw"]].to_numpy()[0]), px4_deg, atol=1e-9)


def test_reference_hold_limit(tmp_path):
    log = _mocap(tmp_path / "m.mcap", reference_every=150)  # a target every 3 s
    reference = '[reference]\ntopic = "/planner/target"\ntime = "t"\nx = "x"\ny = "y"\nz = "z"\n'
    short = flightlab.load(log, _mapping(tmp_path, POSITION + reference, "a.toml"))
    held = flightlab.load(log, _mapping(tmp_path, POSITION + reference + "hold_s = 5.0\n", "b.toml"))
    assert short.meta.reference_segments == [] and short.meta.reference_hold_s == 1.0
    assert held.meta.reference_segments == [(0.0, 18.0)] and held.meta.reference_hold_s == 5.0
    assert np.isnan(short.table()["x_ref"]).mean() > 0.6
    assert not np.isnan(held.table()["x_ref"]).any()


def _ros2_mcap(path: Path, datatype: str, definition: str, topics: dict[str, list[tuple[float, dict]]]) -> Path:
    with path.open("wb") as out:
        writer = Ros2Writer(out)
        schema = writer.register_msgdef(datatype, definition)
        for topic, messages in topics.items():
            for t, msg in messages:
                ns = int(round(t * 1e9))
                writer.write_message(topic, schema, msg, log_time=ns, publish_time=ns)
        writer.finish()
    return path


def _definition(own: str, *used: str) -> str:
    extra = {"geometry_msgs/PoseWithCovariance": "geometry_msgs/Pose pose\nfloat64[36] covariance\n",
             "geometry_msgs/TwistWithCovariance": "geometry_msgs/Twist twist\nfloat64[36] covariance\n",
             "geometry_msgs/Twist": "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular\n"}
    return own + "".join(f"{SEPARATOR}\nMSG: {d}\n{(_BASE | extra)[d]}" for d in used)


def _stamp(t: float) -> dict:
    return {"sec": int(t), "nanosec": int(round((t % 1) * 1e9))}


def _pose(k: int) -> dict:
    q = euler_to_quaternion(ROLL[k], PITCH[k], YAW_ENU[k])
    return {"position": {"x": EAST[k], "y": NORTH[k], "z": UP[k]},
            "orientation": {"w": q[0], "x": q[1], "y": q[2], "z": q[3]}}


def _check_pose(flight) -> None:
    pos, att = flight.streams["position"], flight.streams["attitude"]
    np.testing.assert_allclose(pos["t"], T, atol=1e-6)
    np.testing.assert_allclose(pos[["x", "y", "z"]].to_numpy(), np.column_stack([NORTH, EAST, UP]), atol=1e-12)
    np.testing.assert_allclose(att["roll"], ROLL, atol=1e-9)
    np.testing.assert_allclose(att["pitch"], -PITCH, atol=1e-9)
    assert flight.meta.is_quadrotor == (flight.meta.parameters.get("MAV_TYPE") == 2)


def test_example_nav_odometry(tmp_path):
    definition = _definition("std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\n"
                             "geometry_msgs/TwistWithCovariance twist\n", "std_msgs/Header", "builtin_interfaces/Time",
                             "geometry_msgs/PoseWithCovariance", "geometry_msgs/Pose", "geometry_msgs/Point",
                             "geometry_msgs/Quaternion", "geometry_msgs/TwistWithCovariance", "geometry_msgs/Twist",
                             "geometry_msgs/Vector3")
    zero = {"x": 0.0, "y": 0.0, "z": 0.0}
    messages = [(t, {"header": {"stamp": _stamp(t), "frame_id": "odom"}, "child_frame_id": "base_link",
                     "pose": {"pose": _pose(k), "covariance": [0.0] * 36},
                     "twist": {"twist": {"linear": zero, "angular": zero}, "covariance": [0.0] * 36}})
                for k, t in enumerate(T)]
    log = _ros2_mcap(tmp_path / "odom.mcap", "nav_msgs/msg/Odometry", definition, {"/odom": messages})
    flight = flightlab.load(log, EXAMPLES / "nav-odometry.toml")
    _check_pose(flight)
    assert flight.meta.is_quadrotor


def test_example_pose_stamped_with_a_setpoint(tmp_path):
    definition = _definition(_BASE["geometry_msgs/PoseStamped"], "std_msgs/Header", "builtin_interfaces/Time",
                             "geometry_msgs/Pose", "geometry_msgs/Point", "geometry_msgs/Quaternion")
    poses = [(t, {"header": {"stamp": _stamp(t), "frame_id": "map"}, "pose": _pose(k)}) for k, t in enumerate(T)]
    targets = [(T[k], {"header": {"stamp": _stamp(T[k]), "frame_id": "map"}, "pose": _pose(k)})
               for k in range(0, len(T), 400)]  # every 8 s: held by hold_s = 10
    log = _ros2_mcap(tmp_path / "pose.mcap", "geometry_msgs/msg/PoseStamped", definition,
                     {"/vehicle/pose": poses, "/vehicle/setpoint": targets})
    flight = flightlab.load(log, EXAMPLES / "pose-stamped.toml")
    _check_pose(flight)
    assert flight.meta.reference_segments == [(0.0, 16.0)]
    np.testing.assert_allclose(flight.streams["reference"]["x_ref"], NORTH[::400], atol=1e-12)


def test_example_foxglove_pose_in_frame_ros2(tmp_path):
    definition = _definition("builtin_interfaces/Time timestamp\nstring frame_id\ngeometry_msgs/Pose pose\n",
                             "builtin_interfaces/Time", "geometry_msgs/Pose", "geometry_msgs/Point",
                             "geometry_msgs/Quaternion")
    messages = [(t, {"timestamp": _stamp(t), "frame_id": "map", "pose": _pose(k)}) for k, t in enumerate(T)]
    log = _ros2_mcap(tmp_path / "fox.mcap", "foxglove_msgs/msg/PoseInFrame", definition, {"pose": messages})
    _check_pose(flightlab.load(log, EXAMPLES / "foxglove-pose.toml"))


def test_example_mocap_euler_degrees(tmp_path):
    flight = flightlab.load(_mocap(tmp_path / "m.mcap"), EXAMPLES / "mocap-euler-deg.toml")
    _check_pose(flight)
    assert flight.meta.controller == "mocap" and flight.meta.reference_segments == [(0.0, 18.0)]
    np.testing.assert_allclose(flight.streams["reference"]["yaw_ref"], 0.0, atol=1e-12)  # 90 deg ENU = North


def test_folder_mapping_through_analyse_and_report(tmp_path):
    folder = tmp_path / "mocap_flights"
    folder.mkdir()
    mapping = folder / "flightlab-mapping.toml"
    mapping.write_text((EXAMPLES / "mocap-euler-deg.toml").read_text())
    for run in range(3):
        _mocap(folder / f"run{run}.mcap", reference_every=1, east_offset=0.05 * (run + 1), east=np.ones_like(T))
    _json_mcap(folder / "no_reference.mcap", {"/mocap/rigid_body": [
        (t, {"t": t, "x": 0, "y": 0, "z": 1, "roll": 0, "pitch": 0, "yaw": 0}) for t in T[:100]]})
    info = CliRunner().invoke(app, ["info", str(folder / "run0.mcap")])
    assert info.exit_code == 0 and f"mapping      {mapping}" in info.output
    result = CliRunner().invoke(app, ["analyse", str(folder), "--no-cache", "--jobs", "1"])
    assert result.exit_code == 0, result.output
    assert f"mapping: {mapping} (3 runs)" in result.output
    assert "skipped no_reference.mcap: " in result.output
    as_json = json.loads(CliRunner().invoke(app, ["analyse", str(folder), "--format", "json", "--jobs", "1"]).output)
    runs = {r["file"]: r for r in as_json["runs"]}
    assert sorted(runs) == ["run0.mcap", "run1.mcap", "run2.mcap"]
    assert {r["group"] for r in runs.values()} == {"mocap"} and {r["mapping"] for r in runs.values()} == {str(mapping)}
    # hovering 0.05 (run + 1) m East of the target: the paper's IAE y is that error summed at 100 Hz
    # over the reference segment 0-19.98 s (1999 grid points)
    for run in range(3):
        assert runs[f"run{run}.mcap"]["iae_paper_y"] == pytest.approx(0.05 * (run + 1) * 1999, rel=1e-9)
    report = tmp_path / "r.html"
    result = CliRunner().invoke(app, ["report", str(folder), "-o", str(report), "--no-cache", "--jobs", "1"])
    assert result.exit_code == 0, result.output
    html = report.read_text()
    assert f"MCAP channel mappings: {mapping}" in html and "run2.mcap" in html and "no_reference.mcap" in html
    # an explicit --mapping wins over the folder's
    other = _mapping(tmp_path, POSITION.replace("/mocap/rigid_body", "/nowhere"), "other.toml")
    result = CliRunner().invoke(app, ["analyse", str(folder), "--mapping", str(other), "--no-cache", "--jobs", "1"])
    assert "no log could be analysed" in result.output and "'/nowhere' is not in the file" in result.output


def test_replay_and_export_take_a_mapping(tmp_path):
    log = _mocap(tmp_path / "m.mcap")
    out = tmp_path / "m.csv"
    result = CliRunner().invoke(app, ["export", str(log), "--mapping", str(EXAMPLES / "mocap-euler-deg.toml"), "-o", str(out)])
    assert result.exit_code == 0, result.output
    assert "x_ref" in out.read_text().splitlines()[0]
    result = CliRunner().invoke(app, ["replay", str(log), "--mapping", str(EXAMPLES / "mocap-euler-deg.toml")])
    assert result.exit_code == 0, result.output
    assert result.output.startswith(f"mapping: {EXAMPLES / 'mocap-euler-deg.toml'}\nlog flown by mocap")
    assert "no motor PWM in the log to compare with" in result.output
