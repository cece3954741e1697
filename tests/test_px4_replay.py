"""PX4's cascade replayed stage by stage: laws on synthetic inputs, figures on the real logs, CLI."""
from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from flightlab.analysis.px4_log import firmware_version, gyro_period_us, version_text
from flightlab.analysis.px4_replay import GOALS, replay_px4
from flightlab.cli import app
from flightlab.control.px4.allocation import allocate, effectiveness, mixing_matrix, rotor_geometry
from flightlab.control.px4.attitude import rates_setpoint
from flightlab.control.px4.output import motor_to_pwm, thrust_curve
from flightlab.control.px4.params import Px4Parameters
from flightlab.control.px4.rate import I_FACTOR_RATE, RateGains, integrator_step, lowpass_gain, rate_torque

QUAD_X = {"CA_ROTOR_COUNT": 4,
          "CA_ROTOR0_PX": 0.15, "CA_ROTOR0_PY": 0.15, "CA_ROTOR0_KM": 0.05,
          "CA_ROTOR1_PX": -0.15, "CA_ROTOR1_PY": -0.15, "CA_ROTOR1_KM": 0.05,
          "CA_ROTOR2_PX": 0.15, "CA_ROTOR2_PY": -0.15, "CA_ROTOR2_KM": -0.05,
          "CA_ROTOR3_PX": -0.15, "CA_ROTOR3_PY": 0.15, "CA_ROTOR3_KM": -0.05}
"""PX4's generic quad X (motor 1 front right, 2 rear left, 3 front left, 4 rear right)."""

LO, HI = np.zeros(4), np.ones(4)


def quad():
    effect = effectiveness(rotor_geometry(Px4Parameters(QUAD_X)))
    return effect, mixing_matrix(effect)


def test_hover_gives_equal_motors_on_a_symmetric_quad():
    _, mix = quad()
    u = allocate(mix, np.array([[0, 0, 0, 0, 0, -0.6]]), 0, LO, HI)
    np.testing.assert_allclose(u, 0.6, rtol=0, atol=1e-12)


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_allocation_reproduces_a_feasible_torque(axis):
    # an unsaturated command gives exactly the torque asked for on that axis (in the mix's
    # normalised units: a fixed scale per axis), nothing on the other axes, and the hover thrust
    effect, mix = quad()
    hover = effect @ allocate(mix, np.array([[0, 0, 0, 0, 0, -0.5]]), 0, LO, HI)[0]
    achieved = []
    for torque in (0.05, 0.1):
        c = np.zeros((1, 6))
        c[0, axis], c[0, 5] = torque, -0.5
        u = allocate(mix, c, 0, LO, HI)[0]
        assert ((u > 0) & (u < 1)).all()
        out = effect @ u
        others = [i for i in range(3) if i != axis]
        np.testing.assert_allclose(out[others], 0.0, atol=1e-12)
        np.testing.assert_allclose(out[3:], hover[3:], atol=1e-12)
        achieved.append(out[axis] / torque)
    assert achieved[0] == pytest.approx(achieved[1], rel=1e-12) and achieved[0] > 0


def test_saturation_gives_up_yaw_before_roll():
    effect, mix = quad()
    c = np.array([[0.3, 0, 0.8, 0, 0, -0.5]])
    u = allocate(mix, c, 0, LO, HI)[0]
    assert ((u >= 0) & (u <= 1)).all()
    roll_only = effect @ allocate(mix, np.array([[0.3, 0, 0, 0, 0, -0.5]]), 0, LO, HI)[0]
    out = effect @ u
    assert out[0] == pytest.approx(roll_only[0], rel=1e-9)  # roll kept whole
    full_yaw = effect @ (c @ mix.T)[0]
    assert 0 < out[2] < full_yaw[2]  # yaw cut


