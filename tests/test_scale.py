"""Fleet scale: engines, sources, the source index, the run dataset and the fleet report.

The sample logs are linked under new names to make fleets; every check compares engines and
sources against each other (never against numbers of the sample logs' content).
"""
from __future__ import annotations

import contextlib
import os
import re
import signal
import socket
import time
import urllib.request
import warnings
from pathlib import Path

import fsspec
import numpy as np
import pandas as pd
import pyarrow.dataset as ds
import pytest

from flightlab.analysis.analyse import analyse
from flightlab.engine import open_engine
from flightlab.engine.dask import DaskEngine
from flightlab.engine.local import LocalEngine
from flightlab.report.build import build_report
from flightlab.report.fleet import RESERVOIR_RUNS, GroupBands, fleet_columns
from flightlab.sources import resolve_source
from flightlab.sources.index import SourceIndex

SAMPLES = Path(__file__).resolve().parent.parent / "sample_logs"
SAMPLE_FILES = sorted(SAMPLES.glob("*.ulg*"), key=lambda p: (int(m.group(1)) if (m := re.search(r"run(\d+)", p.name))
                                                               else 0, p.name))
"""The sample logs with the controllers interleaved (run00 of each, run01 of each, ...)."""


def make_fleet(folder: Path, count: int) -> Path:
    """``count`` links to the sample logs under new names, in sub-folders of 50."""
    for i in range(count):
        target = folder / f"batch{i // 50}" / f"flight{i:04d}_{SAMPLE_FILES[i % len(SAMPLE_FILES)].name}"
        target.parent.mkdir(parents=True, exist_ok=True)
        target.symlink_to(SAMPLE_FILES[i % len(SAMPLE_FILES)])
    return folder


def assert_same_analysis(a, b):
    pd.testing.assert_frame_equal(a.runs, b.runs, check_exact=True)
    pd.testing.assert_frame_equal(a.table2, b.table2, check_exact=False, rtol=1e-12, atol=0)
    assert a.skipped == b.skipped


class RecordingEngine(LocalEngine):
    """The in-process local engine, remembering which logs it was given."""

    def __init__(self):
        super().__init__(1)
        self.names: list[str] = []

    def map(self, task, items, *shared):
        self.names.extend(job.entry.name for job in items)
        return super().map(task, items, *shared)


@pytest.fixture(scope="module")
def fleet(tmp_path_factory):
    return make_fleet(tmp_path_factory.mktemp("fleet"), 200)


@pytest.fixture(scope="module")
def fleet_cache(tmp_path_factory):
    return tmp_path_factory.mktemp("fleet-cache")


@pytest.fixture(scope="module")
def local_result(fleet, fleet_cache):
    return analyse(fleet, cache_dir=fleet_cache, jobs=2)


@pytest.fixture(scope="module")
def cluster():
    """A LocalCluster of two worker processes, shared by the tests of this module, started
    while another program holds Dask's default HTTP port (the warnings it gave: ``.started_warnings``)."""
    with socket.socket() as holder, warnings.catch_warnings(record=True) as caught:
        holder.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        with contextlib.suppress(OSError):  # already held elsewhere: as good
            holder.bind(("0.0.0.0", 8787))
            holder.listen()
        warnings.simplefilter("always")
        engine = DaskEngine(workers=2)
    engine.started_warnings = [str(w.message) for w in caught if not issubclass(w.category, ResourceWarning)]
    yield engine
    engine.close()


def test_a_local_cluster_starts_quietly_beside_another_one(cluster):
    assert cluster.started_warnings == []
    assert cluster.cluster.scheduler.http_server.address == "127.0.0.1"  # not served on every interface


def test_local_cluster_analyses_200_logs_as_the_local_engine(fleet, fleet_cache, local_result, cluster):
    assert len(local_result.runs) == 200 and not local_result.skipped
    on_dask = analyse(fleet, cache_dir=fleet_cache, engine=cluster)
    assert_same_analysis(on_dask, local_result)
    assert set(on_dask.runs["group"]) == {"bs-smc", "pd"}


