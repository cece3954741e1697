"""Replay PX4's multicopter cascade stage by stage against what the firmware logged.

Each stage is fed the logged inputs of that stage and its output is compared with the logged
output at the logged sample times (docs/px4-replay.md):

=========================  ==========================================  ===============================
stage                      inputs (logged)                             compared with
=========================  ==========================================  ===============================
position -> thrust         vehicle_local_position, trajectory_setpoint,  vehicle_local_position_setpoint
                           hover_thrust_estimate                        (velocity, acceleration, thrust)
attitude -> rates          vehicle_attitude, vehicle_attitude_setpoint  vehicle_rates_setpoint
rates -> torque            vehicle_angular_velocity, rates setpoint,    vehicle_torque_setpoint
                           rate_ctrl_status, control_allocator_status   (actuator_controls_0 before
                                                                        v1.13)
allocation -> motors       vehicle_torque/thrust_setpoint               actuator_motors
motors -> outputs          actuator_motors                              actuator_outputs
hover thrust               vehicle_local_position, vehicle_thrust_      hover_thrust_estimate
                           setpoint, vehicle_attitude, control_         (hover_thrust, accel_innov)
                           allocator_status
=========================  ==========================================  ===============================

Figures are taken over the in-air span (``vehicle_land_detected.landed`` false).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flightlab.analysis.px4_hover_thrust import decimation, hover_thrust_stage
from flightlab.analysis.px4_log import LogView, log_view, stamps, version_text
from flightlab.analysis.px4_motors import MotorDivergence, motor_divergence
from flightlab.analysis.px4_position import position_stage
from flightlab.analysis.px4_stages import (SEGMENT_S, Stage, allocation_stage, attitude_stage, output_stage,
                                           rate_stage)
from flightlab.registry import PX4_CASCADE


GOALS = {"position": 0.10, "attitude": 0.10, "rate": {"roll": 0.05, "pitch": 0.05, "yaw": 0.10}, "allocation": 0.03,
         "output": 0.01, "hover_thrust": 0.10}
"""NRMSE goals per stage (v1.13 and later)."""


FAILURE_FLAGS = ("fd_roll", "fd_pitch", "fd_alt", "fd_ext", "fd_arm_escs", "fd_battery", "fd_imbalanced_prop",
                 "fd_motor")


FAILURE_BITS = ("roll", "pitch", "alt", "ext", "arm_esc", "battery", "imbalanced_prop", "motor")
"""Bits of vehicle_status.failure_detector_status (firmware before failure_detector_status had a topic)."""


NOT_RUN_IN = {"attitude": {10: "the rates setpoint comes from the sticks"}}
"""Stage -> nav_state values in which that stage's controller does not run, and why."""


def modes_not_run(log: LogView, stage: str, lo: int, hi: int) -> list[str]:
    """The modes of [lo, hi) [us] in which the stage's controller does not run, and fixed-wing flight."""
    from flightlab.io.px4 import NAV_STATES

    vs = log.table("vehicle_status")
    if vs is None or "nav_state" not in vs:
        return []
    t = stamps(vs)
    rows = (t >= lo) & (t < hi)
    before = np.flatnonzero(t < lo)
    states = set(np.asarray(vs["nav_state"], dtype=np.int64)[rows].tolist())
    if len(before):
        states.add(int(vs["nav_state"][before[-1]]))
    found = [f"mode {NAV_STATES.get(s, s)}: {why}" for s, why in NOT_RUN_IN.get(stage, {}).items() if s in states]
    if not log.rotary_wing(np.array([lo, hi - 1])).all():
        found.append("flew as a fixed wing (vehicle_status): the multicopter cascade does not run")
    return found


TAKEOFF_RAMPUP = 4
"""takeoff_status.takeoff_state of the takeoff ramp (TAKEOFF_STATE_RAMPUP)."""


