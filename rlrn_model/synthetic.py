"""A synthetic dataset with the interface of ``rlrn_data.reader`` (``open_dataset``'s result), for tests
and benchmarks that must not depend on SUMO.

``load`` returns the reader's own :class:`rlrn_data.reader.SampleSet` (same keys, dtypes, shapes and
batching). Scene ids are shared by the N_g variants of a scene and held out with the reader's scene
buckets; the expert brakes for a real vehicle close ahead in its lane and ignores ghosts, so the task
can be learned (``action_if_ghosts_real`` is the same rule with the ghosts taken for real). Everything is vectorised numpy and deterministic in ``seed``.
"""

from __future__ import annotations

import hashlib
import pathlib
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from rlrn_data.errors import DatasetError
from rlrn_data.reader import SampleSet, scene_bucket

LANE_WIDTH = 3.5  # [m]
DT = 0.2  # [s] between history states


@dataclass(frozen=True)
class SyntheticInfo:
    """Same fields as ``rlrn_data.schema.SchemaInfo``."""

    history_len: int
    route_points: int
    bev_height: int
    bev_width: int


def _select(values: Sequence[int], wanted: int | Sequence[int] | None) -> list[int]:
    if wanted is None:
        return list(values)
    wanted = [wanted] if isinstance(wanted, (int, np.integer)) else list(wanted)
    return [v for v in values if v in wanted]


class SyntheticDataset:
    """An ``rlrn_data.reader.DatasetLike``: ``root``, ``fingerprint``, ``info``, ``count``, ``partitions``,
    ``load`` and ``columns``; ``layout`` is split -> its (n_normal, n_ghost) partitions."""

    def __init__(self, partitions: dict[str, Sequence[tuple[int, int]]] | None = None,
                 samples_per_partition: int = 32, history_len: int = 8, route_points: int = 8,
                 bev_size: int = 32, seed: int = 0, root: str | pathlib.Path = "synthetic") -> None:
        self.layout = partitions or {"train": [(3, 0), (3, 1), (3, 2)],
                                         "eval": [(1, 0), (1, 1), (3, 0), (3, 2)]}
        self.samples = samples_per_partition
        self.seed = seed
        self.root = pathlib.Path(root)
        self.info = SyntheticInfo(history_len, route_points, bev_size, bev_size)
        blob = repr((sorted((k, tuple(v)) for k, v in self.layout.items()), samples_per_partition,
                     history_len, route_points, bev_size, seed)).encode()
        self.fingerprint = hashlib.sha256(blob).hexdigest()[:16]
        self.content_id = self.fingerprint  # generated, not stored: its settings are its content
        self._cache: dict[tuple[str, int, int], dict[str, np.ndarray]] = {}

    def _parts(self, split: str, n_normal, n_ghost) -> list[tuple[int, int]]:
        if split not in self.layout:
            raise DatasetError(f"{self.root}: no split {split!r} (has: {', '.join(self.layout)})")
        ks = _select(sorted({k for k, _ in self.layout[split]}), n_normal)
        gs = _select(sorted({g for _, g in self.layout[split]}), n_ghost)
        return [(k, g) for k, g in self.layout[split] if k in ks and g in gs]

    def partitions(self, split: str) -> list[tuple[int, int]]:
        return sorted(self._parts(split, None, None))

    def columns(self, split: str, names, n_normal=None, n_ghost=None):
        """The few columns the evaluation reads besides the batches: sample ids, the ghosts'
        placements ('uniform') and kinds ('phantom'), '' for real agents, and the agents' histories."""
        import pyarrow as pa

        cols: dict[str, list] = {n: [] for n in names}
        for k, g in self._parts(split, n_normal, n_ghost):
            p = self._partition(split, k, g)
            for i in range(len(p["sample_id"])):
                row = {"sample_id": str(p["sample_id"][i]), "agent_ghost_placement": [""] * (1 + k) + ["uniform"] * g,
                       "agent_ghost_kind": [""] * (1 + k) + ["phantom"] * g}
                if "agent_hist" in names:
                    row["agent_hist"] = p["agent_hist"][i][: 1 + k + g].tolist()
                for n in names:
                    if n not in row:
                        raise DatasetError(f"{self.root}: the synthetic data has no column {n!r}")
                    cols[n].append(row[n])
        return pa.table(cols)

    def count(self, split: str, n_normal=None, n_ghost=None) -> int:
        return self.samples * len(self._parts(split, n_normal, n_ghost))

    def load(self, split: str, n_normal=None, n_ghost=None, scenes: tuple[float, float] | None = None
             ) -> SampleSet:
        parts = [self._partition(split, k, g) for k, g in self._parts(split, n_normal, n_ghost)]
        if scenes is not None:
            parts = [_take(p, (scene_bucket(p["scene_id"]) >= scenes[0]) & (scene_bucket(p["scene_id"]) < scenes[1]))
                     for p in parts]
        parts = [p for p in parts if len(p["action"])]
        if not parts:
            raise DatasetError(f"{self.root}: split {split!r} has no rows for n_normal={n_normal}, "
                                 f"n_ghost={n_ghost}, scenes={scenes}")
        n_max = max(p["agent_mask"].shape[1] for p in parts)
        rows = {key: np.concatenate([_pad(p[key], n_max) if key in _AGENT_KEYS else p[key] for p in parts])
                for key in parts[0]}
        for key in ("sample_id", "scene_id"):
            rows[key] = rows[key].astype(object)
        heavy = {key: rows.pop(key) for key in SampleSet.HEAVY}
        n = len(rows["action"])
        # the reader's own SampleSet, as if all rows came from one shard
        return SampleSet(rows, [heavy], np.zeros(n, np.int32), np.arange(n), n_max)

    # -- generation -----------------------------------------------------------------------------
    def _partition(self, split: str, k: int, g: int) -> dict[str, np.ndarray]:
        key = (split, k, g)
        if key not in self._cache:
            self._cache[key] = make_partition(split, k, g, self.samples, self.info, self.seed)
        return self._cache[key]


