"""Staged training of a named model (paper IV-E), resumable, into ``runs/<model>/<run-id>/``.

Stages:

1. ``trajectory_ae``: the LSTM auto-encoder on b_i (reconstruction loss), then frozen;
2. ``scene_vae``: the VAE on c_0 (reconstruction + KL), then frozen;
3. ``confidence``: an MLP classifier per agent on p_i against ``is_ghost`` (cross-entropy), which
   initialises the confidence path; its held-out ghost AUROC goes into the run record, overall and among
   the agents close ahead of the ego in its lane (``val_close_ahead_auroc``). Skipped, and
   said so, for models without a confidence module or data without ghosts;
4. ``imitation``: end to end with L = (|st - st_g|^2 + |ac - ac_g|^2 + |br - br_g|^2) / 3, Adam;
   validation part of the train split held out by scene; the best epoch by validation loss is kept.
   Two settings depart from the paper's L where asked: ``train.missed_brake_weight`` (a brake below the
   expert's counts more) and ``train.ghost_loss_weight`` (stage 3's ghost cross-entropy stays in the loss).

Stages 1-2 depend only on the dataset, the model's train partitions and their own settings: they are
cached under ``<cache>/pretrain/<stage>-<hash>`` and shared by every model that trains on the same
data. Each stage starts from its own seed (derived from ``train.seed``), so a cached stage and a
freshly trained one are the same, and a run is deterministic on CPU for a fixed seed.

Run folder: ``config.json`` (resolved), ``run.json`` (the run record: stages, best epoch, status),
``metrics.jsonl`` (one line per epoch), ``loss_curve.png``, ``checkpoints/ckpt-eNNNN.{safetensors,json}``
(the newest ``keep_checkpoints``; epoch 0 = after stage 3) and ``best.{safetensors,json}``.
All resumable state is one dict (see :func:`new_state`).
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import logging
import pathlib
import random
import shutil
import time
from typing import Any, Callable, Iterable, Mapping

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn
from tqdm import tqdm

from rlrn_common.files import (Locked, WriteError, check_writable_dir, exclusive_lock, json_text, missing_ancestor,
                               remove_empty_dirs, write_atomic)
from rlrn_common.settings import first_difference
from rlrn_data.errors import DatasetError
from rlrn_data.reader import DatasetLike, SampleSet, close_ahead_masks, reopenable, scene_bucket, time_weights

from . import checkpoint as ckpt
from . import distributed as D
from .config import (Preset, TrainConfig, data_sizes, for_dataset, get_preset, settings_hash, to_dict,
                     with_overrides)
from .errors import CheckpointError, ConfigError, NonFiniteLossError
from .metrics import auroc, mean_accuracy
from .models import ModelSpec, get_spec
from .runs import BRAKE, MODEL_KEYS, imitation_loss, input_settings, read_run_json, resolve_device, to_device  # noqa: F401 (re-exported)
from .figures import training_curves

logger = logging.getLogger("rlrn_model")
CACHE_VERSION = 1  # bump when stage 1-2 training changes meaning
STAGES = ("init", "trajectory_ae", "scene_vae", "confidence", "imitation")
STAGE_NUMBER = {"trajectory_ae": 1, "scene_vae": 2, "confidence": 3, "imitation": 4}
RESUMABLE_CHANGES = ("train.imitation.epochs", "train.progress")  # may differ when resuming
ADDED_SETTINGS = {"missed_brake_weight": 1.0, "ghost_loss_weight": 0.0, "row_weight": "equal"}  # train settings
# added after runs were made: what those runs ran with
ROW_WEIGHT = "row_weight"  # the light column of train.row_weight "time"'s weights (time_row_weights)


# -- small helpers ------------------------------------------------------------------------------


def stage_seed(seed: int, stage: str, epoch: int = 0) -> int:
    """A seed for (stage, epoch) derived from the run's seed."""
    return int(np.random.SeedSequence([seed, STAGES.index(stage), epoch]).generate_state(1)[0])


def _stop_if_not_finite(loss: torch.Tensor, where: str, last_good: str) -> None:
    if not torch.isfinite(loss):
        raise NonFiniteLossError(f"loss is {loss.item()} in {where}; stopped. The last good checkpoint is "
                                 f"{last_good}")


def rng_state() -> dict[str, Any]:
    """torch, numpy and python RNG states, in checkpointable form."""
    _, keys, pos, has_gauss, cached = np.random.get_state()
    return {"torch": torch.get_rng_state(), "numpy": [keys.astype(np.int64), int(pos), int(has_gauss), float(cached)],
            "python": list(random.getstate()[1])}


def set_rng_state(state: Mapping[str, Any]) -> None:
    torch.set_rng_state(state["torch"].to(torch.uint8))
    keys, pos, has_gauss, cached = state["numpy"]
    np.random.set_state(("MT19937", np.asarray(keys).astype(np.uint32), pos, has_gauss, cached))
    random.setstate((3, tuple(state["python"]), None))


