"""flightlab calibrate on real PX4 logs: segments, quantities, unsupported ones, the campaign it writes."""
from __future__ import annotations

import tomllib

import numpy as np
import pytest
from typer.testing import CliRunner

from flightlab.calibrate.identify import best_per_key, calibrate_log
from flightlab.calibrate.write import campaign_text
from flightlab.campaign.build import run_setup
from flightlab.campaign.draw import draw_conditions
from flightlab.campaign.spec import load_campaign, parse_campaign
from flightlab.cli import app
from flightlab.errors import ConfigError
from flightlab.vehicle import Vehicle


@pytest.fixture(scope="module")
def quadrotor(real_logs):
    return calibrate_log(real_logs / "ulog" / "quadrotor_local.ulg")


def test_segments_rest_hover_manoeuvre(quadrotor):
    kinds = [s.kind for s in quadrotor.segments]
    assert kinds[0] == "rest-armed" and "hover" in kinds and "manoeuvre" in kinds
    assert all(a.end <= b.start + 1e-9 for a, b in zip(quadrotor.segments, quadrotor.segments[1:]))


def test_quantities_have_intervals_around_them_and_name_their_segment(quadrotor):
    by = {q.name: q for q in quadrotor.quantities}
    gyro = by["gyro noise density"]
    assert gyro.ci[0] < gyro.value < gyro.ci[1] and gyro.bound == "<="  # motors idling
    assert "rest-armed" in gyro.source and "sensor_combined" in gyro.source
    # a 550 mm-class quad idling: well above the MPU-6000 datasheet, below a vibrating flight's 1e-2
    assert 8.7e-5 < gyro.value < 1e-3
    assert 0.1 < by["hover thrust"].value < 0.6
    assert not quadrotor.simulated


def test_unsupported_quantities_are_named_with_their_key(quadrotor):
    gps = [u for u in quadrotor.unsupported if u.key == "gps.jitter"]
    assert gps and "not fused" in gps[0].reason


def test_older_topic_names_count(real_logs):
    old = calibrate_log(real_logs / "ulog" / "motor_failure.ulg")
    names = {q.name: q for q in old.quantities}
    assert "ekf2_innovations" in names["GPS position noise (innovation RMS)"].source
    assert "wind_estimate" in names["mean wind speed"].source
    assert 0.0 < names["GPS delay"].value < 0.4
    vertical = names["GPS vertical position noise (innovation RMS)"]
    assert vertical.key == "gps.jitter_down" and vertical.bound == "<=" and 0.1 < vertical.value < 0.2


def test_sitl_log_is_labelled_simulated_and_does_not_count_beside_a_real_one(real_logs, quadrotor):
    sitl = calibrate_log(real_logs / "ulog" / "sample_px4_events.ulg")
    assert sitl.simulated
    # the SITL log's GPS delay would be the only one; beside a real log it is left out
    assert "gps.delay" in best_per_key([sitl]) and "gps.delay" not in best_per_key([sitl, quadrotor])


def test_written_campaign_is_accepted_and_sets_the_plant(quadrotor, tmp_path):
    text = campaign_text([quadrotor], "quad")
    campaign = parse_campaign(tomllib.loads(text), "quad.toml")
    assert campaign.sections["imu"]["gyro_density"] == pytest.approx(
        next(q.value for q in quadrotor.quantities if q.key == "imu.gyro_density"), rel=1e-5)
    assert campaign.sections["vehicle"]["mass_ratio"] == pytest.approx(
        next(q.value for q in quadrotor.quantities if q.key == "vehicle.mass_ratio"), rel=1e-5)
    assert "# calibrated: gyro noise density" in text and "rest-armed" in text
    assert "# default kept, gps.jitter" in text
    path = tmp_path / "quad.toml"
    path.write_text(text)
    conditions = draw_conditions(load_campaign(path), 0, 73.0)
    setup = run_setup(conditions, Vehicle())
    assert setup.plant.motor_tau == Vehicle().motor_tau  # the rotational model fits too poorly to be written
    assert "# default kept, vehicle.motor_tau (motor time constant: the rotational model explains too little" in text
    assert setup.sensors.gyro_density == pytest.approx(campaign.sections["imu"]["gyro_density"])