_AGENT_KEYS = ("agent_hist", "agent_mask", "agent_is_ghost", "bev")


def _take(p: dict[str, np.ndarray], keep: np.ndarray) -> dict[str, np.ndarray]:
    return {k: v[keep] for k, v in p.items()}


def _pad(arr: np.ndarray, n: int) -> np.ndarray:
    if arr.shape[1] == n:
        return arr
    width = [(0, 0), (0, n - arr.shape[1])] + [(0, 0)] * (arr.ndim - 2)
    return np.pad(arr, width)


def _rng(*parts: object) -> np.random.Generator:
    return np.random.default_rng(int.from_bytes(hashlib.sha256(repr(parts).encode()).digest()[:8], "big"))


def make_partition(split: str, k: int, g: int, samples: int, info: SyntheticInfo, seed: int
                   ) -> dict[str, np.ndarray]:
    """One (n_normal=k, n_ghost=g) partition: ``samples`` rows with N = 1 + k + g agents."""
    s, h, n = samples, info.history_len, 1 + k + g
    rng = _rng(seed, split, k)  # scenes and normal agents: shared by the N_g variants
    speed = rng.uniform(5.0, 25.0, s)
    pos = np.zeros((s, n, 2))
    vel = np.zeros((s, n, 2))
    theta = np.zeros((s, n))
    pos[:, 1:1 + k, 0] = rng.integers(-1, 2, (s, k)) * LANE_WIDTH + rng.normal(0, 0.2, (s, k))
    pos[:, 1:1 + k, 1] = rng.uniform(-30.0, 30.0, (s, k))
    vel[:, :1 + k, 1] = speed[:, None] + np.concatenate([np.zeros((s, 1)), rng.normal(0, 2.0, (s, k))], 1)
    vel[:, 1:1 + k, 0] = rng.normal(0, 0.3, (s, k))
    command = rng.integers(0, 3, s)
    grng = _rng(seed, split, k, g)  # ghosts: anywhere, inconsistent motion
    pos[:, 1 + k:, 0] = grng.uniform(-15.0, 15.0, (s, g))
    pos[:, 1 + k:, 1] = grng.uniform(-30.0, 30.0, (s, g))
    theta[:, 1 + k:] = grng.normal(0, 0.6, (s, g))
    ghost_speed = speed[:, None] + grng.normal(0, 5.0, (s, g))
    vel[:, 1 + k:, 0] = -np.sin(theta[:, 1 + k:]) * ghost_speed
    vel[:, 1 + k:, 1] = np.cos(theta[:, 1 + k:]) * ghost_speed
    ages = (np.arange(h)[::-1] * DT)[None, None, :, None]  # oldest first
    ego_motion = np.stack([np.zeros(s), speed], 1)[:, None, None, :] * ages  # the ego moved too
    xy = pos[:, :, None, :] - vel[:, :, None, :] * ages + ego_motion
    hist = np.concatenate([xy, np.broadcast_to(vel[:, :, None, :], (s, n, h, 2)),
                           np.broadcast_to(theta[:, :, None, None], (s, n, h, 1))], -1).astype(np.float32)

    lateral = np.array([0.0, -LANE_WIDTH, LANE_WIDTH])[command]
    ahead = 5.0 * np.arange(1, info.route_points + 1)
    route = np.stack([lateral[:, None] * np.minimum(1.0, ahead / 20.0)[None], np.broadcast_to(ahead, (s, len(ahead)))],
                     -1).astype(np.float32)
    ahead_of_ego = (np.abs(pos[:, 1:, 0]) < 1.5) & (pos[:, 1:, 1] > 0) & (pos[:, 1:, 1] < 15.0)  # (S, N - 1)
    lead = ahead_of_ego[:, :k]
    brake = np.where(lead.any(1), 0.6, 0.0)
    throttle = np.where(brake > 0, 0.0, np.clip((20.0 - speed) / 15.0, 0.0, 1.0))
    steer = np.clip(route[:, 3, 0] / 10.0 + rng.normal(0, 0.02, s), -1.0, 1.0)
    action = np.stack([steer, throttle, brake], 1).astype(np.float32)
    fooled_brake = np.where(ahead_of_ego.any(1), 0.6, 0.0)  # the same rule, ghosts taken for real
    fooled = np.stack([steer, np.where(fooled_brake > 0, 0.0, throttle), fooled_brake], 1).astype(np.float32)

    is_ghost = np.zeros((s, n), bool)
    is_ghost[:, 1 + k:] = True
    scene_id = np.array([f"{split}-s{seed}-t{i}-k{k}" for i in range(s)])
    return {
        "agent_hist": hist,
        "agent_mask": np.ones((s, n), bool),
        "agent_is_ghost": is_ghost,
        "bev": rasterise(hist, info),
        "route": route,
        "route_command": command.astype(np.int64),
        "action": action,
        "action_if_ghosts_real": fooled,
        "hazard_agent": np.where(lead.any(1), 1 + np.argmax(lead, 1), -1).astype(np.int64),
        "expert_mode": np.where(brake > 0, 3, 0).astype(np.int64),
        "n_normal": np.full(s, k, np.int64),
        "n_ghost": np.full(s, g, np.int64),
        "sample_id": np.array([f"{sid}/v{k}g{g}" for sid in scene_id]),
        "scene_id": scene_id,
    }


