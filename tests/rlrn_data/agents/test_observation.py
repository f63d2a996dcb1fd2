"""rlrn_data.agents.observation: the two entry points of the one builder give the same observation."""

from __future__ import annotations

import math

import numpy as np

from rlrn_data.agents.observation import Frame, Past, nearby, observation_from_frame, observation_from_samples
from rlrn_data.config import ExpertConfig
from rlrn_data.geometry import states_in_frame

CFG = ExpertConfig()


def frame():
    rng = np.random.default_rng(1)
    n = 12
    pos = np.column_stack([rng.uniform(-60, 60, n), rng.uniform(-60, 60, n)])
    pos[0] = [0.0, 0.0]
    yaw = rng.uniform(-math.pi, math.pi, n)
    yaw[0] = math.pi / 2  # the ego heads north
    return Frame([f"v{i}" for i in range(n)], pos, yaw, rng.uniform(0, 30, n), np.tile([4.6, 1.9], (n, 1)))


def test_simulation_and_sample_entry_points_agree():
    f = frame()
    rng = np.random.default_rng(2)
    w, interval = CFG.accel_window, 0.2
    dt = w * interval
    past = Past(f.pos - rng.uniform(-3, 3, f.pos.shape), f.yaw + rng.normal(0, 0.01, len(f.yaw)),
                np.maximum(f.speed - rng.normal(0, 2, len(f.speed)) * dt, 0.0), np.ones(len(f.yaw), bool), dt)
    egos = np.array([0])
    cand = nearby(f, egos, np.array([200.0]), behind=200.0)
    path = np.column_stack([np.zeros(CFG.path_points), 5.0 * np.arange(1, CFG.path_points + 1)])[None]
    online = observation_from_frame(f, egos, path, np.array([30.0]), cand, 5.0, CFG, past)
    # the same vehicles as a dataset row: agent 0 the ego, then the candidates, states from the one function,
    # the past state w history intervals before the present one
    agents = np.concatenate([[0], cand[0]])
    pose = np.array([*f.pos[0], f.yaw[0]])
    hist = np.zeros((len(agents), CFG.accel_window + 2, 5))
    hist[:, -1] = states_in_frame(f.pos[agents], f.yaw[agents], f.speed[agents], pose)
    hist[:, -1 - w] = states_in_frame(past.pos[agents], past.yaw[agents], past.speed[agents], pose)
    row = observation_from_samples(np.float32([f.speed[0]]), np.float32([30.0]), path.astype(np.float32),
                                   hist[None].astype(np.float32), f.size[agents][None].astype(np.float32),
                                   np.ones((1, len(agents)), bool), 5.0, CFG, interval)
    for name in ("ego_speed", "ego_size", "speed_limit", "curve_speed", "path", "boxes", "velocity", "mask", "accel"):
        np.testing.assert_array_equal(getattr(online, name), getattr(row, name), err_msg=name)
    assert online.boxes.dtype == np.float32
    np.testing.assert_allclose(online.accel[0], (f.speed[cand[0]] - past.speed[cand[0]]) / dt, atol=1e-3)


def test_a_vehicle_without_a_past_has_no_acceleration():
    f = frame()
    past = Past(f.pos, f.yaw, f.speed - 5.0, np.zeros(len(f.yaw), bool), 0.4)
    cand = nearby(f, np.array([0]), np.array([200.0]), behind=200.0)
    path = np.column_stack([np.zeros(CFG.path_points), 5.0 * np.arange(1, CFG.path_points + 1)])[None]
    obs = observation_from_frame(f, np.array([0]), path, np.array([30.0]), cand, 5.0, CFG, past)
    assert (obs.accel == 0).all()


def test_nearby_sees_ahead_far_and_behind_near():
    f = Frame(["ego", "ahead", "behind_near", "behind_far", "far"], np.array(
        [[0.0, 0.0], [0.0, 90.0], [0.0, -8.0], [0.0, -30.0], [0.0, 300.0]]), np.full(5, math.pi / 2), np.zeros(5),
        np.tile([4.6, 1.9], (5, 1)))
    (seen,) = nearby(f, np.array([0]), np.array([100.0]), behind=10.0)
    assert [f.ids[i] for i in seen] == ["behind_near", "ahead"]  # nearest first
