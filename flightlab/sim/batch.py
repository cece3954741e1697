"""Simulate many runs and write their logs: what ``flightlab simulate`` does."""
from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

from flightlab.sim.log import write_sim_log
from flightlab.sim.runner import simulate

SAMPLE_CONDITIONS = dict(mission="paper-smooth", wind="light", noise="paper", mean_wind=0.0,
                         model="full", seed=0, runs=10)
"""The conditions of sample_logs/: paper mission without jumps, light Dryden turbulence, GPS
and barometer errors of the paper's sensors; these are ``flightlab simulate``'s defaults."""


@dataclass(frozen=True)
class RunSpec:
    """One simulated run and where its log goes."""

    controller: str
    run: int
    seed: int
    path: Path


def run_file_name(controller: str, mission: str, run: int, suffix: str = ".ulg.gz") -> str:
    """File name saying controller, mission and run, e.g. ``bs-smc_paper-smooth_run03.ulg.gz``."""
    return f"{controller}_{mission}_run{run:02d}{suffix}"


def plan_runs(controllers: list[str], runs: int, seed: int, mission: str, out: Path,
              suffix: str = ".ulg.gz") -> list[RunSpec]:
    """Runs for each controller; run i of every controller uses seed + i (paired conditions)."""
    return [RunSpec(c, i, seed + i, out / run_file_name(c, mission, i, suffix))
            for c in controllers for i in range(runs)]


def simulate_runs(specs: list[RunSpec], on_done: Callable[[RunSpec, float | None], None] | None = None,
                  **conditions) -> Iterator[RunSpec]:
    """Simulate and write each run; ``on_done(spec, crashed_at)`` after each."""
    for spec in specs:
        result = simulate(controller=spec.controller, seed=spec.seed, **conditions)
        write_sim_log(result, spec.path)
        if on_done:
            on_done(spec, result.crashed_at)
        yield spec
