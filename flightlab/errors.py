"""One exception hierarchy for every failure a user can cause.

The CLI turns any :class:`FlightlabError` into one line on stderr and exit code 2;
anything else is a bug.
"""
from __future__ import annotations

from pathlib import Path


class FlightlabError(Exception):
    """Base class of all user-facing errors.

    Parameters
    ----------
    source : str or Path or None
        The file (or other input) the problem is in; named first in the message.
    problem : str
        What is wrong, in one sentence.
    """

    def __init__(self, source: str | Path | None, problem: str) -> None:
        self.source = None if source is None else str(source)
        self.problem = problem
        super().__init__(f"{self.source}: {problem}" if self.source else problem)

    def __reduce__(self):
        return type(self), (self.source, self.problem)


class LogFormatError(FlightlabError):
    """The file is not a readable log of the expected format."""


class MissingDataError(FlightlabError):
    """The log is readable but lacks the data an operation needs."""


class ConfigError(FlightlabError):
    """A gain set, mission, mapping or command-line option is invalid."""
