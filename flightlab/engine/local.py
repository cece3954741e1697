"""The local engine: a process pool on this machine (in this process for one worker or few items).

The pool's workers start with :func:`flightlab.workers.init_worker`; when the caller abandons the
work (an interrupt, an error, or it stops reading the outcomes), queued items are cancelled and
the workers stopped (:func:`flightlab.workers.stop`) instead of finishing the batch.
"""
from __future__ import annotations

import os
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from flightlab.engine.base import Outcome, forward_warnings, guarded
from flightlab.errors import check_interrupt
from flightlab.workers import POLL_S, init_worker, stop


def completed_futures(futures) -> Iterator[Future]:
    """``futures`` as they complete, waited for in steps of :data:`~flightlab.workers.POLL_S` so
    that the main thread stays interruptible (what ``as_completed`` does in one wait)."""
    pending = set(futures)
    while pending:
        done, pending = wait(pending, timeout=POLL_S, return_when=FIRST_COMPLETED)
        check_interrupt()
        yield from done


class LocalEngine:
    """Worker processes of this machine.

    Parameters
    ----------
    workers : int, optional
        Processes (default: the number of CPUs). One worker, or a batch of two items or fewer,
        runs in this process: starting a pool would cost more than it saves.
    """

    name = "local"
    start_s = 0.0

    def __init__(self, workers: int | None = None) -> None:
        self.workers = workers or os.cpu_count() or 1

    def map(self, task: Callable[..., Any], items: Sequence[Any], *shared: Any) -> Iterator[Outcome]:
        if self.workers <= 1 or len(items) <= 2:
            for index, item in enumerate(items):
                yield Outcome(index, *forward_warnings(*guarded(task, item, *shared)))
            return
        pool = ProcessPoolExecutor(max_workers=min(self.workers, len(items)), initializer=init_worker)
        abandoned = False
        try:
            futures = {pool.submit(guarded, task, item, *shared): index for index, item in enumerate(items)}
            for future in completed_futures(futures):
                try:
                    ok, value = forward_warnings(*future.result())
                except BrokenProcessPool:
                    ok, value = False, "a worker process died before this log was done"
                yield Outcome(futures.pop(future), ok, value)  # the result is the caller's from here on
        except BaseException:  # abandoned: nobody wants the other items
            abandoned = True
            stop(list(pool._processes.values()))  # Python 3.14 has pool.terminate_workers()
            raise
        finally:
            pool.shutdown(wait=True, cancel_futures=abandoned)

    def close(self) -> None:
        """Nothing to release: the pool lives only as long as one ``map``."""
