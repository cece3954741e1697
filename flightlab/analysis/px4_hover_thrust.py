"""hover thrust: PX4's hover thrust estimator (mc_hover_thrust_estimator) replayed on the logged
local position, thrust setpoint and attitude, against the logged ``hover_thrust_estimate``
(flightlab.analysis.px4_replay, docs/px4-replay.md).

On board the estimator runs on every ``vehicle_local_position`` publication while armed and in
the air (in the air from a local position with ``dist_bottom`` > 1 m until the land detector says
landed; reset while disarmed), with the spacing of those publications as its time step. Its
measurement is the vertical acceleration ``-az``, its model input the vertical part of the thrust the
allocator produced, ``-(R(q) (thrust_sp - unallocated))_z`` (``vehicle_thrust_setpoint.xyz``,
``control_allocator_status.unallocated_thrust``, ``vehicle_attitude.q``, the latest of each). Two
channels:

- ``hover_thrust``: the filter run recursively on the logged local positions (a subset of the
  ones the estimator ran on), from the reset of the log's start or of its arming, against the
  logged estimate;
- ``accel_innov``: the measurement model alone at each logged estimate (its acceleration
  interpolated between the logged local positions around its ``timestamp_sample``, the setpoints
  in force then, the previous logged estimate as the hover thrust), against the logged innovation,
  ``acc_up - (g T / T_h - g)`` (positive: the vehicle accelerated up more than the model said).

The law is :mod:`flightlab.control.px4.hover_thrust`, run uncompiled.
"""
from __future__ import annotations

import numpy as np

from flightlab.analysis.px4_log import LogView, hold, publication_period_us, quaternions, stamps, vec
from flightlab.analysis.px4_stages import Stage, compare_channels
from flightlab.control.px4.hover_thrust import (M_HOVER, MEMORY_SIZE, accel_innovation, hover_thrust_bounds,
                                                predict_hover_thrust, reset_hover_thrust, update_hover_thrust)

ARMED = 2
"""vehicle_status.arming_state of an armed vehicle (ARMING_STATE_ARMED)."""

IN_AIR_HEIGHT = 1.0
"""Distance to the ground [m] above which the estimator takes the vehicle to be in the air."""

DT_RANGE = (0.001, 1.0)
"""Time steps [s] outside which the estimator skips a local position."""


def thrust_up(log: LogView, t_us: np.ndarray) -> tuple[np.ndarray, bool]:
    """Vertical thrust the allocator produced at each time [normalised, up] from the latest logged
    thrust setpoint, attitude and unallocated thrust (NaN before the first setpoint or attitude),
    and whether the unallocated thrust was logged (taken as 0 where not)."""
    th, att, cas = log.table("vehicle_thrust_setpoint"), log.table("vehicle_attitude"), log.table(
        "control_allocator_status")
    body, _ = hold(stamps(th), vec(th, "xyz"), t_us)
    has_unallocated = cas is not None and "unallocated_thrust[0]" in cas
    if has_unallocated:
        unallocated, _ = hold(stamps(cas), vec(cas, "unallocated_thrust"), t_us)
        body = body - np.nan_to_num(unallocated)
    q, _ = hold(stamps(att), quaternions(att, "q"), t_us)
    w, x, y, z = q.T
    down = 2.0 * (x * z - w * y) * body[:, 0] + 2.0 * (y * z + w * x) * body[:, 1] \
        + (w * w - x * x - y * y + z * z) * body[:, 2]
    return -down, has_unallocated


def decimation(lp_t: np.ndarray) -> tuple[float, float]:
    """How many local positions the estimator ran on per logged one (the median logged spacing over
    the publication period), and that period [us] (:func:`publication_period_us`)."""
    period = publication_period_us(lp_t)
    return (float(np.median(np.diff(lp_t)) / period) if period > 0 else 1.0), period


def armed(log: LogView, t_us: np.ndarray) -> np.ndarray:
    """Whether vehicle_status said armed at each time (true throughout where it is not logged)."""
    vs = log.table("vehicle_status")
    if vs is None or "arming_state" not in vs:
        return np.ones(len(t_us), dtype=bool)
    state, idx = hold(stamps(vs), np.asarray(vs["arming_state"], dtype=np.float64), t_us)
    return (idx >= 0) & (state == ARMED)


def landed(log: LogView, t_us: np.ndarray) -> np.ndarray:
    """What the land detector last said at each time (not landed before its first sample)."""
    ld = log.table("vehicle_land_detected")
    if ld is None:
        return np.zeros(len(t_us), dtype=bool)
    flag, idx = hold(stamps(ld), np.asarray(ld["landed"], dtype=np.float64), t_us)
    return (idx >= 0) & (flag > 0)


