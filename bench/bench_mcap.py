"""MCAP whole read of a simulated px4_msgs flight: flightlab.load against mcap-ros2-support.

Run:  python bench/bench_mcap.py
Goals (same run, in-process after imports):
- ``flightlab.load`` (record walk, CDR decode, Flight) >= 300k messages/s and >= 10x the
  mcap_ros2 decoder reading every message of the same file;
- the numpy CDR decode of one channel >= 150k messages/s and >= 3x the generic decoder.
Also prints the record scan alone against the mcap library's StreamReader.
"""
from __future__ import annotations

import tempfile
from pathlib import Path

from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from mcap_ros2.decoder import DecoderFactory
from timing import best_of

import flightlab
from flightlab.io.mcap.reader import decode_px4_channel
from flightlab.io.mcap.scan import scan_mcap
from flightlab.io.simlog import write_sim_mcap
from flightlab.sim.runner import simulate


def mcap_ros2_read(path: Path) -> int:
    """Decode every message with mcap-ros2-support; returns the message count."""
    with path.open("rb") as fh:
        return sum(1 for _ in make_reader(fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages())


def stream_reader_scan(path: Path) -> int:
    """Every record through the mcap library's StreamReader (one Python object per record)."""
    with path.open("rb") as fh:
        return sum(1 for _ in StreamReader(fh).records)


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = write_sim_mcap(simulate("bs-smc", seed=4), Path(tmp) / "run.mcap")
        content = scan_mcap(path)
        messages = sum(c.count for c in content.channels.values())
        flightlab.load(path)  # warm-up: lazy imports
        whole = best_of(lambda: flightlab.load(path), rounds=5)
        library = best_of(lambda: mcap_ros2_read(path), rounds=1)
        scan = best_of(lambda: scan_mcap(path), rounds=5)
        stream = best_of(lambda: stream_reader_scan(path), rounds=2)
        channel = next(c for c in content.channels.values() if c.channel.topic.endswith("local_position"))
        fast = best_of(lambda: decode_px4_channel(channel, fast=True), rounds=5)
        generic = best_of(lambda: decode_px4_channel(channel, fast=False), rounds=1)
        megabytes = path.stat().st_size / 1e6
    print(f"file: {messages} px4_msgs messages, {megabytes:.1f} MB")
    print(f"flightlab.load  {messages / whole / 1e3:7.0f}k msg/s ({whole * 1e3:6.0f} ms); "
          f"mcap_ros2 {messages / library / 1e3:5.1f}k msg/s ({library * 1e3:6.0f} ms); "
          f"ratio {library / whole:5.1f}x  (goals >= 300k/s, >= 10x)")
    print(f"record scan     {messages / scan / 1e3:7.0f}k msg/s ({scan * 1e3:6.0f} ms); "
          f"StreamReader {messages / stream / 1e3:5.0f}k msg/s; ratio {stream / scan:5.1f}x")
    n = channel.count
    print(f"decode {n} vehicle_local_position messages: numpy {n / fast / 1e3:8.0f}k msg/s, "
          f"generic {n / generic / 1e3:6.1f}k msg/s, ratio {generic / fast:5.0f}x  (goals >= 150k/s, >= 3x)")


if __name__ == "__main__":
    main()
