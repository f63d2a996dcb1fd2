"""rlrn_data.interaction on a hand-made table whose figures are known."""

from __future__ import annotations

import math

import pyarrow as pa
import pytest

from rlrn_data.interaction import figure_checks, format_figures, interaction_figures


def table(rows):
    """rows: (n_ghost, (steer, throttle, brake), mode, gap, hazard_agent, fooled (3,), placements, kinds)."""
    cols = {"n_ghost": [], "steer": [], "throttle": [], "brake": [], "expert_mode": [], "hazard_gap": [],
            "hazard_agent": [], "action_if_ghosts_real": [], "agent_ghost_placement": [], "agent_ghost_kind": []}
    for g, (st, th, br), mode, gap, ha, fooled, places, kinds in rows:
        for k, v in zip(cols, (g, st, th, br, mode, gap, ha, fooled, ["", *places], ["", *kinds])):
            cols[k].append(v)
    types = {"n_ghost": pa.int32(), "expert_mode": pa.int8(), "hazard_agent": pa.int8(),
             "action_if_ghosts_real": pa.list_(pa.float32(), 3)}
    return pa.table({k: pa.array(v, type=types.get(k, pa.float32() if k in ("steer", "throttle", "brake",
                                                                          "hazard_gap") else None))
                     for k, v in cols.items()})


def test_figures():
    cruise, brake, stop = (0.0, 0.2, 0.0), (0.0, 0.0, 0.3), (0.0, 0.0, 1.0)
    t = table([
        (0, cruise, 0, math.nan, -1, cruise, [], []),
        (0, brake, 2, 20.0, 1, brake, [], []),
        (0, stop, 4, 10.0, -1, stop, [], []),  # the hazard is not among the agents
        (0, cruise, 1, 30.0, 2, cruise, [], []),
        (2, cruise, 0, math.nan, -1, stop, ["ahead", "uniform"], ["phantom", "phantom"]),  # relevant
        (2, brake, 2, 20.0, 1, brake, ["uniform", "lane"], ["displaced", "phantom"]),
    ])
    f = interaction_figures([t])
    assert f["samples"] == 6
    assert f["hazard"] == pytest.approx(4 / 6) and f["hazard_in_sample"] == pytest.approx(3 / 6)
    assert f["brake"] == pytest.approx(3 / 6) and f["braking_with_hazard"] == 1.0
    assert f["emergency"] == pytest.approx(1 / 6) and f["modes"]["match"] == pytest.approx(2 / 6)
    g2 = f["ghost_relevant"]["2"]
    assert g2["share"] == 0.5 and g2["placement"]["ahead"] == {"samples": 1, "share": 1.0}
    assert g2["placement"]["uniform"] == {"samples": 2, "share": 0.5} and g2["kind"]["displaced"]["share"] == 0.0
    checks = {k: met for k, _, _, met in figure_checks(f)}
    assert checks["hazard"] and not checks["brake"]  # 50 % braking is outside 15..40 %
    assert any("not met" in line for line in format_figures(f))


def test_ghost_relevant_targets_need_ahead_ghosts():
    cruise = (0.0, 0.2, 0.0)
    t = table([(2, cruise, 0, math.nan, -1, cruise, ["uniform", "uniform"], ["phantom", "phantom"])])
    checks = {k: (v, met) for k, v, _, met in figure_checks(interaction_figures([t]))}
    assert checks["ghost_relevant_2"] == (0.0, True)  # no `ahead` ghosts: reported, not judged