def takeoff_ramp(log: LogView, stage: str, lo: int, hi: int) -> list[str]:
    """The takeoff state in [lo, hi) [us] for the position stage: before the ramp mc_pos_control
    asks for no thrust; in the ramp it ramps the climb limit from below zero (MPC_TKO_RAMP_T) and
    drops the vertical acceleration feed-forward, which the replay's limits do not."""
    ts = log.table("takeoff_status")
    if stage != "position" or ts is None:
        return []
    t = stamps(ts)
    state = np.asarray(ts["takeoff_state"], dtype=np.int64)
    inside = np.flatnonzero((t >= lo) & (t < hi))
    before = np.flatnonzero(t < lo)
    states = state[np.concatenate([before[-1:], inside])]
    found = []
    if np.any(states < TAKEOFF_RAMPUP):
        found.append("not taken off (takeoff_status): mc_pos_control asks no thrust (a 100 m/s^2 descent) and "
                     "resets its integrator")
    if np.any(states == TAKEOFF_RAMPUP):
        ramp = t[(state == TAKEOFF_RAMPUP) & (t < hi)]
        start = ramp[ramp <= max(lo, ramp[0])][-1]
        after = t[(t > start) & (state != TAKEOFF_RAMPUP)]
        end = f"{(after[0] - log.t0_us) * 1e-6:.1f}" if len(after) else "the end"
        found.append(f"takeoff ramp ({(start - log.t0_us) * 1e-6:.1f}-{end} s, takeoff_status): the climb limit "
                     f"ramps over MPC_TKO_RAMP_T {log.params.get('MPC_TKO_RAMP_T'):g} s")
    return found


HOVER_STEP = 0.01
"""A change of the hover thrust estimate [normalised] within a segment that the position stage names:
the estimate is logged at a lower rate than mc_pos_control reads it."""


def hover_change(log: LogView, stage: str, lo: int, hi: int) -> list[str]:
    """A step of the valid hover thrust estimate in [lo, hi) [us] (position stage)."""
    from flightlab.analysis.px4_position import hover_thrust

    if stage != "position" or log.table("hover_thrust_estimate") is None:
        return []
    hte = log.table("hover_thrust_estimate")
    t = stamps(hte)
    rows = np.concatenate([np.flatnonzero(t < lo)[-1:], np.flatnonzero((t >= lo) & (t < hi))])
    if len(rows) < 2:
        return []
    hover, source = hover_thrust(log, t[rows])
    if source != "hover_thrust_estimate" or np.ptp(hover) < HOVER_STEP:
        return []
    return [f"hover thrust ({source}) steps from {hover[0]:.3f} to {hover[-1]:.3f}"]


def estimator_inputs(log: LogView, stage: str, lo: int, hi: int) -> list[str]:
    """What the hover thrust estimator logged of [lo, hi) [us] (hover thrust stage): the share of its
    local positions in the log, its acceleration noise and the estimate's variance."""
    hte, lp = log.table("hover_thrust_estimate"), log.table("vehicle_local_position")
    if stage != "hover_thrust" or hte is None or lp is None:
        return []
    t = stamps(hte)
    rows = (t >= lo) & (t < hi) & np.isfinite(np.asarray(hte["hover_thrust_var"], dtype=np.float64))
    if not rows.any():
        return []
    one_in, _ = decimation(stamps(lp))
    noise = np.sqrt(np.mean(np.asarray(hte["accel_noise_var"], dtype=np.float64)[rows]))
    var = np.asarray(hte["hover_thrust_var"], dtype=np.float64)[rows]
    return [f"1 in {one_in:.0f} of the estimator's local positions logged, acceleration noise {noise:.2g} m/s^2 "
            f"RMS (accel_noise_var), hover_thrust_var {var[0]:.1e} -> {var[-1]:.1e}"]


def causes(log: LogView, t0_s: float, t1_s: float, stage: str) -> list[str]:
    """What the log says about the span [t0, t1) [s]: failure detector flags, allocator saturation,
    parameter changes, a mode in which ``stage`` does not run."""
    lo, hi = log.t0_us + int(t0_s * 1e6), log.t0_us + int(t1_s * 1e6)
    found = (modes_not_run(log, stage, lo, hi) + takeoff_ramp(log, stage, lo, hi) + hover_change(log, stage, lo, hi)
             + estimator_inputs(log, stage, lo, hi))
    fd = log.table("failure_detector_status")
    if fd is not None:
        rows = (stamps(fd) >= lo) & (stamps(fd) < hi)
        flags = [f for f in FAILURE_FLAGS if f in fd and np.any(np.asarray(fd[f])[rows])]
        mask = int(np.bitwise_or.reduce(np.asarray(fd["motor_failure_mask"], dtype=np.int64)[rows])) \
            if "motor_failure_mask" in fd and rows.any() else 0
        if flags or mask:
            found.append("failure detector: " + ", ".join(flags) + (f" (motor mask {mask:#x})" if mask else ""))
    vs = log.table("vehicle_status")
    if vs is not None and "failure_detector_status" in vs:
        rows = (stamps(vs) >= lo) & (stamps(vs) < hi)
        bits = int(np.bitwise_or.reduce(np.asarray(vs["failure_detector_status"], dtype=np.int64)[rows])) \
            if rows.any() else 0
        named = [name for bit, name in enumerate(FAILURE_BITS) if bits & (1 << bit)]
        if named:
            found.append("vehicle_status failure detector: " + ", ".join(named))
    cas = log.table("control_allocator_status")
    if cas is not None and "torque_setpoint_achieved" in cas:
        rows = (stamps(cas) >= lo) & (stamps(cas) < hi)
        missed = np.asarray(cas["torque_setpoint_achieved"])[rows] == 0
        if missed.any():
            found.append(f"allocator saturated: torque not achieved in {missed.mean():.0%} of its samples")
    for t, name, value in log.params.changed_between(lo, hi):
        found.append(f"parameter {name} set to {value:g} at {(t - log.t0_us) * 1e-6:.1f} s")
    return found


