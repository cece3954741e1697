"""Execution engines: one per-log task mapped over many inputs, outcomes yielded as they complete.

Every engine has the same small interface (:class:`Engine`): ``map(task, items, *shared)``
runs ``task(item, *shared)`` for every item and yields one :class:`Outcome` per item, in the
order the items finish. A task that raises, and a worker that dies while running it, become a
failed outcome with the reason; the other items go on. ``local`` is a process pool on this
machine (:mod:`flightlab.engine.local`), ``dask`` a ``dask.distributed`` cluster, started here
or reached at a scheduler address (:mod:`flightlab.engine.dask`).
"""
from __future__ import annotations

import contextlib
import importlib.util
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

from flightlab.errors import ConfigError, FlightlabError

ENGINES = ("local", "dask")
"""Engine names accepted by :func:`open_engine` and ``--engine``."""

DASK_MODULES = ("dask", "distributed")
"""What ``dask`` needs beyond the core install: the ``dask`` extra (``pip install 'flightlab[dask]'``)."""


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


def guarded(task: Callable[..., Any], item: Any, *shared: Any) -> tuple[bool, Any]:
    """``(True, result)``, or ``(False, reason)``: a batch never stops at one item."""
    try:
        return True, task(item, *shared)
    except FlightlabError as exc:
        return False, exc.problem
    except Exception as exc:  # a bug in a reader must not lose the other items' results
        return False, f"unexpected error ({type(exc).__name__}: {exc}); please report it"


def check_engine(name: str, scheduler: str | None = None) -> None:
    """Check that the engine ``name`` can run here, before any work.

    Raises
    ------
    ConfigError
        Unknown engine, a scheduler given to the local engine, or ``dask`` without the ``dask``
        extra installed.
    """
    if name not in ENGINES:
        raise ConfigError(None, f"unknown engine {name!r} (use {', '.join(ENGINES)})")
    if name == "local" and scheduler is not None:
        raise ConfigError(None, "--scheduler needs --engine dask")
    if name == "dask" and not all(importlib.util.find_spec(module) for module in DASK_MODULES):
        raise ConfigError(None, "--engine dask needs the dask extra: pip install 'flightlab[dask]'")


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
        As for :func:`check_engine`, or a scheduler that cannot be reached.
    """
    check_engine(name, scheduler)
    if name == "local":
        from flightlab.engine.local import LocalEngine

        engine: Engine = LocalEngine(workers)
    else:
        from flightlab.engine.dask import DaskEngine

        engine = DaskEngine(scheduler, workers)
    try:
        yield engine
    finally:
        engine.close()
