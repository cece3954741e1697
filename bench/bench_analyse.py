"""``analyse`` of the 20 sample logs and one replay, against a pyulog-only parse of the same files,
and ``analyse --jobs 2`` against ``--jobs 1``.

Run:  python bench/bench_analyse.py [--skip-200]
Goals: analyse cold (no cache, parallel) at most 0.4x the bare parse; with the cache warm at most
0.3x. Best of 5 rounds each, in one process. Cold, with 2 workers against 1: never slower on the
20 sample logs, at least 1.6x faster on 200 logs (copies with distinct bytes, rounds interleaved).
"""
from __future__ import annotations

import argparse
import gzip
import io
import tempfile
from pathlib import Path

from bench_scale import make_fleet
from pyulog import ULog
from timing import best_of

import flightlab
from flightlab.analysis.analyse import analyse
from flightlab.analysis.replay import replay
from flightlab.io.px4 import all_topics

SAMPLES = Path(__file__).resolve().parents[1] / "sample_logs"


def bare_parse():
    for path in sorted(SAMPLES.glob("*.ulg.gz")):
        ULog(io.BytesIO(gzip.decompress(path.read_bytes())), all_topics())


def jobs_ratio(folder: Path, rounds: int) -> tuple[float, float]:
    """Best cold ``analyse`` time [s] of ``folder`` with 1 and with 2 workers, rounds interleaved."""
    one, two = [], []
    for _ in range(rounds):
        one.append(best_of(lambda: analyse(folder, jobs=1), 1))
        two.append(best_of(lambda: analyse(folder, jobs=2), 1))
    return min(one), min(two)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--skip-200", action="store_true", help="skip the 200-log jobs comparison")
    args = parser.parse_args()
    flight = flightlab.load(SAMPLES / "bs-smc_paper-calibrated_run00.ulg.gz")
    replay(flight, "bs-smc")  # warm-up (compiled cache)
    parse = best_of(bare_parse)
    cold = best_of(lambda: analyse(SAMPLES))
    with tempfile.TemporaryDirectory() as cache:
        analyse(SAMPLES, cache_dir=Path(cache))  # fills the cache
        warm = best_of(lambda: analyse(SAMPLES, cache_dir=Path(cache)))
    one = best_of(lambda: replay(flight, "bs-smc"), rounds=5)
    print(f"pyulog parse of 20 logs: {parse:5.2f} s")
    print(f"analyse cold (no cache): {cold:5.2f} s, ratio {cold / parse:4.2f}  (goal <= 0.4)")
    print(f"analyse, cache warm:     {warm:5.2f} s, ratio {warm / parse:4.2f}  (goal <= 0.3)")
    print(f"one replay:              {one * 1e3:5.1f} ms, ratio {one / (parse / 20):4.2f} of one log's parse")
    fleets = [(20, SAMPLES, 5)] + ([] if args.skip_200 else [(200, None, 3)])
    with tempfile.TemporaryDirectory() as tmp:
        for count, folder, rounds in fleets:
            folder = folder or make_fleet(Path(tmp) / f"fleet{count}", count)
            t1, t2 = jobs_ratio(folder, rounds)
            goal = "never slower" if count == 20 else ">= 1.6x"
            print(f"analyse {count:3d} logs cold: --jobs 1 {t1:5.2f} s, --jobs 2 {t2:5.2f} s, "
                  f"speed-up {t1 / t2:4.2f}x (goal {goal})")


if __name__ == "__main__":
    main()
