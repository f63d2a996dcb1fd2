"""rlrn_common.files: atomic writes leave the old file or the new one, never half of one, and no temporary."""

from __future__ import annotations

import hashlib
import os

import pytest

from rlrn_common.files import (Locked, WriteError, check_writable_dir, exclusive_lock, sha256_file, write_atomic,
                               write_json_atomic)


def test_write_atomic_text_bytes_and_json(tmp_path):
    p = tmp_path / "a.txt"
    write_atomic(p, "héllo")
    assert p.read_bytes() == "héllo".encode()
    write_atomic(p, b"\x00\x01")
    assert p.read_bytes() == b"\x00\x01"
    write_json_atomic(tmp_path / "b.json", {"x": [1, 2]})
    assert (tmp_path / "b.json").read_text() == '{\n  "x": [\n    1,\n    2\n  ]\n}\n'
    assert sorted(x.name for x in tmp_path.iterdir()) == ["a.txt", "b.json"]
    assert sha256_file(p) == hashlib.sha256(b"\x00\x01").hexdigest()


def test_a_failed_write_keeps_the_old_file_and_no_temporary(tmp_path, monkeypatch):
    p = tmp_path / "keep.txt"
    p.write_text("old")

    def full(*a, **k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "fsync", full)
    with pytest.raises(WriteError, match=f"disk full while writing {p}; nothing of it was kept"):
        write_atomic(p, "new")
    assert p.read_text() == "old" and [x.name for x in tmp_path.iterdir()] == ["keep.txt"]


def test_a_write_into_a_missing_folder_names_the_file(tmp_path):
    p = tmp_path / "nowhere" / "x.json"
    with pytest.raises(WriteError, match=f"cannot write {p} \\(No such file or directory\\)"):
        write_json_atomic(p, {})


def test_check_writable_dir(tmp_path):
    assert check_writable_dir(tmp_path / "new" / "deeper", "fit --out").is_dir()
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(WriteError, match=f"fit --out {f} is a file, not a folder"):
        check_writable_dir(f, "fit --out")
    with pytest.raises(WriteError, match="fit --cache /sys/rlrn-x is not a writable folder"):
        check_writable_dir("/sys/rlrn-x", "fit --cache")  # sysfs refuses new folders, even to root
    assert sorted(x.name for x in tmp_path.iterdir()) == ["file", "new"]  # no probe left


def test_exclusive_lock_refuses_a_second_holder_and_names_the_first(tmp_path):
    lock = tmp_path / "lock"
    with exclusive_lock(lock):
        assert lock.read_text() == str(os.getpid())
        with pytest.raises(Locked) as e:
            with exclusive_lock(lock):
                pass
        assert e.value.holder == str(os.getpid())
    with exclusive_lock(lock):  # free again
        pass
