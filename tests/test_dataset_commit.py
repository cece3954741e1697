"""The run dataset's commit protocol: a writer killed (SIGKILL) at any point leaves a dataset the
next run reads and completes, with every row once.

Each case starts from a dataset of the first half of a fleet (a finished run), runs ``analyse
--out-dataset`` on the whole fleet in a fresh process and kills it: at a named write boundary
(the ``FLIGHTLAB_TEST_KILL_AT`` hook, with a commit after every fresh row so that every boundary
of both kinds of commit is reached), or after a seeded random delay (the default commit policy).
The state left behind is read as the next run reads it, then the next run (in this process,
through the library) completes it and the folder is compared with the dataset of one
uninterrupted run.
"""
from __future__ import annotations

import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pyarrow.dataset as ds
import pytest

from flightlab.analysis.analyse import analyse as analyse_source
from flightlab.analysis.dataset import KILL_ENV, LOCK, RECORD, RowStore
from test_scale import make_fleet

REPO = Path(__file__).resolve().parent.parent
FLEET = 16
SEED = 8
EVERY_ROW = ("from flightlab.analysis.dataset import RunDataset; "
             "RunDataset.MIN_INTERVAL_S = RunDataset.MAX_INTERVAL_S = 0; ")
"""Makes the run commit after every fresh row."""


def analyse(source: Path, dataset: Path, cache: Path, kill_at: str | None = None, every_row: bool = False,
            start: bool = False):
    """``flightlab analyse SOURCE --out-dataset DATASET`` in a fresh process (started only, with ``start``)."""
    env = {**os.environ, "PYTHONPATH": str(REPO), "FLIGHTLAB_CACHE": str(cache)}
    env.pop(KILL_ENV, None)
    if kill_at:
        env[KILL_ENV] = kill_at
    code = (EVERY_ROW if every_row else "") + "from flightlab.cli import run; run()"
    args = [sys.executable, "-c", code, "analyse", str(source), "--jobs", "1", "--out-dataset", str(dataset),
            "--format", "json"]
    if start:
        return subprocess.Popen(args, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    return subprocess.run(args, env=env, capture_output=True, text=True, timeout=300)


def frame(rows: dict[str, dict]) -> pd.DataFrame:
    return pd.DataFrame.from_dict(rows, orient="index").sort_index()


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    """The fleet, its first half, a warm parse cache, the seed dataset and the reference dataset."""
    root = tmp_path_factory.mktemp("commit")
    fleet, half, cache = make_fleet(root / "fleet", FLEET), make_fleet(root / "half", SEED), root / "cache"
    reference = root / "reference"
    assert analyse(fleet, reference, cache).returncode == 0
    seed = root / "seed"
    done = analyse(half, seed, cache)
    assert done.returncode == 0 and f"{SEED} rows, 0 reused" in done.stderr
    return fleet, cache, seed, RowStore(reference, "group").read()


def check_killed_state(dataset: Path, reference: dict[str, dict]) -> dict[str, dict]:
    """What a killed run left: a readable dataset whose committed rows are rows of the reference."""
    committed = RowStore(dataset, "group").read()
    assert len(committed) >= SEED
    pd.testing.assert_frame_equal(frame(committed), frame({i: reference[i] for i in committed}), check_exact=True)
    return committed


def check_completed(dataset: Path, reference: dict[str, dict], cache: Path, fleet: Path, committed: dict) -> None:
    """The next run completes the dataset: the rows of one uninterrupted run, each once, and no
    file beside the committed parts, the record and the lock."""
    done = analyse_source(fleet, cache_dir=cache, dataset=str(dataset), jobs=1)
    assert len(done.runs) == FLEET and not done.skipped
    assert len(done.reused) >= len(committed)  # what was committed before the kill is not analysed again
    store = RowStore(dataset, "group")
    pd.testing.assert_frame_equal(frame(store.read()), frame(reference), check_exact=True)
    listed = {part["path"] for part in store.record()["parts"]}
    files = {p.relative_to(dataset).as_posix() for p in dataset.rglob("*") if p.is_file()}
    assert files == listed | {RECORD, LOCK}
    assert [p.name for p in dataset.parent.iterdir()] == [dataset.name]  # nothing left beside it either
    table = ds.dataset(dataset, format="parquet", partitioning="hive").to_table().to_pandas()  # any Parquet reader
    assert len(table) == FLEET and table["row_id"].is_unique and sorted(table["row_id"]) == sorted(reference)


APPENDS = FLEET - SEED
"""Commits of fresh rows in a run that commits after every row: one part and one record each."""
BOUNDARIES = ["part-half", "part-written", "part-renamed", "part-renamed:3", "record-half", "record-written",
              "record-renamed", "record-renamed:4",
              f"part-renamed:{APPENDS + 1}", f"part-renamed:{APPENDS + 2}", f"record-half:{APPENDS + 1}",
              f"record-written:{APPENDS + 1}", f"record-renamed:{APPENDS + 1}", "collect", "collect:6"]
"""Kill points: the n-th time (default the first) a commit reaches the boundary. The first
``APPENDS`` commits append fresh rows; the last writes the run's rows as the whole dataset (two
parts, one per group, then the record) and removes the parts it replaces (``collect``)."""


@pytest.mark.slow
@pytest.mark.parametrize("kill_at", BOUNDARIES)
def test_killed_at_a_write_boundary(kill_at, setup, tmp_path):
    fleet, cache, seed, reference = setup
    dataset = tmp_path / "out" / "runs"
    dataset.parent.mkdir()
    shutil.copytree(seed, dataset)
    killed = analyse(fleet, dataset, cache, kill_at=kill_at, every_row=True)
    assert killed.returncode == -signal.SIGKILL, f"not killed at {kill_at}: {killed.stderr}"
    committed = check_killed_state(dataset, reference)
    check_completed(dataset, reference, cache, fleet, committed)


RANDOM_KILLS = 8
KILL_ATTEMPTS = 16
"""Runs killed at random points, and the most runs started to kill that many (every write
boundary is killed at by test_killed_at_a_write_boundary)."""


@pytest.mark.slow
def test_killed_at_random_points(setup, tmp_path):
    """8 runs killed after a seeded random delay within one run (default commit policy).

    The delay is drawn within 0.8 of the shorter of two uninterrupted runs; a run that still
    ends before its delay (run times vary under load) is checked like the others and another
    one is started, until 8 have been killed."""
    fleet, cache, seed, reference = setup
    lengths = []
    for probe in range(2):
        dataset = tmp_path / f"probe{probe}" / "runs"
        dataset.parent.mkdir()
        shutil.copytree(seed, dataset)
        start = time.monotonic()
        assert analyse(fleet, dataset, cache).returncode == 0
        lengths.append(time.monotonic() - start)
    length = 0.8 * min(lengths)
    rng = random.Random(20)
    killed = 0
    for case in range(KILL_ATTEMPTS):
        dataset = tmp_path / f"case{case}" / "runs"
        dataset.parent.mkdir()
        shutil.copytree(seed, dataset)
        proc = analyse(fleet, dataset, cache, start=True)
        time.sleep(rng.uniform(0, length))
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=60)
        killed += proc.returncode == -signal.SIGKILL
        assert proc.returncode in (0, -signal.SIGKILL), proc.stderr.read()
        proc.stderr.close()
        committed = check_killed_state(dataset, reference)
        check_completed(dataset, reference, cache, fleet, committed)
        if killed == RANDOM_KILLS:
            break
    assert killed == RANDOM_KILLS  # the delays fall within the runs, not after them


