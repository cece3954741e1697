"""Per-log analysis results kept in the cache folder, so that a run over logs analysed before
reads their rows instead of loading and analysing their flights.

An entry is one checksummed Parquet file (:func:`flightlab.io.cache.write_checked_table`) under
``results/`` in the cache folder: the run-table row and the warnings the analysis gave, as JSON,
and the extract of the flight (a dict of equal-length numeric 1-D arrays) as its columns. Its
name is a key over the log's parse-cache key (its bytes' hash, the mapping that applies to it,
the parser and the parsing code and libraries), the batch's settings key
(:meth:`flightlab.analysis.task.TaskSettings.key`: flightlab's code, cache format, window,
mapping, reader), the log's name and manifest labels (the row names both), the extract function
(flightlab's own only) and the numeric libraries' versions. A result that depends on a file no
key covers (a gain file the log names) is not kept, nor one an entry cannot hold. A damaged entry
is a miss (removed and replaced); an entry that cannot be written is left out.
"""
from __future__ import annotations

import contextlib
import functools
import hashlib
import importlib.metadata
import json
import pickle
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from flightlab.errors import CacheWarning, FlightlabWarning
from flightlab.flight import Flight
from flightlab.io.cache import DamagedEntry, read_checked_table, read_entry, store_entry, write_checked_table

FOLDER = "results"
"""Subfolder of the cache folder that holds the entries."""

NUMERIC_LIBRARIES = ("numpy", "scipy", "pandas")
"""Libraries whose versions are part of an entry's key (the parse-cache key has numpy's and pyulog's)."""

BLOBS = ("flightlab_row", "flightlab_warnings", "flightlab_extract")
"""Metadata blobs of an entry: the row, the warnings' texts (JSON), and ``dict`` or ``none``:
whether the columns are the extract or there was none."""


def result_entry(cache_dir: Path, parse_key: str, settings_key: str, name: str, labels: dict[str, str],
                 extract: Callable[..., Any] | None) -> Path | None:
    """Where the result of one log is kept; None for an extract that is not flightlab's own (its
    code is outside the code digest, so an edit to it would go unnoticed).

    Parameters
    ----------
    cache_dir : Path
    parse_key : str
        The log's parse-cache key (:func:`flightlab.io.cache.digest_key`: its bytes' hash, the
        mapping that applies to it by path and bytes, the parser, the parsing code and libraries).
    settings_key : str
        :meth:`flightlab.analysis.task.TaskSettings.key`.
    name, labels
        The log's name and manifest labels (the row carries both).
    extract : callable or None
        The extract function (a function of flightlab's, or a partial of one).
    """
    if extract is None:
        extract_part = ""
    elif getattr(getattr(extract, "func", extract), "__module__", "").startswith("flightlab."):
        try:
            extract_part = hashlib.sha256(pickle.dumps(extract)).hexdigest()
        except (pickle.PicklingError, AttributeError, TypeError):
            return None
    else:
        return None
    parts = [parse_key, settings_key, name, json.dumps(labels, sort_keys=True), extract_part, library_versions()]
    return Path(cache_dir) / FOLDER / f"{hashlib.sha256(chr(0).join(parts).encode()).hexdigest()}.parquet"


@functools.cache
def library_versions() -> str:
    """The versions of the numeric libraries a row's metrics are computed with."""
    return " ".join(f"{name}={importlib.metadata.version(name)}" for name in NUMERIC_LIBRARIES)


def reads_outside_files(flight: Flight) -> bool:
    """Whether a row of ``flight`` depends on a file that no key covers: a gain file the log names
    (its controller's replays fly it), which may change while the log does not."""
    gains = flight.meta.info.get("flightlab_gains")
    return isinstance(gains, str) and Path(gains).is_file()


def read_result(entry: Path) -> tuple[dict, Any, list[str]] | None:
    """The row, extract and warnings kept in ``entry``; None if there is none or it is damaged."""
    return read_entry(entry, _read)


def store_result(entry: Path, cache_dir: Path, row: dict, extract: Any, given: list[str]) -> None:
    """Keep a log's result in ``entry``; a result that an entry cannot hold (an extract that is
    neither None nor a dict of equal-length numeric 1-D arrays, a value JSON cannot carry) is
    not kept."""
    if extract is None:
        columns, kind = {}, b"none"
    elif _columns(extract):
        columns, kind = extract, b"dict"
    else:
        return
    try:
        blobs = dict(zip(BLOBS, (json.dumps(row, allow_nan=True, default=_plain).encode(), json.dumps(given).encode(),
                                 kind)))
    except (TypeError, ValueError):
        return
    store_entry(lambda: write_checked_table(entry, columns, blobs), Path(cache_dir))


@contextlib.contextmanager
def recorded_warnings() -> Iterator[list[str]]:
    """The texts of the :class:`~flightlab.errors.FlightlabWarning` shown in the block, but for
    :class:`~flightlab.errors.CacheWarning`: each is recorded as it is shown, and shown as it
    would have been (the filters and the other warnings are left as they are)."""
    texts: list[str] = []
    shown = warnings.showwarning

    def record(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, FlightlabWarning) and not issubclass(category, CacheWarning):
            texts.append(str(message))
        shown(message, category, filename, lineno, file, line)

    warnings.showwarning = record
    try:
        yield texts
    finally:
        warnings.showwarning = shown


def _columns(extract: Any) -> bool:
    """Whether ``extract`` is a dict of equal-length numeric 1-D arrays (what an entry's columns hold)."""
    if not isinstance(extract, dict) or not all(isinstance(k, str) for k in extract):
        return False
    arrays = list(extract.values())
    return (all(isinstance(a, np.ndarray) and a.ndim == 1 and a.dtype.kind in "biuf" for a in arrays)
            and len({len(a) for a in arrays}) <= 1)


def _plain(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"{type(value).__name__} in a result row")


def _read(entry: Path) -> tuple[dict, Any, list[str]]:
    columns, (row, given, kind) = read_checked_table(entry, BLOBS)
    if kind not in (b"none", b"dict"):
        raise DamagedEntry(f"{entry}: not a result entry")
    return json.loads(row), (columns if kind == b"dict" else None), json.loads(given)
