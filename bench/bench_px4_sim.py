"""Cost of a simulated flight of PX4's cascade against a BS+SMC flight, in the same run.

Run:  python bench/bench_px4_sim.py
Goal: one 73 s paper-outdoor flight (onboard estimator) of px4 (px4-default: position and attitude
at 100 Hz, the rate loop at IMU_GYRO_RATEMAX = 250 Hz) <= 1.5x the same flight with bs-smc.
"""
from __future__ import annotations

from bench_sim import interleaved


def main() -> None:
    from flightlab.sim.runner import simulate

    bs_smc = lambda: simulate("bs-smc", seed=0, campaign="paper-outdoor")  # noqa: E731
    px4 = lambda: simulate("px4", seed=0, campaign="paper-outdoor")  # noqa: E731
    bs_smc(), px4()  # warm-up (loads the compiled cache)
    base, cascade = interleaved(bs_smc, px4)
    print(f"one 73 s paper-outdoor flight: bs-smc {base * 1e3:6.1f} ms, px4 {cascade * 1e3:6.1f} ms, "
          f"ratio {cascade / base:4.2f}  (goal <= 1.5)")


if __name__ == "__main__":
    main()
