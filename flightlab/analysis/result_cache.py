"""Per-log analysis results kept in the cache folder, so that a run over logs analysed before
reads their rows instead of loading and analysing their flights.

An entry is one checksummed Parquet file (:func:`flightlab.io.cache.write_checked_table`) under
``results/`` in the cache folder: the run-table row and the warnings the analysis gave, as JSON,
and the extract of the flight (a dict of equal-length 1-D arrays) as its columns. Its name is a
key over the SHA-256 of the log's bytes, the batch's settings key
(:meth:`flightlab.analysis.task.TaskSettings.key`: code digest, cache format, window, mapping,
reader), the log's name and manifest labels (the row names both), and the extract function by
reference. A damaged entry is a miss (removed and replaced); an entry that cannot be written is
left out. A result whose extract is not a dict of arrays is not kept.
"""
from __future__ import annotations

import contextlib
import hashlib
import json
import pickle
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from flightlab.errors import CacheWarning, FlightlabWarning
from flightlab.io.cache import DamagedEntry, read_checked_table, read_entry, store_entry, write_checked_table

FOLDER = "results"
"""Subfolder of the cache folder that holds the entries."""

BLOBS = ("flightlab_row", "flightlab_warnings", "flightlab_extract")
"""Metadata blobs of an entry: the row, the warnings' texts (JSON), and ``dict`` or ``none``:
whether the columns are the extract or there was none."""


def result_entry(cache_dir: Path, content_hash: str, settings_key: str, name: str, labels: dict[str, str],
                 extract: Callable[..., Any] | None) -> Path | None:
    """Where the result of one log is kept; None for an extract that cannot be named by
    reference (a lambda or a local function: nothing to key it by)."""
    try:
        extract_part = "" if extract is None else hashlib.sha256(pickle.dumps(extract)).hexdigest()
    except (pickle.PicklingError, AttributeError, TypeError):
        return None
    parts = [content_hash, settings_key, name, json.dumps(labels, sort_keys=True), extract_part]
    return Path(cache_dir) / FOLDER / f"{hashlib.sha256(chr(0).join(parts).encode()).hexdigest()}.parquet"


def read_result(entry: Path) -> tuple[dict, Any, list[str]] | None:
    """The row, extract and warnings kept in ``entry``; None if there is none or it is damaged."""
    return read_entry(entry, _read)


def store_result(entry: Path, cache_dir: Path, row: dict, extract: Any, given: list[str]) -> None:
    """Keep a log's result in ``entry`` (not if its extract is neither None nor a dict of
    equal-length 1-D arrays)."""
    if extract is None:
        columns, kind = {}, b"none"
    elif _columns(extract):
        columns, kind = extract, b"dict"
    else:
        return
    blobs = dict(zip(BLOBS, (json.dumps(row, allow_nan=True, default=_plain).encode(), json.dumps(given).encode(),
                             kind)))
    store_entry(lambda: write_checked_table(entry, columns, blobs), Path(cache_dir))


@contextlib.contextmanager
def recorded_warnings() -> Iterator[list[str]]:
    """The texts of the :class:`~flightlab.errors.FlightlabWarning` given in the block, but for
    :class:`~flightlab.errors.CacheWarning` (a list filled when the block ends); every warning is
    given again after the block, as it would have been without it."""
    texts: list[str] = []
    caught: list[warnings.WarningMessage] = []
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            yield texts
    finally:  # a failing block's warnings are given too
        for item in caught:
            if issubclass(item.category, FlightlabWarning) and not issubclass(item.category, CacheWarning):
                texts.append(str(item.message))
            warnings.warn_explicit(item.message, item.category, item.filename, item.lineno)


def _columns(extract: Any) -> bool:
    """Whether ``extract`` is a dict of equal-length 1-D arrays (what an entry's columns hold)."""
    if not isinstance(extract, dict) or not all(isinstance(k, str) for k in extract):
        return False
    arrays = list(extract.values())
    return all(isinstance(a, np.ndarray) and a.ndim == 1 for a in arrays) and len({len(a) for a in arrays}) <= 1


def _plain(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"{type(value).__name__} in a result row")


def _read(entry: Path) -> tuple[dict, Any, list[str]]:
    columns, (row, given, kind) = read_checked_table(entry, BLOBS)
    if kind not in (b"none", b"dict"):
        raise DamagedEntry(f"{entry}: not a result entry")
    return json.loads(row), (columns if kind == b"dict" else None), json.loads(given)