def add_findings(log: LogView, stage: Stage, goal: float | dict) -> None:
    """Name what the log shows in each channel's worst segment where it is more than twice the goal."""
    for name, c in stage.channels.items():
        limit = goal[name] if isinstance(goal, dict) else goal
        if c.worst_nrmse > 2 * limit:
            said = causes(log, c.worst_t, c.worst_t + SEGMENT_S, stage.name)
            stage.findings.append(f"{name} diverges at {c.worst_t:.1f}-{c.worst_t + SEGMENT_S:.1f} s "
                                  f"(segment NRMSE {c.worst_nrmse:.1%}): " + ("; ".join(said) or "the log names no cause"))


@dataclass
class Px4Replay:
    """Every stage's comparison for one log.

    Attributes
    ----------
    source : str
    version : str
        Firmware version the log names (``v1.15.1``), or ``unknown``.
    stages : list of Stage
    motors : MotorDivergence
        Each motor's ESC feedback against its command (:mod:`flightlab.analysis.px4_motors`).
    """

    source: str
    version: str
    stages: list[Stage]
    motors: MotorDivergence

    def summary(self) -> dict:
        """JSON-ready figures of every stage and channel."""
        def channels(d):
            return {k: vars(v) for k, v in d.items()}
        return {"source": self.source, "controller": PX4_CASCADE, "firmware": self.version,
                "goals": GOALS,
                "stages": {s.name: {"compared_with": s.compared_with, "note": s.note, "findings": s.findings,
                                    "matched": s.matched, "channels": channels(s.channels),
                                    "all_samples": channels(s.all_samples)}
                           for s in self.stages},
                "motors": self.motors.summary()}

    def text(self) -> str:
        """The stage table: one line per stage and channel, notes and findings below each stage."""
        lines = [f"{self.source}: PX4 {self.version}, stage-by-stage replay (in-air samples with logged inputs)",
                 f"{'stage':<12} {'channel':<12} {'samples':>7} {'NRMSE':>8} {'RMSE':>10} {'corr':>7} "
                 f"{'worst at [s]':>12} {'worst NRMSE':>11}"]
        for s in self.stages:
            for name, c in s.channels.items():
                lines.append(f"{s.name:<12} {name:<12} {c.samples:>7} {c.nrmse:>8.2%} {c.rmse:>10.4g} "
                             f"{c.correlation:>7.4f} {c.worst_t:>12.1f} {c.worst_nrmse:>11.2%}")
            lines.append(f"{s.name:<12} {'':<12} {s.note}")
            lines.extend(f"{s.name:<12} {'':<12} finding: {f}" for f in s.findings)
        lines.append(f"{'motors':<12} {'':<12} {self.motors.text()}")
        lines.extend(f"{'motors':<12} {'':<12} finding: {f}" for f in self.motors.findings)
        return "\n".join(lines)


def replay_px4(path: str | Path) -> Px4Replay:
    """Replay PX4's cascade on a ULog file, stage by stage.

    Raises
    ------
    LogFormatError, MissingDataError
        As :func:`log_view`.
    """
    log = log_view(path)
    other = log.flown_by_other()
    stages = []
    for func in (position_stage, attitude_stage, rate_stage, allocation_stage, output_stage, hover_thrust_stage):
        if other:
            stage = Stage(func.__name__.removesuffix("_stage"), "",
                          note=f"not compared: simulated with {other}, not PX4's cascade")
        else:
            stage = func(log)
            add_findings(log, stage, GOALS[stage.name])
        stages.append(stage)
    return Px4Replay(str(path), version_text(log.version), stages, motor_divergence(log))
