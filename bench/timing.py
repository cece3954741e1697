"""Timing helper shared by the benchmarks."""
from __future__ import annotations

import time
from collections.abc import Callable


def best_of(fn: Callable[[], object], rounds: int = 5) -> float:
    """Smallest wall time [s] of ``rounds`` calls of ``fn`` (the least disturbed by a noisy machine)."""
    times = []
    for _ in range(rounds):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)
