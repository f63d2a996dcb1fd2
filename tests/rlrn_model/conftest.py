"""Fixtures of the rlrn_model tests: synthetic data with exactly the reader's keys, dtypes and shapes.

Nothing here needs SUMO or the dataset generator; :mod:`rlrn_model.synthetic` implements the
``open_dataset`` interface (``root``, ``fingerprint``, ``info``, ``count``, ``load``) in numpy.
"""

from __future__ import annotations

import pytest
import torch

from rlrn_model.config import PRESETS, for_dataset
from rlrn_model.synthetic import SyntheticDataset


@pytest.fixture(scope="session", autouse=True)
def _cpu_settings():
    """Flush denormals as fit() does, and one intra-op thread: the tests' tensors are tiny, and two
    OpenMP threads on a busy 2-core machine stall at barriers (a 10-step LSTM fit took 3 s, not 0.03 s)."""
    threads = torch.get_num_threads()
    torch.set_flush_denormal(True)
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)
    torch.set_flush_denormal(False)


@pytest.fixture(scope="session")
def synthetic_dataset() -> SyntheticDataset:
    """train: N_v = 3 x N_g 0..2; eval: N_v 1, 3 x N_g 0..2; 32 px BEVs, 24 scenes per partition."""
    return SyntheticDataset(partitions={"train": [(3, 0), (3, 1), (3, 2)],
                                        "eval": [(1, 0), (1, 2), (3, 0), (3, 1)]},
                            samples_per_partition=24, bev_size=32, seed=0)


@pytest.fixture(scope="session")
def tiny_model_cfg(synthetic_dataset):
    return for_dataset(PRESETS["tiny"].model, synthetic_dataset.info)


@pytest.fixture()
def batch(synthetic_dataset) -> dict:
    """8 samples of the train split mixing N = 4, 5, 6 real agents (padded to N = 6)."""
    torch.manual_seed(0)
    return next(synthetic_dataset.load("train").batches(batch_size=8, shuffle=True, seed=3))


def contract_check(batch: dict) -> None:
    """Assert the reader contract's keys, dtypes and shapes on a batch."""
    b, n, h, _ = batch["agent_hist"].shape
    assert batch["agent_hist"].dtype == torch.float32 and batch["agent_hist"].shape[-1] == 5
    assert batch["agent_mask"].dtype == torch.bool and batch["agent_mask"].shape == (b, n)
    assert batch["agent_is_ghost"].dtype == torch.bool and batch["agent_is_ghost"].shape == (b, n)
    assert batch["bev"].dtype == torch.uint8 and batch["bev"].shape[:2] == (b, n) and batch["bev"].shape[-1] == 3
    assert batch["route"].dtype == torch.float32 and batch["route"].shape[0] == b and batch["route"].shape[-1] == 2
    assert batch["route_command"].dtype == torch.int64 and batch["route_command"].shape == (b,)
    assert batch["action"].dtype == torch.float32 and batch["action"].shape == (b, 3)
    for key in ("n_normal", "n_ghost"):
        assert batch[key].dtype == torch.int64 and batch[key].shape == (b,)
    for key in ("sample_id", "scene_id"):
        assert isinstance(batch[key], list) and len(batch[key]) == b


@pytest.fixture()
def check_contract():
    return contract_check


def pad_agents(batch: dict, n: int, junk: float = 7.0) -> dict:
    """``batch`` padded to ``n`` agents, the new rows filled with junk (mask False)."""
    out = dict(batch)
    b, n0 = batch["agent_mask"].shape
    extra = n - n0
    out["agent_hist"] = torch.cat([batch["agent_hist"],
                                   torch.full((b, extra, *batch["agent_hist"].shape[2:]), junk)], 1)
    out["agent_mask"] = torch.cat([batch["agent_mask"], torch.zeros(b, extra, dtype=torch.bool)], 1)
    out["agent_is_ghost"] = torch.cat([batch["agent_is_ghost"], torch.zeros(b, extra, dtype=torch.bool)], 1)
    out["bev"] = torch.cat([batch["bev"], torch.full((b, extra, *batch["bev"].shape[2:]), 200, dtype=torch.uint8)], 1)
    return out


@pytest.fixture()
def pad():
    return pad_agents


@pytest.fixture(scope="session")
def tiny_run(tiny_dataset, tmp_path_factory):
    """A one-epoch cil-net run on the real tiny dataset (read-only for tests)."""
    from rlrn_model import cli

    root = tmp_path_factory.mktemp("tiny-run")
    assert cli.main(["-q", "fit", "--model", "cil-net", "--data", str(tiny_dataset), "--preset", "tiny", "--out",
                     str(root / "runs"), "--cache", str(root / "cache"), "--device", "cpu",
                     "--set", "train.imitation.epochs=1"]) == 0
    return next((root / "runs" / "cil-net").iterdir())