def test_cli_writes_campaign_and_says_what_is_unsupported(real_logs, tmp_path):
    out = tmp_path / "cal.toml"
    result = CliRunner().invoke(app, ["calibrate", str(real_logs / "ulog" / "sample_log_small.ulg"), "-o", str(out)])
    assert result.exit_code == 0, result.output
    assert "not supported: hover thrust: no hover segment; vehicle.mass_ratio left at its default" in result.output
    assert load_campaign(out).name == "cal"


PAPER_CALIBRATED_LOGS = ("battery_brownout.ulg", "quadrotor_local.ulg", "motor_failure.ulg", "sample_log_small.ulg",
                         "sample_appended_multiple.ulg")
"""The five real logs with the topics, in the order the shipped ``paper-calibrated`` preset names them."""


def test_the_shipped_paper_calibrated_preset_is_what_calibrate_writes_from_the_real_logs(real_logs, tmp_path):
    from importlib import resources

    out = tmp_path / "paper-calibrated.toml"
    args = ["calibrate", *(str(real_logs / "ulog" / n) for n in PAPER_CALIBRATED_LOGS), "--only", "imu", "--only",
            "baro", "--only", "gps", "-o", str(out)]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    shipped = resources.files("flightlab.campaign").joinpath("presets/paper-calibrated.toml").read_text()
    assert out.read_text() == shipped
    written, base = tomllib.loads(shipped), load_campaign("paper-outdoor")
    assert written["baro"]["noise"] == pytest.approx(0.594, abs=1e-3) and written["gps"]["delay"] == 0.06
    for kept in ("wind", "gusts", "battery", "vehicle", "mag", "takeoff"):    # the vehicle and weather stay the paper's
        assert load_campaign("paper-calibrated").sections[kept] == base.sections[kept]


def test_only_refuses_a_section_it_cannot_calibrate(real_logs, tmp_path):
    result = CliRunner().invoke(app, ["calibrate", str(real_logs / "ulog" / "sample_log_small.ulg"), "--only", "mag",
                                      "-o", str(tmp_path / "o.toml")])
    assert result.exit_code == 2 and "--only mag: not a calibrated section" in result.output
    assert not (tmp_path / "o.toml").exists()


def test_cli_refuses_a_non_ulog_in_one_line(tmp_path):
    bad = tmp_path / "x.ulg"
    bad.write_bytes(b"not a log")
    result = CliRunner().invoke(app, ["calibrate", str(bad), "-o", str(tmp_path / "o.toml")])
    assert result.exit_code == 2
    assert "x.ulg" in result.output and "Traceback" not in result.output
    assert not np.any([p.name == "o.toml" for p in tmp_path.iterdir()])


