"""Simulator speed: one 73 s flight with and without the onboard estimator, compiled against
plain Python, and regenerating the 20 sample logs.

Run:  python bench/bench_sim.py
Goals: one flight with the estimator <= 1.3x the estimator-free loop (same run, in-process);
one flight <= 50 ms; the 20 sample runs simulated and written (whole process) < 10 s, <= 5 s
with the workers.
"""
from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time

from timing import best_of

FLIGHT = "from flightlab.sim.runner import simulate; import time; t = time.perf_counter(); " \
         "simulate('bs-smc', seed=0); print(time.perf_counter() - t)"


def interleaved(a, b, rounds: int = 7) -> tuple[float, float]:
    """Best times of ``a`` and ``b`` measured alternately, so machine noise hits both alike."""
    ta, tb = [], []
    for _ in range(rounds):
        ta.append(best_of(a, 1))
        tb.append(best_of(b, 1))
    return min(ta), min(tb)


def main() -> None:
    from flightlab.sim.runner import simulate

    without = lambda: simulate("bs-smc", seed=0, campaign="paper-outdoor", estimator="ideal")  # noqa: E731
    with_ekf = lambda: simulate("bs-smc", seed=0, campaign="paper-outdoor", estimator="ekf")  # noqa: E731
    without(), with_ekf()  # warm-up (loads the compiled cache)
    base, ekf = interleaved(without, with_ekf)
    print(f"one 73 s paper-outdoor flight: true state {base * 1e3:6.1f} ms, onboard estimator {ekf * 1e3:6.1f} ms, "
          f"ratio {ekf / base:4.2f}  (goal <= 1.3)")
    compiled = best_of(lambda: simulate("bs-smc", seed=0))
    env = dict(os.environ, FLIGHTLAB_NO_JIT="1")
    python = float(subprocess.run([sys.executable, "-c", FLIGHT], env=env, check=True,
                                  capture_output=True, text=True).stdout)
    print(f"one 73 s flight (no campaign): compiled {compiled * 1e3:6.1f} ms ({73 / compiled:6.0f}x real time), "
          f"plain Python/numpy {python:6.2f} s, ratio {python / compiled:5.0f}x  (goal <= 50 ms)")
    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "flightlab", "simulate", "--out", out], check=True,
                       capture_output=True)
        whole = time.perf_counter() - start
    print(f"20 sample runs simulated and written (whole process): {whole:5.2f} s  (goal < 10 s; <= 5 s)")


if __name__ == "__main__":
    main()
