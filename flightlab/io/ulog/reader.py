"""Read PX4 ULog files (``.ulg``, ``.ulg.gz``) with pyulog into a Flight.

pyulog is the reference parser and the fallback of the vectorised reader. Two of its habits
are guarded here: it reports damage with ``print`` (captured and turned into warnings), and a
definitions section that runs to the end of the file can make it loop forever (refused first).
"""
from __future__ import annotations

import contextlib
import hashlib
import io
import re
from collections import Counter
from pathlib import Path

import numpy as np
from pyulog import ULog

from flightlab.errors import LogFormatError
from flightlab.flight import Flight
from flightlab.io.assemble import assemble
from flightlab.io.px4 import all_topics
from flightlab.io.ulog.metadata import info_fields, truncation_warning
from flightlab.io.ulog.format import CORRUPT_SIZE, DEFINITION_TYPES, FILE_HEADER_BYTES, SECTION_END_TYPES, SUBSCRIBE
from flightlab.io.ulog.source import check_header, read_bytes

__all__ = ["parse_ulog", "parser_messages", "read_ulog", "reaches_data_section", "scan_messages"]


def read_ulog(path: str | Path, data: bytes | None = None, decoded: bytes | None = None) -> Flight:
    """Read a PX4 ULog file.

    Parameters
    ----------
    path : str or Path
        ``.ulg`` or ``.ulg.gz`` file.
    data : bytes, optional
        The file's bytes if already read (compressed for ``.gz``).
    decoded : bytes, optional
        The ULog bytes to parse instead of the file's (decompressed, damaged regions cut out).

    Returns
    -------
    Flight
        The flight in the paper frame; a truncated file gives what it holds and a warning.

    Raises
    ------
    LogFormatError
        Empty file, not a ULog, unparseable header, or no data section.
    MissingDataError
        No position or attitude data.
    """
    path = Path(path)
    ulog, data, warnings = _parse(path, all_topics(), data, decoded)
    cut, logged = scan_messages(data)
    if cut:
        warnings.append(truncation_warning(cut))
    if ulog.file_corruption:
        warnings.append("file has corrupt messages; pyulog skipped them")
    topics: dict[str, list[dict[str, np.ndarray]]] = {}
    for d in sorted(ulog.data_list, key=lambda d: (d.name, d.multi_id)):
        topics.setdefault(d.name, []).append(d.data)
    return assemble(
        topics, source=str(path), fmt="ulog", sha256=hashlib.sha256(data).hexdigest(),
        info=info_fields(ulog.msg_info_dict), parameters=dict(ulog.initial_parameters), warnings=warnings,
        dropouts=[(int(d.timestamp), float(d.duration)) for d in ulog.dropouts],
        file_topics=logged,
        parameter_defaults=ulog.get_default_parameters(0),
    )


def parse_ulog(path: Path, topics: list[str] | None = None, data: bytes | None = None) -> tuple[ULog, bytes]:
    """pyulog's parse of a ULog file (only ``topics`` if given) and the file's (gunzipped) bytes.

    Raises
    ------
    LogFormatError
        Empty file, not a ULog, unparseable header, or no data section.
    """
    ulog, data, _ = _parse(Path(path), topics, data)
    return ulog, data


def _parse(path: Path, topics: list[str] | None, data: bytes | None,
           decoded: bytes | None = None) -> tuple[ULog, bytes, list[str]]:
    data = read_bytes(path, data=data) if decoded is None else decoded
    check_header(path, data)
    if not reaches_data_section(data):
        raise LogFormatError(path, "corrupt ULog: no data section (the definitions section runs to the "
                                   "end of the file)")
    printed = io.StringIO()
    try:
        with contextlib.redirect_stdout(printed):  # pyulog reports damage with print()
            ulog = ULog(io.BytesIO(data), topics, disable_str_exceptions=True)
    except Exception as exc:  # pyulog raises assorted types on corrupt definitions
        raise LogFormatError(path, f"corrupt ULog definitions section ({type(exc).__name__}: {exc})") from None
    return ulog, data, parser_messages(printed.getvalue())


def parser_messages(printed: str) -> list[str]:
    """pyulog's printed diagnostics as flight warnings, repeated lines counted once."""
    counts = Counter(line.strip() for line in printed.splitlines() if line.strip())
    return [f"ULog parser: {line}" + (f" ({n} times)" if n > 1 else "") for line, n in counts.items()]


TOPIC_NAME = re.compile(r"[A-Za-z0-9_]{1,64}")


def reaches_data_section(data: bytes) -> bool:
    """Whether pyulog's definitions pass over ``data`` ends at a data-section message.

    Follows the pass as pyulog makes it (known types are skipped by their size, a corrupt
    header moves one byte on). A pass that reaches the end of the file has no data to
    read, and pyulog can loop forever there: a corrupt header whose size runs past the
    end sends it backwards.
    """
    pos, n = FILE_HEADER_BYTES, len(data)
    while pos + 3 <= n:
        size, kind = data[pos] | (data[pos + 1] << 8), data[pos + 2]
        if kind in SECTION_END_TYPES:
            return True
        corrupt = kind not in DEFINITION_TYPES and (kind == 0 or size == 0 or size > CORRUPT_SIZE)
        if corrupt and pos + 3 + size > n:
            return False
        pos = pos + 1 if corrupt else pos + 3 + size
    return False


def scan_messages(data: bytes) -> tuple[int, list[str]]:
    """Walk the message headers (uint16 size, uint8 type) once after the file header.

    Returns
    -------
    incomplete : int
        Bytes missing from the last message (0 for a file that ends on a message boundary).
    logged : list of str
        Names of every topic the file subscribes (sorted, unique), PX4 or not.
    """
    pos, n = FILE_HEADER_BYTES, len(data)
    names = set()
    while pos + 3 <= n:
        size = data[pos] | (data[pos + 1] << 8)
        if data[pos + 2] == SUBSCRIBE and size > 3 and pos + 3 + size <= n:
            name = data[pos + 6:pos + 3 + size].decode("ascii", errors="replace")
            if TOPIC_NAME.fullmatch(name):  # a damaged file must not put garbage into messages
                names.add(name)
        pos += 3 + size
    if pos == n:
        incomplete = 0
    elif pos > n:
        incomplete = pos - n
    else:
        incomplete = 3 - (n - pos)
    return incomplete, sorted(names)
