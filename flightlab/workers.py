"""Worker processes of the pools on this machine (the local engine, the simulator's batch, the
tuner): how they start and how they are stopped.

A worker ignores SIGINT: Ctrl-C reaches every process of the terminal's group, and it is the
main process that decides to stop. A worker that gets SIGTERM removes the temporary files of
its writes under way (:func:`flightlab.atomic.remove_partial`) and exits at once, without a
traceback. Work that is abandoned (an interrupt, an error in the main process) stops its
workers with :func:`stop` (SIGTERM, then SIGKILL for a worker still alive after
:data:`STOP_GRACE_S`) or :func:`stop_pool`.
"""
from __future__ import annotations

import contextlib
import multiprocessing
import multiprocessing.pool
import os
import signal
import sys
import threading
import time
from collections.abc import Iterable, Iterator
from typing import Any

from flightlab.atomic import remove_partial
from flightlab.errors import check_interrupt

STOP_GRACE_S = 1.0
"""How long a worker gets to exit after SIGTERM before it is killed [s]."""

POLL_S = 0.2
"""Longest wait for a pool's results in one step [s]. A wait without a timeout is not woken by
a signal the kernel delivers to one of the process's other threads (a pool's helper threads,
a progress bar's), so the main thread would run its SIGINT/SIGTERM handler only once the wait
ends; waiting in steps runs it within this time."""


def awaited(result: multiprocessing.pool.AsyncResult) -> Any:
    """The value of a pool's asynchronous ``result``, waited for in steps of :data:`POLL_S` so
    that the main thread stays interruptible."""
    while not result.ready():
        result.wait(POLL_S)
        check_interrupt()
    return result.get()


def completed(results: Iterator[Any]) -> Iterator[Any]:
    """The items of a pool's ``imap``/``imap_unordered`` iterator, waited for in steps of
    :data:`POLL_S` so that the main thread stays interruptible."""
    while True:
        try:
            yield results.next(POLL_S)
        except multiprocessing.TimeoutError:
            check_interrupt()
            continue
        except StopIteration:
            return


def init_worker() -> None:
    """The initializer of every worker process: SIGINT ignored, SIGTERM removes partial writes and
    exits, and (on Linux) SIGTERM comes when the process that started the worker dies, so a main
    process killed with SIGKILL leaves no worker behind."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _exit_now)
    parent = os.getppid()
    if _terminate_with_parent() and os.getppid() != parent:  # it died before the request was made
        _exit_now(signal.SIGTERM, None)


PR_SET_PDEATHSIG = 1
"""``prctl`` option: the signal this process gets when its parent thread exits (Linux)."""


def _terminate_with_parent() -> bool:
    """Ask the kernel for SIGTERM when the parent dies; False where it cannot (not Linux)."""
    if not sys.platform.startswith("linux"):
        return False
    import ctypes

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _exit_now(signum: int, frame) -> None:
    remove_partial()
    os._exit(128 + signum)


@contextlib.contextmanager
def sigint_ignored() -> Iterator[None]:
    """Processes started within the block ignore SIGINT for good (an ignored signal stays ignored
    through ``spawn``, where a handler would not). This process holds a SIGINT that arrives
    meanwhile (blocked, so pending rather than ignored) and handles it when the block ends; its
    children inherit the block with the disposition. Main thread only; elsewhere nothing changes."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


def fork_pool(processes: int) -> multiprocessing.pool.Pool:
    """A pool of ``processes`` forked workers (they share the compiled code already loaded here)."""
    return multiprocessing.get_context("fork").Pool(processes, initializer=init_worker)


def stop(processes: Iterable[multiprocessing.Process]) -> None:
    """Stop ``processes``: SIGTERM, then SIGKILL after :data:`STOP_GRACE_S` for any still alive."""
    processes = [p for p in processes if p.is_alive()]
    for process in processes:
        process.terminate()
    deadline = time.monotonic() + STOP_GRACE_S
    for process in processes:
        process.join(max(0.0, deadline - time.monotonic()))
    for process in processes:
        if process.is_alive():
            process.kill()
            process.join()


def stop_pool(pool: multiprocessing.pool.Pool) -> None:
    """Abandon the work of ``pool`` and stop its workers: :meth:`~multiprocessing.pool.Pool.terminate`
    (SIGTERM: they exit at once), and SIGKILL for any worker still alive after
    :data:`STOP_GRACE_S`.

    ``terminate`` waits for each worker without a time limit, and a worker can miss its SIGTERM:
    one that gets it just before it blocks on the pool's task queue lock (which ``terminate``
    holds) runs its handler only once the wait ends, which it never does. So ``terminate`` runs
    in a thread of its own, and the workers it has not stopped in time are killed."""
    workers = list(pool._pool)  # the pool's worker processes: multiprocessing has no public accessor
    stopping = threading.Thread(target=pool.terminate, name="stop-pool", daemon=True)
    stopping.start()
    stopping.join(STOP_GRACE_S)
    if stopping.is_alive():
        for worker in workers:
            if worker.is_alive():
                worker.kill()
        stopping.join(STOP_GRACE_S)