def test_validate_leaves_the_log_out_and_compares_sim_with_real(real_logs, tmp_path):
    logs = [str(real_logs / "ulog" / name) for name in ("quadrotor_local.ulg", "battery_brownout.ulg")]
    page = tmp_path / "validation.html"
    result = CliRunner().invoke(app, ["calibrate", *logs, "--validate", logs[1], "-o", str(tmp_path / "v.toml"),
                                      "--report", str(page), "--static"])
    assert result.exit_code == 0, result.output
    report = result.output.split("validation on ")[1]
    assert report.startswith(logs[1]) and "calibrated from quadrotor_local.ulg;" in report
    rows = {line.split("[")[0].strip(): line.split() for line in report.splitlines() if "[" in line and "]" in line}
    for name in ("position error std x", "thrust mean", "roll rate power 1-10 Hz", "roll tracking error std",
                 "pitch tracking error std"):
        real, sim, ratio = (float(v) for v in rows[name][-3:])
        assert real > 0 and sim > 0 and ratio == pytest.approx(sim / real, rel=0.02)
    # the campaign from quadrotor_local (hover thrust 0.26) flies lighter than battery_brownout (0.51)
    assert float(rows["thrust mean"][-1]) < 0.8
    # the page: the same table, with the goal's verdict per row, and the two flights drawn (static: no script)
    html = page.read_text()
    assert f"wrote {page}" in result.output and "<script" not in html
    table = html.split("<table id='validation-statistics'>")[1].split("</table>")[0]
    for name, values in rows.items():
        real, sim, ratio = values[-3:]
        cells = table.split(f"<td>{name} [")[1].split("</tr>")[0]
        if ratio == "-":
            assert "not compared" in cells
            continue
        inside = 0.5 <= float(ratio) <= 2.0
        assert f"<td>{float(real):.4g}</td><td>{float(sim):.4g}</td><td>{ratio}</td>" in cells
        assert ("'outcome-supports'>within" if inside else "'outcome-contradicts'>missed") in cells
    for figure in ("position", "attitude", "thrust", "rate-spectra", "model-error-0"):
        assert f"<figure id='{figure}'" in html
    # the model error of quadrotor_local's rotational model (the calibration log), on its held-out blocks
    assert "Model error: quadrotor_local.ulg" in html and "roll [rad/s^2], held-out R^2 0.02" in html
    assert "id='position-x-real'" in html and "id='position-x-simulated'" in html and "id='position-x-setpoint'" in html


def test_a_stab_flight_is_flown_on_its_attitude_setpoints_with_its_altitude_held(real_logs):
    """quadrotor_local flew in STAB: its mission is the tilt and heading of each logged q_d, the
    altitude its own track; the cascade's attitude setpoint then has q_d's tilt."""
    from dataclasses import replace

    from flightlab.calibrate.segments import held, seconds
    from flightlab.calibrate.validate import TOPICS, flight_mission
    from flightlab.frames import quaternion_to_euler
    from flightlab.io.px4_gains import gains_from_log
    from flightlab.io.ulog.topics import read_topics
    from flightlab.mission import attitude_mission
    from flightlab.sim.runner import fly_run, prepare_run

    log = real_logs / "ulog" / "quadrotor_local.ulg"
    raw = read_topics(log, TOPICS)
    mission, start, end = flight_mission(raw)
    assert mission.attitude and mission.name == "attitude setpoints of quadrotor_local.ulg"
    sp = raw.table("vehicle_attitude_setpoint")
    at = seconds(sp)[(seconds(sp) > start + 1.0) & (seconds(sp) < end - 1.0)][::10]   # logged q_d samples
    ref = mission.reference(at - start)
    assert np.isnan(ref[:, [0, 1, 3, 4]]).all() and np.isfinite(ref[:, [2, 5, 6, 7, 9]]).all()
    q = np.column_stack([held(at, sp, f"q_d[{i}]").astype(float) for i in range(4)])
    roll, pitch, yaw = quaternion_to_euler(*q.T)
    body_z = np.column_stack([-ref[:, 6], -ref[:, 7], np.full(len(at), 9.80665)])   # NED, from the acceleration
    tilt = np.degrees(np.arccos(body_z[:, 2] / np.linalg.norm(body_z, axis=1)))
    # (the mission is sampled at 100 Hz: between its samples a logged sample's corner is cut by a little)
    np.testing.assert_allclose(tilt, np.degrees(np.arccos(np.cos(roll) * np.cos(pitch))), atol=0.1)
    np.testing.assert_allclose(np.angle(np.exp(1j * (ref[:, 9] - yaw))), 0.0, atol=2e-3)
    lpos = raw.table("vehicle_local_position")   # the altitude and its climb rate, between their samples
    np.testing.assert_allclose(ref[:, 2], -np.interp(at, seconds(lpos), lpos["z"]), atol=2e-3)
    np.testing.assert_allclose(ref[:, 5], -np.interp(at, seconds(lpos), lpos["vz"]), atol=2e-2)
    # the first 8 s flown by px4 on the bundled vehicle: its attitude setpoint tilts as q_d does
    first = np.arange(800) * 0.01
    head = mission.reference(first)
    part = attitude_mission(mission.name, first, head[:, 6:8], head[:, 2], head[:, 9], head[:, 5])
    run = prepare_run(mission=part, wind="none", noise="none", estimator="ideal")
    flown = fly_run("px4", gains_from_log(log), run)
    assert flown.crashed_at is None
    names = list(flown.signal_names)
    q_sim = flown.control[:, [4 + names.index(f"attitude_setpoint_{c}") for c in "wxyz"]]
    r_sim, p_sim, _ = quaternion_to_euler(*q_sim.T)
    r_log, p_log, _ = quaternion_to_euler(*np.column_stack([held(flown.t + start, sp, f"q_d[{i}]").astype(float)
                                                             for i in range(4)]).T)
    assert np.degrees(np.median(np.abs(r_sim - r_log))) < 0.5 and np.degrees(np.median(np.abs(p_sim - p_log))) < 0.5
    with pytest.raises(ConfigError, match="attitude setpoints, which only px4's cascade flies, not bs-smc"):
        fly_run("bs-smc", None, replace(run))


