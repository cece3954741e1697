"""Load every real ULog with flightlab, against pyulog's bare parse of the same topics.

Run:  python bench/bench_load.py [FOLDER]   (default ../shared/real_logs/ulog)
Prints per-file and total times and the ratio flightlab / pyulog (goal: <= 1.5).
Each figure is the best of 5 rounds, both measured in the same process.
"""
from __future__ import annotations

import sys
from pathlib import Path

from pyulog import ULog
from timing import best_of

import flightlab
from flightlab.io.px4 import all_topics


def main() -> None:
    folder = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parents[2] / "shared/real_logs/ulog"
    files = sorted(folder.glob("*.ulg"))
    topics = all_topics()
    total_fl = total_py = 0.0
    for path in files:
        py = best_of(lambda: ULog(str(path), topics))
        fl = best_of(lambda: flightlab.load(path))
        total_py += py
        total_fl += fl
        print(f"{path.name:32s} pyulog {py * 1e3:7.1f} ms  flightlab {fl * 1e3:7.1f} ms  ratio {fl / py:5.2f}")
    print(f"{'all ' + str(len(files)) + ' files':32s} pyulog {total_py * 1e3:7.1f} ms  "
          f"flightlab {total_fl * 1e3:7.1f} ms  ratio {total_fl / total_py:5.2f}  (goal <= 1.5)")


if __name__ == "__main__":
    main()
