"""Prediction files of ``rlrn-train predict`` as arrays: the input of every evaluation.

One row per sample, with the expert's label and the *fooled* expert's action ``fooled_*`` (the dataset's
``action_if_ghosts_real``). A sample is **ghost-relevant** when the fooled expert differs from the label
by more than the smallest mAcc threshold, 0.2, summed over the three actions. The numbers computed from
them are in :mod:`rlrn_model.tables` (``rlrn-train ghost-effect``, ``rlrn-train report``).
"""

from __future__ import annotations

import pathlib
from dataclasses import dataclass

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from rlrn_common.files import regular_file

from .errors import PredictionsError
from .metrics import THRESHOLDS

MAX_PREDICTIONS_BYTES = 2**34  # 16 GiB: a prediction row is ~100 bytes, the paper's eval split 10^5 rows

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
    """Read a file of ``rlrn-train predict``; a missing, irregular (a folder, a device, a FIFO) or foreign
    file is a one-line PredictionsError (exit code 3)."""
    path = pathlib.Path(path)
    # checked before reading: /dev/zero or a FIFO never ends
    regular_file(path, MAX_PREDICTIONS_BYTES, lambda m: PredictionsError(f"cannot read predictions: {m}"))
    try:
        t = pq.read_table(path)
    except (OSError, pa.ArrowInvalid, ValueError) as e:
        first = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise PredictionsError(f"{path}: cannot read predictions ({first})") from None
    need = ["sample_id", "scene_id", "n_normal", "n_ghost", *(f"{k}{a}" for k in ("pred_", "", "fooled_")
                                                              for a in ACTIONS)]
    missing = [c for c in need if c not in t.column_names]
    if missing:
        raise PredictionsError(f"{path}: not a predictions file of rlrn-train predict (no column {missing[0]!r}; "
                          f"predictions made before the expert's columns lack fooled_*: predict again)")
    col = {c: t.column(c).to_numpy(zero_copy_only=False) for c in need}
    stack = lambda prefix: np.stack([col[f"{prefix}{a}"] for a in ACTIONS], 1).astype(np.float64)  # noqa: E731
    model = (t.schema.metadata or {}).get(b"rlrn.model_name", path.stem.encode()).decode()
    return Predictions(model, str(path), col["sample_id"], col["scene_id"], col["n_normal"], col["n_ghost"],
                       stack("pred_"), stack(""), stack("fooled_"))
