"""A parse cache: each Flight stored as one Parquet file, keyed by the log file's hash.

All streams go into one table: column ``stream/column``, each stream padded to the longest
and its true length kept in the file's key-value metadata with the FlightMeta (JSON). A
second analysis of a folder reads one small file per log instead of parsing it.

Every entry carries a SHA-256 checksum of each column's bytes and one over the metadata;
both are verified on read, and an entry that fails any check is a miss: it is removed and
replaced by a fresh parse. The key and the parse come from the same bytes (the log is read
once), so a log replaced while it is being read cannot store one file's data under the
other's key.

Entries are written under a temporary name and renamed into place, so no reader sees a torn
entry. Processes sharing the folder (two runs at once, the workers of one run) parse a log
under a lock on its entry (:func:`entry_lock`): the second waits for the first and reads its
entry instead of parsing the log again, and a damaged entry is removed only if it is still the
file that was found damaged.
"""
from __future__ import annotations

import contextlib
import hashlib
import json
import mmap
import os
import time
import warnings
from collections.abc import Callable, Iterator
from dataclasses import asdict
from pathlib import Path
from typing import TypeVar

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

import flightlab
from flightlab.atomic import remove_abandoned, write_atomic
from flightlab.errors import CacheWarning, OutputError
from flightlab.flight import Flight, FlightMeta, ModeSegment
from flightlab.io.files import read_regular_file, sha256_hex

T = TypeVar("T")

CACHE_FORMAT = 5
"""Bumped whenever the stored layout or the key's layout changes (a change to the readers' code is
in the key: :mod:`flightlab.io.parse_digest`)."""

LOCK_WAIT_S = 300.0
"""Longest wait for another process computing the same entry; then it is computed here too."""


