"""Processes sharing a parse cache, a source index and a run dataset at once.

Two ``analyse`` runs started together on one folder, one cache and one ``--out-dataset`` give
what one run gives, and leave only whole entries; two processes parsing one log parse it once;
two batches recording into one source index both finish and lose no record.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pandas as pd
import pytest

from flightlab.analysis import result_cache
from flightlab.analysis.dataset import RowStore
from flightlab.analysis.replay_cache import BLOBS
from flightlab.io.cache import read_checked_table, read_flight
from test_scale import SAMPLE_FILES, make_fleet

REPO = Path(__file__).resolve().parent.parent


def start(args: list[str], cache: Path, code: str = "from flightlab.cli import run; run()") -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(REPO), "FLIGHTLAB_CACHE": str(cache)}
    return subprocess.Popen([sys.executable, "-c", code, *args], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def finish(proc: subprocess.Popen, timeout: float = 300) -> tuple[str, str]:
    out, err = proc.communicate(timeout=timeout)
    assert proc.returncode == 0, err
    return out, err


def frame(rows: dict[str, dict]) -> pd.DataFrame:
    return pd.DataFrame.from_dict(rows, orient="index").sort_index()


@pytest.mark.slow
def test_two_runs_at_once_on_one_cache_and_one_dataset_give_one_runs_results(tmp_path):
    fleet = make_fleet(tmp_path / "fleet", 24)  # 20 distinct logs, 4 of them twice
    args = lambda dataset: ["analyse", str(fleet), "--jobs", "1", "--format", "json",  # noqa: E731
                            "--out-dataset", str(dataset)]
    reference_out, _ = finish(start(args(tmp_path / "reference"), tmp_path / "reference-cache"))
    cache, dataset = tmp_path / "cache", tmp_path / "runs"
    first, second = start(args(dataset), cache), start(args(dataset), cache)
    outputs = [finish(first)[0], finish(second)[0]]
    assert all(json.loads(out) == json.loads(reference_out) for out in outputs)
    pd.testing.assert_frame_equal(frame(RowStore(dataset, "group").read()),
                                  frame(RowStore(tmp_path / "reference", "group").read()), check_exact=True)
    entries = sorted(p for p in cache.iterdir() if p.name not in ("replays", "results"))
    assert [p.name for p in entries if not p.name.endswith(".parquet") or p.name.startswith(".")] == []
    assert len(entries) == len(SAMPLE_FILES)  # one entry per content
    for entry in entries:
        read_flight(entry)  # every checksum verified: no torn entry
    replays = sorted((cache / "replays").iterdir())  # the sliding surface of each BS+SMC content, once
    assert [p.name for p in replays if not p.name.endswith(".parquet") or p.name.startswith(".")] == []
    assert len(replays) == sum(p.name.startswith("bs-smc") for p in SAMPLE_FILES)
    for entry in replays:
        read_checked_table(entry, BLOBS)
    results = sorted((cache / "results").iterdir())  # each log's row under its own name, once
    assert [p.name for p in results if not p.name.endswith(".parquet") or p.name.startswith(".")] == []
    assert len(results) == 24
    for entry in results:
        read_checked_table(entry, result_cache.BLOBS)


PARSE_ONCE = textwrap.dedent("""
    import sys, time
    from pathlib import Path
    import flightlab.io
    from flightlab.io.cache import flight_digest, load_cached

    log, cache, parses, go = sys.argv[1:5]
    parse = flightlab.io.load

    def slow_parse(*args, **kwargs):
        with open(parses, "a") as fh:
            fh.write("parse\\n")
        time.sleep(1.0)  # both processes are inside load_cached by then
        return parse(*args, **kwargs)

    flightlab.io.load = slow_parse
    while not Path(go).exists():
        time.sleep(0.01)
    print(flight_digest(load_cached(log, Path(cache))))
""")


def test_two_processes_loading_one_log_parse_it_once(tmp_path):
    cache, parses, go = tmp_path / "cache", tmp_path / "parses", tmp_path / "go"
    cache.mkdir()
    procs = [start([str(SAMPLE_FILES[0]), str(cache), str(parses), str(go)], cache, PARSE_ONCE) for _ in range(2)]
    time.sleep(1.5)  # both imported and waiting
    go.touch()
    digests = [finish(proc, 60)[0] for proc in procs]
    assert digests[0] == digests[1]
    assert parses.read_text().count("parse") == 1
    assert [p.suffix for p in cache.iterdir()] == [".parquet"]  # the lock file is gone


RECORDER = textwrap.dedent("""
    import sys, time
    from pathlib import Path
    from flightlab.sources import SourceEntry
    from flightlab.sources.index import SourceIndex

    cache, name = sys.argv[1:3]
    index = SourceIndex(Path(cache))  # held open for the whole batch, as a run holds it
    slowest = 0.0
    for i in range(100):
        entry = SourceEntry(f"s3://fleet/{name}/{i}.ulg", f"{i}.ulg", 1000 + i, f"etag-{i}", local=False)
        start = time.monotonic()
        index.record(entry, f"{name}-{i:060d}")
        assert index.lookup(entry) == f"{name}-{i:060d}"
        slowest = max(slowest, time.monotonic() - start)
        time.sleep(0.05)
    index.close()
    print(slowest)
""")


def test_two_batches_record_into_one_source_index_at_once(tmp_path):
    """Two batches of 5 s each: neither waits for the other's end to record."""
    from flightlab.sources import SourceEntry
    from flightlab.sources.index import SourceIndex

    procs = [start([str(tmp_path), name], tmp_path, RECORDER) for name in ("a", "b")]
    slowest = [float(finish(proc, 60)[0]) for proc in procs]
    assert max(slowest) < 1.0
    index = SourceIndex(tmp_path)
    for name in ("a", "b"):
        for i in range(100):
            entry = SourceEntry(f"s3://fleet/{name}/{i}.ulg", f"{i}.ulg", 1000 + i, f"etag-{i}", local=False)
            assert index.lookup(entry) == f"{name}-{i:060d}"
    index.close()


def test_a_damaged_source_index_is_set_aside_with_a_warning_and_rebuilt(tmp_path):
    from flightlab.errors import FlightlabWarning
    from flightlab.sources import SourceEntry
    from flightlab.sources.index import INDEX_NAME, SourceIndex

    (tmp_path / INDEX_NAME).write_bytes(b"not a database" * 100)
    entry = SourceEntry("s3://fleet/a.ulg", "a.ulg", 1000, "etag-a", local=False)
    with pytest.warns(FlightlabWarning, match="source index unreadable.*downloaded and hashed again"):
        index = SourceIndex(tmp_path)
    assert index.lookup(entry) is None
    index.record(entry, "f" * 64)
    assert index.lookup(entry) == "f" * 64
    index.close()
    assert (tmp_path / (INDEX_NAME + ".damaged")).read_bytes() == b"not a database" * 100
