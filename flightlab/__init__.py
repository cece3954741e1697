"""flightlab: flight-log analysis and reporting for quadrotor controller comparisons.

The public API::

    flight = flightlab.load("run.ulg")      # ULog or MCAP -> Flight (paper frame, SI)
    flight.table()                         # aligned 100 Hz table
"""
from __future__ import annotations

from flightlab.errors import ConfigError, FlightlabError, LogFormatError, MissingDataError
from flightlab.flight import Flight, FlightMeta
from flightlab.io import load

__version__ = "0.1.0"

__all__ = ["ConfigError", "Flight", "FlightMeta", "FlightlabError", "LogFormatError",
           "MissingDataError", "__version__", "load"]
