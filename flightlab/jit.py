"""Optional compilation with numba.

``jit`` compiles with ``numba.njit(cache=True)`` (compiled code is cached on disk, so only
the first run on a machine pays for compilation). Set ``FLIGHTLAB_NO_JIT=1`` to run the
same functions as plain Python, for debugging; a compiled function's plain-Python
original is always available as ``fn.py_func``.
"""
from __future__ import annotations

import os

JIT_ENABLED = os.environ.get("FLIGHTLAB_NO_JIT", "") not in ("1", "true", "yes")
"""Whether :func:`jit` compiles (importing this module does not import numba)."""


def _compile(fn, **options):
    if not JIT_ENABLED:
        fn.py_func = fn
        return fn
    import numba

    return numba.njit(cache=True, fastmath=False, error_model="numpy", **options)(fn)


def jit(fn):
    """Compile ``fn`` in nopython mode with on-disk caching (plain Python if FLIGHTLAB_NO_JIT is set)."""
    return _compile(fn)


def jit_inline(fn):
    """Like :func:`jit`, and inlined into its callers: for small functions called in hot
    loops, where a real call (reference counting of every array argument) costs more
    than the arithmetic."""
    return _compile(fn, inline="always")
