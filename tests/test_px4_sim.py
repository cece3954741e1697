"""PX4's cascade in the simulator: the compiled kernel's laws are the replayed numpy laws, it holds
a hover at the trim thrust, settles a step, logs as group px4, and three groups compare pair by pair."""
from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

import flightlab
from flightlab.analysis.findings import compare_groups
from flightlab.cli import app
from flightlab.control.controllers import Controller
from flightlab.control.px4 import allocation, attitude, rate
from flightlab.control.px4.kernel import (K_MIX, allocate_rotors, attitude_rates, integrator_axis,
                                          rate_torque_axis)
from flightlab.mission import STEP
from flightlab.sim.runner import simulate
from flightlab.vehicle import GRAVITY, Vehicle

RNG = np.random.default_rng(2024)


def _unit_quaternions(n):
    q = RNG.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def test_kernel_attitude_law_is_the_replayed_law():
    n = 400
    q, q_d = _unit_quaternions(n), _unit_quaternions(n)
    q_d[:50] = q[:50] * np.array([1.0, 1e-7, -1e-7, 0.0])   # near-zero errors
    yawspeed = RNG.normal(0.0, 1.0, n)
    yawspeed[::7] = np.nan
    gains = RNG.uniform(1.0, 10.0, (n, 3))
    weight = RNG.uniform(-0.2, 1.2, n)
    rate_max = RNG.uniform(0.5, 5.0, (n, 3))
    expected = attitude.rates_setpoint(q, q_d, yawspeed, gains, weight, rate_max)
    got = np.empty((n, 3))
    for k in range(n):
        attitude_rates(q[k], q_d[k], yawspeed[k], gains[k], weight[k], rate_max[k], got[k])
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9)
    assert (np.abs(expected) == rate_max).any()   # the clamp was exercised


def test_kernel_rate_law_is_the_replayed_law():
    n = 500
    sp, w, accel, integ = (RNG.normal(0.0, 3.0, (n, 3)) for _ in range(4))
    gains = rate.RateGains(p=RNG.uniform(0.05, 0.3, (n, 3)), i=RNG.uniform(0, 0.5, (n, 3)),
                           d=RNG.uniform(0, 0.01, (n, 3)), ff=RNG.uniform(0, 0.1, (n, 3)),
                           i_limit=RNG.uniform(0.05, 0.4, (n, 3)))
    integ = integ * 0.1
    sat_pos, sat_neg = RNG.random((n, 3)) < 0.3, RNG.random((n, 3)) < 0.3
    dt = RNG.uniform(1e-3, 1e-2, (n, 1))
    torque = rate.rate_torque(sp, w, accel, integ, gains)
    updated = rate.integrator_step(integ, sp - w, dt, gains.i, gains.i_limit, sat_pos, sat_neg, np.zeros(n, bool))
    for k in range(n):
        for a in range(3):
            assert rate_torque_axis(sp[k, a], w[k, a], accel[k, a], integ[k, a], gains.p[k, a], gains.d[k, a],
                                    gains.ff[k, a]) == pytest.approx(torque[k, a], abs=1e-9)
            assert integrator_axis(integ[k, a], sp[k, a] - w[k, a], dt[k, 0], gains.i[k, a], gains.i_limit[k, a],
                                   sat_pos[k, a], sat_neg[k, a]) == pytest.approx(updated[k, a], abs=1e-9)
    assert (np.abs(updated) == gains.i_limit).any()


@pytest.mark.parametrize("airmode", [0, 1, 2])
def test_kernel_allocation_is_the_replayed_allocation(airmode):
    mix = Controller.for_name("px4").params[K_MIX:K_MIX + 24].reshape(4, 6).copy()
    n = 600
    control = np.zeros((n, 6))
    control[:, :3] = RNG.uniform(-0.6, 0.6, (n, 3))
    control[:, 5] = -RNG.uniform(0.0, 1.0, n)
    lo, hi = np.zeros(4), np.ones(4)
    expected = allocation.allocate(mix, control, airmode, lo, hi)
    got = np.empty((n, 4))
    for k in range(n):
        allocate_rotors(mix, control[k], airmode, lo, hi, got[k])
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9)
    unsaturated = (control @ mix.T).clip(0, 1) != control @ mix.T
    assert unsaturated.any(axis=1).mean() > 0.3   # most rows needed desaturation


