"""rlrn_common.files: atomic writes leave the old file or the new one, never half of one, and no temporary."""

from __future__ import annotations

import hashlib
import os

import pytest

from rlrn_common.files import sha256_file, write_atomic, write_json_atomic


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
    with pytest.raises(OSError, match="No space"):
        write_atomic(p, "new")
    assert p.read_text() == "old" and [x.name for x in tmp_path.iterdir()] == ["keep.txt"]
