"""Ctrl-C and SIGTERM during the long commands: exit 130 / 143 with one line, nothing partial left.

Each command runs in a subprocess of its own session. Once it has started working (its worker
processes run and, for the commands that read logs, the first cache entry is written) it gets
SIGINT sent to its process group, as Ctrl-C in a terminal does, or SIGTERM sent to it alone, as
``kill`` does. Then: the exit code is 128 + the signal, stderr is one line, no output file or
temporary file is left, every worker process is gone within 2 s (10 s for a Dask cluster), and
the cache serves a following run that gives the same result.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from conftest import REPO


SIGNALS = {"SIGINT": signal.SIGINT, "SIGTERM": signal.SIGTERM}


def _env(cache: Path) -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(REPO), "FLIGHTLAB_CACHE": str(cache), "COLUMNS": "200"}


def flightlab(args: list[str], cache: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "flightlab", *args], env=_env(cache), capture_output=True, text=True,
                          timeout=300)


@pytest.fixture(scope="module")
def logs(tmp_path_factory) -> Path:
    """Sixteen short simulated logs: enough for ``analyse --jobs 2`` to run a few seconds."""
    folder = tmp_path_factory.mktemp("logs")
    done = flightlab(["simulate", "--runs", "8", "--campaign", "none", "-o", str(folder)],
                     tmp_path_factory.mktemp("cache"))
    assert done.returncode == 0, done.stderr
    return folder


@pytest.fixture(scope="module")
def reference(logs, tmp_path_factory) -> list[dict]:
    """The runs of an uninterrupted analysis without a cache."""
    done = flightlab(["analyse", str(logs), "--format", "json", "--no-cache"], tmp_path_factory.mktemp("cache"))
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)["runs"]


def _stat(pid: int) -> tuple[str, int, int] | None:
    """(state, parent, start time) of a process from /proc, None if it is gone."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = text[text.rindex(")") + 2:].split()
    return fields[0], int(fields[1]), int(fields[19])


