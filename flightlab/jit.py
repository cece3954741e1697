"""Optional compilation with numba.

``jit`` compiles with ``numba.njit(cache=True)`` (compiled code is cached on disk, so only
the first run on a machine pays for compilation; a cache that cannot be written, on a full disk,
is said in a warning and costs a compilation next time). Set ``FLIGHTLAB_NO_JIT=1`` to run the
same functions as plain Python, for debugging; a compiled function's plain-Python
original is always available as ``fn.py_func``.
"""
from __future__ import annotations

import os
import warnings

from flightlab.errors import CacheWarning, OutputError

JIT_ENABLED = os.environ.get("FLIGHTLAB_NO_JIT", "") not in ("1", "true", "yes")
"""Whether :func:`jit` compiles (importing this module does not import numba)."""


def _compile(fn, **options):
    if not JIT_ENABLED:
        fn.py_func = fn
        return fn
    import numba

    compiled = numba.njit(cache=True, fastmath=False, error_model="numpy", **options)(fn)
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
