"""The flightlab command line: thin wrappers around the library, one module per command.

The command modules do not use ``from __future__ import annotations``: typer reads every
command's parameter annotations when the app starts, and string annotations would be
compiled and evaluated then, on every run (about 20 ms of ``flightlab --help``).
"""

import sys

from flightlab.cli import (analyse, calibrate, convert, export, info, margin, power, replay, report,  # noqa: F401
                           simulate, study, tune)  # (register commands)
from flightlab.cli.app import app

__all__ = ["app", "run"]


def run() -> None:
    """Console-script entry point."""
    try:
        app()
    except KeyboardInterrupt:
        sys.exit(130)
