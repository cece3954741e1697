"""Optional compilation with numba.

``jit`` compiles with ``numba.njit(cache=True)`` (compiled code is cached on disk, so only
the first run on a machine pays for compilation). Set ``FLIGHTLAB_NO_JIT=1`` to run the
same functions as plain Python, for debugging; a compiled function's plain-Python
original is always available as ``fn.py_func``.
"""
from __future__ import annotations

import os

JIT_ENABLED = os.environ.get("FLIGHTLAB_NO_JIT", "") not in ("1", "true", "yes")

if JIT_ENABLED:
    import numba

    def jit(fn):
        """Compile ``fn`` in nopython mode with on-disk caching."""
        return numba.njit(cache=True, fastmath=False, error_model="numpy")(fn)

    def jit_inline(fn):
        """Like :func:`jit`, and inlined into its callers: for small functions called in hot
        loops, where a real call (reference counting of every array argument) costs more
        than the arithmetic."""
        return numba.njit(cache=True, fastmath=False, error_model="numpy", inline="always")(fn)
else:

    def jit(fn):
        """No-op: plain Python (FLIGHTLAB_NO_JIT is set)."""
        fn.py_func = fn
        return fn

    jit_inline = jit
