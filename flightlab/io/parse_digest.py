"""The digest of what a parse depends on besides the log: part of the parse cache's key.

It covers every file below ``flightlab/io/`` (the readers, the assembly step, the message
definitions they read), ``flightlab/flight.py`` and ``flightlab/frames.py``, every flightlab
module these import (at module level or inside a function, found by following their import
statements), and the versions of the libraries a parse runs on (:data:`LIBRARIES`). The Flight's
notebook display (:data:`NOT_FOLLOWED`) does not shape a parse and is not followed. Any edit to
those files, or another library version, makes every cached parse a miss.

Computed once per process: reading and hashing the files takes about a millisecond.
"""
from __future__ import annotations

import functools
import hashlib
import importlib.metadata
import importlib.util
import os
import re
from collections.abc import Iterator
from pathlib import Path

import flightlab

ROOTS = ("io", "flight.py", "frames.py")
"""Where the code of a parse starts, relative to the package folder: a folder is taken whole."""

NOT_FOLLOWED = ("flightlab.notebook",)
"""Modules imported by the roots that do not shape a parse (the Flight's ``_repr_html_``, ``plot``)."""

LIBRARIES = ("numpy", "pyulog")
"""Distributions whose version is part of the digest."""

_IMPORT = re.compile(rb"^[ \t]*(?:from[ \t]+(flightlab(?:\.\w+)*)[ \t]+import[ \t]+(\([^)]*\)|[^\n]*)"
                     rb"|import[ \t]+(flightlab(?:\.\w+)*))", re.MULTILINE)


def _module_file(package: Path, module: str) -> Path | None:
    """The file of a flightlab module (``flightlab.io.cache`` -> ``io/cache.py``), None if there is none."""
    base = os.path.join(package, *module.split(".")[1:])
    for candidate in (base + ".py", os.path.join(base, "__init__.py")):
        if os.path.isfile(candidate):
            return Path(candidate)
    return None


def _imports(text: bytes) -> Iterator[tuple[str, list[str]]]:
    """The flightlab modules a module's source imports, each with the names taken from it
    (``from X import a, b``: X with a and b, which may be submodules of a package X)."""
    for match in _IMPORT.finditer(text):
        if match.group(3):
            yield match.group(3).decode(), []
            continue
        names = match.group(2).decode().strip("() \t").split("#")[0]
        yield match.group(1).decode(), [name.split()[0] for name in names.split(",") if name.split()]


def parse_code_files(package: Path) -> dict[Path, bytes]:
    """The files a parse depends on, with their bytes: :data:`ROOTS` and every module they import,
    with the packages above each (their ``__init__.py`` runs first)."""
    files: dict[Path, bytes] = {}
    pending = []
    for root in ROOTS:
        path = package / root
        pending.extend(sorted(p for p in path.rglob("*") if p.is_file() and "__pycache__" not in p.parts)
                       if path.is_dir() else [path])
    found: dict[str, Path | None] = {}

    def visit(module: str) -> Path | None:
        if module not in found:
            found[module] = None if module.startswith(NOT_FOLLOWED) else _module_file(package, module)
            if found[module] is not None:
                pending.append(found[module])
        return found[module]

    while pending:
        path = pending.pop()
        if path in files:
            continue
        files[path] = path.read_bytes()
        if path.suffix != ".py":
            continue
        for module, names in _imports(files[path]):
            parts = module.split(".")
            for depth in range(1, len(parts) + 1):
                origin = visit(".".join(parts[:depth]))
            if origin is not None and origin.name == "__init__.py":
                for name in names:
                    visit(f"{module}.{name}")
    return files


def library_version(name: str) -> str:
    """The installed version of the distribution ``name``, from its ``.dist-info`` folder beside the
    package (cheap), else from the package metadata; ``absent`` if it is not installed."""
    spec = importlib.util.find_spec(name)
    if spec is None or spec.origin is None:
        return "absent"
    for info in Path(spec.origin).parent.parent.glob(f"{name}-*.dist-info"):
        return info.name[len(name) + 1:-len(".dist-info")]
    return importlib.metadata.version(name)


def digest_of(package: Path) -> str:
    """SHA-256 (hex) over the relative path and bytes of :func:`parse_code_files` and the :data:`LIBRARIES` versions."""
    digest = hashlib.sha256()
    for path, data in sorted(parse_code_files(package).items()):
        digest.update(path.relative_to(package).as_posix().encode() + b"\0" + data + b"\0")
    for name in LIBRARIES:
        digest.update(f"{name}=={library_version(name)}\0".encode())
    return digest.hexdigest()


@functools.cache
def parse_digest() -> str:
    """:func:`digest_of` the installed flightlab package, once per process."""
    return digest_of(Path(flightlab.__file__).parent)
