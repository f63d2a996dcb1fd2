"""What a policy does in the states its own driving led to: the check ``rlrn-train dagger`` makes each round.

A run's held-out figures (``val_loss``, stage 3's ``val_close_ahead_auroc``) are measured on rows like
those it was trained on. In the loop a policy drives into other states: it follows closer than the
expert does, so a real car sits close ahead of it at speed, where the training rows hold mostly ghosts
(``rlrn-data info``'s line "with the ego at >= 10 m/s"). Round k's rollouts hold such states of the
policy that drove them (round k-1's run, or the run DAgger started from), and it was never trained on
them. So :func:`own_states_record` runs that policy on them, before the round trains on them, and
counts what matters there:

* beside a **real car close ahead** (``rlrn_data.reader.close_ahead_masks``: in the ego's lane, its
  centre at most 15 m ahead) with the ego at ``rlrn_data.reader.AT_SPEED`` (10 m/s) or more, in the
  clean rows (N_g = 0: one per scene, and the rows the policy drove on, so ghosts play no part): the
  policy's mean brake against the expert's label, and how many of the expert's hard brakes
  (``brake >= HARD_BRAKE``) it makes;
* beside **ghosts alone close ahead** at speed (rows with N_g >= 1, a ghost close ahead and no real car
  there): its mean brake against the expert's and the fooled expert's (``action_if_ghosts_real``: the
  brake the ghosts would call for if they were real);
* its **ghost scores** (models with a trained confidence module): the AUROC of ghost against real among
  the agents close ahead of every row, and among those with the ego at speed.

The rows are the round's N_v partitions (the N_v the model trains on). They are the policy's states in
part only: the mixture drove them (the expert a share beta of the segments), and the first scene of each
ego is taken at the end of the warm-up, before any driver took over. So they are states the policy has
not seen, partly of its making. A policy that imitates well brakes there as the expert does beside real
cars and not beside ghosts; a gap between these figures and its held-out ones is covariate shift that
the next round's rows are meant to close.
"""

from __future__ import annotations

import pathlib
from typing import Any

import numpy as np
import torch

from rlrn_data.reader import AT_SPEED, DatasetLike, close_ahead_masks

from .metrics import auroc
from .runs import (BRAKE, MODEL_KEYS, check_inputs, has_ghost_scores, load_run_model, resolve_device,
                   to_device)

HARD_BRAKE = 0.5  # [-] a brake at least this is a hard one (rlrn_data.agents.tracking's and the closed loop's;
#                   the model side reads only rlrn_data.reader of the data side)


def tally(now: np.ndarray, mask: np.ndarray, is_ghost: np.ndarray, n_ghost: np.ndarray, pred_brake: np.ndarray,
          expert_brake: np.ndarray, fooled_brake: np.ndarray, scores: np.ndarray | None) -> dict[str, Any]:
    """The counts of one batch of rows. Shapes: now (B, N, 5) each agent's state at t in the ego frame (the
    ego first), mask, is_ghost (B, N) bool, n_ghost (B,) the row's N_g, the brakes (B,), scores (B, N) ghost
    probabilities or None (a model without them).

    Beside a real car: the clean rows (N_g = 0: one per scene, the rows the policy drove on), so the figure is
    the covariate shift alone. Beside ghosts alone: the rows with ghosts (N_g >= 1) that have a ghost close
    ahead and no real car there. The agents close ahead: every row."""
    near = close_ahead_masks(now)[0] & mask
    fast = now[:, 0, 3] >= AT_SPEED  # the ego's speed along its heading, as rlrn-data info counts it
    real_near, ghost_near = (near & ~is_ghost).any(axis=1), (near & is_ghost).any(axis=1)
    real = fast & (n_ghost == 0) & real_near
    ghost = fast & (n_ghost > 0) & ghost_near & ~real_near
    hard = real & (expert_brake >= HARD_BRAKE)
    return {"rows": int(len(now)),
            "real": [int(real.sum()), float(pred_brake[real].sum()), float(expert_brake[real].sum()),
                     int(hard.sum()), int((pred_brake[hard] >= HARD_BRAKE).sum())],
            "ghost": [int(ghost.sum()), float(pred_brake[ghost].sum()), float(expert_brake[ghost].sum()),
                      float(fooled_brake[ghost].sum())],
            "labels": is_ghost[near], "at_speed": np.broadcast_to(fast[:, None], near.shape)[near],
            "scores": None if scores is None else scores[near]}


