"""Log readers and writers. :func:`load` picks the reader from the file's content."""
from __future__ import annotations

from pathlib import Path

from flightlab.flight import Flight

LOG_SUFFIXES = (".ulg", ".ulg.gz", ".mcap")
"""File endings that batch commands pick up in a folder."""

ULOG_READERS = ("fast", "pyulog")
"""ULog parsers: the vectorised reader (default) and pyulog."""


def load(path: str | Path, mapping: str | Path | None = None, reader: str = "fast",
         data: bytes | None = None) -> Flight:
    """Read a ULog or MCAP file into a Flight.

    Parameters
    ----------
    path : str or Path
        The log file. ``.mcap`` files go to the MCAP reader, everything else to the
        ULog reader (which rejects non-ULog content with a clear error).
    mapping : str or Path, optional
        For MCAP: a TOML file saying which channels hold the flight (docs/mcap-mapping.md);
        by default the ``flightlab-mapping.toml`` beside the file, if there is one.
    reader : {"fast", "pyulog"}
        ULog parser (:data:`ULOG_READERS`; ignored for MCAP). The fast reader
        hands a file it cannot read exactly as pyulog would (corrupt messages) to pyulog,
        with a warning. The parser used is ``flight.meta.reader``.
    data : bytes, optional
        The file's bytes if the caller has read them already (the parse cache hashes and
        parses the same bytes); by default the reader reads the file once, and a ULog
        file's bytes are released before its Flight is assembled.

    Raises
    ------
    FlightlabError
        A subclass naming the file and the problem; ``not a regular file`` for FIFOs,
        devices and sockets, which are never opened for a blocking read.
    """
    path = Path(path)
    if parser_for(path, reader) == "mcap":
        from flightlab.io.mcap.reader import read_mcap

        flight = read_mcap(path, mapping_for(path, mapping), data=data)
        flight.meta.reader = "mcap"
        return flight
    from flightlab.io.ulog.select import read_ulog_with

    return read_ulog_with(path, reader, data=data)


def parser_for(path: str | Path, reader: str = "fast") -> str:
    """The parser :func:`load` reads a log with: ``mcap`` for ``.mcap`` files, else the ULog parser ``reader``."""
    return "mcap" if Path(path).suffix == ".mcap" else reader


def stored_bytes(path: str | Path):
    """A log file's bytes as stored, to hash and parse: a large uncompressed ULog mapped
    (:func:`flightlab.io.ulog.file.stored_bytes`: its damaged regions leave memory once searched),
    any other log read whole.

    Raises
    ------
    LogFormatError
        Not a regular file, or unreadable.
    """
    path = Path(path)
    if path.suffix == ".mcap":
        from flightlab.io.files import read_regular_file

        return read_regular_file(path)
    from flightlab.io.ulog.file import stored_bytes as ulog_bytes

    return ulog_bytes(path)


def mapping_for(path: str | Path, mapping: str | Path | None = None) -> Path | None:
    """The mapping that applies to a log: ``mapping`` if given, else the folder's
    ``flightlab-mapping.toml``; None for ULog files, which need none."""
    if Path(path).suffix != ".mcap":
        return None
    if mapping is not None:
        return Path(mapping)
    from flightlab.io.mcap.mapping import folder_mapping

    return folder_mapping(path)


def find_logs(folder: str | Path) -> list[Path]:
    """Entries below a folder (recursively) named like logs, sorted by path.

    Folders are left out; FIFOs, devices and sockets with a log name are kept so that a
    batch reports them as ``not a regular file`` instead of hiding them. Only ``stat``
    is used, so a scan never blocks.
    """
    folder = Path(folder)
    return sorted(p for p in folder.rglob("*") if p.name.endswith(LOG_SUFFIXES) and not p.is_dir())
