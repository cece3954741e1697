"""Faults of object storage: throttling, reset connections, errors, objects replaced during a run.

The logs are served by moto through :class:`fault_proxy.FaultProxy` on 127.0.0.1, which answers
chosen requests with ``503 SlowDown`` or ``403 AccessDenied``, resets their connection, or
replaces the object just before forwarding the read.
"""
from __future__ import annotations

import os
import urllib.request
from pathlib import Path

import fsspec
import pandas as pd
import pytest

from fault_proxy import Fault, FaultProxy
from flightlab.analysis.compare import analyse
from flightlab.analysis.dataset import RowStore
from flightlab.sources import SourceEntry, read_entry, resolve_source
from flightlab.sources.index import SourceIndex
from test_scale import SAMPLE_FILES, assert_same_analysis, make_fleet, s3_server, upload  # noqa: F401 - a fixture

SMALL = 6


@pytest.fixture
def fleet(tmp_path):
    return make_fleet(tmp_path / "logs", SMALL)


@pytest.fixture
def storage(s3_server, fleet, monkeypatch):
    """The fleet uploaded to s3://fleet/logs/; returns (a client of moto itself, through(faults)),
    where ``through`` starts a proxy with the faults and points s3fs at it."""
    import s3fs

    upstream = os.environ["AWS_ENDPOINT_URL"]
    upload(s3_server, fleet, "fleet/logs")
    direct = s3fs.S3FileSystem(endpoint_url=upstream, skip_instance_cache=True)
    proxies = []

    def through(faults: list[Fault]) -> FaultProxy:
        proxy = FaultProxy(upstream, faults).start()
        proxies.append(proxy)
        monkeypatch.setenv("AWS_ENDPOINT_URL", proxy.url)
        s3fs.S3FileSystem.clear_instance_cache()
        return proxy

    yield direct, through
    for proxy in proxies:
        proxy.stop()
    reset = urllib.request.Request(f"{upstream}/moto-api/reset", method="POST")
    urllib.request.urlopen(reset)  # moto's state is global: the next test starts with no bucket


def names(fleet: Path) -> list[str]:
    return sorted(p.relative_to(fleet).as_posix() for p in fleet.rglob("*.ulg*"))


def test_throttling_and_reset_connections_are_retried(storage, fleet, tmp_path):
    _, through = storage
    logs = names(fleet)
    proxy = through([Fault("slowdown", "GET", "list-type", at=(1,)), Fault("reset", "GET", "list-type", at=(2,)),
                     Fault("slowdown", "GET", logs[0], at=(1, 2)), Fault("reset", "GET", logs[1]),
                     Fault("reset-body", "GET", logs[2])])
    result = analyse("s3://fleet/logs/", cache_dir=tmp_path / "cache", jobs=1)
    assert_same_analysis(result, analyse(fleet, jobs=1))
    assert proxy.requests("GET", logs[0]) == ["slowdown", "slowdown", "forward"]
    assert proxy.requests("GET", logs[1]) == ["reset", "forward"]
    assert proxy.requests("GET", logs[2]) == ["reset-body", "forward"]


def test_throttling_that_does_not_end_skips_the_object_after_a_bounded_number_of_attempts(storage, fleet,
                                                                                          monkeypatch):
    _, through = storage
    monkeypatch.setitem(fsspec.config.conf, "s3", {"config_kwargs": {"retries": {"total_max_attempts": 2}}})
    logs = names(fleet)
    proxy = through([Fault("slowdown", "GET", logs[3], at=tuple(range(1, 100)))])
    result = analyse("s3://fleet/logs/", jobs=1)
    assert len(result.runs) == SMALL - 1
    [(name, reason)] = result.skipped
    assert name == logs[3] and "reduce your request rate" in reason and "\n" not in reason
    assert proxy.requests("GET", logs[3]) == ["slowdown"] * 10  # 5 attempts of s3fs, 2 of botocore each


def test_an_error_that_retrying_cannot_fix_is_not_retried(storage, fleet):
    _, through = storage
    logs = names(fleet)
    proxy = through([Fault("denied", "GET", logs[4])])
    result = analyse("s3://fleet/logs/", jobs=1)
    [(name, reason)] = result.skipped
    assert name == logs[4] and "Access Denied" in reason and "\n" not in reason
    assert proxy.requests("GET", logs[4]) == ["denied"]
    assert len(result.runs) == SMALL - 1