def test_rate_law_on_a_step_against_the_analytic_value():
    # a 1 rad/s roll step from rest: P*e + FF*sp at once, then the integrator ramps by
    # i_factor * I * e * dt per cycle, with i_factor = 1 - (e / 400 deg/s)^2
    params = Px4Parameters({"MC_ROLLRATE_P": 0.15, "MC_ROLLRATE_I": 0.2, "MC_ROLLRATE_K": 2.0, "MC_ROLLRATE_FF": 0.01,
                            "MC_ROLLRATE_D": 0.003})
    gains = RateGains.from_params(params, np.zeros(1))
    sp, rate, accel = np.array([[1.0, 0, 0]]), np.zeros((1, 3)), np.array([[5.0, 0, 0]])
    integ = np.zeros((1, 3))
    dt, steps = 0.0025, 40
    for _ in range(steps):
        integ = integrator_step(integ, sp - rate, dt, gains.i[0], gains.i_limit[0], np.zeros(3, bool), np.zeros(3, bool),
                                np.zeros(1, bool))
    i_factor = 1 - (1 / I_FACTOR_RATE) ** 2
    expected_i = steps * i_factor * 2.0 * 0.2 * 1.0 * dt
    assert integ[0, 0] == pytest.approx(expected_i, rel=1e-12)
    torque = rate_torque(sp, rate, accel, integ, gains)[0, 0]
    assert torque == pytest.approx(2.0 * 0.15 + expected_i - 2.0 * 0.003 * 5.0 + 0.01, rel=1e-12)


def test_integrator_stops_at_its_limit_when_saturated_and_when_landed():
    lim, gain = np.full(3, 0.3), np.full(3, 1.0)
    e = np.array([[2.0, 2.0, 2.0]])
    none = np.zeros(3, bool)
    assert integrator_step(np.full((1, 3), 0.29), e, 1.0, gain, lim, none, none, np.zeros(1, bool))[0, 0] == 0.3
    sat = np.array([True, False, False])
    out = integrator_step(np.zeros((1, 3)), e, 0.01, gain, lim, sat, none, np.zeros(1, bool))
    assert out[0, 0] == 0.0 and out[0, 1] > 0
    assert (integrator_step(np.full((1, 3), 0.1), e, 0.01, gain, lim, none, none, np.ones(1, bool)) == 0.1).all()


def test_yaw_lowpass_follows_a_first_order_response():
    dt, tau = 0.001, 1 / (2 * np.pi * 2.0)
    assert lowpass_gain(2.0, dt, 500) == pytest.approx(1 - np.exp(-0.5 / tau), rel=2e-3)
    assert lowpass_gain(0.0, dt, 3) == 1.0


def test_thrust_curve_inverts_the_thrust_model():
    u = np.linspace(0, 1, 11)
    for f in (0.0, 0.3, 1.0):
        x = thrust_curve(u, f)
        np.testing.assert_allclose(f * x**2 + (1 - f) * x, u, atol=1e-12)


def test_pwm_mapping():
    pwm = motor_to_pwm(np.array([[0.0, 0.5, 1.0, np.nan]]), np.full(4, 1100.0), np.full(4, 1900.0), np.full(4, 900.0))
    np.testing.assert_allclose(pwm, [[1100, 1500, 1900, 900]])


def test_attitude_law_on_a_pure_roll_error():
    # 0.1 rad roll error, level yaw: rate = 2 sin(0.05) * MC_ROLL_P about x only
    q = np.array([[1.0, 0, 0, 0]])
    q_d = np.array([[np.cos(0.05), np.sin(0.05), 0, 0]])
    out = rates_setpoint(q, q_d, np.array([np.nan]), np.array([[6.5, 6.5, 2.8]]), np.array([0.4]),
                         np.full((1, 3), 10.0))
    np.testing.assert_allclose(out, [[2 * np.sin(0.05) * 6.5, 0, 0]], atol=1e-12)


def test_parameter_changes_apply_from_their_time():
    p = Px4Parameters({"MC_ROLL_P": 6.0}, [(200, "MC_ROLL_P", 7.0)])
    np.testing.assert_array_equal(p.at("MC_ROLL_P", np.array([100, 200, 300])), [6.0, 7.0, 7.0])
    assert p.get("MC_PITCH_P") == 6.5  # PX4's default


