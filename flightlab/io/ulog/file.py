"""A ULog file's bytes: read whole, ``.gz`` decompressed as a stream with a size limit, and
stopped in a long damaged tail."""
from __future__ import annotations

import gzip
import io
import mmap
import zlib
from dataclasses import dataclass
from pathlib import Path

from flightlab.errors import LogFormatError
from flightlab.io.files import map_regular_file, read_regular_file
from flightlab.io.ulog.format import FILE_HEADER_BYTES, MAGIC

MAX_DECOMPRESSED_BYTES = 4 << 30
"""Largest decompressed ``.ulg.gz`` [bytes] (4 GiB); more is refused as a decompression bomb."""

QUIET_BYTES = 64 << 20
"""Decompressed output [bytes] without a valid message after which a ``.gz`` stream is not
inflated further (a zero-filled or garbage tail, kept from costing its decompressed size)."""

MAP_BYTES = 64 << 20
"""Uncompressed files of at least this many bytes are mapped rather than read, so that the
pages of a damaged region searched once leave memory again (flightlab.io.files)."""

_CHUNK = 16 << 20


@dataclass
class Decoded:
    """A ULog file's bytes, decompressed.

    Attributes
    ----------
    data : bytes or mmap.mmap
        The bytes (all of them, or those before a damaged tail); a read-only mapping of
        an uncompressed file of :data:`MAP_BYTES` or more read from its path.
    cut_at : int or None
        Decompressed offset [bytes] where inflation stopped inside a damaged tail, which
        runs on for at least :data:`QUIET_BYTES`; None if the bytes are whole.
    """

    data: bytes | mmap.mmap
    cut_at: int | None = None

    def warning(self) -> str | None:
        """The warning for a stopped inflation, if it was stopped."""
        if self.cut_at is None:
            return None
        return (f"decompression stopped at byte {self.cut_at}: the next {QUIET_BYTES >> 20} MiB hold no "
                "valid ULog message (zero-filled or garbage); the rest of the file is not read")


def read_bytes(path: Path, limit: int | None = None, data: bytes | None = None) -> bytes:
    """The file's bytes, gunzipped for ``.gz``; as :func:`read_log`, whose ``data`` it returns
    as ``bytes``."""
    if data is None and path.suffix != ".gz":
        return read_regular_file(path)
    return read_log(path, limit, data).data


def stored_bytes(path: Path) -> bytes | mmap.mmap:
    """A ULog file's bytes as stored: mapped for an uncompressed file of :data:`MAP_BYTES` or more
    (whose damaged regions then leave memory once searched), read otherwise.

    Raises
    ------
    LogFormatError
        As :func:`flightlab.io.files.read_regular_file`.
    """
    return read_regular_file(path) if path.suffix == ".gz" else map_regular_file(path, MAP_BYTES)


def read_log(path: Path, limit: int | None = None, data: bytes | None = None) -> Decoded:
    """The file's bytes, gunzipped for ``.gz``; clear errors for unreadable files.

    A ``.gz`` file is inflated a chunk at a time and each chunk is searched for a valid
    message (:func:`flightlab.io.ulog.damage.find_resume`); once :data:`QUIET_BYTES` of
    output in a row hold none, inflation stops and the bytes before them are kept.

    Parameters
    ----------
    path : Path
        The file.
    limit : int, optional
        Largest decompressed size [bytes]; default :data:`MAX_DECOMPRESSED_BYTES`.
    data : bytes, optional
        The file's bytes as stored (compressed for ``.gz``) if the caller has read them;
        otherwise the file is read once, refusing anything but a regular file.

    Raises
    ------
    LogFormatError
        Not a regular file, unreadable, broken gzip data, or more than ``limit`` bytes once
        decompressed.
    """
    limit = MAX_DECOMPRESSED_BYTES if limit is None else limit
    if data is None:
        data = stored_bytes(path)
    if path.suffix != ".gz":
        return Decoded(data)
    from flightlab.io.ulog.damage import all_zero, holds_messages

    try:
        parts, quiet, total, quiet_bytes, cut_at = [], [], 0, 0, None
        with gzip.GzipFile(fileobj=io.BytesIO(data), mode="rb") as stream:
            while chunk := stream.read(min(_CHUNK, limit + 1 - total)):
                first = total == 0
                total += len(chunk)
                if total > limit:
                    raise LogFormatError(path, f"decompresses to more than {limit} bytes "
                                               "(a decompression bomb, not a flight log)")
                if holds_messages(chunk, FILE_HEADER_BYTES if first else 0):
                    parts += [bytes(q) if isinstance(q, int) else q for q in quiet]
                    parts.append(chunk)
                    quiet, quiet_bytes = [], 0
                    continue
                if first:  # the file header is kept whatever follows it
                    parts.append(chunk[:FILE_HEADER_BYTES])
                    chunk = chunk[FILE_HEADER_BYTES:]
                quiet.append(len(chunk) if all_zero(chunk) else chunk)  # zeros kept as their count
                quiet_bytes += len(chunk)
                if quiet_bytes >= QUIET_BYTES:
                    cut_at, quiet = total - quiet_bytes, []
                    break
        return Decoded(b"".join(parts + [bytes(q) if isinstance(q, int) else q for q in quiet]), cut_at)
    except (EOFError, zlib.error, gzip.BadGzipFile) as exc:
        raise LogFormatError(path, f"not a readable gzip file ({exc})") from None


def check_header(path: Path, data: bytes | mmap.mmap) -> None:
    """Raise :class:`LogFormatError` unless ``data`` starts with a whole ULog file header."""
    if len(data) == 0:
        raise LogFormatError(path, "empty file")
    if data[:len(MAGIC)] != MAGIC:
        raise LogFormatError(path, "not a ULog file (the header does not start with the ULog magic bytes)")
    if len(data) < FILE_HEADER_BYTES:
        raise LogFormatError(path, f"truncated inside the ULog header ({len(data)} bytes)")
