"""Write outputs atomically: to a temporary file beside the target, then rename."""
from __future__ import annotations

import os
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def atomic_path(target: str | Path) -> Iterator[Path]:
    """Yield a temporary path; on success it replaces ``target``, on error it is removed."""
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", dir=target.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp_path, 0o666 & ~umask)  # mkstemp makes 0600; outputs get the usual mode
        os.replace(tmp_path, target)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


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
