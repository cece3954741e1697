"""Build a long ULog for benchmarks: a real log's topics repeated back to back in time."""
from __future__ import annotations

import io
from pathlib import Path

import numpy as np
from pyulog import ULog

from flightlab.io.ulog.fast import parse_ulog
from flightlab.io.ulog.writer import Topic, write_ulog


def build_long_log(source: Path, target: Path, min_bytes: int) -> Path:
    """Write ``target``: every topic of ``source`` (timestamp first) repeated until the file
    holds at least ``min_bytes``, each copy shifted by the log's span."""
    data = source.read_bytes()
    names = {f.name for f in ULog(io.BytesIO(data), None, parse_header_only=True).message_formats.values()}
    contents = parse_ulog(source, data, names)
    tables = []
    for name, instances in contents.topics.items():
        for multi_id, table in enumerate(instances):
            fields = list(table)
            if fields[0] != "timestamp":
                continue
            rows = np.empty(len(table["timestamp"]), dtype=[(f, table[f].dtype) for f in fields])
            for f in fields:
                rows[f] = table[f]
            tables.append((name, multi_id, rows))
    stamps = np.concatenate([rows["timestamp"] for _, _, rows in tables])
    span = int(stamps.max() - stamps.min()) + 1_000_000
    copies = -(-min_bytes // len(data))
    topics = []
    for name, multi_id, rows in tables:
        repeated = np.concatenate([rows] * copies)
        repeated["timestamp"] += np.repeat(np.arange(copies, dtype=np.uint64) * np.uint64(span), len(rows))
        topics.append(Topic(name, repeated, multi_id))
    info = {k: v for k, v in contents.info.items() if isinstance(v, (str, int, float))}
    params = {k: v for k, v in contents.parameters.items() if isinstance(v, (int, float))}
    return write_ulog(target, topics, info, params)
