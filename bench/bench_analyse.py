"""``analyse`` of the 20 sample logs and one replay, against a pyulog-only parse of the same files.

Run:  python bench/bench_analyse.py
Goals: analyse cold (no cache, parallel) at most 2x the bare parse; with the cache warm at most
0.3x. Best of 3 rounds each, in one process.
"""
from __future__ import annotations

import gzip
import io
import tempfile
from pathlib import Path

from pyulog import ULog
from timing import best_of

import flightlab
from flightlab.analysis.compare import analyse
from flightlab.analysis.replay import replay
from flightlab.io.px4 import all_topics

SAMPLES = Path(__file__).resolve().parents[1] / "sample_logs"




def bare_parse():
    for path in sorted(SAMPLES.glob("*.ulg.gz")):
        ULog(io.BytesIO(gzip.decompress(path.read_bytes())), all_topics())


def main() -> None:
    flight = flightlab.load(SAMPLES / "bs-smc_paper-outdoor_run00.ulg.gz")
    replay(flight, "bs-smc")  # warm-up (compiled cache)
    parse = best_of(bare_parse)
    cold = best_of(lambda: analyse(SAMPLES))
    with tempfile.TemporaryDirectory() as cache:
        analyse(SAMPLES, cache_dir=Path(cache))  # fills the cache
        warm = best_of(lambda: analyse(SAMPLES, cache_dir=Path(cache)))
    one = best_of(lambda: replay(flight, "bs-smc"), rounds=5)
    print(f"pyulog parse of 20 logs: {parse:5.2f} s")
    print(f"analyse cold (no cache): {cold:5.2f} s, ratio {cold / parse:4.2f}  (goal <= 2)")
    print(f"analyse, cache warm:     {warm:5.2f} s, ratio {warm / parse:4.2f}  (goal <= 0.3)")
    print(f"one replay:              {one * 1e3:5.1f} ms, ratio {one / (parse / 20):4.2f} of one log's parse")


if __name__ == "__main__":
    main()
