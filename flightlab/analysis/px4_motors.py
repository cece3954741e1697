"""Per-motor divergence: each motor's ESC feedback (``esc_status``) against the command it was sent,
relative to the other motors of the same vehicle (flightlab.analysis.px4_replay).

The motors of one multicopter are of one kind, so at the same moment each turns at the same speed
per command as its peers. A motor that stopped, lost its propeller or burnt a winding turns at a
different speed for its command. Per ESC report, a motor's speed per command is divided by the
median over all motors at that report; its median over each window of :data:`WINDOW_S` is the
motor's **relative speed**. Thrust grows with the square of speed, so a motor whose relative speed
leaves [1/sqrt(2), sqrt(2)] gives less than half or more than twice its peers' thrust for the
same command: that is a divergence (:data:`SPEED_LIMITS`), whatever the vehicle or log.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from flightlab.analysis.px4_log import LogView, hold, stamps, vec
from flightlab.analysis.px4_stages import SEGMENT_S, motor_count

WINDOW_S = SEGMENT_S
"""Length [s] of the windows the relative speed is taken over (the stages' segment)."""

SPEED_LIMITS = (2 ** -0.5, 2 ** 0.5)
"""Relative speed outside which a motor diverges: half or twice its peers' thrust per command."""

MOTOR_FUNCTION_FIRST = 101
"""esc_status ``actuator_function`` of motor 1."""


@dataclass
class MotorDivergence:
    """The per-motor comparison of one log.

    Attributes
    ----------
    compared_with : str
        What the commands were compared with (``esc_status`` rpm).
    note : str
        Where the commands came from, or why motors were not compared.
    motors : int
        Motors compared (0 where not compared).
    labels : list of int
        1-based motor number of each compared ESC (the columns of ``speed``).
    worst_motor : int or None
        1-based index of the motor whose relative speed departed most from 1.
    worst_t : float or None
        Start of that window [s from the log's first sample].
    worst_speed : float
        That window's relative speed (1: as its peers).
    diverged : bool
        Whether the worst window is outside :data:`SPEED_LIMITS`.
    onset_t : float or None
        Start of the worst motor's first window outside the limits [s] (the failure's time), None
        where no motor diverges.
    findings : list of str
        One line per diverging motor: first window, relative speed, what the ESC reported.
    t : ndarray
        Window start times [s] (for charts).
    speed : ndarray (windows, motors)
        Relative speed per window and motor (NaN where not compared).
    """

    compared_with: str = "esc_status"
    note: str = ""
    motors: int = 0
    labels: list[int] = field(default_factory=list)
    worst_motor: int | None = None
    worst_t: float | None = None
    worst_speed: float = float("nan")
    diverged: bool = False
    onset_t: float | None = None
    findings: list[str] = field(default_factory=list)
    t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    speed: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))

    def summary(self) -> dict:
        """JSON-ready figures (without the per-window series)."""
        return {"compared_with": self.compared_with, "note": self.note, "motors": self.motors,
                "worst_motor": self.worst_motor, "worst_t": self.worst_t,
                "worst_relative_speed": None if not np.isfinite(self.worst_speed) else self.worst_speed,
                "limits": list(SPEED_LIMITS), "window_s": WINDOW_S, "diverged": self.diverged, "onset_t": self.onset_t,
                "findings": self.findings}

    def text(self) -> str:
        if not self.motors:
            return self.note
        worst = (f"worst: motor {self.worst_motor} at {self.worst_t:.1f} s, relative speed {self.worst_speed:.2f}"
                 if self.worst_motor else "no window with every motor spinning")
        verdict = f"diverges from {self.onset_t:.1f} s" if self.diverged else "within"
        return (f"{self.note}; {worst} ({verdict} [{SPEED_LIMITS[0]:.3f}, {SPEED_LIMITS[1]:.3f}] over "
                f"{WINDOW_S:g}-s windows)")


def esc_commands(log: LogView, esc: dict, n: int) -> tuple[np.ndarray | None, str, dict[int, int]]:
    """(reports, ESCs) command each motor's ESC was sent at its report, where it came from, and
    ESC index -> 1-based motor number: the report's own ``esc_setpoint_raw`` (firmware before
    v1.13; ESC i drives motor i + 1), else the logged ``actuator_motors`` of the ESC's
    ``actuator_function`` held at the report (ESCs of other functions left out); None where
    neither is logged."""
    if all(f"esc[{i}].esc_setpoint_raw" in esc for i in range(n)):
        raw = np.column_stack([np.asarray(esc[f"esc[{i}].esc_setpoint_raw"], dtype=np.float64) for i in range(n)])
        if np.any(raw > 0):
            return raw, "esc_status.esc_setpoint_raw", {i: i + 1 for i in range(n)}
    am = log.table("actuator_motors")
    if am is None or not all(f"esc[{i}].actuator_function" in esc for i in range(n)):
        return None, "no command per ESC logged (esc_setpoint_raw, or actuator_function with actuator_motors)", {}
    count = motor_count(log)
    motors, idx = hold(stamps(am), vec(am, "control", count), stamps(esc))
    columns, labels = [], {}
    for i in range(n):
        motor = np.asarray(esc[f"esc[{i}].actuator_function"], dtype=np.int64) - MOTOR_FUNCTION_FIRST
        ok = (motor >= 0) & (motor < count) & (idx >= 0)
        if not ok.any():
            continue
        column = np.full(len(idx), np.nan)
        column[ok] = motors[np.flatnonzero(ok), motor[ok]]
        columns.append(column)
        labels[i] = int(np.max(motor[ok])) + 1
    if not columns:
        return None, "no ESC has a motor function (esc_status actuator_function)", {}
    return np.column_stack(columns), "actuator_motors of each ESC's actuator_function", labels


