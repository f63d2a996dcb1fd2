"""The closed loop (rlrn_data/loop.py): steer mapping, the loop's rows against a built
dataset's, and the expert's collision-free driving on the tiny scenario."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from rlrn_data import reader
from rlrn_data.config import LabelConfig
from rlrn_data.errors import ConfigError, ScenarioError
from rlrn_data.labels import steer_from_yaw_rate
from rlrn_data.loop import Episode, LateralConfig, LoopConfig, lateral_step, path_curvature

LAT = LateralConfig()
LABELS = LabelConfig()


def _drive_lateral(steer, speed, curvature, periods, dt=0.2, cfg=LAT):
    heading, offset = np.zeros(1), np.zeros(1)
    requests = []
    for _ in range(periods):
        req, heading, offset = lateral_step(np.array([steer]), np.array([speed]), np.array([curvature]), heading,
                                            offset, dt, cfg, LABELS)
        requests.append(int(req[0]))
    return requests


# -- steer -> lane keeping and lane changes -----------------------------------------------------------


def test_no_steer_on_a_straight_road_keeps_the_lane():
    assert set(_drive_lateral(0.0, 25.0, 0.0, 200)) == {0}


def test_steering_left_asks_for_a_lane_change_to_the_left_and_right_to_the_right():
    # CARLA's sign: positive steer turns right
    left = _drive_lateral(-0.01, 25.0, 0.0, 50)
    right = _drive_lateral(+0.01, 25.0, 0.0, 50)
    assert 1 in left and -1 not in left
    assert -1 in right and 1 not in right


def test_the_lane_keeping_steer_of_a_curve_is_no_lane_change():
    kappa = 1.0 / 300.0  # a left bend of 300 m radius
    keep = float(steer_from_yaw_rate(np.array([25.0 * kappa]), np.array([25.0]), LABELS)[0])
    assert set(_drive_lateral(keep, 25.0, kappa, 300)) == {0}
    assert 1 not in _drive_lateral(0.0, 25.0, kappa, 300)  # driving straight on a left bend drifts right
    assert -1 in _drive_lateral(0.0, 25.0, kappa, 300)


def test_a_small_bias_leaks_away_instead_of_adding_up():
    # a constant excess yaw rate w settles at an offset of about v w leak_time^2 (here ~0.9 m, under the
    # threshold); without the leak the same bias adds up to a lane change
    assert set(_drive_lateral(-0.0002, 25.0, 0.0, 2000)) == {0}
    assert 1 in _drive_lateral(-0.0002, 25.0, 0.0, 2000, cfg=replace(LAT, leak_time=1e6))


def test_a_request_restarts_the_dead_reckoning():
    req, heading, offset = lateral_step(np.array([-0.02]), np.array([25.0]), np.array([0.0]), np.array([0.05]),
                                        np.array([1.59]), 0.2, LAT, LABELS)
    assert req.tolist() == [1] and heading.tolist() == [0.0] and offset.tolist() == [0.0]


def test_path_curvature_is_signed_left_positive():
    s = np.arange(0, 40, 5.0)
    r = 100.0
    left = np.stack([r * np.sin(s / r), r * (1 - np.cos(s / r))], 1)[None]  # turns CCW
    assert path_curvature(left, 5.0)[0] == pytest.approx(1 / r, rel=0.02)
    assert path_curvature(left * np.array([1, -1]), 5.0)[0] == pytest.approx(-1 / r, rel=0.02)


# -- episodes on the tiny scenario ----------------------------------------------------------------------


def test_bad_settings_name_the_setting(tiny_cfg):
    with pytest.raises(ConfigError, match=r"loop.duration = 0 is out of range"):
        Episode(tiny_cfg, LoopConfig(duration=0), 1, "expert", "none")
    with pytest.raises(ConfigError, match=r"unknown driver 'robot'"):
        Episode(tiny_cfg, LoopConfig(), 1, "robot", "none")
    with pytest.raises(ConfigError, match=r"--ghosts 'some'"):
        Episode(tiny_cfg, LoopConfig(), 1, "expert", "some")


def test_more_egos_than_the_scenario_has_is_refused(tiny_cfg):
    with pytest.raises(ScenarioError, match=r"6 egos .* fewer than --egos 7"):
        Episode(tiny_cfg, LoopConfig(duration=1, egos=7), 1, "expert", "none").run()


def test_the_loop_gives_a_state_the_row_the_dataset_holds(tiny_dataset, tiny_cfg):
    """Same seed, same SUMO run: at every scene of the train split's clean partition, the loop's model
    inputs for that ego (ego, the same neighbours, their histories, BEVs and route) equal the row."""
    ds = reader.open_dataset(tiny_dataset)
    t = ds.columns("train", ["sample_id", "step", "ego_id", "agent_ids", "route_command"], n_ghost=0)
    samples = ds.load("train", n_ghost=0)
    arrays = samples.arrays
    rows = {(s, e): k for k, (s, e) in enumerate(zip(t.column("step").to_pylist(), t.column("ego_id").to_pylist()))}
    seen = {}

    def observe(step, ego, row):
        if (step, ego) in rows:
            seen[(step, ego)] = row

    last = max(s for s, _ in rows)
    duration = (last + 1) * tiny_cfg.sim.step_length - tiny_cfg.sim.warmup
    Episode(tiny_cfg, LoopConfig(duration=duration, egos=6, neighbours=3), 1, "expert", "none",
            observe=observe).run()
    assert len(seen) == len(rows) > 10
    ids = t.column("agent_ids").to_pylist()
    for key, k in rows.items():
        row = seen[key]
        want = {a: i for i, a in enumerate(ids[k])}
        assert set(row["agent_ids"]) == set(want)
        for j, a in enumerate(row["agent_ids"]):
            i = want[a]
            np.testing.assert_array_equal(row["agent_hist"][j], arrays["agent_hist"][k, i])
            np.testing.assert_array_equal(row["bev"][j], arrays["bev"][k, i])
        np.testing.assert_array_equal(row["route"], arrays["route"][k])
        assert row["route_command"] == t.column("route_command")[k].as_py()


@pytest.mark.parametrize("steer, asks", [("sumo", False), ("lanes", True)])
def test_a_policy_steering_left_changes_lanes_only_under_the_lanes_mapping(tiny_cfg, steer, asks):
    left = lambda b: np.tile([-0.05, 0.3, 0.0], (len(b["route"]), 1))  # noqa: E731
    log = Episode(tiny_cfg, LoopConfig(duration=10, egos=2, steer=steer), 1, "policy", "none", policy=left).run()
    assert (log.lane_change_requests > 0) == asks
    with pytest.raises(ConfigError, match=r"loop.steer = 'wheel' is not a steer mapping \(known: sumo, lanes\)"):
        LoopConfig(steer="wheel").check()


def test_the_log_holds_the_leader_and_whether_the_driver_saw_it(tiny_cfg):
    """Per step the shadow expert's corridor leader (id, gap, closing speed), which is mostly SUMO's own
    lane leader, and whether it was among the agents of the driver's newest model row (1/0), -1 before its
    first row and for the experts, which make none."""
    from rlrn_data.drivers import Action

    class Coast:
        kind, steers = "coast", False

        def __init__(self):
            self.sumo_leader, self.rows = {}, {}  # (t, rank) -> SUMO's lane leader; ... -> the row's agent ids

        def act(self, step):
            sim = step.scene.sim
            for r, vid in step.present:
                self.sumo_leader[(round(sim.time, 1), r)] = sim.leader(vid, 150.0)[0]
                if step.record:
                    self.rows[(round(sim.time, 1), r)] = set(step.row(r, vid)[1])
            return {vid: Action(0.0, 0.1, 0.0) for _, vid in step.present}

    driver = Coast()
    a = Episode(tiny_cfg, LoopConfig(duration=10, egos=3), 1, driver, "none").run().arrays()
    led = a["lead"] != ""
    assert led.any() and (a["lead_closing"][~led] == 0).all() and np.isinf(a["lead_gap"][~led]).all()
    same = [a["lead"][k] == driver.sumo_leader[(round(float(a["t"][k]), 1), int(a["ego"][k]))]
            for k in np.flatnonzero(led)]
    assert np.mean(same) > 0.8  # the corridor leader is SUMO's lane leader but for cut-ins and lane changes
    assert set(a["lead_seen"].tolist()) <= {-1, 0, 1} and (a["lead_seen"] == 1).any()
    for k in np.flatnonzero(a["lead_seen"] >= 0):  # the newest row of the ego at that step holds the leader or not
        t, r = round(float(a["t"][k]), 1), int(a["ego"][k])
        newest = max(when for when, rank in driver.rows if rank == r and when <= t + 1e-9)
        assert bool(a["lead_seen"][k]) == (a["lead"][k] in driver.rows[(newest, r)])
    e = Episode(tiny_cfg, LoopConfig(duration=4, egos=2), 1, "expert", "none").run().arrays()
    assert set(e["lead_seen"].tolist()) == {-1}
