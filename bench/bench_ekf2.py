"""Onboard estimator cost per control period: the joint EKF2-like filter (``ekf2_step``) against
the split filters (``onboard_step``), in the same run, both called from compiled code as the
simulator's loop calls them.

Run:  python bench/bench_ekf2.py
Goal: 20 runs x 8300 periods of ``ekf2_step`` <= 2 s (what the 5 s budget of the 20 sample runs
leaves to it beside the rest of the simulator, 2-3 s): <= 12 us per period.
"""
from __future__ import annotations

import statistics
import time

import numba
import numpy as np

from flightlab.estimator.ekf2 import ekf2_initial_memory, ekf2_step
from flightlab.estimator.onboard import initial_memory, onboard_step
from flightlab.estimator.params import PX4_DEFAULTS
from flightlab.vehicle import GRAVITY

PERIODS = 8300
RUNS = 20
REPEATS = 9
GPS_PERIOD = 10


def streams(prm=PX4_DEFAULTS, seed: int = 0):
    """Sensor streams of a level circle (3 m/s, 0.3 rad/s) at PX4's noise levels, GPS delayed."""
    rng = np.random.default_rng(seed)
    n, dt, delay = PERIODS, prm.dt, prm.gps_delay_steps
    psi = 0.3 * (np.arange(n) + 1) * dt
    rate = np.tile([0.0, 0.0, 0.3], (n, 1)) + prm.gyro_noise * rng.standard_normal((n, 3))
    force = np.tile([0.0, 0.9, -GRAVITY], (n, 1)) + prm.acc_noise * rng.standard_normal((n, 3))
    heading = psi + 0.05 * rng.standard_normal(n)
    pos = np.stack([10 * np.sin(psi), 10 * (1 - np.cos(psi)), np.full(n, -10.0)], -1)
    vel = np.stack([3 * np.cos(psi), 3 * np.sin(psi), np.zeros(n)], -1)
    baro = pos[:, 2] + 0.5 * rng.standard_normal(n)
    taken = np.maximum(np.arange(n) - delay, 0)
    gps_new = (np.arange(n) % GPS_PERIOD == 0) & (np.arange(n) >= delay)
    gps_pos = pos[taken] + 0.3 * rng.standard_normal((n, 3))
    gps_vel = vel[taken] + 0.1 * rng.standard_normal((n, 3))
    return rate, force, heading, baro, gps_new, gps_pos, gps_vel


@numba.njit
def drive(step, mem, prm, rate, force, heading, baro, gps_new, gps_pos, gps_vel):
    """Call ``step`` once per period over the streams (compiled: no Python per call)."""
    for k in range(rate.shape[0]):
        step(mem, prm, rate[k], force[k], heading[k], baro[k], gps_new[k], gps_pos[k], gps_vel[k])


def per_period(step, make_memory, data) -> float:
    """Wall time [s] of one pass over the streams from a fresh memory, per period."""
    mem = make_memory()
    start = time.perf_counter()
    drive(step, mem, PX4_DEFAULTS, *data)
    return (time.perf_counter() - start) / PERIODS


def main() -> None:
    prm = PX4_DEFAULTS
    data = streams(prm)
    start = (0.0, 0.0, -10.0), (3.0, 0.0, 0.0)
    ekf2 = lambda: ekf2_initial_memory(prm, *start)  # noqa: E731
    split = lambda: initial_memory(prm, *start)       # noqa: E731
    t0 = time.perf_counter()
    per_period(ekf2_step, ekf2, data)
    per_period(onboard_step, split, data)   # warm-up: compiles or loads both, and the drivers
    print(f"compile/load and first pass: {time.perf_counter() - t0:5.2f} s")
    joint, base = [], []
    for _ in range(REPEATS):                # interleaved, so machine noise hits both alike
        joint.append(per_period(ekf2_step, ekf2, data))
        base.append(per_period(onboard_step, split, data))
    j, b = statistics.median(joint), statistics.median(base)
    print(f"per period (median of {REPEATS} passes of {PERIODS}): ekf2_step {j * 1e6:6.2f} us, "
          f"onboard_step {b * 1e6:6.2f} us, ratio {j / b:4.2f}")
    print(f"{RUNS} runs x {PERIODS} periods: ekf2_step {j * RUNS * PERIODS:5.3f} s, "
          f"onboard_step {b * RUNS * PERIODS:5.3f} s, difference {(j - b) * RUNS * PERIODS:+5.3f} s  "
          f"(goal: ekf2_step <= 2 s, <= 12 us per period)")
    mem = ekf2()
    z = np.zeros(3)
    ekf2_step(mem, prm, data[0][0], data[1][0], 0.0, -10.0, False, z, z)
    calls = 2000
    t0 = time.perf_counter()
    for k in range(calls):
        ekf2_step(mem, prm, data[0][k], data[1][k], data[2][k], data[3][k], data[4][k], data[5][k], data[6][k])
    per_call = (time.perf_counter() - t0) / calls
    print(f"ekf2_step called from Python (tests, notebooks): {per_call * 1e6:6.1f} us per call")


if __name__ == "__main__":
    main()
