"""Rows kept in a Parquet dataset by commits that a killed process cannot tear.

:class:`RowStore` is the general mechanism: rows keyed by an id, appended in immutable part
files and made visible by one atomic commit record. :class:`RunDataset` is the run table of
``analyse --out-dataset`` on top of it.

Layout (hive partitioning, readable by pandas, Dask, DuckDB, Spark once a run has finished)::

    DIR_OR_URL/group=<label>/part-<uuid>.parquet   immutable parts (column ``row_id`` + the row)
    DIR_OR_URL/_flightlab.json                     the commit record: format, columns, committed parts
    DIR_OR_URL/_flightlab.lock                     the writers' lock (local folders)

The commit protocol: a part is written under a temporary name (``.flightlab-tmp-...``, ignored
by Parquet readers), flushed to disk, renamed into place, then the commit record is replaced
by a new one (temporary file, flush, rename) that lists it. Readers of the store see only the
parts the record lists; a file the record does not list is garbage of a process that died, and
the next writer removes it. Every write runs under the lock, and a row whose id is committed
already is never written again, so two writers on one folder cannot duplicate a row. On object
storage (``s3://...``) a part and the record are single PUTs (atomic) but there is no lock: one
writer at a time.

Run-table rows carry ``content_sha256`` (the hash of the log file's bytes as stored; ``sha256``
is the reader's hash of the log content, decompressed for ``.ulg.gz``) and ``settings_key``
(:meth:`flightlab.analysis.task.TaskSettings.key`). A row with the same content hash and
settings key is the same result, so a new analysis reuses it instead of analysing the log
again. docs/scale.md lists the columns.
"""
from __future__ import annotations

import contextlib
import hashlib
import io
import json
import os
import re
import signal
import time
import uuid
from collections import Counter
from collections.abc import Iterator, Mapping
from pathlib import Path
from urllib.parse import quote

from flightlab.atomic import missing_folders, refused_writes, remove_empty_folders
from flightlab.errors import ConfigError
from flightlab.sources import filesystem, is_url

DATASET_FORMAT = 2
RECORD = "_flightlab.json"
"""The commit record (ignored by Parquet readers: leading underscore)."""
LOCK = "_flightlab.lock"
TMP_PREFIX = ".flightlab-tmp-"
ID_COLUMN = "row_id"
SETTINGS_COLUMN = "settings_key"
HASH_COLUMN = "content_sha256"
READ_ATTEMPTS = 5
"""Times a reader re-reads the record when a part it lists was replaced meanwhile."""

KILL_ENV = "FLIGHTLAB_TEST_KILL_AT"
_reached: Counter[str] = Counter()


def boundary(name: str) -> None:
    """A named write boundary. Test hook: ``FLIGHTLAB_TEST_KILL_AT=<name>[:n]`` sends this process
    SIGKILL the n-th time (default: the first) it reaches the boundary ``name``."""
    spec = os.environ.get(KILL_ENV)
    if not spec or spec.partition(":")[0] != name:
        return
    _reached[name] += 1
    if _reached[name] == int(spec.partition(":")[2] or 1):
        os.kill(os.getpid(), signal.SIGKILL)


