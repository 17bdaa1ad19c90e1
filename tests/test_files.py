"""Atomic writes: the old file or the new one, never a torn one, no leftovers, ordinary modes."""

import os

import pytest

from atlatl_marl.files import atomic_write, atomic_write_json, atomic_write_text


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    path = tmp_path / "out.txt"
    atomic_write_text(path, "old")

    def half_then_fail(f):
        f.write(b"new, half wri")
        raise OSError("disk full")

    with pytest.raises(OSError):
        atomic_write(path, half_then_fail)
    assert path.read_text() == "old"
    assert os.listdir(tmp_path) == ["out.txt"]


def test_new_files_get_the_umasks_mode_and_replaced_files_keep_theirs(tmp_path):
    umask = os.umask(0o022)
    try:
        new = tmp_path / "new.json"
        atomic_write_json(new, {"a": 1})
        assert new.stat().st_mode & 0o777 == 0o644
        os.chmod(new, 0o600)
        atomic_write_json(new, {"a": 2})
        assert new.stat().st_mode & 0o777 == 0o600 and new.read_text().strip().endswith("}")
    finally:
        os.umask(umask)


def test_json_refuses_what_is_not_json(tmp_path):
    with pytest.raises(ValueError):
        atomic_write_json(tmp_path / "x.json", {"score": float("inf")})
    assert not os.listdir(tmp_path)


def test_an_exclusive_lock_is_refused_while_held_and_leaves_no_file(tmp_path):
    """A second taker is refused at once; the lock file is gone once let go (empty .run.lock,
    .league.lock and .sweep.lock files were left in every output folder), and a file left
    by an earlier holder is taken over."""
    from atlatl_marl.files import LockHeld, exclusive_lock

    path = tmp_path / ".x.lock"
    with exclusive_lock(path):
        assert path.exists()
        with pytest.raises(LockHeld):
            with exclusive_lock(path):
                pass
    assert not path.exists()
    path.write_text("")  # as an older version left it
    with exclusive_lock(path):
        pass
    assert list(tmp_path.iterdir()) == []


def test_a_lock_whose_file_was_removed_under_the_taker_is_taken_on_the_new_file(tmp_path, monkeypatch):
    """The holder before removed the file between the taker's open and its lock: the taker
    locks the file now at the path, so two takers can never hold two files of one name."""
    import builtins

    from atlatl_marl import files

    path = tmp_path / ".x.lock"
    real_open = builtins.open
    opened = []

    def open_then_lose_it(name, *args, **kwargs):
        handle = real_open(name, *args, **kwargs)
        if os.fspath(name) == os.fspath(path) and not opened:
            os.remove(name)  # as a holder that lets go right after this open
        opened.append(handle)
        return handle

    monkeypatch.setattr(builtins, "open", open_then_lose_it)
    with files.exclusive_lock(path):
        assert len(opened) == 2 and os.path.samestat(os.fstat(opened[-1].fileno()), os.stat(path))
    assert not path.exists()