def seed_everything(seed: int) -> None:
    torch.manual_seed(seed)
    np.random.seed(seed % 2**32)
    random.seed(seed)


def _freeze(modules: Iterable[nn.Module]) -> None:
    for m in modules:
        m.requires_grad_(False)
        m.eval()


def _trainable(model: nn.Module) -> list[nn.Parameter]:
    return [p for p in model.parameters() if p.requires_grad]


def _bar(total: int, desc: str, enabled: bool) -> tqdm:
    return tqdm(total=total, desc=desc, unit="sample", leave=False, disable=not enabled, dynamic_ncols=True)


# -- configuration and data -----------------------------------------------------------------------


def resolve_config(preset: str, dataset: DatasetLike, seed: int | None = None,
                   overrides: Mapping[str, Any] | None = None) -> Preset:
    """The preset with overrides, the seed and the dataset's sizes applied."""
    cfg = with_overrides(get_preset(preset), dict(overrides or {}))
    if seed is not None:
        cfg = dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, seed=seed))  # re-checks the range
    return dataclasses.replace(cfg, model=for_dataset(cfg.model, dataset.info))


def scene_ranges(train: TrainConfig) -> tuple[tuple[float, float], tuple[float, float]]:
    """Scene-bucket ranges of the training and the validation part of the train split."""
    cut = 1.0 - train.val_fraction
    return (0.0, cut), (cut, 1.0)


def load_train_val(dataset: DatasetLike, spec: ModelSpec, train: TrainConfig) -> tuple[SampleSet, SampleSet]:
    """The model's train partitions, split by scene into (training part, validation part). One load, split
    in memory: both parts share its buffers (two loads held the decompressed shards twice, 24 GB for the
    96,000 train rows of a third DAgger round on ``default``, the whole of a 24 GB machine)."""
    fit_scenes, val_scenes = scene_ranges(train)
    rows = dataset.load("train", n_normal=spec.n_normal, n_ghost=spec.n_ghost)
    if train.row_weight == "time":  # a mean of 1 per input over the rows trained on
        bucket = scene_bucket(rows.column("scene_id"))
        rows = rows.with_column(ROW_WEIGHT, time_row_weights(dataset, rows, (bucket >= fit_scenes[0])
                                                             & (bucket < fit_scenes[1])))
    train_set, val_set = rows.in_scenes(*fit_scenes), rows.in_scenes(*val_scenes)
    if not len(train_set):
        raise DatasetError(f"{dataset.root}: no rows of split=train fall in scene range [{fit_scenes[0]}, "
                           f"{fit_scenes[1]})")
    if not len(val_set):
        raise ConfigError(f"the validation part (scene buckets {val_scenes[0]:g}..1 of the train split) is "
                          f"empty for {spec.name}; raise train.val_fraction or use a larger dataset")
    return train_set, val_set


def time_row_weights(dataset: DatasetLike, rows: SampleSet, norm: np.ndarray | None = None) -> np.ndarray:
    """(n,) float32: ``train.row_weight = "time"``'s weight of each row, the driving time it stands for
    within its input (:func:`rlrn_data.intervals.time_weights`, by the dataset's ``scene_intervals``), of mean
    1 per input over the rows ``norm`` marks (default: all)."""
    intervals = getattr(dataset, "scene_intervals", None)
    if intervals is None:
        raise ConfigError(f"train.row_weight = 'time' needs a dataset that records how often it took its scenes; "
                          f"{dataset.root} does not (use train.row_weight=equal)")
    action, mode = rows.column("action"), rows.column("expert_mode")
    return time_weights(rows.column("seed"), action[:, BRAKE], mode, intervals(), str(dataset.root),
                        norm).astype(np.float32)


# -- stages 1-3 ---------------------------------------------------------------------------------


def epoch_batches(sample_set: SampleSet, batch_size: int, seed: int, group: D.Group = D.SINGLE):
    """An epoch's batches of this rank with its share of each global batch: (batch or None, share).
    One process: ``sample_set.batches`` (share 1); under ``--ddp``: :func:`rlrn_model.distributed.rank_batches`."""
    if not group.active:
        for batch in sample_set.batches(batch_size, shuffle=True, seed=seed):
            yield batch, 1.0
        return
    for index, share in D.rank_batches(len(sample_set), batch_size, seed, group):
        yield (sample_set.batch(index) if len(index) else None), share


def _step(params: list[nn.Parameter], optimiser: torch.optim.Optimizer, loss: torch.Tensor | None, share: float,
          group: D.Group) -> None:
    """Backward, all-reduce under --ddp (a rank without rows this step adds zeros), Adam step."""
    optimiser.zero_grad(set_to_none=True)
    if loss is not None:
        loss.backward()
    D.average_gradients(params, share, group)
    optimiser.step()


