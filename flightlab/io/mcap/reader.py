"""Read MCAP files (ROS 2 px4_msgs in CDR; JSON, protobuf or any channel through a mapping).

Records are read by :mod:`flightlab.io.mcap.scan` (a numpy walk over the decompressed
chunks), so a truncated or damaged file yields every readable chunk, with a warning saying
where the damage is and how much was lost. PX4 topics are decoded with the schema embedded
in the file: fixed-size messages through one numpy dtype per channel
(:mod:`flightlab.io.mcap.cdr`), others with mcap-ros2-support's generic decoder. Channels
that cannot be decoded or whose schema is beyond the bounds are skipped with a warning.
"""
from __future__ import annotations

from collections.abc import Collection
from pathlib import Path

import numpy as np

from flightlab.errors import MissingDataError
from flightlab.flight import HOLD_LIMIT_S, Flight
from flightlab.io.assemble import assemble
from flightlab.io.mcap.cdr import check_schema, decode_fixed, flatten_message, layout, parse_msgdef
from flightlab.io.mcap.scan import ChannelData, McapContent, scan_mcap
from flightlab.io.px4 import all_topics, canonical_topic


def decode_px4_channel(data: ChannelData, fast: bool = True) -> dict[str, np.ndarray]:
    """Decode a ros2msg/CDR channel into flat columns (numpy path when the layout is fixed).

    Raises
    ------
    ValueError
        If the schema cannot be parsed, is beyond the bounds of :func:`check_schema`, or a
        message cannot be decoded.
    """
    text = data.schema.data.decode()
    check_schema(text)
    fields = parse_msgdef(text)
    dtype = layout(fields) if fast else None
    rows = data.rows(dtype.itemsize + 4) if dtype is not None else None  # 4: the CDR header
    if rows is not None:
        columns = decode_fixed(rows, dtype)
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


def px4_topic_of(channel) -> str:
    """The PX4 topic a channel holds: its ``ulog_topic`` metadata (files converted from ULog), else
    the topic name without the bridge's namespace and version."""
    return channel.metadata.get("ulog_topic") or canonical_topic(channel.topic)


def px4_topics(content: McapContent, warnings: list[str], fast: bool = True,
               names: Collection[str] | None = None):
    """PX4 topic tables of the file: ``{canonical topic: [instance tables]}``, of the topics
    flightlab maps or of ``names``."""
    wanted = set(all_topics() if names is None else names)
    topics: dict[str, list[dict[str, np.ndarray]]] = {}
    for cid in sorted(content.channels):
        data = content.channels[cid]
        name = px4_topic_of(data.channel)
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
    wanted = set(all_topics())
    mapped_topics = set()
    if mapping is not None:
        from flightlab.io.mcap.mapping import load_mapping

        mapped_topics = {section["topic"] for section in load_mapping(mapping).values() if isinstance(section, dict)}
    content = scan_mcap(path, lambda channel: px4_topic_of(channel) in wanted or channel.topic in mapped_topics,
                         data=data)
    warnings = list(content.warnings)
    topics = px4_topics(content, warnings)
    info: dict[str, object] = {f"flightlab_{k}": _number(v) for k, v in content.metadata.get("flightlab", {}).items()}
    info.update(content.metadata.get("info", {}))
    parameters = {k: _number(v) for k, v in content.metadata.get("parameters", {}).items()}
    hold_s = HOLD_LIMIT_S
    if mapping is not None:
        from flightlab.io.mcap.mapping import apply_mapping

        mapped = apply_mapping(content, mapping, warnings)
        topics.update(mapped.topics)
        if mapped.controller:
            info["flightlab_controller"] = mapped.controller
        if mapped.mav_type is not None:
            parameters.setdefault("MAV_TYPE", mapped.mav_type)
        hold_s = mapped.reference_hold_s
    listing = [c.describe() for _, c in sorted(content.channels.items())]
    info["mcap_channels"] = listing
    if "vehicle_local_position" not in topics or not len(topics["vehicle_local_position"][0]["timestamp"]):
        hint = "" if mapping else " (a mapping file can say which channel holds position: see docs/mcap-mapping.md)"
        raise MissingDataError(path, "holds no flight data flightlab can use: no PX4 vehicle_local_position "
                                     f"or mapped position channel{hint}; channels: {'; '.join(listing) or 'none'}")
    return assemble(topics, source=str(path), fmt="mcap", sha256=content.sha256, info=info,
                    parameters=parameters, warnings=warnings,
                    mapping=None if mapping is None else str(mapping), reference_hold_s=hold_s)


def _number(text: str):
    for cast in (int, float):
        try:
            return cast(text)
        except (TypeError, ValueError):
            pass
    return text
