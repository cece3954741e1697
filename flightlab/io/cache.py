"""A parse cache: each Flight stored as one Parquet file, keyed by the log file's hash.

All streams go into one table: column ``stream/column``, each stream padded to the longest
and its true length kept in the file's key-value metadata with the FlightMeta (JSON). A
second analysis of a folder reads one small file per log instead of parsing it.
"""
from __future__ import annotations

import hashlib
import json
import os
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

import flightlab
from flightlab.atomic import write_atomic
from flightlab.flight import Flight, FlightMeta, ModeSegment

CACHE_FORMAT = 2
"""Bumped whenever the stored layout or the readers' output changes."""


def default_cache_dir() -> Path:
    """``$FLIGHTLAB_CACHE``, else ``$XDG_CACHE_HOME/flightlab``, else ``~/.cache/flightlab``."""
    if os.environ.get("FLIGHTLAB_CACHE"):
        return Path(os.environ["FLIGHTLAB_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "flightlab"


def cache_key(path: Path) -> str:
    """Hash of the file's bytes, the flightlab version and the cache format."""
    digest = hashlib.sha256(path.read_bytes())
    digest.update(f"{flightlab.__version__}/{CACHE_FORMAT}".encode())
    return digest.hexdigest()


def _json_default(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, bytes):
        return value.decode(errors="replace")
    raise TypeError(type(value))


def save_flight(flight: Flight, target: Path) -> None:
    """Write ``flight`` to ``target`` (one Parquet file)."""
    longest = max(len(df) for df in flight.streams.values())
    columns, lengths = {}, {}
    for name, df in flight.streams.items():
        lengths[name] = len(df)
        for col in df.columns:
            values = df[col].to_numpy()
            padded = np.zeros(longest, dtype=values.dtype) if values.dtype.kind != "f" else np.full(longest, np.nan)
            padded[: len(values)] = values
            columns[f"{name}/{col}"] = padded
    meta = asdict(flight.meta)
    table = pa.table(columns)
    table = table.replace_schema_metadata({
        "flightlab_meta": json.dumps(meta, default=_json_default),
        "flightlab_lengths": json.dumps(lengths),
    })
    write_atomic(target, lambda p: pq.write_table(table, p, compression="zstd"))


def read_flight(source: Path) -> Flight:
    """Read a Flight written by :func:`save_flight`."""
    table = pq.read_table(source)
    metadata = table.schema.metadata
    meta = json.loads(metadata[b"flightlab_meta"])
    lengths = json.loads(metadata[b"flightlab_lengths"])
    meta["modes"] = [ModeSegment(**m) for m in meta["modes"]]
    meta["reference_segments"] = [tuple(s) for s in meta["reference_segments"]]
    frame = table.to_pandas()
    streams = {}
    for name, n in lengths.items():
        cols = [c for c in frame.columns if c.split("/", 1)[0] == name]
        part = frame[cols].iloc[:n].reset_index(drop=True)
        part.columns = [c.split("/", 1)[1] for c in cols]
        streams[name] = part
    return Flight(FlightMeta(**meta), streams)


def load_cached(path: str | Path, cache_dir: Path | None) -> Flight:
    """:func:`flightlab.io.load` through the cache (``cache_dir=None`` disables it)."""
    from flightlab.io import load

    path = Path(path)
    if cache_dir is None:
        return load(path)
    if not path.is_file():
        return load(path)  # raises the reader's clear error
    entry = Path(cache_dir) / f"{cache_key(path)}.parquet"
    if entry.is_file():
        try:
            return read_flight(entry)
        except (OSError, KeyError, ValueError, pa.ArrowException):
            entry.unlink(missing_ok=True)  # a damaged entry is re-parsed, never trusted
    flight = load(path)
    save_flight(flight, entry)
    return flight