def esc_reports(esc: dict, rows: np.ndarray, motor: int) -> list[str]:
    """What an ESC said of itself in the report rows: error count growth since the report before
    them, state or failure flags."""
    said = []
    errors = esc.get(f"esc[{motor}].esc_errorcount")
    if errors is not None and rows.any():
        before = max(int(np.flatnonzero(rows)[0]) - 1, 0)  # the count at the report before the rows
        grown = int(np.max(np.asarray(errors)[rows])) - int(np.asarray(errors)[before])
        if grown > 0:
            said.append(f"{grown} ESC errors")
    for name in ("failures", "esc_state"):
        flags = esc.get(f"esc[{motor}].{name}")
        if flags is not None and rows.any():
            bits = int(np.bitwise_or.reduce(np.asarray(flags, dtype=np.int64)[rows]))
            if bits:
                said.append(f"esc_status {name} {bits:#x}")
    return said


def motor_divergence(log: LogView) -> MotorDivergence:
    """Compare each motor's ESC speed with its command, relative to its peers (module docstring)."""
    esc = log.table("esc_status")
    if esc is None or "esc[0].esc_rpm" not in esc:
        return MotorDivergence(note="not compared: esc_status (ESC feedback) not logged")
    count = int(np.max(esc["esc_count"])) if "esc_count" in esc else 0
    n = min(count, sum(1 for i in range(8) if f"esc[{i}].esc_rpm" in esc))
    if n < 2:
        return MotorDivergence(note=f"not compared: esc_status reports {n} ESC (a motor is compared with its peers)")
    command, source, motor_of = esc_commands(log, esc, n)
    if command is None:
        return MotorDivergence(note=f"not compared: {source}")
    escs, labels = list(motor_of), list(motor_of.values())
    n = len(escs)
    t_us = stamps(esc)
    rpm = np.column_stack([np.asarray(esc[f"esc[{i}].esc_rpm"], dtype=np.float64) for i in escs])
    if not np.any(rpm > 0):
        return MotorDivergence(note=f"not compared: esc_rpm is zero in every report of the {n} motor ESCs "
                                    "(no speed feedback)")
    commanded = (command > 0).all(axis=1) & np.isfinite(rpm).all(axis=1) & log.in_air(t_us)
    per_command = np.where(commanded[:, None], rpm / np.where(command > 0, command, np.nan), np.nan)
    peers = np.median(per_command, axis=1)
    spinning = commanded & (peers > 0)  # a stopped motor counts (relative speed 0); stopped peers do not
    relative = np.where(spinning[:, None], per_command / np.where(spinning, peers, 1.0)[:, None], np.nan)
    t_s = log.seconds(t_us)
    window = np.floor(t_s / WINDOW_S).astype(np.int64)
    starts = np.unique(window[spinning]) if spinning.any() else np.zeros(0, dtype=np.int64)
    speed = np.full((len(starts), n), np.nan)
    for k, w in enumerate(starts):
        rows = spinning & (window == w)
        speed[k] = np.median(relative[rows], axis=0)
    result = MotorDivergence(note=f"{n} ESCs, {int(spinning.sum())} of {len(t_us)} reports in air with every motor "
                                  f"commanded and their median turning; speed per command from esc_rpm over {source}",
                             motors=n, labels=labels, t=starts * WINDOW_S, speed=speed)
    if not len(starts):
        return result
    with np.errstate(divide="ignore"):
        off = np.abs(np.log(speed))  # a stopped motor is infinitely off
    k, m = np.unravel_index(int(np.nanargmax(off)), off.shape)
    result.worst_motor, result.worst_t, result.worst_speed = labels[m], float(starts[k] * WINDOW_S), float(speed[k, m])
    lo, hi = SPEED_LIMITS
    result.diverged = not lo <= result.worst_speed <= hi
    for m in range(n):
        out = np.flatnonzero((speed[:, m] < lo) | (speed[:, m] > hi))
        if not len(out):
            continue
        first = float(starts[out[0]] * WINDOW_S)
        if labels[m] == result.worst_motor:
            result.onset_t = first
        rows = spinning & (window >= starts[out[0]])
        said = esc_reports(esc, rows, escs[m])
        result.findings.append(f"motor {labels[m]} diverges from {first:.1f} s: relative speed {speed[out[0], m]:.2f} "
                               f"in {len(out)} of {len(starts)} windows" + (f"; {', '.join(said)}" if said else ""))
    return result