def test_a_killed_worker_loses_no_completed_result(tmp_path, fleet, local_result, cluster):
    """One worker process is killed after a few results: what arrived stays, the logs the worker
    was running are skipped with the reason, the others complete on the remaining workers."""
    pids = list(cluster.client.run(os.getpid).values())
    arrived = []

    def progress(url):
        arrived.append(Path(url).relative_to(fleet).as_posix())
        if len(arrived) == 5:
            os.kill(pids[0], signal.SIGKILL)

    listing = resolve_source(fleet)
    listing.entries = listing.entries[:24]
    result = analyse(listing, engine=cluster, progress=progress)
    done = set(result.runs["file"])
    skipped = dict(result.skipped)
    assert done | set(skipped) == {e.name for e in listing.entries} and not done & set(skipped)
    assert set(arrived[:5]) <= done and 1 <= len(skipped) <= 4
    assert all("worker running it died" in reason for reason in skipped.values())
    expected = local_result.runs.set_index("file").loc[sorted(done)]
    pd.testing.assert_frame_equal(result.runs.set_index("file").loc[sorted(done)], expected, check_exact=True)


def _worker_state() -> tuple[bool, str | None]:
    return signal.getsignal(signal.SIGINT) == signal.SIG_IGN, os.environ.get("OMP_NUM_THREADS")


def test_a_restarted_worker_starts_as_the_first_ones(cluster):
    """Forked from the fork server, as at the start: SIGINT ignored, one thread per numeric library."""
    expected = (True, os.environ.get("OMP_NUM_THREADS", "1"))
    assert list(cluster.client.run(_worker_state).values()) == [expected] * 2
    victim = next(iter(cluster.client.run(os.getpid).values()))
    os.kill(victim, signal.SIGKILL)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        with contextlib.suppress(Exception):  # a worker that is going away
            pids = cluster.client.run(os.getpid)
            if len(pids) == 2 and victim not in pids.values():
                break
        time.sleep(0.2)
    assert victim not in cluster.client.run(os.getpid).values()
    assert list(cluster.client.run(_worker_state).values()) == [expected] * 2


# ----- sources -----

SMALL = 6


@pytest.fixture
def small_fleet(tmp_path):
    return make_fleet(tmp_path / "logs", SMALL)


def upload(fs, folder: Path, prefix: str, names=None):
    for path in sorted(folder.rglob("*.ulg*")):
        name = path.relative_to(folder).as_posix()
        if names is None or name in names:
            fs.pipe_file(f"{prefix}/{name}", path.read_bytes())


@pytest.fixture
def s3_server(monkeypatch):
    """An S3-compatible server (moto) on 127.0.0.1, with s3fs pointed at it."""
    from moto.server import ThreadedMotoServer
    import s3fs

    server = ThreadedMotoServer(ip_address="127.0.0.1", port=0, verbose=False)
    server.start()
    host, port = server.get_host_and_port()
    # moto keeps its buckets in this process, across servers: every test starts from none
    urllib.request.urlopen(urllib.request.Request(f"http://{host}:{port}/moto-api/reset", method="POST")).close()
    for key, value in {"AWS_ACCESS_KEY_ID": "testing", "AWS_SECRET_ACCESS_KEY": "testing",
                       "AWS_DEFAULT_REGION": "us-east-1", "AWS_ENDPOINT_URL": f"http://{host}:{port}"}.items():
        monkeypatch.setenv(key, value)
    s3fs.S3FileSystem.clear_instance_cache()
    fs = fsspec.filesystem("s3")
    fs.mkdir("fleet")
    yield fs
    s3fs.S3FileSystem.clear_instance_cache()
    server.stop()


@pytest.fixture
def memory_fs():
    fs = fsspec.filesystem("memory")
    yield fs
    fs.rm("/fleet", recursive=True) if fs.exists("/fleet") else None


