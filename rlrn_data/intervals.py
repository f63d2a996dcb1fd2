"""How often a dataset took a scene of one ego, and so how much driving time each of its rows stands for.

A build takes a scene of each ego every ``regular`` seconds, and, with critical-state sampling, every
``critical`` seconds while its expert brakes hard or is in an emergency (:func:`is_critical`;
``sampling.critical_every``, or a DAgger round's ``rollout.sample_interval`` / ``rollout.critical_interval``).
A row in a critical state therefore stands for ``critical`` seconds of driving, any other row for ``regular``
seconds. On ``default`` the expert's own data takes its critical scenes 5x as densely as the others (0.2 s
against 1 s), and a DAgger round of the defaults 25x (0.2 s against 5 s): a quarter of such a round's rows
brake hard where about one in a hundred of its driving seconds does. ``train.row_weight = "time"``
(:func:`time_weights`) weighs each row by the time it stands for, so that the loss is the mean over the
driving, as DAgger's objective is; critical sampling then gives more distinct brake states without
moving the learner's prior towards braking.

A dataset built in one go has one :class:`SceneIntervals`, from its config. A merge (:mod:`rlrn_data.merge`)
records those of each of its inputs in its manifest (``scene_intervals``), since each DAgger round has its
own; a merge made before that was recorded is read through its inputs' manifests, where they still exist
(:meth:`rlrn_data.reader.Dataset.scene_intervals`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from .agents.expert import EMERGENCY
from .agents.tracking import HARD_BRAKE
from .errors import DatasetError


def is_critical(brake: np.ndarray, mode: np.ndarray) -> np.ndarray:
    """Where the expert brakes hard or is in an emergency: the states critical-state sampling takes more
    often (the collector's rule and the rows' alike). Shapes: brake [0, 1], mode (expert mode ids) (...) -> (...)."""
    return (np.asarray(brake) >= HARD_BRAKE) | (np.asarray(mode) == EMERGENCY)


@dataclass(frozen=True)
class SceneIntervals:
    """The sampling of one dataset (an input of a merge, or the whole of a build) over its SUMO runs."""

    source: str  # the dataset these intervals are from (its root, as recorded)
    seeds: tuple[int, ...]  # the SUMO runs (job seeds, every split) they hold for
    regular: float  # [s] between two scenes of one ego
    critical: float  # [s] between two scenes of one ego in a critical state (= regular without critical sampling)

    def to_dict(self) -> dict[str, Any]:
        return {"source": self.source, "seeds": list(self.seeds), "regular": self.regular, "critical": self.critical}

    @classmethod
    def from_dict(cls, d: Any, where: str) -> "SceneIntervals":
        try:
            seeds = tuple(int(s) for s in d["seeds"])
            regular, critical = float(d["regular"]), float(d["critical"])
            source = str(d["source"])
        except (KeyError, TypeError, ValueError) as e:
            raise DatasetError(f"{where}: scene_intervals entry {d!r} is not valid ({e}); "
                               f"run `rlrn-data validate`") from None
        if not (0.0 < critical <= regular):
            raise DatasetError(f"{where}: scene_intervals entry of {source}: critical = {critical:g} s, regular = "
                               f"{regular:g} s; allowed: 0 < critical <= regular; run `rlrn-data validate`")
        return cls(source, seeds, regular, critical)


def of_config(cfg: Any, source: str) -> SceneIntervals:
    """The intervals of a dataset built in one go with ``cfg`` (a :class:`~rlrn_data.config.DatasetConfig`).
    Critical scenes come at most as often as regular ones: a critical interval longer than the regular one
    (or none) takes nothing more often."""
    regular = float(cfg.scene_interval)
    critical = float(cfg.critical_interval) or regular
    return SceneIntervals(source, tuple(sorted({s for sp in cfg.splits for s in sp.seeds})), regular,
                          min(critical, regular))


def recorded(manifest: dict, where: str) -> list[SceneIntervals] | None:
    """The ``scene_intervals`` a manifest records (a merge's), None where it records none; a damaged entry is
    an error. Where none is recorded, :meth:`rlrn_data.reader.Dataset.scene_intervals` takes them from the
    config (a build) or from the inputs' manifests (a merge of before they were recorded)."""
    if "scene_intervals" not in manifest:
        return None
    got = manifest["scene_intervals"]
    if not isinstance(got, list) or not got:
        raise DatasetError(f"{where}: scene_intervals must be a non-empty list; run `rlrn-data validate`")
    return [SceneIntervals.from_dict(d, where) for d in got]


def time_weights(seeds: np.ndarray, brake: np.ndarray, mode: np.ndarray, intervals: Sequence[SceneIntervals],
                 where: str = "") -> np.ndarray:
    """(n,) float64: each row's weight, the driving time it stands for (``critical`` in a critical state, else
    ``regular`` seconds, by its run's :class:`SceneIntervals`), scaled to a mean of 1 over the rows of each
    entry: every input keeps the weight its row count gives it, and only its own rows are reweighted among
    themselves. Shapes: seeds, brake, mode (n,). A row whose seed no entry holds is an error."""
    seeds = np.asarray(seeds, np.int64)
    w = np.full(len(seeds), np.nan)
    crit = is_critical(brake, mode)
    for iv in intervals:
        sel = np.isin(seeds, np.asarray(iv.seeds, np.int64)) & np.isnan(w)
        if not sel.any():
            continue
        raw = np.where(crit[sel], iv.critical, iv.regular)
        w[sel] = raw / raw.mean()
    if np.isnan(w).any():
        missing = sorted({int(s) for s in seeds[np.isnan(w)]})
        raise DatasetError(f"{where or 'the dataset'}: rows of seed {', '.join(map(str, missing[:5]))} belong to no "
                           f"recorded scene intervals; run `rlrn-data validate`")
    return w
