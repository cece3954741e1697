"""Fly a study: every pair of every cell on an engine, each flight's row committed to DIR's dataset.

A task is one pair: run i of a cell, drawn once (:func:`flightlab.sim.runner.prepare_run`) and
flown by both controllers, so they share the conditions and the noise. A flight is reduced on
the worker to one row of metrics (no log is written): IAE per axis of the true and of the
estimated state (the sum of abs(e_k) at 100 Hz over the mission after take-off, the tuner's
measure), the chattering of the four Fig. 7 channels, whether and when it crashed, and with the metric
``delay_margin`` the largest extra loop delay it tolerates (:func:`delay_margin`: up to 8 more
flights).

Resumable: rows go to ``DIR/dataset`` (a :class:`~flightlab.analysis.dataset.RowStore`:
immutable parts made visible by one atomic commit, under the writers' lock), keyed by the
cell's key, the controller, its gain set, the seed and the digest of flightlab's code. A
study run again flies only the pairs whose rows are not committed: a killed study continues
where it stopped, and a changed study file flies only the cells it changed.
"""
from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import flightlab
from flightlab.analysis.dataset import RowStore
from flightlab.atomic import write_atomic
from flightlab.errors import FlightlabError
from flightlab.study.plan import Cell, plan_cells
from flightlab.study.spec import Study

DATASET = "dataset"
"""The study's Parquet dataset, below DIR."""
STUDY_FILE = "study.toml"
"""The study file as flown, below DIR (what ``flightlab report DIR`` reads)."""
PROVENANCE = "provenance.json"
AXES = ("x", "y", "z")
STATES = {"true": "iae_true_", "estimated": "iae_est_"}
"""Row column prefixes of the IAE of the true and of the estimated state."""
DELAY_LADDER = (0.02, 0.04, 0.06, 0.08, 0.10, 0.12, 0.16, 0.20)
"""Extra loop delays [s] of the delay margin, tried in this order until one fails."""
DELAY_IAE_RATIO = 1.5
"""Largest ratio of the delayed flight's true-state IAE to the flight's that still counts as stable
(:attr:`flightlab.tune.objective.Objective.delay_iae_ratio`)."""


@dataclass(frozen=True)
class PairJob:
    """One pair of one cell: what a worker needs to fly it."""

    cell: Cell
    seed: int
    pair: int


@dataclass(frozen=True)
class Flown:
    """What :func:`fly_study` did: pairs flown now, pairs found committed, the rows of the study."""

    flown: int
    reused: int
    rows: list[dict]
    seconds: float


def gains_fingerprints(study: Study) -> dict[str, str]:
    """Controller -> a digest of the gain set it flies in ``study`` (of its values: an edited gain
    file changes it)."""
    from flightlab.control.controllers import Controller

    return {name: hashlib.sha256(repr(Controller.for_name(name, gains).gains).encode()).hexdigest()[:16]
            for name, gains in study.controllers}


def row_ids(cell: Cell, seed: int, code: str, fingerprints: dict[str, str]) -> dict[str, str]:
    """Controller -> the id of its row for ``seed`` in ``cell``, its gains given by ``fingerprints``
    (:func:`gains_fingerprints`)."""
    return {name: hashlib.sha256(json.dumps([cell.key, name, fingerprint, seed, code]).encode()).hexdigest()[:32]
            for name, fingerprint in fingerprints.items()}


def _reduce(result) -> dict:
    """One flight's metrics (see the module docstring)."""
    from flightlab.analysis.metrics import chattering_index
    from flightlab.sim.runner import CONTROL_HZ

    span = result.mission_span
    n = int(span.sum())
    row = {"crashed": result.crashed_at is not None, "crashed_at": result.crashed_at}
    for state, prefix in STATES.items():
        seen = result.true if state == "true" else result.seen
        error = np.abs(seen[span, :3].astype(float) - result.reference[span, :3].astype(float)).sum(axis=0)
        for axis, value in zip(AXES, error):
            row[prefix + axis] = None if row["crashed"] else float(value)
    vehicle = result.vehicle
    rp_max, yaw_max = vehicle.max_torques()
    scale = 100.0 / np.array([4.0 * vehicle.thrust_max, rp_max, rp_max, yaw_max])
    duration = max(n / CONTROL_HZ, 1e-9)
    row["chattering"] = (float(sum(chattering_index(result.control[span, i] * scale[i], duration) for i in range(4)))
                         if n > 1 and not row["crashed"] else None)
    return row