def replay_estimate(log: LogView, t_us: np.ndarray, lp: dict, thrust: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The estimate after each local position ``t_us`` [us] (the estimator's rules for running and
    resetting applied to these samples), and whether the filter updated on it."""
    p = log.params
    hover_param, thr_range = p.at("MPC_THR_HOVER", t_us), p.at("HTE_THR_RANGE", t_us)
    noise, gate, err_init = p.at("HTE_HT_NOISE", t_us), p.at("HTE_ACC_GATE", t_us), p.at("HTE_HT_ERR_INIT", t_us)
    vxy_thr, vz_thr = p.at("HTE_VXY_THR", t_us), p.at("HTE_VZ_THR", t_us)
    acc_up = -np.asarray(lp["az"], dtype=np.float64)
    speed_xy = np.hypot(np.asarray(lp["vx"], dtype=np.float64), np.asarray(lp["vy"], dtype=np.float64))
    speed_z = np.asarray(lp["vz"], dtype=np.float64)
    height = np.asarray(lp["dist_bottom"], dtype=np.float64)
    is_armed, is_landed = armed(log, t_us), landed(log, t_us)
    mem = np.zeros(MEMORY_SIZE)
    reset_hover_thrust(mem, 0, hover_param[0], err_init[0])
    out = np.empty(len(t_us))
    fused = np.zeros(len(t_us), dtype=bool)
    in_air, previous = False, None
    for k in range(len(t_us)):
        if is_landed[k]:
            in_air = False
        elif height[k] > IN_AIR_HEIGHT:
            in_air = True
        dt = (t_us[k] - previous) * 1e-6 if previous is not None else 0.0
        previous = t_us[k]
        if is_armed[k] and in_air and DT_RANGE[0] < dt < DT_RANGE[1] and np.isfinite(acc_up[k]):
            if np.isfinite(thrust[k]):
                lo, hi = hover_thrust_bounds(hover_param[k], thr_range[k])
                update_hover_thrust(mem, 0, dt, acc_up[k], thrust[k], speed_xy[k], speed_z[k], noise[k], gate[k],
                                    vxy_thr[k], vz_thr[k], lo, hi)
                fused[k] = True
            else:   # no thrust setpoint yet: PX4 predicts without fusing
                predict_hover_thrust(mem, 0, dt, noise[k])
        elif not is_armed[k]:
            reset_hover_thrust(mem, 0, hover_param[k], err_init[k])
        out[k] = mem[M_HOVER]
    return out, fused


def hover_thrust_stage(log: LogView) -> Stage:
    """hover thrust (v1.13 and later): the estimator on the logged local positions, and its
    measurement model at each logged estimate."""
    stage = Stage("hover_thrust", "hover_thrust_estimate")
    (hte, lp, _, _), missing = log.tables("hover_thrust_estimate", "vehicle_local_position",
                                            "vehicle_thrust_setpoint", "vehicle_attitude")
    if missing:
        stage.note = "inputs not logged: " + ", ".join(missing)
        return stage
    lp_t = stamps(lp)
    thrust, has_unallocated = thrust_up(log, lp_t)
    estimate, fused = replay_estimate(log, lp_t, lp, thrust)
    hte_t = stamps(hte)
    logged_hover = np.asarray(hte["hover_thrust"], dtype=np.float64)
    replayed_hover, _ = hold(lp_t, estimate, hte_t)
    # the estimator runs (and publishes) as a local position arrives, on the latest thrust setpoint,
    # attitude and allocator status: all taken at the estimate's timestamp (its timestamp_sample is
    # the thrust setpoint's)
    acc_up = -np.interp(hte_t, lp_t, np.asarray(lp["az"], dtype=np.float64))
    previous_hover = np.concatenate([[np.nan], logged_hover[:-1]])
    innov = accel_innovation(acc_up, thrust_up(log, hte_t)[0], previous_hover)  # the scalar law, on arrays
    replayed = np.column_stack([replayed_hover, innov])
    logged = np.column_stack([logged_hover, np.asarray(hte["accel_innov"], dtype=np.float64)])
    published = np.isfinite(logged_hover)
    compare_channels(stage, log.seconds(hte_t), replayed, logged, ["hover_thrust", "accel_innov"], published,
                     np.ones(len(hte_t), dtype=bool))
    air = log.in_air(lp_t)  # matched: the in-air local positions the filter ran on
    stage.matched = float((fused & air).sum() / air.sum()) if air.any() else 0.0
    one_in, period = decimation(lp_t)
    notes = [f"the filter run on the {fused.sum()} logged local positions where the estimator runs (armed, in the "
             f"air), 1 in {one_in:.0f} of those it ran on (published every {period / 1e3:.0f} ms); thrust setpoint, "
             f"attitude and unallocated thrust the latest logged; accel_innov on the local position interpolated at "
             f"each estimate's timestamp, the latest thrust, attitude and allocator status then, and the previous "
             f"logged estimate"]
    if not has_unallocated:
        notes.append("control_allocator_status.unallocated_thrust not logged (taken as 0)")
    stage.note = "; ".join(notes)
    return stage
