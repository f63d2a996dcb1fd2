"""The metrics of Section V-C, exactly as the paper writes them, plus the ghost AUROC of stage 3.

Actions are (steer, throttle, brake) rows; ``pred`` and ``target`` are arrays of shape (n, 3).

* ``acc_tau = 1/n * sum_i 1( |st - st_g| + |ac - ac_g| + |br - br_g| < tau )``
* ``mAcc = 1/|Gamma| * sum_{tau in Gamma} acc_tau``,  Gamma = {0.2, 0.4, 0.8, 1.6}
* ``Err_A^h = 1 - mAcc_A^h``;  ``mCE_A = 1/m * sum_{i=1..m} Err_A^{h_i} / Err_baseline^{h_i}``
* ``mA = 1/n * sum_i ac_i`` (mean predicted throttle), ``mB = 1/n * sum_i br_i`` (mean predicted brake)
"""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

THRESHOLDS = (0.2, 0.4, 0.8, 1.6)  # Gamma of the paper
STEER, THROTTLE, BRAKE = 0, 1, 2


def _actions(a: object, what: str) -> np.ndarray:
    arr = np.asarray(a, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"{what} must have shape (n, 3) [steer, throttle, brake], got {arr.shape}")
    return arr


def action_error(pred: object, target: object) -> np.ndarray:
    """Per case ``|st - st_g| + |ac - ac_g| + |br - br_g|``. Shapes: (n, 3), (n, 3) -> (n,)."""
    p, t = _actions(pred, "pred"), _actions(target, "target")
    if p.shape != t.shape:
        raise ValueError(f"pred {p.shape} and target {t.shape} differ")
    return np.abs(p - t).sum(axis=1)


def accuracy_at(pred: object, target: object, tau: float) -> float:
    """acc_tau: share of cases whose summed absolute error is below ``tau`` (strictly)."""
    err = action_error(pred, target)
    if len(err) == 0:
        raise ValueError("no cases to score")
    return float(np.mean(err < tau))


def mean_accuracy(pred: object, target: object, thresholds: Sequence[float] = THRESHOLDS) -> float:
    """mAcc: the mean of acc_tau over the thresholds Gamma."""
    return float(np.mean([accuracy_at(pred, target, tau) for tau in thresholds]))


def mean_corruption_error(macc: Mapping[object, float] | Sequence[float],
                          macc_baseline: Mapping[object, float] | Sequence[float]) -> float:
    """mCE of a model over test sets h_1..h_m from its mAcc and the baseline's on the same sets.

    Either two sequences in the same order or two mappings with the same keys (e.g. N_g).
    """
    if isinstance(macc, Mapping) != isinstance(macc_baseline, Mapping):
        raise ValueError("pass two mappings or two sequences")
    if isinstance(macc, Mapping):
        if set(macc) != set(macc_baseline):
            raise ValueError(f"test sets differ: {sorted(map(str, macc))} vs {sorted(map(str, macc_baseline))}")
        keys = list(macc)
        a = np.array([macc[k] for k in keys], dtype=np.float64)
        b = np.array([macc_baseline[k] for k in keys], dtype=np.float64)
    else:
        a, b = np.asarray(macc, dtype=np.float64), np.asarray(macc_baseline, dtype=np.float64)
        if a.shape != b.shape:
            raise ValueError(f"{len(a)} test sets for the model, {len(b)} for the baseline")
    if len(a) == 0:
        raise ValueError("no test sets")
    err_base = 1.0 - b
    if np.any(err_base == 0):
        raise ValueError("the baseline's error rate is 0 on a test set: mCE is undefined")
    return float(np.mean((1.0 - a) / err_base))


def mean_acceleration(pred: object) -> float:
    """mA: mean predicted throttle."""
    return float(np.mean(_actions(pred, "pred")[:, THROTTLE]))


def mean_brake(pred: object) -> float:
    """mB: mean predicted brake."""
    return float(np.mean(_actions(pred, "pred")[:, BRAKE]))


def auroc(scores: object, labels: object) -> float | None:
    """Area under the ROC curve (ties count one half); None when a class is absent.

    The Mann-Whitney statistic with average ranks: P(score of a positive > score of a negative).
    """
    s = np.asarray(scores, dtype=np.float64).ravel()
    y = np.asarray(labels, dtype=bool).ravel()
    n_pos, n_neg = int(y.sum()), int((~y).sum())
    if n_pos == 0 or n_neg == 0:
        return None
    order = np.argsort(s, kind="mergesort")
    ranks = np.empty(len(s))
    sorted_s = s[order]
    # average ranks over ties
    starts = np.r_[0, np.flatnonzero(np.diff(sorted_s)) + 1]
    ends = np.r_[starts[1:], len(s)]
    avg = (starts + ends + 1) / 2.0  # 1-based average rank of each tie group
    ranks[order] = np.repeat(avg, ends - starts)
    return float((ranks[y].sum() - n_pos * (n_pos + 1) / 2.0) / (n_pos * n_neg))
