"""rlrn_model/closed_loop.py: the per-100-km rates and their 95 % intervals by episode bootstrap; what the hard
brakes and at-fault collisions are."""

from __future__ import annotations

import math

import numpy as np

import pytest

from rlrn_data.loop import EpisodeLog
from rlrn_model.closed_loop import (GHOST_ELSEWHERE, NO_GHOST, MetricsConfig, aggregate, braking_markdown,
                                    closed_loop_markdown, episode_metrics, manoeuvres, phantom_cause_markdown,
                                    rate_intervals, seen_before)

M = MetricsConfig()


def _log(**cols):
    n = len(cols["speed"])
    base = {"ego": [0] * n, "t": [0.1 * k for k in range(n)], "accel": [0.0] * n, "limit": [30.0] * n,
            "throttle": [0.0] * n, "brake": [0.0] * n, "steer": [0.0] * n, "expert_throttle": [0.0] * n,
            "expert_brake": [0.0] * n, "decided": [True] * n, "ttc": [math.inf] * n, "ghosts": [0] * n,
            "realised_steer": [0.0] * n}
    base.update(cols)
    log = EpisodeLog(1, "policy", "on", 0.1, ["ego.0"])
    log.steps = base
    return log


def _part(km, phantom=0, hard=0, at_fault=0, rear_end=0):
    return {"km": km, "phantom_brakes": phantom, "hard_brakes": hard, "at_fault": at_fault, "rear_end": rear_end}


def test_the_interval_is_by_episode_and_holds_the_rate():
    parts = [_part(10.0, phantom=1), _part(10.0, phantom=5), _part(20.0, phantom=2), _part(5.0, phantom=0)]
    ci = rate_intervals(parts)
    rate = 100.0 * 8 / 45.0
    lo, hi = ci["phantom_brakes_per_100km"]
    assert lo < rate < hi and lo >= 0.0 and hi <= 100.0 * 5 / 10.0  # no resample is worse than the worst episode
    assert ci == rate_intervals(parts)  # seeded: the same table twice
    assert ci["at_fault_per_100km"] == [0.0, 0.0]


def test_one_episode_has_no_interval():
    assert set(rate_intervals([_part(10.0, phantom=3)]).values()) == {None}


def test_the_table_shows_the_intervals():
    row = {"episodes": 2, "km": 20.0, "phantom_brakes": 3, "phantom_brakes_per_100km": 15.0, "hard_brakes_per_100km": 20.0,
           "mean_brake": 0.1, "mean_expert_brake": 0.1, "mean_brake_ghost_in_view": None, "collisions_rear_end": 0,
           "collisions_at_fault": 1, "at_fault_per_100km": 5.0, "follower_min_ttc_p5": 3.0, "follower_min_ttc_p50": 9.0,
           "ttc_below_share": 0.0, "mean_speed": 25.0, "jam_share": 0.0, "action_error": 0.1, "steps_per_s": 100.0,
           "ci": {"phantom_brakes_per_100km": [5.0, 25.0], "hard_brakes_per_100km": None, "at_fault_per_100km": [0.0, 10.0]}}
    doc = {"settings": {"scenario": "s", "seeds": [1, 2], "metrics": {"ttc_low": 1.5, "phantom_decel": 3.0},
                        "loop": {"egos": 1, "duration": 10, "ghosts": {"rate": 0.2, "lifetime_median": 2, "max_alive": 2}}},
           "drivers": {"expert": {"by_ghosts": {"on": row}}}}
    line = next(x for x in closed_loop_markdown(doc) if x.startswith("| expert"))
    assert "| 15.0 [5.0, 25.0] (3) | 20.0 |" in line and "| 1: 5.0 [0.0, 10.0]/100 km |" in line