def test_s3_and_memory_sources_give_the_local_folder_results(small_fleet, s3_server, memory_fs, tmp_path):
    upload(s3_server, small_fleet, "fleet/logs")
    upload(memory_fs, small_fleet, "/fleet/logs")
    local = analyse(small_fleet, jobs=1)
    assert len(local.runs) == SMALL
    for url in ("s3://fleet/logs/", "memory://fleet/logs"):
        listing = resolve_source(url)
        assert [e.name for e in listing.entries] == sorted(local.runs["file"])
        assert all(e.size and e.version for e in listing.entries)
        assert_same_analysis(analyse(listing, cache_dir=tmp_path / url[:2], jobs=1), local)


def test_unchanged_objects_are_not_read_again_and_verify_reads_them(small_fleet, memory_fs, tmp_path):
    upload(memory_fs, small_fleet, "/fleet/logs")
    cache, dataset = tmp_path / "cache", tmp_path / "runs"
    first = analyse("memory://fleet/logs", cache_dir=cache, dataset=dataset, engine=RecordingEngine())
    index = SourceIndex(cache)
    assert all(index.lookup(e) for e in resolve_source("memory://fleet/logs").entries)
    index.close()
    again, verified = RecordingEngine(), RecordingEngine()
    second = analyse("memory://fleet/logs", cache_dir=cache, dataset=dataset, engine=again)
    third = analyse("memory://fleet/logs", cache_dir=cache, dataset=dataset, engine=verified, verify=True)
    assert again.names == [] and len(second.reused) == SMALL
    assert len(verified.names) == SMALL and third.reused == []
    assert_same_analysis(second, first)
    assert_same_analysis(third, first)


@pytest.mark.parametrize("kind", ["local", "memory"])
def test_incremental_run_analyses_only_new_logs(kind, small_fleet, memory_fs, tmp_path):
    names = sorted(p.relative_to(small_fleet).as_posix() for p in small_fleet.rglob("*.ulg*"))
    if kind == "local":
        source, growing = str(tmp_path / "growing"), tmp_path / "growing"
        add = lambda name: ((growing / name).parent.mkdir(parents=True, exist_ok=True),  # noqa: E731
                            (growing / name).symlink_to(small_fleet / name))
    else:
        source = "memory://fleet/growing"
        add = lambda name: upload(memory_fs, small_fleet, "/fleet/growing", {name})  # noqa: E731
    for name in names[:4]:
        add(name)
    dataset, cache = tmp_path / "runs", tmp_path / "cache"
    analyse(source, cache_dir=cache, dataset=dataset, engine=RecordingEngine())
    for name in names[4:]:
        add(name)
    engine = RecordingEngine()
    grown = analyse(source, cache_dir=cache, dataset=dataset, engine=engine)
    assert engine.names == names[4:] and sorted(grown.reused) == names[:4]
    assert_same_analysis(grown, analyse(source, jobs=1))
    table = ds.dataset(dataset, format="parquet", partitioning="hive").to_table().to_pandas()
    assert sorted(table["file"]) == names and set(table["group"]) == {"bs-smc", "pd"}
    assert table["settings_key"].nunique() == 1 and table["content_sha256"].str.len().eq(64).all()
    assert sorted(p.name for p in dataset.iterdir() if p.is_dir()) == ["group=bs-smc", "group=pd"]


def test_glob_and_manifest_sources(small_fleet, tmp_path):
    names = sorted(p.relative_to(small_fleet).as_posix() for p in small_fleet.rglob("*.ulg*"))
    assert [e.name for e in resolve_source(f"{small_fleet}/**/*pd*.ulg.gz").entries] == \
        [n for n in names if "pd" in Path(n).name]
    manifest = small_fleet / "fleet.toml"
    manifest.write_text("[labels]\n" + "".join(f'"{n}" = "set-{i % 2}"\n' for i, n in enumerate(names[:3])))
    listing = resolve_source(manifest)
    assert [e.name for e in listing.entries] == names[:3]
    assert listing.labels_for(listing.entries[0]) == {names[0]: "set-0"}


def test_engine_errors_are_user_errors(monkeypatch):
    import flightlab.engine.dask
    from flightlab.errors import ConfigError

    monkeypatch.setattr(flightlab.engine.dask, "CONNECT_TIMEOUT_S", 1)
    with pytest.raises(ConfigError, match="needs --engine dask"):
        with open_engine("local", scheduler="tcp://127.0.0.1:1"):
            pass
    with pytest.raises(ConfigError, match="cannot reach the Dask scheduler"):
        DaskEngine("tcp://127.0.0.1:1")


