"""Compiling the rule kernels with numba, when it is installed.

Every rule is written once, as a plain Python function over numpy arrays (the "kernels" in
:mod:`atlatl_marl.engine.rules`, the policies, the compiled loops). ``@kernel`` compiles it with ``numba.njit`` (cached
on disk, IEEE semantics: no fastmath), or leaves it as it is when numba is missing or
``ATLATL_NO_JIT=1`` is set, so the compiled path and the plain interpreter run the same source.
:func:`entry_point` gives a kernel's compiled code for fixed argument types, for Python callers
that call it often (``GameState.run``, the lockstep vector env).
"""

from __future__ import annotations

import hashlib
import os

try:  # pragma: no cover - depends on the install
    if os.environ.get("ATLATL_NO_JIT", "") not in ("", "0"):
        raise ImportError("disabled by ATLATL_NO_JIT")
    import numba as _numba
except ImportError:  # pragma: no cover
    _numba = None

#: True when kernels are compiled.
COMPILED = _numba is not None
#: The packages whose modules define kernels (this one and the policies beside it), searched
#: with their subpackages.
_KERNEL_PACKAGES = ("atlatl_marl", "policies")
#: ``atlatl_marl/``: the compiled cache lives in its ``__pycache__``.
_PACKAGE_DIR = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _kernel_sources_digest() -> str:
    """A hash of every module that defines kernels, for the name of the cache folder.

    numba checks a cached function against its own file only: a kernel that calls a kernel of
    another file (the game loop calls the rules) keeps running the old callee from its cache
    after that file changes. Keying the whole cache on all kernel sources makes any such edit
    start a fresh cache (one compile) instead.
    """
    root = os.path.dirname(_PACKAGE_DIR)
    digest = hashlib.sha256()
    for package in _KERNEL_PACKAGES:
        top = os.path.join(root, package)
        for folder, subfolders, names in sorted(os.walk(top)):
            subfolders[:] = sorted(d for d in subfolders if d != "__pycache__")
            for name in sorted(names):
                if not name.endswith(".py"):
                    continue
                path = os.path.join(folder, name)
                with open(path, "rb") as f:
                    text = f.read()
                if b"@kernel" in text:
                    digest.update(f"{os.path.relpath(path, root)}\0".encode())
                    digest.update(text)
    return digest.hexdigest()[:16]


#: Cache folders of earlier kernel sources older than this are removed at import.
STALE_CACHE_SECONDS = 24 * 3600


def _prune_stale_caches(folder: str, keep: str) -> None:
    """Remove the cache folders of earlier kernel sources (about 6 MB each), once a day old, so
    that editing a rule does not pile them up; a young one may still serve a running process."""
    import shutil
    import time

    try:
        names = os.listdir(folder)
    except OSError:
        return
    for name in names:
        path = os.path.join(folder, name)
        if name.startswith("numba-") and name != keep:
            try:
                if time.time() - os.path.getmtime(path) > STALE_CACHE_SECONDS:
                    shutil.rmtree(path, ignore_errors=True)
            except OSError:
                pass


if _numba is not None and not os.environ.get("NUMBA_CACHE_DIR"):  # pragma: no branch
    _CACHE_PARENT = os.path.join(_PACKAGE_DIR, "__pycache__")
    _CACHE_NAME = "numba-" + _kernel_sources_digest()
    _numba.config.CACHE_DIR = os.path.join(_CACHE_PARENT, _CACHE_NAME)
    _prune_stale_caches(_CACHE_PARENT, keep=_CACHE_NAME)


def cache_is_cold() -> bool:
    """Whether no kernel of these sources is compiled on disk yet, so that the first game of this
    run compiles them (10-20 s, once per machine and source version); False when not compiled."""
    if _numba is None:
        return False
    for _, _, names in os.walk(_numba.config.CACHE_DIR):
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