def test_store_api_appends_once_reads_committed_rows_and_replaces(tmp_path):
    """The general store: an id is committed once whatever is appended again, a reader sees the
    committed rows only, a replace keeps exactly the rows given, garbage is removed."""
    store = RowStore(tmp_path / "cells")
    assert store.ids() == set() and store.read() == {}
    assert store.append({"a": {"x": 1.0}, "b": {"x": 2.0, "note": "two"}}) == 2
    assert store.append({"b": {"x": 99.0}, "c": {"x": 3.0}}) == 1
    assert RowStore(tmp_path / "cells").read() == {"a": {"x": 1.0, "note": None}, "b": {"x": 2.0, "note": "two"},
                                                   "c": {"x": 3.0, "note": None}}
    (tmp_path / "cells" / f"part-{'f' * 32}.parquet").write_bytes(b"left by a dead writer")
    (tmp_path / "cells" / f".flightlab-tmp-{'0' * 32}").write_bytes(b"partial")
    assert RowStore(tmp_path / "cells").ids() == {"a", "b", "c"}
    fresh = RowStore(tmp_path / "cells")
    assert fresh.replace({"c": {"x": 3.0}, "d": {"x": 4.0}}) is True
    assert fresh.replace({"c": {"x": 3.0}, "d": {"x": 4.0}}) is False  # nothing to change: nothing written
    assert fresh.read() == {"c": {"x": 3.0}, "d": {"x": 4.0}}
    assert sorted(p.name for p in (tmp_path / "cells").iterdir()) == sorted(
        [RECORD, LOCK, *(part["path"] for part in fresh.record()["parts"])])


@pytest.mark.parametrize("name", ["notes.txt", "group=pd/part-0.parquet"])
def test_a_folder_that_is_not_a_dataset_is_refused_and_kept(name, tmp_path):
    from flightlab.errors import ConfigError

    (tmp_path / name).parent.mkdir(exist_ok=True)
    (tmp_path / name).write_text("mine")
    with pytest.raises(ConfigError, match=f"not a flightlab dataset .*{Path(name).name}"):
        RowStore(tmp_path, "group").append({"a": {"group": "pd", "x": 1}})
    assert (tmp_path / name).read_text() == "mine"
