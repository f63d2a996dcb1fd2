"""Ghosts that persist in the closed loop (rlrn_data/ghost_tracks.py): their history, motion and schedule."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rlrn_data.geometry import states_in_frame
from rlrn_data.ghost_tracks import GhostTrackConfig, GhostTracks, track_from_sample
from rlrn_data.ghosts import phantom_history


def _track(accel=0.5, yaw_rate=0.0, speed=20.0, pose=(10.0, -5.0, 0.3)):
    hist = phantom_history(np.array([3.0, 15.0]), 0.1, speed, accel, yaw_rate, 8, 0.2, 2)
    return hist, track_from_sample(hist, np.array([4.6, 1.9]), "phantom", "ahead", np.array(pose), 100.0, 2.0, 0.2)


def test_a_track_keeps_the_sampled_history_in_the_ego_frame():
    hist, t = _track()
    pose = np.array([10.0, -5.0, 0.3])
    back = states_in_frame(t.pos, t.yaw, t.speed, pose)
    np.testing.assert_allclose(back, hist, atol=1e-9)
    assert t.accel == pytest.approx(0.5, abs=1e-6)


@pytest.mark.parametrize("accel, yaw_rate", [(0.5, 0.0), (-1.0, 0.05), (0.0, -0.1)])
def test_a_ghost_moves_by_its_own_constant_acceleration_and_yaw_rate(accel, yaw_rate):
    _, t = _track(accel, yaw_rate)
    v0, yaw0, p0 = t.now_speed, t.now_yaw, t.now_pos.copy()
    for _ in range(20):  # 2 s
        t.move(0.1)
    assert t.now_speed == pytest.approx(v0 + 2.0 * accel, abs=1e-9)
    assert t.now_yaw == pytest.approx(yaw0 + 2.0 * yaw_rate, abs=1e-9)
    travelled = sum((v0 + accel * 0.1 * k) * 0.1 for k in range(1, 21))  # SUMO's Euler: the new speed moves
    if yaw_rate == 0:
        np.testing.assert_allclose(t.now_pos - p0, travelled * np.array([math.cos(yaw0), math.sin(yaw0)]), atol=1e-9)
    else:  # along the arc: the chord is a little shorter than the path
        assert travelled * 0.99 < np.hypot(*(t.now_pos - p0)) <= travelled + 1e-9


@pytest.mark.parametrize("accel, yaw_rate", [(0.8, 0.0), (-1.0, 0.05)])
def test_a_track_moves_as_the_dataset_integrates_its_history(accel, yaw_rate):
    """Moved forward by the loop (2 steps per record, 8 records), a ghost's history is the one the
    dataset's generator integrates backwards from its new state: one kinematics for both."""
    _, t = _track(accel, yaw_rate)
    for _ in range(8):
        t.move(0.1)
        t.move(0.1)
        t.record(8)
    pose = np.array([10.0, -5.0, 0.3])
    moved = states_in_frame(t.pos, t.yaw, t.speed, pose)
    now = moved[-1]
    theta = float(now[4])
    again = phantom_history(now[:2], theta, float(np.hypot(now[2], now[3])), accel, yaw_rate, 8, 0.2, 2)
    np.testing.assert_allclose(moved, again, atol=1e-6)


def test_a_ghost_stops_rather_than_reverses():
    _, t = _track(accel=-20.0)
    for _ in range(30):
        t.move(0.1)
    assert t.now_speed == 0.0


def test_history_keeps_the_last_h_states():
    _, t = _track()
    t.move(0.2)
    t.record(8)
    assert len(t.pos) == 8 and t.pos[-1].tolist() == t.now_pos.tolist()


def test_the_birth_schedule_is_a_function_of_the_seed_alone():
    def births(enabled, seed=3):
        g = GhostTracks(GhostTrackConfig(rate=0.5), seed, enabled, 0.2)
        out = []
        for k in range(500):
            for r in range(2):
                d = g.due(r, k * 0.2)
                out.append(None if d is None else (r, d[1]))
        return out, g
    on, g_on = births(True)
    off, g_off = births(False)
    assert g_on.births == g_off.births and sum(g_on.births.values()) > 50
    assert all(x is None for x in off)  # the clean control draws the same schedule and keeps no ghost
    assert births(True, seed=4)[0] != on


def test_an_egos_schedule_is_its_own_whatever_the_other_egos_and_their_order():
    """DAgger's rollouts key an ego by a hash of its id (any int) and meet egos as they come and go."""
    def births(ranks, steps=300):
        g = GhostTracks(GhostTrackConfig(rate=0.5), 7, True, 0.2)
        out = {r: [] for r in ranks}
        for k in range(steps):
            for r in ranks:
                d = g.due(r, k * 0.2)
                out[r].append(None if d is None else d[1])
        return out
    alone = births([2_000_000_123])[2_000_000_123]
    assert births([5, 2_000_000_123, 0])[2_000_000_123] == alone
    assert births([2_000_000_123, 5])[5] == births([5])[5] != alone
    assert sum(x is not None for x in alone) > 10


def test_ghosts_die_at_the_end_of_their_life_and_respect_max_alive():
    _, t = _track()
    g = GhostTracks(GhostTrackConfig(rate=100.0, max_alive=1), 1, True, 0.2)
    t.dies = 101.0
    g.add(0, t)
    assert g.due(0, 100.2) is None  # born, but no room while the first one lives
    g.step(101.0, 0.1, False, 8)
    assert g.alive[0] == []
    assert g.due(0, 101.2) is not None

