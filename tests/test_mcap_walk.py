"""The numpy record walk reads exactly the messages the mcap library's StreamReader reads."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from mcap.records import Message
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, IndexType, Writer

import flightlab
from flightlab.io.mcap import walk
from flightlab.io.mcap.reader import decode_px4_channel
from flightlab.io.mcap.scan import scan_mcap
from flightlab.io.simlog import write_sim_mcap
from flightlab.sim.runner import simulate

LAYOUTS = {
    "lz4": dict(compression=CompressionType.LZ4),
    "uncompressed": dict(compression=CompressionType.NONE),
    "no message index": dict(index_types=IndexType.CHUNK),
    "no chunks": dict(use_chunking=False),
    "one large chunk": dict(chunk_size=2**30),
}
"""Writer options for the same simulated messages laid out differently."""


def library_messages(path: Path) -> dict[int, list[tuple[int, bytes]]]:
    """{channel id: [(log time, payload)]} in file order, read by the mcap library."""
    out: dict[int, list[tuple[int, bytes]]] = {}
    with path.open("rb") as fh:
        for record in StreamReader(fh).records:
            if isinstance(record, Message):
                out.setdefault(record.channel_id, []).append((record.log_time, record.data))
    return out


def walked_messages(path: Path) -> dict[int, list[tuple[int, bytes]]]:
    content = scan_mcap(path)
    assert content.warnings == []
    return {cid: list(zip(c.log_times.tolist(), c.payloads)) for cid, c in content.channels.items() if c.count}


@pytest.fixture(scope="module")
def simulated(tmp_path_factory) -> Path:
    return write_sim_mcap(simulate("pd", seed=2), tmp_path_factory.mktemp("walk") / "pd.mcap")


def rewrite(source: Path, path: Path, **options) -> Path:
    """The messages, schemas and metadata of ``source`` written with other writer options."""
    content = scan_mcap(source)
    with path.open("wb") as out:
        writer = Writer(out, **options)
        writer.start(profile="ros2")
        ids = {cid: writer.register_channel(c.channel.topic, c.channel.message_encoding,
                                            writer.register_schema(c.schema.name, c.schema.encoding, c.schema.data))
               for cid, c in content.channels.items()}
        rows = [(t, cid, payload) for cid, c in content.channels.items()
                for t, payload in zip(c.log_times.tolist(), c.payloads)]
        for t, cid, payload in sorted(rows, key=lambda row: row[0]):
            writer.add_message(ids[cid], log_time=t, publish_time=t, data=payload)
        for name, values in content.metadata.items():
            writer.add_metadata(name, values)
        writer.finish()
    return path


def test_every_real_mcap_reads_as_the_library_reads_it(real_logs):
    files = sorted((real_logs / "mcap").glob("*.mcap"))
    assert len(files) == 12
    for path in files:
        assert walked_messages(path) == library_messages(path), path.name


def test_simulated_mcap_reads_as_the_library_reads_it(simulated):
    walked = walked_messages(simulated)
    assert walked == library_messages(simulated)
    assert sum(map(len, walked.values())) == 62864


@pytest.mark.parametrize("layout", sorted(LAYOUTS))
def test_other_layouts_read_the_same(simulated, tmp_path, layout):
    path = rewrite(simulated, tmp_path / f"{layout.replace(' ', '_')}.mcap", **LAYOUTS[layout])
    assert walked_messages(path) == library_messages(path) == walked_messages(simulated)
    original, other = flightlab.load(simulated), flightlab.load(path)
    pd.testing.assert_frame_equal(other.table(), original.table())
    assert other.meta.warnings == original.meta.warnings == []


def test_compiled_walk_equals_the_python_walk(simulated, tmp_path):
    data = rewrite(simulated, tmp_path / "flat.mcap", use_chunking=False).read_bytes()
    python, compiled = walk.Walker(), walk.Walker()
    python.python_budget, compiled.python_budget = 10**9, 0
    a, b = python.walk(data, 8, len(data), 2), compiled.walk(data, 8, len(data), 2)
    assert len(a.opcodes) > walk.BLOCK  # several compiled blocks
    for name in ("opcodes", "offsets", "lengths"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert a.stop == b.stop == len(data) - 8 and a.opcodes[-1] == 2


def test_payloads_with_trailing_bytes_decode_through_the_fixed_layout(simulated, tmp_path):
    """Serializers may pad a payload; the fixed layout reads the first bytes of each one."""
    content = scan_mcap(simulated)
    path = tmp_path / "padded.mcap"
    with path.open("wb") as out:
        writer = Writer(out)
        writer.start(profile="ros2")
        for cid, c in content.channels.items():
            channel = writer.register_channel(c.channel.topic, "cdr",
                                              writer.register_schema(c.schema.name, "ros2msg", c.schema.data))
            for k, (t, payload) in enumerate(zip(c.log_times.tolist(), c.payloads)):
                writer.add_message(channel, log_time=t, publish_time=t, data=payload + bytes(4 * (k % 3)))
        for name, values in content.metadata.items():
            writer.add_metadata(name, values)
        writer.finish()
    padded = scan_mcap(path)
    position = next(c for c in padded.channels.values() if c.channel.topic.endswith("local_position"))
    assert len(set(position.sizes.tolist())) == 3
    fast, generic = decode_px4_channel(position, fast=True), decode_px4_channel(position, fast=False)
    for key in fast:
        np.testing.assert_array_equal(fast[key], generic[key].astype(fast[key].dtype), err_msg=key)
    pd.testing.assert_frame_equal(flightlab.load(path).table(), flightlab.load(simulated).table())