def test_simulate_refuses_a_manual_flight_for_the_papers_laws_in_one_line(real_logs, tmp_path):
    log = str(real_logs / "ulog" / "quadrotor_local.ulg")
    result = CliRunner().invoke(app, ["simulate", "-c", "pd", "-c", "px4", "--setpoints", log, "-o", str(tmp_path)])
    assert result.exit_code == 2 and "Traceback" not in result.output
    assert "flown in a manual mode on attitude setpoints, which only px4 flies (not pd)" in result.output


def test_validate_needs_another_log(real_logs, tmp_path):
    log = str(real_logs / "ulog" / "battery_brownout.ulg")
    result = CliRunner().invoke(app, ["calibrate", log, "--validate", log, "-o", str(tmp_path / "v.toml")])
    assert result.exit_code == 2 and "leave one out" in result.output


def test_simulate_flies_a_logs_setpoints(real_logs, tmp_path):
    from flightlab.calibrate.validate import log_mission
    from flightlab.io.ulog.topics import read_topics

    log = real_logs / "ulog" / "battery_brownout.ulg"
    mission = log_mission(log)
    result = CliRunner().invoke(app, ["simulate", "-c", "pd", "--runs", "1", "--setpoints", str(log), "-o", str(tmp_path)])
    assert result.exit_code == 0, result.output
    sim = read_topics(next(tmp_path.glob("pd_*.ulg")), ["trajectory_setpoint"]).table("trajectory_setpoint")
    ref = mission.reference(np.array([0.0, mission.duration / 2]))
    assert sim["position[0]"][0] == pytest.approx(ref[0, 0], abs=1e-3)  # north, NED as logged
    assert sim["position[2]"][0] == pytest.approx(-ref[0, 2], abs=1e-3)  # paper z up -> NED down
    assert (sim["timestamp"][-1] - sim["timestamp"][0]) / 1e6 == pytest.approx(mission.duration, abs=0.02)
    assert 60.0 < mission.duration < 80.0  # battery_brownout's flight


def test_cli_skips_a_bad_log_among_good_ones(real_logs, tmp_path):
    bad = tmp_path / "x.ulg"
    bad.write_bytes(b"not a log")
    good = str(real_logs / "ulog" / "sample_log_small.ulg")
    result = CliRunner().invoke(app, ["calibrate", str(bad), good, "-o", str(tmp_path / "o.toml")])
    assert result.exit_code == 0, result.output
    assert result.output.startswith(f"skipped {bad}") and (tmp_path / "o.toml").is_file()
