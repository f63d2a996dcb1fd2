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


# -- the expert's columns -------------------------------------------------------------------------


def _replay(rows, cfg, with_ghosts: bool):
    """The expert re-run on the recorded observations of ``rows`` (one batch per n_agents)."""
    from rlrn_data.agents.expert import ExpertState, decide
    from rlrn_data.agents.observation import observation_from_samples

    out = {}
    by_n = defaultdict(list)
    for r in rows:
        by_n[r["n_agents"]].append(r)
    for group in by_n.values():
        hist = np.array([r["agent_hist"] for r in group], np.float32)
        use = np.array([[i > 0 and (with_ghosts or not g) for i, g in enumerate(r["agent_is_ghost"])]
                        for r in group])
        obs = observation_from_samples(np.array([r["ego_speed"] for r in group], np.float32),
                                       np.array([r["speed_limit"] for r in group], np.float32),
                                       np.array([r["expert_path"] for r in group], np.float32), hist,
                                       np.array([r["agent_size"] for r in group], np.float32), use,
                                       cfg.sampling.route_spacing, cfg.expert, cfg.sampling.history_interval)
        state = ExpertState(np.array([r["expert_state"] for r in group], np.float32),
                            np.array([r["expert_state_count"] for r in group], np.int64))
        d = decide(obs, state, cfg.expert, cfg.sim.step_length, cfg.labels)
        for k, r in enumerate(group):
            out[r["sample_id"]] = (float(d.throttle[k]), float(d.brake[k]), int(d.mode[k]), int(d.hazard[k]))
    return out


def test_replaying_the_expert_on_a_recorded_row_gives_its_label(rows, tiny_cfg):
    """A row holds the expert's whole observation of its agents: re-running decide() on it gives the
    label exactly, whenever the vehicle it reacted to is among the agents (or there was none)."""
    replay = _replay(rows, tiny_cfg, with_ghosts=False)
    checked = 0
    for r in rows:
        if r["hazard_agent"] >= 0 or np.isnan(r["hazard_gap"]):
            throttle, brake, mode, hazard = replay[r["sample_id"]]
            assert (throttle, brake, mode) == (r["throttle"], r["brake"], r["expert_mode"]), r["sample_id"]
            if r["hazard_agent"] >= 0:
                assert hazard + 1 == r["hazard_agent"]  # the observation's vehicles are agents 1..N-1
            checked += 1
    assert checked >= 0.8 * len(rows)  # the others react to a vehicle beyond R or without a full history
    assert sum(r["hazard_agent"] >= 0 for r in rows) >= 0.2 * len(rows)


def test_replaying_with_the_ghosts_gives_action_if_ghosts_real(rows, tiny_cfg):
    replay = _replay(rows, tiny_cfg, with_ghosts=True)
    checked = 0
    for r in rows:
        if r["n_ghost"] and (r["ghost_hazard"] or r["hazard_agent"] >= 0 or np.isnan(r["hazard_gap"])):
            throttle, brake, mode, _ = replay[r["sample_id"]]
            assert (throttle, brake, mode) == (*r["action_if_ghosts_real"][1:], r["mode_if_ghosts_real"])
            checked += 1
    assert checked > 20


def test_action_if_ghosts_real_is_the_label_without_ghosts(rows):
    clean = [r for r in rows if r["n_ghost"] == 0]
    assert clean and all(r["action_if_ghosts_real"] == [r["steer"], r["throttle"], r["brake"]] for r in clean)
    assert not any(r["ghost_hazard"] for r in clean)
    ghosts = [r for r in rows if r["n_ghost"] > 0]
    assert all(r["action_if_ghosts_real"][0] == r["steer"] for r in ghosts)  # ghosts do not steer the expert
    changed = [r for r in ghosts if r["action_if_ghosts_real"][1:] != [r["throttle"], r["brake"]]]
    assert len(changed) >= 0.1 * len(ghosts)  # the ghosts do change decisions
    assert any(r["ghost_hazard"] for r in changed)


def test_the_hazard_comes_first_among_the_neighbours(rows, tiny_cfg):
    """Every sample holds the expert's hazard when it is a neighbour within R, even with N_v = 1."""
    near = [r for r in rows if np.isfinite(r["hazard_gap"]) and r["hazard_gap"] < 30.0]
    assert len(near) > 10
    assert np.mean([r["hazard_agent"] >= 0 for r in near]) > 0.9
    one = [r for r in near if r["n_normal"] == 1]
    assert len(one) >= 3 and np.mean([r["hazard_agent"] >= 0 for r in one]) > 0.9
    for r in rows:
        if r["hazard_agent"] >= 0:
            assert not r["agent_is_ghost"][r["hazard_agent"]] and r["hazard_agent"] > 0


def test_build_reports_no_collisions_teleports_or_unrealised_commands(tiny_dataset):
    import json

    m = json.loads((tiny_dataset / "manifest.json").read_text())
    assert (m["collisions"], m["teleports"], m["ego_collisions"], m["ego_teleports"]) == (0, 0, 0, 0)
    assert m["unrealised_share"] == 0.0
    assert all(j["control_steps"] > 100 for j in m["jobs"])
    assert m["interaction"]["train"]["hazard"] > 0.2


def test_a_scene_serves_one_n_normal_with_all_its_n_ghost():
    from rlrn_data.scene import scene_partitions

    need = {(1, 0): 5, (1, 1): 5, (3, 0): 9, (3, 1): 9, (6, 0): 20}
    parts = sorted(need)
    assert scene_partitions(parts, 4, need) == [(3, 0), (3, 1)]  # 6 needs more neighbours; 3 misses most
    assert scene_partitions(parts, 6, need) == [(6, 0)]
    assert scene_partitions(parts, 0, need) == []
    assert scene_partitions([(1, 0), (3, 0)], 5, {(1, 0): 4, (3, 0): 4}) == [(1, 0)]  # ties: the smallest


def test_eval_scenes_spread_over_time(rows):
    """Each scene of the eval split holds one N_v only."""
    by_scene = defaultdict(set)
    for r in rows:
        if r["split"] == "eval":
            by_scene[r["scene_id"]].add(r["n_normal"])
    assert by_scene and all(len(v) == 1 for v in by_scene.values())
