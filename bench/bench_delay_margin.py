"""Delay margins of the shipped presets by bisection, beside the tuner's 40 ms IAE-ratio check.

    python bench/bench_delay_margin.py [--seeds 5]

For each fair preset (``fair-bs-smc``, ``fair-pd``) on ``paper-outdoor`` seeds 0 .. N-1: the
margin by bisection per seed (flightlab.tune.delay_margin: crash, or body-rate power in 1-10 Hz
above 4x its undelayed value), the gain set's margin (the smallest), and as the baseline in the
same run the old criterion at 40 ms: the ratio of true-state IAE with the delay to without it
(passes at <= 1.5) and the body-rate power ratio at 40 ms, with the wall time.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from flightlab.sim.runner import fly_run, prepare_run
from flightlab.tune.delay_margin import body_rate_power, delay_margin, margin_of

PRESETS = {"bs-smc": "fair-bs-smc", "pd": "fair-pd"}


def baseline(controller: str, gains: str, seed: int, delay: float = 0.04) -> tuple[float, float]:
    """(true-state IAE ratio, body-rate power ratio) of ``delay`` against none, on one seed."""
    run = prepare_run(seed=seed, campaign="paper-outdoor", mission="paper-smooth")
    plain, late = fly_run(controller, gains, run), fly_run(controller, gains, run, delay)
    iae = [np.abs(r.true[:, :3] - r.reference[:, :3]).sum() for r in (plain, late)]
    ratio = iae[1] / iae[0] if late.crashed_at is None else float("inf")
    return float(ratio), body_rate_power(late) / body_rate_power(plain)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    args = parser.parse_args()
    for controller, gains in PRESETS.items():
        start = time.perf_counter()
        margins = delay_margin(controller, gains, range(args.seeds), campaign="paper-outdoor", mission="paper-smooth")
        wall = time.perf_counter() - start
        print(f"{controller} ({gains}): margin {1000 * margin_of(margins):.0f} ms; per seed "
              + ", ".join(f"{1000 * m.margin:.0f}" for m in margins) + f" ms; {wall:.1f} s")
        for seed in range(args.seeds):
            iae, power = baseline(controller, gains, seed)
            print(f"  seed {seed}, 40 ms: IAE ratio {iae:.3f} ({'passes' if iae <= 1.5 else 'fails'} the 1.5 check); "
                  f"body-rate power ratio {power:.2f} ({'unstable' if power > 4 else 'stable'} by the 4x criterion)")


if __name__ == "__main__":
    main()
