"""The per-log task every engine runs: read, parse (through the cache), metrics, extras.

It runs on a worker (a local process or a Dask worker on another machine), so it takes
everything it needs as arguments and returns only small results: the run-table row and what
``extract`` makes of the flight (for the fleet report, a few kilobytes of binned columns).
"""
from __future__ import annotations

import hashlib
import warnings
from collections.abc import Callable
from contextlib import AbstractContextManager
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import flightlab
from flightlab.analysis.result_cache import (read_result, reads_outside_files, recorded_warnings, result_entry,
                                             store_result)
from flightlab.analysis.run import flight_row
from flightlab.analysis.window import Window
from flightlab.engine import Engine
from flightlab.errors import ConfigError, FlightlabWarning
from flightlab.flight import Flight
from flightlab.io import mapping_for, parser_for
from flightlab.io.cache import CACHE_FORMAT, digest_key, load_cached
from flightlab.io.files import file_hash, sha256_hex
from flightlab.sources import SourceEntry, read_entry


@dataclass(frozen=True)
class TaskSettings:
    """The settings of a batch: what is the same for every log of one analysis or report.

    Built once (by the command line from its options, or by :func:`settings_with` from keyword
    arguments) and passed whole: to the engine's workers, which read every log with it, and to
    the report builders.

    Attributes
    ----------
    window : Window
        Evaluation window of the metrics.
    mapping : Path or None
        MCAP channel mapping for every MCAP log (default: each folder's ``flightlab-mapping.toml``,
        for local files).
    reader : {"fast", "pyulog"}
        ULog parser of every worker (:data:`flightlab.io.ULOG_READERS`).
    cache_dir : Path or None
        Cache folder of parses, replays and the source index (None: parse every log).
    engine : {"local", "dask"}
        Where the per-log tasks run, unless a running engine is given (:func:`flightlab.engine.open_engine`).
    jobs : int or None
        Worker processes on this machine (default: the number of CPUs; 1 runs in this process).
    scheduler : str or None
        Dask scheduler address (``tcp://host:8786``) instead of a ``LocalCluster`` (engine ``dask``).
    dataset : str or None
        Parquet run dataset (folder or URL): rows with the same content hash and :meth:`key` are
        reused, and it is rewritten with the batch's rows (:mod:`flightlab.analysis.dataset`).
    verify : bool
        Download and hash every remote object instead of trusting the source index.

    Raises
    ------
    ConfigError
        An unknown reader or engine, a scheduler without the dask engine, the dask engine without
        the ``dask`` extra, or fewer than one job.
    """

    window: Window = Window()
    mapping: Path | None = None
    reader: str = "fast"
    cache_dir: Path | None = None
    engine: str = "local"
    jobs: int | None = None
    scheduler: str | None = None
    dataset: str | None = None
    verify: bool = False

    def __post_init__(self) -> None:
        from flightlab.engine import check_engine
        from flightlab.io import ULOG_READERS

        for name in ("mapping", "cache_dir"):
            if isinstance(value := getattr(self, name), str):
                object.__setattr__(self, name, Path(value))
        if isinstance(self.dataset, Path):
            object.__setattr__(self, "dataset", str(self.dataset))
        if self.reader not in ULOG_READERS:
            raise ConfigError(None, f"unknown ULog reader {self.reader!r} (use {', '.join(ULOG_READERS)})")
        check_engine(self.engine, self.scheduler)
        if self.jobs is not None and self.jobs < 1:
            raise ConfigError(None, f"jobs must be at least 1, got {self.jobs}")

    def key(self) -> str:
        """Names what a row depends on besides the log: flightlab's code (a digest of the package's
        files), cache format, window, mapping (path and bytes) and parser; rows with the same
        content hash and key are equal."""
        from flightlab.code_digest import code_digest

        digest = hashlib.sha256(repr((flightlab.__version__, code_digest(), CACHE_FORMAT, self.window,
                                      self.reader)).encode())
        if self.mapping is not None and self.mapping.is_file():
            digest.update(str(self.mapping.resolve()).encode() + b"\0" + self.mapping.read_bytes())
        return digest.hexdigest()[:32]

    def open_engine(self, warm: tuple[str, ...] = ()) -> AbstractContextManager[Engine]:
        """The engine these settings name, started and closed on exit
        (:func:`flightlab.engine.open_engine`); its workers import this module and the modules
        ``warm`` names (those of an ``extract`` function) when it starts."""
        from flightlab.engine import open_engine

        return open_engine(self.engine, self.scheduler, self.jobs, warm=(__name__, *warm))


