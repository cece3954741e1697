"""The flight page (``flightlab report LOG``) of real logs: size and time, against two earlier
versions extracted with ``git archive`` and timed in the same run: the page before its Flight
Review sections (f3a69b8), and the last one whose static figures matplotlib drew (54b8f5c).

Per log and mode: the page's size, the whole process with a warm parse cache (best of 3), and the
build inside one process (best of 3, imports excluded).

Run:  python bench/bench_flight_page.py [LOG ...]   (default: three real logs of $FLIGHTLAB_REAL_LOGS)
Goals: every page <= 5 MB and <= 3 s whole process warm.

Figures (2 shared cores, one run; whole process warm, best of 3; in brackets 54b8f5c, whose static
figures matplotlib drew):

    log                   mode         size MB        whole process s   build s
    quadrotor_local.ulg   interactive  1.98 (1.98)    1.76 (1.72)       0.30 (0.31)
    quadrotor_local.ulg   static       1.27 (2.80)    1.97 (6.42)       0.41 (4.28)
    sample.ulg            interactive  1.67 (1.67)    1.51 (1.66)       0.12 (0.12)
    sample.ulg            static       0.68 (1.35)    1.61 (4.38)       0.17 (2.40)
    sample_log_small.ulg  interactive  1.57 (1.57)    1.65 (1.40)       0.23 (0.13)
    sample_log_small.ulg  static       0.53 (1.71)    1.81 (5.87)       0.18 (4.20)

Both modes meet both goals; the static build is 0.04-0.10x what it was with matplotlib.
"""
from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from timing import extract_package

REPO = Path(__file__).resolve().parents[1]
BASELINES = {"f3a69b8": "before the Flight Review sections", "54b8f5c": "static figures by matplotlib"}
"""Earlier versions timed beside the working tree: commit and what it stands for."""
LOGS = ("quadrotor_local.ulg", "sample.ulg", "sample_log_small.ulg")
"""The v1.16 log with GPS interference, the largest file, and the longest flight (20 min)."""

IN_PROCESS = """
import sys, time
from flightlab.report.single import build_flight_report
log, out, cache, interactive = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4] == "1"
build_flight_report(log, out, cache_dir=cache, interactive=interactive, command_line="bench")
best = float("inf")
for _ in range(3):
    start = time.perf_counter()
    build_flight_report(log, out, cache_dir=cache, interactive=interactive, command_line="bench")
    best = min(best, time.perf_counter() - start)
print(best)
"""


def whole(tree: Path, args: list[str], cache: Path) -> float:
    """Wall time [s] of ``python -m flightlab ARGS`` (run outside the checkout, so ``tree`` is imported)."""
    env = dict(os.environ, PYTHONPATH=str(tree), FLIGHTLAB_CACHE=str(cache))
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "flightlab", *args], check=True, env=env, capture_output=True,
                   cwd=cache.parent)
    return time.perf_counter() - start


def in_process(tree: Path, log: Path, out: Path, cache: Path, interactive: bool) -> float:
    env = dict(os.environ, PYTHONPATH=str(tree))
    done = subprocess.run([sys.executable, "-c", IN_PROCESS, str(log), str(out), str(cache), "1" if interactive else "0"],
                          check=True, env=env, capture_output=True, text=True, cwd=cache.parent)
    return float(done.stdout.strip().splitlines()[-1])


def main() -> None:
    real = Path(os.environ.get("FLIGHTLAB_REAL_LOGS", REPO.parent / "shared" / "real_logs")) / "ulog"
    logs = [Path(a) for a in sys.argv[1:]] or [real / name for name in LOGS]
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        trees = {commit: extract_package(REPO, commit, tmp / commit) for commit in BASELINES}
        trees["now"] = REPO
        for log in logs:
            for mode, extra in (("interactive", []), ("static", ["--static"])):
                figures = {}
                for name, tree in trees.items():
                    cache = tmp / f"cache-{name}"
                    cache.mkdir(exist_ok=True)
                    out = tmp / f"{log.stem}-{name}-{mode}.html"
                    args = ["report", str(log), "-o", str(out), *extra]
                    whole(tree, args, cache)   # warm the parse and replay caches
                    seconds = min(whole(tree, args, cache) for _ in range(3))
                    build = in_process(tree, log, out, cache, mode == "interactive")
                    figures[name] = (seconds, build, out.stat().st_size / 2**20)
                n_s, n_build, n_mb = figures["now"]
                print(f"{log.name} {mode}: {n_mb:.2f} MB (goal <= 5 MB); whole process {n_s:.2f} s (goal <= 3 s); "
                      f"build {n_build:.2f} s")
                for commit, meaning in BASELINES.items():
                    b_s, b_build, b_mb = figures[commit]
                    print(f"    {commit} ({meaning}): {b_mb:.2f} MB; whole process {b_s:.2f} s "
                          f"(now {n_s / b_s:.2f}x); build {b_build:.2f} s (now {n_build / b_build:.2f}x)")


if __name__ == "__main__":
    main()
