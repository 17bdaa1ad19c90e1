"""Reading untrusted files (scenarios, game records, Atlatl logs) with one-line errors."""

from __future__ import annotations

import json
import os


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
