"""``flightlab report``: figure rendering and whole-process time against the previous report code
(commit be00c6d, extracted with ``git archive`` into a temporary folder and run in the same process tree),
memory on 200 logs, report sizes, and the single-flight report.

Run:  python bench/bench_report.py [--skip-200]
Goals (issue figures): figure rendering >= 4x faster; whole process with a warm parse cache
<= 0.5x the old; 200 logs under 700 MiB peak; 20-log report <= 8 MB; single-flight report of the
largest real log <= 5 MB and <= 5 s whole process.
"""
from __future__ import annotations

import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from timing import extract_package

REPO = Path(__file__).resolve().parents[1]
OLD_COMMIT = "be00c6d"
SAMPLES = REPO / "sample_logs"

FIGURE_TIMER = """
import sys, time
from pathlib import Path
stamps = {}
def progress(stage, done, total):
    stamps.setdefault(stage, time.perf_counter())
    stamps[stage + "_end"] = time.perf_counter()
from flightlab.report.build import build_report
kwargs = {} if sys.argv[3] == "old" else {"interactive": sys.argv[3] == "interactive"}
build_report(sys.argv[1], sys.argv[2], cache_dir=Path(sys.argv[4]), progress=progress, command_line="bench", **kwargs)
print(stamps["figures_end"] - stamps["replayed"])
"""


def run(pythonpath: Path, args: list[str], cache: Path) -> float:
    """Wall time [s] of ``python -m flightlab ARGS`` with the given source tree and cache.

    Runs in the cache's parent folder: ``python -m`` and ``-c`` put the working directory first on
    the import path, so running from the checkout would import it instead of ``pythonpath``.
    """
    env = dict(os.environ, PYTHONPATH=str(pythonpath), FLIGHTLAB_CACHE=str(cache))
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "flightlab", *args], check=True, env=env, capture_output=True,
                   cwd=cache.parent)
    return time.perf_counter() - start


def figure_time(pythonpath: Path, mode: str, out: Path, cache: Path) -> float:
    """Figure rendering [s] inside one report build (after analysis and replay)."""
    env = dict(os.environ, PYTHONPATH=str(pythonpath))
    done = subprocess.run([sys.executable, "-c", FIGURE_TIMER, str(SAMPLES), str(out), mode, str(cache)],
                          check=True, env=env, capture_output=True, text=True, cwd=cache.parent)
    return float(done.stdout.strip().splitlines()[-1])


def peak_child_mib() -> float:
    return resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        old = extract_package(REPO, OLD_COMMIT, tmp / "old")
        caches = {"old": tmp / "cache-old", "new": tmp / "cache-new"}
        for cache in caches.values():
            cache.mkdir()
        trees = {"old": old, "new": REPO}
        for name in ("old", "new"):   # warm each parse cache once
            run(trees[name], ["report", str(SAMPLES), "-o", str(tmp / f"warm-{name}.html")], caches[name])

        figures = {"old": figure_time(old, "old", tmp / "f-old.html", caches["old"]),
                   "interactive": figure_time(REPO, "interactive", tmp / "f-new.html", caches["new"]),
                   "static": figure_time(REPO, "static", tmp / "f-static.html", caches["new"])}
        whole = {}
        for name, extra in (("old", []), ("new", []), ("new --static", ["--static"])):
            tree = "old" if name == "old" else "new"
            whole[name] = min(run(trees[tree], ["report", str(SAMPLES), "-o", str(tmp / "w.html"), *extra],
                                  caches[tree]) for _ in range(2))
        sizes = {mode: (tmp / f"f-{mode}.html").stat().st_size / 2**20 for mode in ("new", "static")}
        assert sizes["new"] != (tmp / "f-old.html").stat().st_size / 2**20, "the old tree was not the one imported"

        print(f"figure rendering, 20 logs: old {figures['old']:.2f} s; interactive {figures['interactive']:.2f} s "
              f"({figures['old'] / figures['interactive']:.0f}x faster); static {figures['static']:.2f} s "
              f"({figures['old'] / figures['static']:.1f}x faster)  (goal >= 4x)")
        for name in ("new", "new --static"):
            print(f"whole process, warm cache: old {whole['old']:.2f} s, {name} {whole[name]:.2f} s = "
                  f"{whole[name] / whole['old']:.2f}x  (goal <= 0.5x)")
        print(f"20-log report size: interactive {sizes['new']:.1f} MB, static {sizes['static']:.1f} MB  (goal <= 8 MB)")

        real = Path(os.environ.get("FLIGHTLAB_REAL_LOGS", REPO.parent / "shared" / "real_logs")) / "ulog"
        if real.is_dir():
            largest = max(real.glob("*.ulg"), key=lambda p: p.stat().st_size)
            out = tmp / "single.html"
            run(REPO, ["report", str(largest), "-o", str(out)], caches["new"])
            single = min(run(REPO, ["report", str(largest), "-o", str(out)], caches["new"]) for _ in range(2))
            print(f"single-flight report of {largest.name}: {single:.2f} s whole process (warm cache; goal <= 5 s), "
                  f"{out.stat().st_size / 2**20:.1f} MB  (goal <= 5 MB)")

        if "--skip-200" not in sys.argv:
            many = tmp / "many"
            many.mkdir()
            logs = sorted(SAMPLES.glob("*.ulg.gz"))
            for copy in range(10):
                for log in logs:
                    (many / f"copy{copy:02d}_{log.name}").symlink_to(log)
            before = peak_child_mib()
            run(REPO, ["report", str(many), "-o", str(tmp / "many.html")], caches["new"])
            print(f"report of {len(logs) * 10} logs: peak RSS {peak_child_mib():.0f} MiB of the largest process "
                  f"(goal < 700 MiB; before this run {before:.0f} MiB)")


if __name__ == "__main__":
    main()
