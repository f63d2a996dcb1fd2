"""How often a dataset took a scene of one ego, and so how much driving time each of its rows stands for.

A build takes a scene of each ego every ``regular`` seconds, and, with critical-state sampling, every
``critical`` seconds while its expert brakes hard or is in an emergency (:func:`is_critical`;
``sampling.critical_every``, or a DAgger round's ``rollout.sample_interval`` / ``rollout.critical_interval``).
A row in a critical state therefore stands for ``critical`` seconds of driving, any other row for ``regular``
seconds (where the critical interval does not divide the regular one, the regular scenes off the critical
grid come on top: :meth:`SceneIntervals.critical_seconds`). On ``default`` the expert's own data takes its
critical scenes 5x as densely as the others (0.2 s against 1 s), and a DAgger round of the defaults 25x (0.2 s
against 5 s): 17-23 % of such a round's rows brake hard where about one in a hundred of its driving seconds
does. ``train.row_weight = "time"`` (:func:`time_weights`) weighs each row by the time it stands for, so
that the loss is the mean over the driving, as DAgger's objective is; critical sampling then gives more
distinct brake states without moving the learner's prior towards braking.

A dataset built in one go has one :class:`SceneIntervals`, from its config. A merge (:mod:`rlrn_data.merge`)
records those of each of its inputs in its manifest (``scene_intervals``), since each DAgger round has its
own; a merge made before that was recorded is read through its inputs' manifests, where they still exist
(:meth:`rlrn_data.reader.Dataset.scene_intervals`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from .agents.expert import EMERGENCY
from .agents.tracking import HARD_BRAKE
from .config import MAX_SEED
from .errors import DatasetError

FIX = "run `rlrn-data validate`, or merge the inputs again with `rlrn-data merge`"


class IntervalsUnknown(DatasetError):
    """A merge that records no scene intervals and whose inputs cannot tell them any more (gone, or changed):
    only ``train.row_weight = "time"`` needs them, so a merge of such a dataset records none and goes on."""


def is_critical(brake: np.ndarray, mode: np.ndarray) -> np.ndarray:
    """Where the expert brakes hard or is in an emergency: the states critical-state sampling takes more
    often (the collector's rule and the rows' alike). Shapes: brake [0, 1], mode (expert mode ids) (...) -> (...)."""
    return (np.asarray(brake) >= HARD_BRAKE) | (np.asarray(mode) == EMERGENCY)


@dataclass(frozen=True)
class SceneIntervals:
    """The sampling of one dataset (an input of a merge, or the whole of a build) over its SUMO runs."""

    source: str  # the dataset these intervals are from (its root, as recorded)
    seeds: tuple[int, ...]  # the SUMO runs (job seeds, every split) they hold for
    regular: float  # [s] between two regular scenes of one ego
    critical: float  # [s] between two critical scenes of one ego (= regular without critical sampling)

    def to_dict(self) -> dict[str, Any]:
        return {"source": self.source, "seeds": list(self.seeds), "regular": self.regular, "critical": self.critical}

    def critical_seconds(self) -> float:
        """[s] the driving time a row in a critical state stands for: one over the rate of the union of the
        critical and the regular grid (both from the same origin), ``critical`` where it divides ``regular``,
        ``regular`` where the regular grid holds the critical one."""
        c, r = round(self.critical * 1000), round(self.regular * 1000)  # [ms]: the grids' steps are 0.1 s multiples
        return 1.0 / (1.0 / c + 1.0 / r - 1.0 / math.lcm(c, r)) / 1000.0

    @classmethod
    def from_dict(cls, d: Any, where: str) -> "SceneIntervals":
        """One entry of a manifest's ``scene_intervals``, checked (DatasetError naming the field otherwise)."""
        if not isinstance(d, dict) or set(d) != {"source", "seeds", "regular", "critical"}:
            raise DatasetError(f"{where}: scene_intervals entry {str(d)[:80]} is not valid (it needs exactly the "
                               f"keys source, seeds, regular, critical); {FIX}")
        seeds, source = d["seeds"], d["source"]
        if not isinstance(source, str):
            raise DatasetError(f"{where}: scene_intervals source = {source!r} is not valid (a string); {FIX}")
        if not isinstance(seeds, list) or not seeds or not all(
                isinstance(x, int) and not isinstance(x, bool) and 0 <= x <= MAX_SEED for x in seeds):
            raise DatasetError(f"{where}: scene_intervals seeds of {source} = {str(seeds)[:80]} is not valid "
                               f"(a non-empty list of seeds, integers 0..{MAX_SEED}); {FIX}")
        for key in ("regular", "critical"):
            x = d[key]
            if isinstance(x, bool) or not isinstance(x, (int, float)) or not (0.0 < x < 1e6) \
                    or round(x * 1000) < 1:
                raise DatasetError(f"{where}: scene_intervals {key} of {source} = {x!r} is out of range (allowed: "
                                   f"a number of seconds, 0.001 to 1e6); {FIX}")
        return cls(source, tuple(seeds), float(d["regular"]), float(d["critical"]))


