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


def _imports(text: bytes) -> Iterator[tuple[str, list[str]]]:
    """The flightlab modules a module's source imports, each with the names taken from it
    (``from X import a, b``: X with a and b, which may be submodules of a package X)."""
    for match in _IMPORT.finditer(text):
        if match.group(3):
            yield match.group(3).decode(), []
            continue
        names = match.group(2).decode().strip("() \t").split("#")[0]
        yield match.group(1).decode(), [name.split()[0] for name in names.split(",") if name.split()]


def _package_files(package: str) -> tuple[dict[str, str], list[str]]:
    """Every module of the package (name -> relative path of its file) and every file below it
    (relative POSIX paths), ``__pycache__`` left out: one walk of the folder."""
    modules, files = {}, []
    for folder, subfolders, names in os.walk(package):
        subfolders[:] = sorted(d for d in subfolders if d != "__pycache__")
        relative = os.path.relpath(folder, package).replace(os.sep, "/")
        prefix = "" if relative == "." else relative + "/"
        module = "flightlab" + ("" if relative == "." else "." + relative.replace("/", "."))
        for name in sorted(names):
            files.append(prefix + name)
            if name == "__init__.py":
                modules[module] = prefix + name
            elif name.endswith(".py"):
                modules[f"{module}.{name[:-3]}"] = prefix + name
    return modules, files


def parse_code_files(package: Path) -> dict[str, bytes]:
    """The files a parse depends on (relative POSIX paths) with their bytes: :data:`ROOTS` and every
    module they import, with the packages above each (their ``__init__.py`` runs first)."""
    modules, every_file = _package_files(str(package))
    pending = [f for f in every_file if any(f == root or f.startswith(root + "/") for root in ROOTS)]
    files: dict[str, bytes] = {}
    visited: set[str] = set()

    def visit(module: str) -> str | None:
        if module not in visited:
            visited.add(module)
            if module in modules and not module.startswith(NOT_FOLLOWED):
                pending.append(modules[module])
        return modules.get(module)

    while pending:
        relative = pending.pop()
        if relative in files:
            continue
        files[relative] = (package / relative).read_bytes()
        if not relative.endswith(".py"):
            continue
        for module, names in _imports(files[relative]):
            parts = module.split(".")
            for depth in range(1, len(parts) + 1):
                origin = visit(".".join(parts[:depth]))
            if origin is not None and origin.endswith("__init__.py"):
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
    for relative, data in sorted(parse_code_files(package).items()):
        digest.update(relative.encode() + b"\0" + data + b"\0")
    for name in LIBRARIES:
        digest.update(f"{name}=={library_version(name)}\0".encode())
    return digest.hexdigest()


@functools.cache
def parse_digest() -> str:
    """:func:`digest_of` the installed flightlab package, once per process."""
    return digest_of(Path(flightlab.__file__).parent)
