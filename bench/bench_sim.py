"""Simulator speed: one 73 s flight, compiled vs the same per-step code as plain Python/numpy,
and regenerating the 20 sample logs.

Run:  python bench/bench_sim.py
Goals: one flight <= 50 ms after warm-up; 20 runs simulated and written < 10 s (whole process).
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


def main() -> None:
    from flightlab.sim.runner import simulate

    simulate("bs-smc", seed=0)  # warm-up (loads the compiled cache)
    compiled = best_of(lambda: simulate("bs-smc", seed=0))
    env = dict(os.environ, FLIGHTLAB_NO_JIT="1")
    python = float(subprocess.run([sys.executable, "-c", FLIGHT], env=env, check=True,
                                  capture_output=True, text=True).stdout)
    print(f"one 73 s flight: compiled {compiled * 1e3:6.1f} ms ({73 / compiled:6.0f}x real time), "
          f"plain Python/numpy {python:6.2f} s, ratio {python / compiled:5.0f}x  (goal <= 50 ms)")
    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "flightlab", "simulate", "--out", out], check=True,
                       capture_output=True)
        whole = time.perf_counter() - start
    print(f"20 sample runs simulated and written (whole process): {whole:5.2f} s  (goal < 10 s)")


if __name__ == "__main__":
    main()
