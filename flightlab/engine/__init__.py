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
import importlib.util
from collections.abc import Iterator

from flightlab.engine.base import Engine, Outcome, forward_warnings, guarded  # noqa: F401 - public API
from flightlab.errors import ConfigError

ENGINES = ("local", "dask")
"""Engine names accepted by :func:`open_engine` and ``--engine``."""

DASK_MODULES = ("dask", "distributed")
"""What ``dask`` needs beyond the core install: the ``dask`` extra (``pip install 'flightlab[dask]'``)."""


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


def open_engine(name: str = "local", scheduler: str | None = None, workers: int | None = None,
                warm: tuple[str, ...] = ()) -> contextlib.AbstractContextManager[Engine]:
    """The engine ``name``, started on entry and closed on exit; the arguments are checked at once.

    Parameters
    ----------
    name : {"local", "dask"}
    scheduler : str, optional
        ``dask`` only: address of a running scheduler (``tcp://host:8786``); default: a
        ``LocalCluster`` on this machine.
    workers : int, optional
        Worker processes on this machine (default: the number of CPUs); ignored with ``scheduler``.
    warm : tuple of str
        ``dask`` only: modules every worker imports when the engine starts (the modules of the
        task to be mapped), so that the first items do not pay for the imports.

    Raises
    ------
    ConfigError
        As for :func:`check_engine`, or a scheduler that cannot be reached.
    """
    check_engine(name, scheduler)
    return _opened(name, scheduler, workers, warm)


@contextlib.contextmanager
def _opened(name: str, scheduler: str | None, workers: int | None, warm: tuple[str, ...]) -> Iterator[Engine]:
    if name == "local":
        from flightlab.engine.local import LocalEngine

        engine: Engine = LocalEngine(workers)
    else:
        from flightlab.engine.dask import DaskEngine

        engine = DaskEngine(scheduler, workers, warm=warm)
    try:
        yield engine
    finally:
        engine.close()
