"""ULog load speed: a whole ``flightlab.load`` (Flight included) against pyulog's parse.

Run:  python bench/bench_load.py [FOLDER] [--long-mb N]   (default ../shared/real_logs/ulog, 60)

In one process, after imports and compilation (best of 5 rounds each):
1. every real log of 1 MB or more: pyulog's parse of the topics flightlab reads, and
   ``flightlab.load`` (goal: pyulog / flightlab >= 5);
2. a long log (>= 50 MB, built in a temporary folder by repeating a real log's topics):
   throughput [MB/s] (goal >= 250), the time spent hashing the file (sha256, for
   ``meta.sha256`` and the parse cache's key), and the peak resident memory of a fresh
   process that loads it (goal <= 2 x file size + 150 MiB).
"""
from __future__ import annotations

import argparse
import hashlib
import subprocess
import sys
import tempfile
from pathlib import Path

from long_log import build_long_log
from pyulog import ULog
from timing import best_of

import flightlab
from flightlab.io.px4 import all_topics

MIB = 1 << 20

PEAK_SCRIPT = """
import sys
import flightlab

def high_water():  # VmHWM [bytes]; unlike ru_maxrss it starts afresh at exec
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) * 1024

flightlab.load(sys.argv[2])  # imports and the compiled kernels loaded from numba's cache
base = high_water()
flight = flightlab.load(sys.argv[1])
assert flight.meta.reader == "fast"
print(base, high_water())
"""


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("folder", nargs="?", type=Path,
                        default=Path(__file__).resolve().parents[2] / "shared/real_logs/ulog")
    parser.add_argument("--long-mb", type=int, default=60)
    args = parser.parse_args()
    topics = all_topics()
    files = [p for p in sorted(args.folder.glob("*.ulg")) if p.stat().st_size >= MIB]
    flightlab.load(files[0])  # compile or load the cached kernels
    worst = float("inf")
    for path in files:
        py = best_of(lambda: ULog(str(path), topics))
        fl = best_of(lambda: flightlab.load(path))
        worst = min(worst, py / fl)
        print(f"{path.name:28s} {path.stat().st_size / 1e6:5.1f} MB  pyulog {py * 1e3:7.1f} ms  "
              f"flightlab {fl * 1e3:6.1f} ms  pyulog/flightlab {py / fl:5.1f}x")
    print(f"smallest speed-up {worst:.1f}x (goal >= 5)")

    with tempfile.TemporaryDirectory() as tmp:
        source = max(files, key=lambda p: p.stat().st_size)
        long_log = build_long_log(source, Path(tmp) / "long.ulg", args.long_mb * MIB)
        size = long_log.stat().st_size
        data = long_log.read_bytes()
        fl = best_of(lambda: flightlab.load(long_log), 3)
        sha = best_of(lambda: hashlib.sha256(data).digest(), 3)
        py = best_of(lambda: ULog(str(long_log), topics), 1)
        print(f"long log {size / 1e6:.0f} MB ({source.name} repeated): flightlab {fl:.3f} s = "
              f"{size / 1e6 / fl:.0f} MB/s (goal >= 250), pyulog {py:.2f} s ({py / fl:.1f}x); "
              f"sha256 alone {sha:.3f} s ({100 * sha / fl:.0f}% of the load, overlapped with parsing)")
        base, peak = map(int, subprocess.run(
            [sys.executable, "-c", PEAK_SCRIPT, str(long_log), str(files[0])], check=True,
            capture_output=True, text=True).stdout.split())
        budget = 2 * size + 150 * MIB
        print(f"peak memory {peak / MIB:.0f} MiB for a {size / MIB:.0f} MiB file (goal <= "
              f"{budget / MIB:.0f} MiB: {'met' if peak <= budget else 'MISSED'}); of that, "
              f"{base / MIB:.0f} MiB before the load (interpreter, numpy, numba, a small log), "
              f"so the load itself adds {(peak - base) / size:.2f} x the file size")


if __name__ == "__main__":
    main()
