"""Read MCAP files (ROS 2 px4_msgs in CDR; JSON, protobuf or any channel through a mapping).

Records are read in order with the streaming reader, so a truncated file (no footer)
yields every complete chunk before the cut, with a warning saying how much was lost.
PX4 topics are decoded with the schema embedded in the file: fixed-size messages through
one numpy dtype per channel (:mod:`flightlab.io.mcap.cdr`), others with mcap-ros2-support's
generic decoder. Channels that cannot be decoded are skipped with a warning.
"""
from __future__ import annotations

import hashlib
import io
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from mcap.exceptions import McapError
from mcap.records import Channel, Chunk, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk

from flightlab.errors import LogFormatError, MissingDataError
from flightlab.flight import Flight
from flightlab.io.assemble import assemble
from flightlab.io.mcap.cdr import decode_fixed, flatten_message, layout, parse_msgdef
from flightlab.io.px4 import all_topics, canonical_topic
from flightlab.io.source import read_regular_file

MCAP_MAGIC = b"\x89MCAP0\r\n"


@dataclass
class ChannelData:
    """The raw messages of one channel."""

    channel: Channel
    schema: Schema | None
    payloads: list[bytes] = field(default_factory=list)
    log_times: list[int] = field(default_factory=list)

    def describe(self) -> str:
        name = self.schema.name if self.schema else "no schema"
        return f"{self.channel.topic} ({name}, {self.channel.message_encoding}, {len(self.payloads)} messages)"


@dataclass
class McapContent:
    """Everything read from an MCAP file, before interpretation."""

    channels: dict[int, ChannelData]
    metadata: dict[str, dict[str, str]]
    warnings: list[str]
    sha256: str


def scan_mcap(path: Path, data: bytes | None = None) -> McapContent:
    """Read all records of an MCAP file (``data``: its bytes if already read); a cut file
    keeps the complete records before the cut."""
    if data is None:
        data = read_regular_file(path)
    if not data:
        raise LogFormatError(path, "empty file")
    if not data.startswith(MCAP_MAGIC):
        raise LogFormatError(path, "not an MCAP file (the header does not start with the MCAP magic bytes)")
    stream = io.BytesIO(data)
    schemas: dict[int, Schema] = {}
    channels: dict[int, ChannelData] = {}
    metadata: dict[str, dict[str, str]] = {}
    warnings: list[str] = []
    complete, finished = len(MCAP_MAGIC), False

    def take(record) -> None:
        if isinstance(record, Schema):
            schemas.setdefault(record.id, record)
        elif isinstance(record, Channel):  # the summary section repeats channels: keep the first
            if record.id not in channels:
                channels[record.id] = ChannelData(record, schemas.get(record.schema_id))
        elif isinstance(record, Message) and record.channel_id in channels:
            channels[record.channel_id].payloads.append(record.data)
            channels[record.channel_id].log_times.append(record.log_time)
        elif isinstance(record, Metadata):
            metadata[record.name] = dict(record.metadata)

    try:
        for record in StreamReader(stream, emit_chunks=True).records:
            if isinstance(record, Chunk):
                for inner in breakup_chunk(record):
                    take(inner)
            else:
                take(record)
            complete = stream.tell()
            if isinstance(record, Footer):
                finished = True
    except (McapError, EOFError, struct.error, ValueError, IndexError) as exc:
        if not finished:
            messages = sum(len(c.payloads) for c in channels.values())
            warnings.append(
                f"file is truncated or damaged at byte {complete} of {len(data)} ({type(exc).__name__}): "
                f"{len(data) - complete} bytes after the last complete record are lost; "
                f"{messages} messages kept")
    return McapContent(channels, metadata, warnings, hashlib.sha256(data).hexdigest())


def decode_px4_channel(data: ChannelData, fast: bool = True) -> dict[str, np.ndarray]:
    """Decode a ros2msg/CDR channel into flat columns (numpy path when the layout is fixed).

    Raises
    ------
    ValueError
        If the schema cannot be parsed or a message cannot be decoded.
    """
    fields = parse_msgdef(data.schema.data.decode())
    dtype = layout(fields) if fast else None
    if dtype is not None:
        columns = decode_fixed(data.payloads, dtype)
        if columns is not None:
            return columns
    return decode_generic(data, fields)