class _LocalFolder:
    """Files of a local folder: durable atomic writes (temporary file, fsync, rename, fsync of
    the folder) and an exclusive ``flock`` for writers."""

    remote = False

    def __init__(self, path: Path) -> None:
        self.root = path

    def _sync_dir(self, folder: Path) -> None:
        fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)

    def put(self, name: str, data: bytes, kind: str) -> None:
        target = self.root / name
        made = missing_folders(target.parent)
        if not target.parent.is_dir():
            target.parent.mkdir(parents=True, exist_ok=True)
            self._sync_dir(target.parent.parent)  # the new folder's entry
        tmp = target.with_name(f"{TMP_PREFIX}{uuid.uuid4().hex}")
        try:
            with open(tmp, "wb") as fh:
                fh.write(data[: len(data) // 2])
                fh.flush()
                boundary(f"{kind}-half")
                fh.write(data[len(data) // 2:])
                fh.flush()
                os.fsync(fh.fileno())
        except BaseException:  # a refused write or an interrupt leaves no partial part, no new folder
            tmp.unlink(missing_ok=True)
            remove_empty_folders(made)
            raise
        boundary(f"{kind}-written")
        os.replace(tmp, target)
        self._sync_dir(target.parent)
        boundary(f"{kind}-renamed")

    def get(self, name: str) -> bytes:
        return (self.root / name).read_bytes()

    def files(self) -> list[str]:
        """Every file below the folder (POSIX paths relative to it)."""
        if not self.root.is_dir():
            return []
        return sorted(p.relative_to(self.root).as_posix() for p in self.root.rglob("*") if not p.is_dir())

    def remove(self, name: str) -> None:
        (self.root / name).unlink(missing_ok=True)
        parent = (self.root / name).parent
        if parent != self.root:
            with contextlib.suppress(OSError):
                parent.rmdir()  # an emptied partition folder

    @contextlib.contextmanager
    def lock(self) -> Iterator[None]:
        """Hold the dataset's writer lock (``flock`` on :data:`LOCK`, released by the kernel if
        this process dies). A folder this call made that holds nothing but the lock when it is
        released (no commit succeeded) is removed again."""
        import fcntl

        made = not self.root.exists()
        lock = self.root / LOCK
        while True:
            self.root.mkdir(parents=True, exist_ok=True)
            fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o666)
            fcntl.flock(fd, fcntl.LOCK_EX)
            with contextlib.suppress(OSError):
                if os.path.samestat(os.fstat(fd), os.stat(lock)):
                    break  # not removed by the holder before this process got it
            os.close(fd)
        try:
            yield
        finally:
            with contextlib.suppress(OSError):
                if made and os.listdir(self.root) == [LOCK]:
                    lock.unlink()
                    self.root.rmdir()
            os.close(fd)


class _RemoteFolder:
    """Objects below a URL through fsspec: each object written by one PUT; no lock."""

    remote = True

    def __init__(self, url: str) -> None:
        self.fs, self.root = filesystem(url)
        self.root = self.root.rstrip("/")

    def put(self, name: str, data: bytes, kind: str) -> None:
        self.fs.pipe_file(f"{self.root}/{name}", data)
        boundary(f"{kind}-renamed")

    def get(self, name: str) -> bytes:
        return self.fs.cat_file(f"{self.root}/{name}")

    def files(self) -> list[str]:
        if not self.fs.exists(self.root):
            return []
        return sorted(str(Path(p).relative_to(self.root).as_posix()) for p in self.fs.find(self.root))

    def remove(self, name: str) -> None:
        with contextlib.suppress(FileNotFoundError):
            self.fs.rm_file(f"{self.root}/{name}")

    @contextlib.contextmanager
    def lock(self) -> Iterator[None]:
        yield


def _folder(target: str | Path) -> _LocalFolder | _RemoteFolder:
    text = os.fspath(target)
    if not is_url(text) or text.startswith("file://"):
        return _LocalFolder(Path(text.removeprefix("file://")).resolve())
    return _RemoteFolder(text)


OWN_FILE = re.compile(rf"{re.escape(LOCK)}|{re.escape(RECORD)}|{re.escape(TMP_PREFIX)}[0-9a-f]{{32}}"
                      r"|part-[0-9a-f]{32}\.parquet")
"""Names of the files a writer of a store makes (other tools' part names never match)."""


def _own_file(name: str) -> bool:
    """A file a writer of this store may leave behind: the lock, the record, a temporary file, a part."""
    return OWN_FILE.fullmatch(name.rsplit("/", 1)[-1]) is not None


class RowStore:
    """Rows keyed by an id in a Parquet dataset (folder or fsspec URL), written by atomic commits.

    Parameters
    ----------
    target : str or Path
        Folder or URL of the dataset (created on the first commit).
    partition : str, optional
        Column whose value names a hive partition folder (``<column>=<value>``); not stored in
        the part files. None: every part in the top folder.

    Raises
    ------
    ConfigError
        The target holds files but is not a dataset of this format, or cannot be read or written.
    """

    def __init__(self, target: str | Path, partition: str | None = None) -> None:
        self.target = os.fspath(target)
        self.partition = partition
        self.folder = _folder(target)
        self._ids: dict[str, list[str]] = {}  # part -> its ids (parts are immutable)
        self._collected = False

    # ----- reading

    def _error(self, problem: str, exc: Exception | None = None) -> ConfigError:
        return ConfigError(self.target, problem + (f" ({exc})" if exc is not None else ""))

    def record(self) -> dict:
        """The commit record (an empty one if nothing was committed yet)."""
        try:
            data = self.folder.get(RECORD)
        except FileNotFoundError:
            stray = [f for f in self.folder.files() if not _own_file(f)]
            if stray:
                raise self._error(f"not a flightlab dataset (no {RECORD}; holds {stray[0]})") from None
            return {"format": DATASET_FORMAT, "columns": [], "parts": [], "compacted": True}
        except OSError as exc:
            raise self._error("cannot read the dataset", exc) from None
        try:
            record = json.loads(data)
            fmt = record.get("format")
        except (ValueError, AttributeError) as exc:
            raise self._error(f"{RECORD} is damaged", exc) from None
        if fmt != DATASET_FORMAT:
            raise self._error(f"dataset format {fmt} (this flightlab reads and writes {DATASET_FORMAT}); "
                              "write to a new folder")
        return record

    def _table(self, part: dict, columns: list[str] | None = None):
        import pyarrow as pa
        import pyarrow.parquet as pq

        table = pq.read_table(pa.BufferReader(self.folder.get(part["path"])), columns=columns)
        if self.partition is not None and columns is None:
            table = table.append_column(self.partition, pa.array([part["value"]] * len(table), pa.string()))
        return table

    def _read(self, ids_only: bool) -> tuple[dict, list[dict]]:
        import pyarrow as pa

        previous, missing = None, "a part"
        for _ in range(READ_ATTEMPTS):
            record = self.record()
            if previous is not None and record["parts"] == previous["parts"]:
                raise self._error(f"{missing} is listed in {RECORD} but missing")
            previous = record
            try:
                if ids_only:
                    for part in record["parts"]:
                        if part["path"] not in self._ids:
                            self._ids[part["path"]] = self._table(part, [ID_COLUMN]).column(ID_COLUMN).to_pylist()
                    return record, []
                tables = [self._table(part) for part in record["parts"]]
            except FileNotFoundError as exc:
                missing = Path(exc.filename or "a part").name
                continue  # replaced by a newer commit meanwhile: read that one
            except (OSError, pa.ArrowException, KeyError) as exc:
                raise self._error("cannot read the dataset", exc) from None
            if not tables:
                return record, []
            return record, pa.concat_tables(tables, promote_options="default").to_pylist()
        raise self._error("the dataset changed on every read (another writer replacing it)")

    def ids(self) -> set[str]:
        """Ids of every committed row."""
        record, _ = self._read(ids_only=True)
        return {i for part in record["parts"] for i in self._ids[part["path"]]}

    def read(self) -> dict[str, dict]:
        """Every committed row by id, in commit order, with the columns of the record."""
        record, rows = self._read(ids_only=False)
        columns = record["columns"]
        return {row[ID_COLUMN]: {c: row.get(c) for c in columns} for row in rows}

    # ----- writing

    def _part(self, value: str | None, rows: dict[str, dict], columns: list[str]) -> dict:
        import pyarrow as pa
        import pyarrow.parquet as pq

        stored = [c for c in columns if c != self.partition]
        table = pa.Table.from_pylist([{ID_COLUMN: i, **{c: row.get(c) for c in stored}} for i, row in rows.items()])
        sink = io.BytesIO()
        pq.write_table(table, sink, compression="zstd")
        folder = f"{self.partition}={quote(value, safe='')}/" if self.partition is not None else ""
        path = f"{folder}part-{uuid.uuid4().hex}.parquet"
        self.folder.put(path, sink.getvalue(), "part")
        self._ids[path] = list(rows)
        return {"path": path, "rows": len(rows), "value": value}

    def _parts(self, rows: Mapping[str, dict], columns: list[str]) -> list[dict]:
        groups: dict[str | None, dict[str, dict]] = {}
        for row_id, row in rows.items():
            value = None if self.partition is None else str(row[self.partition])
            groups.setdefault(value, {})[row_id] = row
        return [self._part(value, group, columns) for value, group in sorted(groups.items(), key=lambda g: str(g[0]))]

    def _commit(self, record: dict) -> None:
        self.folder.put(RECORD, json.dumps({**record, "format": DATASET_FORMAT}, indent=1).encode(), "record")

    def _collect(self, record: dict) -> None:
        """Remove every file of ours that the record does not list (writers hold the lock)."""
        listed = {part["path"] for part in record["parts"]}
        for name in self.folder.files():
            if _own_file(name) and name not in listed and name.rsplit("/", 1)[-1] not in (LOCK, RECORD):
                self.folder.remove(name)
                boundary("collect")
        self._collected = True

    @contextlib.contextmanager
    def _writing(self) -> Iterator[tuple[dict, set[str]]]:
        try:
            with refused_writes(self.target), self.folder.lock():
                record, _ = self._read(ids_only=True)
                if not self._collected:
                    self._collect(record)
                yield record, {i for part in record["parts"] for i in self._ids[part["path"]]}
        except OSError as exc:
            raise self._error("cannot write the dataset", exc) from None

    def append(self, rows: Mapping[str, dict]) -> int:
        """Commit the rows whose ids are not committed yet; returns how many were written.

        Raises
        ------
        ConfigError
            The dataset cannot be read or written.
        """
        with self._writing() as (record, committed):
            fresh = {i: row for i, row in rows.items() if i not in committed}
            if not fresh:
                return 0
            columns = list(dict.fromkeys([*record["columns"], *(c for row in fresh.values() for c in row)]))
            parts = self._parts(fresh, columns)
            self._commit({"columns": columns, "parts": record["parts"] + parts, "compacted": False})
        return len(fresh)

    def replace(self, rows: Mapping[str, dict]) -> bool:
        """Commit exactly ``rows`` (in as few parts as there are partitions) and remove the parts
        they replace; returns False if the dataset held exactly these rows already.

        Raises
        ------
        ConfigError
            The dataset cannot be read or written.
        """
        with self._writing() as (record, committed):
            if record.get("compacted") and committed == set(rows) and len(committed) == sum(
                    part["rows"] for part in record["parts"]):
                return False
            columns = list(dict.fromkeys(c for row in rows.values() for c in row))
            record = {"columns": columns, "parts": self._parts(rows, columns), "compacted": True}
            self._commit(record)
            self._collect(record)
        return True


def run_id(row: dict, content_hash: str, settings_key: str) -> str:
    """The id of a run-table row: its log's content hash, the settings, its name and its group."""
    key = json.dumps([content_hash, settings_key, row["file"], row["group"], row["label_source"]])
    return hashlib.sha256(key.encode()).hexdigest()[:32]


class RunDataset:
    """The run dataset of one analysis: the committed rows to reuse, fresh rows committed while
    the batch runs, the batch's rows committed as the whole dataset at the end.

    Fresh rows are committed at most every ``max(2 s, 5 % of the time since the start)``, and
    at least every 30 s while they arrive, so a killed run loses little work and a long run
    writes few parts (a commit costs four ``fsync``, some 20 ms on a local disk).

    Parameters
    ----------
    target : str or Path
        Folder or URL.
    settings_key : str
        :meth:`flightlab.analysis.task.TaskSettings.key` of the analysis.
    """

    MIN_INTERVAL_S = 2.0
    MAX_INTERVAL_S = 30.0

    def __init__(self, target: str | Path, settings_key: str) -> None:
        self.store = RowStore(target, partition="group")
        self.settings_key = settings_key
        self.stored = {(row[HASH_COLUMN], row[SETTINGS_COLUMN]): {k: v for k, v in row.items()
                                                                  if k not in (HASH_COLUMN, SETTINGS_COLUMN)}
                       for row in self.store.read().values()}
        self._pending: dict[str, dict] = {}
        self._start = self._last = time.monotonic()

    def _entry(self, row: dict, content_hash: str) -> tuple[str, dict]:
        return (run_id(row, content_hash, self.settings_key),
                {**row, HASH_COLUMN: content_hash, SETTINGS_COLUMN: self.settings_key})

    def add(self, row: dict, content_hash: str) -> None:
        """A freshly analysed run; committed with the others when the interval has passed."""
        row_id, stored = self._entry(row, content_hash)
        self._pending[row_id] = stored
        now = time.monotonic()
        if now - self._last >= min(self.MAX_INTERVAL_S, max(self.MIN_INTERVAL_S, (now - self._start) / 20)):
            self.flush()

    def flush(self) -> None:
        """Commit the pending fresh rows."""
        if self._pending:
            self.store.append(self._pending)
            self._pending = {}
        self._last = time.monotonic()

    def finish(self, rows: list[dict], hashes: list[str]) -> None:
        """Commit ``rows`` (with the hashes of their logs' bytes) as the whole dataset."""
        self._pending = {}
        if rows:
            self.store.replace(dict(self._entry(row, h) for row, h in zip(rows, hashes)))
