"""What the collector records, checked on the tiny dataset made from the committed tiny scenario."""

from collections import defaultdict

import numpy as np
import pyarrow.dataset as pads
import pytest

from rlrn_data.collector import plan_jobs
from rlrn_data.config import get_preset
from rlrn_data.agents.actuator import command_accel
from rlrn_data.labels import steer_from_yaw_rate


@pytest.fixture(scope="module")
def rows(tiny_dataset):
    t = pads.dataset(tiny_dataset, format="parquet", partitioning="hive",
                      ignore_prefixes=[".", "_", "manifest.json", "README.md"]).to_table()
    return t.to_pylist()


def test_plan_spreads_quotas_over_seeds():
    cfg = get_preset("paper")
    jobs = plan_jobs(cfg)
    assert len(jobs) == 12
    train = [j for j in jobs if j.split == "train"]
    assert sum(q for j in train for (p, q) in j.quotas if p == (3, 1)) == 8000
    assert {j.seed for j in train}.isdisjoint({j.seed for j in jobs if j.split == "eval"})


def test_histories_are_kinematically_consistent(rows, tiny_cfg):
    """Real agents: position change over an interval ~ mean velocity x interval.

    SUMO's Euler update moves a vehicle by its *new* speed each step, so the endpoint mean differs
    from the true displacement by about a * dt^2; lane changes add a little lateral motion. Speeds
    are over ground (see rlrn_data.sim): without that, curved lanes are off by their length ratio."""
    dt = tiny_cfg.sampling.history_interval
    rel, angle = [], []
    for r in rows:
        hist = np.asarray(r["agent_hist"])
        real = ~np.asarray(r["agent_is_ghost"])
        # the ego frame is fixed at t, so finite differences of positions are velocities in that frame
        dp = np.diff(hist[real, :, :2], axis=1)
        v = 0.5 * (hist[real, 1:, 2:4] + hist[real, :-1, 2:4]) * dt
        moving = np.linalg.norm(v, axis=-1) > 0.5
        rel.append((np.linalg.norm(dp - v, axis=-1) / np.maximum(np.linalg.norm(v, axis=-1), 1e-9))[moving])
        cross = dp[..., 0] * v[..., 1] - dp[..., 1] * v[..., 0]
        angle.append(np.degrees(np.abs(np.arctan2(cross, (dp * v).sum(-1))))[moving])
    rel, angle = np.concatenate(rel), np.concatenate(angle)
    assert len(rel) > 1000
    assert np.median(rel) < 0.01 and np.quantile(rel, 0.95) < 0.04
    assert np.median(angle) < 0.5 and np.quantile(angle, 0.99) < 5.0  # [deg] heading = direction of motion


def test_ego_is_agent_zero_at_the_origin_heading_ahead(rows):
    for r in rows:
        hist = np.asarray(r["agent_hist"])
        np.testing.assert_allclose(hist[0, -1, [0, 1, 4]], 0.0, atol=1e-5)
        assert hist[0, -1, 3] == pytest.approx(r["ego_speed"], abs=1e-3)
        assert r["agent_ids"][0] == r["ego_id"] and not r["agent_is_ghost"][0]


def test_neighbours_within_range_nearest_first(rows, tiny_cfg):
    R = tiny_cfg.sampling.obs_range
    for r in rows:
        hist = np.asarray(r["agent_hist"])
        real = [i for i in range(1, r["n_agents"]) if not r["agent_is_ghost"][i]]
        d = np.hypot(hist[real, -1, 0], hist[real, -1, 1])
        assert (d <= R + 1e-3).all()
        assert len(real) == r["n_normal"]


