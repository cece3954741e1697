"""The typer app, its global options and the one-line error convention shared by every command."""
from __future__ import annotations

import functools
import os
from enum import Enum
from typing import Annotated

import typer

from flightlab.errors import FlightlabError

app = typer.Typer(no_args_is_help=True, add_completion=False, rich_markup_mode=None,
                  help="Flight-log analysis for comparing quadrotor controllers (BS+SMC vs PD).")

DEBUG = {"on": False}


class UlogReader(str, Enum):
    """ULog parser choice of the commands that read logs."""

    fast = "fast"
    pyulog = "pyulog"


ReaderOption = Annotated[UlogReader, typer.Option(
    "--reader", help="ULog parser: fast (falls back to pyulog on corrupt files) or pyulog.")]


def use_reader(reader: UlogReader) -> None:
    """Make ``reader`` the ULog parser of this process and of its worker processes."""
    from flightlab.io import READER_ENV

    os.environ[READER_ENV] = reader.value


def fail(message: str) -> None:
    """Print one error line and stop with exit code 2."""
    typer.echo(f"flightlab: error: {message}", err=True)
    raise typer.Exit(2)


def user_errors(command):
    """Turn FlightlabError into one line on stderr and exit code 2 (traceback with --debug)."""

    @functools.wraps(command)
    def wrapper(*args, **kwargs):
        try:
            return command(*args, **kwargs)
        except FlightlabError as exc:
            if DEBUG["on"]:
                raise
            fail(str(exc))

    return wrapper


@app.callback()
def main(debug: Annotated[bool, typer.Option(help="Show tracebacks for errors.")] = False) -> None:
    """flightlab: compare controllers across real and simulated flights."""
    DEBUG["on"] = debug
