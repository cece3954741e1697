"""The command line loads only what a command needs (checked in fresh processes)."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np

from flightlab.io.ulog.writer import Topic, write_ulog

RUN_CLI = """
import json, sys
from flightlab.cli import app
try:
    app(sys.argv[1:])
except SystemExit as exc:
    assert exc.code in (0, None), exc.code
print(json.dumps(sorted(sys.modules)), file=sys.stderr)
"""

HEAVY = ("pandas", "matplotlib", "pyarrow", "pyulog", "flightlab.sim", "flightlab.analysis.analyse",
         "flightlab.analysis.metrics", "flightlab.analysis.replay", "flightlab.analysis.stats",
         "flightlab.report", "flightlab.control", "flightlab.estimator", "flightlab.campaign")
"""What a reading command must not load. The option parsers' own modules (``analysis.window``,
``analysis.thresholds``) are light and allowed, and so is :data:`LIGHT`."""

LIGHT = frozenset({"flightlab.estimator"})
"""Package files of HEAVY that hold names only and import nothing (the onboard estimators' names
the command line states); their submodules stay HEAVY."""


def _modules(*args: str) -> set[str]:
    result = subprocess.run([sys.executable, "-c", RUN_CLI, *args], capture_output=True, text=True,
                            check=True)
    return set(json.loads(result.stderr.strip().splitlines()[-1]))


def _numba_scipy_modules() -> set[str]:
    """scipy modules numba itself imports (its version check), the floor for any compiled code."""
    code = "import json, sys, numba; print(json.dumps([m for m in sys.modules if m.startswith('scipy')]))"
    return set(json.loads(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                                         check=True).stdout))


def _small_log(path):
    n = 200
    pos = np.zeros(n, dtype=[("timestamp", "u8"), ("x", "f4"), ("y", "f4"), ("z", "f4")])
    pos["timestamp"] = 1_000_000 + 10_000 * np.arange(n)
    att = np.zeros(n, dtype=[("timestamp", "u8"), ("q", "f4", (4,))])
    att["timestamp"], att["q"][:, 0] = pos["timestamp"], 1.0
    write_ulog(path, [Topic("vehicle_local_position", pos), Topic("vehicle_attitude", att)],
               {"sys_name": "PX4"}, {"MAV_TYPE": 2})
    return path


def test_help_imports_neither_numpy_nor_numba():
    loaded = _modules("--help")
    assert not {m for m in loaded if m.split(".")[0] in ("numpy", "numba", "scipy", "pandas")}


def test_info_loads_no_pandas_scipy_numba_matplotlib_or_simulator(tmp_path):
    loaded = _modules("info", str(_small_log(tmp_path / "small.ulg")))
    assert "flightlab.io.ulog.fast" in loaded
    assert not {m for m in loaded for heavy in HEAVY if (m == heavy or m.startswith(heavy + ".")) and m not in LIGHT}
    assert not {m for m in loaded if m.split(".")[0] in ("numba", "scipy")}


def test_the_compiled_walk_loads_numba_without_scipy_linalg():
    code = ("import json, sys; from flightlab.io.ulog.walk import _compiled_walk; _compiled_walk(); "
            "print(json.dumps([m for m in sys.modules if m.startswith('scipy')]))")
    scipy = set(json.loads(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                                          check=True).stdout))
    assert "scipy.linalg" not in scipy
    assert scipy <= _numba_scipy_modules()