@pytest.mark.parametrize("old", [{}, {"ci": None}])
def test_a_row_of_an_earlier_drive_without_intervals_still_renders(old):
    row = {"episodes": 1, "km": 1.0, "phantom_brakes": 0, "phantom_brakes_per_100km": 0.0, "hard_brakes_per_100km": 0.0,
           "mean_brake": 0.0, "mean_expert_brake": 0.0, "mean_brake_ghost_in_view": None, "collisions_rear_end": 0,
           "collisions_at_fault": 0, "follower_min_ttc_p5": None, "follower_min_ttc_p50": None,
           "ttc_below_share": 0.0, "mean_speed": 1.0, "jam_share": 0.0, "action_error": None, "steps_per_s": None, **old}
    doc = {"settings": {"scenario": "s", "seeds": [1], "metrics": {"ttc_low": 1.5, "phantom_decel": 3.0},
                        "loop": {"egos": 1, "duration": 10, "ghosts": {"rate": 0.2, "lifetime_median": 2, "max_alive": 2}}},
           "drivers": {"expert": {"by_ghosts": {"none": row}}}}
    assert any(x.startswith("| expert | none |") for x in closed_loop_markdown(doc))


def _row(hard, phantom, at_fault, err=0.1):
    return {"episodes": 2, "km": 100.0, "phantom_brakes": int(phantom), "phantom_brakes_per_100km": phantom,
            "hard_brakes_per_100km": hard, "mean_brake": 0.1, "mean_expert_brake": 0.1, "mean_brake_ghost_in_view": None,
            "collisions_rear_end": 0, "collisions_at_fault": int(at_fault), "at_fault_per_100km": at_fault,
            "follower_min_ttc_p5": 3.0, "follower_min_ttc_p50": 9.0, "ttc_below_share": 0.0, "mean_speed": 25.0,
            "jam_share": 0.0, "action_error": err, "steps_per_s": 100.0, "ci": None}


def _loop_doc(drivers):
    return {"settings": {"scenario": "s", "seeds": [1, 2], "metrics": {"ttc_low": 1.5, "phantom_decel": 3.0},
                         "loop": {"egos": 1, "duration": 10, "ghosts": {"rate": 0.2, "lifetime_median": 2, "max_alive": 2}}},
            "drivers": drivers}


def test_before_and_after_dagger_is_one_row_per_model_setting_and_round_against_the_experts():
    both = lambda r: {"none": r, "on": r}  # noqa: E731
    drivers = {"expert": {"kind": "expert", "by_ghosts": both(_row(20.0, 0.0, 0.0))},
               "fooled-expert": {"kind": "fooled-expert", "by_ghosts": {"on": _row(150.0, 100.0, 0.0)}},
               "m (round-2)": {"kind": "policy", "model": "m", "dagger": {"round": 2, "beta": 0.25},
                               "by_ghosts": both(_row(30.0, 10.0, 1.0, 0.05))},
               "m (offline)": {"kind": "policy", "model": "m", "dagger": {"round": 0, "beta": 1.0},
                               "by_ghosts": both(_row(2.0, 0.0, 50.0, 0.2))},
               "other": {"kind": "policy", "model": "other", "dagger": None, "by_ghosts": both(_row(1.0, 1.0, 1.0))}}
    md = closed_loop_markdown(_loop_doc(drivers))
    rows = md[md.index("### Before and after DAgger"):]
    table = [x for x in rows if x.startswith("| m (")]
    assert [x.split(" | ")[:3] for x in table] == [["| m (offline)", "none", "0 (offline)"],
                                                   ["| m (round-2)", "none", "2 (0.25)"],
                                                   ["| m (offline)", "on", "0 (offline)"],
                                                   ["| m (round-2)", "on", "2 (0.25)"]]
    assert table[1].endswith("| 1.0 | 30.0 | 1.50 | 10.0 | 10% | 0.050 |")  # 30/20 expert's, 10/100 fooled expert's
    assert not any(x.startswith("| other |") for x in rows)  # its round is unknown: left out, not guessed


def test_no_dagger_section_without_a_run_of_a_dagger_round():
    drivers = {"m": {"kind": "policy", "model": "m", "dagger": {"round": 0, "beta": 1.0},
                     "by_ghosts": {"none": _row(2.0, 0.0, 5.0)}}}
    assert "### Before and after DAgger" not in closed_loop_markdown(_loop_doc(drivers))


