"""Read PX4 ULog files (``.ulg``, ``.ulg.gz``) with pyulog into a Flight."""
from __future__ import annotations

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
from flightlab.io.ulog.metadata import info_fields, truncation_warning
from flightlab.io.ulog.source import HEADER_SIZE, ULOG_MAGIC, read_bytes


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
    ulog, data = parse_ulog(path, all_topics())
    warnings = []
    cut = incomplete_tail(data)
    if cut:
        warnings.append(truncation_warning(cut))
    if ulog.file_corruption:
        warnings.append("file has corrupt messages; pyulog skipped them")

    topics: dict[str, list[dict[str, np.ndarray]]] = {}
    for d in sorted(ulog.data_list, key=lambda d: (d.name, d.multi_id)):
        topics.setdefault(d.name, []).append(d.data)
    return assemble(
        topics, source=str(path), fmt="ulog", sha256=hashlib.sha256(data).hexdigest(),
        info=_info(ulog), parameters=dict(ulog.initial_parameters), warnings=warnings,
        dropouts=[(int(d.timestamp), float(d.duration)) for d in ulog.dropouts],
    )


def parse_ulog(path: Path, topics: list[str] | None = None) -> tuple[ULog, bytes]:
    """pyulog's parse of a ULog file (only ``topics`` if given) and the file's (gunzipped) bytes.

    Raises
    ------
    LogFormatError
        Empty file, not a ULog, or unparseable header.
    """
    data = read_bytes(path)
    if len(data) == 0:
        raise LogFormatError(path, "empty file")
    if not data.startswith(ULOG_MAGIC):
        raise LogFormatError(path, "not a ULog file (the header does not start with the ULog magic bytes)")
    if len(data) < HEADER_SIZE:
        raise LogFormatError(path, f"truncated inside the ULog header ({len(data)} bytes)")
    try:
        return ULog(io.BytesIO(data), topics, disable_str_exceptions=True), data
    except Exception as exc:  # pyulog raises assorted types on corrupt definitions
        raise LogFormatError(path, f"corrupt ULog definitions section ({type(exc).__name__}: {exc})") from None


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
    return info_fields(ulog.msg_info_dict)
