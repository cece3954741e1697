"""The Dask engine: one ``dask.distributed`` task per item, results gathered as they complete.

Without a scheduler address it starts a ``LocalCluster`` of single-threaded worker processes
on this machine; with one it connects to that cluster (started by ``dask scheduler`` /
``dask worker``, dask-jobqueue or dask-kubernetes; docs/scale.md). The client holds only the
items' small results, each released from the cluster as soon as it has arrived.

The workers of a ``LocalCluster`` are started without Dask's default
``MALLOC_TRIM_THRESHOLD_``: a fixed glibc trim threshold turns off glibc's dynamic mmap
threshold, so each of the per-log task's many arrays of a few MB is mapped and unmapped again
(page faults), which made the task 1.5x slower than in a plain process. At start the workers
import the modules the caller names (``warm``: those of its task), so the first logs do not pay
for the imports.
The workers are forked from a multiprocessing fork server that this engine starts, with
SIGINT ignored, before the cluster (``distributed.worker.multiprocessing-method`` is
``forkserver`` for the engine's lifetime, so a worker restarted after a crash is forked the same
way): they inherit that disposition, so a Ctrl-C (sent to the terminal's whole process group)
reaches only this process, which closes the cluster, its start included (a Ctrl-C while the fork
server is spawned is held until it runs). The fork server has imported Dask and the ``warm``
modules once, so every worker starts with them loaded. Its environment is this process's with
:data:`WORKER_ENVIRON` for the variables this process does not set: Dask's per-spawn environment
would reach a forked worker's ``os.environ`` only after its start, too late for glibc's malloc
and the numeric libraries' thread pools, which read theirs once. A fork server this process
already runs (started by other code) is used as it is.

Dask's own logs below CRITICAL are not printed: what goes wrong reaches the caller as a failed
item, and the cluster's ERROR lines are connection failures while it closes (a worker's heartbeat
to a scheduler already gone), which would follow a Ctrl-C's one line.

A worker that dies while running a task fails that item (``KilledWorker``) instead of
retrying it on the next worker: a log that kills its worker (memory, a crash in compiled
code) would otherwise take down one worker after the other. Results already gathered are
kept, and the other items go on on the remaining and restarted workers.
"""
from __future__ import annotations

import contextlib
import importlib
import logging
import multiprocessing.forkserver
import multiprocessing.resource_tracker
import os
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import Any

from flightlab.engine.base import Outcome, forward_warnings, guarded
from flightlab.errors import ConfigError
from flightlab.workers import sigint_ignored

CONNECT_TIMEOUT_S = 10
"""How long to wait for a scheduler given by address [s]."""

WORKER_START_TIMEOUT_S = 120
"""How long to wait for a ``LocalCluster``'s workers to start [s]."""

WORKER_ENVIRON = {"OMP_NUM_THREADS": 1, "MKL_NUM_THREADS": 1, "OPENBLAS_NUM_THREADS": 1}
"""Environment of ``LocalCluster`` worker processes: one thread per numeric library, glibc's own malloc tuning."""

SCHEDULER_HTTP_ADDRESS = "127.0.0.1:0"
"""Where a ``LocalCluster``'s scheduler serves its HTTP endpoints (health, metrics; no dashboard):
a free port of the loopback interface. Dask's default, port 8787 of every interface, warns on
stderr when another cluster holds it."""



