"""Optional compilation with numba.

``jit`` compiles with ``numba.njit(cache=True)`` (compiled code is cached on disk, so only
the first run on a machine pays for compilation; a cache that cannot be written, on a full disk,
is said in a warning and costs a compilation next time). Set ``FLIGHTLAB_NO_JIT=1`` to run the
same functions as plain Python, for debugging; a compiled function's plain-Python
original is always available as ``fn.py_func``.

Numba takes a cached function as current while the file that defines it is unchanged; it does
not look at the files whose functions and constants it compiled in. The simulator's loop
(``sim/loop.py``) compiles in the controllers' kernels, so an edited kernel would keep flying
as it was. flightlab's functions are therefore cached in a folder named by the digest of its
code (:func:`cache_folder`): any change of the package compiles afresh.
"""
from __future__ import annotations

import functools
import hashlib
import os
import shutil
import warnings
from pathlib import Path

from flightlab.errors import CacheWarning, OutputError

JIT_ENABLED = os.environ.get("FLIGHTLAB_NO_JIT", "") not in ("1", "true", "yes")
"""Whether :func:`jit` compiles (importing this module does not import numba)."""

CACHE_ENVIRON = "NUMBA_CACHE_DIR"
"""Numba's own setting of its cache folder: where a user set it, it is used as it is."""


def cache_folder() -> Path | None:
    """The folder of flightlab's compiled-code cache for this code.

    Returns
    -------
    Path or None
        ``__pycache__/numba/<digest>`` in the package; where the package folder cannot be
        written, ``flightlab-numba/<install>/<digest>`` in the user's cache folder
        (``$XDG_CACHE_HOME`` or ``~/.cache``; ``<install>`` names the package's path, so that
        installs do not share it); None where neither can be made (numba's own places are
        used). ``<digest>`` is the first 16 hex digits of
        :func:`flightlab.code_digest.code_digest`; folders of other digests beside it, compiled
        by earlier code of the same install, are removed.
    """
    from flightlab.code_digest import code_digest

    digest = code_digest()[:16]
    package = Path(__file__).parent
    parents = [package / "__pycache__" / "numba"]
    try:
        home = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
        install = hashlib.sha256(str(package.resolve()).encode()).hexdigest()[:12]
        parents.append(home / "flightlab-numba" / install)
    except RuntimeError:   # no home folder to be found
        pass
    for parent in parents:
        folder = parent / digest
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError:
            continue
        if os.access(folder, os.W_OK):
            for other in parent.iterdir():
                if other.name != digest:
                    shutil.rmtree(other, ignore_errors=True)
            return folder
    return None


@functools.cache
def _flightlab_cache() -> str | None:
    """The cache folder flightlab's functions compile into: None where the user chose numba's."""
    if os.environ.get(CACHE_ENVIRON):
        return None
    folder = cache_folder()
    return str(folder) if folder is not None else None


def _compile(fn, **options):
    if not JIT_ENABLED:
        fn.py_func = fn
        return fn
    import numba

    # numba picks a function's cache folder when it is decorated: flightlab's own functions
    # only go into the folder of their code, other libraries' keep numba's setting
    saved, folder = numba.config.CACHE_DIR, _flightlab_cache()
    if folder is not None:
        numba.config.CACHE_DIR = folder
    try:
        compiled = numba.njit(cache=True, fastmath=False, error_model="numpy", **options)(fn)
    finally:
        numba.config.CACHE_DIR = saved
    _cache_writes_may_fail(compiled)
    return compiled


def _cache_writes_may_fail(dispatcher) -> None:
    """Make a failed write of ``dispatcher``'s on-disk cache a warning instead of an error."""
    cache = getattr(dispatcher, "_cache", None)
    save = getattr(cache, "save_overload", None)
    if save is None:
        return

    def save_overload(sig, data):
        try:
            save(sig, data)
        except OSError as exc:
            reason = OutputError.from_os_error(None, exc).problem
            warnings.warn(CacheWarning(f"compiled-code cache {cache._cache_path} cannot be written ({reason}); "
                                           "the code is compiled again next time"), stacklevel=2)

    cache.save_overload = save_overload


def jit(fn):
    """Compile ``fn`` in nopython mode with on-disk caching (plain Python if FLIGHTLAB_NO_JIT is set)."""
    return _compile(fn)


def jit_inline(fn):
    """Like :func:`jit`, and inlined into its callers: for small functions called in hot
    loops, where a real call (reference counting of every array argument) costs more
    than the arithmetic."""
    return _compile(fn, inline="always")
