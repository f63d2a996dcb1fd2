"""Predictions of a trained run on a split, one Parquet row per sample (the input of the evaluation).

Columns: ``sample_id``, ``scene_id``, ``n_normal``, ``n_ghost``, ``pred_steer``, ``pred_throttle``,
``pred_brake``, the expert ``steer``, ``throttle``, ``brake``, the expert with the sample's ghosts taken
for real ``fooled_steer``, ``fooled_throttle``, ``fooled_brake`` (the dataset's
``action_if_ghosts_real``: what makes a sample ghost-relevant), and per real agent (ego first, the
dataset's agent order) ``ghost_score`` (the stage-3 classifier's probability that the agent is a
ghost; null for models without a confidence module or whose stage 3 was skipped) and
``agent_is_ghost`` (the label, so the scores can be scored without the dataset).

What ``ghost_score`` means depends on the model. The classifier is trained in stage 3 only (the
paper trains no classifier end to end) and applied to the final p_i = [k_i, v_i]. For ``rlrn-f`` the
confidence path is frozen after stage 3, so the score is exactly the pre-trained classifier's. For
the others, stage 4 moves p_i and the stale classifier reads it as a probe of how much ghost evidence
the end-to-end representation still carries in the stage-3 coordinates (expect a lower AUROC than
the stage-3 figure in the run record).

``out`` must end in ``.parquet``, lie outside every dataset folder (a folder with an rlrn
``manifest.json`` above it), and may replace only an earlier predictions file unless ``force``: a
typo must not overwrite a manifest, a shard or a user's file.

The checkpoint is ``best`` of the run (the latest good one if the run has no best yet). It must be of
a registered model and fit the dataset's sizes (history length, route points, BEV height and width).
"""

from __future__ import annotations

import logging
import pathlib
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import torch

from rlrn_common.files import WriteError, check_writable_dir, write_atomic
from rlrn_data.reader import DatasetLike, dataset_above

from .errors import ConfigError
from .runs import MODEL_KEYS, check_inputs, has_ghost_scores, load_run_model, resolve_device, to_device

logger = logging.getLogger("rlrn_model")

PREDICTION_SCHEMA = pa.schema([
    ("sample_id", pa.string()), ("scene_id", pa.string()), ("n_normal", pa.int32()), ("n_ghost", pa.int32()),
    ("pred_steer", pa.float32()), ("pred_throttle", pa.float32()), ("pred_brake", pa.float32()),
    ("steer", pa.float32()), ("throttle", pa.float32()), ("brake", pa.float32()),
    ("fooled_steer", pa.float32()), ("fooled_throttle", pa.float32()), ("fooled_brake", pa.float32()),
    ("ghost_score", pa.list_(pa.float32())), ("agent_is_ghost", pa.list_(pa.bool_())),
])


def is_predictions_file(path: pathlib.Path) -> bool:
    """Whether ``path`` is a Parquet file this module wrote (its schema carries ``rlrn.model_name``)."""
    try:
        meta = pq.read_schema(path).metadata or {}
    except (OSError, pa.ArrowException):
        return False
    return b"rlrn.model_name" in meta and b"rlrn.dataset_content" in meta


def check_predictions_out(out: str | pathlib.Path, force: bool = False) -> pathlib.Path:
    """``out`` if predictions may be written there, else a one-line error (see the module docstring)."""
    out = pathlib.Path(out)
    if out.is_dir():
        raise WriteError(f"predict --out {out} is a folder; name the Parquet file to write, e.g. {out / 'preds.parquet'}")
    if out.suffix != ".parquet":
        raise ConfigError(f"predict --out {out}: predictions are written to a .parquet file (e.g. preds.parquet)")
    folder = dataset_above(out.parent)
    if folder is not None:
        raise WriteError(f"predict --out {out} lies inside the dataset folder {folder}; write predictions "
                         f"outside it (a dataset holds only what rlrn-data build wrote)")
    if out.exists() and not force and not is_predictions_file(out):
        raise WriteError(f"predict --out {out} exists and is not an earlier predictions file; pass --force to "
                         f"replace it")
    return out