def _run_stage(stage: str, params: list[nn.Parameter], loss_of: Callable[[dict], torch.Tensor],
               sample_set: SampleSet, epochs: int, lr: float, train: TrainConfig, device: torch.device,
               keys: tuple[str, ...], group: D.Group = D.SINGLE) -> list[float]:
    """A plain Adam loop over ``sample_set`` for ``epochs``; the mean loss of each epoch."""
    optimiser = torch.optim.Adam(params, lr=lr)
    losses = []
    for epoch in range(epochs):
        total, count = 0.0, 0
        with _bar(len(sample_set), f"{stage} {epoch + 1}/{epochs}", train.progress and group.main) as bar:
            for batch, share in epoch_batches(sample_set, train.batch_size, stage_seed(train.seed, stage, epoch), group):
                loss = None
                if batch is not None:
                    batch = to_device(batch, device, keys)
                    loss = loss_of(batch)
                    _stop_if_not_finite(loss, f"stage {stage}, epoch {epoch + 1}", "none (pre-training)")
                _step(params, optimiser, loss, share, group)
                n = len(batch["agent_mask"]) if batch is not None else 0
                total, count = total + (loss.item() * n if n else 0.0), count + n
                bar.update(n * group.world)
                if n:
                    bar.set_postfix(loss=f"{loss.item():.4g}")
        total, count = D.all_sum([total, count], group)
        losses.append(total / max(count, 1))
    return losses


def _stage_settings(stage: str, cfg: Preset) -> dict[str, Any]:
    m, t = cfg.model, cfg.train
    if stage == "trajectory_ae":
        model = {k: getattr(m, k) for k in ("history_len", "position_scale", "speed_scale", "trajectory_dim")}
        extra: dict[str, Any] = {}
    else:
        model = {k: getattr(m, k) for k in ("bev_height", "bev_width", "scene_channels", "scene_dim")}
        extra = {"vae_kl_weight": t.vae_kl_weight}
    return {"model": model, "stage": to_dict(getattr(t, stage)), "batch_size": t.batch_size, "seed": t.seed, **extra}


def pretrain_frozen(model: nn.Module, spec: ModelSpec, dataset: DatasetLike, train_set: SampleSet, cfg: Preset,
                    cache_dir: pathlib.Path, device: torch.device, group: D.Group = D.SINGLE) -> dict[str, Any]:
    """Stages 1-2: train (or load from the cache) each of ``model.pretrained_parts()``, then freeze it."""
    report: dict[str, Any] = {}
    for stage, part in model.pretrained_parts().items():
        payload = {"version": CACHE_VERSION, "stage": stage, "dataset": dataset.content_id,
                   "n_normal": list(spec.n_normal), "n_ghost": list(spec.n_ghost),
                   "scenes": list(scene_ranges(cfg.train)[0]), "settings": _stage_settings(stage, cfg)}
        key = settings_hash(payload)
        name, folder = f"{stage}-{key}", pathlib.Path(cache_dir) / "pretrain"
        found = None
        if (folder / f"{name}.json").is_file():
            try:
                found = ckpt.load_checkpoint(folder / f"{name}.json", device)
            except CheckpointError as e:
                logger.warning("retraining %s: %s", stage, e)
        if D.broadcast_flag(found is not None, group) != (found is not None):  # rank 0 decides (--ddp)
            found = ckpt.load_checkpoint(folder / f"{name}.json", device) if found is None else None
        if found is not None:
            part.load_state_dict(found[0]["module"])
            report[stage] = {**found[1]["report"], "cached": True, "cache": str(folder / name)}
            logger.info("%s: stage %s (%s) loaded from the cache %s", spec.name, STAGE_NUMBER[stage], stage,
                        folder / name)
        else:
            seed_everything(stage_seed(cfg.train.seed, stage))
            fresh = type(part)(cfg.model).to(device)
            settings = getattr(cfg.train, stage)
            losses = _run_stage(stage, list(fresh.parameters()), lambda b: fresh.pretrain_loss(b, cfg.train),
                                train_set, settings.epochs, settings.lr, cfg.train, device,
                                (*fresh.PRETRAIN_KEYS, "agent_mask"), group)
            part.load_state_dict(fresh.state_dict())
            rep = {"epoch_losses": losses, "train_samples": len(train_set)}
            if group.main:
                ckpt.save_checkpoint(folder, name, {"module": fresh.state_dict()},
                                     {"stage": stage, "key": key, "settings": payload, "report": rep})
            report[stage] = {**rep, "cached": False, "cache": str(folder / name)}
            logger.info("%s: stage %s (%s): %d epochs on %d samples, loss %s", spec.name, STAGE_NUMBER[stage], stage,
                        len(losses), len(train_set), " -> ".join(f"{x:.4g}" for x in losses[:1] + losses[-1:]))
    _freeze(model.pretrained_parts().values())
    return report


