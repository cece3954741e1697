"""A batch: every log of a SOURCE through one engine, rows reused where nothing changed.

For each entry of the listing: a remote object whose (URL, size, version) the source index
knows has a known content hash (a local file is hashed where there are rows to reuse); a
known hash whose row is in the run dataset with the same settings key is reused without
reading the object. Every other log becomes one task
(:func:`flightlab.analysis.task.analyse_log`) on the engine. Results are consumed as they
complete, so the caller holds rows and small extracts, never flights.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from flightlab.analysis.dataset import RunDataset
from flightlab.analysis.run import label_of
from flightlab.analysis.task import LogJob, LogResult, TaskSettings, analyse_log
from flightlab.engine import Engine
from flightlab.flight import Flight
from flightlab.io.files import file_hash
from flightlab.sources import Listing, SourceEntry
from flightlab.sources.index import SourceIndex


@dataclass
class Batch:
    """Rows in listing order with the hashes of their logs' bytes, skipped files with reasons,
    and the runs whose rows were reused."""

    rows: list[dict]
    hashes: list[str]
    skipped: list[tuple[str, str]]
    reused: list[str] = field(default_factory=list)


def relabelled(row: dict, entry: SourceEntry, labels: dict[str, str]) -> dict:
    """A stored row under this entry's name, grouped as a fresh analysis would group it."""
    controller = row["group"] if row["label_source"] == "log metadata" else None
    group, source = label_of(entry.name, controller, labels)
    return {**row, "file": entry.name, "group": group, "label_source": source}


def known_hash(entry: SourceEntry, index: SourceIndex | None, verify: bool, local: bool) -> str | None:
    """The content hash of an entry without downloading it: a remote object's from the index
    (unless ``verify``), a local file's by hashing it when ``local`` (there are rows to reuse)."""
    if entry.local:
        return file_hash(entry.url) if local else None
    return None if verify or index is None else index.lookup(entry)


def indexed_hashes(listing: Listing, settings: TaskSettings) -> dict[str, str]:
    """The content hashes the source index knows for the listing's remote objects, by entry name
    (after a batch: every object it read), so that reading them again from the parse cache
    downloads nothing."""
    if settings.cache_dir is None or all(entry.local for entry in listing.entries):
        return {}
    index = SourceIndex(settings.cache_dir)
    try:
        return {entry.name: known for entry in listing.entries
                if not entry.local and (known := index.lookup(entry)) is not None}
    finally:
        index.close()


def run_batch(listing: Listing, settings: TaskSettings, engine: Engine, index: SourceIndex | None = None,
              dataset: RunDataset | None = None,
              extract: Callable[[Flight], Any] | None = None,
              progress: Callable[[str], None] | None = None,
              on_result: Callable[[LogResult], None] | None = None) -> Batch:
    """Analyse every entry of ``listing`` on ``engine``.

    Parameters
    ----------
    listing : Listing
    settings : TaskSettings
        With ``settings.verify``, the index is ignored: every object is read and hashed.
    engine : Engine
    index : SourceIndex, optional
        Content hashes of remote objects; updated with every hash found.
    dataset : RunDataset, optional
        The run dataset: its rows are reused (not when ``extract`` needs the flights), fresh rows
        are committed to it as they arrive.
    extract : callable, optional
        ``extract(flight)`` on the worker: a small picklable value returned with each fresh row.
    progress : callable, optional
        Called with each log's path or URL when it is done.
    on_result : callable, optional
        Called with each fresh :class:`LogResult` as it arrives (the extracts are not kept).
    """
    key = settings.key()
    stored = dataset.stored if dataset is not None else None
    outcomes: dict[str, tuple[bool, object]] = {}
    hashes: dict[str, str] = {}
    jobs, reused = [], []
    for entry in listing.entries:
        labels = listing.labels_for(entry)
        known = known_hash(entry, index, settings.verify, local=bool(stored))
        row = None if known is None or extract is not None else (stored or {}).get((known, key))
        if row is not None:
            outcomes[entry.name] = (True, relabelled(row, entry, labels))
            hashes[entry.name] = known
            reused.append(entry.name)
            if progress:
                progress(entry.url)
            continue
        jobs.append(LogJob(entry, labels, known))
    try:
        for outcome in engine.map(analyse_log, jobs, settings, extract):
            entry = jobs[outcome.index].entry
            if outcome.ok:
                result: LogResult = outcome.value
                outcomes[entry.name] = (True, result.row)
                hashes[entry.name] = result.content_hash
                if index is not None:
                    index.record(entry, result.content_hash)
                if dataset is not None:
                    dataset.add(result.row, result.content_hash)
                if on_result:
                    on_result(result)
            else:
                outcomes[entry.name] = (False, outcome.value)
            if progress:
                progress(entry.url)
    finally:
        if dataset is not None:
            dataset.flush()  # what was analysed is kept even if the batch stops here
    names = [e.name for e in listing.entries]
    done = [n for n in names if outcomes[n][0]]
    return Batch([outcomes[n][1] for n in done], [hashes[n] for n in done],
                 [(n, outcomes[n][1]) for n in names if not outcomes[n][0]], reused)

