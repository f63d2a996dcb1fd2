"""rlrn_common.files: atomic writes leave the old file or the new one, never half of one, and no temporary."""

from __future__ import annotations

import hashlib
import os
import pathlib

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


def test_two_writers_of_one_file_never_share_a_temporary(tmp_path):
    """Parallel fits sharing a --cache, or two predicts to one file: with one fixed temporary name, 1,638 of
    4,000 writes failed. Each writer now has its own; every write succeeds, the file is one of them whole."""
    import multiprocessing as mp

    target = tmp_path / "shared.json"
    ctx = mp.get_context("spawn")
    with ctx.Pool(2) as pool:
        failures = pool.starmap(_write_many, [(str(target), "a" * 5000, 300), (str(target), "b" * 7000, 300)])
    assert failures == [0, 0]
    assert target.read_text() in ("a" * 5000, "b" * 7000)
    assert not list(tmp_path.glob(".*.tmp"))


def test_an_atomic_write_keeps_the_users_umask(tmp_path):
    import os
    import stat

    old = os.umask(0o027)
    try:
        write_atomic(tmp_path / "f.txt", "x")
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "f.txt").stat().st_mode) == 0o640


def _write_many(path: str, text: str, n: int) -> int:
    failures = 0
    for _ in range(n):
        try:
            write_atomic(path, text)
        except Exception:  # noqa: BLE001 - counted
            failures += 1
    return failures


# -- bounded reading of what someone hands us --------------------------------------------------------

def test_parse_json_says_what_is_wrong_in_one_line():
    from rlrn_common.files import MAX_JSON_DEPTH, parse_json

    def error(m):
        return ValueError(m)

    assert parse_json(b'{"a": "[[[["}', "w", error) == {"a": "[[[["}
    assert parse_json("[" * MAX_JSON_DEPTH + "]" * MAX_JSON_DEPTH, "w", error)
    for text, match in ((b"\xff", "w: not a UTF-8 text file"), ("{oops", r"w: not valid JSON \(.* line 1 column 2\)"),
                        ("1" * 5000, "w: a number too long to read"),
                        ("[" * (MAX_JSON_DEPTH + 1) + "]" * (MAX_JSON_DEPTH + 1), f"nested more than {MAX_JSON_DEPTH}"),
                        ("[" * 100_000 + "]" * 100_000, f"nested more than {MAX_JSON_DEPTH}")):
        with pytest.raises(ValueError, match=match):
            parse_json(text, "w", error)


def test_read_json_refuses_devices_fifos_folders_and_huge_files(tmp_path):
    from rlrn_common.files import read_json

    def error(m):
        return ValueError(m)

    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)  # opening it would block until a writer comes: it is never opened
    big = tmp_path / "big.json"
    big.write_text("[" + "0," * 600 + "0]")
    link = tmp_path / "zero.json"
    link.symlink_to("/dev/zero")
    for path, match in ((link, "not a regular file"), (fifo, "not a regular file"), (tmp_path, "not a regular file"),
                        (tmp_path / "none", "no such file"), (big, "1,203 bytes, more than the 1,000"),
                        (f"{tmp_path}/a\0b", "cannot read it")):
        with pytest.raises(ValueError, match=match):
            read_json(path, error, limit=1000)
    assert read_json(big, error) == [0] * 601


def test_an_output_path_that_is_not_utf8_is_refused(tmp_path, monkeypatch):
    import os

    from rlrn_common.files import refuse_non_utf8

    refuse_non_utf8(tmp_path / "fine-é", "OUT")  # UTF-8 text, accents included
    refuse_non_utf8(None, "OUT")
    with pytest.raises(WriteError, match=r"OUT .*\\xff: the path is not valid UTF-8"):
        refuse_non_utf8(os.fsdecode(b"\xff"), "OUT")
    odd = tmp_path / os.fsdecode(b"caf\xe9")  # Latin-1 bytes: the current folder, then a relative name
    odd.mkdir()
    monkeypatch.chdir(odd)
    with pytest.raises(WriteError, match=r"caf\\xe9/out: the path is not valid UTF-8"):
        refuse_non_utf8("out", "fit --out")


def test_a_failed_command_removes_only_the_empty_folders_it_made(tmp_path, monkeypatch):
    from rlrn_common.files import missing_ancestor, remove_empty_dirs

    monkeypatch.chdir(tmp_path)
    out = pathlib.Path("a/b/c")
    made = missing_ancestor(out)
    out.mkdir(parents=True)
    remove_empty_dirs(out, made)
    assert not pathlib.Path("a").exists()  # all three were ours
    pathlib.Path("base/old").mkdir(parents=True)  # a folder of before, reached through `..`
    odd = pathlib.Path("base/new/../old")
    made = missing_ancestor(odd)
    odd.mkdir(parents=True, exist_ok=True)
    remove_empty_dirs(odd, made)
    assert pathlib.Path("base/old").is_dir()  # once removed: `new/..` looked missing, so `old` looked ours
    pathlib.Path("keep").mkdir()
    made = missing_ancestor("keep/x")
    pathlib.Path("keep/x").mkdir()
    remove_empty_dirs("keep/x", made)
    assert pathlib.Path("keep").is_dir() and not pathlib.Path("keep/x").exists()