def delay_margin(name: str, gains: str | None, run, base_delay: float, nominal: dict) -> float:
    """The largest extra loop delay of :data:`DELAY_LADDER` [s] the flight tolerates: it completes
    with a true-state IAE (x + y + z) at most :data:`DELAY_IAE_RATIO` times the flight's without
    it (the tuner's stability criterion), at that delay and every smaller one; 0 if the flight
    itself crashed."""
    from flightlab.sim.runner import fly_run

    if nominal["crashed"]:
        return 0.0
    reference = sum(nominal[f"iae_true_{a}"] for a in AXES)
    margin = 0.0
    for extra in DELAY_LADDER:
        row = _reduce(fly_run(name, gains, run, base_delay + extra))
        if row["crashed"] or sum(row[f"iae_true_{a}"] for a in AXES) > DELAY_IAE_RATIO * reference:
            break
        margin = extra
    return margin


def fly_pair(job: PairJob, study: Study) -> list[dict]:
    """Fly one pair with both controllers (runs on a worker); one row per controller."""
    from flightlab.sim.runner import fly_run, prepare_run

    cell = job.cell
    run = prepare_run(mission=study.mission, seed=job.seed, campaign=cell.campaign, estimator=study.estimator)
    rows = []
    for name, gains in study.controllers:
        result = fly_run(name, gains, run, cell.control_delay)
        row = {"controller": name, "gains": gains or "default", "cell": cell.index, "cell_key": cell.key,
               "pair": job.pair, "seed": job.seed, **{f"f_{k}": v for k, v in cell.values.items()}, **_reduce(result)}
        if "delay_margin" in study.metrics:
            row["delay_margin"] = delay_margin(name, gains, run, cell.control_delay, row)
        rows.append(row)
    return rows


def provenance(study: Study, cells: list[Cell], code: str) -> dict:
    """The run's provenance: study file digest, code version and digest, seeds, cells."""
    return {"study": study.name, "study_source": study.source, "study_sha256": study.digest,
            "flightlab_version": flightlab.__version__, "code_digest": code, "seeds": study.seeds,
            "controllers": [[n, g or "default"] for n, g in study.controllers],
            "factors": [{"name": f.name, "quantity": f.quantity, "unit": f.unit, "label": f.label}
                        for f in study.factors],
            "cells": [{"index": c.index, "key": c.key, "values": c.values} for c in cells]}


def _write_text(path: Path, text: str) -> None:
    write_atomic(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))


class _Committer:
    """Fresh rows committed at most every ``max(2 s, 5 % of the elapsed time)`` and at least every
    30 s while they arrive (the cadence of :class:`~flightlab.analysis.dataset.RunDataset`)."""

    MIN_INTERVAL_S = 2.0
    MAX_INTERVAL_S = 30.0

    def __init__(self, store: RowStore) -> None:
        self.store = store
        self.pending: dict[str, dict] = {}
        self.start = self.last = time.monotonic()

    def add(self, rows: dict[str, dict]) -> None:
        self.pending.update(rows)
        now = time.monotonic()
        if now - self.last >= min(self.MAX_INTERVAL_S, max(self.MIN_INTERVAL_S, (now - self.start) / 20)):
            self.flush()

    def flush(self) -> None:
        if self.pending:
            self.store.append(self.pending)
            self.pending = {}
        self.last = time.monotonic()


