"""Choose the ULog parser: the vectorised reader, with pyulog as reference and fallback."""
from __future__ import annotations

from pathlib import Path

from flightlab.errors import ConfigError
from flightlab.flight import Flight
from flightlab.io.ulog.definitions import ReaderRefused


def read_ulog_with(path: Path, reader: str, data: bytes | None = None) -> Flight:
    """Read a ULog file with ``reader`` (``fast`` or ``pyulog``); ``data``: its stored bytes if already read.

    The fast reader refuses files that need pyulog's corruption handling; those are read
    with pyulog and the Flight carries a warning saying why. Unless ``data`` is given, the
    file is then read (and decompressed) again: the fast reader keeps no bytes once it has
    parsed them, and refusals are rare. Where the fast reader skipped damaged regions
    (docs/ulog-reader.md), pyulog is given the bytes without them.

    Raises
    ------
    ConfigError
        Unknown reader name.
    """
    if reader not in ("fast", "pyulog"):
        raise ConfigError(None, f"unknown ULog reader {reader!r} (expected fast or pyulog)")
    refusal, decoded, skipped = None, None, []
    if reader == "fast":
        from flightlab.io.ulog.fast import read_ulog_fast

        try:
            flight = read_ulog_fast(path, data)
        except ReaderRefused as exc:
            refusal, decoded, skipped = exc.problem, exc.without_damage, exc.skipped
        else:
            flight.meta.reader = "fast"
            return flight
    from flightlab.io.ulog.reader import read_ulog

    flight = read_ulog(path, data, decoded=decoded)
    flight.meta.reader = "pyulog"
    flight.meta.warnings[:0] = skipped
    if refusal:
        flight.meta.warnings.append(f"{refusal}; read with pyulog instead")
    return flight