def test_the_figure_joins_each_models_rounds_in_order(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from rlrn_model.figures import _dagger_paths, closed_loop_figure

    drivers = {"m (r2)": {"kind": "policy", "model": "m", "dagger": {"round": 2, "beta": 0.25},
                          "by_ghosts": {"none": _row(30.0, 10.0, 1.0)}},
               "m": {"kind": "policy", "model": "m", "dagger": {"round": 0, "beta": 1.0},
                     "by_ghosts": {"none": _row(2.0, 0.0, 50.0)}},
               "alone": {"kind": "policy", "model": "alone", "dagger": {"round": 1, "beta": 0.5},
                         "by_ghosts": {"none": _row(2.0, 5.0, 5.0)}}}
    fig, ax = plt.subplots()
    _dagger_paths(ax, drivers)
    (line,) = ax.lines  # one path: m's two rounds; a model of one round has none
    assert list(line.get_xdata()) == [50.0, 1.0] and [t.get_text() for t in ax.texts] == ["r0", "r2"]
    plt.close(fig)
    assert closed_loop_figure(drivers, tmp_path / "f.png") and (tmp_path / "f.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize("odd", [{"dagger": {"round": None, "beta": 1}}, {"dagger": {"round": "2", "beta": 1}},
                                 {"dagger": {"round": 2}}, {"model": None}, {"dagger": [2]}])
def test_an_odd_entry_of_a_kept_file_is_left_out_of_the_table_and_the_figure(odd, tmp_path):
    """A kept closed_loop.json edited by hand (or of another version) once crashed drive after all the
    driving was done, and the new results were lost."""
    good = {"kind": "policy", "model": "m", "dagger": {"round": 1, "beta": 0.5}, "by_ghosts": {"none": _row(3.0, 1.0, 1.0)}}
    bad = {**good, "dagger": {"round": 0, "beta": 1.0}, **odd}
    short = {**good, "dagger": {"round": 2, "beta": 0.25},
             "by_ghosts": {"none": {**_row(3.0, 1.0, 1.0), "hard_brakes_per_100km": None, "ci": {"at_fault_per_100km": [1.0]}}}}
    drivers = {"m (r1)": good, "m (odd)": bad, "m (r2)": short}
    md = closed_loop_markdown(_loop_doc(drivers))
    dagger_rows = md[md.index("### Before and after DAgger"):]
    assert [x.split(" | ")[2] for x in dagger_rows if x.startswith("| m (r")] == ["1 (0.5)", "2 (0.25)"]
    from rlrn_model.figures import closed_loop_figure

    assert closed_loop_figure(drivers, tmp_path / "f.png")


def test_a_phantom_brake_is_one_event_per_run_of_hard_deceleration_without_an_expert_brake():
    accel = [0, -4, -5, -4, 0, 0, -4, 0, -6, 0]
    expert = [0, 0, 0, 0, 0, 0, 0, 0.5, 0, 0]  # the expert brakes before step 8: that one is no phantom
    m = episode_metrics(_log(speed=[20.0] * 10, accel=accel, expert_brake=expert), M)
    assert m["phantom_brakes"] == 2 and m["hard_brakes"] == 3
    assert m["km"] == pytest.approx(20.0 * 10 * 0.1 / 1000)


def test_collisions_ttc_jams_and_action_error():
    log = _log(speed=[10.0, 10.0, 20.0, 20.0], limit=[30.0] * 4, ttc=[math.inf, 1.0, 2.0, 0.5],
               throttle=[0.5, 0.5, 0.0, 0.0], expert_throttle=[0.3, 0.5, 0.0, 0.0], brake=[0, 0, 0.2, 0],
               expert_brake=[0, 0, 0.0, 0], decided=[True, False, True, True], ghosts=[0, 0, 1, 2])
    log.collisions = [(0, "victim", "bg.1", 0.1), (0, "collider", "bg.2", 0.2), (0, "victim", "bg.3", 0.3)]
    m = episode_metrics(log, M)
    assert (m["rear_end"], m["at_fault"]) == (2, 1)
    assert m["ttc_low_steps"] == 2 and m["ttc_min"] == [0.5]
    assert m["jam_steps"] == 2  # 10 m/s < half of 30 m/s
    assert m["action_abs"] / m["action_n"] == pytest.approx((0.1 + 0.1 + 0.0) / 3)
    row = aggregate([m, m], M)
    assert row["episodes"] == 2 and row["collisions_rear_end"] == 4 and row["ttc_below_share"] == 0.5
    assert row["follower_min_ttc_p50"] == 0.5 and row["mean_speed"] == 15.0
    assert row["ghost_in_view_share"] == 0.5 and row["mean_brake_ghost_in_view"] == pytest.approx(0.1)
    assert row["mean_brake"] == pytest.approx(0.05) and row["mean_expert_brake"] == 0.0


