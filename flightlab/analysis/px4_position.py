"""position -> thrust: PX4's PositionControl (mc_pos_control, v1.13 and later) replayed on the
logged local position and setpoints (flightlab.analysis.px4_replay, docs/px4-replay.md).

``vehicle_local_position_setpoint`` carries one run of PositionControl: its position setpoint, the
velocity setpoint the P loop on position gave, the acceleration the velocity PID gave, and the
thrust vector. Each of the three laws is fed its logged inputs and compared with its logged output:

- P on position (``velocity``): the logged position setpoint and local position, the feed-forward
  velocity of ``trajectory_setpoint`` in force, MPC_XY_P / MPC_Z_P, limited to MPC_XY_VEL_MAX and
  MPC_Z_VEL_MAX_UP / _DN;
- PID on velocity (``acceleration``): the logged velocity setpoint and velocity, the feed-forward
  acceleration of ``trajectory_setpoint``, MPC_*_VEL_P/I/D_ACC, the derivative of the logged
  velocity through MPC_VELD_LP at the logged spacing; the integrator (not logged) taken
  back from the first compared sample of each airborne span and advanced with PX4's anti-windup
  and hover-thrust compensation;
- acceleration -> thrust (``thrust``): the logged acceleration setpoint and hover thrust
  (``hover_thrust_estimate`` with MPC_USE_HTE, else MPC_THR_HOVER), MPC_TILTMAX_AIR, MPC_THR_MIN /
  _MAX / _XY_MARG, MPC_ACC_DECOUPLE.

The laws are the simulator's (:func:`flightlab.control.px4.position.velocity_setpoint`,
:func:`~flightlab.control.px4.position.acceleration_to_thrust`), run uncompiled.
"""
from __future__ import annotations

import numpy as np

from flightlab.analysis.px4_log import LogView, hold, publication_period_us, setpoint_in_force, stamps, vec
from flightlab.analysis.px4_stages import Stage, compare_channels, share
from flightlab.control.px4.position import ONE_G as GRAVITY
from flightlab.control.px4.position import acceleration_to_thrust, velocity_setpoint

AXES = ("x", "y", "z")


def _fields(table: dict, names: tuple[str, ...]) -> np.ndarray:
    return np.column_stack([np.asarray(table[n], dtype=np.float64) for n in names])


def hover_thrust(log: LogView, t_us: np.ndarray) -> tuple[np.ndarray, str]:
    """The hover thrust PositionControl used at each time [normalised], and where it came from."""
    hte = log.table("hover_thrust_estimate")
    if log.params.at("MPC_USE_HTE", t_us).max() > 0 and hte is not None:
        valid = np.asarray(hte.get("valid", np.ones(len(hte["timestamp"]))), dtype=bool)
        held, idx = hold(stamps(hte)[valid], np.asarray(hte["hover_thrust"], dtype=np.float64)[valid], t_us)
        return np.where(idx >= 0, held, log.params.at("MPC_THR_HOVER", t_us)), "hover_thrust_estimate"
    return log.params.at("MPC_THR_HOVER", t_us), "MPC_THR_HOVER"


def replay_velocity(log: LogView, t: np.ndarray, pos: np.ndarray, pos_sp: np.ndarray, vel_ff: np.ndarray
                    ) -> np.ndarray:
    """(n, 3) velocity setpoint of the P loop on position; a NaN setpoint contributes nothing
    (ControlMath::addIfNotNan), NaN where neither position nor feed-forward is set."""
    p = log.params
    kp_xy, kp_z = p.at("MPC_XY_P", t), p.at("MPC_Z_P", t)
    vmax, up, down = p.at("MPC_XY_VEL_MAX", t), p.at("MPC_Z_VEL_MAX_UP", t), p.at("MPC_Z_VEL_MAX_DN", t)
    out = np.full((len(t), 3), np.nan)
    ok = (np.isfinite(pos_sp) | np.isfinite(vel_ff)).all(axis=1) & np.isfinite(pos).all(axis=1)
    held_sp = np.where(np.isfinite(pos_sp), pos_sp, pos)  # no position term where the setpoint is NaN
    args = np.hstack([pos, held_sp, np.nan_to_num(vel_ff), np.column_stack([kp_xy, kp_z, vmax, up, down])])
    for k in np.flatnonzero(ok):
        out[k] = velocity_setpoint(*args[k].tolist())
    return out


