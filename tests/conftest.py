"""Shared fixtures: the tiny dataset, built once per test session from the committed tiny scenario."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from rlrn_data.config import get_preset


@pytest.fixture(scope="session")
def tiny_cfg():
    return get_preset("tiny")


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory, tiny_cfg) -> Path:
    """A finished tiny dataset (read-only for tests: copy it before changing anything)."""
    from rlrn_data.build import build_dataset

    out = tmp_path_factory.mktemp("data") / "tiny"
    build_dataset(tiny_cfg, out, workers=1, progress=False, log=lambda m: None)
    return out


def _replay_expert(root, cfg, split: str = "train") -> int:
    """Replay the expert on every N_g = 0 row of ``root`` whose hazard is among its agents (or that had none)
    and assert its label is the expert's decision in the recorded state; returns the rows checked."""
    import numpy as np

    from rlrn_data.agents.expert import ExpertState, decide
    from rlrn_data.agents.observation import observation_from_samples
    from rlrn_data.reader import open_dataset

    t = open_dataset(root).columns(split, [
        "sample_id", "n_agents", "agent_hist", "agent_size", "agent_is_ghost", "ego_speed", "speed_limit",
        "expert_path", "expert_state", "expert_state_count", "throttle", "brake", "hazard_agent", "hazard_gap",
        "n_ghost"], n_ghost=0).to_pylist()
    checked = 0
    for r in t:
        if not (r["hazard_agent"] >= 0 or np.isnan(r["hazard_gap"])):
            continue  # it reacted to a vehicle beyond R: not replayable from the row
        use = np.array([[i > 0 for i in range(r["n_agents"])]])
        obs = observation_from_samples(np.array([r["ego_speed"]], np.float32), np.array([r["speed_limit"]], np.float32),
                                       np.array([r["expert_path"]], np.float32),
                                       np.array([r["agent_hist"]], np.float32), np.array([r["agent_size"]], np.float32),
                                       use, cfg.sampling.route_spacing, cfg.expert, cfg.sampling.history_interval)
        d = decide(obs, ExpertState(np.array([r["expert_state"]], np.float32), np.array([r["expert_state_count"]])),
                   cfg.expert, cfg.sim.step_length, cfg.labels)
        assert (float(d.throttle[0]), float(d.brake[0])) == (r["throttle"], r["brake"]), r["sample_id"]
        checked += 1
    return checked


@pytest.fixture(scope="session")
def replay_expert():
    """``replay_expert(root, cfg, split="train")``: every replayable N_g = 0 row's label is the expert's
    decision in its recorded state (assert); returns how many rows were checked."""
    return _replay_expert


@pytest.fixture
def tiny_copy(tiny_dataset, tmp_path) -> Path:
    """A private copy of the tiny dataset that a test may damage."""
    dst = tmp_path / "tiny"
    shutil.copytree(tiny_dataset, dst)
    return dst


@pytest.fixture
def disk_full_at(monkeypatch):
    """``disk_full_at(NAME, ...)``: every atomic write of a file named NAME fails with ENOSPC (the disk
    fills up exactly there); other writes go through. ``disk_full_at.names.clear()`` frees the disk."""
    import errno

    from rlrn_common import files

    real = files._write_file
    names: set[str] = set()

    def write(path, blob):
        if path.name.removeprefix(".").removesuffix(".tmp").rsplit(".", 1)[0] in names:  # .NAME.<random>.tmp
            with open(path, "wb") as fh:  # a partial temporary, as a real full disk leaves it
                fh.write(blob[: len(blob) // 2])
            raise OSError(errno.ENOSPC, "No space left on device")
        real(path, blob)

    monkeypatch.setattr(files, "_write_file", write)

    def fill(*n: str) -> None:
        names.update(n)
    fill.names = names
    return fill


@pytest.fixture(scope="session")
def s3():
    """An S3-compatible store for the tests (rlrn_data.local_s3: moto's server on localhost). ``s3(prefix)``
    makes a new bucket and returns the ``s3://`` URI of ``prefix`` in it, with the endpoint in its query."""
    from rlrn_data.local_s3 import local_s3

    with local_s3("AKIDRLRNTEST", "rlrn-secret-in-env", bucket_prefix="rlrn-test") as store:
        yield _S3(store)


class _S3:
    def __init__(self, store):
        self.query, self.admin, self._store = store.query, store.admin, store

    def __call__(self, prefix: str = "ds") -> str:
        return self._store.uri(prefix)


@pytest.fixture
def edit_shard():
    """``edit_shard(root, fn, pattern)``: replace the first shard matching ``pattern`` by ``fn(its table)`` and
    fix its manifest entry (bytes, sha256), so that only the checks of the values can fail; returns its
    path. ``edit_shard.set(table, name, values)`` replaces one column, keeping its field."""
    import json

    import pyarrow as pa
    import pyarrow.parquet as pq

    from rlrn_common.files import sha256_file

    def edit(root, fn, pattern="data/train/*/*.parquet"):
        p = sorted(root.glob(pattern))[0]
        pq.write_table(fn(pq.read_table(p)), p, compression="zstd")
        m = json.loads((root / "manifest.json").read_text())
        rel = p.relative_to(root).as_posix()
        for s in m["shards"]:
            if s["path"] == rel:
                s["bytes"], s["sha256"] = p.stat().st_size, sha256_file(p)
        (root / "manifest.json").write_text(json.dumps(m))
        return p

    def set_column(t, name, values):
        i = t.schema.get_field_index(name)
        return t.set_column(i, t.schema.field(i), pa.array(values, type=t.schema.field(i).type))

    edit.set = set_column
    return edit