@torch.no_grad()
def predict(run_dir: str | pathlib.Path, dataset: DatasetLike, split: str = "eval", out: str | pathlib.Path = "preds.parquet",
            batch_size: int = 256, device: str = "auto", force: bool = False) -> dict[str, Any]:
    """Write the predictions of ``run_dir`` on ``split`` of ``dataset`` to ``out``; returns a summary."""
    out = check_predictions_out(out, force)
    splits = [s.name for s in getattr(getattr(dataset, "config", None), "splits", ())]
    if splits and split not in splits:  # an empty file of no rows, exit 0, was a silent wrong result
        raise ConfigError(f"--split {split!r} is not a split of {dataset.root} (it has: {', '.join(splits)})")
    torch.set_flush_denormal(True)
    dev = resolve_device(device)
    model, meta = load_run_model(run_dir, dataset.info, dev)
    if getattr(dataset, "config", None) is not None:  # a dataset of other BEV/history settings fits the shapes
        check_inputs(pathlib.Path(run_dir), meta, dataset.config, str(dataset.root), "predict with it")
    has_scores = has_ghost_scores(model, meta)
    parts = dataset.partitions(split)
    sets = [dataset.load(split, n_normal=k, n_ghost=g) for k, g in parts]
    columns: dict[str, list] = {name: [] for name in PREDICTION_SCHEMA.names}
    for sample_set in sets:
        for batch in sample_set.batches(batch_size, shuffle=False):
            b = to_device(batch, dev, MODEL_KEYS)
            out_ = model(b)
            action = out_["action"].cpu().numpy()
            mask = batch["agent_mask"].numpy()
            expert = batch["action"].numpy()
            fooled = batch["action_if_ghosts_real"].numpy()
            columns["sample_id"] += list(batch["sample_id"])
            columns["scene_id"] += list(batch["scene_id"])
            columns["n_normal"] += batch["n_normal"].tolist()
            columns["n_ghost"] += batch["n_ghost"].tolist()
            for i, name in enumerate(("steer", "throttle", "brake")):
                columns[f"pred_{name}"] += action[:, i].tolist()
                columns[name] += expert[:, i].tolist()
                columns[f"fooled_{name}"] += fooled[:, i].tolist()
            ghost = batch["agent_is_ghost"].numpy()
            columns["agent_is_ghost"] += [g[m].tolist() for g, m in zip(ghost, mask)]
            if has_scores:
                scores = torch.sigmoid(out_["ghost_logit"]).cpu().numpy()
                columns["ghost_score"] += [s[m].tolist() for s, m in zip(scores, mask)]
            else:
                columns["ghost_score"] += [None] * len(mask)
    table = pa.table(columns, schema=PREDICTION_SCHEMA.with_metadata({
        "rlrn.model_name": str(meta.get("model_name")), "rlrn.run": str(run_dir), "rlrn.split": split,
        "rlrn.checkpoint_epoch": str(meta.get("epoch")), "rlrn.checkpoint_sha256": str(meta.get("sha256")),
        "rlrn.dataset_fingerprint": str(dataset.fingerprint),
        "rlrn.dataset_content": str(dataset.content_id)}))
    check_writable_dir(out.parent, "predict --out: the folder")
    buf = pa.BufferOutputStream()
    pq.write_table(table, buf)
    write_atomic(out, buf.getvalue().to_pybytes())
    errors = [table[f"pred_{n}"].to_numpy() - table[n].to_numpy() for n in ("steer", "throttle", "brake")]
    return {"rows": table.num_rows, "out": str(out), "model_name": meta.get("model_name"),
            "epoch": meta.get("epoch"), "ghost_scores": has_scores, "partitions": parts if parts else "all",
            "mean_abs_error": float(np.mean(np.abs(np.stack(errors))))}
