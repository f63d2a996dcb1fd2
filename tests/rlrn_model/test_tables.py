"""rlrn_model/tables.py on a small synthetic result set whose every value is known."""

from __future__ import annotations

import numpy as np
import pytest

from rlrn_model import tables as T
from rlrn_model.evaluation import Predictions

LABEL = np.array([0.0, 0.3, 0.0])
FOOLED = np.array([0.0, 0.0, 1.0])


def make(model: str, fooled_by_ghosts: bool, n_scenes: int = 20, n_normal=(1, 3), brake_clean: float = 0.0):
    """Every scene at every N_v with N_g = 0, 1, 2; the ghost variants of odd scenes are relevant (the fooled
    expert brakes). A model 'fooled_by_ghosts' predicts the fooled action on every relevant sample, else the
    label; its clean brake is ``brake_clean``."""
    rows = []
    for k in n_normal:
        for i in range(n_scenes):
            for g in (0, 1, 2):
                relevant = g > 0 and i % 2 == 1
                target = LABEL
                fooled = FOOLED if relevant else LABEL
                pred = FOOLED if (relevant and fooled_by_ghosts) else LABEL + [0, 0, brake_clean]
                rows.append((f"s{i}-k{k}", k, g, pred, target, fooled, ["ahead"] * g if relevant else ["uniform"] * g))
    scene, k, g, pred, target, fooled, place = zip(*rows)
    p = Predictions(model, f"{model}.parquet", np.array([f"{s}/v{a}g{b}" for s, a, b in zip(scene, k, g)]),
                    np.array(scene), np.array(k), np.array(g), np.array(pred, float), np.array(target, float),
                    np.array(fooled, float))
    agents_place = [["", *([""] * kk), *pl] for kk, pl in zip(k, place)]
    agents_kind = [["", *([""] * kk), *(["phantom"] * len(pl))] for kk, pl in zip(k, place)]
    is_ghost = [[False] * (1 + kk) + [True] * gg for kk, gg in zip(k, g)]
    # a detector that scores ghosts 0.9 and real agents 0.1, except real agent 1 of every sample at 0.95
    scores = [[0.1, 0.95, *([0.1] * (kk - 1)), *([0.9] * gg)] for kk, gg in zip(k, g)]
    return T.score(p, agents_place, agents_kind, scores, is_ghost)


@pytest.fixture(scope="module")
def scored():
    return {"baseline": make("baseline", True), "rlrn-t": make("rlrn-t", False),
            "cil-net": make("cil-net", True, brake_clean=0.05), "rlrn-wo-c": make("rlrn-wo-c", True)}


def test_sample_scores_are_the_paper_mAcc():
    # errors 0.1, 0.3, 0.5, 1.0, 2.0 -> below 4, 3, 2, 1 and 0 of the thresholds 0.2, 0.4, 0.8, 1.6
    pred = np.array([[0.1, 0, 0], [0.3, 0, 0], [0.5, 0, 0], [1.0, 0, 0], [2.0, 0, 0]])
    np.testing.assert_allclose(T.sample_scores(pred, np.zeros_like(pred)), [1.0, 0.75, 0.5, 0.25, 0.0])


def test_table1_values_counts_and_intervals(scored):
    t1 = T.table1(scored)
    # fooled models: error 1.3 on the 20 relevant of 40 ghost samples (score 0.25), 0 elsewhere (score 1)
    c = t1["baseline"][3]
    assert c["mAcc"] == pytest.approx((20 * 0.25 + 20 * 1.0) / 40) and c["n"] == 40 and c["scenes"] == 20
    assert c["ci"][0] <= c["mAcc"] <= c["ci"][1] and c["ci"][0] < c["ci"][1]
    assert t1["rlrn-t"][3]["mAcc"] == 1.0 and t1["rlrn-t"][3]["ci"] == [1.0, 1.0]
    rel = T.table1(scored, "relevant")
    assert rel["baseline"][1]["mAcc"] == pytest.approx(0.25) and rel["baseline"][1]["n"] == 20
    assert T.table1(scored) == t1  # seeded: the same intervals again


def test_table2_mce_relative_to_baseline(scored):
    t2 = T.table2(scored)
    assert t2["baseline"]["mCE"][1] == pytest.approx(1.0)
    assert t2["rlrn-t"]["mCE"][1] == pytest.approx(0.0)  # no error where the baseline errs
    assert t2["rlrn-t"]["mAcc_nv3"] == 1.0
    assert T.table2({"rlrn-t": scored["rlrn-t"]}) == {}


