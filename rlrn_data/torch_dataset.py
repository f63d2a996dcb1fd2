"""A torch ``Dataset`` over an rlrn dataset's shards, with a collate function, for ``DataLoader``s.

For users who bring their own training loop (as with L5Kit or trajdata)::

    from torch.utils.data import DataLoader, DistributedSampler
    from rlrn_data.torch_dataset import ShardDataset, collate

    ds = ShardDataset("data/default", "train", n_normal=3)           # every N_g of N_v = 3
    loader = DataLoader(ds, batch_size=256, shuffle=True, collate_fn=collate, num_workers=2)
    # under torchrun: DataLoader(ds, batch_size=256, sampler=DistributedSampler(ds), collate_fn=collate)

It is map-style (``len`` and integer indexing over ``0 .. len - 1``, stable across processes for one
dataset), so any sampler works. The split is read once into memory by :mod:`rlrn_data.reader` (the
shards checked against the manifest unless ``verify=False``); the heavy columns stay views of the
decompressed buffers and forked workers share them. A sample is a dict of numpy arrays, agents
padded to the largest N of the selected partitions (``agent_mask`` marks the real ones); ``collate``
stacks them into torch tensors and keeps ``sample_id``/``scene_id`` as lists of strings.

``rlrn-train fit`` does not use this: its in-process batcher (``SampleSet.batches``) gathers whole
batches at once, which is faster on a CPU. This module is the only one of ``rlrn_data`` that imports
torch (the ``[train]`` extra); ``rlrn-data`` itself never does.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np
import torch
from torch.utils.data import Dataset

from .reader import open_dataset

STRING_KEYS = ("sample_id", "scene_id")


class ShardDataset(Dataset):
    """Samples of one split (optionally some N_v / N_g) of the dataset at ``root``.

    ``dataset[i]``: a dict of numpy arrays: ``agent_hist`` (N, h, 5) float32, ``bev`` (N, H, W, 3) uint8,
    ``agent_mask`` (N,) bool, ``agent_is_ghost`` (N,) bool, ``route`` (P, 2) float32, ``route_command``,
    ``action`` (3,) float32 [steer, throttle, brake], ``action_if_ghosts_real`` (3,), ``hazard_agent``,
    ``expert_mode``, ``n_normal``, ``n_ghost``, ``seed`` (the job's: int64 scalars), and ``sample_id``,
    ``scene_id`` (str)."""

    def __init__(self, root: str | Path, split: str = "train", n_normal: int | Sequence[int] | None = None,
                 n_ghost: int | Sequence[int] | None = None, verify: bool = True):
        self.dataset = open_dataset(root, verify=verify)
        self.samples = self.dataset.load(split, n_normal=n_normal, n_ghost=n_ghost)
        self.split = split

    def __len__(self) -> int:
        return len(self.samples)

    def __getitem__(self, index: int) -> dict[str, Any]:
        if not -len(self) <= index < len(self):
            raise IndexError(f"sample {index} of a dataset of {len(self)}")
        rows = self.samples.gather(np.array([index % len(self)]))
        return {k: (str(v[0]) if k in STRING_KEYS else v[0]) for k, v in rows.items()}


def collate(samples: list[dict[str, Any]]) -> dict[str, Any]:
    """A batch of :class:`ShardDataset` samples: torch tensors with a leading batch dimension B, strings
    as lists. The same keys and shapes as ``SampleSet.batch`` (what the models take)."""
    if not samples:
        raise ValueError("collate of an empty list of samples")
    out: dict[str, Any] = {}
    for key in samples[0]:
        if key in STRING_KEYS:
            out[key] = [s[key] for s in samples]
        else:
            out[key] = torch.from_numpy(np.stack([np.asarray(s[key]) for s in samples]))
    return out
