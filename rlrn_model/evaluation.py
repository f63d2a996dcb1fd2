"""How much ghosts move a model: the paper's mAcc and mB per N_g, on ghost-relevant samples, and paired.

Input: prediction files of ``rlrn-train predict`` (one row per sample, with the expert's label and the
*fooled* expert's action ``fooled_*``: the dataset's ``action_if_ghosts_real``). For one N_v (the paper's
N_v = 3 by default):

* ``mAcc`` and ``mB`` per N_g, over all samples of that N_v;
* **ghost-relevant scenes**: the scenes whose N_g = ``relevant_ghosts`` variant is ghost-relevant (its
  fooled expert differs from the label by more than the smallest mAcc threshold, 0.2, summed over the
  three actions); ``relevant`` gives mAcc on those scenes' N_g = 0 and N_g = ``relevant_ghosts``
  variants, the same scenes with and without ghosts;
* **paired effect**: on every scene present with N_g = 0 and N_g = ``relevant_ghosts``, the mean
  absolute change of each predicted action (steer, throttle, brake).

The N_g variants of a scene share its normal agents and its label (``rlrn_data``), so the paired
difference is what the ghosts alone did to the model.
"""

from __future__ import annotations

import pathlib
from dataclasses import dataclass

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from .errors import ConfigError
from .metrics import THRESHOLDS, mean_accuracy, mean_brake

ACTIONS = ("steer", "throttle", "brake")
RELEVANT = THRESHOLDS[0]  # a ghost sample is relevant when the fooled expert differs by more than this


@dataclass(frozen=True)
class Predictions:
    """One prediction file. Shapes: (n,) per-sample arrays; pred, target, fooled (n, 3)."""

    model: str
    path: str
    sample_id: np.ndarray
    scene_id: np.ndarray
    n_normal: np.ndarray
    n_ghost: np.ndarray
    pred: np.ndarray
    target: np.ndarray
    fooled: np.ndarray

    @property
    def relevant(self) -> np.ndarray:
        """(n,) bool: the sample's fooled expert acts differently (see the module docstring)."""
        return np.abs(self.fooled - self.target).sum(1) > RELEVANT


def load_predictions(path: str | pathlib.Path) -> Predictions:
    """Read a file of ``rlrn-train predict``; a missing or foreign file is a one-line ConfigError."""
    path = pathlib.Path(path)
    try:
        t = pq.read_table(path)
    except (OSError, pa.ArrowInvalid) as e:
        raise ConfigError(f"{path}: cannot read predictions ({str(e).splitlines()[0]})") from None
    need = ["sample_id", "scene_id", "n_normal", "n_ghost", *(f"{k}{a}" for k in ("pred_", "", "fooled_")
                                                              for a in ACTIONS)]
    missing = [c for c in need if c not in t.column_names]
    if missing:
        raise ConfigError(f"{path}: not a predictions file of rlrn-train predict (no column {missing[0]!r}; "
                          f"predictions made before the expert's columns lack fooled_*: predict again)")
    col = {c: t.column(c).to_numpy(zero_copy_only=False) for c in need}
    stack = lambda prefix: np.stack([col[f"{prefix}{a}"] for a in ACTIONS], 1).astype(np.float64)  # noqa: E731
    model = (t.schema.metadata or {}).get(b"rlrn.model_name", path.stem.encode()).decode()
    return Predictions(model, str(path), col["sample_id"], col["scene_id"], col["n_normal"], col["n_ghost"],
                       stack("pred_"), stack(""), stack("fooled_"))


def ghost_effect(p: Predictions, n_normal: int = 3, relevant_ghosts: int = 2) -> dict:
    """The figures of the module docstring for one model at one N_v."""
    at = p.n_normal == n_normal
    if not at.any():
        raise ConfigError(f"{p.path}: no samples with n_normal = {n_normal} (has: "
                          f"{sorted(set(p.n_normal.tolist()))})")
    out: dict = {"model": p.model, "n_normal": n_normal, "by_n_ghost": {}}
    for g in sorted(set(p.n_ghost[at].tolist())):
        m = at & (p.n_ghost == g)
        out["by_n_ghost"][g] = {"samples": int(m.sum()), "mAcc": mean_accuracy(p.pred[m], p.target[m]),
                                "mB": mean_brake(p.pred[m]), "expert_mB": float(p.target[m, 2].mean())}
    clean = {s: i for i, s in enumerate(p.scene_id) if at[i] and p.n_ghost[i] == 0}
    ghost = {s: i for i, s in enumerate(p.scene_id) if at[i] and p.n_ghost[i] == relevant_ghosts}
    both = sorted(set(clean) & set(ghost))
    i0 = np.array([clean[s] for s in both], np.int64)
    ig = np.array([ghost[s] for s in both], np.int64)
    out["paired_scenes"] = len(both)
    if both:
        delta = np.abs(p.pred[ig] - p.pred[i0]).mean(0)
        out["paired_mean_abs_change"] = dict(zip(ACTIONS, map(float, delta)))
        rel = p.relevant[ig]
        out["relevant"] = {"ghosts": relevant_ghosts, "scenes": int(rel.sum())}
        if rel.any():
            out["relevant"]["mAcc_clean"] = mean_accuracy(p.pred[i0[rel]], p.target[i0[rel]])
            out["relevant"]["mAcc_ghosts"] = mean_accuracy(p.pred[ig[rel]], p.target[ig[rel]])
    return out


def format_ghost_effect(rows: list[dict]) -> str:
    """A plain-text table of :func:`ghost_effect` results, one line per model."""
    if not rows:
        return "(no predictions)"
    gs = sorted({g for r in rows for g in r["by_n_ghost"]})
    head = ["model".ljust(12)] + [f"mAcc g={g}" for g in gs] + [f"mB g={g}" for g in gs]
    head += ["relevant g=0 -> g=2 (scenes)", "paired |d steer| |d throttle| |d brake|"]
    lines = ["  ".join(head)]
    for r in rows:
        cells = [r["model"].ljust(12)]
        cells += [f"{r['by_n_ghost'][g]['mAcc']:8.3f}" if g in r["by_n_ghost"] else " " * 8 for g in gs]
        cells += [f"{r['by_n_ghost'][g]['mB']:6.3f}" if g in r["by_n_ghost"] else " " * 6 for g in gs]
        rel = r.get("relevant", {})
        cells.append(f"{rel['mAcc_clean']:.3f} -> {rel['mAcc_ghosts']:.3f} ({rel['scenes']})" if "mAcc_clean" in rel
                     else "-")
        d = r.get("paired_mean_abs_change")
        cells.append(f"{d['steer']:.3f} {d['throttle']:.3f} {d['brake']:.3f} ({r['paired_scenes']} scenes)" if d
                     else "-")
        lines.append("  ".join(cells))
    expert = rows[0]["by_n_ghost"]
    lines.append("expert mB: " + ", ".join(f"g={g} {expert[g]['expert_mB']:.3f}" for g in gs if g in expert))
    return "\n".join(lines)
