"""Writes the file system refuses: one line naming the file, exit code 2, nothing left behind.

Every command that writes runs in a subprocess whose writes fail. ``EFBIG`` is real: the command
runs under ``RLIMIT_FSIZE`` 0 with SIGXFSZ ignored, so every write to a regular file returns
EFBIG, as on a quota or a file size limit. ``ENOSPC``, ``EDQUOT``, ``EIO``, ``EROFS`` and ``EACCES``
are injected at the write call (``tests/fault_write.c`` through ``LD_PRELOAD``) for the files under
the command's working folder only, so the parse cache elsewhere keeps working.
"""
from __future__ import annotations

import errno
import json
import os
import resource
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import REPO


INJECTED = ("ENOSPC", "EDQUOT", "EIO", "EROFS", "EACCES")
FAULTS = ("EFBIG",) + INJECTED


@pytest.fixture(scope="module")
def logs(tmp_path_factory) -> Path:
    """Four short simulated logs (two runs of each controller)."""
    folder = tmp_path_factory.mktemp("logs")
    done = flightlab(["simulate", "--runs", "2", "--campaign", "none", "-o", str(folder)],
                     cache=tmp_path_factory.mktemp("cache"))
    assert done.returncode == 0, done.stderr
    return folder


@pytest.fixture(scope="module")
def shim(tmp_path_factory) -> Path:
    """tests/fault_write.c built as a shared library."""
    compiler = shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        reason = "no C compiler to build tests/fault_write.c"
        if os.environ.get("CI") == "true":
            pytest.fail(reason)
        pytest.skip(reason)
    library = tmp_path_factory.mktemp("shim") / "fault_write.so"
    subprocess.run([compiler, "-shared", "-fPIC", "-O2", "-o", str(library), str(REPO / "tests" / "fault_write.c"),
                    "-ldl"], check=True)
    return library


def _file_size_limit(limit: int):
    def limited() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return limited


def flightlab(args: list[str], cache: Path, cwd: Path | None = None, fault: str | None = None,
              faulted: Path | None = None, shim: Path | None = None, stdout=subprocess.PIPE,
              limit: int = 0) -> subprocess.CompletedProcess:
    """Run the CLI; ``fault``: EFBIG for every file above ``limit`` bytes, an injected error for the
    files under ``faulted``."""
    env = {**os.environ, "PYTHONPATH": str(REPO), "FLIGHTLAB_CACHE": str(cache), "COLUMNS": "200"}
    if fault in INJECTED:
        env.update(LD_PRELOAD=str(shim), FLIGHTLAB_FAULT_DIR=str(faulted),
                   FLIGHTLAB_FAULT_ERRNO=str(getattr(errno, fault)))
    return subprocess.run([sys.executable, "-m", "flightlab", *args], cwd=cwd, env=env, stdout=stdout,
                          stderr=subprocess.PIPE, text=True, timeout=300,
                          preexec_fn=_file_size_limit(limit) if fault == "EFBIG" else None)


def _tree(folder: Path) -> dict[str, int]:
    return {str(p.relative_to(folder)): p.stat().st_size for p in sorted(folder.rglob("*"))}


def _reason(fault: str) -> str:
    text = os.strerror(getattr(errno, fault))
    return text[:1].lower() + text[1:]


def _log(logs: Path) -> str:
    return str(logs / "pd_paper-smooth_run00.ulg")


# command -> (arguments given the logs and the working folder, the output named in the error)
COMMANDS = {
    "report": (lambda logs, w: ["report", str(logs), "-o", str(w / "out.html"), "--jobs", "1"], "out.html"),
    "report LOG": (lambda logs, w: ["report", _log(logs), "-o", str(w / "one.html")], "one.html"),
    "export": (lambda logs, w: ["export", _log(logs), "-o", str(w / "table.csv")], "table.csv"),
    "simulate": (lambda logs, w: ["simulate", "--runs", "1", "-c", "pd", "--campaign", "none", "-o", str(w / "sim")],
                 "sim"),
    "convert": (lambda logs, w: ["convert", _log(logs), str(w / "log.mcap")], "log.mcap"),
    "tune": (lambda logs, w: ["tune", "pd", "-o", str(w / "gains.toml"), "--protocol", "v2", "--campaign", "none", "--runs", "1",
                              "--evals-per-parameter", "1", "--restarts", "1", "--max-restarts", "1", "--delay", "0",
                              "--jobs", "1"], "gains.toml"),
    "replay": (lambda logs, w: ["replay", _log(logs), "-c", "pd", "-o", str(w / "replay.csv")], "replay.csv"),
    "analyse --out-dataset": (lambda logs, w: ["analyse", str(logs), "--out-dataset", str(w / "runs"), "--jobs", "1"],
                              "runs"),
    "analyse > FILE": (lambda logs, w: ["analyse", str(logs), "--format", "json", "--jobs", "1"], "out.json"),
    "info > FILE": (lambda logs, w: ["info", _log(logs), "--format", "json"], "out.json"),
}


