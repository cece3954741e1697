"""PX4's PositionControl replayed on logged inputs (flightlab.analysis.px4_position)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from flightlab.analysis.px4_log import LogView
from flightlab.analysis.px4_position import position_stage
from flightlab.analysis.px4_replay import replay_px4
from flightlab.control.px4.position import acceleration_to_thrust, velocity_setpoint
from flightlab.control.px4.params import Px4Parameters
from flightlab.vehicle import GRAVITY

T0 = 1_000_000
PARAMS = {"MPC_XY_P": 0.95, "MPC_Z_P": 1.0, "MPC_XY_VEL_P_ACC": 1.8, "MPC_XY_VEL_I_ACC": 0.4,
          "MPC_XY_VEL_D_ACC": 0.2, "MPC_Z_VEL_P_ACC": 4.0, "MPC_Z_VEL_I_ACC": 2.0, "MPC_Z_VEL_D_ACC": 0.1,
          "MPC_XY_VEL_MAX": 1.0, "MPC_THR_MAX": 0.6, "MPC_VELD_LP": 5.0}


def _flight(n: int = 1500, dt: float = 0.02) -> LogView:
    """PositionControl run by hand at 50 Hz on a made-up trajectory, every run logged: the position
    error exceeds MPC_XY_VEL_MAX and the climb hits MPC_THR_MAX (anti-windup), the hover thrust
    estimate steps once (integrator compensation)."""
    t = T0 + np.arange(n) * int(dt * 1e6)
    s = np.arange(n) * dt
    pos = np.column_stack([2.0 * np.sin(0.3 * s), 1.5 * np.cos(0.2 * s), -2.0 - np.sin(0.4 * s)])
    vel = np.gradient(pos, dt, axis=0) + 0.05 * np.column_stack([np.sin(3 * s), np.cos(2 * s), np.sin(5 * s)])
    pos_sp = np.column_stack([4.0 * np.sin(0.3 * s + 0.5), np.cos(0.2 * s), -2.0 - 2.5 * (s > 12)])
    vel_ff = np.column_stack([0.3 * np.cos(0.3 * s), np.zeros(n), np.zeros(n)])
    acc_ff = np.column_stack([0.1 * np.sin(0.5 * s), np.zeros(n), np.zeros(n)])
    hover = np.where(s < 10, 0.5, 0.45)
    p = Px4Parameters(PARAMS)
    g = {k: p.get(k) for k in ("MPC_XY_P", "MPC_Z_P", "MPC_XY_VEL_MAX", "MPC_Z_VEL_MAX_UP", "MPC_Z_VEL_MAX_DN",
                               "MPC_TILTMAX_AIR", "MPC_THR_MIN", "MPC_THR_MAX", "MPC_THR_XY_MARG",
                               "MPC_ACC_DECOUPLE", "MPC_VELD_LP")}
    kp = np.array([p.get("MPC_XY_VEL_P_ACC")] * 2 + [p.get("MPC_Z_VEL_P_ACC")])
    ki = np.array([p.get("MPC_XY_VEL_I_ACC")] * 2 + [p.get("MPC_Z_VEL_I_ACC")])
    kd = np.array([p.get("MPC_XY_VEL_D_ACC")] * 2 + [p.get("MPC_Z_VEL_D_ACC")])
    alpha = dt / (dt + 1.0 / (2.0 * math.pi * g["MPC_VELD_LP"]))
    vel_sp, acc, thrust = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3))
    integ, vdot = np.array([0.1, -0.1, -0.5]), np.zeros(3)
    for k in range(n):
        if k:
            vdot = vdot + alpha * ((vel[k] - vel[k - 1]) / dt - vdot)
            if hover[k] != hover[k - 1]:
                integ[2] += (acc[k - 1, 2] - GRAVITY) * hover[k - 1] / hover[k] + GRAVITY - acc[k - 1, 2]
        vel_sp[k] = velocity_setpoint(*pos[k], *pos_sp[k], *vel_ff[k], g["MPC_XY_P"], g["MPC_Z_P"],
                                      g["MPC_XY_VEL_MAX"], g["MPC_Z_VEL_MAX_UP"], g["MPC_Z_VEL_MAX_DN"])
        integ[2] = min(max(integ[2], -GRAVITY), GRAVITY)
        e = vel_sp[k] - vel[k]
        acc[k] = acc_ff[k] + kp * e + integ - kd * vdot
        tx, ty, tz, tz_free = acceleration_to_thrust(*acc[k], hover[k], math.radians(g["MPC_TILTMAX_AIR"]),
                                                     g["MPC_THR_MIN"], g["MPC_THR_MAX"], g["MPC_THR_XY_MARG"],
                                                     g["MPC_ACC_DECOUPLE"])
        thrust[k] = tx, ty, tz
        if (tz_free >= -g["MPC_THR_MIN"] and e[2] >= 0) or (tz_free <= -g["MPC_THR_MAX"] and e[2] <= 0):
            e[2] = 0.0
        produced = np.array([tx, ty]) * GRAVITY / hover[k]
        if acc[k, 0] ** 2 + acc[k, 1] ** 2 > produced @ produced:
            e[:2] -= 2.0 / kp[0] * (acc[k, :2] - produced)
        integ = integ + e * ki * dt
    f = np.float32
    lp = {"timestamp": t, **{a: pos[:, i].astype(f) for i, a in enumerate("xyz")},
          **{f"v{a}": vel[:, i].astype(f) for i, a in enumerate("xyz")}, "z_deriv": vel[:, 2].astype(f)}
    lps = {"timestamp": t + 300, **{a: pos_sp[:, i].astype(f) for i, a in enumerate("xyz")},
           **{f"v{a}": vel_sp[:, i].astype(f) for i, a in enumerate("xyz")},
           **{f"acceleration[{i}]": acc[:, i].astype(f) for i in range(3)},
           **{f"thrust[{i}]": thrust[:, i].astype(f) for i in range(3)}}
    traj = {"timestamp": t - 200, **{f"velocity[{i}]": vel_ff[:, i].astype(f) for i in range(3)},
            **{f"acceleration[{i}]": acc_ff[:, i].astype(f) for i in range(3)}}
    hte = {"timestamp": t - 100, "hover_thrust": hover.astype(f), "valid": np.ones(n, bool)}
    topics = {"vehicle_local_position": [lp], "vehicle_local_position_setpoint": [lps], "trajectory_setpoint": [traj],
              "hover_thrust_estimate": [hte]}
    return LogView("synthetic.ulg", topics, p, (1, 15, 0, 255), T0)


def test_the_three_laws_replay_a_flight_they_flew():
    stage = position_stage(_flight())
    assert stage.matched == 1.0 and "hover thrust from hover_thrust_estimate" in stage.note
    assert sorted(stage.channels) == sorted(f"{k}_{a}" for k in ("velocity", "acceleration", "thrust") for a in "xyz")
    for name, c in stage.channels.items():
        assert c.samples == 1500 and c.nrmse < 1e-4 and c.correlation > 0.99999, name


def test_the_flight_reaches_the_limits_the_replay_must_follow():
    # the made-up flight is only a test of the anti-windup and the limits if it reaches them
    log = _flight()
    lps = log.table("vehicle_local_position_setpoint")
    speed = np.hypot(lps["vx"], lps["vy"])
    thrust = np.sqrt(sum(np.asarray(lps[f"thrust[{i}]"], dtype=float) ** 2 for i in range(3)))
    assert speed.max() == pytest.approx(1.0, abs=1e-6) and (speed > 0.999).mean() > 0.05
    assert thrust.max() == pytest.approx(0.6, abs=1e-6) and (thrust > 0.5999).mean() > 0.01


def test_a_wrong_gain_shows():
    log = _flight()
    log.params = Px4Parameters({**PARAMS, "MPC_Z_VEL_P_ACC": 3.0})
    stage = position_stage(log)
    assert stage.channels["acceleration_z"].nrmse > 0.05 and stage.channels["thrust_z"].nrmse < 1e-4


@pytest.mark.parametrize("log, figures", [
    ("battery_brownout.ulg", {"velocity_z": 0.6735, "acceleration_x": 0.04745, "acceleration_y": 0.05594,
                              "acceleration_z": 0.08683, "thrust_x": 0.00129, "thrust_y": 0.00275,
                              "thrust_z": 0.04906}),
    ("sample_px4_events.ulg", {"velocity_z": 0.11153, "acceleration_x": 0.08127, "acceleration_y": 0.07363,
                               "acceleration_z": 0.05117, "thrust_x": 0.00652, "thrust_y": 0.00532,
                               "thrust_z": 0.00771})])
def test_position_stage_on_real_logs(real_logs, log, figures):
    stage = replay_px4(real_logs / "ulog" / log).stages[0]
    assert stage.name == "position"
    for name, nrmse in figures.items():
        assert stage.channels[name].nrmse == pytest.approx(nrmse, abs=1e-4), name
    assert stage.channels["velocity_x"].nrmse < 1e-6 and stage.channels["velocity_y"].nrmse < 1e-6
    # every channel within the 10 % goal but the climb rate, whose worst segment is the takeoff ramp
    assert [n for n, c in stage.channels.items() if c.nrmse > 0.10] == ["velocity_z"]
    takeoff = [f for f in stage.findings if f.startswith("velocity_z")]
    assert len(takeoff) == 1 and "takeoff ramp" in takeoff[0] and "MPC_TKO_RAMP_T 3 s" in takeoff[0]


def test_hover_thrust_step_is_named(real_logs):
    stage = replay_px4(real_logs / "ulog" / "battery_brownout.ulg").stages[0]
    assert ("thrust_z diverges at 13.4-14.4 s (segment NRMSE 37.9%): hover thrust (hover_thrust_estimate) steps "
            "from 0.580 to 0.512") in stage.findings


def test_one_g_is_the_vehicle_gravity():
    from flightlab.control.px4.position import ONE_G

    assert ONE_G == GRAVITY


def test_takeoff_states_are_named_for_the_position_stage_only():
    from flightlab.analysis.px4_replay import causes

    status = {"timestamp": T0 + np.array([0, 2_000_000, 5_000_000, 9_000_000]), "takeoff_state": np.array([3, 4, 5, 3])}
    log = LogView("synthetic.ulg", {"takeoff_status": [status]}, Px4Parameters({"MPC_TKO_RAMP_T": 3.0}),
                  (1, 15, 0, 255), T0)
    assert causes(log, 3.0, 4.0, "position") == [
        "takeoff ramp (2.0-5.0 s, takeoff_status): the climb limit ramps over MPC_TKO_RAMP_T 3 s"]
    assert causes(log, 6.0, 7.0, "position") == []
    assert causes(log, 9.5, 10.5, "position")[0].startswith("not taken off (takeoff_status)")
    assert causes(log, 3.0, 4.0, "attitude") == []
