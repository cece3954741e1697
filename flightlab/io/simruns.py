"""Simulate many runs and write their logs: what ``flightlab simulate`` does.

Runs are independent, so they fly in parallel: the first run in this process (which loads the
compiled code), the rest in worker processes forked after it, each simulating, encoding and
compressing its own log. The logs of a batch appear together when every run is done
(:func:`flightlab.atomic.atomic_files`): an error or an interrupt stops the workers and leaves
none of them.
"""
from __future__ import annotations

import itertools
import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

from flightlab.atomic import atomic_files
from flightlab.control.gains import GainSet
from flightlab.errors import OutputError
from flightlab.io.simlog import write_sim_log
from flightlab.samples import SAMPLE_CAMPAIGN, SampleCampaign
from flightlab.sim.runner import simulate
from flightlab.workers import completed, fork_pool, stop_pool

PARALLEL_MIN_RUNS = 4
"""Below this many runs a worker pool costs more than it saves."""


@dataclass(frozen=True)
class RunSpec:
    """One simulated run and where its log goes."""

    controller: str
    run: int
    seed: int
    path: Path
    gains: GainSet | None = None
    """The run's gain set, where it is not the conditions' ``gains``."""


def conditions_label(conditions: dict) -> str:
    """The part of a run's file name that says its conditions: the campaign, else the mission."""
    campaign = conditions.get("campaign")
    mission = conditions["mission"]
    return Path(campaign).stem if campaign else getattr(mission, "name", mission).split(" ")[-1].split(".")[0]


def run_file_name(controller: str, label: str, run: int, suffix: str = ".ulg.gz") -> str:
    """File name saying controller, conditions and run, e.g. ``CONTROLLER_paper-outdoor_run03.ulg.gz``."""
    return f"{controller}_{label}_run{run:02d}{suffix}"


def plan_runs(controllers: list[str], runs: int, seed: int, label: str, out: Path,
              suffix: str = ".ulg.gz", gains: dict[str, GainSet] | None = None) -> list[RunSpec]:
    """Runs for each controller; run i of every controller uses seed + i (paired conditions).
    ``gains`` names a controller's gain set where it is not the conditions' one."""
    return [RunSpec(c, i, seed + i, out / run_file_name(c, label, i, suffix), (gains or {}).get(c))
            for c in controllers for i in range(runs)]


def _fly_and_write(job: tuple[RunSpec, Path, dict]) -> tuple[RunSpec, float | None]:
    spec, path, conditions = job
    if spec.gains is not None:
        conditions = {**conditions, "gains": spec.gains}
    result = simulate(controller=spec.controller, seed=spec.seed, **conditions)
    try:
        write_sim_log(result, path)
    except OutputError as exc:  # written to a staged path: the error names the log
        raise OutputError(spec.path, exc.problem) from None
    return spec, result.crashed_at


def simulate_runs(specs: list[RunSpec], on_done: Callable[[RunSpec, float | None], None] | None = None,
                  jobs: int | None = None, **conditions) -> Iterator[RunSpec]:
    """Simulate and write each run; ``on_done(spec, crashed_at)`` after each (in completion order).

    Each run is yielded when it has flown; the logs are moved into place once the last has (an
    error, an interrupt or a caller that stops early leaves none).

    Parameters
    ----------
    specs : list of RunSpec
    on_done : callable, optional
    jobs : int, optional
        Worker processes (default: the CPUs; 1 runs everything in this process).
    **conditions
        Keyword arguments of :func:`flightlab.sim.runner.simulate` shared by every run.
    """
    jobs = jobs or os.cpu_count() or 1
    if not specs:
        return
    with atomic_files(spec.path for spec in specs) as staged:
        work = [(spec, staged[spec.path], conditions) for spec in specs]
        first = _fly_and_write(work[0])
        pool = None
        if len(work) < PARALLEL_MIN_RUNS or jobs < 2:
            rest = map(_fly_and_write, work[1:])
        else:
            pool = fork_pool(min(jobs, len(work) - 1))
            rest = completed(pool.imap_unordered(_fly_and_write, work[1:]))
        try:
            for spec, crashed_at in itertools.chain([first], rest):
                if on_done:
                    on_done(spec, crashed_at)
                yield spec
        except BaseException:
            if pool is not None:
                stop_pool(pool)
            raise
        if pool is not None:
            pool.close()
            pool.join()


def sample_runs(out: Path, sample: SampleCampaign = SAMPLE_CAMPAIGN) -> tuple[list[RunSpec], dict]:
    """The runs of a sample campaign for each of its controllers, written under ``out``, and the
    conditions :func:`simulate_runs` flies them in."""
    conditions = sample.conditions()
    return plan_runs(list(sample.controllers), sample.runs, sample.seed, conditions_label(conditions), out,
                     sample.suffix), conditions
