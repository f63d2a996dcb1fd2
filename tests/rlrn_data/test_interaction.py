"""rlrn_data.interaction on a hand-made table and job records whose figures are known, and on the tiny dataset:
the manifest, the card and `rlrn-data info` carry the figures of the one function."""

from __future__ import annotations

import json
import math
import re

import pyarrow as pa
import pytest

from rlrn_data.interaction import TARGETS, figure_checks, format_figures, interaction_figures
from rlrn_data.reader import close_ahead_flags

H = 3  # history states of the hand-made rows
CAUSE = {"none": 0, "following": 1, "closing": 2, "leader_braking": 3, "cut_in": 4}


def table(rows):
    """rows: (n_ghost, (steer, throttle, brake), mode, gap, hazard_agent, cause, margin, fooled (3,), agents xy
    [(x, y) or (x, y, vy) per agent 1..; vy 20 m/s unless given, as the ego's], placements, kinds[, the ego's vy:
    20 m/s unless given])."""
    cols = {k: [] for k in ("n_ghost", "steer", "throttle", "brake", "expert_mode", "hazard_gap", "hazard_agent",
                            "hazard_cause", "emergency_margin", "action_if_ghosts_real", "agent_hist",
                            "agent_ghost_placement", "agent_ghost_kind")}
    for g, (st, th, br), mode, gap, ha, cause, margin, fooled, xy, places, kinds, *ego in rows:
        hist = [[[0.0, 0.0, 0.0, ego[0] if ego else 20.0, 0.0]] * H] + [[[a[0], a[1], 0.0, a[2] if len(a) > 2 else 20.0, 0.0]] * H
                                                       for a in xy]
        pad = [""] * (len(xy) - len(places))
        for k, v in zip(cols, (g, st, th, br, mode, gap, ha, CAUSE[cause], margin, fooled, hist,
                               ["", *pad, *places], ["", *pad, *kinds])):
            cols[k].append(v)
    f32 = pa.float32()
    types = {"n_ghost": pa.int32(), "expert_mode": pa.int8(), "hazard_agent": pa.int8(), "hazard_cause": pa.int8(),
             "action_if_ghosts_real": pa.list_(f32, 3), "agent_hist": pa.list_(pa.list_(pa.list_(f32, 5), H)),
             "steer": f32, "throttle": f32, "brake": f32, "hazard_gap": f32, "emergency_margin": f32}
    return pa.table({k: pa.array(v, type=types.get(k)) for k, v in cols.items()})


def job(**kw):
    base = {"control_steps": 1000, "flip_steps": 5, "collisions": 0, "ego_collisions": 0, "teleports": 0,
            "ego_teleports": 0, "unrealised_steps": 2, "events": {"brake": 3, "cut_in": 1},
            "events_dropped": {"cut_in": 2}, "critical_scenes": 7}
    return base | kw


NAN = math.nan