def decode_generic(data: ChannelData, fields) -> dict[str, np.ndarray]:
    """Decode message by message with mcap-ros2-support (a new decoder factory per file)."""
    from mcap_ros2.decoder import DecoderFactory

    try:
        decoder = DecoderFactory().decoder_for("cdr", data.schema)
    except Exception as exc:  # the library raises bare exceptions for schemas it cannot parse
        raise ValueError(f"cannot parse schema {data.schema.name} ({type(exc).__name__}: {exc})") from None
    if decoder is None:
        raise ValueError(f"no decoder for {data.schema.name}")
    rows = [flatten_message(decoder(payload), fields) for payload in data.payloads]
    if not rows:
        return {}
    return {key: np.asarray([row.get(key) for row in rows]) for key in rows[0]}


def px4_topics(content: McapContent, warnings: list[str], fast: bool = True):
    """PX4 topic tables of the file: ``{canonical topic: [instance tables]}``."""
    wanted = set(all_topics())
    topics: dict[str, list[dict[str, np.ndarray]]] = {}
    for cid in sorted(content.channels):
        data = content.channels[cid]
        name = canonical_topic(data.channel.topic)
        if name not in wanted:
            continue
        if data.schema is None or data.schema.encoding != "ros2msg" or data.channel.message_encoding != "cdr":
            warnings.append(f"channel {data.channel.topic}: not ROS 2 CDR, skipped")
            continue
        try:
            table = decode_px4_channel(data, fast)
        except Exception as exc:
            warnings.append(f"channel {data.channel.topic}: skipped ({exc})")
            continue
        if "timestamp" not in table:
            warnings.append(f"channel {data.channel.topic}: no timestamp field, skipped")
            continue
        order = np.argsort(table["timestamp"], kind="stable")
        topics.setdefault(name, []).append({k: v[order] for k, v in table.items()})
    return topics


def read_mcap(path: str | Path, mapping: str | Path | None = None, data: bytes | None = None) -> Flight:
    """Read an MCAP file into a Flight.

    Parameters
    ----------
    path : str or Path
    mapping : str or Path, optional
        A TOML mapping that says which channels and fields hold position, attitude and the
        reference (see docs/mcap-mapping.md); it takes precedence over PX4 topics.
    data : bytes, optional
        The file's bytes if already read.

    Raises
    ------
    LogFormatError
        Not an MCAP file.
    MissingDataError
        No flight data flightlab can use; the message lists the channels found.
    """
    path = Path(path)
    content = scan_mcap(path, data)
    warnings = list(content.warnings)
    topics = px4_topics(content, warnings)
    info: dict[str, object] = {f"flightlab_{k}": _number(v) for k, v in content.metadata.get("flightlab", {}).items()}
    info.update(content.metadata.get("info", {}))
    parameters = {k: _number(v) for k, v in content.metadata.get("parameters", {}).items()}
    if mapping is not None:
        from flightlab.io.mcap.mapping import apply_mapping

        mapped, label = apply_mapping(content, mapping, warnings)
        topics.update(mapped)
        if label:
            info["flightlab_controller"] = label
    listing = [c.describe() for _, c in sorted(content.channels.items())]
    info["mcap_channels"] = listing
    if "vehicle_local_position" not in topics or not len(topics["vehicle_local_position"][0]["timestamp"]):
        hint = "" if mapping else " (a mapping file can say which channel holds position: see docs/mcap-mapping.md)"
        raise MissingDataError(path, "holds no flight data flightlab can use: no PX4 vehicle_local_position "
                                     f"or mapped position channel{hint}; channels: {'; '.join(listing) or 'none'}")
    return assemble(topics, source=str(path), fmt="mcap", sha256=content.sha256, info=info,
                    parameters=parameters, warnings=warnings)


def _number(text: str):
    for cast in (int, float):
        try:
            return cast(text)
        except (TypeError, ValueError):
            pass
    return text