def test_with_the_hover_thrust_estimator_the_position_loop_holds_the_flown_vehicles_hover_thrust():
    """MPC_USE_HTE: the converged estimate is the plant's hover thrust, not the design vehicle's."""
    from dataclasses import replace

    nominal = Vehicle()
    heavy = replace(nominal, mass=1.5 * nominal.mass)
    ctrl = Controller.for_name("px4", vehicle=nominal, plant=heavy)
    state, reference = np.zeros(12), np.zeros(12)
    state[2] = reference[2] = 5.0
    outs = ctrl.run(np.tile(state, (50, 1)), np.tile(reference, (50, 1)))
    np.testing.assert_allclose(outs[:, 0], heavy.mass * GRAVITY, rtol=1e-12)     # hover of the heavy vehicle
    fixed = Controller.for_name("px4", "px4-default", vehicle=nominal, plant=heavy)
    assert Controller(replace(fixed.gains, px4=replace(fixed.gains.px4, MPC_USE_HTE=0.0)), nominal,
                      plant=heavy).run(state[None], reference[None])[0, 7] == pytest.approx(0.5)  # MPC_THR_HOVER


def test_a_horizontal_acceleration_alone_is_flown_as_positioncontrol_flies_nan_velocity_setpoints():
    from flightlab.control.px4.kernel import M_ACC_SP, M_VEL_INT, M_VEL_SP, px4_outer

    ctrl = Controller.for_name("px4")
    state = np.zeros(12)
    state[2], state[3] = 5.0, 0.7                 # moving North at 0.7 m/s: no velocity term brakes it
    reference = np.full(12, np.nan)
    reference[2], reference[5:9], reference[9:12] = 5.0, (0.0, 1.0, -0.5, 0.0), (0.3, 0.0, 0.0)
    memory = ctrl.memory.copy()
    memory[M_VEL_INT:M_VEL_INT + 2] = (0.2, -0.1)
    for _ in range(20):
        px4_outer(state, reference, ctrl.params, memory)
    np.testing.assert_allclose(memory[M_ACC_SP:M_ACC_SP + 2], (1.0, -0.5), atol=1e-12)   # the feed-forward
    np.testing.assert_allclose(memory[M_VEL_INT:M_VEL_INT + 2], (0.2, -0.1), atol=0)     # the integrator holds
    assert np.isnan(memory[M_VEL_SP:M_VEL_SP + 2]).all() and np.isfinite(memory[M_VEL_SP + 2])
    reference[6] = np.nan                         # neither a position nor an acceleration: control stops
    px4_outer(state, reference, ctrl.params, memory)
    assert np.isnan(memory[M_ACC_SP:M_ACC_SP + 3]).all()


def test_the_cascade_holds_a_hover_at_the_trim_thrust():
    vehicle = Vehicle()
    ctrl = Controller.for_name("px4", vehicle=vehicle)
    state = np.zeros(12)
    state[2] = 5.0
    reference = np.zeros(12)
    reference[2] = 5.0
    outs = ctrl.run(np.tile(state, (300, 1)), np.tile(reference, (300, 1)))
    np.testing.assert_allclose(outs[:, 0], vehicle.mass * GRAVITY, rtol=1e-12)
    np.testing.assert_allclose(outs[:, 1:4], 0.0, atol=1e-12)
    assert outs[-1, 7] == pytest.approx(vehicle.mass * GRAVITY / (4 * vehicle.thrust_max), rel=1e-12)
    flight = simulate("px4", mission=STEP, wind="none", noise="none", estimator="ideal")
    before = flight.t < 1.0
    assert np.abs(flight.true[before, :3] - flight.reference[before, :3]).max() < 1e-6
    np.testing.assert_allclose(flight.motor_thrust[before], vehicle.hover_thrust, rtol=1e-6)


def test_a_step_in_x_settles_with_bounded_overshoot():
    """PX4's defaults on a 1 m step (no wind or noise, true state): 12.9 % overshoot in x, below the
    15 % bound, settled within 2 % after 6.8 s; z (velocity P 4, I 2) does not overshoot."""
    flight = simulate("px4", mission=STEP, wind="none", noise="none", estimator="ideal")
    assert flight.crashed_at is None
    t = flight.t - 1.0
    x = flight.true[:, 0]
    assert 100 * (x.max() - 1.0) == pytest.approx(12.9, abs=0.5) and x.max() < 1.15
    outside = np.nonzero(np.abs(x - 1.0) > 0.02)[0]
    assert t[outside[-1]] == pytest.approx(6.8, abs=0.2)
    z = flight.true[:, 2] - flight.true[0, 2]
    assert z.max() < 1.0 + 1e-3 and abs(z[-1] - 1.0) < 0.01