def test_hard_brakes_are_also_counted_as_manoeuvres_and_by_what_the_expert_did():
    """Events less than event_merge (1 s) apart are one manoeuvre; an event whose shadow expert brakes hard
    at its onset step is one the state called for. The rate itself is unchanged."""
    accel = [0, -4, 0, -4, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, -4, 0]  # onsets at steps 0, 2 (0.2 s later) and 13
    expert = [0.6] + [0.0] * 15
    m = episode_metrics(_log(speed=[20.0] * 16, accel=accel, expert_brake=expert), M)
    assert (m["hard_brakes"], m["hard_brake_manoeuvres"], m["hard_brakes_expert_hard"]) == (3, 2, 1)
    row = aggregate([m], M)
    assert row["hard_brakes_expert_hard_share"] == pytest.approx(1 / 3)
    assert row["hard_brake_manoeuvres_per_100km"] == pytest.approx(row["hard_brakes_per_100km"] * 2 / 3)
    assert manoeuvres(np.array([]), 1.0) == 0 and manoeuvres(np.array([0.0, 1.0, 1.5, 3.0]), 1.0) == 3


def test_an_at_fault_collision_is_told_by_the_3_s_before_it():
    """Contact at t = 4.9 s; the window is the 30 steps 1.9..4.8 s. The shadow expert brakes hard from 3.5 s
    (1.4 s before), the driver only at the contact's own step (logged after the contact: not counted), its
    last row before the contact held the leader; bg.6 led until 2.5 s, then bg.7 cut in and was hit: the
    victim was not ahead when the window opened, and the closing speed is read on it when it first led
    (the ramp makes any other step give another value). A collision of an ego of no steps in the window
    (rank 1) tells nothing."""
    n = 50  # 5 s
    expert = [0.0] * 35 + [0.9] * 15  # hard from t = 3.5 s
    log = _log(speed=[20.0] * n, expert_brake=expert, brake=[0.1] * 49 + [0.9], lead=["bg.6"] * 25 + ["bg.7"] * 25,
               lead_gap=[10.0] * n, lead_closing=[0.1 * k for k in range(n)],
               lead_seen=[-1] * 5 + [1] * 44 + [0],  # the contact's row lost the victim
               ghosts=[0] * 10 + [1] * 5 + [0] * 35, ghost_in_path=[""] * 12 + ["phantom/ahead"] * 3 + [""] * 35)
    log.collisions = [(0, "collider", "bg.7", 4.9), (0, "victim", "bg.8", 4.9), (1, "collider", "bg.9", 4.9)]
    m = episode_metrics(log, M)
    first, nothing = m["at_fault_anatomy"]
    assert first == {"expert_hard": True, "warning": pytest.approx(1.4), "driver_hard": False, "lead_seen": True,
                     "victim_ahead": False, "closing": pytest.approx(2.5), "ghost_seen": False, "ghost_in_path": False}
    assert nothing == {"expert_hard": False, "warning": None, "driver_hard": False, "lead_seen": None,
                       "victim_ahead": None, "closing": None, "ghost_seen": None, "ghost_in_path": None}
    an = aggregate([m], M)["at_fault_anatomy"]
    assert an == {"n": 2, "expert_hard": 1, "driver_hard": 0, "lead_seen": 1, "lead_known": 1, "victim_ahead": 0,
                  "median_warning_s": pytest.approx(1.4), "median_closing": pytest.approx(2.5),
                  "ghost_seen": 0, "ghost_in_path": 0, "ghost_known": 1}  # the ghost of 1.0-1.4 s is before the window
    log.steps["ghosts"][20], log.steps["ghost_in_path"][25] = 1, "displaced/lane"  # at 2.0 s and 2.5 s: in it
    first = episode_metrics(log, M)["at_fault_anatomy"][0]
    assert (first["ghost_seen"], first["ghost_in_path"]) == (True, True)
    del log.steps["ghost_in_path"]  # a log of before that field
    first = episode_metrics(log, M)["at_fault_anatomy"][0]
    assert (first["ghost_seen"], first["ghost_in_path"]) == (True, None)
    ahead = _log(speed=[20.0] * n, expert_brake=[0.9] * n, lead=["bg.7"] * n, lead_gap=[10.0] * n,
                 lead_closing=[0.1 * k for k in range(n)], lead_seen=[1] * n)
    ahead.collisions = [(0, "collider", "bg.7", 4.9)]
    (case,) = episode_metrics(ahead, M)["at_fault_anatomy"]
    assert case["victim_ahead"] and case["closing"] == pytest.approx(1.9)  # the window opens at 1.9 s
    assert case["warning"] == pytest.approx(3.0)  # hard all along: the window's length, "at least"
    expert_log = _log(speed=[20.0] * n, lead=[""] * n, lead_gap=[math.inf] * n, lead_closing=[0.0] * n,
                      lead_seen=[-1] * n)
    expert_log.collisions = [(0, "collider", "bg.7", 4.9)]
    (case,) = episode_metrics(expert_log, M)["at_fault_anatomy"]
    assert case["lead_seen"] is None and case["closing"] is None and case["victim_ahead"] is False


