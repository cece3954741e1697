"""The Parquet parse cache and parallel analysis give the same results as a plain parse."""
from __future__ import annotations

import os
import time
from pathlib import Path

import pandas as pd

import flightlab
from flightlab.analysis.analyse import analyse
from flightlab.io.cache import cache_key, load_cached, read_flight, save_flight

SAMPLES = Path(__file__).resolve().parent.parent / "sample_logs"


def test_round_trip_sim_log(tmp_path):
    flight = flightlab.load(SAMPLES / "bs-smc_paper-calibrated_run03.ulg.gz")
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
    log = SAMPLES / "pd_paper-calibrated_run02.ulg.gz"
    entry = tmp_path / f"{cache_key(log)}.parquet"
    entry.write_bytes(b"not parquet")
    flight = load_cached(log, tmp_path)
    assert flight.meta.controller == "pd"
    assert read_flight(entry).meta == flight.meta  # replaced by a good entry


def test_temporary_files_of_killed_writers_are_removed_once_old(tmp_path, monkeypatch):
    """A write killed mid-way (SIGKILL) leaves its temporary file; the next store into the folder
    removes those older than an hour, and nothing else."""
    import flightlab.io.cache as cache

    monkeypatch.setattr(cache, "_swept", set())
    old, young = tmp_path / ".0123abcd.parquet.k3j_h5g6", tmp_path / ".4567ef01.parquet.a1b2c3d4"
    kept = [young, tmp_path / ".keep", tmp_path / "notes.k3j_h5g6", tmp_path / ".cache.lock"]
    for path in (old, *kept):
        path.write_bytes(b"partial")
    hours_ago = time.time() - 7200
    for path in (old, *kept[1:]):
        os.utime(path, (hours_ago, hours_ago))
    assert load_cached(SAMPLES / "pd_paper-calibrated_run02.ulg.gz", tmp_path).meta.controller == "pd"
    assert not old.exists() and all(path.exists() for path in kept)


def test_cached_and_parallel_analysis_match_plain(tmp_path):
    plain = analyse(SAMPLES, jobs=1)
    cold = analyse(SAMPLES, cache_dir=tmp_path, jobs=2)
    warm = analyse(SAMPLES, cache_dir=tmp_path, jobs=2)
    assert len(list(tmp_path.glob("*.parquet"))) == 20
    for other in (cold, warm):
        pd.testing.assert_frame_equal(other.runs, plain.runs)
        pd.testing.assert_frame_equal(other.table2, plain.table2)


# ----- the key: the reader and the code a parse depends on -----

def test_warm_cache_serves_the_reader_asked_for(tmp_path):
    """A cache warmed by the fast reader does not answer for pyulog, nor the other way round."""
    log = SAMPLES / "bs-smc_paper-calibrated_run00.ulg.gz"
    assert load_cached(log, tmp_path).meta.reader == "fast"
    assert load_cached(log, tmp_path, reader="pyulog").meta.reader == "pyulog"
    assert load_cached(log, tmp_path).meta.reader == "fast"            # each parse kept under its own key
    assert load_cached(log, tmp_path, reader="pyulog").meta.reader == "pyulog"
    assert len(list(tmp_path.glob("*.parquet"))) == 2


def test_cli_reader_with_a_warm_cache(tmp_path, monkeypatch):
    """``analyse --reader pyulog`` after a fast analysis parses with pyulog, in the worker processes too."""
    import shutil

    from typer.testing import CliRunner

    from flightlab.cli import app

    folder = tmp_path / "logs"
    folder.mkdir()
    names = ["bs-smc_paper-calibrated_run00.ulg.gz", "pd_paper-calibrated_run00.ulg.gz", "pd_paper-calibrated_run01.ulg.gz"]
    for name in names:
        shutil.copy(SAMPLES / name, folder / name)
    monkeypatch.setenv("FLIGHTLAB_CACHE", str(tmp_path / "cache"))
    runner = CliRunner()
    for reader in ("fast", "pyulog"):
        result = runner.invoke(app, ["analyse", str(folder), "--jobs", "2", "--reader", reader, "--format", "csv"])
        assert result.exit_code == 0, result.stderr
    for name in names:
        for reader in ("fast", "pyulog"):
            assert read_flight(tmp_path / "cache" / f"{cache_key(folder / name, reader=reader)}.parquet").meta.reader \
                == reader


def _package_copy(tmp_path) -> Path:
    import shutil

    copy = tmp_path / "flightlab"
    shutil.copytree(Path(flightlab.__file__).parent, copy, ignore=shutil.ignore_patterns("__pycache__"))
    return copy


