"""Onboard estimator cost per control period: the joint EKF2-like filter (``ekf2_step``) against
the split filters (``onboard_step``), in the same run, both called from compiled code as the
simulator's loop calls them.

Then the closed loop: the paper-outdoor flights of seeds 0-19 (bs-smc, its default gains) on
either filter, their estimate errors against the truth over the IAE span, and the whole
``flightlab simulate --runs 10`` process (20 flights) with either ``--estimator``.

Run:  python bench/bench_ekf2.py [--flights N]
Goal: 20 runs x 8300 periods of ``ekf2_step`` <= 2 s (what the 5 s budget of the 20 sample runs
leaves to it beside the rest of the simulator, 2-3 s): <= 12 us per period; the whole
``simulate --runs 10 --estimator ekf2`` process <= 5 s.
"""
from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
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


def closed_loop(flights: int) -> None:
    """Estimate errors of the paper-outdoor flights on either filter, and the whole simulate process."""
    from flightlab.sim.runner import simulate

    print(f"closed loop: bs-smc, paper-outdoor seeds 0-{flights - 1}, errors of the estimate the controller saw "
          "against the truth, after take-off")
    for estimator in ("ekf", "ekf2"):
        rows, crashed, start = [], 0, time.perf_counter()
        for seed in range(flights):
            result = simulate("bs-smc", seed=seed, campaign="paper-outdoor", estimator=estimator)
            crashed += result.crashed_at is not None
            span = result.mission_span
            error = (result.seen - result.true)[span]
            error[:, 8] = (error[:, 8] + np.pi) % (2 * np.pi) - np.pi
            tilt = np.degrees(np.hypot(error[:, 6], error[:, 7]))
            rows.append([*np.sqrt(np.mean(error[:, :3] ** 2, axis=0)), np.degrees(np.sqrt(np.mean(error[:, 8] ** 2))),
                         np.sqrt(np.mean(tilt ** 2)), tilt.max()])
        r = np.array(rows)
        print(f"  {estimator:5s} position RMS N, E, D {r[:, 0].mean():.2f}, {r[:, 1].mean():.2f}, {r[:, 2].mean():.2f} m; "
              f"yaw RMS {r[:, 3].mean():.2f} deg; tilt RMS {r[:, 4].mean():.2f} deg; largest tilt per flight "
              f"median {np.median(r[:, 5]):.2f}, worst {r[:, 5].max():.2f} deg; crashed {crashed}; "
              f"{time.perf_counter() - start:.2f} s in this process")
    for estimator in ("ekf", "ekf2"):
        times = []
        for _ in range(3):
            with tempfile.TemporaryDirectory() as out:
                t0 = time.perf_counter()
                subprocess.run([sys.executable, "-m", "flightlab", "simulate", "--runs", "10", "--estimator", estimator,
                                "-o", out], check=True, capture_output=True)
                times.append(time.perf_counter() - t0)
        print(f"  whole process, simulate --runs 10 --estimator {estimator}: {min(times):.2f} s (best of 3; goal <= 5 s)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--flights", type=int, default=20, help="closed-loop flights per filter (0: none)")
    args = parser.parse_args()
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
    if args.flights:
        closed_loop(args.flights)


if __name__ == "__main__":
    main()
