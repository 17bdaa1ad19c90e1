"""Files: reading untrusted ones with one-line errors, and writing any file atomically.

Reading: scenarios, game records, Atlatl logs and model files are untrusted input, refused
before they are read when too large, and every problem becomes the caller's one-line error.

Writing: every file this project writes goes through :func:`atomic_write`, one convention for
all of them: write to a unique temporary name in the same folder, flush and ``fsync`` it, then
rename it over the target. A kill at any moment leaves either the old file or the new one,
never a torn one, and two writers never share a temporary file.
"""

from __future__ import annotations

import json
import os
import tempfile
from typing import Callable, IO


def read_bytes(path: str | os.PathLike, max_bytes: int, error: type[Exception]) -> bytes:
    """The bytes of the file at ``path``, refused before reading when larger than ``max_bytes``;
    any problem raises ``error`` with one line naming the file."""
    name = os.path.basename(os.fspath(path))
    try:
        size = os.path.getsize(path)
        if size > max_bytes:
            raise error(f"{name}: file is {size} bytes, more than the {max_bytes} allowed")
        with open(path, "rb") as f:
            return f.read()
    except OSError as exc:
        raise error(f"{name}: cannot read file ({exc.strerror or exc})") from None


def read_json_file(path: str | os.PathLike, max_bytes: int, kind: str, error: type[Exception]):
    """Parse the JSON file at ``path``; any problem raises ``error`` with one line naming the file.

    ``kind`` says what the file should be ("scenario file", "game record"); files larger than
    ``max_bytes`` are refused before they are read.
    """
    name = os.path.basename(os.fspath(path))
    raw = read_bytes(path, max_bytes, error)
    try:
        return json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        where = f" (line {exc.lineno}, column {exc.colno})" if isinstance(exc, json.JSONDecodeError) else ""
        raise error(f"{name}: not a JSON {kind}{where}") from None


def atomic_write(path: str | os.PathLike, write: Callable[[IO[bytes]], None]) -> None:
    """Create or replace the file at ``path`` with what ``write(f)`` writes into the binary file
    ``f``: a unique temporary file beside it, fsynced, then renamed over ``path``."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=f".{os.path.basename(path)}.", suffix=".tmp", dir=folder)
    try:
        os.fchmod(fd, _new_file_mode(path))  # mkstemp makes it private; give it a new file's mode
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def _new_file_mode(path: str) -> int:
    """The mode of the file being replaced, or what ``open`` would give a new one (the umask's)."""
    try:
        return os.stat(path).st_mode & 0o7777
    except OSError:
        umask = os.umask(0)
        os.umask(umask)
        return 0o666 & ~umask


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """:func:`atomic_write` of ``data``."""
    atomic_write(path, lambda f: f.write(data))


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """:func:`atomic_write` of ``text`` in UTF-8."""
    atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path: str | os.PathLike, data, indent: int | None = 1) -> None:
    """:func:`atomic_write` of ``data`` as JSON (strict: NaN and infinities are refused)."""
    atomic_write_text(path, json.dumps(data, indent=indent, allow_nan=False) + "\n")
