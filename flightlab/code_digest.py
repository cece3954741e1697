"""The digest of flightlab's own code, which every cached result of that code is keyed by
(replays, run datasets, studies, compiled code)."""
from __future__ import annotations

import functools
import hashlib
from pathlib import Path

import flightlab


def tree_digest(root: Path) -> str:
    """SHA-256 over the relative path and bytes of every file below ``root`` (``__pycache__`` left out)."""
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*")):
        if path.is_file() and "__pycache__" not in path.relative_to(root).parts:
            digest.update(path.relative_to(root).as_posix().encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


@functools.cache
def code_digest() -> str:
    """:func:`tree_digest` of the installed flightlab package (its code and presets), once per process."""
    return tree_digest(Path(flightlab.__file__).parent)