def default_cache_dir() -> Path:
    """``$FLIGHTLAB_CACHE``, else ``$XDG_CACHE_HOME/flightlab``, else ``~/.cache/flightlab``."""
    if os.environ.get("FLIGHTLAB_CACHE"):
        return Path(os.environ["FLIGHTLAB_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "flightlab"


def digest_key(sha256: str, mapping: Path | None = None, parser: str = "fast") -> str:
    """The cache key of a log whose bytes hash to ``sha256`` (hex): with the mapping's path and
    bytes, the parser that reads it (:func:`flightlab.io.parser_for`), the digest of the code and
    libraries a parse runs on (:func:`flightlab.io.parse_digest.parse_digest`), the flightlab
    version and the cache format.

    A key can so be computed from a content hash known without the bytes (the source index of
    remote objects, :mod:`flightlab.sources.index`).
    """
    from flightlab.io.parse_digest import parse_digest

    digest = hashlib.sha256(sha256.encode())
    if mapping is not None:
        digest.update(b"mapping:" + str(mapping.resolve()).encode() + b"\0" + mapping.read_bytes())
    digest.update(f"parser:{parser}\0code:{parse_digest()}\0".encode())
    digest.update(f"{flightlab.__version__}/{CACHE_FORMAT}".encode())
    return digest.hexdigest()


def content_key(data: bytes | mmap.mmap, mapping: Path | None = None, parser: str = "fast") -> str:
    """:func:`digest_key` of a log's bytes (a mapped file's pages released behind the hash)."""
    return digest_key(sha256_hex(data), mapping, parser)


def cache_key(path: Path, mapping: Path | None = None, reader: str = "fast") -> str:
    """:func:`content_key` of a log file read with ``reader``: the name of its entry in the cache."""
    from flightlab.io import parser_for

    path = Path(path)
    return content_key(read_regular_file(path), mapping, parser_for(path, reader))


class DamagedEntry(Exception):
    """A cache entry whose content does not match its checksums."""


def _column_digest(values: np.ndarray) -> str:
    values = np.ascontiguousarray(values)
    digest = hashlib.sha256(values.dtype.str.encode())
    digest.update(values.tobytes())
    return digest.hexdigest()


def _metadata_digest(blobs: list[bytes]) -> str:
    return hashlib.sha256(b"\0".join(blobs)).hexdigest()


def _json_default(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, bytes):
        return value.decode(errors="replace")
    raise TypeError(type(value))


def write_checked_table(target: Path, columns: dict[str, np.ndarray], blobs: dict[str, bytes]) -> None:
    """Write equal-length ``columns`` and named metadata ``blobs`` to one Parquet file, with a
    SHA-256 checksum of every column and one over the blobs and the column checksums."""
    columns_json = json.dumps({k: _column_digest(v) for k, v in columns.items()}).encode()
    table = pa.table(columns).replace_schema_metadata({
        **blobs, "flightlab_columns": columns_json,
        "flightlab_digest": _metadata_digest([*blobs.values(), columns_json])})
    write_atomic(target, lambda p: pq.write_table(table, p, compression="zstd"))


def read_checked_table(source: Path, blob_names: tuple[str, ...]) -> tuple[dict[str, np.ndarray], list[bytes]]:
    """The columns and the blobs (in the order of ``blob_names``) of a file written by
    :func:`write_checked_table`, every checksum verified.

    Raises
    ------
    DamagedEntry
        A blob is missing, or the blobs or a column do not match their checksums.
    """
    table = pq.read_table(source)
    metadata = table.schema.metadata or {}
    try:
        blobs = [metadata[name.encode()] for name in blob_names]
        columns_json = metadata[b"flightlab_columns"]
        stored_digest = metadata[b"flightlab_digest"].decode()
    except (KeyError, UnicodeDecodeError):
        raise DamagedEntry(f"{source}: cache metadata missing") from None
    if _metadata_digest([*blobs, columns_json]) != stored_digest:
        raise DamagedEntry(f"{source}: cache metadata checksum mismatch")
    digests = json.loads(columns_json)
    arrays = {}
    for name in table.column_names:
        values = table.column(name).to_numpy()
        if digests.get(name) != _column_digest(values):
            raise DamagedEntry(f"{source}: column {name} checksum mismatch")
        arrays[name] = values
    if set(digests) != set(arrays):
        raise DamagedEntry(f"{source}: columns missing")
    return arrays, blobs


def save_flight(flight: Flight, target: Path) -> None:
    """Write ``flight`` to ``target`` (one Parquet file)."""
    streams = {name: flight.columns(name) for name in flight.stream_names}
    longest = max(len(stream["t"]) for stream in streams.values())
    columns, lengths = {}, {}
    for name, stream in streams.items():
        lengths[name] = len(stream["t"])
        for col, values in stream.items():
            padded = np.zeros(longest, dtype=values.dtype) if values.dtype.kind != "f" else np.full(longest, np.nan)
            padded[: len(values)] = values
            columns[f"{name}/{col}"] = padded
    write_checked_table(target, columns, {
        "flightlab_meta": json.dumps(asdict(flight.meta), default=_json_default).encode(),
        "flightlab_lengths": json.dumps(lengths).encode()})


def flight_digest(flight: Flight) -> str:
    """SHA-256 of a Flight's content: its metadata and every column of every stream (hex)."""
    digest = hashlib.sha256(json.dumps(asdict(flight.meta), default=_json_default, sort_keys=True).encode())
    for name in flight.stream_names:
        for col, values in flight.columns(name).items():
            digest.update(f"\0{name}/{col}\0".encode() + _column_digest(values).encode())
    return digest.hexdigest()


def read_flight(source: Path) -> Flight:
    """Read a Flight written by :func:`save_flight`, verifying every checksum.

    Raises
    ------
    DamagedEntry
        The metadata or a column does not match its checksum.
    """
    arrays, (meta_json, lengths_json) = read_checked_table(source, ("flightlab_meta", "flightlab_lengths"))
    meta = json.loads(meta_json)
    lengths = json.loads(lengths_json)
    meta["modes"] = [ModeSegment(**m) for m in meta["modes"]]
    meta["reference_segments"] = [tuple(s) for s in meta["reference_segments"]]
    streams = {}
    for name, n in lengths.items():
        cols = [c for c in arrays if c.split("/", 1)[0] == name]
        streams[name] = {c.split("/", 1)[1]: arrays[c][:n] for c in cols}
    return Flight(FlightMeta(**meta), streams)


def _identity(path: Path | int) -> tuple[int, int, int, int] | None:
    """Device, inode, size and modification time of a file (a path or an open descriptor)."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    return st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns


def read_entry(entry: Path, read: Callable[[Path], T] = read_flight) -> T | None:
    """``read(entry)`` of a cache entry; None if there is none or it is damaged (then removed,
    unless another process has replaced it meanwhile)."""
    found = _identity(entry) if entry.is_file() else None
    if found is None:
        return None
    try:
        return read(entry)
    except Exception:  # noqa: BLE001 - any damage to an entry (even a TypeError from edited JSON) is a miss
        if _identity(entry) == found:
            entry.unlink(missing_ok=True)  # never trusted: computed again and replaced
        return None


@contextlib.contextmanager
def entry_lock(entry: Path, wait_s: float = LOCK_WAIT_S) -> Iterator[bool]:
    """Hold an exclusive lock on a cache entry while it is computed; yields whether it was taken.

    The lock is ``flock`` on ``<entry>.lock`` (released by the kernel if the process dies), and
    the file is removed on release. Without it (a folder that cannot be written, or a holder
    busy for longer than ``wait_s`` seconds) the work goes on unlocked: entries are written
    atomically either way, the lock only saves computing one entry twice.
    """
    import fcntl

    lock = entry.with_name(entry.name + ".lock")
    deadline = time.monotonic() + wait_s
    fd = None
    while fd is None and time.monotonic() < deadline:
        try:
            fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o666)
        except OSError:
            break
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            fd = None
            time.sleep(0.05)
            continue
        if _identity(fd)[:2] != (_identity(lock) or (None, None))[:2]:  # removed by its last holder meanwhile
            os.close(fd)
            fd = None
    try:
        yield fd is not None
    finally:
        if fd is not None:
            with contextlib.suppress(OSError):
                lock.unlink()
            os.close(fd)


_swept: set[Path] = set()
"""Cache folders this process has removed abandoned temporary files from."""


def store_entry(save: Callable[[], object], folder: Path) -> None:
    """Run ``save`` (which writes an entry into the cache ``folder``); a cache that cannot keep the
    entry does not fail the work that produced it: it is said in a warning
    (:class:`~flightlab.errors.CacheWarning`, the same text for every entry of the folder).
    The first store of a process into a folder also removes the temporary files that writers
    killed mid-write left there (:func:`flightlab.atomic.remove_abandoned`)."""
    if folder not in _swept:
        _swept.add(folder)
        remove_abandoned(folder)
    try:
        save()
    except (OSError, OutputError) as exc:
        reason = (exc if isinstance(exc, OutputError) else OutputError.from_os_error(folder, exc)).problem
        warnings.warn(CacheWarning(f"cache folder {folder} cannot be written ({reason}); "
                                       "results are not kept in it"), stacklevel=2)


def load_cached(path: str | Path, cache_dir: Path | None, mapping: str | Path | None = None,
                reader: str = "fast", read: Callable[[], bytes] | None = None,
                sha256: str | None = None) -> Flight:
    """:func:`flightlab.io.load` through the cache (``cache_dir=None`` disables it).

    Parameters
    ----------
    path : str or Path
        The log (its name picks the reader).
    cache_dir : Path or None
    mapping : str or Path, optional
    reader : {"fast", "pyulog"}
        ULog parser; part of the entry's key, so a parse by one reader is never served for the other.
    read : callable, optional
        Returns the log's bytes (default: read ``path``, a regular file); for remote objects.
    sha256 : str, optional
        The content hash of the bytes if it is known without reading them: a cache entry under
        that hash is used without calling ``read``.
    """
    from flightlab.io import load, mapping_for, parser_for, stored_bytes

    path = Path(path)
    mapping = mapping_for(path, mapping)
    parser = parser_for(path, reader)
    if cache_dir is None or (mapping is not None and not mapping.is_file()):
        return load(path, mapping, reader, data=None if read is None else read())  # the reader raises its clear errors
    if sha256 is not None and (flight := read_entry(Path(cache_dir) / f"{digest_key(sha256, mapping, parser)}.parquet")):
        return flight
    data = read() if read is not None else stored_bytes(path)
    entry = Path(cache_dir) / f"{content_key(data, mapping, parser)}.parquet"
    if flight := read_entry(entry):
        return flight
    with entry_lock(entry):
        if flight := read_entry(entry):  # parsed by another process while this one waited
            return flight
        flight = load(path, mapping, reader, data=data)
        store_entry(lambda: save_flight(flight, entry), Path(cache_dir))
    return flight
