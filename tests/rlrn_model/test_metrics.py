"""rlrn_model/metrics.py against hand-computed values."""

from __future__ import annotations

import numpy as np
import pytest

from rlrn_model.metrics import (THRESHOLDS, accuracy_at, action_error, auroc, mean_acceleration, mean_accuracy,
                                mean_brake, mean_corruption_error)

# four cases; summed absolute errors 0.1, 0.3, 0.7 and 2.0
PRED = np.array([[0.1, 0.5, 0.0], [0.0, 0.2, 0.3], [-0.5, 1.0, 0.0], [1.0, 0.0, 1.0]])
TRUE = np.array([[0.0, 0.5, 0.0], [0.0, 0.4, 0.2], [-0.3, 0.5, 0.0], [0.0, 0.0, 0.0]])


def test_action_error_is_the_sum_of_absolute_errors():
    assert action_error(PRED, TRUE) == pytest.approx([0.1, 0.3, 0.7, 2.0])


def test_acc_tau_and_macc_by_hand():
    assert THRESHOLDS == (0.2, 0.4, 0.8, 1.6)
    assert [accuracy_at(PRED, TRUE, t) for t in THRESHOLDS] == pytest.approx([0.25, 0.5, 0.75, 0.75])
    assert mean_accuracy(PRED, TRUE) == pytest.approx((0.25 + 0.5 + 0.75 + 0.75) / 4)  # 0.5625


def test_acc_tau_is_strict():
    p, t = np.array([[0.2, 0.0, 0.0]]), np.zeros((1, 3))
    assert accuracy_at(p, t, 0.2) == 0.0 and accuracy_at(p, t, 0.2000001) == 1.0


def test_mce_by_hand():
    # Err_A = 1 - mAcc_A: (0.4, 0.5); Err_base: (0.8, 0.5) -> (0.4/0.8 + 0.5/0.5) / 2 = 0.75
    assert mean_corruption_error([0.6, 0.5], [0.2, 0.5]) == pytest.approx(0.75)
    assert mean_corruption_error({0: 0.6, 1: 0.5}, {1: 0.5, 0: 0.2}) == pytest.approx(0.75)
    assert mean_corruption_error([0.3, 0.7], [0.3, 0.7]) == pytest.approx(1.0)  # the baseline against itself
    with pytest.raises(ValueError, match="test sets differ"):
        mean_corruption_error({0: 0.5}, {1: 0.5})
    with pytest.raises(ValueError, match="undefined"):
        mean_corruption_error([0.5], [1.0])


def test_ma_and_mb_are_mean_predicted_throttle_and_brake():
    assert mean_acceleration(PRED) == pytest.approx((0.5 + 0.2 + 1.0 + 0.0) / 4)
    assert mean_brake(PRED) == pytest.approx((0.0 + 0.3 + 0.0 + 1.0) / 4)


def test_shape_errors():
    with pytest.raises(ValueError, match=r"shape \(n, 3\)"):
        mean_accuracy(np.zeros((2, 2)), np.zeros((2, 2)))


def test_auroc_by_hand():
    assert auroc([0.9, 0.8, 0.3, 0.1], [1, 1, 0, 0]) == 1.0
    assert auroc([0.1, 0.2, 0.8, 0.9], [1, 1, 0, 0]) == 0.0
    # positives 0.8, 0.4; negatives 0.6, 0.4 (a tie): pairs 1 + 1 + 0 + 0.5 over 4
    assert auroc([0.8, 0.4, 0.6, 0.4], [1, 1, 0, 0]) == pytest.approx(0.625)
    assert auroc([0.5, 0.6], [0, 0]) is None


def _auroc_reference(scores, labels):
    """The definition, brute force: P(score of a positive > score of a negative), ties counting one half."""
    s, y = np.asarray(scores, float), np.asarray(labels, bool)
    pos, neg = s[y][:, None], s[~y][None, :]
    return float(((pos > neg) + 0.5 * (pos == neg)).mean())


@pytest.mark.parametrize("seed", range(5))
def test_auroc_matches_the_reference(seed):
    rng = np.random.default_rng(seed)
    y = rng.random(300) < 0.3
    s = np.round(rng.normal(y * 0.7, 1.0), 1)  # rounded: many ties
    assert auroc(s, y) == pytest.approx(_auroc_reference(s, y), abs=1e-12)
