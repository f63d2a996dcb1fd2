"""Data-parallel training under ``torchrun`` (``rlrn-train fit --ddp``): one process per device.

Every process (rank) holds the whole in-memory sample set and the same model. Each step:

* **indexing** — DistributedSampler's: the epoch's permutation (a function of the stage seed and
  epoch alone, the same on every rank), of which rank r takes every ``world``-th index from r
  (:func:`rank_batches`), in batches of ``train.batch_size``. The union of the ranks' k-th batches
  is the k-th batch of one process with ``batch_size x world``; there is no padding;
* **gradients** — each rank's gradient is weighted by its share of the global batch and the
  weighted gradients are summed over the ranks (one all-reduce of the flattened gradients,
  :func:`average_gradients`), so every rank takes the step one process would take on the global
  batch, and the parameters and Adam states stay equal on every rank;
* **outputs** — rank 0 alone writes the run folder (config, checkpoints, metrics, run record) and
  the stage 1-2 cache; the other ranks read them (a resumed run loads the same checkpoint on every
  rank). Whether a cached stage is used is rank 0's decision, broadcast, so all ranks take the same
  branch.

**Joining.** The ranks meet at ``MASTER_ADDR:MASTER_PORT`` (``env://``). A rank whose peers never come
(``WORLD_SIZE=2`` set by hand, a peer that crashed at start) waits at most ``RLRN_DDP_JOIN_TIMEOUT``
seconds (default 300), then stops with one line: the C++ wait does not see SIGTERM, so an endless wait
needed SIGKILL. The collectives keep torch's 30 minutes: rank 0 may build the stage 1-2 cache while the
others wait.

CPU runs use the gloo backend (the tests: 2 processes on tiny data give the loss curve of one
process with the doubled batch size), CUDA runs NCCL with one GPU per rank (``LOCAL_RANK``).
Without ``--ddp`` nothing here is used.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from datetime import timedelta

import numpy as np
import torch
import torch.distributed as dist

from .errors import ConfigError


@dataclass(frozen=True)
class Group:
    """The process group of this run: rank, world size; ``world == 1`` is a plain run."""

    rank: int = 0
    world: int = 1
    device: str = "cpu"  # where the collectives' tensors live (NCCL needs them on the GPU)

    @property
    def main(self) -> bool:
        return self.rank == 0

    @property
    def active(self) -> bool:
        return self.world > 1


SINGLE = Group()
JOIN_TIMEOUT = 300.0  # [s] default of RLRN_DDP_JOIN_TIMEOUT: how long a rank waits for the others to join
COLLECTIVE_TIMEOUT = timedelta(minutes=30)  # torch's default for a collective (a rank waits for rank 0's cache)


def join_timeout() -> float:
    """RLRN_DDP_JOIN_TIMEOUT [s], checked: a positive, finite number."""
    raw = os.environ.get("RLRN_DDP_JOIN_TIMEOUT", str(JOIN_TIMEOUT))
    try:
        value = float(raw)
    except ValueError:
        value = math.nan
    if not 0 < value < 1e7:
        raise ConfigError(f"--ddp: RLRN_DDP_JOIN_TIMEOUT = {raw!r} is out of range (allowed: seconds > 0, finite)")
    return value


def init_from_env(device: str) -> tuple[Group, str]:
    """Join the group that ``torchrun`` describes (RANK, WORLD_SIZE, LOCAL_RANK, MASTER_ADDR/PORT);
    returns the group and the device of this rank (``cuda:LOCAL_RANK`` when CUDA is used)."""
    missing = [k for k in ("RANK", "WORLD_SIZE", "LOCAL_RANK", "MASTER_ADDR", "MASTER_PORT") if k not in os.environ]
    if missing:
        raise ConfigError(f"--ddp runs under torchrun (missing {', '.join(missing)}); e.g. torchrun "
                          f"--nproc_per_node 2 $(which rlrn-train) fit ... --ddp")
    for key in ("RANK", "WORLD_SIZE", "LOCAL_RANK", "MASTER_PORT", "LOCAL_WORLD_SIZE"):
        value = os.environ.get(key)
        if value is not None and not value.strip().isdigit():
            raise ConfigError(f"--ddp: {key} = {value!r} is not a non-negative integer (torchrun sets it)")
    local = int(os.environ["LOCAL_RANK"])
    use_cuda = device.startswith("cuda") or (device == "auto" and torch.cuda.is_available())
    if use_cuda:
        torch.cuda.set_device(local)
        device = f"cuda:{local}"
    else:
        device = "cpu"
        # the ranks of one machine share its cores
        per_node = int(os.environ.get("LOCAL_WORLD_SIZE", os.environ["WORLD_SIZE"]))
        torch.set_num_threads(max(1, (os.cpu_count() or 1) // per_node))
    if not dist.is_initialized():
        wait = join_timeout()
        try:
            store, rank, world = next(dist.rendezvous("env://", timeout=timedelta(seconds=wait)))
        except (RuntimeError, ValueError) as e:  # DistStoreError: a peer never came; ValueError: a bad port
            first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
            raise ConfigError(f"--ddp: rank {os.environ['RANK']} of WORLD_SIZE={os.environ['WORLD_SIZE']} could not "
                              f"join at {os.environ['MASTER_ADDR']}:{os.environ['MASTER_PORT']} within {wait:g} s "
                              f"({first}); start every rank (torchrun does), or raise RLRN_DDP_JOIN_TIMEOUT") from None
        store.set_timeout(COLLECTIVE_TIMEOUT)
        dist.init_process_group("nccl" if use_cuda else "gloo", store=store, rank=rank, world_size=world,
                                timeout=COLLECTIVE_TIMEOUT)
    return Group(dist.get_rank(), dist.get_world_size(), device), device


def shutdown(group: Group) -> None:
    if group.active and dist.is_initialized():
        dist.destroy_process_group()


def rank_batches(n: int, batch_size: int, seed: int, group: Group, shuffle: bool = True
                 ) -> list[tuple[np.ndarray, float]]:
    """This rank's batches of an epoch (see the module docstring): (row indices, the rank's share of
    the global batch). Every rank gets the same number of batches, ``ceil(n / (batch_size x world))``;
    a rank's last batch may be short or empty (share 0). The order is ``SampleSet.batches``'s."""
    order = np.random.default_rng(seed).permutation(n) if shuffle else np.arange(n)
    step = batch_size * group.world
    out = []
    for i in range(0, n, step):
        chunk = order[i: i + step]
        mine = chunk[group.rank:: group.world]
        out.append((mine, len(mine) / len(chunk)))
    return out


def average_gradients(params: list[torch.nn.Parameter], share: float, group: Group) -> None:
    """Replace each gradient by the sum over the ranks of ``share x`` its gradient (``share``: this
    rank's fraction of the global batch); parameters without a gradient count as zero."""
    if not group.active:
        return
    grads = [p.grad if p.grad is not None else torch.zeros_like(p) for p in params]
    flat = torch.cat([g.reshape(-1) for g in grads]) * share
    dist.all_reduce(flat)
    offset = 0
    for p, g in zip(params, grads):
        k = g.numel()
        p.grad = flat[offset: offset + k].view_as(p).clone()
        offset += k


def all_sum(values: list[float], group: Group) -> list[float]:
    """Sums of ``values`` over the ranks (for the epoch's loss and sample count)."""
    if not group.active:
        return values
    t = torch.tensor(values, dtype=torch.float64, device=group.device)
    dist.all_reduce(t)
    return t.cpu().tolist()


def broadcast_flag(flag: bool, group: Group) -> bool:
    """Rank 0's ``flag`` on every rank."""
    if not group.active:
        return flag
    t = torch.tensor([int(flag)], dtype=torch.int64, device=group.device)
    dist.broadcast(t, src=0)
    return bool(t.item())


def barrier(group: Group) -> None:
    if group.active:
        dist.barrier()
