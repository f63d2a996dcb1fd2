"""rlrn_data.storage: locations (folders and pyarrow.fs URIs), ObjectPath on an S3-compatible store
(moto's server), and the lease that locks a build on an object store."""

from __future__ import annotations

import json
import os
import pickle
import socket
import time
from pathlib import Path

import pytest

from rlrn_common.files import Locked
from rlrn_data import storage
from rlrn_data.storage import ObjectPath, location


def test_a_plain_path_and_a_file_uri_are_local_folders(tmp_path):
    assert location("data/tiny") == Path("data/tiny")
    assert location(f"file://{tmp_path}/x") == tmp_path / "x"
    assert location(tmp_path) is tmp_path


def test_an_unknown_scheme_is_one_line_naming_the_location():
    from rlrn_data.errors import ConfigError

    with pytest.raises(ConfigError, match=r"^OUT nosuch://b/x: pyarrow cannot open this URI \(.*\); a location is a "
                                           r"folder or a pyarrow.fs URI"):
        location("nosuch://b/x?secret=1", "OUT")


def test_an_s3_uri_is_named_without_its_query_or_keys(s3):
    uri = s3("ds")
    p = location(uri)
    assert isinstance(p, ObjectPath)
    bucket = uri.split("/")[2]
    assert str(p) == f"s3://{bucket}/ds" and p.uri == uri
    assert storage.redact("s3://AKIA:topsecret@bkt/x?endpoint_override=h:1") == "s3://bkt/x"
    assert storage.reopenable(p) == uri and location(storage.reopenable(p)) == p


def test_object_paths_read_write_list_and_glob_like_pathlib(s3, tmp_path):
    root = location(s3("ds"))
    assert not root.exists()
    (root / "data" / "train" / "p1").mkdir(parents=True, exist_ok=True)
    (root / "data/train/p1/a.parquet").write_bytes(b"abc")
    (root / "data/train/p1/.a.parquet.tmp").write_bytes(b"x")
    (root / "manifest.json").write_bytes(b"{}")
    assert root.is_dir() and (root / "manifest.json").is_file() and not (root / "data").is_file()
    assert (root / "data/train/p1/a.parquet").read_bytes() == b"abc"
    assert (root / "data/train/p1/a.parquet").stat().st_size == 3
    assert sorted(p.name for p in root.iterdir()) == ["data", "manifest.json"]
    rel = lambda ps: sorted(p.relative_to(root).as_posix() for p in ps)  # noqa: E731
    assert rel(root.glob("data/*/*/*.parquet")) == ["data/train/p1/a.parquet"]
    assert rel(root.glob("data/*/*/.*.tmp")) == ["data/train/p1/.a.parquet.tmp"]
    assert rel(root.glob("data/**/*.parquet")) == ["data/train/p1/a.parquet"]
    assert rel(root.glob("*.json")) == ["manifest.json"]
    # the same patterns give the same answers on a local folder
    local = tmp_path / "ds"
    (local / "data/train/p1").mkdir(parents=True)
    for name in ("data/train/p1/a.parquet", "data/train/p1/.a.parquet.tmp", "manifest.json"):
        (local / name).write_bytes(b"")
    for pattern in ("data/*/*/*.parquet", "data/*/*/.*.tmp", "data/**/*.parquet", "*.json"):
        assert rel(root.glob(pattern)) == sorted(p.relative_to(local).as_posix() for p in local.glob(pattern)), pattern
    # moves, hashes, copies between stores, removal
    storage.replace(root / "data/train/p1/.a.parquet.tmp", root / "data/train/p1/b.parquet")
    assert (root / "data/train/p1/b.parquet").read_bytes() == b"x" and not (root / "data/train/p1/.a.parquet.tmp").exists()
    assert storage.sha256(root / "data/train/p1/a.parquet") == storage.sha256(_write(tmp_path / "abc", b"abc"))
    storage.copy_file(root / "data/train/p1/a.parquet", tmp_path / "copy")
    storage.copy_file(tmp_path / "copy", root / "copy")
    assert (tmp_path / "copy").read_bytes() == (root / "copy").read_bytes() == b"abc"
    (root / "copy").unlink()
    (root / "copy").unlink(missing_ok=True)
    with pytest.raises(FileNotFoundError):
        (root / "copy").unlink()
    with pytest.raises(FileNotFoundError):
        (root / "copy").read_bytes()
    with pytest.raises(OSError, match="not empty"):
        (root / "data").rmdir()
    storage.remove_tree(root / "data")
    assert not (root / "data").exists() and (root / "manifest.json").exists()
    assert storage.free_bytes(root) is None and storage.free_bytes(tmp_path) > 0