def test_version_field():
    assert version_text(firmware_version({"ver_sw_release": 0x010F01FF})) == "v1.15.1"
    assert version_text(firmware_version({"ver_sw_release": 0x011001C0})) == "v1.16.1 rc"
    assert version_text(firmware_version({})) == "unknown"


# NRMSE and correlation over the in-air samples whose inputs were all logged; a log without such
# samples (SITL lockstep: the rates setpoint in use is never the logged one) is pinned on all samples
PINNED = {
    "battery_brownout.ulg": {
        "attitude": {"roll": (0.00731, 0.99997), "pitch": (0.00794, 0.99997), "yaw": (0.00203, 1.0)},
        "rate": {"roll": (0.01457, 0.9999), "pitch": (0.01195, 0.99993), "yaw": (0.00197, 1.0)},
        "allocation": {f"motor_{i}": (0.0, 1.0) for i in range(1, 5)},
        "output": {"motor_1": (0.00559, 0.99998), "motor_2": (0.00518, 0.99999), "motor_3": (0.00521, 0.99999),
                   "motor_4": (0.00464, 0.99999)}},
    "quadrotor_local.ulg": {
        "attitude": {"roll": (0.00433, 0.99999), "pitch": (0.00544, 0.99999), "yaw": (0.00169, 1.0)},
        "rate": {"roll": (0.00364, 0.99999), "pitch": (0.00492, 0.99999), "yaw": (0.00589, 0.99998)},
        "allocation": {f"motor_{i}": (0.0, 1.0) for i in range(1, 5)},
        "output": {"motor_1": (0.00265, 1.0), "motor_2": (0.00242, 1.0), "motor_3": (0.00301, 1.0),
                   "motor_4": (0.0042, 0.99999)}},
    "sample_px4_events.ulg": {
        "rate": {"roll": (0.03943, 0.99922), "pitch": (0.03094, 0.99953), "yaw": (0.04877, 0.99882)},
        "allocation": {f"motor_{i}": (0.0, 1.0) for i in range(1, 5)},
        "output": {"motor_1": (0.00249, 1.0), "motor_2": (0.00284, 1.0), "motor_3": (0.0025, 1.0),
                   "motor_4": (0.0029, 1.0)}},
}


@pytest.fixture(scope="module")
def replays(real_logs):
    return {name: replay_px4(real_logs / "ulog" / name) for name in PINNED}


@pytest.mark.parametrize("log", sorted(PINNED))
def test_stage_figures_on_real_logs(replays, log):
    stages = {s.name: s for s in replays[log].stages}
    for stage, channels in PINNED[log].items():
        figures = stages[stage].channels or stages[stage].all_samples
        assert sorted(figures) == sorted(channels), stage
        for channel, (nrmse, corr) in channels.items():
            got = figures[channel]
            assert got.nrmse == pytest.approx(nrmse, abs=2e-5), (stage, channel)
            assert got.correlation == pytest.approx(corr, abs=2e-5), (stage, channel)
            goal = GOALS[stage][channel] if isinstance(GOALS[stage], dict) else GOALS[stage]
            assert got.nrmse <= goal, (stage, channel)


def test_sitl_log_runs_on_interpolated_setpoints(replays):
    rate = {s.name: s for s in replays["sample_px4_events.ulg"].stages}["rate"]
    assert not rate.channels and "0.0% of the in-air ones ran on a logged rates setpoint" in rate.note


def test_older_logs_say_which_inputs_are_missing(real_logs):
    result = replay_px4(real_logs / "ulog" / "sample_log_small.ulg")
    stages = {s.name: s for s in result.stages}
    assert result.version == "v1.11.2 dev"
    assert stages["rate"].compared_with == "actuator_controls_0" and list(stages["rate"].channels) == ["yaw"]
    assert "roll, pitch not compared: the D term's input (vehicle_angular_acceleration) is not logged" \
        in stages["rate"].note
    for stage in ("allocation", "output"):
        assert stages[stage].note == ("not compared: mixer era (actuator_controls_0, no actuator_motors); the "
                                      "geometry is the mixer file of SYS_AUTOSTART 13014, not a parameter")
    failure = {s.name: s for s in replay_px4(real_logs / "ulog" / "motor_failure.ulg").stages}
    assert failure["output"].note == "not compared (protocol): motors driven by UAVCAN"