def test_an_object_replaced_during_the_run_is_not_analysed_and_not_indexed(storage, fleet, tmp_path):
    """One object is replaced by bytes of the same size (another gzip header time), one by
    another log, after the listing and before their reads: both are skipped with one line, the
    index keeps nothing for the listed versions, and the next run analyses the new versions."""
    direct, through = storage
    logs = names(fleet)
    same_size = bytearray((fleet / logs[0]).read_bytes())
    same_size[4] ^= 0xFF  # gzip MTIME: the same log, other bytes
    other = SAMPLE_FILES[-1]
    replacements = {logs[0]: bytes(same_size), logs[1]: other.read_bytes()}
    proxy = through([Fault("before", "GET", name, action=lambda n=name: direct.pipe_file(
        f"fleet/logs/{n}", replacements[n])) for name in replacements])
    cache = tmp_path / "cache"
    listing = resolve_source("s3://fleet/logs/")
    result = analyse(listing, cache_dir=cache, jobs=1)
    skipped = dict(result.skipped)
    assert sorted(skipped) == sorted(replacements) and len(result.runs) == SMALL - 2
    assert all("changed during the run" in reason and "\n" not in reason for reason in skipped.values())
    assert proxy.requests("GET", logs[0]) == ["before"]  # not retried: the listed bytes are gone
    index = SourceIndex(cache)
    assert [index.lookup(e) for e in listing.entries if e.name in replacements] == [None, None]
    index.close()
    again = analyse("s3://fleet/logs/", cache_dir=cache, jobs=1)
    assert not again.skipped and len(again.runs) == SMALL
    rows = again.runs.set_index("file")
    assert rows.loc[logs[1], "sha256"] == analyse(other.parent, jobs=1).runs.set_index("file").loc[other.name, "sha256"]
    assert rows.loc[logs[0], "sha256"] == analyse(fleet, jobs=1).runs.set_index("file").loc[logs[0], "sha256"]


def test_a_memory_object_rewritten_after_the_listing_is_refused(tmp_path):
    fs = fsspec.filesystem("memory")
    fs.pipe_file("/changing/a.ulg", b"first version")
    [entry] = resolve_source("memory://changing").entries
    fs.pipe_file("/changing/a.ulg", b"other version")  # same size, new creation time
    from flightlab.errors import LogFormatError

    try:
        with pytest.raises(LogFormatError, match="changing/a.ulg: changed during the run"):
            read_entry(entry)
        assert read_entry(resolve_source("memory://changing").entries[0]) == b"other version"
        with pytest.raises(LogFormatError, match="changed during the run .*; read 13 bytes"):
            read_entry(SourceEntry(entry.url, entry.name, 3, entry.version, local=False))
    finally:
        fs.rm("/changing", recursive=True)


def test_a_dataset_on_object_storage_survives_throttled_and_reset_writes(storage, fleet, tmp_path):
    """A part's PUT is throttled; the record's PUT is applied but its reply is cut, so the client
    sends it again: the dataset holds the rows of a local run once, and a second run reads no log."""
    _, through = storage
    proxy = through([Fault("slowdown", "PUT", "part-", at=(1,)), Fault("reset-body", "PUT", "_flightlab.json")])
    cache = tmp_path / "cache"
    analyse("s3://fleet/logs/", cache_dir=cache, jobs=1, dataset="s3://fleet/runs")
    analyse(fleet, jobs=1, dataset=tmp_path / "local")
    frame = lambda rows: pd.DataFrame.from_dict(rows, orient="index").sort_index()  # noqa: E731
    pd.testing.assert_frame_equal(frame(RowStore("s3://fleet/runs", "group").read()),
                                  frame(RowStore(tmp_path / "local", "group").read()), check_exact=True)
    assert proxy.requests("PUT", "_flightlab.json")[:2] == ["reset-body", "forward"]
    before = len(proxy.requests("GET", "/fleet/logs/"))
    second = analyse("s3://fleet/logs/", cache_dir=cache, jobs=1, dataset="s3://fleet/runs")
    assert len(second.reused) == SMALL and len(proxy.requests("GET", "/fleet/logs/")) == before


class Backend:
    """An object store that answers ``info`` with one ETag (as S3 does for an SSE-KMS object,
    whose ETag is not the MD5 of its bytes)."""

    def __init__(self, etag: str) -> None:
        self.etag = etag

    def invalidate_cache(self, path: str) -> None:
        pass

    def info(self, path: str) -> dict:
        return {"size": 4, "ETag": self.etag}


def test_an_etag_that_is_not_the_md5_of_the_bytes_is_checked_by_asking_again():
    from flightlab.errors import LogFormatError
    from flightlab.sources import check_listed

    listed = '"' + "ab" * 16 + '"'
    entry = SourceEntry("s3://fleet/kms.ulg", "kms.ulg", 4, listed, local=False)
    check_listed(entry, b"data", Backend(listed), "fleet/kms.ulg")  # unchanged: accepted
    with pytest.raises(LogFormatError, match="kms.ulg: changed during the run .*now version \"cd"):
        check_listed(entry, b"data", Backend('"' + "cd" * 16 + '"'), "fleet/kms.ulg")