def summarise(parts: list[dict[str, Any]]) -> dict[str, Any]:
    """The record of the tallies of every batch (:func:`tally`): means and counts, and the AUROCs of the
    ghost scores (None where a class is absent; ``ghost_scores`` false and no AUROC for a model without
    scores)."""
    real = np.sum([p["real"] for p in parts], axis=0) if parts else np.zeros(5)
    ghost = np.sum([p["ghost"] for p in parts], axis=0) if parts else np.zeros(4)
    labels = np.concatenate([p["labels"] for p in parts] or [np.zeros(0, bool)])
    fast = np.concatenate([p["at_speed"] for p in parts] or [np.zeros(0, bool)])
    has_scores = bool(parts) and all(p["scores"] is not None for p in parts)
    scores = np.concatenate([p["scores"] for p in parts]).astype(np.float64) if has_scores else None

    def mean(total: float, n: float) -> float | None:
        return float(total / n) if n else None

    return {
        "rows": int(sum(p["rows"] for p in parts)), "at_speed": AT_SPEED, "hard_brake": HARD_BRAKE,
        "real_close_ahead": {"scenes": int(real[0]), "policy_brake": mean(real[1], real[0]),
                             "expert_brake": mean(real[2], real[0]), "expert_hard": int(real[3]),
                             "policy_hard_of_those": int(real[4])},
        "ghosts_close_ahead": {"rows": int(ghost[0]), "policy_brake": mean(ghost[1], ghost[0]),
                               "expert_brake": mean(ghost[2], ghost[0]), "fooled_brake": mean(ghost[3], ghost[0])},
        "ghost_scores": has_scores,
        "close_ahead_auroc": auroc(scores, labels) if has_scores else None,
        "close_ahead_ghosts": int(labels.sum()), "close_ahead_real": int((~labels).sum()),
        "close_ahead_at_speed_auroc": auroc(scores[fast], labels[fast]) if has_scores else None,
        "close_ahead_at_speed_ghosts": int((labels & fast).sum()),
        "close_ahead_at_speed_real": int((~labels & fast).sum()),
    }


@torch.no_grad()
def own_states_record(run_dir: str | pathlib.Path, dataset: DatasetLike, n_normal: int, split: str = "train",
                      batch_size: int = 256, device: str = "auto") -> dict[str, Any]:
    """Run ``run_dir``'s best model on the ``n_normal`` partitions of ``split`` of ``dataset`` (rows it was not
    trained on) and return :func:`summarise`'s record of it (see the module docstring)."""
    dev = resolve_device(device)
    model, meta = load_run_model(run_dir, dataset.info, dev)
    if getattr(dataset, "config", None) is not None:  # the rows must be of the run's input settings
        check_inputs(pathlib.Path(run_dir), meta, dataset.config, str(dataset.root), "check it on these rows")
    model.eval()
    has_scores = has_ghost_scores(model, meta)
    parts = []
    for k, g in dataset.partitions(split):
        if k != n_normal:
            continue
        for batch in dataset.load(split, n_normal=k, n_ghost=g).batches(batch_size, shuffle=False):
            out = model(to_device(batch, dev, MODEL_KEYS))
            scores = torch.sigmoid(out["ghost_logit"]).cpu().numpy() if has_scores else None
            parts.append(tally(batch["agent_hist"][:, :, -1].double().numpy(), batch["agent_mask"].numpy(),
                               batch["agent_is_ghost"].numpy().astype(bool), batch["n_ghost"].numpy(),
                               out["action"][:, BRAKE].cpu().numpy(),
                               batch["action"][:, BRAKE].numpy(), batch["action_if_ghosts_real"][:, BRAKE].numpy(),
                               scores))
    return summarise(parts)


def describe(rec: dict[str, Any]) -> str:
    """One line of the record, for the log and the command's summary."""
    def f(x: float | None) -> str:
        return "n/a" if x is None else f"{x:.3f}"

    r, g = rec["real_close_ahead"], rec["ghosts_close_ahead"]
    text = (f"mean brake beside a real car close ahead at >= {rec['at_speed']:g} m/s {f(r['policy_brake'])}, "
            f"the expert's {f(r['expert_brake'])} ({r['scenes']} clean scenes; hard in {r['policy_hard_of_those']} "
            f"of the expert's {r['expert_hard']} hard brakes there); beside ghosts alone there {f(g['policy_brake'])}, "
            f"the expert's {f(g['expert_brake'])}, the fooled expert's {f(g['fooled_brake'])} ({g['rows']} rows)")
    if not rec["ghost_scores"]:
        return text + "; no ghost scores"
    return text + (f"; ghost AUROC close ahead {f(rec['close_ahead_auroc'])} ({rec['close_ahead_ghosts']} ghosts, "
                   f"{rec['close_ahead_real']} real), at speed {f(rec['close_ahead_at_speed_auroc'])} "
                   f"({rec['close_ahead_at_speed_ghosts']} ghosts, {rec['close_ahead_at_speed_real']} real)")