def controlled_velocity(log: LogView, t_us: np.ndarray, state: np.ndarray, pos_sp: np.ndarray, vel_ff: np.ndarray
                        ) -> np.ndarray:
    """(n, 3) velocity the PID reads: the logged one, its vertical part blended towards the altitude's
    derivative (``z_deriv``, less biased) where a climb rate is asked without an altitude setpoint,
    fully from MPC_LAND_SPEED on (MulticopterPositionControl::Run)."""
    vel = state[:, 3:6].copy()
    asked = ~np.isfinite(pos_sp[:, 2]) & np.isfinite(vel_ff[:, 2]) & (np.abs(vel_ff[:, 2]) > np.finfo(np.float32).eps)
    weight = np.minimum(np.abs(np.nan_to_num(vel_ff[:, 2])) / log.params.at("MPC_LAND_SPEED", t_us), 1.0)
    blended = state[:, 9] * weight + vel[:, 2] * (1.0 - weight)
    vel[:, 2] = np.where(asked & np.isfinite(state[:, 9]), blended, vel[:, 2])
    return vel


def velocity_derivative(log: LogView, t_us: np.ndarray, vel: np.ndarray) -> np.ndarray:
    """(n, 3) velocity derivative the D term reads [m/s^2]: the difference quotient of the logged
    velocity through MPC_VELD_LP's first-order low-pass (the simulator's law) at the logged spacing."""
    cutoff = log.params.at("MPC_VELD_LP", t_us)
    out = np.zeros_like(vel)
    for k in range(1, len(t_us)):
        dt = (t_us[k] - t_us[k - 1]) * 1e-6
        slope = (vel[k] - vel[k - 1]) / dt if dt > 0 else out[k - 1]
        alpha = dt / (dt + 1.0 / (2.0 * np.pi * cutoff[k])) if cutoff[k] > 0 else 1.0
        previous = np.nan_to_num(out[k - 1])
        out[k] = np.where(np.isfinite(slope), previous + alpha * (slope - previous), np.nan)
    return out


def replay_acceleration(log: LogView, t: np.ndarray, vel_sp: np.ndarray, vel: np.ndarray, accel: np.ndarray,
                        acc_ff: np.ndarray, hover: np.ndarray, logged: np.ndarray, air: np.ndarray) -> np.ndarray:
    """(n, 3) acceleration setpoint of the velocity PID [m/s^2, NED].

    The integrator starts, at the first airborne sample of each span with every input, as the
    logged acceleration less the P, D and feed-forward terms; over each logged interval it
    integrates the held error with PX4's vertical and horizontal anti-windup, and takes the
    hover-thrust changes as PositionControl::updateHoverThrust does.
    """
    p = log.params
    kp = np.column_stack([p.at("MPC_XY_VEL_P_ACC", t)] * 2 + [p.at("MPC_Z_VEL_P_ACC", t)])
    ki = np.column_stack([p.at("MPC_XY_VEL_I_ACC", t)] * 2 + [p.at("MPC_Z_VEL_I_ACC", t)])
    kd = np.column_stack([p.at("MPC_XY_VEL_D_ACC", t)] * 2 + [p.at("MPC_Z_VEL_D_ACC", t)])
    limits = np.column_stack([np.radians(p.at("MPC_TILTMAX_AIR", t)), p.at("MPC_THR_MIN", t),
                              p.at("MPC_THR_MAX", t), p.at("MPC_THR_XY_MARG", t), p.at("MPC_ACC_DECOUPLE", t)])
    error = vel_sp - vel
    ff = np.nan_to_num(acc_ff)
    ok = air & np.isfinite(error).all(axis=1) & np.isfinite(accel).all(axis=1)
    out = np.full((len(t), 3), np.nan)
    integ = None
    for k in range(len(t)):
        if not ok[k]:
            integ = None
            continue
        pd = ff[k] + kp[k] * error[k] - kd[k] * accel[k]
        if integ is None:
            if not np.isfinite(logged[k]).all():
                continue
            integ = logged[k] - pd
        elif hover[k] != hover[k - 1]:
            a_z = out[k - 1, 2]
            integ[2] += (a_z - GRAVITY) * hover[k - 1] / hover[k] + GRAVITY - a_z
        integ[2] = min(max(integ[2], -GRAVITY), GRAVITY)
        acc = pd + integ
        out[k] = acc
        if k + 1 == len(t):
            break
        tilt, thr_min, thr_max, margin, decouple = limits[k]
        tx, ty, _, tz_free = acceleration_to_thrust(*acc, hover[k], tilt, thr_min, thr_max, margin, decouple)
        e = error[k].copy()
        if (tz_free >= -thr_min and e[2] >= 0.0) or (tz_free <= -thr_max and e[2] <= 0.0):
            e[2] = 0.0
        produced = np.array([tx, ty]) * GRAVITY / hover[k]
        if acc[0] ** 2 + acc[1] ** 2 > produced @ produced:
            e[:2] -= 2.0 / kp[k, 0] * (acc[:2] - produced)
        integ = integ + e * ki[k] * (t[k + 1] - t[k]) * 1e-6
    return out


