"""Start-up cost of the command line, whole processes measured side by side in one run.

Run:  python bench/bench_startup.py [LOG]   (default ../shared/real_logs/ulog/sample.ulg, 4 MB)

Ratios (best of 7 rounds, rounds interleaved; wall time and CPU time of the child):
1. ``flightlab --help`` against ``python -c "import typer, rich"`` (goal <= 2);
2. ``flightlab info LOG`` against ``python -c "import numpy, typer, rich"``, what the reader
   needs for a log it walks in Python (goal <= 1.5); and, for reference, against the same with
   numba, which the reader imports only after walking 2.5 million messages (about 150 MB).

Children may write bytecode caches (``PYTHONDONTWRITEBYTECODE`` is dropped from their
environment), as an installed flightlab does: otherwise every child would recompile
flightlab's sources while the baselines' libraries load from their caches.
"""
from __future__ import annotations

import os
import resource
import subprocess
import sys
import time
from pathlib import Path

ROUNDS = 7
CHILD_ENV = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}


def run(cmd: list[str]) -> tuple[float, float]:
    """Wall and CPU time [s] of one child process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, env=CHILD_ENV)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def main() -> None:
    log = Path(sys.argv[1]) if len(sys.argv) > 1 else \
        Path(__file__).resolve().parents[2] / "shared/real_logs/ulog/sample.ulg"
    py = sys.executable
    cases = {
        "import typer, rich": [py, "-c", "import typer, rich"],
        "flightlab --help": [py, "-m", "flightlab", "--help"],
        "import numpy, typer, rich": [py, "-c", "import numpy, typer, rich"],
        "import numpy, numba, typer, rich": [py, "-c", "import numpy, numba, typer, rich"],
        "flightlab info": [py, "-m", "flightlab", "info", str(log)],
    }
    run(cases["flightlab info"])  # numba's cache is warm, the file in the page cache
    best = {name: (float("inf"), float("inf")) for name in cases}
    for _ in range(ROUNDS):
        for name, cmd in cases.items():
            wall, cpu = run(cmd)
            best[name] = (min(best[name][0], wall), min(best[name][1], cpu))
    for name, (wall, cpu) in best.items():
        print(f"{name:36s} wall {wall:6.3f} s  cpu {cpu:6.3f} s")
    for target, base, goal in (("flightlab --help", "import typer, rich", 2.0),
                               ("flightlab info", "import numpy, typer, rich", 1.5),
                               ("flightlab info", "import numpy, numba, typer, rich", 1.5)):
        wall = best[target][0] / best[base][0]
        cpu = best[target][1] / best[base][1]
        print(f"{target} / {base}: wall {wall:.2f}x, cpu {cpu:.2f}x (goal <= {goal})")


if __name__ == "__main__":
    main()
