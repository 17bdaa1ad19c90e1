"""Files: reading untrusted ones with one-line errors, and writing any file atomically.

Reading: scenarios, game records, Atlatl logs and model files are untrusted input. Only regular
files are read (a FIFO, a device such as ``/dev/zero`` or a folder is refused without blocking),
and the size cap is enforced while reading, not only from the size the file claims. JSON is read
strictly: ``NaN``/``Infinity``, numbers that overflow a double (``1e999``), integers longer than
:data:`MAX_JSON_INT_DIGITS` and strings holding a lone surrogate are refused. Every problem becomes
the caller's one-line error naming the file; values quoted in messages are cut by :func:`shown`.

Writing: every file this project writes goes through :func:`atomic_write`, one convention for
all of them: write to a unique temporary name in the same folder, flush and ``fsync`` it, then
rename it over the target. A kill at any moment leaves either the old file or the new one,
never a torn one, and two writers never share a temporary file.
"""

from __future__ import annotations

import errno
import hashlib
import json
import math
import os
import re
import reprlib
import secrets
import stat
from contextlib import contextmanager
from typing import Callable, IO, Iterator

#: Longest integer (in digits) a JSON input may hold: a 256-bit seed has 78 digits and nothing
#: in these files needs more; Python itself refuses to parse over 4,300 digits with a traceback.
MAX_JSON_INT_DIGITS = 100
#: Longest quotation of a value in an error message (longer ones are cut with "...").
MAX_SHOWN_CHARS = 60
#: Bytes read at a time (the cap is checked after each read).
_CHUNK = 1 << 20

_REPR = reprlib.Repr()
_REPR.maxstring = _REPR.maxother = _REPR.maxlong = MAX_SHOWN_CHARS
_REPR.maxlist = _REPR.maxtuple = _REPR.maxdict = _REPR.maxset = 4
_REPR.maxlevel = 2


def shown(value) -> str:
    """``value`` as a short, one-line quotation for an error message (strings keep their quotes,
    control characters are escaped, anything long is cut)."""
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 4 * MAX_SHOWN_CHARS:
        return f"an integer of {value.bit_length()} bits"
    try:
        text = _REPR.repr(value)
    except Exception:  # a repr that fails (an integer too long to print inside a list, ...)
        text = f"a {type(value).__name__}"
    if len(text) > MAX_SHOWN_CHARS + 10:
        text = text[:MAX_SHOWN_CHARS] + "..."
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


def text_field(value, where: str, limit: int, error: type[Exception]) -> str:
    """A name read from a file: a string of at most ``limit`` printable characters; else ``error``
    with one line naming ``where``."""
    if not isinstance(value, str):
        raise error(f"{where}: expected a string, got {shown(value)}")
    if len(value) > limit:
        raise error(f"{where}: a name of {len(value)} characters (at most {limit})")
    if not value.isprintable():
        raise error(f"{where}: {shown(value)} holds control or unpaired characters")
    return value


def flag_field(value, where: str, error: type[Exception], default: bool = False) -> bool:
    """A JSON boolean read from a file (null or absent: ``default``); a string such as
    ``"false"``, which would read as true, raises ``error`` with one line naming ``where``."""
    if value is None:
        return default
    if not isinstance(value, bool):
        raise error(f"{where}: expected true or false, got {shown(value)}")
    return value


def display_name(path: str | os.PathLike) -> str:
    """The file name of ``path`` as messages show it: undecodable bytes replaced, control
    characters escaped, cut when long."""
    base = os.path.basename(os.fspath(path))
    if isinstance(base, str):  # undecodable bytes of a file name arrive as surrogate escapes
        try:
            base = base.encode("utf-8", "surrogateescape")
        except UnicodeEncodeError:
            base = base.encode("utf-8", "replace")
    base = base.decode("utf-8", "replace")
    base = "".join(c if c.isprintable() else repr(c)[1:-1] for c in base)
    return base if len(base) <= 4 * MAX_SHOWN_CHARS else base[:4 * MAX_SHOWN_CHARS] + "..."


