"""Read a log file's bytes once, refusing anything that is not a regular file.

FIFOs, character devices (``/dev/zero``, ``/dev/urandom``) and sockets would block
or never end; they are rejected by ``stat`` before any read, and the descriptor is
opened non-blocking and checked again so that a file swapped in between cannot hang.
A large file can be mapped instead of read (:func:`map_regular_file`), so that the pages of
a region that is only searched once leave memory again (:func:`release_pages`).
"""
from __future__ import annotations

import hashlib
import mmap
import os
import stat
from pathlib import Path

from flightlab.errors import LogFormatError

_KINDS = ((stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"), (stat.S_ISDIR, "a folder"))


def _kind(mode: int) -> str:
    return next((name for test, name in _KINDS if test(mode)), "a special file")


def check_regular(path: Path) -> None:
    """Raise :class:`LogFormatError` unless ``path`` is an existing regular file (symlinks followed)."""
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        raise LogFormatError(path, "no such file") from None
    except OSError as exc:
        raise LogFormatError(path, f"cannot read file ({exc.strerror})") from None
    if stat.S_ISDIR(mode):
        raise LogFormatError(path, "is a folder, not a log file")
    if not stat.S_ISREG(mode):
        raise LogFormatError(path, f"not a regular file ({_kind(mode)})")


def read_regular_file(path: Path) -> bytes:
    """All bytes of a regular file, read once.

    Raises
    ------
    LogFormatError
        The path is missing, a folder, a FIFO, a device or a socket, or unreadable.
    """
    return _read(path, None)


def map_regular_file(path: Path, smallest: int) -> bytes | mmap.mmap:
    """A regular file's bytes: mapped read-only if it holds at least ``smallest`` bytes (and
    the file system maps files), otherwise read.

    Raises
    ------
    LogFormatError
        As :func:`read_regular_file`.
    """
    return _read(path, smallest)


def release_pages(data: bytes | mmap.mmap, lo: int, hi: int) -> None:
    """Let the whole pages of ``data[lo:hi]`` leave the process's memory, if ``data`` is a
    mapping (they are read from the file again when touched); nothing for ``bytes``."""
    if not isinstance(data, mmap.mmap):
        return
    first = -(-lo // mmap.PAGESIZE) * mmap.PAGESIZE
    last = hi // mmap.PAGESIZE * mmap.PAGESIZE
    if last > first:
        data.madvise(mmap.MADV_DONTNEED, first, last - first)


def _read(path: Path, map_from: int | None) -> bytes | mmap.mmap:
    check_regular(path)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except OSError as exc:
        raise LogFormatError(path, f"cannot read file ({exc.strerror})") from None
    with os.fdopen(fd, "rb") as fh:
        mode = os.fstat(fh.fileno()).st_mode
        if not stat.S_ISREG(mode):
            raise LogFormatError(path, f"not a regular file ({_kind(mode)})")
        if map_from is not None and os.fstat(fh.fileno()).st_size >= max(map_from, 1):
            try:
                return mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ)
            except (OSError, ValueError):  # a file system that does not map files: read
                pass
        try:
            return fh.read()
        except OSError as exc:
            raise LogFormatError(path, f"cannot read file ({exc.strerror})") from None


HASH_BLOCK_BYTES = 16 << 20
"""A mapped file is hashed this many bytes at a time, each block's pages released after it."""


def sha256_hex(data: bytes | mmap.mmap) -> str:
    """Hex SHA-256 of ``data``; a mapping a block at a time, its pages released behind, so that
    hashing a large file does not keep it in memory."""
    if not isinstance(data, mmap.mmap):
        return hashlib.sha256(data).hexdigest()
    digest = hashlib.sha256()
    with memoryview(data) as view:
        for lo in range(0, len(data), HASH_BLOCK_BYTES):
            digest.update(view[lo:lo + HASH_BLOCK_BYTES])
            release_pages(data, lo, lo + HASH_BLOCK_BYTES)
    return digest.hexdigest()


def file_hash(path: str | Path) -> str | None:
    """SHA-256 of a local regular file, read in blocks; None if it cannot be read (its reader says why)."""
    try:
        check_regular(Path(path))
        with open(path, "rb") as fh:
            return hashlib.file_digest(fh, "sha256").hexdigest()
    except (LogFormatError, OSError):
        return None