def test_cli_replay_px4_json(real_logs):
    result = CliRunner().invoke(app, ["replay", str(real_logs / "ulog" / "quadrotor_local.ulg"), "-c", "px4",
                                      "--format", "json"])
    assert result.exit_code == 0, result.output
    doc = json.loads(result.stdout, parse_constant=lambda c: pytest.fail(f"non-standard JSON token {c}"))
    assert doc["controller"] == "px4" and doc["firmware"] == "v1.16.1 rc"
    assert list(doc["stages"]) == ["position", "attitude", "rate", "allocation", "output", "hover_thrust"]
    rate = doc["stages"]["rate"]
    assert rate["compared_with"] == "vehicle_torque_setpoint"
    assert rate["channels"]["yaw"]["nrmse"] == pytest.approx(0.00589, abs=2e-5)
    assert set(rate["channels"]["roll"]) == {"samples", "nrmse", "rmse", "correlation", "worst_t", "worst_nrmse"}


def test_cli_replay_px4_text_and_errors(real_logs, tmp_path):
    log = str(real_logs / "ulog" / "battery_brownout.ulg")
    result = CliRunner().invoke(app, ["replay", log, "-c", "px4"])
    assert result.exit_code == 0, result.output
    assert "PX4 v1.15.1" in result.stdout and "allocation   motor_1" in result.stdout
    result = CliRunner().invoke(app, ["replay", log, "-c", "px4", "--gains", "pd"])
    assert result.exit_code == 2 and "--gains do not apply to -c px4" in result.stderr
    bad = tmp_path / "x.ulg"
    bad.write_bytes(b"not a log at all")
    result = CliRunner().invoke(app, ["replay", str(bad), "-c", "px4"])
    assert result.exit_code == 2 and result.stderr.startswith("flightlab: error: ") and str(bad) in result.stderr


OLDER = {
    "motor_failure.ulg": {"attitude": {"roll": (0.26114, 0.97203), "pitch": (0.2212, 0.97818),
                                       "yaw": (0.14138, 0.99107)}},
    "sample.ulg": {"attitude": {"roll": (0.03262, 0.99968), "pitch": (0.09682, 0.99714), "yaw": (0.01452, 0.99998)}},
    "sample_log_small.ulg": {"attitude": {"roll": (0.11339, 0.99381), "pitch": (0.00595, 0.99998),
                                          "yaw": (0.08451, 0.99711)},
                             "rate": {"yaw": (0.17727, 0.9904)}},
}
"""Logs before v1.13: the stages whose inputs are logged (no goals: the loggers kept too little)."""


@pytest.mark.parametrize("log", sorted(OLDER))
def test_stage_figures_on_older_logs(real_logs, log):
    stages = {s.name: s for s in replay_px4(real_logs / "ulog" / log).stages}
    assert sorted(name for name, s in stages.items() if s.channels) == sorted(OLDER[log])
    for stage, channels in OLDER[log].items():
        for channel, (nrmse, corr) in channels.items():
            assert stages[stage].channels[channel].nrmse == pytest.approx(nrmse, abs=2e-5), (stage, channel)
            assert stages[stage].channels[channel].correlation == pytest.approx(corr, abs=2e-5), (stage, channel)


def test_raw_topics_same_from_either_parser(real_logs):
    # the pyulog path (taken when the fast reader refuses a file) gives the same tables and changes
    from flightlab.io.ulog.file import read_bytes
    from flightlab.io.ulog.topics import _read_with_pyulog, read_topics

    path = real_logs / "ulog" / "sample.ulg"
    names = ["vehicle_rates_setpoint", "actuator_controls_0", "no_such_topic"]
    fast, slow = read_topics(path, names), _read_with_pyulog(path, read_bytes(path), names)
    assert sorted(fast.topics) == sorted(slow.topics) == ["actuator_controls_0", "vehicle_rates_setpoint"]
    for name in fast.topics:
        for field, values in fast.topics[name][0].items():
            np.testing.assert_array_equal(values, slow.topics[name][0][field])
    assert fast.changed_parameters == slow.changed_parameters and len(fast.changed_parameters) == 6
    assert fast.parameters == slow.parameters