def test_the_braking_table_shows_each_driver_and_leaves_out_a_file_of_before():
    n = 50
    log = _log(speed=[20.0] * n, accel=[0.0, -4.0] * 25, expert_brake=[0.0] * 35 + [0.9] * 15, lead=["bg.7"] * n,
               lead_gap=[10.0] * n, lead_closing=[4.0] * n, lead_seen=[1] * n)
    log.collisions = [(0, "collider", "bg.7", 4.9)]
    row = aggregate([episode_metrics(log, M)], M)
    doc = {"settings": {"metrics": {"event_merge": 1.0, "anatomy_window": 3.0}},
           "drivers": {"rlrn-t": {"by_ghosts": {"none": row}}}}
    md = braking_markdown(doc)
    assert any(line.startswith("| rlrn-t | none | ") and "| 1 | 1/1 | 1.4 | 0/1 | 1/1 | 1/1 | 4.0 | – |" in line
               for line in md)  # a log without ghost_in_path: not known
    log.steps.update(ghosts=[1] * n, ghost_in_path=[""] * n)
    row = aggregate([episode_metrics(log, M)], M)
    md = braking_markdown({**doc, "drivers": {"rlrn-t": {"by_ghosts": {"on": row}}}})
    assert any(line.startswith("| rlrn-t | on | ") and line.endswith("| 4.0 | 1, 0 of 1 (all steps: 98%, 0%) |")
               for line in md)  # a ghost in view from the first step: every step but the first has one before it
    old = {k: v for k, v in row.items() if k not in ("at_fault_anatomy", "hard_brake_manoeuvres_per_100km")}
    assert braking_markdown({**doc, "drivers": {"rlrn-t": {"by_ghosts": {"none": old}}}}) == []
    odd = {**row, "at_fault_anatomy": {"n": 2}}  # a hand-edited kept file: its row is left out, the others stay
    md = braking_markdown({**doc, "drivers": {"rlrn-t": {"by_ghosts": {"none": odd, "on": row}}}})
    assert sum(line.startswith("| rlrn-t |") for line in md) == 1


def test_a_hard_brake_of_the_metrics_is_one_of_the_dataset():
    from rlrn_data.agents.tracking import HARD_BRAKE

    assert M.hard_brake == HARD_BRAKE


def _cause_log():
    """Four phantom brakes: one begun beside a phantom ghost ahead in the lane (its command at step 1, the
    deceleration at step 2), one at a displaced ghost ahead, one with a ghost in view elsewhere, one with
    none in view; a displaced ghost ahead while the expert brakes too is a hard brake, not a phantom one."""
    accel = [0, 0, -4, -4, 0, -4, 0, -4, 0, -4, 0, -4, 0]
    ahead = ["", "phantom/ahead", "phantom/ahead", "", "displaced/lane", "", "", "", "", "", "displaced/lane", "", ""]
    seen = [0, 1, 1, 1, 1, 0, 2, 0, 0, 0, 1, 0, 0]
    expert = [0.0] * 10 + [0.6, 0.0, 0.0]
    age = [math.nan, 0.1, 0.2, math.nan, 1.3, math.nan, math.nan, math.nan, math.nan, math.nan, 0.4, math.nan,
           math.nan]
    return _log(speed=[20.0] * 13, accel=accel, expert_brake=expert, ghost_in_path=ahead, ghosts=seen,
                ghost_in_path_gap=[math.inf] * 13, ghost_in_path_age=age)


