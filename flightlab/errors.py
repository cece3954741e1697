"""One exception hierarchy for every failure a user can cause.

The CLI turns any :class:`FlightlabError` into one line on stderr and exit code 2, and an
:class:`Interrupted` (SIGINT, SIGTERM) into one line and exit code 130 or 143; anything else is a bug.
"""
from __future__ import annotations

import errno
import os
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


OS_FAULTS = frozenset({errno.ENOSPC, errno.EFBIG, errno.EDQUOT, errno.EACCES, errno.EPERM, errno.EROFS, errno.EIO})
"""Error numbers of a file system that refuses a write: full, over a quota or the file size limit,
not permitted, read-only, failing."""


class OutputError(FlightlabError):
    """An output (file, folder, standard output) cannot be written: the file system refused it."""

    @classmethod
    def from_os_error(cls, target: str | Path | None, exc: OSError) -> OutputError:
        """The error naming ``target`` (if known) with the reason of ``exc``: ``os.strerror`` of its
        number, e.g. "no space left on device"."""
        reason = os.strerror(exc.errno) if exc.errno else str(exc)
        return cls(target, reason[:1].lower() + reason[1:])


class FlightlabWarning(UserWarning):
    """A problem the work goes on despite (the CLI prints each distinct one once on stderr)."""


class CacheWarning(FlightlabWarning):
    """A cache that cannot keep what it was given (a full disk, a read-only folder): a problem of
    this machine, not of the log being read, so it is not kept with the log's results."""


class Interrupted(BaseException):
    """The process was asked to stop (SIGINT or SIGTERM) and unwinds, removing partial outputs.

    Not an ``Exception``: nothing that handles errors may swallow it.

    Parameters
    ----------
    signum : int
        The signal received.
    """

    def __init__(self, signum: int) -> None:
        self.signum = signum
        super().__init__(signum)

    @property
    def exit_code(self) -> int:
        """The shell's code of a process ended by the signal: 128 + its number (130, 143)."""
        return 128 + self.signum


_received: list[int] = []
"""The stop signal this process received, once it has received one."""


def note_interrupt(signum: int | None) -> None:
    """Remember that the process was asked to stop by ``signum`` (None: forget it)."""
    _received[:] = [] if signum is None else [signum]


def check_interrupt() -> None:
    """Raise :class:`Interrupted` again if a stop signal was received. Where the first one was
    raised matters: inside a ctypes callback (numba compiling) or a finaliser, Python prints and
    swallows it. Waits on worker pools and the final rename of every output call this, so the
    work still stops, and no output appears after an interrupt."""
    if _received:
        raise Interrupted(_received[0])
