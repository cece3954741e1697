"""Where logs come from: a SOURCE resolved to a list of entries, and their bytes.

A SOURCE is a local folder (searched recursively), a glob (``logs/**/*.ulg``), a manifest
(a ``.toml`` or ``.csv`` label file: the logs it names, relative to its folder, or URLs), or an
fsspec URL: ``s3://bucket/prefix/``, ``gs://...``, ``memory://...``, ``file://...`` (a prefix
is searched recursively, a URL may hold a glob). Each entry carries what identifies one
version of an object without reading it: its size and its ETag, version id or modification
time (:func:`version_token`), which the source index (:mod:`flightlab.sources.index`) maps to
the content hash. Local files are read as before (regular files only, never a blocking read);
remote objects through fsspec (``s3://`` needs the ``s3`` extra: ``pip install 'flightlab[s3]'``).

The bytes of a remote object are used only if they are those of the version the listing named
(:func:`check_listed`): the same size, and the MD5 of the bytes equal to the listed ETag, or
else the object's version unchanged when asked again after the read. An object replaced during the run is
skipped with one line ("changed during the run"); the next run lists and analyses its new
version. Throttling (``503 SlowDown``) and reset connections are retried with backoff by the
fsspec backend (s3fs and botocore); other errors are not retried and skip the object.
"""
from __future__ import annotations

import glob as globbing
import hashlib
import os
import re
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from flightlab.errors import ConfigError, LogFormatError
from flightlab.io import LOG_SUFFIXES, find_logs, stored_bytes
from flightlab.sources.manifest import MANIFEST_SUFFIXES, read_manifest

VERSION_FIELDS = ("VersionId", "version_id", "generation", "ETag", "etag", "md5Hash", "mtime",
                  "LastModified", "created")
"""Fields of an fsspec listing that identify an object's version, in order of preference."""

PROTOCOL_EXTRAS = {"s3": "s3fs", "gs": "gcsfs", "gcs": "gcsfs", "az": "adlfs", "abfs": "adlfs"}
"""Protocol -> the package fsspec needs for it."""


@dataclass(frozen=True)
class SourceEntry:
    """One log of a SOURCE.

    Attributes
    ----------
    url : str
        Local path or fsspec URL.
    name : str
        Path below the SOURCE's root (POSIX), as the run table and the grouping name it.
    size : int or None
        Bytes, from the listing.
    version : str or None
        ETag, version id or modification time, from the listing.
    local : bool
        A file of this machine, read directly (never through the index).
    """

    url: str
    name: str
    size: int | None = None
    version: str | None = None
    local: bool = True


@dataclass
class Listing:
    """A resolved SOURCE: its root, its entries sorted by name, and the manifest labels."""

    root: str
    entries: list[SourceEntry]
    labels: dict[str, str]

    def labels_for(self, entry: SourceEntry) -> dict[str, str]:
        """The manifest entries that can label ``entry`` (by file name or by path below the root)."""
        return {key: self.labels[key] for key in (PurePosixPath(entry.name).name, entry.name) if key in self.labels}


def is_url(source: str) -> bool:
    """Whether ``source`` names an fsspec URL (``scheme://...``)."""
    return "://" in source


def version_token(info: dict) -> str | None:
    """The first of :data:`VERSION_FIELDS` an fsspec listing or info entry carries, as text (a
    time as seconds since the epoch: some backends list a number and answer ``info`` with a
    datetime)."""
    value = next((info[k] for k in VERSION_FIELDS if info.get(k) is not None), None)
    if value is None:
        return None
    return str(value.timestamp() if hasattr(value, "timestamp") else value)


def _local_entry(path: Path, root: Path) -> SourceEntry:
    try:
        st = path.stat()
        size, version = st.st_size, str(st.st_mtime_ns)
    except OSError:  # dangling link: reported when it is read
        size = version = None
    return SourceEntry(str(path), path.relative_to(root).as_posix(), size, version)


def _sorted(entries: list[SourceEntry]) -> list[SourceEntry]:
    return sorted(entries, key=lambda e: PurePosixPath(e.name))


def _local_listing(source: str, labels: dict[str, str]) -> Listing:
    path = Path(source)
    if path.is_dir():
        return Listing(str(path), [_local_entry(p, path) for p in find_logs(path)], labels)
    if path.is_file() and path.suffix in MANIFEST_SUFFIXES:
        return manifest_listing(path, labels)
    if globbing.has_magic(source):
        root = Path(next((p for p in _prefixes(source) if Path(p).is_dir()), "."))
        found = [Path(p) for p in globbing.glob(source, recursive=True)
                 if p.endswith(LOG_SUFFIXES) and not Path(p).is_dir()]
        return Listing(str(root), _sorted([_local_entry(p, root) for p in found]), labels)
    if not path.exists():
        raise ConfigError(path, "no such file or folder")
    manifests = ", ".join(MANIFEST_SUFFIXES)
    if path.name.endswith(LOG_SUFFIXES):
        raise ConfigError(path, f"one log file: name its folder, a glob or a manifest ({manifests}) of logs")
    raise ConfigError(path, f"not a folder, a glob or a manifest ({manifests}) of logs")


def _prefixes(pattern: str) -> list[str]:
    """The folders above a glob's first wildcard, deepest first."""
    parts = PurePosixPath(pattern).parts
    fixed = []
    for part in parts:
        if globbing.has_magic(part):
            break
        fixed.append(part)
    return [str(PurePosixPath(*fixed[:n])) for n in range(len(fixed), 0, -1)]