def test_table3_relevant_scenes_with_and_without_their_ghosts(scored):
    t3 = T.table3(scored, "relevant")
    assert t3["baseline"]["3/0"]["mAcc"] == 1.0 and t3["baseline"]["3/0"]["n"] == 10  # the odd scenes, clean
    assert t3["baseline"]["3/2"]["mAcc"] == pytest.approx(0.25)
    assert t3["baseline"]["4/0"]["n"] == 0 and t3["baseline"]["4/0"]["mAcc"] is None  # no N_v = 4


def test_table4_and_phantom_brakes(scored):
    t4 = T.table4(scored)
    assert t4["baseline"][1]["mB"] == pytest.approx(0.5) and t4["baseline"][0]["mB"] == 0.0
    assert t4["rlrn-t"][1]["mA"] == pytest.approx(0.3) and t4["baseline"][0]["expert_mB"] == 0.0
    ph = T.phantom_brakes(scored["baseline"])
    assert ph[0]["rate"] == 0.0 and ph[2]["rate"] == pytest.approx(0.5) and ph[2]["n"] == 20


def test_paired_effect_per_placement(scored):
    e = T.paired(scored["baseline"], 3, 1, "t")
    assert e["scenes"] == 20 and e["abs_d_brake"] == pytest.approx(0.5) and e["abs_d_throttle"] == pytest.approx(0.15)
    assert e["placement"]["ahead"]["abs_d_brake"] == 1.0 and e["placement"]["uniform"]["abs_d_brake"] == 0.0
    assert e["d_brake_ci"][0] > 0
    assert T.paired(scored["rlrn-t"], 3, 1, "t")["abs_d_brake"] == 0.0


def test_ghost_detection_auroc(scored):
    d = T.ghost_detection(scored["rlrn-t"])
    # every ghost (0.9) beats every real agent (0.1) except one real agent per sample at 0.95
    n_real = d["real"]
    assert d["auroc"] == pytest.approx(1.0 - 120 / n_real)
    assert d["placement"]["ahead"]["ghosts"] + d["placement"]["uniform"]["ghosts"] == d["ghosts"]


def test_ghost_detection_close_ahead_ranks_the_ghosts_against_the_real_cars_close_ahead_only():
    """Close ahead: the first ghost and real agent 1 of every sample. The detector gives real agent 1 0.95
    and ghosts 0.9, so among the agents close ahead every real car outranks every ghost: AUROC 0. Unknown
    places (no flags): None, not a guess."""
    s = make("rlrn-t", False)
    flags = [[False, True, *([False] * (len(gh) - 2 - int(sum(gh)))), *([True, False][:int(sum(gh))])]
             for gh in s.is_ghost]
    scored_with_close = T.score(s.p, s.agent_placement, s.agent_kind, s.ghost_score, s.is_ghost, flags)
    d = T.ghost_detection(scored_with_close)
    n_samples, n_ghost_samples = len(s.is_ghost), sum(1 for gh in s.is_ghost if any(gh))
    assert d["close_ahead"] == {"auroc": 0.0, "ghosts": n_ghost_samples, "real": n_samples}
    plain = T.ghost_detection(s)
    assert plain["close_ahead"] is None  # the flags change nothing else
    assert {k: v for k, v in d.items() if k != "close_ahead"} == {k: v for k, v in plain.items() if k != "close_ahead"}
    only_real = T.score(s.p, s.agent_placement, s.agent_kind, s.ghost_score, s.is_ghost,
                        [[False, True, *([False] * (len(gh) - 2))] for gh in s.is_ghost])
    assert T.ghost_detection(only_real)["close_ahead"] == {"auroc": None, "ghosts": 0, "real": n_samples}


