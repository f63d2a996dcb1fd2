"""A dataset on an object store: rlrn-data build / merge / validate / info with OUT an ``s3://`` URI (moto's
S3 server, reached over HTTP by the build, its pool workers and its Ray tasks). The shards are the bytes
of a local build; resume, the lease and the errors behave as on a folder."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from rlrn_data import build as B
from rlrn_data import reader, storage
from rlrn_data.cli import main
from rlrn_data.storage import location


def _files(root) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in root.glob("data/*/*/*.parquet")}


def _same_dataset(uri: str, local) -> None:
    remote = location(uri)
    assert _files(remote) == _files(local) and len(_files(local)) > 0
    assert json.loads((remote / "manifest.json").read_bytes()) == json.loads((local / "manifest.json").read_text())
    assert (remote / "README.md").read_bytes() == (local / "README.md").read_bytes()
    assert not list(remote.glob("data/*/*/.*.tmp")) and not (remote / ".rlrn" / "lock").exists()


@pytest.fixture(autouse=True)
def fast_lease(monkeypatch):
    monkeypatch.setattr(storage, "LEASE_SETTLE_S", 0.05)


def _upload(local, uri: str) -> None:
    root = location(uri)
    for p in sorted(local.rglob("*")):
        if p.is_file():
            storage.copy_file(p, root / p.relative_to(local).as_posix())


def test_a_build_into_s3_writes_the_bytes_of_a_local_build_and_reads_back(tiny_dataset, tiny_cfg, s3, capsys):
    uri = s3("tiny")
    B.build_dataset(tiny_cfg, uri, workers=1, progress=False, log=lambda m: None)
    _same_dataset(uri, tiny_dataset)
    a, b = reader.open_dataset(uri), reader.open_dataset(tiny_dataset)
    assert a.content_id == b.content_id and str(a.root) == uri.split("?")[0]
    x, y = a.load("train").arrays, b.load("train").arrays
    assert x.keys() == y.keys() and all(np.array_equal(x[k], y[k]) for k in x if x[k].dtype != object)
    assert main(["validate", uri]) == 0
    assert "valid" in capsys.readouterr().out
    assert main(["info", "--json", uri]) == 0
    assert json.loads(capsys.readouterr().out)["fingerprint"] == a.fingerprint


def test_a_pool_and_a_ray_build_into_s3_give_the_same_bytes(tiny_dataset, tiny_cfg, s3, tmp_path, monkeypatch):
    uri = s3("pool")
    B.build_dataset(tiny_cfg, uri, workers=2, progress=False, log=lambda m: None)
    _same_dataset(uri, tiny_dataset)
    pytest.importorskip("ray")
    marker = tmp_path / "killed"
    monkeypatch.setenv(B.RAY_KILL_ONCE_ENV, str(marker))  # one Ray worker dies mid-job and is retried
    uri = s3("ray")
    B.build_dataset(tiny_cfg, uri, workers=2, progress=False, log=lambda m: None, executor="ray")
    assert marker.is_file()
    _same_dataset(uri, tiny_dataset)


def test_a_build_into_s3_resumes_an_interrupted_one(tiny_dataset, tiny_cfg, s3):
    uri = s3("tiny")
    _upload(tiny_dataset, uri)
    root = location(uri)
    # as a driver killed after the train job, while the eval job was writing: no manifest, no eval record,
    # an eval temporary and an eval shard that no record lists
    (root / "manifest.json").unlink()
    for p in root.glob(".rlrn/jobs/eval-*.json"):
        p.unlink()
    shard = next(root.glob("data/eval/*/*.parquet"))
    storage.copy_file(shard, shard.with_name(f".{shard.name}.tmp"))
    logs = []
    B.build_dataset(tiny_cfg, uri, workers=1, progress=False, log=logs.append)
    assert any("resuming: 1 finished job(s) kept, 1 to run" in m for m in logs), logs
    _same_dataset(uri, tiny_dataset)


def _cli(*argv: str, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "rlrn_data.cli", *argv], capture_output=True, text=True,
                          timeout=300, **kw)


def test_a_driver_killed_mid_build_resumes_at_once_on_the_same_host(tiny_dataset, tiny_cfg, s3):
    uri = s3("tiny")
    root = location(uri)
    proc = subprocess.Popen([sys.executable, "-m", "rlrn_data.cli", "-q", "build", "--preset", "tiny", "--workers", "1",
                             "--out", uri], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 240
    while not any(root.glob(".rlrn/jobs/*.json")) and proc.poll() is None and time.time() < deadline:
        time.sleep(0.2)
    proc.send_signal(signal.SIGKILL)  # no cleanup: its lease and its temporaries stay behind
    proc.wait()
    assert (root / ".rlrn" / "lock").exists() and not (root / "manifest.json").exists()
    r = _cli("build", "--preset", "tiny", "--workers", "1", "--no-progress", "--out", uri)
    assert r.returncode == 0, r.stderr
    assert "resuming: 1 finished job(s) kept, 1 to run" in r.stderr
    _same_dataset(uri, tiny_dataset)


def test_a_build_held_by_another_host_is_refused_in_one_line(tiny_cfg, s3):
    uri = s3("tiny")
    lock = location(uri) / ".rlrn" / "lock"
    lock.write_bytes(json.dumps({"holder": "pid 7 on node-3", "host": "node-3", "pid": 7, "token": "t",
                                 "heartbeat": time.time()}).encode())
    r = _cli("build", "--preset", "tiny", "--out", uri)
    assert r.returncode == 3
    assert re.fullmatch(r"rlrn-data: error: OUT s3://\S+/tiny is being written by another build \(pid 7 on node-3, its "
                        r"lease refreshed \d+ s ago; a lease not refreshed for 120 s is free, lock s3://\S+/tiny/.rlrn/lock\); "
                        r"wait for it to finish or use another OUT\n", r.stderr), r.stderr
    assert sorted(p.relative_to(location(uri)).as_posix() for p in location(uri).glob("**/*")) == [".rlrn", ".rlrn/lock"]


@pytest.mark.parametrize("where, code, match", [
    ("s3://no-such-bucket/x?{q}", 3, r"OUT s3://no-such-bucket/x cannot be created \(.*Bucket 'no-such-bucket' not found"),
    ("nosuch://bucket/x", 2, r"OUT nosuch://bucket/x: pyarrow cannot open this URI"),
])
def test_an_unusable_uri_is_one_line_and_writes_nothing(where, code, match, s3):
    r = _cli("build", "--preset", "tiny", "--out", where.format(q=s3.query))
    assert r.returncode == code and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and re.search(match, r.stderr), r.stderr


def test_reading_a_missing_dataset_on_s3_is_one_line(s3, capsys):
    assert main(["validate", s3("nothing")]) == 3
    err = capsys.readouterr().err.strip()
    assert re.fullmatch(r"rlrn-data: error: dataset s3://\S+/nothing does not exist \(make it with .*\)", err), err


@pytest.fixture(scope="module")
def other(tmp_path_factory, tiny_cfg):
    """The tiny dataset of other seeds (for merges)."""
    out = tmp_path_factory.mktemp("other") / "tiny-b"
    cfg = tiny_cfg.with_overrides({"splits.train.seeds": [2], "splits.eval.seeds": [1002]})
    B.build_dataset(cfg, out, workers=1, progress=False, log=lambda m: None)
    return out


def test_merge_reads_and_writes_s3(tiny_dataset, other, s3, tmp_path):
    a, b, out = s3("a"), s3("b"), s3("merged")
    _upload(tiny_dataset, a)
    _upload(other, b)
    assert main(["-q", "merge", out, a, b]) == 0
    local = tmp_path / "merged"
    assert main(["-q", "merge", str(local), str(tiny_dataset), str(other)]) == 0
    assert _files(location(out)) == _files(local)
    m = json.loads((location(out) / "manifest.json").read_bytes())
    assert m["seeds"] == {"train": [1, 2], "eval": [1001, 1002]}
    assert [x["root"] for x in m["merged_from"]] == [str(location(a)), str(location(b))]
    assert main(["validate", out]) == 0
    assert os.environ["AWS_ACCESS_KEY_ID"] not in json.dumps(m)


def test_keys_in_the_uri_are_never_printed_or_recorded(tiny_dataset, s3):
    uri = s3("tiny").replace("s3://", "s3://AKIDINURI:Sekrit123@")
    r = _cli("build", "--preset", "tiny", "--workers", "1", "--no-progress", "--out", uri)
    assert r.returncode == 0, r.stderr
    assert "Sekrit123" not in r.stdout + r.stderr and "AKIDINURI" not in r.stdout + r.stderr
    root = location(uri)
    assert _files(root) == _files(tiny_dataset)
    assert all(b"Sekrit123" not in p.read_bytes() for p in root.glob("**/*.json"))
    assert b"Sekrit123" not in (root / "README.md").read_bytes()


# -- what a hostile test found ------------------------------------------------------------------

def test_rerunning_a_finished_build_and_adopting_a_copy_work_on_s3(tiny_dataset, tiny_cfg, s3):
    uri = s3("tiny")
    B.build_dataset(tiny_cfg, uri, workers=1, progress=False, log=lambda m: None)
    logs = []
    B.build_dataset(tiny_cfg, uri, workers=1, progress=False, log=logs.append)  # several job records, sorted
    assert any("resuming: 2 finished job(s) kept, 0 to run" in m for m in logs), logs
    _same_dataset(uri, tiny_dataset)
    copy = s3("copy")
    for p in sorted(tiny_dataset.rglob("*")):
        if p.is_file() and ".rlrn" not in p.parts:  # a dataset handed over without its build records
            storage.copy_file(p, location(copy) / p.relative_to(tiny_dataset).as_posix())
    logs.clear()
    B.build_dataset(tiny_cfg, copy, workers=1, progress=False, log=logs.append)
    assert any("adopting its 2 job(s)" in m for m in logs), logs


def test_a_store_that_fails_mid_build_is_one_line(tiny_cfg, s3, monkeypatch, capsys):  # s3: the credentials
    from moto.server import ThreadedMotoServer

    import pyarrow.fs as pafs

    server = ThreadedMotoServer(ip_address="127.0.0.1", port=0, verbose=False)
    server.start()
    host, port = server.get_host_and_port()
    pafs.S3FileSystem(endpoint_override=f"{host}:{port}", scheme="http", region="us-east-1",
                      allow_bucket_creation=True).create_dir("flaky")
    real = B.JobWriter.publish

    def store_goes_away(self, stats):
        server.stop()  # the store stops answering just as the first job publishes
        return real(self, stats)
    monkeypatch.setattr(B.JobWriter, "publish", store_goes_away)
    uri = f"s3://flaky/tiny?endpoint_override={host}:{port}&scheme=http&region=us-east-1"
    assert main(["build", "--preset", "tiny", "--workers", "1", "--no-progress", "--out", uri]) == 3
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert re.search(r"cannot publish job train-s000001 in s3://flaky/tiny \(.*\); run the build again to resume", err), err


def test_a_build_whose_out_was_taken_over_stops_and_cleans_nothing(tiny_cfg, s3, monkeypatch):
    from rlrn_data.errors import DatasetError

    uri = s3("tiny")
    root = location(uri)
    real = B.JobWriter.publish
    theirs = root / "data" / "eval" / "n_normal1_n_ghost0" / ".eval-s001001-000.parquet.theirs.tmp"

    def taken_over(self, stats):  # after the first job, while this build was stopped, another one took OUT
        record = real(self, stats)
        (root / ".rlrn" / "build.json").write_bytes(json.dumps({"build_id": "the-other-build"}).encode())
        theirs.write_bytes(b"the other build's shard, half written")
        monkeypatch.setattr(B.JobWriter, "publish", real)
        return record
    monkeypatch.setattr(B.JobWriter, "publish", taken_over)
    with pytest.raises(DatasetError, match=r"was taken over by another build while this one ran .*; job eval-s001001 "
                                           r"publishes nothing, the other build finishes the dataset"):
        B.build_dataset(tiny_cfg, uri, workers=1, progress=False, log=lambda m: None)
    assert theirs.read_bytes() == b"the other build's shard, half written"  # its cleanup did not run
    assert json.loads((root / ".rlrn" / "build.json").read_bytes()) == {"build_id": "the-other-build"}
    assert not list(root.glob("data/eval/*/*.parquet")) and not (root / "manifest.json").exists()
    assert [p.name for p in root.glob(".rlrn/jobs/*.json")] == ["train-s000001.json"]  # published before


def test_a_merge_refused_by_the_lock_leaves_out_as_it_was(tiny_dataset, other, s3, monkeypatch, capsys):
    from rlrn_data import merge as M

    a, b, out = s3("a"), s3("b"), s3("merged")
    _upload(tiny_dataset, a)
    _upload(other, b)
    root = location(out)

    def another_merge_got_there_first(where, fingerprint):  # both found OUT empty; the other took the lock first
        (root / ".rlrn" / "lock").write_bytes(json.dumps({"holder": "pid 9 on node-2", "host": "node-2", "pid": 9,
                                                          "token": "t", "heartbeat": time.time()}).encode())
        (root / "README.md").write_bytes(b"the other merge's card")
        return True, False
    monkeypatch.setattr(M, "_check_out", another_merge_got_there_first)
    assert main(["merge", out, a, b]) == 3
    assert "is being written by another build (pid 9 on node-2" in capsys.readouterr().err
    assert (root / "README.md").read_bytes() == b"the other merge's card" and (root / ".rlrn" / "lock").is_file()


@pytest.mark.parametrize("where, match", [
    ("s3://b//x", r"OUT s3://b//x: its path has an empty, '\.' or '\.\.' part; an object store takes them literally"),
    ("s3://b/./x", r"OUT s3://b/\./x: its path has an empty"),
    ("s3://b/up/../x?region=us-east-1", r"OUT s3://b/up/\.\./x: its path has an empty"),
    ("s3:/b/x", r"OUT s3:/b/x: a URI needs two slashes \(s3://\.\.\.\); for a local folder of that name write \./s3:/b/x"),
    ("s4://AKIDX:Sekrit9@b/x", r"OUT s4://b/x: pyarrow cannot open this URI"),
])
def test_odd_uris_are_one_line_and_create_nothing(where, match, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["build", "--preset", "tiny", "--out", where]) == 2  # a usage mistake, as --out '' is
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and re.search(match, err), err
    assert "Sekrit9" not in err and "AKIDX" not in err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("argv, what", [
    (["show", "{uri}", "--out", "s3://b/KEY.png"], "show --out"),
])
def test_a_uri_for_a_local_output_is_refused(argv, what, tiny_dataset, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main([a.format(uri=str(tiny_dataset)) for a in argv]) == 3
    err = capsys.readouterr().err.strip()
    assert re.fullmatch(rf"rlrn-data: error: {what} s3://b/KEY.png: outputs are written to a local folder; a URI is "
                        rf"for datasets only \(--data, rlrn-data build --out\)", err), err
    assert list(tmp_path.iterdir()) == []


def test_the_hints_in_messages_keep_the_store_s_options(tiny_dataset, s3, capsys):
    uri = s3("tiny")
    _upload(tiny_dataset, uri)
    shard = next(location(uri).glob("data/train/*/*.parquet"))
    shard.write_bytes(b"not parquet")
    assert main(["info", uri]) == 3
    err = capsys.readouterr().err
    assert f"run `rlrn-data validate '{uri}'`" in err, err


def test_commands_that_read_s3_exit_cleanly(tiny_dataset, s3):
    """The AWS SDK is shut down before the interpreter: without it, `info` on S3 aborted after printing
    its answer (exit 134) in 9 of 25 runs."""
    uri = s3("tiny")
    _upload(tiny_dataset, uri)
    for _ in range(8):
        r = _cli("info", uri)
        assert r.returncode == 0 and "terminate called" not in r.stderr, (r.returncode, r.stderr)
