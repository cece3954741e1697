"""Read a log file's bytes once, refusing anything that is not a regular file.

FIFOs, character devices (``/dev/zero``, ``/dev/urandom``) and sockets would block
or never end; they are rejected by ``stat`` before any read, and the descriptor is
opened non-blocking and checked again so that a file swapped in between cannot hang.
"""
from __future__ import annotations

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
    check_regular(path)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except OSError as exc:
        raise LogFormatError(path, f"cannot read file ({exc.strerror})") from None
    with os.fdopen(fd, "rb") as fh:
        mode = os.fstat(fh.fileno()).st_mode
        if not stat.S_ISREG(mode):
            raise LogFormatError(path, f"not a regular file ({_kind(mode)})")
        try:
            return fh.read()
        except OSError as exc:
            raise LogFormatError(path, f"cannot read file ({exc.strerror})") from None
