"""The Parquet parse cache and parallel analysis give the same results as a plain parse."""
from __future__ import annotations

from pathlib import Path

import pandas as pd

import flightlab
from flightlab.analysis.compare import analyse
from flightlab.io.cache import cache_key, load_cached, read_flight, save_flight

SAMPLES = Path(__file__).resolve().parent.parent / "sample_logs"


def test_round_trip_sim_log(tmp_path):
    flight = flightlab.load(SAMPLES / "bs-smc_paper-outdoor_run03.ulg.gz")
    save_flight(flight, tmp_path / "c.parquet")
    back = read_flight(tmp_path / "c.parquet")
    assert back.meta == flight.meta
    assert set(back.streams) == set(flight.streams)
    for name, df in flight.streams.items():
        pd.testing.assert_frame_equal(back.streams[name], df)
    pd.testing.assert_frame_equal(back.table(), flight.table())


def test_round_trip_real_log(real_logs, tmp_path):
    flight = flightlab.load(real_logs / "ulog" / "motor_failure.ulg")
    save_flight(flight, tmp_path / "c.parquet")
    back = read_flight(tmp_path / "c.parquet")
    assert back.meta == flight.meta and back.meta.modes == flight.meta.modes
    pd.testing.assert_frame_equal(back.table(), flight.table())


def test_damaged_entry_is_reparsed(tmp_path):
    log = SAMPLES / "pd_paper-outdoor_run02.ulg.gz"
    entry = tmp_path / f"{cache_key(log)}.parquet"
    entry.write_bytes(b"not parquet")
    flight = load_cached(log, tmp_path)
    assert flight.meta.controller == "pd"
    assert read_flight(entry).meta == flight.meta  # replaced by a good entry


def test_cached_and_parallel_analysis_match_plain(tmp_path):
    plain = analyse(SAMPLES, jobs=1)
    cold = analyse(SAMPLES, cache_dir=tmp_path, jobs=2)
    warm = analyse(SAMPLES, cache_dir=tmp_path, jobs=2)
    assert len(list(tmp_path.glob("*.parquet"))) == 20
    for other in (cold, warm):
        pd.testing.assert_frame_equal(other.runs, plain.runs)
        pd.testing.assert_frame_equal(other.table2, plain.table2)