def _open_regular(path, error: type[Exception], name: str) -> int:
    """A read-only descriptor of the regular file at ``path``; anything else raises ``error``.

    ``O_NONBLOCK`` keeps the open of a FIFO from waiting for a writer (it has no effect on the
    reads of a regular file)."""
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(path, flags)
    except OSError as exc:
        raise error(f"{name}: cannot read file ({exc.strerror or exc})") from None
    except (ValueError, TypeError) as exc:  # a path with a NUL byte, or not a path at all
        raise error(f"{name}: cannot read file ({exc})") from None
    mode = os.fstat(fd).st_mode
    if not stat.S_ISREG(mode):
        os.close(fd)
        what = ("a folder" if stat.S_ISDIR(mode) else "a FIFO" if stat.S_ISFIFO(mode)
                else "a device" if stat.S_ISCHR(mode) or stat.S_ISBLK(mode) else "a socket or other special file")
        raise error(f"{name}: not a regular file ({what})")
    return fd


def read_bytes(path: str | os.PathLike, max_bytes: int, error: type[Exception]) -> bytes:
    """The bytes of the regular file at ``path``, refused when larger than ``max_bytes`` (before
    reading when its size says so, and while reading when it grows); any problem raises
    ``error`` with one line naming the file."""
    name = display_name(path)
    fd = _open_regular(path, error, name)
    try:
        size = os.fstat(fd).st_size
        if size > max_bytes:
            raise error(f"{name}: file is {size} bytes, more than the {max_bytes} allowed")
        chunks, total = [], 0
        while True:
            chunk = os.read(fd, min(_CHUNK, max_bytes + 1 - total))
            if not chunk:
                return b"".join(chunks)
            chunks.append(chunk)
            total += len(chunk)
            if total > max_bytes:
                raise error(f"{name}: file holds more than the {max_bytes} bytes allowed")
    except OSError as exc:
        raise error(f"{name}: cannot read file ({exc.strerror or exc})") from None
    finally:
        os.close(fd)


def open_regular(path: str | os.PathLike, error: type[Exception]) -> IO[bytes]:
    """The regular file at ``path`` opened for binary reading (a FIFO, a device or a folder
    raises ``error`` with one line, without blocking), for readers that take a file object
    (``torch.load``, ``np.load``) and whose size is bounded otherwise."""
    fd = _open_regular(path, error, display_name(path))
    os.set_blocking(fd, True)
    return os.fdopen(fd, "rb")


#: Most members a zip file (a model file, a checkpoint) may list: a model has tens of tensors.
MAX_ZIP_MEMBERS = 100_000
#: Largest inflation a zip member may claim: ``torch.save`` stores its members uncompressed, so
#: any compression at all is unusual, and this much is a zip bomb.
MAX_ZIP_RATIO = 100


def check_zip(data: bytes | IO[bytes], name: str, max_inflated: int, error: type[Exception]) -> None:
    """Refuse, with one line from ``error``, a zip file whose directory claims more than
    ``max_inflated`` bytes in all, more than :data:`MAX_ZIP_MEMBERS` members, or a member
    inflating more than :data:`MAX_ZIP_RATIO` times; before anything is inflated. (A reader
    inflates a member to the size its directory entry claims, no further.) Not a zip: no-op,
    the reader that follows says what it is."""
    import io
    import zipfile

    source = io.BytesIO(data) if isinstance(data, (bytes, bytearray, memoryview)) else data
    start = source.tell()
    try:
        try:
            archive = zipfile.ZipFile(source)
        except (zipfile.BadZipFile, OSError, ValueError):
            return
        with archive:
            members = archive.infolist()
            if len(members) > MAX_ZIP_MEMBERS:
                raise error(f"{name}: a zip of {len(members)} members (at most {MAX_ZIP_MEMBERS})")
            total = 0
            for member in members:
                total += member.file_size
                if total > max_inflated:
                    raise error(f"{name}: its members inflate to more than the {max_inflated} bytes allowed")
                if member.file_size > MAX_ZIP_RATIO * max(member.compress_size, 1) and member.file_size > 1 << 20:
                    raise error(f"{name}: member {shown(member.filename)} inflates {member.file_size} bytes from "
                                f"{member.compress_size} (more than {MAX_ZIP_RATIO} times: a zip bomb)")
    finally:
        source.seek(start)


def read_head(path: str | os.PathLike, count: int) -> bytes:
    """The first ``count`` bytes of the regular file at ``path``; ``b""`` for anything else (a
    missing file, a FIFO, a device), without blocking."""
    class _No(Exception):
        pass

    try:
        fd = _open_regular(path, _No, "")
    except _No:
        return b""
    try:
        return os.read(fd, count)
    except OSError:
        return b""
    finally:
        os.close(fd)


