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
