"""The flightlab command line: thin wrappers around the library, one module per command."""
from __future__ import annotations

import sys

from flightlab.cli import analyse, convert, export, info, replay, report, simulate, tune  # noqa: F401  (register commands)
from flightlab.cli.app import app

__all__ = ["app", "run"]


def run() -> None:
    """Console-script entry point."""
    try:
        app()
    except KeyboardInterrupt:
        sys.exit(130)
