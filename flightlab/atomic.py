"""Write outputs atomically: to a temporary file beside the target, then rename.

A write the file system refuses (a full disk, a quota, the file size limit, a read-only or
failing file system, no permission) raises :class:`~flightlab.errors.OutputError` naming the
target, with the temporary file removed: an output is complete or absent. The temporary files
of the writes under way are listed, so a process stopped by a signal can remove them
(:func:`remove_partial`).
"""
from __future__ import annotations

import os
import re
import shutil
import tempfile
import time
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path

from flightlab.errors import OS_FAULTS, OutputError, check_interrupt

_under_way: set[Path] = set()
"""Temporary files of this process's writes that have not been renamed into place yet."""

TEMPORARY_NAME = re.compile(r"\..+\.[a-z0-9_]{8}")
"""The name of a temporary file of :func:`atomic_path`: ``.TARGET.`` and eight characters of ``mkstemp``."""

ABANDONED_AFTER_S = 3600.0
"""Age after which a temporary file is taken for one whose writer died (SIGKILL, a power loss):
a write takes seconds [s]."""


@contextmanager
def refused_writes(target: str | Path) -> Iterator[None]:
    """Turn a write the file system refuses inside the block into an ``OutputError`` naming ``target``.

    Raises
    ------
    OutputError
        An OSError with a number of :data:`~flightlab.errors.OS_FAULTS` (other OSErrors pass as they are).
    """
    try:
        yield
    except OSError as exc:
        if exc.errno not in OS_FAULTS:
            raise
        raise OutputError.from_os_error(target, exc) from exc


@contextmanager
def atomic_path(target: str | Path) -> Iterator[Path]:
    """Yield a temporary path; on success it replaces ``target``, on error it is removed (with the
    folders made for it).

    Raises
    ------
    OutputError
        The file system refused to create, write or rename the file.
    """
    target = Path(target)
    made = missing_folders(target.parent)
    done = False
    try:
        with refused_writes(target):
            target.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", dir=target.parent)
            tmp_path = Path(tmp)
            _under_way.add(tmp_path)
            os.close(fd)
            try:
                yield tmp_path
                umask = os.umask(0)
                os.umask(umask)
                os.chmod(tmp_path, 0o666 & ~umask)  # mkstemp makes 0600; outputs get the usual mode
                check_interrupt()
                os.replace(tmp_path, target)
                done = True
            finally:
                tmp_path.unlink(missing_ok=True)
                _under_way.discard(tmp_path)
    finally:
        if not done:
            remove_empty_folders(made)


@contextmanager
def atomic_files(targets: Iterable[str | Path]) -> Iterator[dict[Path, Path]]:
    """Outputs that appear together or not at all: a temporary path for each target, in a hidden
    folder beside it; all are moved into place when the block ends without error, and all
    removed otherwise (with the folders made for them).

    Raises
    ------
    OutputError
        The file system refused to make a folder or to move a file into place.
    """
    targets = [Path(t) for t in targets]
    made = sorted({f for t in targets for f in missing_folders(t.parent)}, key=lambda f: -len(f.parts))
    stages = {t.parent: t.parent / f".flightlab-staging-{os.getpid()}" for t in targets}
    staged = {t: stages[t.parent] / t.name for t in targets}
    done = False
    try:
        for stage in stages.values():
            with refused_writes(stage):
                stage.mkdir(parents=True, exist_ok=True)
        yield staged
        check_interrupt()
        for target, tmp in staged.items():
            with refused_writes(target):
                os.replace(tmp, target)
        done = True
    finally:
        for stage in stages.values():
            shutil.rmtree(stage, ignore_errors=True)
        if not done:
            remove_empty_folders(made)


def missing_folders(folder: Path) -> list[Path]:
    """``folder`` and its ancestors that do not exist yet, deepest first."""
    missing = []
    while not folder.exists() and folder != folder.parent:
        missing.append(folder)
        folder = folder.parent
    return missing


def remove_empty_folders(folders: list[Path]) -> None:
    """Remove ``folders`` (deepest first) that are empty."""
    for folder in folders:
        try:
            folder.rmdir()
        except OSError:  # not empty (another writer's file), or never made
            pass


def remove_partial() -> None:
    """Remove the temporary files of the writes under way (a process that is being stopped)."""
    for tmp in list(_under_way):
        try:
            tmp.unlink(missing_ok=True)
        except OSError:
            pass


def remove_abandoned(folder: str | Path, older_than_s: float = ABANDONED_AFTER_S) -> int:
    """Remove from ``folder`` the temporary files of writes that never finished and were last
    changed more than ``older_than_s`` seconds ago; returns how many. For folders that only
    flightlab writes (the cache)."""
    removed, now = 0, time.time()
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return 0
    for entry in entries:
        if TEMPORARY_NAME.fullmatch(entry.name) and entry.is_file(follow_symlinks=False):
            try:
                if now - entry.stat(follow_symlinks=False).st_mtime > older_than_s:
                    os.unlink(entry.path)
                    removed += 1
            except OSError:  # gone meanwhile, or not ours to remove: left as it is
                pass
    return removed


def write_atomic(target: str | Path, write: Callable[[Path], None]) -> Path:
    """Call ``write(tmp_path)`` and move the result onto ``target``; returns ``target``."""
    with atomic_path(target) as tmp:
        write(tmp)
    return Path(target)


def write_table(table, target: str | Path, fmt: str | None = None) -> Path:
    """Write a DataFrame atomically as ``parquet`` or ``csv`` (default: by the file's suffix)."""
    target = Path(target)
    if (fmt or ("parquet" if target.suffix == ".parquet" else "csv")) == "parquet":
        return write_atomic(target, lambda p: table.to_parquet(p, index=False))
    return write_atomic(target, lambda p: table.to_csv(p, index=False, float_format="%.9g"))