def replay_thrust(log: LogView, t: np.ndarray, acc: np.ndarray, hover: np.ndarray) -> np.ndarray:
    """(n, 3) thrust vector [normalised, NED] of the logged acceleration setpoints."""
    p = log.params
    tilt = np.radians(p.at("MPC_TILTMAX_AIR", t))
    thr_min, thr_max = p.at("MPC_THR_MIN", t), p.at("MPC_THR_MAX", t)
    margin, decouple = p.at("MPC_THR_XY_MARG", t), p.at("MPC_ACC_DECOUPLE", t)
    out = np.full((len(t), 3), np.nan)
    args = np.column_stack([acc, hover, tilt, thr_min, thr_max, margin, decouple])
    for k in np.flatnonzero(np.isfinite(args).all(axis=1)):
        out[k] = acceleration_to_thrust(*args[k].tolist())[:3]
    return out


def position_stage(log: LogView) -> Stage:
    """position -> thrust (v1.13 and later): PositionControl's three laws on their logged inputs."""
    stage = Stage("position", "vehicle_local_position_setpoint")
    (lp, lps, traj), missing = log.tables("vehicle_local_position", "vehicle_local_position_setpoint",
                                          "trajectory_setpoint")
    if not missing and "acceleration[0]" not in lps:
        missing.append("vehicle_local_position_setpoint.acceleration (firmware before v1.13)")
    if missing:
        stage.note = "inputs not logged: " + ", ".join(missing)
        return stage
    t = stamps(lps)
    if len(t) < 3:
        stage.note = f"not compared: {len(t)} vehicle_local_position_setpoint samples (position control did not run)"
        return stage
    lp_t = stamps(lp)
    lp_state = _fields(lp, ("x", "y", "z", "vx", "vy", "vz"))
    z_deriv = np.asarray(lp.get("z_deriv", lp["vz"]), dtype=np.float64)[:, None]
    state, idx = hold(lp_t, np.hstack([lp_state, velocity_derivative(log, lp_t, lp_state[:, 3:6]), z_deriv]), t)
    age = t - lp_t[np.maximum(idx, 0)]
    state_fresh = (idx >= 0) & (age <= publication_period_us(lp_t))
    traj_t = stamps(traj)
    period = publication_period_us(traj_t)
    vel_ff, ff_fresh = setpoint_in_force(traj_t, vec(traj, "velocity"), t, period)
    acc_ff, _ = setpoint_in_force(traj_t, vec(traj, "acceleration"), t, period)
    pos_sp, vel_sp = _fields(lps, ("x", "y", "z")), _fields(lps, ("vx", "vy", "vz"))
    acc_logged, thrust_logged = vec(lps, "acceleration"), vec(lps, "thrust")
    hover, hover_from = hover_thrust(log, t)
    air = log.in_air(t)
    seconds = log.seconds(t)
    velocity = replay_velocity(log, t, state[:, 0:3], pos_sp, vel_ff)
    acceleration = replay_acceleration(log, t, vel_sp, controlled_velocity(log, t, state, pos_sp, vel_ff),
                                       state[:, 6:9], acc_ff, hover, acc_logged, air & state_fresh)
    thrust = replay_thrust(log, t, acc_logged, hover)
    replayed = np.hstack([velocity, acceleration, thrust])
    logged = np.hstack([vel_sp, acc_logged, thrust_logged])
    names = [f"{kind}_{a}" for kind in ("velocity", "acceleration", "thrust") for a in AXES]
    exact = np.column_stack([state_fresh & ff_fresh] * 6 + [np.ones(len(t), bool)] * 3)
    for i, name in enumerate(names):
        compare_channels(stage, seconds, replayed[:, i:i + 1], logged[:, i:i + 1], [name], air, exact[:, i])
    stage.matched = float((air & state_fresh).sum() / air.sum()) if air.any() else 0.0
    stage.note = (f"{share(state_fresh, air)} of the in-air setpoints follow a logged local position, "
                  f"{share(state_fresh & ff_fresh, air)} also a logged trajectory_setpoint (velocity: the others "
                  f"interpolated, in all_samples); integrator taken back from the first logged acceleration of "
                  f"each airborne span; D term on the logged velocity's difference quotient through MPC_VELD_LP; "
                  f"hover thrust from {hover_from}")
    return stage