@torch.no_grad()
def ghost_scores(model: nn.Module, sample_set: SampleSet, batch_size: int, device: torch.device
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ghost probabilities, ghost labels and close-ahead flags (``rlrn_data.reader.close_ahead_masks``) of
    every non-ego agent of ``sample_set`` that is not padding (flattened)."""
    model.eval()
    scores, labels, close = [], [], []
    for batch in sample_set.batches(batch_size, shuffle=False):
        b = to_device(batch, device, (*MODEL_KEYS, "agent_is_ghost"))
        f = model.agent_features(b)
        sel = b["agent_mask"].clone()
        sel[:, 0] = False
        scores.append(torch.sigmoid(model.ghost_logits(f["p"], b["agent_mask"]))[sel].cpu().numpy())
        labels.append(b["agent_is_ghost"][sel].cpu().numpy())
        near, _ = close_ahead_masks(b["agent_hist"][:, :, -1].double().cpu().numpy())
        close.append(near[sel.cpu().numpy()])
    return np.concatenate(scores), np.concatenate(labels), np.concatenate(close)


def ghost_cross_entropy(logits: torch.Tensor, batch: Mapping[str, torch.Tensor]) -> torch.Tensor:
    """Stage 3's loss: the cross-entropy of the ghost logits against ``agent_is_ghost`` over the real non-ego
    agents (the ego is never a ghost); 0 for a batch without any. Shapes: logits (B, N) -> scalar."""
    sel = batch["agent_mask"].clone()
    sel[:, 0] = False
    if not bool(sel.any()):
        return logits.sum() * 0.0
    return F.binary_cross_entropy_with_logits(logits[sel], batch["agent_is_ghost"][sel].float())


def pretrain_confidence(model: nn.Module, train_set: SampleSet, val_set: SampleSet, train: TrainConfig,
                        device: torch.device, has_ghosts: bool, group: D.Group = D.SINGLE) -> dict[str, Any]:
    """Stage 3: the per-agent ghost classifier on p_i (cross-entropy on the real non-ego agents)."""
    if not model.confidence_parts():
        return {"skipped": "the model has no confidence module"}
    if not has_ghosts:
        return {"skipped": "no ghosts in the training data (n_ghost = 0 only), nothing to learn"}
    if train.confidence.epochs == 0:
        return {"skipped": "train.confidence.epochs = 0"}
    seed_everything(stage_seed(train.seed, "confidence"))
    params = [p for part in model.confidence_parts() for p in part.parameters() if p.requires_grad]

    def loss_of(b: dict) -> torch.Tensor:
        f = model.agent_features(b)
        return ghost_cross_entropy(model.ghost_logits(f["p"], b["agent_mask"]), b)

    model.train()
    losses = _run_stage("confidence", params, loss_of, train_set, train.confidence.epochs, train.confidence.lr,
                        train, device, (*MODEL_KEYS, "agent_is_ghost"), group)
    return {"epoch_losses": losses, **detection_record(*ghost_scores(model, val_set, train.batch_size, device))}


def detection_record(scores: np.ndarray, labels: np.ndarray, close: np.ndarray) -> dict[str, Any]:
    """Stage 3's held-out figures: the ghost AUROC over every non-ego agent, and among those close ahead of
    the ego in its lane, where a policy must brake for a real car and not for a ghost (None where a class is
    absent). Shapes: (n,) each, as :func:`ghost_scores` returns them."""
    labels, close = labels.astype(bool), close.astype(bool)
    return {"val_ghost_auroc": auroc(scores, labels), "val_agents": int(len(labels)), "val_ghosts": int(labels.sum()),
            "val_close_ahead_auroc": auroc(scores[close], labels[close]),
            "val_close_ahead_ghosts": int(labels[close].sum()), "val_close_ahead_real": int((~labels[close]).sum())}


# -- stage 4 --------------------------------------------------------------------------------------


def train_step(model: nn.Module, batch: dict | None, optimiser: torch.optim.Optimizer, where: str, last_good: str,
               share: float = 1.0, group: D.Group = D.SINGLE, missed_brake_weight: float = 1.0,
               ghost_loss_weight: float = 0.0) -> float:
    """One Adam step on the imitation loss (plus ``ghost_loss_weight`` times :func:`ghost_cross_entropy` where
    the model has a ghost classifier and the weight is above 0); stops (NonFiniteLossError) before a NaN/inf
    update. Under --ddp ``batch`` may be None (this rank has no rows in the last global batch)."""
    loss = None
    if batch is not None:
        out = model(batch)
        loss = imitation_loss(out["action"], batch["action"], missed_brake_weight, row_weight=batch.get(ROW_WEIGHT))
        if ghost_loss_weight > 0 and "ghost_logit" in out:
            loss = loss + ghost_loss_weight * ghost_cross_entropy(out["ghost_logit"], batch)
        _stop_if_not_finite(loss, where, last_good)
    _step(_trainable(model), optimiser, loss, share, group)
    return loss.item() if loss is not None else 0.0


@torch.no_grad()
def predict_actions(model: nn.Module, sample_set: SampleSet, batch_size: int, device: torch.device
                    ) -> tuple[np.ndarray, np.ndarray]:
    """(predicted, expert) actions of every row, in the set's order. Shapes: (n, 3), (n, 3)."""
    model.eval()
    preds, targets = [], []
    for batch in sample_set.batches(batch_size, shuffle=False):
        preds.append(model(to_device(batch, device, MODEL_KEYS))["action"].cpu().numpy())
        targets.append(batch["action"].numpy())
    return np.concatenate(preds), np.concatenate(targets)


def evaluate(model: nn.Module, sample_set: SampleSet, batch_size: int, device: torch.device,
             missed_brake_weight: float = 1.0) -> dict[str, float]:
    """Imitation loss (the one stage 4 trains on, with its ``missed_brake_weight``) and mAcc over ``sample_set``."""
    pred, target = predict_actions(model, sample_set, batch_size, device)
    err = (pred - target) ** 2  # imitation_loss in numpy: at weight 1 the val losses of before, to the bit
    err[:, BRAKE] *= np.where(pred[:, BRAKE] < target[:, BRAKE], missed_brake_weight, 1.0).astype(err.dtype)
    per_row = err.sum(axis=1)
    if sample_set.has_column(ROW_WEIGHT):  # train.row_weight "time": the weighted mean
        w = sample_set.column(ROW_WEIGHT).astype(np.float64)
        loss = float((per_row * w).sum() / w.sum() / 3.0)
    else:
        loss = float(per_row.mean() / 3.0)
    return {"loss": loss, "mAcc": mean_accuracy(pred, target)}


def train_epoch(model: nn.Module, optimiser: torch.optim.Optimizer, train_set: SampleSet, train: TrainConfig,
                epoch: int, device: torch.device, last_good: str, group: D.Group = D.SINGLE) -> dict[str, float]:
    """One imitation epoch: mean loss, samples/s (loader included, all ranks together) and the
    loader's share of the time."""
    model.train()
    _freeze(getattr(model, "frozen_in_imitation")())
    ghosts = (train.ghost_loss_weight > 0 and bool(getattr(model, "has_confidence", False))
              and not getattr(model, "freeze_confidence", False))
    total, count, waited = 0.0, 0, 0.0
    start = time.perf_counter()
    batches = iter(epoch_batches(train_set, train.batch_size, stage_seed(train.seed, "imitation", epoch), group))
    with _bar(len(train_set), f"epoch {epoch + 1}/{train.imitation.epochs}", train.progress and group.main) as bar:
        for step in itertools.count():
            t0 = time.perf_counter()
            item = next(batches, None)
            waited += time.perf_counter() - t0
            if item is None:
                break
            batch, share = item
            if batch is not None:
                batch = to_device(batch, device, (*MODEL_KEYS, "action", *(("agent_is_ghost",) if ghosts else ()),
                                                  *((ROW_WEIGHT,) if ROW_WEIGHT in batch else ())))
            loss = train_step(model, batch, optimiser, f"imitation epoch {epoch + 1}, step {step + 1}", last_good,
                              share, group, train.missed_brake_weight, train.ghost_loss_weight if ghosts else 0.0)
            n = len(batch["action"]) if batch is not None else 0
            total, count = total + loss * n, count + n
            bar.update(n * group.world)
            bar.set_postfix(loss=f"{loss:.4g}", samples_s=f"{count * group.world / (time.perf_counter() - start):.0f}")
    seconds = time.perf_counter() - start
    total, count = D.all_sum([total, count], group)
    return {"train_loss": total / max(count, 1), "samples_per_s": count / seconds,
            "loader_share": waited / seconds, "seconds": seconds}


# -- run folder and checkpoints ---------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class RunDir:
    root: pathlib.Path

    config = property(lambda self: self.root / "config.json")
    record = property(lambda self: self.root / "run.json")
    metrics = property(lambda self: self.root / "metrics.jsonl")
    curve = property(lambda self: self.root / "loss_curve.png")
    checkpoints = property(lambda self: self.root / "checkpoints")
    best = property(lambda self: self.root / "best.json")


RUN_ID_CHARS = frozenset("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789._-")


MAX_RUN_ID = 100  # characters of a run id (a folder name; file systems take 255 bytes)


def check_run_id(run_id: str) -> str:
    """A run id is one folder name inside OUT/MODEL: letters, digits, ``.``, ``_``, ``-``; not ``.``/``..``."""
    bad = sorted(set(run_id) - RUN_ID_CHARS)
    if not run_id or run_id in (".", "..") or bad or len(run_id) > MAX_RUN_ID:
        why = (f"it holds {''.join(bad)!r}" if bad else f"it has {len(run_id)} characters, at most {MAX_RUN_ID}"
               if len(run_id) > MAX_RUN_ID else "it names no folder")
        raise ConfigError(f"--run-id {run_id!r}: a run id is one folder name of letters, digits, '.', '_' and '-' "
                          f"({why}); runs are written to OUT/MODEL/RUN-ID")
    return run_id


def default_run_id(preset: str, seed: int, content_id: str) -> str:
    """``PRESET-seedN-<first 8 digits of the dataset's content id>``: a rebuilt or edited dataset gets new runs."""
    return f"{preset}-seed{seed}-{content_id[:8]}"


def _write_json(path: pathlib.Path, obj: Any) -> None:
    write_atomic(path, (json.dumps(obj, indent=1) + "\n").encode())


def open_run(run: RunDir, resolved: dict[str, Any], resume: bool) -> None:
    """Create the run folder, or check that a resumed run was started with the same settings."""
    has_ckpt = bool(ckpt.checkpoint_names(run.checkpoints))
    if has_ckpt and not resume:
        raise ConfigError(f"{run.root} already holds a run; pass --resume to continue it or --run-id NAME "
                          f"for a new one")
    if has_ckpt and run.config.is_file():
        try:
            old = read_run_json(run.config)
        except CheckpointError:
            old = None
        if not isinstance(old, dict):
            raise CheckpointError(f"cannot resume {run.root}: its {run.config.name} is not a run config (damaged?); "
                                  f"start a new run with --run-id NAME")
        new = json.loads(json.dumps(resolved))
        if "inputs" not in (old.get("dataset") or {}):  # a run of before fit recorded its inputs
            new.get("dataset", {}).pop("inputs", None)
        train_old = (old.get("config") or {}).get("train")
        for key, default in ADDED_SETTINGS.items():  # a run of before the setting ran with its default
            if isinstance(train_old, dict) and key not in train_old:
                train_old[key] = default
        for key in RESUMABLE_CHANGES:
            section, *rest = key.split(".")
            for cfg in (old, new):
                node = cfg.get("config", {}).get(section, {})
                for part in rest[:-1]:
                    node = node.get(part, {})
                node.pop(rest[-1], None)
        diff = first_difference(old, new)
        if diff:
            raise CheckpointError(f"cannot resume {run.root}: it was started with other settings "
                                  f"({diff[0]}: {diff[1]!r} then, {diff[2]!r} now)")
    run.root.mkdir(parents=True, exist_ok=True)


def new_state(model: nn.Module, optimiser: torch.optim.Optimizer, stages: dict[str, Any]) -> dict[str, Any]:
    """All resumable state of a run in one dict (epoch = imitation epochs completed)."""
    return {"epoch": 0, "model": model.state_dict(), "optimiser": optimiser.state_dict(), "rng": rng_state(),
            "best": {"epoch": None, "val_loss": None}, "history": [], "stages": stages}


def save_checkpoint(run: RunDir, state: dict[str, Any], meta: dict[str, Any], keep: int) -> pathlib.Path:
    """The epoch's checkpoint (and ``best`` when this epoch is the best), older ones pruned."""
    meta = {**meta, "epoch": state["epoch"], "metrics": state["history"][-1] if state["history"] else {},
            "best": state["best"], "stages": state["stages"]}
    path = ckpt.save_checkpoint(run.checkpoints, f"ckpt-e{state['epoch']:04d}", state, meta)
    if state["best"]["epoch"] == state["epoch"] and state["epoch"] > 0:
        ckpt.save_checkpoint(run.root, "best", {"model": state["model"]}, meta)
    ckpt.prune(run.checkpoints, keep)
    return path


METRIC_COLUMNS = ("epoch", "train_loss", "val_loss", "val_mAcc", "samples_per_s", "loader_share", "seconds")


def _write_outputs(run: RunDir, state: dict[str, Any], record: dict[str, Any], title: str) -> None:
    """metrics.jsonl and metrics.csv (one row per imitation epoch; CSV rather than TensorBoard event files:
    any spreadsheet or pandas reads it, and it needs no extra dependency), the curves of every stage, and
    the run record."""
    write_atomic(run.metrics, "".join(json.dumps(r) + "\n" for r in state["history"]).encode())
    rows = [",".join(METRIC_COLUMNS)] + [",".join("" if r.get(c) is None else f"{r[c]:.6g}" for c in METRIC_COLUMNS)
                                         for r in state["history"]]
    write_atomic(run.root / "metrics.csv", ("\n".join(rows) + "\n").encode())
    stages = {k: v.get("epoch_losses", []) for k, v in state["stages"].items() if isinstance(v, dict)}
    training_curves(state["history"], stages, run.curve, title=title)
    _write_json(run.record, record)


# -- the loop -----------------------------------------------------------------------------------


def prepare(spec: ModelSpec, cfg: Preset, dataset: DatasetLike, train_set: SampleSet, val_set: SampleSet, run: RunDir,
            meta: dict[str, Any], cache: pathlib.Path, device: torch.device, resume: bool, group: D.Group = D.SINGLE
            ) -> tuple[nn.Module, torch.optim.Optimizer, dict[str, Any], pathlib.Path]:
    """The model and optimiser at the start of stage 4: stages 1-3 run (or cached), or a checkpoint resumed."""
    seed_everything(stage_seed(cfg.train.seed, "init"))
    model = spec.build(cfg.model).to(device)
    found = ckpt.latest_good(run.checkpoints, map_location=str(device)) if resume else None
    if found is None:
        stages = pretrain_frozen(model, spec, dataset, train_set, cfg, cache, device, group)
        has_ghosts = dataset.count("train", spec.n_normal, [g for g in spec.n_ghost if g > 0]) > 0
        stages["confidence"] = c = pretrain_confidence(model, train_set, val_set, cfg.train, device, has_ghosts, group)
        if "skipped" in c:
            logger.info("%s: stage 3 (confidence) skipped: %s", spec.name, c["skipped"])
        else:
            auc, close = c["val_ghost_auroc"], c["val_close_ahead_auroc"]
            logger.info("%s: stage 3 (confidence): %d epochs, loss %.4g -> %.4g, ghost AUROC %s on %d validation "
                        "agents (%d ghosts), %s on the %d ghosts and %d real cars close ahead", spec.name,
                        len(c["epoch_losses"]), c["epoch_losses"][0], c["epoch_losses"][-1],
                        "n/a" if auc is None else f"{auc:.3f}", c["val_agents"], c["val_ghosts"],
                        "n/a" if close is None else f"{close:.3f}", c["val_close_ahead_ghosts"],
                        c["val_close_ahead_real"])
        logger.info("%s: stage 4 (imitation): %d epochs on %d samples, validation on %d", spec.name,
                    cfg.train.imitation.epochs, len(train_set), len(val_set))
    _freeze(model.frozen_in_imitation())
    optimiser = torch.optim.Adam(_trainable(model), lr=cfg.train.imitation.lr)
    if found is None:
        state = new_state(model, optimiser, stages)
        last = save_checkpoint(run, state, meta, cfg.train.keep_checkpoints) if group.main else run.checkpoints
        return model, optimiser, state, last
    state, _, last_good = found
    model.load_state_dict(state["model"])
    optimiser.load_state_dict(state["optimiser"])
    set_rng_state(state["rng"])
    logger.info("%s: resuming %s after imitation epoch %d", spec.name, run.root, state["epoch"])
    return model, optimiser, state, last_good


def fit(model_name: str, dataset: DatasetLike, preset: str = "quick", *, out: str | pathlib.Path = "runs",
        cache: str | pathlib.Path = "cache", seed: int | None = None, device: str = "auto",
        resume: bool = False, run_id: str | None = None, overrides: Mapping[str, Any] | None = None,
        on_epoch_end: Callable[[int, dict], None] | None = None, ddp: bool = False) -> dict[str, Any]:
    """Train ``model_name`` on ``dataset`` (an ``open_dataset`` result); returns the run record.

    ``ddp``: one of the processes of ``torchrun`` (see :mod:`rlrn_model.distributed`); every rank
    returns the same record, rank 0 alone writes."""
    spec, cfg = get_spec(model_name), resolve_config(preset, dataset, seed, overrides)
    group = D.SINGLE
    if ddp:
        group, device = D.init_from_env(device)
    dev = resolve_device(device)
    try:
        return _fit_group(spec, cfg, dev, dataset, preset, model_name, out, cache, resume, run_id, on_epoch_end, group)
    finally:
        D.shutdown(group)


def _inputs_of(dataset: DatasetLike) -> dict | None:
    """The input settings of the dataset (:func:`rlrn_model.runs.input_settings`), where it has a config."""
    cfg = getattr(dataset, "config", None)
    return json.loads(json_text(input_settings(cfg))) if cfg is not None else None


def _fit_group(spec: ModelSpec, cfg: Preset, dev: torch.device, dataset: DatasetLike, preset: str, model_name: str,
               out, cache, resume: bool, run_id: str | None, on_epoch_end, group: D.Group) -> dict[str, Any]:
    """:func:`fit` in one process of the group (the only one without --ddp)."""
    torch.set_flush_denormal(True)  # denormals slow CPU matmuls 10-100x late in training
    if dev.type == "cpu":
        torch.use_deterministic_algorithms(True, warn_only=True)
    run_id = check_run_id(run_id) if run_id is not None else default_run_id(preset, cfg.train.seed, dataset.content_id)
    resolved = {"model_name": model_name, "preset": preset, "config": to_dict(cfg),
                "dataset": {"root": reopenable(dataset.root), "fingerprint": dataset.fingerprint,
                            "content": dataset.content_id, "inputs": _inputs_of(dataset)}}
    if not group.main:  # rank 0 makes and locks the run folder; the others only read it
        if not D.broadcast_flag(False, group):  # rank 0's word that the run folder is ready
            raise CheckpointError(f"rank {group.rank}: rank 0 stopped before training (rank 0 says why)")
        run = RunDir(pathlib.Path(out) / model_name / run_id)
        return _fit(spec, cfg, dev, dataset, run, resolved, pathlib.Path(cache), resume, model_name, on_epoch_end, group)
    ready = _Ready(group)
    made = missing_ancestor(pathlib.Path(out) / model_name / run_id)  # what a failure must not leave behind, empty
    made_cache = missing_ancestor(cache)
    try:
        runs_root = check_writable_dir(out, "fit --out")
        cache = check_writable_dir(cache, "fit --cache")
    except BaseException:
        ready(False)
        remove_empty_dirs(pathlib.Path(out), made)
        remove_empty_dirs(pathlib.Path(cache), made_cache)
        raise
    run = RunDir(runs_root / model_name / run_id)
    created = not run.root.exists()
    try:
        run.root.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError) as e:  # a file named like the run, or its model folder
        ready(False)
        raise WriteError(f"fit: {run.root} cannot be a run folder ({e.strerror}: a file is in the way); move it "
                         f"away or pass --run-id NAME") from None
    try:
        with exclusive_lock(run.root / ".lock"):
            return _fit(spec, cfg, dev, dataset, run, resolved, cache, resume, model_name, on_epoch_end, group, ready)
    except Locked as e:
        ready(False)
        raise CheckpointError(f"{run.root} is being trained by another fit (pid {e.holder}); wait for it to "
                              f"finish, or pass --run-id NAME for a new run") from None
    except BaseException:
        ready(False)  # the other ranks leave with one line instead of waiting for ever
        if created and not ckpt.checkpoint_names(run.checkpoints):
            shutil.rmtree(run.root, ignore_errors=True)  # nothing to resume: leave no half-made run folder
            remove_empty_dirs(run.root.parent, made)  # nor the runs/MODEL folder this call made for it
            remove_empty_dirs(cache, made_cache)
        raise