def fly_study(study: Study, out: Path, settings=None,
              on_pair: Callable[[Cell, int], None] | None = None,
              on_plan: Callable[[list[Cell], dict[int, int]], None] | None = None) -> Flown:
    """Fly every pair of ``study`` not yet in ``out``'s dataset; return the study's rows.

    Parameters
    ----------
    study : Study
    out : Path
        The study folder (``dataset/``, ``study.toml``, ``provenance.json``).
    settings : TaskSettings, optional
        The batch settings: engine, jobs, scheduler (:class:`flightlab.analysis.task.TaskSettings`).
    on_pair : callable, optional
        ``on_pair(cell, flights)`` after each pair is committed to the pending rows.
    on_plan : callable, optional
        ``on_plan(cells, pairs)`` once, before any flight: ``pairs`` maps a cell's index to its
        pairs still to fly.

    Raises
    ------
    ConfigError
        The dataset cannot be read or written.
    """
    from flightlab.code_digest import code_digest
    from flightlab.analysis.task import TaskSettings

    settings = settings or TaskSettings()
    started = time.monotonic()
    code = code_digest()
    cells = plan_cells(study)
    out.mkdir(parents=True, exist_ok=True)
    store = RowStore(out / DATASET, partition="controller")
    committed = store.ids()
    fingerprints = gains_fingerprints(study)
    wanted: dict[str, tuple[Cell, int]] = {}
    ids_of: dict[tuple[int, int], dict[str, str]] = {}
    jobs, reused = [], 0
    for cell in cells:
        for pair, seed in enumerate(study.seeds):
            ids = ids_of[cell.index, seed] = row_ids(cell, seed, code, fingerprints)
            for row_id in ids.values():
                wanted[row_id] = (cell, pair)
            if all(i in committed for i in ids.values()):
                reused += 1
            else:
                jobs.append(PairJob(cell, seed, pair))
    _write_text(out / STUDY_FILE, study.text)
    _write_text(out / PROVENANCE, json.dumps(provenance(study, cells, code), indent=1))
    if on_plan:
        on_plan(cells, {c.index: sum(1 for j in jobs if j.cell.index == c.index) for c in cells})
    committer = _Committer(store)
    extra = {"study_sha256": study.digest, "flightlab_version": flightlab.__version__, "code_digest": code}

    def keep(job: PairJob, rows: list[dict]) -> None:
        ids = ids_of[job.cell.index, job.seed]
        committer.add({ids[r["controller"]]: {**r, **extra} for r in rows})
        if on_pair:
            on_pair(job.cell, len(rows))

    try:
        if jobs:
            keep(jobs[0], fly_pair(jobs[0], study))  # compiled code loaded here before any worker starts
        if len(jobs) > 1:
            with settings.open_engine() as engine:
                for outcome in engine.map(fly_pair, jobs[1:], study):
                    job = jobs[1 + outcome.index]
                    if not outcome.ok:
                        raise FlightlabError(study.source, f"pair {job.pair} of cell {job.cell.label()}: "
                                                           f"{outcome.value}")
                    keep(job, outcome.value)
    finally:  # an error or an interrupt keeps the pairs flown so far
        committer.flush()
    stored = store.read()
    rows = [stored[i] for i in wanted if i in stored]
    if set(stored) != set(wanted) or not store.record().get("compacted"):
        store.replace({i: stored[i] for i in wanted if i in stored})
    return Flown(len(jobs), reused, rows, time.monotonic() - started)


def read_study_rows(out: Path, study: Study | None = None) -> list[dict]:
    """The committed rows of the study folder ``out``: of ``study``'s cells and seeds only, if given
    (a study killed after its file changed may hold rows of cells it no longer has)."""
    rows = list(RowStore(out / DATASET, partition="controller").read().values())
    if study is None:
        return rows
    keys, seeds = {c.key for c in plan_cells(study)}, set(study.seeds)
    return [r for r in rows if r["cell_key"] in keys and r["seed"] in seeds]
