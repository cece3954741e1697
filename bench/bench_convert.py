"""Convert every real ULog to MCAP and back, against pyulog's bare parse of the whole file.

Run:  python bench/bench_convert.py [FOLDER]   (default ../shared/real_logs/ulog)
Prints per-file times of ``flightlab convert`` both ways and their ratio to a pyulog parse of
every topic (the least any conversion must do). Each figure is the best of 3 rounds, all
measured in the same process.
"""
from __future__ import annotations

import sys
import tempfile
from pathlib import Path

from pyulog import ULog
from timing import best_of

from flightlab.convert import convert


def main() -> None:
    folder = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parents[2] / "shared/real_logs/ulog"
    files = sorted(folder.glob("*.ulg"))
    totals = [0.0, 0.0, 0.0]
    with tempfile.TemporaryDirectory() as tmp:
        for path in files:
            mcap, back = Path(tmp) / f"{path.stem}.mcap", Path(tmp) / path.name
            parse = best_of(lambda: ULog(str(path)), 3)
            there = best_of(lambda: convert(path, mcap), 3)
            home = best_of(lambda: convert(mcap, back), 3)
            for k, value in enumerate((parse, there, home)):
                totals[k] += value
            print(f"{path.name:30s} pyulog {parse * 1e3:7.1f} ms  to MCAP {there * 1e3:7.1f} ms ({there / parse:4.1f}x)"
                  f"  back {home * 1e3:7.1f} ms ({home / parse:4.1f}x)  MCAP {mcap.stat().st_size / path.stat().st_size:4.2f}"
                  " x ULog size")
    parse, there, home = totals
    print(f"{'all ' + str(len(files)) + ' files':30s} pyulog {parse * 1e3:7.1f} ms  to MCAP {there * 1e3:7.1f} ms "
          f"({there / parse:4.1f}x)  back {home * 1e3:7.1f} ms ({home / parse:4.1f}x)")


if __name__ == "__main__":
    main()
