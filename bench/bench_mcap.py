"""MCAP decode rate on a 100k-message px4_msgs file: numpy path vs the generic decoder.

Run:  python bench/bench_mcap.py
Goal: the numpy path at least 150k messages/s and at least 3x the generic decoder, same run.
Also prints the whole read (record scan + decode + Flight) for the same file.
"""
from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
from timing import best_of

import flightlab
from flightlab.io.mcap.reader import decode_px4_channel, scan_mcap
from flightlab.io.mcap.writer import write_mcap
from flightlab.io.ulog.writer import Topic

N = 100_000


def make_file(path: Path) -> None:
    rng = np.random.default_rng(0)
    pos = np.zeros(N, dtype=[("timestamp", "u8"), ("x", "f4"), ("y", "f4"), ("z", "f4"),
                             ("vx", "f4"), ("vy", "f4"), ("vz", "f4"), ("xy_valid", "?")])
    pos["timestamp"] = 1_000_000 + 10_000 * np.arange(N, dtype=np.uint64)
    for k in ("x", "y", "z", "vx", "vy", "vz"):
        pos[k] = rng.normal(size=N)
    att = np.zeros(1, dtype=[("timestamp", "u8"), ("q", "f4", (4,))])
    att["timestamp"], att["q"][:, 0] = 1_000_000, 1.0
    write_mcap(path, [Topic("vehicle_local_position", pos), Topic("vehicle_attitude", att)], {}, {"MAV_TYPE": 2})


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "100k.mcap"
        make_file(path)
        content = scan_mcap(path)
        channel = next(c for c in content.channels.values() if c.channel.topic.endswith("local_position"))
        assert len(channel.payloads) == N
        fast = best_of(lambda: decode_px4_channel(channel, fast=True), rounds=5)
        generic = best_of(lambda: decode_px4_channel(channel, fast=False), rounds=1)
        whole = best_of(lambda: flightlab.load(path), rounds=3)
    print(f"decode {N} vehicle_local_position messages: numpy {N / fast / 1e3:8.0f}k msg/s, "
          f"generic {N / generic / 1e3:6.1f}k msg/s, ratio {generic / fast:5.0f}x  (goals >= 150k/s, >= 3x)")
    print(f"whole read (records, decode, Flight): {whole:5.2f} s = {(N + 1) / whole / 1e3:5.0f}k msg/s")


if __name__ == "__main__":
    main()
