"""Per-log results read back from the cache folder are the analysis, and a hit reads no flight."""
from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

from flightlab.analysis import result_cache, task
from flightlab.analysis.result_cache import result_entry
from flightlab.analysis.task import LogJob, TaskSettings, analyse_log
from flightlab.analysis.window import Window
from flightlab.errors import CacheWarning, FlightlabWarning
from flightlab.report.fleet import fleet_columns
from flightlab.sources import resolve_source

SAMPLES = Path(__file__).resolve().parent.parent / "sample_logs"
LOG = "pd_paper-outdoor_run03.ulg.gz"


def _job(name: str = LOG, labels: dict[str, str] | None = None) -> LogJob:
    entry = next(e for e in resolve_source(str(SAMPLES)).entries if e.name == name)
    return LogJob(entry, labels or {})


def _entries(cache: Path) -> list[Path]:
    return sorted((cache / result_cache.FOLDER).glob("*.parquet"))


def _no_reading(monkeypatch) -> None:
    def refuse(*args, **kwargs):
        raise AssertionError("the flight was read again")

    monkeypatch.setattr(task, "load_entry", refuse)


def test_a_kept_result_is_the_analysis_with_its_warnings_and_reads_no_flight(tmp_path, monkeypatch):
    settings = TaskSettings(cache_dir=tmp_path)
    row_of = task.flight_row

    def warning_row(*args, **kwargs):
        warnings.warn(FlightlabWarning("a warning of the analysis"), stacklevel=1)
        warnings.warn(CacheWarning("a cache of this machine is full"), stacklevel=1)
        return row_of(*args, **kwargs)

    monkeypatch.setattr(task, "flight_row", warning_row)
    with pytest.warns(FlightlabWarning) as given:
        fresh = analyse_log(_job(), settings)
    assert sorted(str(w.message) for w in given) == ["a cache of this machine is full", "a warning of the analysis"]
    with pytest.warns(FlightlabWarning):
        assert fresh.row == analyse_log(_job(), TaskSettings()).row  # no cache: the same row
    assert len(_entries(tmp_path)) == 1
    _no_reading(monkeypatch)
    with pytest.warns(FlightlabWarning) as given:
        kept = analyse_log(_job(), settings)
    assert [str(w.message) for w in given] == ["a warning of the analysis"]  # not the cache's: it was then
    assert kept.row == fresh.row and kept.content_hash == fresh.content_hash and kept.extra is None


def test_a_fleet_extract_is_kept_with_its_row(tmp_path, monkeypatch):
    settings = TaskSettings(cache_dir=tmp_path)
    fresh = analyse_log(_job(), settings, fleet_columns)
    _no_reading(monkeypatch)
    kept = analyse_log(_job(), settings, fleet_columns)
    assert kept.row == fresh.row and sorted(kept.extra) == sorted(fresh.extra)
    for name, values in fresh.extra.items():
        assert kept.extra[name].dtype == values.dtype and np.array_equal(kept.extra[name], values, equal_nan=True)


def test_settings_name_labels_and_extract_are_in_the_key(tmp_path):
    key, whole = TaskSettings().key(), TaskSettings(window=Window("whole")).key()
    entries = {result_entry(tmp_path, "ab" * 32, key, LOG, {}, None),
               result_entry(tmp_path, "cd" * 32, key, LOG, {}, None),
               result_entry(tmp_path, "ab" * 32, whole, LOG, {}, None),
               result_entry(tmp_path, "ab" * 32, key, "renamed.ulg", {}, None),
               result_entry(tmp_path, "ab" * 32, key, LOG, {"group": "tuned"}, None),
               result_entry(tmp_path, "ab" * 32, key, LOG, {}, fleet_columns)}
    assert len(entries) == 6
    assert result_entry(tmp_path, "ab" * 32, key, LOG, {}, lambda flight: 1) is None  # nothing to name it by


def test_an_extract_that_is_not_columns_is_not_kept(tmp_path):
    analyse_log(_job(), TaskSettings(cache_dir=tmp_path), duration_of)
    assert _entries(tmp_path) == []


def duration_of(flight) -> tuple[int]:
    return (flight.meta.t0_us,)


def test_a_damaged_entry_is_replaced(tmp_path):
    settings = TaskSettings(cache_dir=tmp_path)
    fresh = analyse_log(_job(), settings)
    entry, = _entries(tmp_path)
    data = bytearray(entry.read_bytes())
    data[len(data) // 2] ^= 0xFF
    entry.write_bytes(bytes(data))
    assert analyse_log(_job(), settings).row == fresh.row
    assert result_cache.read_result(entry)[0] == fresh.row  # rewritten whole
