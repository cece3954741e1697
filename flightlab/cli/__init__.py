"""The flightlab command line: thin wrappers around the library, one module per command.

The command modules do not use ``from __future__ import annotations``: typer reads every
command's parameter annotations when the app starts, and string annotations would be
compiled and evaluated then, on every run (about 20 ms of ``flightlab --help``).
"""

import os
import signal
import sys

from flightlab.cli import (analyse, calibrate, convert, export, info, margin, power, replay, report,  # noqa: F401
                           simulate, study, tune)  # (register commands)
from flightlab.cli.app import app

__all__ = ["app", "run"]


INTERRUPTED_EXITS = {128 + signal.SIGINT, 128 + signal.SIGTERM}
"""Exit codes of a command stopped by SIGINT or SIGTERM."""


def run() -> None:
    """Console-script entry point.

    A command stopped by a signal has written its one line and stopped its workers; it ends at
    once (``os._exit``), without the interpreter's finalisation, where objects of the work it
    abandoned (such as a compilation cut short) would print errors of their own.
    """
    try:
        app()
    except KeyboardInterrupt:
        sys.exit(130)
    except SystemExit as exc:
        if exc.code in INTERRUPTED_EXITS:
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(exc.code)
        raise