def manifest_listing(path: Path, extra_labels: dict[str, str] | None = None) -> Listing:
    """The logs a manifest names (paths relative to its folder, or URLs), labelled by it."""
    labels = read_manifest(path)
    root = path.parent
    entries = []
    for key in labels:
        if is_url(key):
            entries.append(SourceEntry(key, key, local=False))
        else:
            entries.append(_local_entry(root / key, root) if (root / key).exists()
                           else SourceEntry(str(root / key), PurePosixPath(key).as_posix()))
    return Listing(str(root), _sorted(entries), {**labels, **(extra_labels or {})})


def filesystem(url: str):
    """The fsspec filesystem of a URL and the path within it.

    Raises
    ------
    ConfigError
        Unknown protocol, or its package is not installed.
    """
    import fsspec

    try:
        return fsspec.core.url_to_fs(url)
    except ImportError:
        protocol = url.split("://", 1)[0]
        package = PROTOCOL_EXTRAS.get(protocol, "its fsspec implementation")
        raise ConfigError(url, f"reading {protocol}:// needs {package} (pip install {package})") from None
    except ValueError as exc:
        raise ConfigError(url, f"not a storage URL fsspec knows ({exc})") from None


def _remote_listing(source: str, labels: dict[str, str]) -> Listing:
    if source.startswith("file://"):
        return _local_listing(source[len("file://"):], labels)
    fs, path = filesystem(source)
    try:
        if globbing.has_magic(path):
            found = fs.glob(path, detail=True)
            root = next((p for p in _prefixes(path)), "")
        elif fs.isfile(path):
            found = {path: fs.info(path)}
            root = str(PurePosixPath(path).parent)
        else:
            found = fs.find(path, detail=True)
            root = path
    except (OSError, ValueError) as exc:
        raise ConfigError(source, f"cannot list ({exc})") from None
    root = root.rstrip("/")
    entries = [SourceEntry(fs.unstrip_protocol(name), PurePosixPath(name).relative_to(root).as_posix()
                           if root else name, info.get("size"), version_token(info), local=False)
               for name, info in found.items()
               if name.endswith(LOG_SUFFIXES) and info.get("type", "file") != "directory"]
    return Listing(fs.unstrip_protocol(root), _sorted(entries), labels)


def resolve_source(source: str | Path, manifest: str | Path | None = None) -> Listing:
    """The logs of a SOURCE (see the module notes), with the labels of ``manifest`` if given.

    Raises
    ------
    ConfigError
        A local SOURCE that is neither a folder, a manifest nor a glob; an unknown protocol or a
        missing package; a prefix that cannot be listed.
    """
    labels = read_manifest(manifest) if manifest else {}
    text = os.fspath(source)
    return _remote_listing(text, labels) if is_url(text) else _local_listing(text, labels)


def read_entry(entry: SourceEntry) -> bytes:
    """All bytes of an entry: a local regular file, or a remote object through fsspec.

    Raises
    ------
    LogFormatError
        The file or object is missing or cannot be read.
    """
    if entry.local:
        return stored_bytes(entry.url)
    fs, path = filesystem(entry.url)
    try:
        data = fs.cat_file(path)
    except FileNotFoundError:
        raise LogFormatError(entry.url, "no such object") from None
    except Exception as exc:  # noqa: BLE001 - network and service errors of any fsspec backend
        raise LogFormatError(entry.url, f"cannot read ({type(exc).__name__}: {exc})") from None
    check_listed(entry, data, fs, path)
    return data


MD5_ETAG = re.compile(r'"?([0-9a-f]{32})"?')
"""An ETag that is the MD5 of the object's bytes (S3 and compatible services, single-part uploads)."""


def check_listed(entry: SourceEntry, data: bytes, fs, path: str) -> None:
    """Check that ``data`` are the bytes of the version of the object that the listing named.

    Raises
    ------
    LogFormatError
        The object changed between the listing and the read (or is gone).
    """
    def changed(found: str) -> LogFormatError:
        return LogFormatError(entry.url, f"changed during the run (listed as {entry.size} bytes, version "
                                         f"{entry.version}; {found}); run again to analyse the new version")

    if entry.size is not None and len(data) != entry.size:
        raise changed(f"read {len(data)} bytes")
    if entry.version is None:
        return
    if (match := MD5_ETAG.fullmatch(entry.version)) and hashlib.md5(
            data, usedforsecurity=False).hexdigest() == match.group(1):
        return  # the bytes are the listed object's
    fs.invalidate_cache(path)  # other versions, and ETags that are not the MD5 of the bytes (SSE-KMS, SSE-C)
    try:
        info = fs.info(path)
    except Exception:  # noqa: BLE001 - gone, or cannot be asked: the bytes cannot be vouched for
        raise changed("gone after the read") from None
    if version_token(info) != entry.version:
        raise changed(f"now version {version_token(info)}")


def source_name(source: str | Path) -> str:
    """A short name of a SOURCE for default output names: its last path component."""
    text = os.fspath(source).rstrip("/")
    if is_url(text):
        return PurePosixPath(text.split("://", 1)[1]).name or "source"
    path = Path(text)
    return (path.parent if path.is_file() else path).resolve().name
