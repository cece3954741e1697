"""Per-log results read back from the cache folder are the analysis, and a hit reads no flight."""
from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

import flightlab
from flightlab.analysis import result_cache, task
from flightlab.analysis.result_cache import result_entry
from flightlab.analysis.task import LogJob, TaskSettings, analyse_log
from flightlab.analysis.window import Window
from flightlab.errors import CacheWarning, FlightlabWarning
from flightlab.io.simlog import write_sim_ulog
from flightlab.report.fleet import fleet_columns
from flightlab.sim.runner import simulate
from flightlab.sources import resolve_source

SAMPLES = Path(__file__).resolve().parent.parent / "sample_logs"
LOG = "pd_paper-calibrated_run03.ulg.gz"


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
    # an extract whose code the key cannot follow is never kept
    assert result_entry(tmp_path, "ab" * 32, key, LOG, {}, lambda flight: 1) is None
    assert result_entry(tmp_path, "ab" * 32, key, LOG, {}, start_time) is None


def start_time(flight) -> dict[str, np.ndarray]:
    return {"t0": np.array([flight.meta.t0_us], dtype=np.float64)}


def test_the_mapping_of_the_folder_is_in_the_key(tmp_path):
    folder = tmp_path / "bags"
    folder.mkdir()
    (folder / "flight.mcap").write_bytes(b"not read: the key needs only its hash")
    job = LogJob(resolve_source(str(folder)).entries[0], {})
    settings = TaskSettings(cache_dir=tmp_path / "cache")
    entries = [task._result_entry(job, settings, "ab" * 32, None)]
    mapping = folder / "flightlab-mapping.toml"
    mapping.write_text('vehicle = "quadrotor"\n')
    entries.append(task._result_entry(job, settings, "ab" * 32, None))
    mapping.write_text('vehicle = "quadrotor"\n# edited\n')
    entries.append(task._result_entry(job, settings, "ab" * 32, None))
    assert len(set(entries)) == 3 and None not in entries
    missing = TaskSettings(cache_dir=tmp_path / "cache", mapping=tmp_path / "gone.toml")
    assert task._result_entry(job, missing, "ab" * 32, None) is None  # the reader says what is wrong


def test_a_row_that_reads_a_gain_file_is_not_kept(tmp_path):
    gains = tmp_path / "gains.toml"
    gains.write_text((Path(flightlab.__file__).parent / "control/presets/fair-pd.toml").read_text())
    result = simulate("pd", seed=3, wind="none")
    result.settings["gains"] = str(gains)
    log = write_sim_ulog(result, tmp_path / "logs" / "pd_run.ulg")
    job = LogJob(resolve_source(str(log.parent)).entries[0], {})
    analyse_log(job, TaskSettings(cache_dir=tmp_path / "cache"))
    assert _entries(tmp_path / "cache") == []  # the file may change while the log does not


@pytest.mark.parametrize("extract", [(1, 2), {"t": np.array([1 + 2j])}, {"name": np.array(["a"])},
                                     {"a": np.zeros(2), "b": np.zeros(3)}])
def test_an_extract_an_entry_cannot_hold_is_not_kept(tmp_path, extract):
    entry = tmp_path / result_cache.FOLDER / "entry.parquet"
    result_cache.store_result(entry, tmp_path, {"file": LOG}, extract, [])
    assert not entry.exists()


def test_a_row_json_cannot_carry_is_not_kept(tmp_path):
    entry = tmp_path / result_cache.FOLDER / "entry.parquet"
    result_cache.store_result(entry, tmp_path, {"file": LOG, "odd": object()}, None, [])
    assert not entry.exists()


def test_a_damaged_entry_is_read_again_and_replaced(tmp_path, monkeypatch):
    settings = TaskSettings(cache_dir=tmp_path)
    fresh = analyse_log(_job(), settings)
    entry, = _entries(tmp_path)
    data = bytearray(entry.read_bytes())
    data[len(data) // 2] ^= 0xFF
    entry.write_bytes(bytes(data))
    assert result_cache.read_result(entry) is None and not entry.exists()  # a miss, removed
    entry.write_bytes(bytes(data))
    loaded = []
    load = task.load_entry
    monkeypatch.setattr(task, "load_entry", lambda *args: loaded.append(1) or load(*args))
    assert analyse_log(_job(), settings).row == fresh.row and loaded == [1]
    assert entry.read_bytes() != bytes(data) and result_cache.read_result(entry)[0] == fresh.row  # rewritten whole
