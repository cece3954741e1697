"""Execution engines: one per-log task mapped over many inputs, outcomes yielded as they complete.

Every engine has the same small interface (:class:`Engine`): ``map(task, items, *shared)``
runs ``task(item, *shared)`` for every item and yields one :class:`Outcome` per item, in the
order the items finish. A task that raises, and a worker that dies while running it, become a
failed outcome with the reason; the other items go on. The warnings a task gives
(:class:`~flightlab.errors.FlightlabWarning`, such as a cache that cannot be written) travel
with its outcome and are given again in the process that reads the outcomes. ``local`` is a
process pool on this machine (:mod:`flightlab.engine.local`), ``dask`` a ``dask.distributed``
cluster, started here or reached at a scheduler address (:mod:`flightlab.engine.dask`).
"""
from __future__ import annotations

import contextlib
import warnings
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

from flightlab.errors import ConfigError, FlightlabError, FlightlabWarning

ENGINES = ("local", "dask")
"""Engine names accepted by :func:`open_engine` and ``--engine``."""


@dataclass(frozen=True)
class Outcome:
    """The result of one item.

    Attributes
    ----------
    index : int
        Position of the item in the sequence given to ``map``.
    ok : bool
        Whether the task returned.
    value : object
        The task's return value, or the reason it failed (str).
    """

    index: int
    ok: bool
    value: Any


class Engine(Protocol):
    """What every engine offers."""

    name: str
    start_s: float
    """Seconds it took to start the engine (0 for a pool started lazily)."""

    def map(self, task: Callable[..., Any], items: Sequence[Any], *shared: Any) -> Iterator[Outcome]:
        """Run ``task(item, *shared)`` for every item; yield outcomes as they complete."""

    def close(self) -> None:
        """Release the workers."""


def guarded(task: Callable[..., Any], item: Any, *shared: Any) -> tuple[bool, Any, list[str]]:
    """``(True, result, warnings)``, or ``(False, reason, warnings)``: a batch never stops at one item.

    ``warnings`` are the texts of the :class:`~flightlab.errors.FlightlabWarning` the task gave
    (others are shown as usual); :func:`forward_warnings` gives them again where the outcome is read.
    """
    caught: list[str] = []
    shown = warnings.showwarning

    def keep(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, FlightlabWarning):
            caught.append(str(message))
        else:
            shown(message, category, filename, lineno, file, line)

    warnings.showwarning = keep
    try:
        return True, task(item, *shared), caught
    except FlightlabError as exc:
        return False, exc.problem, caught
    except Exception as exc:  # a bug in a reader must not lose the other items' results
        return False, f"unexpected error ({type(exc).__name__}: {exc}); please report it", caught
    finally:
        warnings.showwarning = shown


def forward_warnings(ok: bool, value: Any, given: list[str]) -> tuple[bool, Any]:
    """Give the warnings of a :func:`guarded` outcome in this process; ``(ok, value)``."""
    for text in given:
        warnings.warn(FlightlabWarning(text), stacklevel=2)
    return ok, value


@contextlib.contextmanager
def open_engine(name: str = "local", scheduler: str | None = None, workers: int | None = None) -> Iterator[Engine]:
    """The engine ``name``, closed on exit.

    Parameters
    ----------
    name : {"local", "dask"}
    scheduler : str, optional
        ``dask`` only: address of a running scheduler (``tcp://host:8786``); default: a
        ``LocalCluster`` on this machine.
    workers : int, optional
        Worker processes on this machine (default: the number of CPUs); ignored with ``scheduler``.

    Raises
    ------
    ConfigError
        Unknown engine, a scheduler given to the local engine, or a scheduler that cannot be reached.
    """
    if name not in ENGINES:
        raise ConfigError(None, f"unknown engine {name!r} (use {', '.join(ENGINES)})")
    if name == "local":
        if scheduler is not None:
            raise ConfigError(None, "--scheduler needs --engine dask")
        from flightlab.engine.local import LocalEngine

        engine: Engine = LocalEngine(workers)
    else:
        from flightlab.engine.dask import DaskEngine

        engine = DaskEngine(scheduler, workers)
    try:
        yield engine
    finally:
        engine.close()