def test_code_digest_follows_the_parse_code(tmp_path):
    """An edit to the assembly step, to a module the readers import (jit.py) or to a data file they read
    changes the digest; an edit to the report, which no parse imports, does not."""
    from flightlab.io.parse_digest import digest_of

    copy = _package_copy(tmp_path)
    original = digest_of(copy)
    assert original == digest_of(Path(flightlab.__file__).parent)   # relative paths and bytes only
    for part in ("io/assemble.py", "jit.py", "io/mcap/msg/VehicleOdometry.msg"):
        edited = copy / part
        before = edited.read_bytes()
        edited.write_bytes(before + b"\n# edited\n")
        assert digest_of(copy) != original, part
        edited.write_bytes(before)
    report = copy / "report" / "build.py"
    report.write_bytes(report.read_bytes() + b"\n# edited\n")
    assert digest_of(copy) == original


def test_code_digest_files_are_the_import_closure():
    """The files hashed are io/, flight.py, frames.py and the closure of their flightlab imports, as
    Python's own parser finds them (every import statement, at any depth)."""
    import ast

    from flightlab.io.parse_digest import NOT_FOLLOWED, parse_code_files

    package = Path(flightlab.__file__).parent

    def module_file(module: str) -> Path | None:
        base = package.joinpath(*module.split(".")[1:])
        return next((p for p in (base.with_suffix(".py"), base / "__init__.py") if p.is_file()), None)

    start = [*sorted((package / "io").rglob("*.py")), package / "flight.py", package / "frames.py"]
    closure, pending = set(), [p for p in start if "__pycache__" not in p.parts]
    while pending:
        path = pending.pop()
        if path in closure:
            continue
        closure.add(path)
        for node in ast.walk(ast.parse(path.read_text())):
            modules = []
            if isinstance(node, ast.Import):
                modules = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                modules = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
            for module in modules:
                parts = module.split(".")
                if parts[0] != "flightlab" or module.startswith(NOT_FOLLOWED):
                    continue
                pending.extend(f for depth in range(1, len(parts) + 1)
                               if (f := module_file(".".join(parts[:depth]))) is not None)
    hashed = {name for name in parse_code_files(package) if name.endswith(".py")}
    assert hashed == {p.relative_to(package).as_posix() for p in closure}
    assert {"jit.py", "errors.py", "atomic.py", "io/mcap/reader.py"} <= hashed
    assert "report/build.py" not in hashed and "notebook.py" not in hashed


def test_an_edited_reader_is_a_cache_miss(tmp_path, monkeypatch):
    """With the digest of a package copy whose io/assemble.py was edited, a warm entry is not used:
    the log is parsed again and stored under a new key; the numpy or pyulog version does the same."""
    import flightlab.io
    import flightlab.io.parse_digest as parse_digest

    log = SAMPLES / "pd_paper-calibrated_run03.ulg.gz"
    load_cached(log, tmp_path)
    parses = []
    real_load = flightlab.io.load
    monkeypatch.setattr(flightlab.io, "load", lambda *a, **k: parses.append(a[0]) or real_load(*a, **k))
    load_cached(log, tmp_path)
    assert parses == []                                                 # warm: no parse
    copy = _package_copy(tmp_path / "pkg")
    (copy / "io" / "assemble.py").write_text((copy / "io" / "assemble.py").read_text() + "\n# edited\n")
    monkeypatch.setattr(parse_digest, "parse_digest", lambda: parse_digest.digest_of(copy))
    assert load_cached(log, tmp_path).meta.controller == "pd"
    assert parses == [log] and len(list(tmp_path.glob("*.parquet"))) == 2
    monkeypatch.setattr(parse_digest, "parse_digest", lambda: parse_digest.digest_of(Path(flightlab.__file__).parent))
    real_version = parse_digest.library_version
    monkeypatch.setattr(parse_digest, "library_version", lambda name: "0.0" if name == "numpy" else real_version(name))
    load_cached(log, tmp_path)
    assert parses == [log, log] and len(list(tmp_path.glob("*.parquet"))) == 3


def test_code_digest_is_computed_once_per_process():
    """The digest is kept once computed; the library versions are those the package metadata names."""
    from importlib.metadata import version

    from flightlab.io.parse_digest import LIBRARIES, library_version, parse_digest

    parse_digest.cache_clear()
    first = parse_digest()
    assert parse_digest() == first and parse_digest.cache_info().hits == 1
    assert [library_version(name) for name in LIBRARIES] == [version(name) for name in LIBRARIES]