def test_figures():
    cruise, brake, hard = (0.0, 0.2, 0.0), (0.0, 0.0, 0.3), (0.0, 0.0, 0.8)
    t = table([
        (0, cruise, 0, NAN, -1, "none", NAN, cruise, [(3.5, 5.0)], [], []),
        (0, brake, 3, 20.0, 1, "closing", 12.0, brake, [(0.0, 24.6)], [], []),
        (0, hard, 4, 10.0, -1, "leader_braking", -0.5, hard, [(3.5, 5.0)], [], []),  # not among the agents
        (0, cruise, 1, 30.0, 1, "following", 28.0, cruise, [(0.0, 34.6)], [], []),
        (2, cruise, 0, NAN, -1, "none", NAN, hard, [(3.5, 5.0), (0.0, 12.0), (1.0, 30.0)], ["ahead", "uniform"],
         ["phantom", "phantom"]),  # relevant
        (2, brake, 3, 20.0, 1, "cut_in", 0.8, brake, [(0.0, 24.6), (5.0, 5.0), (-3.5, 8.0)], ["uniform", "lane"],
         ["displaced", "phantom"]),
    ])
    f = interaction_figures([t], [job(), job(collisions=1, ego_collisions=1)], distances=(10.0, 25.0))
    assert f["samples"] == 6
    assert f["hazard"] == pytest.approx(4 / 6) and f["hazard_in_sample"] == pytest.approx(3 / 6)
    assert f["near_threshold"] == pytest.approx(2 / 4)  # |margin| < 1 m: -0.5 and 0.8
    assert f["brake"] == pytest.approx(3 / 6) and f["hard_brake"] == pytest.approx(1 / 6) and f["hard_brakes"] == 1
    assert f["hard_brake_causes"]["leader_braking"] == 1.0 and f["hard_brake_causes"]["none"] == 0.0
    assert f["hazard_causes"]["cut_in"] == pytest.approx(1 / 4)
    assert f["emergency"] == pytest.approx(1 / 6) and f["modes"]["slow"] == pytest.approx(2 / 6)
    assert f["flip_share"] == pytest.approx(10 / 2000) and f["collisions"] == 1 and f["ego_collisions"] == 1
    assert f["unrealised_share"] == pytest.approx(4 / 2000) and f["critical_scenes"] == 14
    assert f["events"] == {"brake": 6, "cut_in": 2} and f["events_dropped"] == {"cut_in": 4}
    reach = f["reach"]
    assert reach["hazard"]["samples"] == 3 and reach["hazard"]["within"] == {"10": 0.0, "25": pytest.approx(2 / 3)}
    assert reach["ahead_ghost"]["samples"] == 1 and reach["ahead_ghost"]["p95"] == pytest.approx(12.0)
    g2 = f["ghost_relevant"]["2"]
    assert g2["share"] == 0.5 and g2["placement"]["ahead"] == {"samples": 1, "share": 1.0}
    assert g2["placement"]["uniform"] == {"samples": 2, "share": 0.5} and g2["kind"]["displaced"]["share"] == 0.0
    checks = {k: met for k, _, _, met in figure_checks(f)}
    assert not checks["near_threshold"] and not checks["brake"] and checks["hard_brake"] and not checks["collisions"]
    assert checks["flip_share"] and checks["unrealised_share"]
    lines = format_figures(f)
    assert sum("(not met)" in line for line in lines) == 3
    assert any(re.search(r"collisions \(SUMO, physical contact\)\s+1  0  \(not met\)$", line) for line in lines)


def test_close_ahead_counts_real_and_ghost_agents_in_the_lane_ahead_by_closing_speed():
    """Agents whose centre is at most 15 m ahead within 1.5 m sideways; slow: closing on at < 4 m/s. Not
    counted: the ego, a car 20 m ahead, one a lane over, one behind."""
    cruise = (0.0, 0.2, 0.0)
    t = table([
        (0, cruise, 0, NAN, -1, "none", NAN, cruise, [(0.0, 10.0), (0.0, 20.0), (3.5, 5.0), (0.0, -8.0)], [], []),
        (2, cruise, 0, NAN, -1, "none", NAN, cruise, [(0.5, 12.0, 10.0), (-1.0, 6.0), (0.0, 14.0, 17.0)],
         ["ahead", "ahead"], ["phantom", "phantom"]),  # agent 1 real and fast, agents 2-3 ghosts, slow
    ])
    ca = interaction_figures([t])["close_ahead"]
    assert ca["slow"] == {"real": 1, "ghost": 2, "ghost_share": pytest.approx(2 / 3)}
    assert ca["fast"] == {"real": 1, "ghost": 0, "ghost_share": 0.0}
    assert any("agents close ahead in the ego's lane (centre <= 15 m): closing < 4 m/s: 1 real, 2 ghosts (67% ghosts)"
               in line for line in format_figures(interaction_figures([t])))
    empty = interaction_figures([table([(0, cruise, 0, NAN, -1, "none", NAN, cruise, [(3.5, 5.0)], [], [])])])
    assert empty["close_ahead"]["slow"] == {"real": 0, "ghost": 0, "ghost_share": None}
    assert empty["close_ahead"]["at_speed"]["ego_speed_p50"] == {"real": None, "ghost": None}


