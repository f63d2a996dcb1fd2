"""rlrn_data/torch_dataset.py: a map-style torch Dataset whose DataLoader batches equal the reader's."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch.utils.data import DataLoader, DistributedSampler

from rlrn_data.reader import open_dataset
from rlrn_data.torch_dataset import ShardDataset, collate


def test_dataloader_batches_equal_the_readers(tiny_dataset):
    ds = ShardDataset(tiny_dataset, "train")
    assert len(ds) == 72
    batch = next(iter(DataLoader(ds, batch_size=10, shuffle=False, collate_fn=collate)))
    want = open_dataset(tiny_dataset).load("train").batch(np.arange(10))
    assert set(batch) == set(want)
    for key, value in want.items():
        if isinstance(value, torch.Tensor):
            assert batch[key].dtype == value.dtype and torch.equal(batch[key], value), key
        else:
            assert batch[key] == value, key


def test_a_sample_has_the_documented_shapes(tiny_dataset):
    s = ShardDataset(tiny_dataset, "eval", n_normal=1)[0]
    N = 1 + 1 + 2
    assert s["bev"].shape == (N, 32, 32, 3) and s["agent_hist"].shape == (N, 8, 5)
    assert s["action"].shape == (3,) and isinstance(s["sample_id"], str)
    with pytest.raises(IndexError, match="sample 24 of a dataset of 24"):
        ShardDataset(tiny_dataset, "eval", n_normal=1)[24]


def test_distributed_sampler_splits_the_indices(tiny_dataset):
    ds = ShardDataset(tiny_dataset, "train", n_ghost=0)
    seen = []
    for rank in range(2):
        sampler = DistributedSampler(ds, num_replicas=2, rank=rank, shuffle=True, seed=3)
        for b in DataLoader(ds, batch_size=5, sampler=sampler, collate_fn=collate):
            seen += b["sample_id"]
    assert sorted(seen) == sorted(ds[i]["sample_id"] for i in range(len(ds)))


def test_collate_of_nothing_is_an_error():
    with pytest.raises(ValueError, match="empty list"):
        collate([])