def test_each_phantom_brake_is_put_down_to_the_ghost_in_the_path_at_the_command_that_began_it():
    m = episode_metrics(_cause_log(), M)
    assert m["phantom_brakes"] == 4 and m["hard_brakes"] == 5
    assert m["phantom_by_ghost"] == {"phantom/ahead": 1, "displaced/lane": 1, GHOST_ELSEWHERE: 1, NO_GHOST: 1}
    assert m["ghost_in_path_steps"] == {"phantom/ahead": 2, "displaced/lane": 2}
    row = aggregate([m, m], M)
    assert row["phantom_brakes_by_ghost"] == {"displaced/lane": 2, GHOST_ELSEWHERE: 2, NO_GHOST: 2, "phantom/ahead": 2}
    assert sum(row["phantom_brakes_by_ghost"].values()) == row["phantom_brakes"]
    assert row["ghost_in_path_share"] == {"displaced/lane": pytest.approx(2 / 13), "phantom/ahead": pytest.approx(2 / 13)}
    old = _cause_log()
    for key in ("ghost_in_path", "ghost_in_path_gap", "ghost_in_path_age"):  # a log of before these fields
        del old.steps[key]
    m_old = episode_metrics(old, M)
    assert m_old["phantom_brakes"] == 4 and m_old["phantom_by_ghost"] == {} and m_old["ghost_in_path_steps"] == {}
    assert aggregate([m_old], M)["phantom_brakes_by_ghost"] == {} == aggregate([m_old], M)["ghost_in_path_share"]
    assert aggregate([m_old], M)["phantom_ghost_age"] is None


def test_the_ghosts_age_at_each_phantom_brake_is_taken_at_the_command_that_began_it():
    """The two brakes put down to a ghost in the path began at steps 1 (its ghost 0.1 s old) and 4 (1.3 s);
    the hard brake at step 10 is not a phantom one (the expert brakes), the others have no ghost in the path."""
    m = episode_metrics(_cause_log(), M)
    assert m["phantom_ghost_ages"] == [pytest.approx(0.1), pytest.approx(1.3)]
    a = aggregate([m], M)["phantom_ghost_age"]
    assert a["n"] == 2 and a["p50"] == pytest.approx(0.7) and a["p25"] == pytest.approx(0.4)
    assert a["new_share"] == 0.5  # 0.1 s is within new_ghost = 0.2 s of the birth, 1.3 s is not
    assert aggregate([m, m], M)["phantom_ghost_age"]["n"] == 4