def test_close_ahead_at_speed_counts_the_agents_close_ahead_with_the_ego_at_10_m_s_or_more():
    """The real car close ahead only in slow traffic (ego 4 m/s), the ghost at speed (ego 20 m/s; one at
    exactly 10 m/s counts): the ego's speed alone tells them apart, and the figure says so."""
    cruise = (0.0, 0.2, 0.0)
    t = table([
        (0, cruise, 0, NAN, -1, "none", NAN, cruise, [(0.0, 8.0, 2.0)], [], [], 4.0),  # real, ego slow
        (0, cruise, 0, NAN, -1, "none", NAN, cruise, [(0.0, 30.0)], [], [], 25.0),  # real but not close ahead
        (1, cruise, 0, NAN, -1, "none", NAN, cruise, [(0.0, 9.0, 18.0)], ["ahead"], ["phantom"], 20.0),
        (1, cruise, 0, NAN, -1, "none", NAN, cruise, [(0.0, 12.0, 9.0)], ["ahead"], ["phantom"], 10.0),
        (1, cruise, 0, NAN, -1, "none", NAN, cruise, [(0.0, 6.0, 9.0)], ["lane"], ["phantom"], 9.9),
    ])
    fast = interaction_figures([t])["close_ahead"]["at_speed"]
    assert (fast["real"], fast["ghost"], fast["min_ego_speed"]) == (0, 2, 10.0)
    assert fast["ghost_share"] == 1.0
    assert fast["ego_speed_p50"] == {"real": pytest.approx(4.0), "ghost": pytest.approx(10.0)}
    assert any("with the ego at >= 10 m/s: 0 real, 2 ghosts (100% ghosts); the ego's median speed beside every "
               "car close ahead (any speed): real 4.0 m/s; ghost 10.0 m/s" in line for line in format_figures(interaction_figures([t])))


def test_close_ahead_flags_mark_each_rows_agents_in_row_order_across_agent_counts():
    """The report's per-agent flags: rows of 5 and 4 agents interleaved keep their order; the ego is never
    flagged; a car 20 m ahead, a lane over or behind is not close ahead, whatever its speed."""
    cruise = (0.0, 0.2, 0.0)
    t = table([
        (0, cruise, 0, NAN, -1, "none", NAN, cruise, [(0.0, 10.0), (0.0, 20.0), (3.5, 5.0), (0.0, -8.0)], [], []),
        (2, cruise, 0, NAN, -1, "none", NAN, cruise, [(0.5, 12.0, 10.0), (-1.0, 6.0), (0.0, 14.0, 17.0)],
         ["ahead", "ahead"], ["phantom", "phantom"]),
        (0, cruise, 0, NAN, -1, "none", NAN, cruise, [(0.0, 30.0), (1.4, 1.0), (0.0, 15.5), (-1.6, 3.0), (1.5, 15.0)],
         [], []),  # the bounds: 15 m ahead and 1.5 m sideways are close ahead
    ])
    assert close_ahead_flags(t) == [[False, True, False, False, False], [False, True, True, True],
                                    [False, False, True, False, False, True]]


def test_ghost_relevant_targets_need_ahead_ghosts_and_job_figures_need_jobs():
    cruise = (0.0, 0.2, 0.0)
    t = table([(2, cruise, 0, NAN, -1, "none", NAN, cruise, [(3.5, 5.0), (0.0, 20.0), (1.0, 9.0)],
                ["uniform", "uniform"], ["phantom", "phantom"])])
    checks = {k: (v, met) for k, v, _, met in figure_checks(interaction_figures([t]))}
    assert checks["ghost_relevant_2"] == (0.0, True)  # no `ahead` ghosts: reported, not judged
    assert checks["flip_share"] == (None, True)  # no job records: not known, not judged


def test_the_manifest_card_and_info_carry_the_figures(tiny_dataset, capsys):
    from rlrn_data import cli
    from rlrn_data.reader import open_dataset
    from rlrn_data.interaction import COLUMNS

    m = json.loads((tiny_dataset / "manifest.json").read_text())
    ds = open_dataset(tiny_dataset)
    tables = [ds._read(s, COLUMNS) for s in ds.select("train")]
    again = interaction_figures(tables, [j for j in m["jobs"] if j["split"] == "train"])
    assert m["interaction"]["train"] == json.loads(json.dumps(again))
    card = (tiny_dataset / "README.md").read_text()
    for line in format_figures(m["interaction"]["train"], indent="", targets=True):
        assert line in card
    assert cli.main(["info", str(tiny_dataset)]) == 0
    out = capsys.readouterr().out
    for _, (_, _, what, _) in TARGETS.items():
        assert what in out
    assert "hard brakes (" in out and "by cause" in out and "`ahead` ghosts (" in out