@pytest.mark.parametrize("airmode", [1, 2])
def test_airmode_raises_thrust_to_keep_roll(airmode):
    # at low thrust a large roll torque would push a motor below 0: without airmode thrust is only
    # ever reduced (roll is cut), with airmode thrust rises and the roll torque is kept whole
    effect, mix = quad()
    c = np.array([[0.4, 0, 0, 0, 0, -0.1]])
    off = effect @ allocate(mix, c, 0, LO, HI)[0]
    on_u = allocate(mix, c, airmode, LO, HI)[0]
    on = effect @ on_u
    asked = effect @ (c @ mix.T)[0]
    assert off[0] < asked[0] and on[0] == pytest.approx(asked[0], rel=1e-9)
    assert -on[5] > -asked[5] and on_u.min() == pytest.approx(0.0, abs=1e-12)


def _status_log(tmp_path, vehicle_type: int):
    from flightlab.io.ulog.writer import Topic, write_ulog

    data = np.zeros(5, dtype=[("timestamp", "<u8"), ("vehicle_type", "u1")])
    data["timestamp"] = np.arange(5) * 100_000 + 1_000_000
    data["vehicle_type"] = vehicle_type
    return write_ulog(tmp_path / f"type{vehicle_type}.ulg", [Topic("vehicle_status", data)], {}, {"MAV_TYPE": 1})


def test_fixed_wing_log_is_refused(tmp_path):
    from flightlab.errors import MissingDataError

    path = _status_log(tmp_path, 2)
    with pytest.raises(MissingDataError, match="never flew as a multicopter"):
        replay_px4(path)


def test_multicopter_log_without_cascade_topics_says_so_per_stage(tmp_path):
    result = replay_px4(_status_log(tmp_path, 1))
    assert [s.note.split(":")[0] for s in result.stages] == ["inputs not logged"] * 6
    assert all(not s.channels for s in result.stages)