def _descendants(pid: int) -> set[tuple[int, int]]:
    """(pid, start time) of every live descendant of ``pid``."""
    children: dict[int, list[tuple[int, int]]] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit() and (stat := _stat(int(entry.name))) and stat[0] != "Z":
            children.setdefault(stat[1], []).append((int(entry.name), stat[2]))
    found, todo = set(), [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            found.add(child)
            todo.append(child[0])
    return found


def _alive(processes: set[tuple[int, int]]) -> list[int]:
    """The pids of ``processes`` still running (the same process: its start time matches)."""
    return sorted(pid for pid, start in processes if (stat := _stat(pid)) and stat[0] != "Z" and stat[2] == start)


def _cache_entries(cache: Path) -> list[Path]:
    return sorted(cache.glob("*.parquet"))


def interrupt(args: list[str], work: Path, cache: Path, signum: int, workers: int, reads_logs: bool,
              grace_s: float = 2.0):
    """Start ``flightlab ARGS`` in ``work``, signal it once it works, and return (exit code, stderr,
    stdout, the worker processes still alive ``grace_s`` after it exited)."""
    out, err = work.parent / "stdout", work.parent / "stderr"
    with out.open("w") as stdout, err.open("w") as stderr:
        process = subprocess.Popen([sys.executable, "-m", "flightlab", *args], cwd=work, env=_env(cache),
                                   stdout=stdout, stderr=stderr, start_new_session=True)
    seen: set[tuple[int, int]] = set()
    deadline = time.monotonic() + 120
    try:
        while time.monotonic() < deadline and process.poll() is None:
            running = _descendants(process.pid)  # alive together: a short-lived helper process is no worker
            seen |= running
            if len(running) >= workers and (not reads_logs or _cache_entries(cache)):
                break
            time.sleep(0.02)
        assert process.poll() is None, "the command ended before it could be interrupted"
        seen |= _descendants(process.pid)
        if signum == signal.SIGINT:
            os.killpg(process.pid, signum)  # Ctrl-C: the whole foreground group
        else:
            process.send_signal(signum)
        code = process.wait(timeout=60)
        ends = time.monotonic() + grace_s
        while _alive(seen) and time.monotonic() < ends:
            time.sleep(0.05)
        return code, err.read_text(), out.read_text(), _alive(seen)
    finally:
        process.kill()
        for pid in _alive(seen):
            os.kill(pid, signal.SIGKILL)


def _assert_stopped(code: int, stderr: str, alive, name: str) -> None:
    assert code == 128 + SIGNALS[name], stderr
    assert stderr.splitlines() == [f"flightlab: interrupted ({name})"], stderr
    assert alive == [], alive


def _assert_nothing_in(work: Path) -> None:
    assert sorted(p.name for p in work.rglob("*")) == []


def _assert_cache_serves(logs: Path, cache: Path, reference: list[dict]) -> None:
    assert [p.name for p in cache.rglob(".*")] == []  # no temporary file of a write under way
    again = flightlab(["analyse", str(logs), "--format", "json"], cache)
    assert again.returncode == 0, again.stderr
    assert json.loads(again.stdout)["runs"] == reference


@pytest.fixture
def work(tmp_path) -> Path:
    folder = tmp_path / "work"
    folder.mkdir()
    return folder


@pytest.mark.parametrize("name", SIGNALS)
def test_analyse(logs, reference, work, tmp_path, name):
    cache = tmp_path / "cache"
    code, stderr, stdout, alive = interrupt(["analyse", str(logs), "--jobs", "2", "--format", "json"], work, cache,
                                            SIGNALS[name], workers=2, reads_logs=True)
    _assert_stopped(code, stderr, alive, name)
    assert stdout == ""  # no partial JSON
    _assert_cache_serves(logs, cache, reference)


def test_a_killed_command_takes_its_workers_with_it(logs, reference, work, tmp_path):
    """SIGKILL cannot be handled: the kernel stops the workers, whose parent asked for SIGTERM at its death."""
    cache = tmp_path / "cache"
    code, _, stdout, alive = interrupt(["analyse", str(logs), "--jobs", "2", "--format", "json"], work, cache,
                                       signal.SIGKILL, workers=2, reads_logs=True)
    assert code == -signal.SIGKILL and stdout == ""
    assert alive == [], alive
    _assert_cache_serves(logs, cache, reference)


@pytest.mark.parametrize("name", SIGNALS)
def test_analyse_on_dask(logs, reference, work, tmp_path, name):
    pytest.importorskip("distributed")
    cache = tmp_path / "cache"
    code, stderr, stdout, alive = interrupt(["analyse", str(logs), "--engine", "dask", "--jobs", "2",
                                             "--format", "json"], work, cache, SIGNALS[name], workers=2,
                                            reads_logs=True, grace_s=10.0)
    _assert_stopped(code, stderr, alive, name)
    assert stdout == ""
    _assert_cache_serves(logs, cache, reference)


@pytest.mark.parametrize("name", SIGNALS)
def test_analyse_on_dask_while_its_cluster_starts(logs, work, tmp_path, name):
    """Signalled as soon as its first child process runs (the fork server of the cluster's workers)."""
    pytest.importorskip("distributed")
    code, stderr, stdout, alive = interrupt(["analyse", str(logs), "--engine", "dask", "--jobs", "2",
                                             "--format", "json"], work, tmp_path / "cache", SIGNALS[name],
                                            workers=1, reads_logs=False, grace_s=10.0)
    _assert_stopped(code, stderr, alive, name)
    assert stdout == ""


@pytest.mark.parametrize("name", SIGNALS)
def test_report(logs, reference, work, tmp_path, name):
    cache = tmp_path / "cache"
    code, stderr, stdout, alive = interrupt(["report", str(logs), "-o", str(work / "report.html"), "--jobs", "2"],
                                            work, cache, SIGNALS[name], workers=2, reads_logs=True)
    _assert_stopped(code, stderr, alive, name)
    assert stdout == ""
    _assert_nothing_in(work)
    _assert_cache_serves(logs, cache, reference)
    again = flightlab(["report", str(logs), "-o", str(work / "report.html"), "--jobs", "2"], cache)
    assert again.returncode == 0, again.stderr
    assert (work / "report.html").stat().st_size > 0


@pytest.mark.parametrize("name", SIGNALS)
def test_simulate(work, tmp_path, name):
    code, stderr, stdout, alive = interrupt(["simulate", "--runs", "20", "--campaign", "none", "-o",
                                             str(work / "sim")], work, tmp_path / "cache", SIGNALS[name],
                                            workers=2, reads_logs=False)
    _assert_stopped(code, stderr, alive, name)
    assert stdout == ""
    _assert_nothing_in(work)  # no log of the runs already flown: a batch appears whole or not at all


@pytest.mark.parametrize("name", SIGNALS)
def test_tune(work, tmp_path, name):
    code, stderr, stdout, alive = interrupt(["tune", "pd", "-o", str(work / "gains.toml"), "--protocol", "v2", "--campaign", "none",
                                             "--runs", "1", "--evals-per-parameter", "30", "--restarts", "1",
                                             "--max-restarts", "1", "--delay", "0", "--jobs", "2"],
                                            work, tmp_path / "cache", SIGNALS[name], workers=2, reads_logs=False)
    _assert_stopped(code, stderr, alive, name)
    assert stdout == ""
    _assert_nothing_in(work)  # tune writes nothing until it is done


def test_an_interrupt_python_swallows_still_stops_the_command(tmp_path, capsys):
    """An interrupt raised inside a ctypes callback (as when it arrives while numba compiles) is
    swallowed by Python; it is raised again before any output is put in place, and not printed."""
    import ctypes

    from flightlab.atomic import write_atomic
    from flightlab.cli.app import stop_on_signals
    from flightlab.errors import Interrupted, check_interrupt

    @ctypes.CFUNCTYPE(None)
    def callback():
        os.kill(os.getpid(), signal.SIGINT)
        for _ in range(10_000):  # the handler runs here, inside the callback
            pass

    target = tmp_path / "out.txt"
    with pytest.raises(Interrupted), stop_on_signals():
        callback()
        write_atomic(target, lambda path: path.write_text("written after the interrupt"))
    assert not target.exists() and list(tmp_path.iterdir()) == []
    assert "Exception ignored" not in capsys.readouterr().err
    check_interrupt()  # the block's interrupt is not left behind for later library calls


def _deaf_to_sigterm() -> None:
    signal.signal(signal.SIGTERM, signal.SIG_IGN)


def _busy(seconds: float) -> None:
    time.sleep(seconds)


def test_an_abandoned_pool_stops_even_when_a_worker_misses_its_sigterm():
    """A worker that does not act on SIGTERM (as one that gets it just before it blocks on the
    pool's queue lock) is killed after the grace time; the pool does not wait for it for ever."""
    import multiprocessing

    from flightlab.workers import STOP_GRACE_S, stop_pool

    pool = multiprocessing.get_context("fork").Pool(2, initializer=_deaf_to_sigterm)
    pool.map_async(_busy, [30.0])  # one worker busy, one idle on the queue
    time.sleep(0.5)
    workers = list(pool._pool)
    stopping = threading.Thread(target=stop_pool, args=(pool,), daemon=True)
    stopping.start()
    stopping.join(2 * STOP_GRACE_S + 1.0)
    try:
        assert not stopping.is_alive(), "stop_pool still waits for its workers"
        for worker in workers:
            worker.join(1.0)
        assert [w.is_alive() for w in workers] == [False, False]
    finally:
        for worker in workers:
            worker.kill()
