"""Data-parallel training (rlrn_model/distributed.py, ``fit --ddp`` under torchrun, gloo on CPU)."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys

import numpy as np
import pytest

from rlrn_model import cli
from rlrn_model import distributed as D

SETTINGS = ["--set", "train.imitation.epochs=3", "--set", "train.trajectory_ae.epochs=2"]


@pytest.mark.parametrize("n, batch, world", [(54, 8, 2), (53, 8, 2), (10, 4, 3), (5, 4, 2)])
def test_the_ranks_batches_make_up_one_process_batches_of_the_global_size(n, batch, world):
    ranks = [D.rank_batches(n, batch, seed=7, group=D.Group(r, world)) for r in range(world)]
    single = D.rank_batches(n, batch * world, seed=7, group=D.SINGLE)
    assert all(len(r) == len(single) for r in ranks)  # every rank takes part in every step
    for k, (whole, _) in enumerate(single):
        parts = [ranks[r][k][0] for r in range(world)]
        assert sorted(np.concatenate(parts).tolist()) == sorted(whole.tolist())
        assert sum(ranks[r][k][1] for r in range(world)) == pytest.approx(1.0)
        np.testing.assert_array_equal(parts[0], whole[0::world])  # DistributedSampler's rank r: every world-th


def test_ddp_outside_torchrun_is_one_line(tiny_dataset, tmp_path, capsys, monkeypatch):
    for key in ("RANK", "WORLD_SIZE", "LOCAL_RANK", "MASTER_ADDR", "MASTER_PORT"):
        monkeypatch.delenv(key, raising=False)
    assert cli.main(["-q", "fit", "--model", "baseline", "--data", str(tiny_dataset), "--preset", "tiny", "--ddp",
                     "--out", str(tmp_path / "runs"), "--cache", str(tmp_path / "cache")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--ddp runs under torchrun (missing RANK" in err
    assert not (tmp_path / "runs").exists()


@pytest.mark.parametrize("timeout, match", [
    ("2", r"--ddp: rank 0 of WORLD_SIZE=2 could not join at 127.0.0.1:\d+ within 2 s \(.*\); start every rank"),
    ("0", r"RLRN_DDP_JOIN_TIMEOUT = '0' is out of range"),
    ("soon", r"RLRN_DDP_JOIN_TIMEOUT = 'soon' is out of range"),
])
def test_a_rank_whose_peers_never_come_stops_with_one_line(tiny_dataset, tmp_path, capsys, monkeypatch, timeout, match):
    """WORLD_SIZE=2 set by hand and no second rank: the wait once ended only with SIGKILL."""
    import socket
    import time

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    env = {"RANK": "0", "WORLD_SIZE": "2", "LOCAL_RANK": "0", "MASTER_ADDR": "127.0.0.1", "MASTER_PORT": str(port),
           "RLRN_DDP_JOIN_TIMEOUT": timeout}
    for key, value in env.items():
        monkeypatch.setenv(key, value)
    start = time.monotonic()
    assert cli.main(["-q", "fit", "--model", "baseline", "--data", str(tiny_dataset), "--preset", "tiny", "--ddp",
                     "--device", "cpu", "--out", str(tmp_path / "runs"), "--cache", str(tmp_path / "cache")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and re.search(match, err), err
    assert time.monotonic() - start < 60 and not (tmp_path / "runs").exists()


def _fit(tiny_dataset, root, run_id, batch, processes, *extra):
    args = ["-m", "rlrn_model.cli", "-q", "fit", "--model", "rlrn-t", "--data", str(tiny_dataset), "--preset", "tiny",
            "--out", str(root / "runs"), "--cache", str(root / f"cache-{run_id}"), "--device", "cpu",
            "--run-id", run_id, "--set", f"train.batch_size={batch}", *SETTINGS, *extra]
    if processes > 1:
        args = ["-m", "torch.distributed.run", "--standalone", "--nproc_per_node", str(processes), *args, "--ddp"]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    done = subprocess.run([sys.executable, *args], capture_output=True, text=True, timeout=600, env=env)
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads((root / "runs" / "rlrn-t" / run_id / "run.json").read_text()), done


def _curve(root, run_id):
    lines = (root / "runs" / "rlrn-t" / run_id / "metrics.jsonl").read_text().splitlines()
    return [(h["train_loss"], h["val_loss"]) for h in map(json.loads, lines) if "train_loss" in h]


@pytest.fixture(scope="module")
def two_ways(tiny_dataset, tmp_path_factory):
    root = tmp_path_factory.mktemp("ddp")
    ddp, out = _fit(tiny_dataset, root, "ddp", 8, 2)
    one, _ = _fit(tiny_dataset, root, "one", 16, 1)
    return root, ddp, one, out


def test_two_gloo_processes_give_the_loss_curve_of_one_with_the_doubled_batch(two_ways):
    root, ddp, one, _ = two_ways
    for stage in ("trajectory_ae", "scene_vae", "confidence"):
        np.testing.assert_allclose(ddp["stages"][stage]["epoch_losses"], one["stages"][stage]["epoch_losses"],
                                   rtol=2e-3)
    np.testing.assert_allclose(_curve(root, "ddp"), _curve(root, "one"), rtol=2e-3)
    assert ddp["train_samples"] == one["train_samples"] and ddp["status"] == "finished"


def test_rank_zero_alone_writes_and_speaks(two_ways):
    root, _, _, out = two_ways
    assert sorted(p.name for p in (root / "runs" / "rlrn-t").iterdir()) == ["ddp", "one"]
    names = sorted(p.name for p in (root / "runs" / "rlrn-t" / "ddp" / "checkpoints").iterdir())
    assert names and all(n.startswith("ckpt-e") for n in names)
    assert out.stdout.count("best epoch 3") == 1  # one summary line, from rank 0


def test_ddp_resume_finishes_the_same_run(two_ways, tiny_dataset):
    root, ddp, _, _ = two_ways
    run = root / "runs" / "rlrn-t" / "ddp"
    before = _curve(root, "ddp")
    for p in (run / "checkpoints").glob("ckpt-e0003*"):  # as if the run had been stopped after epoch 2
        p.unlink()
    again, _ = _fit(tiny_dataset, root, "ddp", 8, 2, "--resume")
    assert again["status"] == "finished" and again["epochs_done"] == 3
    np.testing.assert_allclose(_curve(root, "ddp"), before, rtol=1e-6)


def test_when_rank_zero_refuses_the_other_ranks_leave_with_one_line(two_ways, tiny_dataset):
    root, _, _, _ = two_ways
    args = ["-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2", "-m", "rlrn_model.cli", "-q", "fit",
            "--model", "rlrn-t", "--data", str(tiny_dataset), "--preset", "tiny", "--out", str(root / "runs"),
            "--cache", str(root / "cache-ddp"), "--device", "cpu", "--run-id", "ddp", "--set", "train.batch_size=8",
            *SETTINGS, "--ddp"]  # the run exists and --resume is not given: rank 0 refuses
    done = subprocess.run([sys.executable, *args], capture_output=True, text=True, timeout=300,
                          env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert done.returncode != 0
    assert "already holds a run; pass --resume" in done.stderr
    assert "rank 1: rank 0 stopped before training (rank 0 says why)" in done.stderr
    assert "gloo" not in done.stderr and "Connection closed" not in done.stderr  # no traceback of a lost peer