def _cascade_log(tmp_path):
    """A ULog written by the laws themselves at 1 kHz, logged as PX4's logger does: gyro, torque and
    thrust about every 10th cycle, the integrator every 100th, motors and outputs every 20th."""
    from flightlab.io.ulog.writer import Topic, write_ulog

    params = {**QUAD_X, "MC_YAW_TQ_CUTOFF": 2.0, "MC_ROLLRATE_K": 1.2, "IMU_GYRO_RATEMAX": 1000,
              **{f"PWM_MAIN_FUNC{i}": 100 + i for i in range(1, 5)},
              **{f"PWM_MAIN_MIN{i}": 1100 for i in range(1, 5)}, **{f"PWM_MAIN_MAX{i}": 1900 for i in range(1, 5)}}
    p = Px4Parameters(params)
    n, dt = 4000, 0.001
    t_us = 1_000_000 + np.arange(n) * 1000
    s = np.arange(n) * dt
    rate = np.column_stack([0.3 * np.sin(2 * s), 0.2 * np.sin(3 * s + 1), 0.1 * np.sin(s)])
    accel = np.column_stack([0.6 * np.cos(2 * s), 0.6 * np.cos(3 * s + 1), 0.1 * np.cos(s)])
    sp = np.column_stack([0.5 * np.sin(2 * s + 0.3), 0.4 * np.sin(3 * s + 1.2), 0.2 * np.sin(s + 0.5)])
    sp = sp[(np.arange(n) // 4) * 4]  # the attitude controller publishes every 4th cycle
    gains = RateGains.from_params(p, t_us)
    integ, lpf = np.zeros(3), 0.0
    torque, integ_after = np.zeros((n, 3)), np.zeros((n, 3))
    none = np.zeros(3, bool)
    a = lowpass_gain(2.0, dt, 1)
    for k in range(n):
        torque[k] = rate_torque(sp[k:k + 1], rate[k:k + 1], accel[k:k + 1], integ[None], gains)[0]
        lpf = torque[k, 2] if k == 0 else lpf + a * (torque[k, 2] - lpf)
        torque[k, 2] = lpf
        integ = integrator_step(integ[None], (sp[k] - rate[k])[None], dt, gains.i[k], gains.i_limit[k], none, none,
                                np.zeros(1, bool))[0]
        integ_after[k] = integ
    thrust = np.column_stack([np.zeros(n), np.zeros(n), -0.5 - 0.1 * np.sin(s)])
    _, mix = quad()
    motors = allocate(mix, np.hstack([torque, thrust]), 0, LO, HI)
    pwm = motor_to_pwm(motors, np.full(4, 1100.0), np.full(4, 1900.0), np.full(4, 900.0))

    def table(rows, fields):
        dtype = [("timestamp", "<u8")] + [(name, "<f4" if np.ndim(v) == 1 else ("<f4", v.shape[1]))
                                          if name != "timestamp_sample" else (name, "<u8") for name, v in fields]
        out = np.zeros(len(rows), dtype=dtype)
        out["timestamp"] = t_us[rows] + 50
        for name, v in fields:
            out[name] = v[rows]
        return out

    def every(m):  # as PX4's logger: mostly every m-th cycle, now and then two cycles running
        return np.union1d(np.arange(0, n, m), [501, 1501, 2501])
    twelve = np.zeros((n, 12))
    twelve[:, :4] = motors
    sixteen = np.zeros((n, 16))
    sixteen[:, :4] = pwm
    topics = [
        Topic("vehicle_angular_velocity", table(every(10), [("timestamp_sample", t_us), ("xyz", rate),
                                                            ("xyz_derivative", accel)])),
        Topic("vehicle_torque_setpoint", table(every(10), [("timestamp_sample", t_us), ("xyz", torque)])),
        Topic("vehicle_thrust_setpoint", table(every(10), [("timestamp_sample", t_us), ("xyz", thrust)])),
        Topic("vehicle_rates_setpoint", table(np.arange(0, n, 4), [("roll", sp[:, 0]), ("pitch", sp[:, 1]), ("yaw", sp[:, 2])])),
        Topic("rate_ctrl_status", table(every(100), [("rollspeed_integ", integ_after[:, 0]),
                                                     ("pitchspeed_integ", integ_after[:, 1]),
                                                     ("yawspeed_integ", integ_after[:, 2])])),
        Topic("actuator_motors", table(every(20), [("timestamp_sample", t_us), ("control", twelve)])),
        Topic("actuator_outputs", table(every(20), [("output", sixteen)])),
    ]
    for topic in topics:  # rate_ctrl_status is published before the torque of its cycle
        if topic.name == "rate_ctrl_status":
            topic.data["timestamp"] -= 10
        if topic.name == "actuator_outputs":
            topic.data["timestamp"] += 100
    return write_ulog(tmp_path / "cascade.ulg", topics, {}, params)


def test_replay_of_a_log_written_by_the_laws(tmp_path):
    # the only losses: the unlogged cycles the integrator and the yaw low-pass are advanced over
    stages = {s.name: s for s in replay_px4(_cascade_log(tmp_path)).stages}
    rate = stages["rate"]
    assert "100.0% of 403 vehicle_torque_setpoint samples matched" in rate.note and "gyro period 1000 us" in rate.note
    for axis in ("roll", "pitch", "yaw"):
        assert rate.channels[axis].nrmse < 0.002 and rate.channels[axis].correlation > 0.99999, axis
    for stage in ("allocation", "output"):
        for channel, figures in stages[stage].channels.items():
            assert figures.nrmse < 1e-5, (stage, channel)  # float32 logging


def _view(topics, params):
    from flightlab.analysis.px4_log import LogView

    return LogView("synthetic", topics, Px4Parameters(params), (1, 15, 0, 255), 0)


def test_battery_scale_and_saturation_flags_as_the_rate_controller_reads_them():
    from flightlab.analysis.px4_log import battery_scale

    t = np.array([0, 100, 200, 300], dtype=np.int64)
    battery = {"timestamp": np.array([150]), "scale": np.array([1.25]), "connected": np.array([1])}
    on = _view({"battery_status": [battery]}, {"MC_BAT_SCALE_EN": 1})
    np.testing.assert_array_equal(battery_scale(on, t), [1.0, 1.0, 1.25, 1.25])
    off = _view({"battery_status": [battery]}, {})
    np.testing.assert_array_equal(battery_scale(off, t), 1.0)
    status = {"timestamp": np.array([50, 250]), "torque_setpoint_achieved": np.array([0, 1]),
              **{f"unallocated_torque[{i}]": np.array([v, 0.3]) for i, v in enumerate((0.2, -0.1, 0.0))}}
    pos, neg = _view({"control_allocator_status": [status]}, {}).saturation(t)
    np.testing.assert_array_equal(pos, [[0, 0, 0], [1, 0, 0], [1, 0, 0], [0, 0, 0]])
    np.testing.assert_array_equal(neg, [[0, 0, 0], [0, 1, 0], [0, 1, 0], [0, 0, 0]])


def test_the_gyro_period_is_the_longest_whose_multiples_the_logged_spacings_are():
    rng = np.random.default_rng(2)
    every_third = np.cumsum(np.repeat(3 * 1500.0, 400) + rng.normal(0, 20, 400))     # 1.5 ms loop, every third logged
    assert gyro_period_us(every_third) == pytest.approx(4500, rel=0.01)
    mixed = np.cumsum(rng.choice([1500.0, 3000.0, 4500.0], 400) + rng.normal(0, 20, 400))
    assert gyro_period_us(mixed) == pytest.approx(1500, rel=0.01)
    # the last of the 4 ms runs in each 10 ms period: spacings of 8 and 12 ms
    last_runs = np.cumsum(np.tile([8000.0, 12000.0], 200))
    assert gyro_period_us(last_runs) == pytest.approx(4000)


def test_replay_of_a_simulated_px4_flight_matches_its_own_outputs(tmp_path):
    # the simulator logs every topic the stages read, as PX4 publishes it (the rate loop's own
    # torque setpoint, its filtered gyro and integrators, the attitude and local position
    # setpoints, the hover thrust): the replay reproduces the simulated cascade stage by stage
    from flightlab.io.simlog import write_sim_log
    from flightlab.sim.runner import simulate

    log = write_sim_log(simulate("px4", seed=3, wind="none"), tmp_path / "px4.ulg")
    result = CliRunner().invoke(app, ["replay", str(log), "-c", "px4", "--format", "json"])
    assert result.exit_code == 0, result.output
    stages = json.loads(result.output)["stages"]
    exact = {"position": [f"{q}_{a}" for q in ("velocity", "acceleration", "thrust") for a in "xyz"],
             "attitude": ["roll", "pitch", "yaw"], "allocation": [f"motor_{i}" for i in range(1, 5)],
             "output": [f"motor_{i}" for i in range(1, 5)]}
    for stage, names in exact.items():
        channels = stages[stage]["channels"]
        assert sorted(channels) == sorted(names) and stages[stage]["matched"] == 1.0, stage
        for name, c in channels.items():
            assert c["nrmse"] < 1e-5 and c["correlation"] > 0.99999 and c["samples"] > 7000, (stage, name)
    # the rate loop runs every 4 ms, 2-3 times per 10 ms period, and the log keeps its last run:
    # the yaw torque's low-pass is advanced over each logged interval with its input held.
    # 0.4 %, 0.2 %, 7.9 % (goals 5, 5, 10 %)
    rate = stages["rate"]["channels"]
    assert rate["roll"]["nrmse"] < 0.01 and rate["pitch"]["nrmse"] < 0.005 and rate["yaw"]["nrmse"] < 0.10
    assert "gyro period 4000 us" in stages["rate"]["note"]


def test_a_flight_simulated_with_another_controller_is_not_compared():
    from conftest import REPO

    result = replay_px4(REPO / "sample_logs" / "bs-smc_paper-calibrated_run00.ulg.gz")
    assert {s.note for s in result.stages} == {"not compared: simulated with bs-smc, not PX4's cascade"}
    assert all(not s.channels for s in result.stages)
