"""Compiling the rule kernels with numba, when it is installed (importing it sets nothing: where
the compiled code is cached is numba's choice, or the entry point's, see
:mod:`atlatl_marl.kernel_cache`).

Every rule is written once, as a plain Python function over numpy arrays (the "kernels" in
:mod:`atlatl_marl.engine.rules`, the policies, the compiled loops). ``@kernel`` compiles it with ``numba.njit`` (cached
on disk, IEEE semantics: no fastmath), or leaves it as it is when numba is missing or
``ATLATL_NO_JIT=1`` is set, so the compiled path and the plain interpreter run the same source.
:func:`entry_point` gives a kernel's compiled code for fixed argument types, for Python callers
that call it often (``GameState.run``, the lockstep vector env).
"""

from __future__ import annotations

import os
from typing import Any

_numba: Any  # the numba module, or None where kernels run interpreted
try:  # pragma: no cover - depends on the install
    if os.environ.get("ATLATL_NO_JIT", "") not in ("", "0"):
        raise ImportError("disabled by ATLATL_NO_JIT")
    import numba as _numba
except ImportError:  # pragma: no cover
    _numba = None

#: ``atlatl_marl/``, whose ``__pycache__`` folders hold numba's own cache of the kernels.
_PACKAGE_DIR = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
#: True when kernels are compiled.
COMPILED = _numba is not None


def cache_is_cold() -> bool:
    """Whether no kernel of these sources is compiled on disk yet, so that the first game of this
    run compiles them (10-20 s, once per machine and source version); False when not compiled.

    Looks in numba's cache folder (``NUMBA_CACHE_DIR``, which the ``atlatl`` command sets, see
    :mod:`atlatl_marl.kernel_cache`), or else in the package's own ``__pycache__`` folders."""
    if _numba is None:
        return False
    top = _numba.config.CACHE_DIR or _PACKAGE_DIR
    for _, subfolders, names in os.walk(top):
        if not _numba.config.CACHE_DIR:  # not the source-keyed folders of the entry points
            subfolders[:] = [d for d in subfolders if not d.startswith("numba-")]
        if any(name.endswith(".nbi") for name in names):
            return False
    return True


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
    return _numba.njit(cache=True, fastmath=False, nogil=True, _nrt=bool(allocates))(fn)


def type_key(value):
    """A key that tells apart the numba types of values (numba's own type fingerprint), or None
    when kernels are not compiled."""
    if _numba is None:
        return None
    from numba._dispatcher import compute_fingerprint

    return compute_fingerprint(value)


def entry_point(fn, *args):
    """The compiled code of kernel ``fn`` for arguments of the types of ``args`` (loaded from the
    cache or compiled now if need be), callable as ``fn`` is; ``fn`` itself when kernels are not
    compiled.

    Calling it skips numba's dispatch on the arguments' types, which a kernel call pays from
    Python every time: about 1.5 us more for each of the game's named tuples than for a plain
    tuple. The caller must keep it for arguments of exactly these types (dtypes, layouts, tuple
    classes): it checks nothing. Finding it costs a Python ``typeof`` of every argument (tens
    of microseconds): keep what it returns.
    """
    if _numba is None:
        return fn
    return fn.compile(tuple(fn.typeof_pyval(a) for a in args))