def test_claims_hold_or_not_with_numbers(scored):
    t1, t3 = T.table1(scored), T.table3(scored)
    paired = {m: T.paired(s, 3, 1, m) for m, s in scored.items()}
    out = {c["claim"].split(" ")[0] + c["claim"].split(" ")[1]: c for c in
           T.claims(t1, t3, paired, {m: t1[m] for m in ("rlrn-t", "rlrn-wo-c")})}
    assert out["RLRN-Tis"]["holds"] is True
    base = out["Baselineis"]  # clean it ties the best (1.0); with 2 ghosts it falls to 0.625: a collapse
    assert base["holds"] is True and "1.000 clean -> 0.625 with 2 ghosts (-38%" in base["numbers"]
    assert out["ThemB"]["holds"] is True  # baseline and cil-net rise, rlrn-t flat
    assert out["Everyablation"]["holds"] is True
    worse = {**scored, "baseline": make("baseline", True, brake_clean=0.3)}  # clean error 0.3: score 0.75
    t3w = T.table3(worse)
    c = next(c for c in T.claims(T.table1(worse), t3w, paired, {}) if c["claim"].startswith("Baseline"))
    assert c["holds"] is False and "rlrn-t 1.000 > baseline 0.750" in c["numbers"]
    missing = T.claims({}, {}, {}, {})
    assert all(c["holds"] is None and "not checked" in c["numbers"] for c in missing)


def _hard(model: str, pred_brake, target_brake):
    """One clean sample per (pred, target) brake pair at N_v = 3."""
    n = len(pred_brake)
    pred = np.array([[0.0, 0.0, b] for b in pred_brake])
    target = np.array([[0.0, 0.0, b] for b in target_brake])
    p = Predictions(model, f"{model}.parquet", np.array([f"s{i}/v3g0" for i in range(n)]),
                    np.array([f"s{i}" for i in range(n)]), np.full(n, 3), np.zeros(n, int), pred, target, target)
    return T.score(p, [["", "", "", ""]] * n, [["", "", "", ""]] * n)


def test_hard_brake_recall_and_precision():
    s = _hard("baseline", pred_brake=[0.6, 0.2, 0.9, 0.5, 0.0], target_brake=[0.7, 0.8, 0.1, 0.5, 0.0])
    hb = T.hard_brakes(s, 0)
    assert (hb["expert"], hb["model"], hb["both"]) == (3, 3, 2)  # brake >= 0.5 on each side; 0.5 counts
    assert hb["recall"] == pytest.approx(2 / 3) and hb["precision"] == pytest.approx(2 / 3)
    none = T.hard_brakes(_hard("baseline", [0.1], [0.2]), 0)
    assert none["recall"] is None and none["precision"] is None
    # a phantom brake: the model's >= 0.5 where the expert's < 0.05: none here (the expert brakes 0.1 under 0.9)
    assert T.phantom_brakes(s, n_normal=None)[0]["rate"] == 0.0
    assert T.phantom_brakes(_hard("baseline", [0.5, 0.6], [0.04, 0.05]), n_normal=None)[0]["rate"] == 0.5


def test_robustness_checks_on_a_fooled_baseline_and_a_robust_rlrn_t(scored):
    """The synthetic baseline takes every relevant ghost for real (brake 1 where the expert brakes 0), rlrn-t never
    does: the baseline falls, phantom-brakes and changes its brake; rlrn-t keeps its mAcc and never phantom-brakes."""
    checks = {c["check"]: c for c in T.robustness_checks(scored)}
    fall = checks["baseline: mAcc falls from N_g = 0 to 2"]
    assert fall["value"] == pytest.approx(1.0 - (20 * 0.25 + 20 * 1.0) / 40) and fall["holds"]  # 1 - 0.625
    rel = checks["baseline: mAcc falls from N_g = 0 to 2 on ghost-relevant scenes"]
    assert rel["value"] == pytest.approx(0.75) and rel["holds"]
    assert checks["baseline: paired mean |d brake|, N_v = 3, N_g 0 -> 2"]["value"] == pytest.approx(0.5)
    ph = checks["baseline: phantom-brake rate at N_g = 2 (brake >= 0.5 where the expert's < 0.05)"]
    assert ph["value"] == pytest.approx(0.5) and ph["holds"]
    assert checks["rlrn-t: mAcc at N_g = 2 over its clean mAcc"]["value"] == 1.0
    assert checks["rlrn-t minus baseline: mAcc at N_g = 2"]["value"] == pytest.approx(0.375)
    assert checks["rlrn-t: phantom-brake rate at N_g = 2 over the baseline's"]["value"] == 0.0
    recall = checks["baseline, clean: hard-brake recall (brake >= 0.5 where the expert's is)"]
    assert recall["value"] is None and recall["holds"] is None  # the synthetic expert never brakes hard
    only_base = T.robustness_checks({"baseline": scored["baseline"]})
    assert not any(c["check"].startswith("rlrn-t") for c in only_base)
