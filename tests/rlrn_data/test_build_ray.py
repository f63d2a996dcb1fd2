"""rlrn-data build --executor ray (a local Ray of 2 CPUs): the same bytes as the local pool, a killed
worker's job retried, a build resumed from an interrupted one."""

from __future__ import annotations

import json
import re
import shutil

import pytest

from rlrn_data import build as B
from rlrn_data.cli import main
from rlrn_data.errors import RlrnDataError

pytest.importorskip("ray")


def _files(root):
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted((root / "data").rglob("*.parquet"))}


def _same_dataset(a, b):
    assert _files(a) == _files(b) and len(_files(a)) > 0
    ma, mb = (json.loads((x / "manifest.json").read_text()) for x in (a, b))
    assert ma == mb


def test_a_ray_build_writes_the_bytes_of_a_local_build(tiny_dataset, tiny_cfg, tmp_path):
    out = tmp_path / "ray"
    B.build_dataset(tiny_cfg, out, workers=2, progress=False, log=lambda m: None, executor="ray")
    _same_dataset(out, tiny_dataset)
    assert not list(out.rglob("*.tmp"))


def test_a_killed_ray_worker_is_retried(tiny_dataset, tiny_cfg, tmp_path, monkeypatch):
    marker = tmp_path / "killed"
    monkeypatch.setenv(B.RAY_KILL_ONCE_ENV, str(marker))  # the first job's worker dies once
    out = tmp_path / "ray"
    B.build_dataset(tiny_cfg, out, workers=2, progress=False, log=lambda m: None, executor="ray")
    assert marker.is_file()  # a worker did die mid-job
    _same_dataset(out, tiny_dataset)


def test_a_ray_build_resumes_an_interrupted_one(tiny_dataset, tiny_cfg, tmp_path):
    out = tmp_path / "ray"
    shutil.copytree(tiny_dataset, out)
    # as a driver killed after the train job: that job's record and shards, no eval, no manifest
    (out / "manifest.json").unlink()
    for p in (out / ".rlrn" / "jobs").glob("eval-*.json"):
        p.unlink()
    shutil.rmtree(out / "data" / "eval")
    logs = []
    B.build_dataset(tiny_cfg, out, workers=2, progress=False, log=logs.append, executor="ray")
    assert any("resuming: 1 finished job(s) kept, 1 to run" in m for m in logs), logs
    _same_dataset(out, tiny_dataset)


@pytest.mark.parametrize("argv, match", [
    (["--executor", "spark"], r"--executor 'spark' is not an executor \(known: local, ray\)"),
    (["--ray-address", "auto"], r"--ray-address needs --executor ray"),
    (["--executor", "ray", "--ray-address", "127.0.0.1:1"],
     r"--ray-address 127.0.0.1:1: cannot join the Ray cluster \(nothing answers at 127.0.0.1:1"),
    (["--executor", "ray", "--ray-address", "head"], r"--ray-address head: expected HOST:PORT, ray://HOST:PORT or auto"),
])
def test_bad_executor_arguments_are_one_line(tmp_path, capsys, argv, match):
    import re

    assert main(["build", "--preset", "tiny", "--out", str(tmp_path / "x"), *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and re.search(match, err), err
    assert not (tmp_path / "x").exists()


def test_without_ray_the_message_says_how_to_install_it(tiny_cfg, tmp_path, monkeypatch):
    import builtins

    real = builtins.__import__

    def no_ray(name, *a, **k):
        if name == "ray":
            raise ImportError("No module named 'ray'")
        return real(name, *a, **k)
    monkeypatch.setattr(builtins, "__import__", no_ray)
    with pytest.raises(RlrnDataError, match=r"--executor ray needs Ray: pip install '\.\[ray\]'"):
        B.build_dataset(tiny_cfg, tmp_path / "x", workers=1, progress=False, log=lambda m: None, executor="ray")


def test_a_killed_ray_driver_resumes_with_the_same_command(tiny_dataset, tmp_path):
    """SIGKILL: no cleanup at all. Its Ray may finish a task after it died; the next build resumes
    from the job records and writes the bytes of an uninterrupted build."""
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "ray"
    argv = [sys.executable, "-m", "rlrn_data.cli", "build", "--preset", "tiny", "--executor", "ray", "--workers", "2",
            "--no-progress", "--out", str(out)]
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.time() + 240
    while not list(out.glob(".rlrn/jobs/*.json")) and proc.poll() is None and time.time() < deadline:
        time.sleep(0.1)
    assert proc.poll() is None, "the build ended before it could be killed"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not (out / "manifest.json").exists()
    r = subprocess.run(argv, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert re.search(r"resuming: [12] finished job\(s\) kept", r.stderr), r.stderr
    _same_dataset(out, tiny_dataset)