class DaskEngine:
    """A ``dask.distributed`` client, on a cluster of its own or an existing one.

    Parameters
    ----------
    scheduler : str, optional
        Address of a running scheduler (``tcp://host:8786``); default: start a ``LocalCluster``.
    workers : int, optional
        Workers of the ``LocalCluster`` (default: the number of CPUs), one thread each.
    processes : bool
        ``LocalCluster`` workers as processes (True) or as threads of this process.
    warm : tuple of str
        Modules every worker imports when the engine starts.

    Attributes
    ----------
    client : distributed.Client
    start_s : float
        Seconds it took to start the cluster or to connect [s].
    """

    name = "dask"

    def __init__(self, scheduler: str | None = None, workers: int | None = None, processes: bool = True,
                 warm: tuple[str, ...] = ()) -> None:
        import dask
        from distributed import Client, LocalCluster

        started = time.perf_counter()
        self.cluster = self.client = self._config = None
        try:
            if scheduler is None:
                if processes:
                    start_forkserver(("distributed", *warm))
                self._config = dask.config.set({"distributed.scheduler.allowed-failures": 0,
                                                "distributed.worker.multiprocessing-method": "forkserver",
                                                "distributed.nanny.pre-spawn-environ": WORKER_ENVIRON})
                self.cluster = LocalCluster(n_workers=0, threads_per_worker=1, processes=processes,
                                            dashboard_address=None,
                                            scheduler_kwargs={"dashboard_address": SCHEDULER_HTTP_ADDRESS},
                                            silence_logs=logging.CRITICAL)
                self.client = Client(self.cluster)
                # started from here, not by the constructor: an interrupt meanwhile still closes them
                n_workers = workers or os.cpu_count() or 1
                self.cluster.scale(n_workers)
                try:
                    self.client.wait_for_workers(n_workers, timeout=WORKER_START_TIMEOUT_S)
                except TimeoutError:
                    raise ConfigError(None, f"the Dask LocalCluster's {n_workers} workers did not start within "
                                            f"{WORKER_START_TIMEOUT_S} s") from None
            else:
                try:
                    self.client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
                except (OSError, TimeoutError, ValueError) as exc:
                    raise ConfigError(scheduler, f"cannot reach the Dask scheduler ({exc})") from None
                for module in warm:
                    self.client.run(importlib.import_module, module)
        except BaseException:  # an interrupt while starting: the cluster goes with it
            self.close()
            raise
        self.start_s = time.perf_counter() - started

    def map(self, task: Callable[..., Any], items: Sequence[Any], *shared: Any) -> Iterator[Outcome]:
        from distributed import as_completed

        futures = [self.client.submit(guarded, task, item, *shared, pure=False) for item in items]
        index = {future.key: i for i, future in enumerate(futures)}
        completed = as_completed(futures)
        del futures  # from here on only ``completed`` holds the pending futures
        for future in completed:
            try:
                ok, value = forward_warnings(*future.result())
            except Exception as exc:  # noqa: BLE001 - KilledWorker, a lost scheduler: this item fails, not the batch
                ok, value = False, failure_reason(exc)
            key = future.key
            future.release()  # the cluster forgets the result: only this process keeps it
            yield Outcome(index[key], ok, value)

    def close(self) -> None:
        if self.client is not None:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()
        if self._config is not None:
            self._config.__exit__(None, None, None)
            self._config = None


def start_forkserver(preload: Sequence[str]) -> None:
    """Start this process's multiprocessing fork server, unless it runs already.

    It starts with SIGINT ignored, which every process it forks inherits, and with
    :data:`WORKER_ENVIRON` in its environment where this process does not set a variable; it
    imports the modules ``preload`` names once.

    Parameters
    ----------
    preload : sequence of str
        Modules the fork server imports before it forks the first worker.
    """
    multiprocessing.resource_tracker.ensure_running()  # before: its start unblocks SIGINT
    multiprocessing.forkserver.set_forkserver_preload(list(preload))
    with environment(WORKER_ENVIRON), sigint_ignored():
        multiprocessing.forkserver.ensure_running()


@contextlib.contextmanager
def environment(defaults: Mapping[str, object]) -> Iterator[None]:
    """This process's environment with the variables of ``defaults`` that it does not set, within
    the block only."""
    added = {name: str(value) for name, value in defaults.items() if name not in os.environ}
    os.environ.update(added)
    try:
        yield
    finally:
        for name in added:
            os.environ.pop(name, None)


def failure_reason(exc: BaseException) -> str:
    """Why the cluster could not return an item's result, in one line."""
    if type(exc).__name__ == "KilledWorker":
        return "the Dask worker running it died (killed, out of memory or crashed)"
    return f"the Dask cluster lost it ({type(exc).__name__}: {exc})"