def test_the_cause_table_gives_each_class_the_share_of_the_fooled_experts_and_the_count_by_chance():
    fooled = {"phantom_brakes_by_ghost": {"phantom/ahead": 8, "displaced/ahead": 4, GHOST_ELSEWHERE: 2, NO_GHOST: 1},
              "ghost_in_path_share": {"phantom/ahead": 0.1, "displaced/ahead": 0.03, "phantom/lane": 0.005},
              "phantom_ghost_age": {"n": 12, "p25": 0.0, "p50": 0.0, "p75": 0.1, "new_share": 0.95}}
    # the policy over-brakes 5 times in 1,000 steps without ghosts; with ghosts it drove 2,000 steps, a ghost in
    # view in 30 % of them, displaced/ahead in its path in 5 %, phantom/ahead in 10 %: by chance 0.5 and 1.0
    # of its 10 brakes land there, 1.5 elsewhere in view and 7.0 with no ghost in view
    policy = {"phantom_brakes_by_ghost": {"displaced/ahead": 3, NO_GHOST: 5}, "ego_steps": 2000,
              "ghost_in_view_share": 0.3, "ghost_in_path_share": {"displaced/ahead": 0.05, "phantom/ahead": 0.1}}
    clean = {"phantom_brakes_by_ghost": {NO_GHOST: 5}, "phantom_brakes": 5, "ego_steps": 1000, "ghost_in_path_share": {}}
    doc = {"drivers": {"fooled-expert": {"by_ghosts": {"on": fooled}},
                       "rlrn-t": {"by_ghosts": {"none": clean, "on": policy, "odd": {"phantom_brakes_by_ghost": [1]}}}}}
    md = phantom_cause_markdown(doc)
    head = next(x for x in md if x.startswith("| driver"))
    assert head == ("| driver | ghosts | phantom brakes | ghost's age at the brake [s] | `displaced/ahead` | "
                    "`phantom/ahead` | `phantom/lane` | "
                    f"{GHOST_ELSEWHERE} | {NO_GHOST} |")  # a kind with exposure only is a column too
    assert "| fooled-expert | on | 15 | 0.0 [0.0, 0.1], 95% new (12) | 4 | 8 | 0 | 2 | 1 |" in md
    assert ("| rlrn-t | on | 8 | – | 3 (75%; 0.5 by chance) | 0 (0%; 1.0 by chance) | 0 (0.0 by chance) | "
            "0 (1.5 by chance) | 5 (7.0 by chance) |") in md  # no ghost in the path: no share of the fooled expert's
    assert "| rlrn-t | none | 5 | – | 0 | 0 | 0 | 0 | 5 |" in md  # no share and no chance without ghosts
    assert not any(x.startswith("| rlrn-t | odd") for x in md)  # an odd entry is left out
    assert "`phantom/ahead` 10.0%" in md[1] and "`displaced/ahead` 3.0%" in md[1]
    assert phantom_cause_markdown({"drivers": {"rlrn-t": {"by_ghosts": {"none": clean}}}}) == []  # no row with ghosts
    assert phantom_cause_markdown({"drivers": {"rlrn-t": {"by_ghosts": {"on": {"km": 1.0}}}}}) == []  # a file of before
    for bad in (math.inf, math.nan, -1, True):  # a hand-edited count: the row is left out, nothing raises
        odd = {**policy, "phantom_brakes_by_ghost": {"phantom/ahead": bad}}
        md = phantom_cause_markdown({"drivers": {**doc["drivers"], "rlrn-t": {"by_ghosts": {"on": odd, "none": clean}}}})
        assert not any(x.startswith("| rlrn-t | on") for x in md) and any(x.startswith("| rlrn-t | none") for x in md)
    no_clean = phantom_cause_markdown({"drivers": {**doc["drivers"], "rlrn-t": {"by_ghosts": {"on": policy}}}})
    assert "| rlrn-t | on | 8 | – | 3 (75%) | 0 (0%) | 0 | 0 | 5 |" in no_clean  # no clean row: no count by chance
    with_clean = {"drivers": {"fooled-expert": {"by_ghosts": {"none": clean, "on": {**fooled, **{
        k: policy[k] for k in ("ego_steps", "ghost_in_view_share")}}}}, "rlrn-t": {"by_ghosts": {"on": policy}}}}
    fooled_row = next(x for x in phantom_cause_markdown(with_clean) if x.startswith("| fooled-expert | on"))
    assert "by chance" not in fooled_row and "%)" not in fooled_row and "%;" not in fooled_row  # it has neither
    for bad in ({"n": 2}, {"n": 2, "p25": 0, "p50": math.nan, "p75": 1, "new_share": 0.5}, [1], None):
        odd = {**policy, "phantom_ghost_age": bad}  # a hand-edited or missing figure: "–", nothing raises
        md = phantom_cause_markdown({"drivers": {**doc["drivers"], "rlrn-t": {"by_ghosts": {"on": odd}}}})
        assert "| rlrn-t | on | 8 | – |" in "\n".join(md)


def test_the_rate_by_chance_of_a_ghost_before_a_step_is_over_the_anatomy_window():
    """A ghost in view at steps 1 and 2, ahead in the lane at step 2; a 0.2 s window is the 2 steps before."""
    assert seen_before(np.array([0, 1, 1, 0, 0, 0], bool), 2).tolist() == [False, False, True, True, True, False]
    assert seen_before(np.array([1, 0, 0], bool), 5).tolist() == [False, True, True]
    log = _log(speed=[20.0] * 6, ghosts=[0, 1, 1, 0, 0, 0], ghost_in_path=["", "", "phantom/ahead", "", "", ""])
    row = aggregate([episode_metrics(log, MetricsConfig(anatomy_window=0.2))], M)
    assert row["ghost_before_share"] == pytest.approx(3 / 6) and row["ghost_in_path_before_share"] == pytest.approx(2 / 6)
