"""rlrn_data.geometry: frames, headings, boxes and polylines (no SUMO needed)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rlrn_data.geometry import (arc_lengths, box_corners, circular_mean, clean_polyline, ego_to_world, heading_dir,
                                offset_polylines, path_heading_at, pose_ego_to_world, pose_world_to_ego,
                                project_on_paths, resample_polyline, simplify_polyline,
                                states_in_frame, subdivide_polyline, sumo_angle_to_yaw, world_to_ego, wrap_angle)


# -- frames -----------------------------------------------------------------------------------

def test_world_to_ego_convention():
    east = np.array([100.0, 50.0, 0.0])  # ego heading east: ahead = +X, right = -Y (south)
    np.testing.assert_allclose(world_to_ego([110.0, 50.0], east), [0.0, 10.0], atol=1e-12)
    np.testing.assert_allclose(world_to_ego([100.0, 45.0], east), [5.0, 0.0], atol=1e-12)
    north = np.array([0.0, 0.0, math.pi / 2])  # heading north: right = east
    np.testing.assert_allclose(world_to_ego([[5.0, 0.0], [0.0, 10.0]], north), [[5.0, 0.0], [0.0, 10.0]],
                               atol=1e-12)
    rng = np.random.default_rng(0)
    pts = rng.uniform(-100, 100, (7, 3, 2))
    poses = np.concatenate([rng.uniform(-50, 50, (7, 1, 2)), rng.uniform(-4, 4, (7, 1, 1))], axis=-1)
    back = ego_to_world(world_to_ego(pts, poses), poses)  # broadcasting (7, 1, 3) against (7, 3, 2)
    np.testing.assert_allclose(back, pts, atol=1e-9)


def test_wrap_angle_and_pose_transforms():
    a = np.array([0.0, math.pi, -math.pi, 3 * math.pi, -0.5, 7.0, -7.0])
    w = wrap_angle(a)
    assert ((w > -math.pi) & (w <= math.pi)).all()
    np.testing.assert_allclose(w[:4], [0.0, math.pi, math.pi, math.pi])
    np.testing.assert_allclose(np.cos(w), np.cos(a), atol=1e-12)
    assert isinstance(wrap_angle(1.0), float)
    ego = np.array([10.0, -3.0, math.radians(170)])
    other = np.array([12.0, 4.0, math.radians(-170)])
    rel = pose_world_to_ego(other, ego)
    assert rel[2] == pytest.approx(math.radians(20))  # wrapped, CCW positive
    np.testing.assert_allclose(pose_ego_to_world(rel, ego), other, atol=1e-12)
    assert sumo_angle_to_yaw(0.0) == pytest.approx(math.pi / 2)  # TraCI: north, clockwise
    assert sumo_angle_to_yaw(90.0) == pytest.approx(0.0)




def test_box_corner_order():
    c = box_corners(np.array([0.0, 10.0, math.pi / 2, 4.0, 2.0]))
    # heading left (-x): front-left lies ahead-left of the vehicle = (-2, 9)
    np.testing.assert_allclose(c, [[-2.0, 9.0], [-2.0, 11.0], [2.0, 11.0], [2.0, 9.0]], atol=1e-12)



def test_path_heading_at():
    path = np.array([[0.0, 0.0], [0.0, 10.0], [10.0, 10.0]])
    pts, yaw = path_heading_at(path, np.array([5.0, 15.0]))
    np.testing.assert_allclose(pts, [[0, 5], [5, 10]])
    np.testing.assert_allclose(yaw, [np.pi / 2, 0.0])


def test_circular_mean_wraps():
    # the mean of two headings either side of pi is pi (= -pi), not their arithmetic mean 0
    assert abs(circular_mean(np.array([np.pi - 0.1, -np.pi + 0.1]))) == pytest.approx(np.pi, abs=1e-9)
    assert circular_mean(np.zeros(0)) == 0.0


def test_heading_dir_points_ahead_and_left():
    np.testing.assert_allclose(heading_dir(np.array([0.0, math.pi / 2])), [[0.0, 1.0], [-1.0, 0.0]], atol=1e-12)


def test_states_in_frame():
    ego = np.array([10.0, 0.0, math.pi / 2])  # heading north
    s = states_in_frame(np.array([[13.0, 20.0]]), np.array([math.pi / 2 + 0.1]), np.array([5.0]), ego)
    np.testing.assert_allclose(s[0, :2], [3.0, 20.0], atol=1e-12)  # 3 m right (east), 20 m ahead
    np.testing.assert_allclose(s[0, 4], 0.1)
    np.testing.assert_allclose(s[0, 2:4], 5.0 * heading_dir(0.1), atol=1e-12)  # ground velocity, not relative
    me = states_in_frame(ego[:2], ego[2], 7.0, ego)
    np.testing.assert_allclose(me, [0.0, 0.0, 0.0, 7.0, 0.0], atol=1e-12)


def test_project_on_paths_arc_length_offset_and_tangent():
    paths = np.array([[[0.0, 0.0], [0.0, 10.0], [10.0, 10.0]],  # ahead, then right
                      [[0.0, 0.0], [0.0, 5.0], [0.0, 20.0]]])
    pts = np.array([[[1.0, 4.0], [5.0, 12.0], [-2.0, -3.0]],
                    [[-1.5, 7.0], [0.0, 30.0], [2.0, 10.0]]])
    s, d, t = project_on_paths(pts, paths)
    np.testing.assert_allclose(s[0], [4.0, 15.0, 0.0])
    np.testing.assert_allclose(d[0, :2], [1.0, -2.0])  # right of "ahead" is +x; left of "east" is +y
    np.testing.assert_allclose(t[0, 1], [1.0, 0.0])
    np.testing.assert_allclose(s[1], [7.0, 20.0, 10.0])  # beyond the end: clamped to it
    np.testing.assert_allclose(d[1, [0, 2]], [-1.5, 2.0])


def test_project_skips_zero_length_segments():
    paths = np.array([[[0.0, 0.0], [0.0, 0.0], [0.0, 10.0]]])
    s, d, t = project_on_paths(np.array([[[0.5, 3.0]]]), paths)
    np.testing.assert_allclose([s[0, 0], d[0, 0]], [3.0, 0.5])
    np.testing.assert_allclose(t[0, 0], [0.0, 1.0])


def test_polyline_helpers():
    line = np.array([[0.0, 0.0], [0.0, 0.0], [0.0, 10.0], [0.01, 20.0], [0.0, 30.0]])
    clean = clean_polyline(line)
    assert len(clean) == 4 and clean_polyline(np.zeros((3, 2))) is None
    np.testing.assert_allclose(arc_lengths(clean)[[0, -1]], [0.0, 30.0], atol=1e-3)
    simple = simplify_polyline(clean, 0.1)
    np.testing.assert_allclose(simple, [[0.0, 0.0], [0.0, 30.0]])  # the 1 cm bend is within tolerance
    fine = subdivide_polyline(simple, 4.0)
    assert np.hypot(*np.diff(fine, axis=0).T).max() <= 4.0 + 1e-9 and (fine[[0, -1]] == simple).all()
    left, right = offset_polylines(np.array([[0.0, 0.0], [0.0, 10.0]]), 1.5)
    np.testing.assert_allclose(left[:, 0], -1.5)  # travelling north (+y): left is west
    np.testing.assert_allclose(right[:, 0], 1.5)
    pts, heading, s = resample_polyline(np.array([[0.0, 0.0], [10.0, 0.0]]), 4.0)
    np.testing.assert_allclose(s, [0.0, 10 / 3, 20 / 3, 10.0])
    np.testing.assert_allclose(heading, 0.0)
