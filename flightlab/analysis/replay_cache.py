"""Replays kept in the cache folder, so that a report with a warm cache neither replays nor loads
the compiled controllers.

An entry is one checksummed Parquet file (:func:`flightlab.io.cache.write_checked_table`) under
``replays/`` in the cache folder: the replay table, with the note and the comparison as JSON. Its
name is a key over the flight's content (metadata and every column), the controller, the gain set
the replay uses (a gain file by its path and bytes), the control rate, and a digest of every file
of the flightlab package, so any change to the flight, the gains, the code or the presets that
compute a replay makes its entry a miss. A damaged entry (or one that does not hold a replay
table) is a miss too: it is removed and replaced. An entry that cannot be written is left out.
"""
from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pandas as pd

from flightlab.analysis.replay import ReplayResult, comparison_table, replay, replay_gains
from flightlab.code_digest import code_digest
from flightlab.flight import Flight
from flightlab.io.cache import (DamagedEntry, flight_digest, read_checked_table, read_entry, store_entry,
                                write_checked_table)

BLOBS = ("flightlab_replay_note", "flightlab_replay_comparison")
"""Metadata blobs of an entry: the note (UTF-8) and the comparison's rows (JSON, or ``null``)."""

TABLE_COLUMNS = ("t", "thrust", "tau_roll", "tau_pitch", "tau_yaw", *(f"motor_thrust_{i}" for i in range(1, 5)),
                 *(f"pwm_{i}" for i in range(1, 5)), "pct_altitude", "pct_pitch", "pct_yaw", "pct_roll")
"""Columns every replay table has (float64), whatever the log holds."""


def replay_key(flight: Flight, controller: str, gains: str | None, rate_hz: float) -> str:
    """Name of the cache entry of a replay (hex)."""
    parts = [flight_digest(flight), controller, _gains_part(replay_gains(flight, controller, gains)),
             repr(float(rate_hz)), code_digest()]
    return hashlib.sha256("\0".join(parts).encode()).hexdigest()


def _gains_part(gains: str | None) -> str:
    """A gain set's part of the key: a preset by name, a gain file by its resolved path and bytes."""
    if gains is None:
        return ""
    path = Path(gains)
    if not path.is_file():
        return gains
    return f"{gains}\0{path.resolve()}\0{hashlib.sha256(path.read_bytes()).hexdigest()}"


def cached_replay(flight: Flight, controller: str, cache_dir: Path | None, gains: str | None = None,
                  rate_hz: float = 100.0) -> ReplayResult:
    """:func:`flightlab.analysis.replay.replay` of ``flight``, read from ``cache_dir`` where it
    was computed before (None: always computed).

    Parameters
    ----------
    flight : Flight
    controller, gains, rate_hz
        As for :func:`~flightlab.analysis.replay.replay`.
    cache_dir : Path or None
        The cache folder.

    Raises
    ------
    FlightlabError
        As :func:`~flightlab.analysis.replay.replay` (failures are not cached).
    """
    if cache_dir is None:
        return replay(flight, controller, gains, rate_hz=rate_hz)
    entry = Path(cache_dir) / "replays" / f"{replay_key(flight, controller, gains, rate_hz)}.parquet"
    if (cached := read_entry(entry, _read)) is not None:
        return cached
    result = replay(flight, controller, gains, rate_hz=rate_hz)
    comparison = None if result.comparison is None else result.comparison.to_dict(orient="index")
    store_entry(lambda: write_checked_table(
        entry, {c: result.table[c].to_numpy() for c in result.table.columns},
        dict(zip(BLOBS, (result.note.encode(), json.dumps(comparison).encode())))), Path(cache_dir))
    return result


def _read(entry: Path) -> ReplayResult:
    columns, (note, comparison_json) = read_checked_table(entry, BLOBS)
    if not set(TABLE_COLUMNS) <= set(columns) or any(v.dtype != "float64" for v in columns.values()):
        raise DamagedEntry(f"{entry}: not a replay table")
    rows = json.loads(comparison_json)
    comparison = None if rows is None else comparison_table(rows)
    return ReplayResult(pd.DataFrame(columns), comparison, note.decode())