class _Ready:
    """Rank 0 tells the other ranks, once, whether the run folder is ready (True) or it stopped (False)."""

    def __init__(self, group: D.Group):
        self.group, self.said = group, False

    def __call__(self, ok: bool) -> None:
        if self.group.active and not self.said:
            self.said = True
            D.broadcast_flag(ok, self.group)


def _fit(spec: ModelSpec, cfg: Preset, dev: torch.device, dataset: DatasetLike, run: RunDir, resolved: dict[str, Any],
         cache: pathlib.Path, resume: bool, model_name: str, on_epoch_end, group: D.Group = D.SINGLE,
         ready: _Ready | None = None) -> dict[str, Any]:
    """:func:`fit` under the lock of its run folder (rank 0 writes; other ranks only compute)."""
    if group.main:
        open_run(run, resolved, resume)
        _write_json(run.config, resolved)
        if ready is not None:
            ready(True)  # the run folder is ready: the other ranks may look into it
    meta = {**resolved, "schema": data_sizes(dataset.info), **({"ddp_world": group.world} if group.active else {})}
    train_set, val_set = load_train_val(dataset, spec, cfg.train)
    model, optimiser, state, last_good = prepare(spec, cfg, dataset, train_set, val_set, run, meta, cache, dev, resume,
                                                 group)
    record = {**resolved, "run_dir": str(run.root), "device": str(dev), "status": "running", "stages": state["stages"],
              "train_samples": len(train_set), "val_samples": len(val_set)}
    try:
        for epoch in range(state["epoch"], cfg.train.imitation.epochs):
            stats = train_epoch(model, optimiser, train_set, cfg.train, epoch, dev, str(last_good), group)
            val = evaluate(model, val_set, cfg.train.batch_size, dev, cfg.train.missed_brake_weight)
            state["history"].append({"epoch": epoch + 1, **stats, "val_loss": val["loss"], "val_mAcc": val["mAcc"]})
            if state["best"]["val_loss"] is None or val["loss"] < state["best"]["val_loss"]:
                state["best"] = {"epoch": epoch + 1, "val_loss": val["loss"], "val_mAcc": val["mAcc"]}
            state.update(epoch=epoch + 1, model=model.state_dict(), optimiser=optimiser.state_dict(), rng=rng_state())
            if group.main:
                last_good = save_checkpoint(run, state, meta, cfg.train.keep_checkpoints)
                _write_outputs(run, state, {**record, "best": state["best"], "epochs_done": epoch + 1}, model_name)
                logger.info("%s epoch %d: train %.4g, val %.4g, val mAcc %.3f, %.0f samples/s", model_name, epoch + 1,
                            stats["train_loss"], val["loss"], val["mAcc"], stats["samples_per_s"])
            if on_epoch_end is not None:
                on_epoch_end(epoch + 1, state)
    except NonFiniteLossError as e:
        if group.main:
            _write_outputs(run, state, {**record, "best": state["best"], "status": f"stopped: {e}",
                                        "epochs_done": state["epoch"]}, model_name)
        raise
    record.update(status="finished", best=state["best"], epochs_done=state["epoch"])
    if group.main:
        _write_outputs(run, state, record, model_name)
    D.barrier(group)  # every rank ends after the run record is written
    return record
