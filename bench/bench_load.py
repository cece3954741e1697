"""ULog load speed: a whole ``flightlab.load`` (Flight included) against pyulog's parse.

Run:  python bench/bench_load.py [FOLDER] [--long-mb N]   (default ../shared/real_logs/ulog, 60)

In one process, after imports and compilation (numba imported first, as in every process that
has run compiled code, so the reader walks message headers in compiled code), best of 5 rounds
(for the real logs, interleaved: each round one pyulog parse and three loads):
1. every real log of 1 MB or more: pyulog's parse of the topics flightlab reads, and
   ``flightlab.load`` (goal: pyulog / flightlab >= 5); beside it, the load in a fresh process
   that has not loaded numba, where the reader walks the headers in Python;
2. a long log (>= 50 MB, built in a temporary folder by repeating a real log's topics):
   throughput [MB/s] (goal >= 250), the time spent hashing the file (sha256, for
   ``meta.sha256`` and the parse cache's key), and the peak resident memory of a fresh
   process that loads it (goal <= 2 x file size + 150 MiB), without and with numba loaded.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numba  # noqa: F401  (the compiled header walk: see the docstring)
from long_log import build_long_log
from pyulog import ULog
from timing import best_of

import flightlab
from flightlab.io.px4 import all_topics

MIB = 1 << 20

PEAK_SCRIPT = """
import sys
if sys.argv[3] == "numba":
    import numba
import flightlab

def high_water():  # VmHWM [bytes]; unlike ru_maxrss it starts afresh at exec
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) * 1024

flightlab.load(sys.argv[2])  # imports, and the compiled walk if numba is loaded
base = high_water()
flight = flightlab.load(sys.argv[1])
assert flight.meta.reader == "fast"
print(base, high_water())
"""

PYTHON_WALK_SCRIPT = """
import json, sys
sys.path.insert(0, sys.argv[1])
from timing import best_of
import flightlab
import flightlab.io.ulog.walk as walk
walk._python_budget = 1 << 62  # stay in Python for every round
files = sys.argv[2:]
flightlab.load(files[0])
print(json.dumps([best_of(lambda: flightlab.load(path)) for path in files]))
assert "numba" not in sys.modules
"""


def peak_memory(long_log: Path, small: Path, mode: str) -> tuple[int, int]:
    """Resident memory [bytes] of a fresh process before and at the peak of loading ``long_log``."""
    out = subprocess.run([sys.executable, "-c", PEAK_SCRIPT, str(long_log), str(small), mode], check=True,
                         capture_output=True, text=True).stdout
    base, peak = map(int, out.split())
    return base, peak


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("folder", nargs="?", type=Path,
                        default=Path(__file__).resolve().parents[2] / "shared/real_logs/ulog")
    parser.add_argument("--long-mb", type=int, default=60)
    args = parser.parse_args()
    topics = all_topics()
    files = [p for p in sorted(args.folder.glob("*.ulg")) if p.stat().st_size >= MIB]
    flightlab.load(files[0])  # compile or load the cached kernels
    in_python = json.loads(subprocess.run(
        [sys.executable, "-c", PYTHON_WALK_SCRIPT, str(Path(__file__).parent), *map(str, files)],
        check=True, capture_output=True, text=True).stdout)
    worst = float("inf")
    for path, fresh in zip(files, in_python):
        rounds = [(best_of(lambda: ULog(str(path), topics), 1), best_of(lambda: flightlab.load(path), 3))
                  for _ in range(5)]
        py, fl = min(r[0] for r in rounds), min(r[1] for r in rounds)
        worst = min(worst, py / fl)
        print(f"{path.name:28s} {path.stat().st_size / 1e6:5.1f} MB  pyulog {py * 1e3:7.1f} ms  "
              f"flightlab {fl * 1e3:6.1f} ms  pyulog/flightlab {py / fl:5.1f}x  "
              f"(walk in Python, without numba: {fresh * 1e3:6.1f} ms, {py / fresh:5.1f}x)")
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
        budget = 2 * size + 150 * MIB
        for mode, before in (("python", "interpreter, numpy"), ("numba", "interpreter, numpy, numba")):
            base, peak = peak_memory(long_log, files[0], mode)
            print(f"peak memory, {mode} walk: {peak / MIB:.0f} MiB for a {size / MIB:.0f} MiB file "
                  f"(goal <= {budget / MIB:.0f} MiB: {'met' if peak <= budget else 'MISSED'}); of that, "
                  f"{base / MIB:.0f} MiB before the load ({before}, a small log), so the load itself "
                  f"adds {(peak - base) / size:.2f} x the file size")

if __name__ == "__main__":
    main()
