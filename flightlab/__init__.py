"""flightlab: flight-log analysis and reporting for quadrotor controller comparisons.

The public API::

    flight = flightlab.load("run.ulg")          # ULog or MCAP -> Flight (paper frame, SI)
    flight.table()                              # aligned 100 Hz table
    sim = flightlab.simulate("bs-smc", seed=1)  # the bundled simulator
    flightlab.replay(flight, "pd")              # re-run a controller on the logged states
    flightlab.analyse("sample_logs")            # per-run metrics, Table 2, tests
    flightlab.report("sample_logs")             # the HTML comparison report

Everything but the error classes is imported on first use, so ``import flightlab`` (and
the command line's ``--help``) loads neither numpy nor pandas.
"""
from __future__ import annotations

from importlib import import_module

from flightlab.errors import ConfigError, FlightlabError, LogFormatError, MissingDataError

__version__ = "0.1.0"

_LAZY = {
    "Flight": ("flightlab.flight", "Flight"),
    "FlightMeta": ("flightlab.flight", "FlightMeta"),
    "load": ("flightlab.io", "load"),
    "simulate": ("flightlab.sim.runner", "simulate"),
    "replay": ("flightlab.analysis.replay", "replay"),
    "analyse": ("flightlab.analysis.analyse", "analyse"),
    "report": ("flightlab.report.build", "build_report"),
}

__all__ = ["ConfigError", "Flight", "FlightMeta", "FlightlabError", "LogFormatError",
           "MissingDataError", "__version__", "analyse", "load", "replay", "report", "simulate"]


def __getattr__(name: str):
    if name in _LAZY:
        module, attr = _LAZY[name]
        return getattr(import_module(module), attr)
    raise AttributeError(f"module 'flightlab' has no attribute {name!r}")
