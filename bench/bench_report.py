"""``flightlab report`` on the 20 sample logs: whole-process time and the share spent on figures.

Run:  python bench/bench_report.py
Goal: the whole process under 15 s on the 2-core machine, figure rendering at most half of it.
Both figures are measured with an empty parse cache (the cold case).
"""
from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def main() -> None:
    from flightlab.report.build import build_report

    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, FLIGHTLAB_CACHE=str(Path(tmp) / "cache-a"))
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "flightlab", "report", str(REPO / "sample_logs"),
                        "-o", str(Path(tmp) / "a.html")], check=True, env=env, capture_output=True)
        whole = time.perf_counter() - start

        stamps = {}

        def progress(stage, done, total):
            stamps.setdefault(stage, time.perf_counter())
            stamps[stage + "_end"] = time.perf_counter()

        start = time.perf_counter()
        build_report(REPO / "sample_logs", Path(tmp) / "b.html", cache_dir=Path(tmp) / "cache-b",
                     progress=progress, command_line="bench")
        total = time.perf_counter() - start
        figures = stamps["figures_end"] - stamps["replayed"]
    print(f"flightlab report, whole process: {whole:5.2f} s  (goal < 15 s)")
    print(f"in-process build {total:5.2f} s, of which figure rendering {figures:5.2f} s "
          f"= {100 * figures / total:4.1f} %  (goal <= 50 %)")


if __name__ == "__main__":
    main()
