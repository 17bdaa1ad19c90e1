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


def kernel(fn):
    """Compile ``fn`` in nopython mode with an on-disk cache, or return it unchanged."""
    if _numba is None:
        return fn
    return _numba.njit(cache=True, fastmath=False, nogil=True, inline=_INLINE)(fn)