def test_labels_rederive_from_raw_kinematics(rows, tiny_cfg):
    """steer is the bicycle-model steer of the realised yaw rate; throttle and brake are the command,
    which SUMO realised: the forward model of the command gives the recorded acceleration."""
    dt = tiny_cfg.sim.step_length
    for r in rows:
        steer = steer_from_yaw_rate(np.array(r["ego_yaw_rate"]), np.array(r["ego_speed"]), tiny_cfg.labels)
        assert float(steer) == pytest.approx(r["steer"], abs=1e-5)
    accel = command_accel(np.array([r["throttle"] for r in rows]), np.array([r["brake"] for r in rows]),
                          np.array([r["ego_speed"] for r in rows]), tiny_cfg.labels, dt)
    realised = np.array([r["ego_accel"] for r in rows])
    assert np.mean(np.abs(accel - realised) < tiny_cfg.expert.accel_tolerance) > 0.99
    steer = np.array([r["steer"] for r in rows])
    assert np.abs(steer).max() > 0.005  # curves: steering is not always zero
    assert np.mean([r["throttle"] > 0 for r in rows]) > 0.5  # cruising needs throttle
    assert np.mean([r["brake"] > 0 for r in rows]) > 0.05  # and the traffic makes the expert brake


def test_route_lies_ahead(rows, tiny_cfg):
    for r in rows:
        route = np.asarray(r["route"])
        assert route.shape == (8, 2)
        step = np.linalg.norm(np.diff(np.vstack([[0, 0], route]), axis=0), axis=1)
        assert route[:, 1].min() > 0  # ahead of the ego
        np.testing.assert_allclose(step[1:], tiny_cfg.sampling.route_spacing, atol=0.5)


def test_ghost_index_is_shuffled(rows):
    idx = defaultdict(set)
    for r in rows:
        for i, g in enumerate(r["agent_is_ghost"]):
            if g:
                idx[(r["n_normal"], r["n_ghost"])].add(i)
    assert len(idx[(3, 1)]) >= 3  # among positions 1..4, not always the last
    assert max(idx[(3, 2)]) > 0 and min(idx[(3, 2)]) < 5


def test_scene_variants_share_normal_agents_and_nest_ghosts(rows):
    scenes = defaultdict(dict)
    for r in rows:
        scenes[(r["scene_id"], r["n_normal"])][r["n_ghost"]] = r
    full = [v for v in scenes.values() if set(v) == {0, 1, 2}]
    assert len(full) >= 24
    for v in full:
        ids = [sorted(a for a, g in zip(r["agent_ids"], r["agent_is_ghost"]) if not g) for r in v.values()]
        assert ids[0] == ids[1] == ids[2]
        assert len({(r["steer"], r["throttle"], r["brake"]) for r in v.values()}) == 1
        ghost_ids = [{a for a, g in zip(v[k]["agent_ids"], v[k]["agent_is_ghost"]) if g} for k in (0, 1, 2)]
        assert ghost_ids[0] == set() and ghost_ids[1] < ghost_ids[2]
        h1 = {a: h for a, h in zip(v[1]["agent_ids"], v[1]["agent_hist"])}
        h2 = {a: h for a, h in zip(v[2]["agent_ids"], v[2]["agent_hist"])}
        for a in ghost_ids[1]:
            np.testing.assert_array_equal(h1[a], h2[a])


def test_ghost_speeds_follow_the_scene_averages(rows):
    ghost_speed, scene_speed = [], []
    for r in rows:
        hist = np.asarray(r["agent_hist"])
        g = np.asarray(r["agent_is_ghost"])
        kinds = r["agent_ghost_kind"]
        for i in np.flatnonzero(g):
            if kinds[i] == "phantom":
                ghost_speed.append(np.hypot(*hist[i, -1, 2:4]))
                scene_speed.append(np.hypot(hist[~g, -1, 2], hist[~g, -1, 3]).mean())
    assert len(ghost_speed) > 20
    diff = np.array(ghost_speed) - np.array(scene_speed)
    assert abs(diff.mean()) < 2.0  # sigma 3 m/s, tens of draws; context is wider than the sample's agents


def test_bev_images_differ_only_by_the_red_trajectory(rows):
    from rlrn_data.raster import TRAJECTORY

    r = next(r for r in rows if r["n_ghost"] == 2)
    n = r["n_agents"]
    bev = np.frombuffer(r["bev"], np.uint8).reshape(n, 32, 32, 3)
    red = np.all(bev == np.array(TRAJECTORY, np.uint8), axis=-1)
    for i in range(1, n):
        same = np.all(bev[i] == bev[0], axis=-1)
        assert (same | red[i] | red[0]).all()
    assert red.reshape(n, -1).any(1).all()