def of_config(cfg: Any, source: str) -> SceneIntervals:
    """The intervals of a dataset built in one go with ``cfg`` (a :class:`~rlrn_data.config.DatasetConfig`);
    without critical sampling, ``critical`` is ``regular``."""
    regular = float(cfg.scene_interval)
    return SceneIntervals(source, tuple(sorted({s for sp in cfg.splits for s in sp.seeds})), regular,
                          float(cfg.critical_interval) or regular)


def recorded(manifest: dict, where: str) -> list[SceneIntervals] | None:
    """The ``scene_intervals`` a manifest records (a merge's), None where it records none. A damaged entry, a
    seed in two entries, or a job's seed in none is an error. Where none is recorded,
    :meth:`rlrn_data.reader.Dataset.scene_intervals` takes them from the config (a build) or from the inputs'
    manifests (a merge of before they were recorded, or one whose inputs' were not known)."""
    if "scene_intervals" not in manifest:
        return None
    got = manifest["scene_intervals"]
    if not isinstance(got, list) or not got:
        raise DatasetError(f"{where}: scene_intervals must be a non-empty list; {FIX}")
    entries = [SceneIntervals.from_dict(d, where) for d in got]
    owner: dict[int, str] = {}
    for iv in entries:
        for seed in iv.seeds:
            if seed in owner:
                raise DatasetError(f"{where}: scene_intervals hold seed {seed} twice ({owner[seed]} and {iv.source}); "
                                   f"{FIX}")
            owner[seed] = iv.source
    jobs = manifest.get("jobs") if isinstance(manifest.get("jobs"), list) else []
    missing = sorted({j["seed"] for j in jobs if isinstance(j, dict) and isinstance(j.get("seed"), int)} - set(owner))
    if missing:
        raise DatasetError(f"{where}: scene_intervals hold no entry for the jobs of seed "
                           f"{', '.join(map(str, missing[:5]))}; {FIX}")
    return entries


def time_weights(seeds: np.ndarray, brake: np.ndarray, mode: np.ndarray, intervals: Sequence[SceneIntervals],
                 where: str = "", norm: np.ndarray | None = None) -> np.ndarray:
    """(n,) float64: each row's weight, the driving time it stands for (:meth:`SceneIntervals.critical_seconds`
    in a critical state, else ``regular`` seconds, by its run's entry), scaled to a mean of 1 over the rows
    ``norm`` marks (default: all) of each entry: every input keeps the weight its row count gives it, and only
    its own rows are reweighted among themselves. Shapes: seeds, brake, mode, norm (n,). A row whose seed no
    entry holds is an error."""
    seeds = np.asarray(seeds, np.int64)
    norm = np.ones(len(seeds), bool) if norm is None else np.asarray(norm, bool)
    w = np.full(len(seeds), np.nan)
    crit = is_critical(brake, mode)
    for iv in intervals:
        sel = np.isin(seeds, np.asarray(iv.seeds, np.int64)) & np.isnan(w)
        if not sel.any():
            continue
        raw = np.where(crit, iv.critical_seconds(), iv.regular)
        scale = raw[sel & norm].mean() if (sel & norm).any() else raw[sel].mean()
        w[sel] = raw[sel] / scale
    if np.isnan(w).any():
        missing = sorted({int(s) for s in seeds[np.isnan(w)]})
        raise DatasetError(f"{where or 'the dataset'}: rows of seed {', '.join(map(str, missing[:5]))} belong to no "
                           f"recorded scene intervals; {FIX}")
    return w