def _pitch_rate_rms_and_zero_motor_share(flight) -> tuple[float, float]:
    """RMS of the true pitch rate [rad/s] and the share of control periods with a motor at zero, after 5 s."""
    after = flight.t > 5.0
    at_zero = (flight.motor_thrust[after] < 1e-6 * flight.vehicle.thrust_max).any(axis=1)
    return float(np.sqrt(np.mean(flight.truth[after, 11] ** 2))), float(at_zero.mean())


def test_px4_defaults_hold_a_pitch_limit_cycle_on_the_bundled_vehicle_and_the_x500_scaling_removes_it():
    """On the 1 m step in x (no wind or noise, true state): px4-default's rotors switch between 0
    and half thrust in turn for the rest of the flight; px4-x500 (the rate loops' K scaled to the
    x500's angular acceleration per unit torque) flies it smoothly, with the same overshoot."""
    from flightlab.control.gains import load_gains
    from flightlab.control.px4.kernel import vehicle_rotors
    from flightlab.control.px4.reference_airframe import rate_gain_scales

    vehicle = Vehicle()
    scales = rate_gain_scales(vehicle_rotors(vehicle), (vehicle.ixx, vehicle.iyy, vehicle.izz))
    gains = load_gains("px4-x500").px4
    k = (gains.MC_ROLLRATE_K, gains.MC_PITCHRATE_K, gains.MC_YAWRATE_K)
    np.testing.assert_allclose(k, scales, rtol=5e-3)          # the preset is the rule, to 3 digits
    np.testing.assert_allclose(scales, [0.0812, 0.0812, 0.1140], atol=5e-5)
    default = simulate("px4", mission=STEP, wind="none", noise="none", estimator="ideal")
    scaled = simulate("px4", mission=STEP, wind="none", noise="none", estimator="ideal", gains="px4-x500")
    rms, share = _pitch_rate_rms_and_zero_motor_share(default)
    assert rms > 2.0 and share > 0.5
    rms, share = _pitch_rate_rms_and_zero_motor_share(scaled)
    assert rms < 0.05 and share == 0.0
    assert scaled.crashed_at is None and 100 * (scaled.true[:, 0].max() - 1.0) == pytest.approx(13.0, abs=0.5)


def test_simulate_px4_writes_a_log_analyse_reads_as_group_px4(tmp_path):
    out = tmp_path / "runs"
    result = CliRunner().invoke(app, ["simulate", "-c", "px4", "--runs", "2", "-o", str(out)])
    assert result.exit_code == 0, result.output
    logs = sorted(out.glob("*.ulg*"))
    assert len(logs) == 2 and flightlab.load(logs[0]).meta.controller == "px4"
    analysed = CliRunner().invoke(app, ["analyse", str(out), "--format", "json"])
    assert analysed.exit_code == 0, analysed.output
    doc = json.loads(analysed.stdout)
    assert {r["group"] for r in doc["runs"]} == {"px4"}
    assert [r["group"] for r in doc["table2"]] == ["px4"] and doc["table2"][0]["runs"] == 2


def _runs(groups):
    rows = []
    for g, (scale, spread) in groups.items():
        for i in range(8):
            row = {"file": f"{g}-{i}.ulg", "group": g, "pair_id": f"c:{i}", "pair_key": "flightlab_pair_id"}
            for prefix in ("", "true_"):
                for axis in ("x", "y", "z"):
                    row[f"{prefix}iae_paper_{axis}"] = scale * (100.0 + 3.0 * i) * (1 + 0.01 * ((i * 7) % 3))
                    row[f"{prefix}mean_abs_{axis}"] = spread * (0.1 + 0.01 * ((i * 5) % 4))
            rows.append(row)
    return pd.DataFrame(rows)


