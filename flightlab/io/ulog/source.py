"""A ULog file's bytes: read whole, ``.gz`` decompressed as a stream with a size limit."""
from __future__ import annotations

import gzip
import io
import zlib
from pathlib import Path

from flightlab.errors import LogFormatError
from flightlab.io.source import read_regular_file

ULOG_MAGIC = b"ULog\x01\x12\x35"
HEADER_SIZE = 16

MAX_DECOMPRESSED_BYTES = 4 << 30
"""Largest decompressed ``.ulg.gz`` [bytes] (4 GiB); more is refused as a decompression bomb."""

_CHUNK = 16 << 20


def read_bytes(path: Path, limit: int | None = None, data: bytes | None = None) -> bytes:
    """The file's bytes, gunzipped for ``.gz``; clear errors for unreadable files.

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
        data = read_regular_file(path)
    if path.suffix != ".gz":
        return data
    try:
        parts, total = [], 0
        with gzip.GzipFile(fileobj=io.BytesIO(data), mode="rb") as stream:
            while chunk := stream.read(min(_CHUNK, limit + 1 - total)):
                parts.append(chunk)
                total += len(chunk)
                if total > limit:
                    raise LogFormatError(path, f"decompresses to more than {limit} bytes "
                                               "(a decompression bomb, not a flight log)")
        return b"".join(parts)
    except (EOFError, zlib.error, gzip.BadGzipFile) as exc:
        raise LogFormatError(path, f"not a readable gzip file ({exc})") from None


def check_header(path: Path, data: bytes) -> None:
    """Raise :class:`LogFormatError` unless ``data`` starts with a whole ULog file header."""
    if len(data) == 0:
        raise LogFormatError(path, "empty file")
    if not data.startswith(ULOG_MAGIC):
        raise LogFormatError(path, "not a ULog file (the header does not start with the ULog magic bytes)")
    if len(data) < HEADER_SIZE:
        raise LogFormatError(path, f"truncated inside the ULog header ({len(data)} bytes)")
