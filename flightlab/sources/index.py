"""The source index: (URL, size, ETag or version id) -> content hash, for remote objects.

An incremental run over object storage lists the objects (cheap) and looks each one up
here; a known object's hash names its parse-cache entry and its row in a run dataset, so it
is not downloaded again. ``--verify`` ignores the index, downloads and hashes every object,
and records what it found. The index is a SQLite file in the cache folder, written only by
the process that runs the batch (never by workers). Several runs may share it at once: it is
in WAL mode (readers never wait for a writer), each record is its own short transaction, and a
writer waits up to :data:`BUSY_TIMEOUT_MS` for another one's.
"""
from __future__ import annotations

import sqlite3
import warnings
from pathlib import Path

from flightlab.errors import FlightlabWarning
from flightlab.sources import SourceEntry

INDEX_NAME = "source-index.sqlite"
"""File name of the index inside the cache folder."""

BUSY_TIMEOUT_MS = 60_000
"""How long a writer waits for another process's transaction."""


class SourceIndex:
    """Content hashes of remote objects by (URL, size, version).

    Parameters
    ----------
    folder : Path
        The cache folder holding the index file (created if missing).
    """

    def __init__(self, folder: Path) -> None:
        Path(folder).mkdir(parents=True, exist_ok=True)
        self.path = Path(folder) / INDEX_NAME
        try:
            self.db = self._open()
        except sqlite3.DatabaseError as exc:  # not a database, or damaged: the index only saves downloads
            damaged = self.path.with_name(self.path.name + ".damaged")
            self.path.replace(damaged)
            for journal in ("-wal", "-shm"):
                self.path.with_name(self.path.name + journal).unlink(missing_ok=True)
            warnings.warn(FlightlabWarning(f"{self.path}: source index unreadable ({exc}); moved to "
                                           f"{damaged.name}, every object is downloaded and hashed again"),
                          stacklevel=2)
            self.db = self._open()

    def _open(self) -> sqlite3.Connection:
        db = sqlite3.connect(self.path, timeout=BUSY_TIMEOUT_MS / 1000, isolation_level=None)  # autocommit
        try:
            db.execute(f"PRAGMA busy_timeout = {BUSY_TIMEOUT_MS}")
            db.execute("PRAGMA journal_mode = WAL")
            db.execute("PRAGMA synchronous = NORMAL")  # WAL stays consistent; a power cut may drop the last records
            db.execute("CREATE TABLE IF NOT EXISTS objects (url TEXT NOT NULL, size INTEGER NOT NULL, "
                       "version TEXT NOT NULL, sha256 TEXT NOT NULL, PRIMARY KEY (url, size, version))")
            db.execute("SELECT count(*) FROM objects").fetchone()
        except sqlite3.DatabaseError:
            db.close()
            raise
        return db

    @staticmethod
    def indexable(entry: SourceEntry) -> bool:
        """Only remote objects whose listing gave a size and a version are indexed."""
        return not entry.local and entry.size is not None and entry.version is not None

    def lookup(self, entry: SourceEntry) -> str | None:
        """The content hash recorded for this version of the object, else None."""
        if not self.indexable(entry):
            return None
        row = self.db.execute("SELECT sha256 FROM objects WHERE url = ? AND size = ? AND version = ?",
                              (entry.url, entry.size, entry.version)).fetchone()
        return row[0] if row else None

    def record(self, entry: SourceEntry, sha256: str) -> None:
        """Remember the content hash of this version of the object (committed at once)."""
        if self.indexable(entry):
            self.db.execute("INSERT OR REPLACE INTO objects VALUES (?, ?, ?, ?)",
                            (entry.url, entry.size, entry.version, sha256))

    def close(self) -> None:
        """Close the file (every record is written already)."""
        self.db.close()
