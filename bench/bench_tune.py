"""The tuning protocols' cost, and whether a rerun reproduces the shipped tuned presets.

    python bench/bench_tune.py [--protocol v3|v2] [--weights W,...] [--controllers C,...] [--out DIR] [--jobs N]

For each weight, tunes each controller exactly as docs/tuning.md states (60 evaluations per free
gain, 3 restarts up to 6, CMA seed 1; v2 from ``tuned`` and ``pd``, v3 from ``fair-bs-smc``,
``fair-pd`` and ``px4-x500``) and reports, per controller: the wall time, the CPU time of the
process and its workers, the objective, the restarts' values and whether they agree, and whether
it found a feasible set. Goals: v2, one weight for BS+SMC and PD under 15 minutes on a 2-core
machine; v3, each controller's weight under 30 minutes. Where a preset ships from that protocol
and weight (:data:`SHIPPED`) it also checks that the result equals it (the search is
deterministic).
"""
from __future__ import annotations

import argparse
import resource
import time
from dataclasses import replace
from pathlib import Path

from flightlab.control.gains import INTEGRAL_GAINS, load_gains
from flightlab.tune.objective import CHATTERING, PROTOCOLS
from flightlab.tune.output import write_tuned
from flightlab.tune.search import tune

START = {"v2": {"bs-smc": "tuned", "pd": "pd"}, "v3": {"bs-smc": "fair-bs-smc", "pd": "fair-pd", "px4": "px4-x500"}}
"""Each protocol's starting gain set per controller."""

SHIPPED = {("v2", 3.0): {"bs-smc": "fair-bs-smc", "pd": "fair-pd"}}
"""(protocol, weight) -> the presets that protocol produced, per controller (v3 ships none:
docs/tuning.md)."""

GOAL_S = {"v2": 15 * 60, "v3": 30 * 60}
"""v2: one weight for both controllers; v3: one weight of one controller [s]."""


def cpu_seconds() -> float:
    """User + system time of this process and its reaped children [s]."""
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def same_gains(a, b) -> bool:
    """Whether two gain sets fly the same laws with the same values (names aside), their integral
    gains aside (a preset's are tuned after, with every other gain held: docs/tuning.md)."""
    a, b = (without_integral_gains(g) for g in (a, b))
    return all(getattr(a, s) == getattr(b, s) for s in ("pd", "px4", "backstepping", "sliding_mode"))


def without_integral_gains(gains):
    """``gains`` with each of its integral gains at 0."""
    for section, name in INTEGRAL_GAINS.get(gains.controller, ()):
        gains = replace(gains, **{section: replace(getattr(gains, section), **{name: 0.0})})
    return gains


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--protocol", default="v3", choices=sorted(PROTOCOLS))
    parser.add_argument("--weights", help="comma-separated weights w (default: the protocol's)")
    parser.add_argument("--controllers", help="comma-separated controllers (default: the protocol's)")
    parser.add_argument("--out", type=Path, help="folder for the tuned gain files")
    parser.add_argument("--jobs", type=int)
    args = parser.parse_args()
    protocol = PROTOCOLS[args.protocol]
    starts = START[args.protocol]
    controllers = args.controllers.split(",") if args.controllers else list(starts)
    weights = [float(w) for w in args.weights.split(",")] if args.weights else [protocol.weight]
    unit = CHATTERING[protocol.chattering]
    for weight in weights:
        total = 0.0
        objective = replace(protocol, weight=weight)
        for controller in controllers:
            start = load_gains(starts[controller])
            wall, cpu = time.perf_counter(), cpu_seconds()
            result = tune(start, objective, evals_per_parameter=60, restarts=3, seed=1, jobs=args.jobs, max_restarts=6)
            wall, cpu = time.perf_counter() - wall, cpu_seconds() - cpu
            total += wall
            ev = result.evaluation
            verdict = "feasible" if ev.feasible else f"NO feasible set ({ev.reason})"
            print(f"{args.protocol} w = {weight:g} {controller:6s}: {wall:6.0f} s wall, {cpu:6.0f} s CPU; objective "
                  f"{ev.value:.2f} (IAE {sum(ev.iae):.1f}, chattering {ev.chattering:.4g} {unit}), {verdict}; restarts "
                  + ", ".join(f"{v:.2f}" for v in result.restart_values)
                  + f" ({'agree' if result.restarts_agree else 'DO NOT agree'})")
            if args.protocol == "v3":
                print(f"           goal < {GOAL_S['v3']} s: {'met' if wall < GOAL_S['v3'] else 'MISSED'}")
            shipped = SHIPPED.get((args.protocol, weight), {}).get(controller)
            if shipped:
                print(f"           equals the shipped {shipped}: "
                      f"{'yes' if same_gains(result.gains, load_gains(shipped)) else 'NO'}")
            if args.out:
                args.out.mkdir(parents=True, exist_ok=True)
                write_tuned(args.out / f"{args.protocol}-{controller}-w{weight:g}.toml", result, objective, start, 1)
        if args.protocol == "v2":
            print(f"w = {weight:g}: both controllers in {total:.0f} s (goal < {GOAL_S['v2']} s: "
                  f"{'met' if total < GOAL_S['v2'] else 'MISSED'})")


if __name__ == "__main__":
    main()