def test_an_object_path_pickles_with_its_store(s3):
    p = location(s3("ds")) / "x"
    p.write_bytes(b"hello")
    q = pickle.loads(pickle.dumps(p))
    assert q == p and q.read_bytes() == b"hello" and q.uri == p.uri
    assert p.parent.name == "ds" and p in {q} and p.relative_to(p.parent).as_posix() == "x"
    assert [x.name for x in p.parents][:1] == ["ds"]


def _write(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


# -- the lease ----------------------------------------------------------------------------------

@pytest.fixture
def fast_lease(monkeypatch):
    monkeypatch.setattr(storage, "LEASE_SETTLE_S", 0.05)
    monkeypatch.setattr(storage, "LEASE_HEARTBEAT_S", 0.1)


def _held_by(path: ObjectPath, **fields) -> None:
    lease = {"holder": "pid 4242 on other-host", "host": "other-host", "pid": 4242, "token": "t",
             "heartbeat": time.time()} | fields
    path.write_bytes(json.dumps(lease).encode())


def test_a_lease_refuses_a_second_holder_and_is_gone_after(s3, fast_lease):
    path = location(s3("ds")) / ".rlrn" / "lock"
    with storage.lock(path):
        held = json.loads(path.read_bytes())
        assert held["pid"] == os.getpid() and held["host"] == socket.gethostname()
        with pytest.raises(Locked) as e:
            with storage.lock(path):
                pass
        assert f"pid {os.getpid()} on {socket.gethostname()}, its lease refreshed 0 s ago" in e.value.holder
        time.sleep(0.35)
        assert json.loads(path.read_bytes())["heartbeat"] > held["heartbeat"]  # refreshed while held
    assert not path.exists()


def test_a_lease_of_another_host_binds_until_its_ttl(s3, fast_lease, monkeypatch):
    path = location(s3("ds")) / "lock"
    _held_by(path)
    with pytest.raises(Locked, match="pid 4242 on other-host"):
        with storage.lock(path):
            pass
    _held_by(path, heartbeat=time.time() - storage.LEASE_TTL_S - 1)  # its holder stopped refreshing it
    with storage.lock(path):
        assert json.loads(path.read_bytes())["pid"] == os.getpid()


def test_a_lease_of_a_dead_process_of_this_host_is_free_at_once(s3, fast_lease):
    import subprocess
    import sys

    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    path = location(s3("ds")) / "lock"
    # a container that shares this host name but not its pids: its pid says nothing here, its lease binds
    _held_by(path, host=socket.gethostname(), pidns="pid:[1]", pid=int(dead.stdout))
    with pytest.raises(Locked, match="pid 4242 on other-host"):
        with storage.lock(path):
            pass
    _held_by(path, host=socket.gethostname(), pidns=storage._pid_namespace(), pid=int(dead.stdout))
    with storage.lock(path):
        assert json.loads(path.read_bytes())["pid"] == os.getpid()


def test_a_lease_taken_by_another_build_at_the_same_moment_gives_up(s3, fast_lease, monkeypatch):
    path = location(s3("ds")) / "lock"
    real = storage._Lease._write

    def racing(self):  # another build writes its lease right after ours
        real(self)
        _held_by(path)
    monkeypatch.setattr(storage._Lease, "_write", racing)
    with pytest.raises(Locked, match="pid 4242 on other-host, which took the lease at the same moment"):
        with storage.lock(path):
            pass


def test_ctrl_c_while_taking_a_lease_leaves_none(s3, monkeypatch):
    path = location(s3("ds")) / "lock"

    def interrupted(seconds):
        raise KeyboardInterrupt
    monkeypatch.setattr(storage.time, "sleep", interrupted)
    with pytest.raises(KeyboardInterrupt):
        with storage.lock(path):
            pass
    assert not path.exists()


def test_a_store_that_does_not_answer_is_a_store_error_not_a_free_lease(s3):
    p = location("s3://b/x?endpoint_override=127.0.0.1:1&scheme=http&region=us-east-1")
    with pytest.raises(storage.StoreError, match=r"^s3://b/x/lock: cannot read it \(.*\)$"):
        with storage.lock(p / "lock"):
            pass
    assert isinstance(storage.StoreError("x"), OSError)