def test_three_groups_compare_every_pair_under_one_holm_family():
    comparison = compare_groups(_runs({"px4": (0.7, 1.0), "pd": (1.0, 1.0), "bs-smc": (1.3, 0.5)}))
    pairs = [("bs-smc", "pd"), ("bs-smc", "px4"), ("pd", "px4")]
    assert list(dict.fromkeys(comparison.tests["groups"])) == [f"{a} vs {b}" for a, b in pairs]
    assert len(comparison.tests) == 3 * 3 * 2
    assert comparison.holm_family == ("Holm's correction over 18 tests per test kind: 3 group pairs x 3 axes x "
                                      "2 states")
    p = comparison.tests["p"].to_numpy()
    ranked = np.sort(p)
    assert comparison.tests["p_holm"].max() <= 1.0
    assert comparison.tests["p_holm"].min() == pytest.approx(min(1.0, 18 * ranked[0]))
    iae = [f for f in comparison.findings if f["kind"] == "iae"]
    for a, b in pairs:
        named = [f for f in iae if f["groups"] == [a, b]]
        assert len(named) == 6 and all(a in f["text"] and b in f["text"] for f in named)
        assert all(f["verdict"] == "lower" and f["lower"] == (b if (a, b) != ("bs-smc", "pd") else "pd")
                   for f in named)
    (rates,) = [f for f in comparison.findings if f["kind"] == "loop rates"]
    assert "px4: position and attitude at 100 Hz, the rate loop on the gyro" in rates["text"]
    assert "bs-smc and pd: every loop at the control rate, 100 Hz" in rates["text"]


def test_tune_px4_runs_the_same_protocol_on_a_tiny_budget(tmp_path):
    from flightlab.control.gains import load_gains
    from flightlab.tune.space import FREE_PARAMETERS, start_values

    start = load_gains("px4-default")
    assert [p.name for p in FREE_PARAMETERS["px4"]] == ["MPC_XY_P", "MPC_XY_VEL_P_ACC", "MPC_Z_P", "MPC_Z_VEL_P_ACC",
                                                       "MC_ROLL_P", "MC_ROLLRATE_P"]
    np.testing.assert_array_equal(start_values(start), [0.95, 1.8, 1.0, 4.0, 6.5, 0.15])
    out = tmp_path / "px4-test.toml"
    result = CliRunner().invoke(app, ["tune", "px4", "--out", str(out), "--protocol", "v2", "--runs", "1", "--delay", "0.002",
                                      "--evals-per-parameter", "1", "--restarts", "1", "--seed", "7",
                                      "--jobs", "1", "--mission", "paper-smooth"])
    assert result.exit_code == 0, result.output
    written = load_gains(str(out))
    assert written.controller == "px4" and written.px4.MC_ROLL_P == written.px4.MC_PITCH_P
    assert written.px4.MC_ROLLRATE_P == written.px4.MC_PITCHRATE_P
    assert written.px4.MPC_XY_VEL_I_ACC == start.px4.MPC_XY_VEL_I_ACC   # not a free gain: kept
    assert "6 evaluations per restart x 1 restarts = 6" in out.read_text()


def test_gains_from_a_logs_parameters(real_logs, tmp_path):
    from flightlab.io.px4_gains import gains_from_log

    log = real_logs / "ulog" / "quadrotor_local.ulg"
    gains = gains_from_log(log)
    assert gains.controller == "px4" and gains.name == "quadrotor_local" and "49 of 49" in gains.description
    # the log's own values where they differ from px4-default
    assert gains.px4.MPC_Z_VEL_MAX_DN == 3.0 and gains.px4.IMU_GYRO_RATEMAX == 800.0
    assert gains.px4.IMU_DGYRO_CUTOFF == 30.0 and gains.px4.MC_ROLLRATE_P == pytest.approx(0.15)
    out = tmp_path / "runs"
    result = CliRunner().invoke(app, ["simulate", "-c", "px4", "--gains", str(log), "--runs", "1", "-o", str(out)])
    assert result.exit_code == 0, result.output
    (written,) = out.glob("*.ulg*")
    assert flightlab.load(written).meta.controller == "px4"
    missing = CliRunner().invoke(app, ["simulate", "-c", "px4", "--gains", str(tmp_path / "none.ulg"), "-o",
                                       str(tmp_path / "x")])
    assert missing.exit_code == 2 and "none.ulg: no such file" in missing.output


def test_the_sample_campaign_stays_the_papers_two_controllers(tmp_path):
    from flightlab.io.simruns import sample_runs

    specs, _ = sample_runs(tmp_path)
    assert [s.controller for s in specs] == ["bs-smc"] * 10 + ["pd"] * 10
