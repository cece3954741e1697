"""Why the PD cannot meet tuning protocol v3 on the bundled vehicle: attitude stiffness against a
motor at 80 % and against delay margin.

    python bench/bench_v3_feasibility.py

``fair-pd`` with its attitude gains (and, in the last rows, its outer gains) varied by hand: for
each set, the crash time of seeds 1000 and 1001 of the ``motor-loss`` scenario (None: flown to the
end) and the delay margin by bisection (:mod:`flightlab.tune.delay_margin`) on seeds 1000-1001 of
``paper-outdoor``, the mission ``paper-smooth``. v3 asks for both: no crash and a margin of at
least 60 ms. About 1 min on 2 cores.
"""
from __future__ import annotations

from dataclasses import replace

from flightlab.control.gains import load_gains
from flightlab.sim.runner import fly_run, prepare_run
from flightlab.tune.delay_margin import delay_margin, margin_of

SETS = [  # kp_att, kd_att, kp_xy, kd_xy (None: fair-pd's)
    (None, None, None, None), (200.0, 25.0, None, None), (300.0, 30.0, None, None), (400.0, 40.0, None, None),
    (600.0, 50.0, None, None), (40.0, 8.0, None, None), (40.0, 6.0, 4.0, 2.5), (25.0, 6.0, 4.0, 2.5),
]
SEEDS = (1000, 1001)


def main() -> None:
    start = load_gains("fair-pd")
    names = ("kp_att", "kd_att", "kp_xy", "kd_xy")
    print(f"{'kp_att':>7s} {'kd_att':>7s} {'kp_xy':>6s} {'kd_xy':>6s}  motor-loss crash [s]   margin [ms]")
    for values in SETS:
        changes = {n: v for n, v in zip(names, values) if v is not None}
        gains = replace(start, pd=replace(start.pd, **changes))
        crashes = [fly_run("pd", gains, prepare_run(seed=s, campaign="motor-loss")).crashed_at for s in SEEDS]
        margin = margin_of(delay_margin("pd", gains, SEEDS, campaign="paper-outdoor", mission="paper-smooth"))
        shown = [getattr(gains.pd, n) for n in names]
        print(f"{shown[0]:7.1f} {shown[1]:7.1f} {shown[2]:6.2f} {shown[3]:6.2f}  {str(crashes):20s}  {1000 * margin:6.0f}")


if __name__ == "__main__":
    main()