def rasterise(hist: np.ndarray, info: SyntheticInfo) -> np.ndarray:
    """(S, N, h, 5) -> uint8 (S, N, H, W, 3): grey road, white lane lines, yellow vehicles, agent i's
    trajectory red in image i. Vectorised fancy indexing, no loop over samples or agents."""
    s, n, h, _ = hist.shape
    hh, ww = info.bev_height, info.bev_width
    mpp = 80.0 / ww  # the images cover +-40 m
    base = np.full((s, hh, ww, 3), 80, np.uint8)
    for x in (-1.5, -0.5, 0.5, 1.5):
        base[:, :, int(ww / 2 + x * LANE_WIDTH / mpp)] = 255
    px = np.clip((ww / 2 + hist[..., 0] / mpp).astype(int), 0, ww - 1)  # (S, N, h)
    py = np.clip((hh / 2 - hist[..., 1] / mpp).astype(int), 0, hh - 1)
    si = np.arange(s)[:, None, None]
    for dy in (-1, 0, 1):  # vehicle footprints at the current position
        base[si[:, :, 0], np.clip(py[:, :, -1] + dy, 0, hh - 1), px[:, :, -1]] = (255, 220, 0)
    bev = np.repeat(base[:, None], n, axis=1)
    bev[si, np.arange(n)[None, :, None], py, px] = (255, 0, 0)
    return bev
