"""The ULog header walk: Python and compiled walks agree, and a process picks the cheaper one."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from flightlab.io.ulog import walk as ulog_walk
from flightlab.io.ulog.format import FILE_HEADER_BYTES
from flightlab.io.ulog.source import read_bytes

SAMPLES = Path(__file__).resolve().parents[1] / "sample_logs"


def _both(data: bytes, start: int, stop: int) -> None:
    buf = np.frombuffer(data, np.uint8)
    found, python_end = ulog_walk._walk_python(data, start, stop, len(data))
    offsets, compiled_end = ulog_walk._compiled_walk()(buf, start, stop)
    assert found.tolist() == offsets.tolist()
    assert python_end == compiled_end
    # every message found ends at or before the stop, and the next one would not fit
    if found:
        last = found[-1]
        assert last + 3 + (data[last] | data[last + 1] << 8) == python_end <= stop
    assert python_end + 3 > stop or python_end + 3 + (data[python_end] | data[python_end + 1] << 8) > stop


def _logs(real_logs: Path) -> list[Path]:
    return sorted((real_logs / "ulog").glob("*.ulg")) + sorted(SAMPLES.glob("*.ulg.gz"))[:4]


def test_python_and_compiled_walks_agree_on_every_log_and_random_cuts(real_logs):
    """The walks' offsets are their only output: where they agree, the Python walk's flights are
    the compiled walk's, which test_ulog_fast compares with pyulog's."""
    rng = np.random.default_rng(7)
    for path in _logs(real_logs):
        data = read_bytes(path)
        _both(data, FILE_HEADER_BYTES, len(data))
        for cut in rng.integers(FILE_HEADER_BYTES, len(data), 6).tolist() + [len(data) - 1, len(data) - 2]:
            _both(data[:cut], FILE_HEADER_BYTES, cut)  # a file cut inside a header or a payload
            _both(data, FILE_HEADER_BYTES, cut)  # a section that ends at an appended offset


@pytest.mark.parametrize("data", [b"", b"\x01", b"\x00\x00D", b"\x05\x00D\x01", b"\x00\x00D\x00\x00I"])
def test_tiny_and_empty_ranges(data):
    _both(data, 0, len(data))


def test_walk_reports_types_and_sizes():
    data = b"\x02\x00Dab\x00\x00S\x01\x00Lz\x07\x00"
    offsets, types, sizes, end = ulog_walk.walk(data, np.frombuffer(data, np.uint8), 0, len(data))
    assert offsets.tolist() == [0, 5, 8]
    assert bytes(types.tolist()) == b"DSL"
    assert sizes.tolist() == [2, 0, 1]
    assert end == 12  # the last 2 bytes are a cut header


PICK = """
import json, sys
import flightlab
import flightlab.io.ulog.walk as walk
walk._python_budget = int(sys.argv[2])
first = flightlab.load(sys.argv[1])
numba_after_first = "numba" in sys.modules
second = flightlab.load(sys.argv[1])
same = list(first.streams) == list(second.streams) and all(
    first.streams[k].equals(second.streams[k]) for k in first.streams)
fast = first.meta.reader == second.meta.reader == "fast"
print(json.dumps([numba_after_first, "numba" in sys.modules, same and fast, walk._compiled is not None]))
"""


def _pick(log: Path, budget: int, **env: str) -> list[bool]:
    out = subprocess.run([sys.executable, "-c", PICK, str(log), str(budget)], capture_output=True,
                         text=True, check=True, env={**os.environ, **env}).stdout
    return json.loads(out)


def test_a_process_walks_in_python_until_its_budget_is_spent(real_logs):
    log = real_logs / "ulog" / "sample.ulg"
    data = log.read_bytes()
    messages = len(ulog_walk._walk_python(data, FILE_HEADER_BYTES, len(data), len(data))[0])
    # within the budget: numba is never imported
    assert _pick(log, 4 * messages) == [False, False, True, False]
    # the budget runs out inside the second load: its walk goes on compiled, same flight
    assert _pick(log, messages + messages // 2) == [False, True, True, True]
    # with compilation switched off, the walk stays in Python
    assert _pick(log, messages // 2, FLIGHTLAB_NO_JIT="1") == [False, False, True, False]


def test_the_python_walk_stops_at_its_limit():
    data = b"\x00\x00S" * 10
    found, end = ulog_walk._walk_python(data, 0, len(data), 4)
    assert found.tolist() == [0, 3, 6, 9] and end == 12
