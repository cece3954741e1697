"""The tuning protocol's cost, and whether a rerun reproduces the shipped fair presets.

    python bench/bench_tune.py [--weights 3] [--out DIR] [--jobs N]

For each weight, tunes BS+SMC (from ``tuned``) and the PD (from ``pd``) exactly as
docs/tuning.md states (``paper-outdoor``, 5 runs from seed 1000, 60 evaluations per free gain,
3 restarts, CMA seed 1) and reports, per controller: the wall time, the CPU time of the process
and its workers, the objective, the restarts' values and whether they agree. Goal: one weight for
both controllers under 15 minutes on a 2-core machine. At w = 3 it also checks that the result
equals the shipped ``fair-bs-smc`` and ``fair-pd`` gains (the search is deterministic).
``--weights 0,3,10`` runs the full protocol (about 30 minutes here).
"""
from __future__ import annotations

import argparse
import resource
import time
from pathlib import Path

from flightlab.control.gains import load_gains
from flightlab.tune.objective import Objective
from flightlab.tune.output import write_tuned
from flightlab.tune.search import tune

START = {"bs-smc": "tuned", "pd": "pd"}
GOAL_S = 15 * 60


def cpu_seconds() -> float:
    """User + system time of this process and its reaped children [s]."""
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--weights", default="3", help="comma-separated weights w")
    parser.add_argument("--out", type=Path, help="folder for the tuned gain files")
    parser.add_argument("--jobs", type=int)
    args = parser.parse_args()
    for weight in (float(w) for w in args.weights.split(",")):
        total = 0.0
        for controller, start in START.items():
            objective = Objective(weight=weight)
            wall, cpu = time.perf_counter(), cpu_seconds()
            result = tune(load_gains(start), objective, evals_per_parameter=60, restarts=3, seed=1,
                          jobs=args.jobs, max_restarts=6)
            wall, cpu = time.perf_counter() - wall, cpu_seconds() - cpu
            total += wall
            ev = result.evaluation
            print(f"w = {weight:g} {controller:6s}: {wall:6.0f} s wall, {cpu:6.0f} s CPU; objective {ev.value:.2f} "
                  f"(IAE {sum(ev.iae):.1f}, chattering {ev.chattering:.1f} %/s); restarts "
                  + ", ".join(f"{v:.2f}" for v in result.restart_values)
                  + f" ({'agree' if result.restarts_agree else 'DO NOT agree'})")
            if weight == 3.0:
                shipped = load_gains(f"fair-{controller}")
                same = result.gains.pd == shipped.pd if controller == "pd" else (
                    result.gains.backstepping == shipped.backstepping and result.gains.sliding_mode == shipped.sliding_mode)
                print(f"           equals the shipped fair-{controller}: {'yes' if same else 'NO'}")
            if args.out:
                args.out.mkdir(parents=True, exist_ok=True)
                write_tuned(args.out / f"fair-{controller}-w{weight:g}.toml", result, objective, load_gains(start), 1)
        print(f"w = {weight:g}: both controllers in {total:.0f} s (goal < {GOAL_S} s: "
              f"{'met' if total < GOAL_S else 'MISSED'})")


if __name__ == "__main__":
    main()