# ----- the fleet report -----

def test_bands_are_the_quantiles_of_the_runs_and_memory_is_bounded():
    rng = np.random.default_rng(1)
    runs = [{name: rng.normal(size=n).astype(np.float32) for name in fleet_columns.__globals__["BAND_QUANTITIES"]}
            for n in (10, 12, 12, 9)]
    group = GroupBands("g")
    for run in runs:
        group.add(run)
    bands = group.bands()
    stack = np.full((4, 12), np.nan)
    for i, run in enumerate(runs):
        stack[i, : len(run["e_x"])] = run["e_x"]
    np.testing.assert_allclose(bands["q50_e_x"], np.nanpercentile(stack.astype(np.float32), 50, axis=0), rtol=1e-6)
    assert list(bands["runs"]) == [4] * 9 + [3] + [2, 2]
    for _ in range(RESERVOIR_RUNS + 200):
        group.add(runs[0])
    assert group.runs == RESERVOIR_RUNS + 204 and len(group.kept) == RESERVOIR_RUNS


def test_fleet_columns_are_bin_means_of_the_flight():
    import flightlab
    from flightlab.report.fleet import BIN_S
    from flightlab.report.runs import plot_columns

    flight = flightlab.load(SAMPLE_FILES[0])
    binned = fleet_columns(flight)
    full = plot_columns(flight.table())
    inside = (full["t"] >= 10 * BIN_S) & (full["t"] < 11 * BIN_S)
    assert binned["e_x"][10] == pytest.approx(np.nanmean(full["e_x"][inside]), rel=1e-6)
    assert len(binned["e_x"]) == int(full["t"].max() // BIN_S) + 1


def test_fleet_report_on_dask_is_small_and_paged(fleet, fleet_cache, cluster, tmp_path, monkeypatch):
    """Above the threshold (lowered here, as the page length) the fleet report is written; its size
    extrapolated to 1,000 logs is under 20 MB: all but the run table is independent of the number
    of runs. (The comparison report below the threshold is the subject of test_report.py.)"""
    import flightlab.report.fleet_page as fleet_page

    monkeypatch.setattr(fleet_page, "FLEET_THRESHOLD", 20)
    monkeypatch.setattr(fleet_page, "RUN_PAGE", 10)
    listing = resolve_source(fleet)
    listing.entries = listing.entries[:25]
    out = build_report(listing, tmp_path / "fleet.html", cache_dir=fleet_cache, engine=cluster, command_line="test")
    html = out.read_text()
    assert html.count("<details class='runs-page'") == 3 and "runs 21-25 of 25" in html
    assert "bands-0-errors" in html and "bands-1-controls" in html and "id='table-2'" in html
    table = html[html.index("<h2>Runs</h2>"):html.index("<h2>Skipped files</h2>")]
    assert len(html) - len(table) + len(table) / len(listing.entries) * 1000 < 20e6


def test_cli_reads_a_url_and_writes_a_dataset(small_fleet, memory_fs, tmp_path):
    import json

    from typer.testing import CliRunner

    from flightlab.cli import app

    upload(memory_fs, small_fleet, "/fleet/cli")
    runner = CliRunner()
    folder = runner.invoke(app, ["analyse", str(small_fleet), "--format", "json", "--jobs", "1"])
    url = runner.invoke(app, ["analyse", "memory://fleet/cli", "--format", "json", "--jobs", "1",
                              "--out-dataset", str(tmp_path / "runs")])
    assert folder.exit_code == 0 and url.exit_code == 0, url.output
    assert json.loads(url.stdout) == json.loads(folder.stdout)
    assert "6 rows, 0 reused" in url.stderr
    bad = runner.invoke(app, ["analyse", str(small_fleet), "--scheduler", "tcp://127.0.0.1:1"])
    assert bad.exit_code == 2 and "--scheduler needs --engine dask" in bad.stderr