TABLE_ENV = "FLIGHTLAB_FAULT_TABLE"
"""Set to ``full``: every command under every fault (``bench/os_faults.py``)."""


def covering_cases() -> list[tuple[str, str]]:
    """Every command under the file size limit, and under one injected error each, the five
    errors taking turns (each injected on two commands); with :data:`TABLE_ENV` ``full``, every
    command under every fault."""
    commands = list(COMMANDS)
    if os.environ.get(TABLE_ENV) == "full":
        return [(c, f) for c in commands for f in FAULTS]
    return [(c, "EFBIG") for c in commands] + [(c, INJECTED[i % len(INJECTED)]) for i, c in enumerate(commands)]


@pytest.mark.parametrize(("command", "fault"), covering_cases())
def test_a_refused_write_is_one_line_naming_the_file(tmp_path, logs, shim, command, fault):
    check_refused_write(tmp_path, logs, shim, command, fault)


def check_refused_write(tmp_path: Path, logs: Path, shim: Path, command: str, fault: str) -> subprocess.CompletedProcess:
    """Runs ``command`` under ``fault`` in a fresh working folder below ``tmp_path`` and checks
    the one-line error, the exit code and that nothing was left; returns the finished process."""
    work = tmp_path / "work"
    work.mkdir()
    arguments, output = COMMANDS[command]
    redirected = command.endswith("> FILE")
    run = dict(cache=tmp_path / "cache", cwd=work, fault=fault, faulted=work, shim=shim)
    if redirected:
        (work / output).touch()
    before = _tree(work)
    if redirected:
        with (work / output).open("w") as stdout:
            done = flightlab(arguments(logs, work), stdout=stdout, **run)
    else:
        done = flightlab(arguments(logs, work), **run)
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stderr
    lines = done.stderr.splitlines()
    errors = [line for line in lines if line.startswith("flightlab: error: ")]
    assert len(errors) == 1, done.stderr
    assert all(line.startswith("flightlab: ") for line in lines), done.stderr
    assert str(work / output) in errors[0] and errors[0].endswith(_reason(fault)), errors[0]
    left = {k: v for k, v in _tree(work).items() if k not in before or before[k] != v}
    assert left == {}  # no partial output (stdout: no partial JSON), no temporary file, no folder
    if not redirected:
        assert done.stdout == ""
    return done


@pytest.fixture(scope="module")
def uncached(logs, tmp_path_factory) -> dict:
    """``analyse --format json --no-cache`` of the logs."""
    done = flightlab(["analyse", str(logs), "--format", "json", "--no-cache"], cache=tmp_path_factory.mktemp("none"))
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


@pytest.mark.parametrize(("command", "fault"), [("analyse", "EFBIG"), ("analyse", "ENOSPC"), ("analyse", "EIO"),
                                               ("report", "ENOSPC"), ("report", "EDQUOT")])
def test_a_cache_that_cannot_be_written_is_skipped_with_one_warning(tmp_path, logs, shim, uncached, command, fault):
    cache = tmp_path / "cache"
    cache.mkdir()
    report = tmp_path / "report.html"
    arguments = {"analyse": ["analyse", str(logs), "--format", "json", "--jobs", "2"],
                 "report": ["report", str(logs), "-o", str(report), "--jobs", "2"]}[command]
    # EFBIG above 4 KiB: a worker pool's semaphores (files of a few bytes in /dev/shm) still work,
    # as they do on a full disk
    done = flightlab(arguments, cache=cache, fault=fault, faulted=cache, shim=shim, limit=4096)
    warning = (f"flightlab: warning: cache folder {cache} cannot be written ({_reason(fault)}); "
               "results are not kept in it")
    assert done.returncode == 0, done.stderr
    assert done.stderr.splitlines() == [warning]  # one, from two worker processes and the replays
    assert _tree(cache) == {}  # no entry, no temporary file
    if command == "analyse":
        assert json.loads(done.stdout)["runs"] == uncached["runs"]
    else:
        assert done.stdout == f"wrote {report}\n"
        assert report.stat().st_size > 0
