"""rlrn_data.agents.tracking: the causes of hazards over time, and pedal flips."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from rlrn_data.agents.tracking import FLIP_WINDOW, HAZARD_CAUSES, HazardCauses, PedalFlips
from rlrn_data.config import ExpertConfig

CFG = ExpertConfig()
C = {name: i for i, name in enumerate(HAZARD_CAUSES)}


def decision(reacted: bool, gap: float, speed: float, accel: float = 0.0):
    """One ego's decision: its corridor leader at ``gap`` [m] with ``speed`` and ``accel``."""
    return SimpleNamespace(hazard=np.array([0 if reacted else -1]),
                           leader=SimpleNamespace(gap=np.array([gap]), speed=np.array([speed]), accel=np.array([accel])))


def step(causes, t, leader, gap, v_lead, v=25.0, accel=0.0, lane="A1_1", reacted=True):
    return int(causes.update(t, ["ego"], [lane], [leader], np.array([v]), decision(reacted, gap, v_lead, accel))[0])


def test_a_leader_that_appears_inside_the_kept_gap_is_a_cut_in_for_a_while():
    c = HazardCauses(CFG)
    assert step(c, 0.0, "", 1e9, 0.0, reacted=False) == C["none"]
    keep = CFG.idm_min_gap + CFG.idm_headway * 25.0  # 27 m
    assert step(c, 10.0, "car", keep - 15.0, 22.0) == C["cut_in"]
    assert step(c, 10.0 + CFG.cut_in_window - 0.1, "car", keep - 10.0, 22.0) == C["cut_in"]
    assert step(c, 10.0 + CFG.cut_in_window + 0.1, "car", keep - 8.0, 22.0) == C["closing"]  # then it is closing


def test_a_leader_approached_from_afar_is_not_a_cut_in():
    c = HazardCauses(CFG)
    assert step(c, 0.0, "car", 80.0, 20.0) == C["closing"]
    assert step(c, 1.0, "car", 75.0, 25.0) == C["following"]
    assert step(c, 2.0, "car", 74.0, 22.0, accel=-3.0) == C["leader_braking"]


def test_the_egos_own_lane_change_behind_a_car_is_not_a_cut_in():
    c = HazardCauses(CFG)
    step(c, 0.0, "", 1e9, 0.0, lane="A1_1", reacted=False)
    assert step(c, 1.0, "car", 10.0, 25.0, lane="A1_2") != C["cut_in"]  # the ego changed lanes, same edge


def test_no_reaction_is_no_cause_and_egos_that_leave_are_forgotten():
    c = HazardCauses(CFG)
    assert step(c, 0.0, "car", 10.0, 20.0, reacted=False) == C["none"]
    c.update(1.0, [], [], [], np.zeros(0), SimpleNamespace(hazard=np.zeros(0, int), leader=None))
    assert not c._onset and not c._lane


def test_flips_count_a_hard_brake_near_a_firm_throttle_either_way():
    f = PedalFlips()
    f.update(0.0, ["a", "b"], np.array([0.4, 0.0]), np.array([0.0, 0.6]))
    f.update(FLIP_WINDOW - 0.1, ["a", "b"], np.array([0.0, 0.35]), np.array([0.7, 0.0]))  # both flip
    f.update(2.0, ["a", "b"], np.array([0.5, 0.0]), np.array([0.0, 0.0]))  # long after: not a flip
    f.update(2.1, ["a", "b"], np.array([0.29, 0.0]), np.array([0.0, 0.49]))  # below both thresholds
    assert f.steps == 8 and f.flips == 2