class StrictJSONError(ValueError):
    """JSON that strict reading refuses; the message says why, in a few words."""


def _refuse_constant(text: str):
    raise StrictJSONError(f"{text} is not a JSON number")


def _finite_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise StrictJSONError(f"the number {shown(text)[1:-1]} is too large for a double")
    return value


def _bounded_int(text: str) -> int:
    digits = len(text.lstrip("-"))
    if digits > MAX_JSON_INT_DIGITS:
        raise StrictJSONError(f"an integer of {digits} digits, more than the {MAX_JSON_INT_DIGITS} read")
    return int(text)


#: A JSON escape of a UTF-16 surrogate (only such escapes can put a lone surrogate in a string).
_SURROGATE_ESCAPE = re.compile(r"\\u[dD][89a-fA-F]")


def _lone_surrogate(data) -> str | None:
    """Where the first string (or key) holding a lone surrogate is in ``data``, or None."""
    stack = [(data, "")]
    while stack:
        value, where = stack.pop()
        if isinstance(value, str):
            if any("\ud800" <= c <= "\udfff" for c in value):
                return where or "the top level"
        elif isinstance(value, dict):
            for k, v in value.items():
                if any("\ud800" <= c <= "\udfff" for c in k):
                    return f"{where}.{shown(k)}" if where else shown(k)
                stack.append((v, f"{where}.{k}" if where else k))
        elif isinstance(value, list):
            stack.extend((v, f"{where}[{i}]") for i, v in enumerate(value))
    return None


def strict_loads(text: str):
    """``json.loads`` of ``text``, refusing ``NaN``/``Infinity``, numbers a double cannot hold,
    integers of more than MAX_JSON_INT_DIGITS digits and strings with a lone surrogate: raises
    :class:`StrictJSONError` (or ``json.JSONDecodeError``, ``RecursionError``)."""
    try:
        data = json.loads(text, parse_constant=_refuse_constant, parse_float=_finite_float,
                          parse_int=_bounded_int)
    except ValueError as exc:
        if isinstance(exc, (StrictJSONError, json.JSONDecodeError)):
            raise
        raise StrictJSONError(str(exc).split(";")[0][:MAX_SHOWN_CHARS]) from None
    if _SURROGATE_ESCAPE.search(text):
        where = _lone_surrogate(data)
        if where is not None:
            raise StrictJSONError(f"{where}: a string holds a lone surrogate, which is not text")
    return data


def parse_json(raw: bytes, name: str, kind: str, error: type[Exception]):
    """Strict JSON (:func:`strict_loads`) of the UTF-8 bytes ``raw``; any problem raises
    ``error`` with one line naming ``name``."""
    try:
        return strict_loads(raw.decode("utf-8"))
    except StrictJSONError as exc:
        raise error(f"{name}: not a JSON {kind} ({exc})") from None
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        where = f" (line {exc.lineno}, column {exc.colno})" if isinstance(exc, json.JSONDecodeError) else ""
        raise error(f"{name}: not a JSON {kind}{where}") from None


def read_json_file(path: str | os.PathLike, max_bytes: int, kind: str, error: type[Exception]):
    """Parse the JSON file at ``path`` strictly; any problem raises ``error`` with one line
    naming the file.

    ``kind`` says what the file should be ("scenario file", "game record"); only a regular file
    of at most ``max_bytes`` is read.
    """
    name = display_name(path)
    return parse_json(read_bytes(path, max_bytes, error), name, kind, error)


def file_digest(path: str | os.PathLike) -> str:
    """The file's SHA-256, read in 1 MiB blocks (model files are megabytes)."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def atomic_write(path: str | os.PathLike, write: Callable[[IO[bytes]], None]) -> None:
    """Create or replace the file at ``path`` with what ``write(f)`` writes into the binary file
    ``f``: a unique temporary file beside it, fsynced, then renamed over ``path``.

    The temporary file is created with mode 0o666 and the kernel applies the umask, so a new file
    gets what ``open`` would give it without the process umask being read (reading it means
    setting it, which other threads would see). A regular file being replaced keeps its
    permission bits, never its setuid, setgid or sticky bits; a symlink planted at ``path`` is
    replaced by the file, and its target's mode is not copied."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = _new_temporary(folder, os.path.basename(path))
    try:
        mode = _replaced_mode(path)
        if mode is not None:
            os.fchmod(fd, mode)
        with os.fdopen(fd, "wb") as f:
            kept = _KeptWriteError(f)
            try:
                write(kept)
            except Exception as exc:
                if kept.error is not None:  # the disk's own error, not what a writer made of it
                    raise kept.error from None
                if isinstance(exc, RuntimeError) and _disk_full(folder):  # a short write on a full disk
                    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), path) from None
                raise
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


