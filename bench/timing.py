"""Timing helper shared by the benchmarks."""
from __future__ import annotations

import subprocess
import time
from collections.abc import Callable
from pathlib import Path


def best_of(fn: Callable[[], object], rounds: int = 5) -> float:
    """Smallest wall time [s] of ``rounds`` calls of ``fn`` (the least disturbed by a noisy machine)."""
    times = []
    for _ in range(rounds):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def extract_package(repo: Path, commit: str, into: Path) -> Path:
    """The ``flightlab`` package of ``repo`` at ``commit``, extracted into the folder ``into``
    (a baseline to time in the same run); returns ``into``."""
    archive = subprocess.run(["git", "-C", str(repo), "archive", commit, "flightlab"], check=True,
                             capture_output=True).stdout
    into.mkdir(parents=True, exist_ok=True)
    subprocess.run(["tar", "-x", "-C", str(into)], input=archive, check=True)
    return into
