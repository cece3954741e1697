"""Replays read back from the cache folder are the replays, and a warm report loads no compiled code."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pandas as pd
import pytest

import flightlab
from flightlab.analysis import replay_cache
from flightlab.analysis.replay import replay
from flightlab.analysis.replay_cache import cached_replay, replay_key
from flightlab.code_digest import tree_digest
from flightlab.errors import FlightlabWarning

SAMPLES = Path(__file__).resolve().parent.parent / "sample_logs"
LOG = SAMPLES / "bs-smc_paper-calibrated_run00.ulg.gz"


def _same(a, b) -> None:
    pd.testing.assert_frame_equal(a.table, b.table, check_exact=True)
    pd.testing.assert_frame_equal(a.comparison, b.comparison, check_exact=True)
    assert a.note == b.note and a.summary() == b.summary()


def _entries(cache: Path) -> list[Path]:
    return sorted((cache / "replays").glob("*.parquet"))


def test_a_cached_replay_is_the_replay_and_is_not_recomputed(tmp_path, monkeypatch):
    flight = flightlab.load(LOG)
    fresh = cached_replay(flight, "bs-smc", tmp_path)
    _same(fresh, replay(flight, "bs-smc"))
    assert len(_entries(tmp_path)) == 1

    def no_replay(*args, **kwargs):
        raise AssertionError("replayed again")

    monkeypatch.setattr(replay_cache, "replay", no_replay)
    _same(cached_replay(flight, "bs-smc", tmp_path), fresh)


def test_controller_gains_rate_and_flight_are_in_the_key():
    flight = flightlab.load(LOG)
    keys = {replay_key(flight, "bs-smc", None, 100.0), replay_key(flight, "pd", None, 100.0),
            replay_key(flight, "bs-smc", "paper", 100.0), replay_key(flight, "bs-smc", None, 50.0),
            replay_key(flightlab.load(SAMPLES / "bs-smc_paper-calibrated_run01.ulg.gz"), "bs-smc", None, 100.0)}
    flight.meta = replace(flight.meta, info={**flight.meta.info, "flightlab_gains": "paper"})
    keys.add(replay_key(flight, "bs-smc", None, 100.0))  # the log's own gain set is metadata
    assert len(keys) == 6


def test_a_gain_file_is_keyed_by_its_content(tmp_path):
    flight = flightlab.load(LOG)
    gains = tmp_path / "gains.toml"
    gains.write_text((Path(flightlab.__file__).parent / "control/presets/fair-pd.toml").read_text())
    before = replay_key(flight, "pd", str(gains), 100.0)
    assert before != replay_key(flight, "pd", "fair-pd", 100.0)
    gains.write_text(gains.read_text() + "\n# edited\n")
    assert replay_key(flight, "pd", str(gains), 100.0) != before


def test_an_entry_that_is_not_a_replay_table_is_a_miss(tmp_path):
    from flightlab.io.cache import write_checked_table

    flight = flightlab.load(LOG)
    fresh = cached_replay(flight, "pd", tmp_path)
    entry, = _entries(tmp_path)
    columns = {c: fresh.table[c].to_numpy().astype("int8") for c in fresh.table.columns}  # checksums recomputed
    write_checked_table(entry, columns, {name: b"null" for name in replay_cache.BLOBS})
    _same(cached_replay(flight, "pd", tmp_path), fresh)


def test_a_cache_that_cannot_keep_the_entry_does_not_fail_the_replay(tmp_path):
    flight = flightlab.load(LOG)
    (tmp_path / "replays").write_text("a file where the folder should be")
    with pytest.warns(FlightlabWarning, match=f"cache folder {tmp_path} cannot be written"):
        _same(cached_replay(flight, "pd", tmp_path), replay(flight, "pd"))


def test_an_unwritable_cache_folder_is_said_once_and_skipped(tmp_path):
    from typer.testing import CliRunner

    from flightlab.cli import app

    blocked = tmp_path / "cache"
    blocked.write_text("not a folder")
    result = CliRunner(env={"FLIGHTLAB_CACHE": str(blocked)}).invoke(
        app, ["report", str(LOG), "-o", str(tmp_path / "r.html")])
    assert result.exit_code == 0, result.output
    assert result.output.count(f"cache folder {blocked} cannot be written") == 1
    assert (tmp_path / "r.html").is_file()


def test_a_damaged_entry_is_replaced(tmp_path):
    flight = flightlab.load(LOG)
    fresh = cached_replay(flight, "pd", tmp_path)
    entry, = _entries(tmp_path)
    data = bytearray(entry.read_bytes())
    data[len(data) // 3] ^= 0xFF
    entry.write_bytes(bytes(data))
    _same(cached_replay(flight, "pd", tmp_path), fresh)
    _same(replay_cache._read(entry), fresh)  # rewritten whole


def test_the_code_digest_follows_every_file_but_compiled_bytecode(tmp_path):
    (tmp_path / "control").mkdir()
    (tmp_path / "control" / "gains.toml").write_text("k = 1\n")
    before = tree_digest(tmp_path)
    (tmp_path / "control" / "__pycache__").mkdir()
    (tmp_path / "control" / "__pycache__" / "x.pyc").write_bytes(b"\0")
    assert tree_digest(tmp_path) == before
    (tmp_path / "control" / "gains.toml").write_text("k = 2\n")
    assert tree_digest(tmp_path) != before


@pytest.mark.parametrize("command", ["comparison", "single"])
def test_a_warm_report_loads_neither_numba_nor_the_controllers(tmp_path, command):
    """The second report reads its replays from the cache; one flight's page has no statistics to
    load scipy.stats for (a second of start-up)."""
    target = [str(SAMPLES)] if command == "comparison" else [str(LOG)]
    code = ("import json, sys\nfrom flightlab.cli import run\nsys.argv = ['flightlab', 'report', *sys.argv[1:]]\n"
            "try:\n    run()\nexcept SystemExit:\n    pass\n"
            "print(json.dumps(sorted(m for m in sys.modules if m in ('numba', 'scipy.stats') "
            "or m.startswith('flightlab.control'))))")
    env = {**os.environ, "FLIGHTLAB_CACHE": str(tmp_path / "cache")}
    loaded = []
    for _ in range(2):
        out = subprocess.run([sys.executable, "-c", code, *target, "-o", str(tmp_path / "r.html")], env=env,
                             capture_output=True, text=True, check=True, cwd=tmp_path).stdout
        loaded.append(json.loads(out.strip().splitlines()[-1]))
    assert "numba" in loaded[0] and loaded[1] == (["scipy.stats"] if command == "comparison" else [])
    # comparison: the sliding surface of each of the 10 BS+SMC runs (controller metrics), one of
    # which is the report's BS+SMC replay, and the report's PD replay
    assert len(_entries(tmp_path / "cache")) == (11 if command == "comparison" else 1)