#: Free bytes below which a folder's disk counts as full when a writer failed there.
FULL_DISK_BYTES = 1 << 20


def _disk_full(folder: str) -> bool:
    try:
        info = os.statvfs(folder)
    except (OSError, AttributeError):
        return False
    return info.f_bavail * info.f_frsize < FULL_DISK_BYTES


class _KeptWriteError:
    """The file a writer is handed, keeping the OSError of a failed write: torch's zip writer
    turns a failed or short write into ``RuntimeError: ... unexpected pos``, which no caller can
    tell from a bug; :func:`atomic_write` raises the OSError itself instead (or ENOSPC, for a
    short write where the disk has no room left)."""

    def __init__(self, f):
        self._f = f
        self.error: OSError | None = None

    def write(self, data):
        try:
            return self._f.write(data)
        except OSError as exc:
            self.error = exc
            raise

    def __getattr__(self, name):
        return getattr(self._f, name)


def _new_temporary(folder: str, base: str) -> tuple[int, str]:
    """A new, unique file ``.BASE.XXXX.tmp`` in ``folder`` (mode 0o666 less the umask)."""
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0) | getattr(os, "O_NOFOLLOW", 0)
    for _ in range(100):
        tmp = os.path.join(folder, f".{base}.{secrets.token_hex(6)}.tmp")
        try:
            return os.open(tmp, flags, 0o666), tmp
        except FileExistsError:
            continue
    raise FileExistsError(f"no free temporary name for {base} in {folder}")  # pragma: no cover


def _replaced_mode(path: str) -> int | None:
    """The permission bits of the regular file at ``path`` (not a link's target), or None."""
    try:
        st = os.lstat(path)
    except OSError:
        return None
    return st.st_mode & 0o777 if stat.S_ISREG(st.st_mode) else None


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """:func:`atomic_write` of ``data``."""
    atomic_write(path, lambda f: f.write(data))


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """:func:`atomic_write` of ``text`` in UTF-8."""
    atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path: str | os.PathLike, data, indent: int | None = 1) -> None:
    """:func:`atomic_write` of ``data`` as JSON (strict: NaN and infinities are refused)."""
    atomic_write_text(path, json.dumps(data, indent=indent, allow_nan=False) + "\n")


class LockHeld(Exception):
    """Another process holds the lock :func:`exclusive_lock` asked for."""


#: Tries at a lock whose file another holder removed between our open and our lock.
LOCK_TRIES = 8


@contextmanager
def exclusive_lock(path: str | os.PathLike) -> Iterator[None]:
    """Hold an exclusive ``flock`` on the file ``path`` (made if missing), or raise
    :class:`LockHeld` at once; the file is removed when the lock is let go, so no empty lock
    file is left behind. Removing it is safe because a taker checks, once it holds the lock,
    that the file it locked is still the one at ``path`` (a holder may have removed it in
    between), and tries again if not. The lock is the kernel's: a killed holder holds it no
    longer. Without ``fcntl`` (not POSIX) there is no lock."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield
        return
    path = os.fspath(path)
    for _ in range(LOCK_TRIES):
        handle = open(path, "a")
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            raise LockHeld(path) from None
        try:
            same = os.path.samestat(os.fstat(handle.fileno()), os.stat(path))
        except FileNotFoundError:
            same = False
        if same:
            break
        handle.close()  # the holder before us removed it: lock the file now at the path
    else:  # pragma: no cover - eight holders in a row, each gone between our open and lock
        raise LockHeld(path)
    try:
        yield
    finally:
        try:
            os.remove(path)  # while still held: a taker that opened it finds it gone and retries
        except OSError:
            pass
        fcntl.flock(handle, fcntl.LOCK_UN)
        handle.close()
