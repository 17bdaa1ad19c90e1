"""Where the compiled rule kernels are cached on disk: a choice for the project's entry points.

Importing the package changes no process-wide setting: a library that imports
:mod:`atlatl_marl.engine` gets numba's own cache (``__pycache__`` beside each source file, or
the folder ``NUMBA_CACHE_DIR`` names). The ``atlatl`` command and the test suite call
:func:`use_source_keyed_cache` before any kernel is defined, through numba's own environment
variable, so that worker processes inherit it.

Why the entry points key the cache on the sources: numba checks a cached function against its
own file only, so a kernel that calls a kernel of another file (the game loop calls the rules)
would keep running the old callee from its cache after that file changes. A cache folder named
by a hash of every kernel source starts afresh (one compile) after any such edit; folders of
earlier sources are removed once a day old. This module imports neither numba nor the engine.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import sys
import time

#: The packages whose modules define kernels (this one and the policies beside it), searched
#: with their subpackages.
KERNEL_PACKAGES = ("atlatl_marl", "policies")
#: ``atlatl_marl/``: the source-keyed caches live in its ``__pycache__``.
PACKAGE_DIR = os.path.dirname(os.path.abspath(__file__))
#: Cache folders of earlier kernel sources older than this are removed.
STALE_CACHE_SECONDS = 24 * 3600
#: numba's environment variable for its cache folder.
CACHE_VARIABLE = "NUMBA_CACHE_DIR"


def kernel_sources_digest() -> str:
    """A hash of every module that defines kernels, for the name of the cache folder."""
    root = os.path.dirname(PACKAGE_DIR)
    digest = hashlib.sha256()
    for package in KERNEL_PACKAGES:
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


def source_keyed_cache_dir() -> str:
    """The cache folder of the kernel sources as they are now."""
    return os.path.join(PACKAGE_DIR, "__pycache__", "numba-" + kernel_sources_digest())


def prune_stale_caches(folder: str, keep: str) -> None:
    """Remove the cache folders of earlier kernel sources (about 6 MB each), once a day old, so
    that editing a rule does not pile them up; a young one may still serve a running process."""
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


def use_source_keyed_cache() -> str | None:
    """For an entry point: cache the kernels in :func:`source_keyed_cache_dir` (through
    ``NUMBA_CACHE_DIR``, which worker processes inherit) and prune the stale folders beside it.

    Leaves everything as it is, and returns None, where ``NUMBA_CACHE_DIR`` is already set (the
    user's choice) or the kernels are already defined in this process (they have taken numba's
    cache then, and a change now would split them across two). Returns the folder otherwise.
    """
    if os.environ.get(CACHE_VARIABLE) or "atlatl_marl.engine.compile" in sys.modules:
        return None
    folder = source_keyed_cache_dir()
    os.environ[CACHE_VARIABLE] = folder
    numba = sys.modules.get("numba")
    if numba is not None:  # numba read the environment when it was imported
        numba.config.CACHE_DIR = folder
    prune_stale_caches(os.path.dirname(folder), keep=os.path.basename(folder))
    return folder


__all__ = ["kernel_sources_digest", "prune_stale_caches", "source_keyed_cache_dir", "use_source_keyed_cache"]
