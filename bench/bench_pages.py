"""``flightlab report DIR --pages``: the site of 200 simulated logs, cold and from a warm parse cache,
and a rerun after adding one log.

Run:  python bench/bench_pages.py [--runs 100] [--jobs 2]
Goals: median <= 0.5 s per flight page from a warm cache; a rerun after adding one log rebuilds
only that page and the index (its other flight pages keep their mtimes); a page <= 1 MB
(the flight pages and the comparison page).
Baseline in the same run: the same logs' standalone flight reports (``report LOG``, scripts inline).
"""
from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from flightlab.report.single import build_flight_report  # noqa: E402
from flightlab.report.site import FLIGHTS, STATE, build_site  # noqa: E402
from flightlab.sources import resolve_source  # noqa: E402


def simulate(out: Path, runs: int, seed: int, controllers=("bs-smc", "pd")) -> None:
    """``flightlab simulate`` into ``out``."""
    args = [sys.executable, "-m", "flightlab", "simulate", "--runs", str(runs), "--seed", str(seed), "--out",
            str(out)] + [a for c in controllers for a in ("-c", c)]
    subprocess.run(args, check=True, capture_output=True, env=dict(os.environ, PYTHONPATH=str(REPO)))


class Stamps:
    """Seconds between successive completed flight pages (jobs=1: each page's build time), and stage times."""

    def __init__(self) -> None:
        self.last = time.perf_counter()
        self.pages: list[float] = []
        self.stages: dict[str, float] = {}

    def __call__(self, stage: str, done: int, total: int) -> None:
        now = time.perf_counter()
        if stage == "flight pages" and done:
            self.pages.append(now - self.last)
        if stage == "comparison":
            self.stages["comparison_start" if done == 0 else "comparison_end"] = now
        self.last = now


def build(logs: Path, site: Path, cache: Path, jobs: int) -> tuple[float, Stamps, object]:
    stamps = Stamps()
    start = time.perf_counter()
    result = build_site(resolve_source(str(logs)), site, cache_dir=cache, jobs=jobs, progress=stamps,
                        command_line="bench")
    return time.perf_counter() - start, stamps, result


def comparison_s(stamps: Stamps) -> float:
    return stamps.stages.get("comparison_end", 0.0) - stamps.stages.get("comparison_start", 0.0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=100, help="runs per controller (2 controllers)")
    parser.add_argument("--jobs", type=int, default=2, help="workers of the cold build")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        logs, cache, site = tmp / "logs", tmp / "cache", tmp / "site"
        start = time.perf_counter()
        simulate(logs, args.runs, 1000)
        count = len(list(logs.iterdir()))
        print(f"simulated {count} logs in {time.perf_counter() - start:.1f} s")

        cold, stamps, result = build(logs, site, cache, args.jobs)
        print(f"cold build (parse cache empty, --jobs {args.jobs}): {cold:.1f} s, {len(result.built)} pages, "
              f"comparison {comparison_s(stamps):.1f} s")

        shutil.rmtree(site / FLIGHTS)
        (site / STATE).unlink()
        warm, stamps, result = build(logs, site, cache, 1)
        median = statistics.median(stamps.pages)
        print(f"warm build (--jobs 1): {warm:.1f} s; per flight page median {median:.3f} s, "
              f"p90 {statistics.quantiles(stamps.pages, n=10)[-1]:.3f} s, max {max(stamps.pages):.3f} s "
              f"(goal <= 0.5 s median: {'met' if median <= 0.5 else 'NOT met'}); "
              f"comparison {comparison_s(stamps):.1f} s")
        sizes = [p.stat().st_size for p in (site / FLIGHTS).iterdir()]
        print(f"flight page size: median {statistics.median(sizes) / 2**20:.2f} MB, max {max(sizes) / 2**20:.2f} MB "
              f"(goal <= 1 MB: {'met' if max(sizes) <= 2**20 else 'NOT met'}); shared script file "
              f"{sum(p.stat().st_size for p in (site / 'assets').iterdir()) / 2**20:.2f} MB")
        comparison = (site / "comparison.html").stat().st_size
        print(f"comparison page: {comparison / 2**20:.2f} MB (goal <= 1 MB: {'met' if comparison <= 2**20 else 'NOT met'})")

        sample = sorted(logs.iterdir())[:20]
        base_times, base_sizes = [], []
        for log in sample:
            t0 = time.perf_counter()
            out = build_flight_report(log, tmp / "standalone.html", cache_dir=cache, command_line="bench")
            base_times.append(time.perf_counter() - t0)
            base_sizes.append(out.stat().st_size)
        base = statistics.median(base_times)
        print(f"baseline, standalone flight report of {len(sample)} logs: median {base:.3f} s, "
              f"{statistics.median(base_sizes) / 2**20:.2f} MB; site page / standalone: time "
              f"{median / base:.2f}x, size {statistics.median(sizes) / statistics.median(base_sizes):.2f}x")

        before = {p.name: p.stat().st_mtime_ns for p in (site / FLIGHTS).iterdir()}
        extra = tmp / "extra"
        simulate(extra, 1, 5000, ("pd",))
        (added,) = list(extra.iterdir())
        shutil.copy(added, logs / f"added_{added.name}")
        rerun, stamps, result = build(logs, site, cache, 1)
        after = {p.name: p.stat().st_mtime_ns for p in (site / FLIGHTS).iterdir()}
        touched = [n for n in after if before.get(n) != after[n]]
        print(f"rerun after adding one log: {rerun:.1f} s; pages built {result.built}, kept {len(result.kept)}, "
              f"flight pages written {len(touched)} (goal 1: {'met' if touched and len(touched) == 1 else 'NOT met'}); "
              f"of the rerun, the comparison page {comparison_s(stamps):.1f} s")


if __name__ == "__main__":
    main()
