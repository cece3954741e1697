"""What ``motor_failure.ulg`` shows of its motors and its flight (docs/px4-replay.md, "Per-motor
divergence"): the figures behind "no motor fails in this log".

    python bench/motor_failure.py [LOG]    (default: $FLIGHTLAB_REAL_LOGS or ../shared/real_logs, ulog/motor_failure.ulg)

Per 1-s window (the replay's) from take-off to landing: the horizontal speed
(``vehicle_local_position``), the largest roll and pitch (``vehicle_attitude``), each motor's ESC
command over the median of the four (the UAVCAN ``actuator_outputs`` instance), each ESC's current
per squared speed over the median (torque, so current, grows with the square of speed: a
propeller that slips or is lost draws far less at the same speed) and the pitch-rate integrator
(``rate_ctrl_status``); then the windows where a motor's current per squared speed is below half
its peers', the ESC temperatures, error counts and states, the mode changes, the landing, the
failure flags of ``vehicle_status`` and the logged messages.
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np
from pyulog import ULog

from flightlab.frames import quaternion_to_euler

WINDOW_S = 1.0


def _default_log() -> Path:
    root = Path(os.environ.get("FLIGHTLAB_REAL_LOGS", Path(__file__).resolve().parents[2] / "shared" / "real_logs"))
    return root / "ulog" / "motor_failure.ulg"


def main() -> None:
    log = ULog(str(sys.argv[1] if len(sys.argv) > 1 else _default_log()))
    t0 = log.start_timestamp
    data = {(d.name, d.multi_id): d.data for d in log.data_list}

    def sec(table):
        return (table["timestamp"] - t0) / 1e6

    pos, esc, rates = data[("vehicle_local_position", 0)], data[("esc_status", 0)], data[("rate_ctrl_status", 0)]
    att = data[("vehicle_attitude", 0)]
    outputs = next(d for (name, _), d in data.items() if name == "actuator_outputs" and np.max(d["output[0]"]) > 2100)
    tp, te, tr, to, ta = sec(pos), sec(esc), sec(rates), sec(outputs), sec(att)
    command = np.column_stack([outputs[f"output[{i}]"] for i in range(4)]).astype(float)
    rpm = np.column_stack([esc[f"esc[{i}].esc_rpm"] for i in range(4)]).astype(float)
    current = np.column_stack([esc[f"esc[{i}].esc_current"] for i in range(4)]).astype(float)
    per_speed = current / np.maximum(rpm, 1.0) ** 2
    roll, pitch = (np.degrees(a) for a in quaternion_to_euler(*(att[f"q[{i}]"] for i in range(4)))[:2])
    land = data[("vehicle_land_detected", 0)]
    flying = sec(land)[np.asarray(land["landed"]) == 0]
    start, end = float(flying[0]), float(sec(land)[-1])
    print(f"{'t [s]':>5s} {'speed':>6s} {'|roll|':>6s} {'|pitch|':>7s}  command / median   current/speed^2 / median  "
          "pitch integ")
    low = []
    for w in np.arange(np.floor(start), end, WINDOW_S):
        mp, mo, me, mr, ma = ((x >= w) & (x < w + WINDOW_S) for x in (tp, to, te, tr, ta))
        commanded = mo & (np.median(command, axis=1) > 0)
        if not (mp.any() and commanded.any() and me.any() and ma.any()):
            continue
        speed = float(np.hypot(pos["vx"][mp], pos["vy"][mp]).mean())
        cmd = np.median(command[commanded] / np.median(command[commanded], axis=1, keepdims=True), axis=0)
        cur = np.median(per_speed[me] / np.median(per_speed[me], axis=1, keepdims=True), axis=0)
        integ = float(rates["pitchspeed_integ"][mr].mean()) if mr.any() else float("nan")
        reports = np.flatnonzero(me)
        for i in np.flatnonzero(cur < 0.5):
            k = reports[int(np.argmin(current[reports, i]))]   # the report of the least current
            low.append((float(w), i + 1, float(cur[i]), rpm[max(k - 1, 0), i], rpm[k, i], float(current[k, i])))
        print(f"{w:5.0f} {speed:6.2f} {np.abs(roll[ma]).max():6.1f} {np.abs(pitch[ma]).max():7.1f}  "
              f"{np.array2string(cmd, precision=2):18s} {np.array2string(cur, precision=2):25s} {integ:+.3f}")
    print("current per squared speed below half the peers' (the window's least current, and the motor's speed from "
          "the report before; an ESC braking its motor draws little or negative current):")
    for w, m, r, before, after, amps in low:
        print(f"  {w:g} s, motor {m}: {r:.2f}; {amps:.2f} A while {before:.0f} -> {after:.0f} rpm")
    temps = np.column_stack([esc[f"esc[{i}].esc_temperature"] for i in range(4)])
    errors = np.column_stack([esc[f"esc[{i}].esc_errorcount"] for i in range(4)])
    states = np.column_stack([esc[f"esc[{i}].esc_state"] for i in range(4)])
    print(f"ESC temperatures {temps.min():.0f}-{temps.max():.0f} K; error counts {int(errors.max())}; "
          f"states {sorted(set(states.ravel().tolist()))}")
    status = data[("vehicle_status", 0)]
    nav = np.asarray(status["nav_state"])
    changes = [(float(sec(status)[i]), int(nav[i])) for i in range(len(nav)) if i == 0 or nav[i] != nav[i - 1]]
    print(f"nav_state changes (s, state): {changes}; in air from {start:.1f} s, landed at "
          f"{float(sec(land)[np.flatnonzero((np.asarray(land['landed']) == 1) & (sec(land) > start))[0]]):.1f} s")
    flags = {k: int(np.max(status[k])) for k in ("failsafe", "engine_failure", "failure_detector_status") if k in status}
    print(f"vehicle_status flags (max): {flags}; logged messages: {len(log.logged_messages)}")


if __name__ == "__main__":
    main()
