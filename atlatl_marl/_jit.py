"""Compiling the rule kernels with numba, when it is installed.

Every rule is written once, as a plain Python function over numpy arrays (the "kernels" in
:mod:`atlatl_marl.rules` and the policies). ``@kernel`` compiles it with ``numba.njit`` (cached
on disk, IEEE semantics: no fastmath), or leaves it as it is when numba is missing or
``ATLATL_NO_JIT=1`` is set, so the compiled path and the plain interpreter run the same source.
"""

from __future__ import annotations

import os

try:  # pragma: no cover - depends on the install
    if os.environ.get("ATLATL_NO_JIT", "") not in ("", "0"):
        raise ImportError("disabled by ATLATL_NO_JIT")
    import numba as _numba
except ImportError:  # pragma: no cover
    _numba = None

#: True when kernels are compiled.
COMPILED = _numba is not None
_INLINE = "never"


def kernel(fn=None, *, allocates=True):
    """Compile ``fn`` in nopython mode with an on-disk cache, or return it unchanged.

    ``@kernel(allocates=False)`` marks a kernel that creates no arrays: it is compiled without
    numba's reference counting, which otherwise costs an atomic increment and decrement of every
    array argument on each call (measured at 30-100 ns a call, more than a small kernel's work).
    numba refuses to compile such a kernel if it does allocate, so the mark cannot be wrong silently.
    """
    if fn is None:
        return lambda f: kernel(f, allocates=allocates)
    if _numba is None:
        return fn
    return _numba.njit(cache=True, fastmath=False, nogil=True, inline=_INLINE, _nrt=bool(allocates))(fn)
