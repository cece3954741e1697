"""Read PX4 ULog files (``.ulg``, ``.ulg.gz``) with pyulog into a Flight."""
from __future__ import annotations

import gzip
import hashlib
import io
from pathlib import Path
from typing import Any

import numpy as np
from pyulog import ULog

from flightlab.errors import LogFormatError
from flightlab.flight import Flight
from flightlab.io.assemble import assemble
from flightlab.io.px4 import all_topics

ULOG_MAGIC = b"ULog\x01\x12\x35"
HEADER_SIZE = 16


def read_bytes(path: Path) -> bytes:
    """The file's bytes, gunzipped for ``.gz``; clear errors for unreadable files."""
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise LogFormatError(path, f"cannot read file ({exc.strerror})") from None
    if path.suffix == ".gz":
        try:
            data = gzip.decompress(data)
        except (OSError, EOFError) as exc:
            raise LogFormatError(path, f"not a readable gzip file ({exc})") from None
    return data


def read_ulog(path: str | Path) -> Flight:
    """Read a PX4 ULog file.

    Parameters
    ----------
    path : str or Path
        ``.ulg`` or ``.ulg.gz`` file.

    Returns
    -------
    Flight
        The flight in the paper frame; a truncated file gives what it holds and a warning.

    Raises
    ------
    LogFormatError
        Empty file, not a ULog, or unparseable header.
    MissingDataError
        No position or attitude data.
    """
    path = Path(path)
    data = read_bytes(path)
    if len(data) == 0:
        raise LogFormatError(path, "empty file")
    if not data.startswith(ULOG_MAGIC):
        raise LogFormatError(path, "not a ULog file (the header does not start with the ULog magic bytes)")
    if len(data) < HEADER_SIZE:
        raise LogFormatError(path, f"truncated inside the ULog header ({len(data)} bytes)")
    try:
        ulog = ULog(io.BytesIO(data), all_topics(), disable_str_exceptions=True)
    except Exception as exc:  # pyulog raises assorted types on corrupt definitions
        raise LogFormatError(path, f"corrupt ULog definitions section ({type(exc).__name__}: {exc})") from None

    warnings = []
    cut = incomplete_tail(data)
    if cut:
        warnings.append(f"file is truncated: the last message is cut off ({cut} bytes incomplete); "
                        "everything recorded after that point is lost")
    if ulog.file_corruption:
        warnings.append("file has corrupt messages; pyulog skipped them")

    topics: dict[str, list[dict[str, np.ndarray]]] = {}
    for d in sorted(ulog.data_list, key=lambda d: (d.name, d.multi_id)):
        topics.setdefault(d.name, []).append(d.data)
    return assemble(
        topics, source=str(path), fmt="ulog", sha256=hashlib.sha256(data).hexdigest(),
        info=_info(ulog), parameters=dict(ulog.initial_parameters), warnings=warnings,
        dropouts=[(int(d.timestamp), float(d.duration)) for d in ulog.dropouts],
        parameter_defaults=ulog.get_default_parameters(0),
    )


def incomplete_tail(data: bytes) -> int:
    """Bytes missing from the last message (0 for a file that ends on a message boundary).

    Walks the message headers (uint16 size, uint8 type) from the end of the
    file header; cheap compared with parsing.
    """
    pos, n = HEADER_SIZE, len(data)
    while pos + 3 <= n:
        pos += 3 + (data[pos] | (data[pos + 1] << 8))
    if pos == n:
        return 0
    if pos > n:
        return pos - n
    return 3 - (n - pos)


def _info(ulog: ULog) -> dict[str, Any]:
    info: dict[str, Any] = {}
    for key, value in ulog.msg_info_dict.items():
        if isinstance(value, (bytes, bytearray)):
            continue
        if key.startswith("perf_") or key.startswith("boot_console"):
            continue
        info[key] = value.item() if hasattr(value, "item") else value
    release = ulog.get_version_info_str()
    if release:
        info["firmware"] = release
    elif "ver_sw" in info:
        version = str(info["ver_sw"])
        is_hash = all(c in "0123456789abcdef" for c in version.lower())
        info["firmware"] = f"git {version[:8]}" if is_hash else version
    return info