def settings_with(settings: TaskSettings | None = None, **overrides: Any) -> TaskSettings:
    """``settings`` (default: :class:`TaskSettings`' defaults) with some fields replaced.

    Raises
    ------
    TypeError
        An override that is not a field of :class:`TaskSettings`.
    ConfigError
        As for :class:`TaskSettings`.
    """
    settings = settings if settings is not None else TaskSettings()
    return replace(settings, **overrides) if overrides else settings


def settings_and_engine(settings: TaskSettings | None, engine: Engine | str | None,
                        overrides: dict[str, Any]) -> tuple[TaskSettings, Engine | None]:
    """The settings of a library call and its running engine: ``engine`` is a running engine
    (returned as is) or the name of one (then ``settings.engine``, and no running engine)."""
    if isinstance(engine, str):
        return settings_with(settings, **overrides, engine=engine), None
    return settings_with(settings, **overrides), engine


@dataclass(frozen=True)
class LogJob:
    """One log to analyse: where it is, the manifest labels that apply, the hash of its bytes if known."""

    entry: SourceEntry
    labels: dict[str, str]
    sha256: str | None = None


@dataclass
class LogResult:
    """One run: its row, the hash of the log's bytes as stored, the extract of its flight (None
    without ``extract``)."""

    row: dict
    content_hash: str
    extra: Any = None


def load_entry(entry: SourceEntry, settings: TaskSettings, sha256: str | None = None) -> tuple[Flight, str]:
    """The Flight of an entry through the parse cache, and the SHA-256 of the entry's bytes.

    With ``sha256`` (the hash of the bytes, known from the source index) a cached flight is
    used without reading the file or downloading the object.
    """
    digests = []

    def read() -> bytes:
        data = read_entry(entry)
        digests.append(sha256_hex(data))
        return data

    flight = load_cached(entry.url, settings.cache_dir, settings.mapping, settings.reader, read=read, sha256=sha256)
    return flight, digests[0] if digests else sha256


def analyse_log(job: LogJob, settings: TaskSettings, extract: Callable[[Flight], Any] | None = None) -> LogResult:
    """Read one log (the cache first, for a known hash), analyse it, and ``extract(flight)`` (a small
    picklable value returned with the row) if asked.

    With a cache folder, a log analysed before with the same bytes, mapping, settings, name,
    labels and extract is not read again: its row, extract and warnings come from the result
    cache (:mod:`flightlab.analysis.result_cache`); a local file is hashed for that.

    Raises
    ------
    FlightlabError
        The log cannot be read or analysed (the engine records it as skipped with the reason).
    """
    cache_dir = settings.cache_dir
    known = job.sha256 or (file_hash(job.entry.url) if cache_dir is not None and job.entry.local else None)
    if cache_dir is not None and known is not None and (entry := _result_entry(job, settings, known, extract)):
        if (kept := read_result(entry)) is not None:
            row, extra, given = kept
            for text in given:
                warnings.warn(FlightlabWarning(text), stacklevel=2)
            return LogResult(row, known, extra)
    with recorded_warnings() as given:
        flight, content_hash = load_entry(job.entry, settings, known)
        result = LogResult(flight_row(flight, job.entry.name, job.labels, settings.window, cache_dir), content_hash,
                           extract(flight) if extract else None)
    if cache_dir is not None and not reads_outside_files(flight):
        # keyed by the bytes read, which are those hashed before unless the file changed meanwhile
        if (entry := _result_entry(job, settings, content_hash, extract)) is not None:
            store_result(entry, cache_dir, result.row, result.extra, given)
    return result


def _result_entry(job: LogJob, settings: TaskSettings, content_hash: str,
                  extract: Callable[[Flight], Any] | None) -> Path | None:
    """Where the result cache keeps a log's result (:func:`~flightlab.analysis.result_cache.result_entry`);
    None where it keeps none, as for a mapping file that is missing (the reader says so)."""
    mapping = mapping_for(job.entry.url, settings.mapping)
    if mapping is not None and not mapping.is_file():
        return None
    parse_key = digest_key(content_hash, mapping, parser_for(job.entry.url, settings.reader))
    return result_entry(settings.cache_dir, parse_key, settings.key(), job.entry.name, job.labels, extract)
