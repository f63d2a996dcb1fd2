"""The history ring and the path helpers of rlrn_data.sim (no SUMO needed)."""

import numpy as np
import pytest

from rlrn_data.sim import HistoryBuffer, circular_mean, path_heading_at, resample_path


def test_ring_keeps_the_last_h_states_oldest_first():
    buf = HistoryBuffer(h=3, capacity=4)
    for t in range(5):
        slots, _ = buf.slots(["a"])
        buf.record(slots, np.array([[float(t), 0.0]]), np.array([t]), np.array([0.0]))
    s = buf.slot_of["a"]
    np.testing.assert_array_equal(buf.pos[buf.order(), s, 0], [2.0, 3.0, 4.0])
    assert buf.full(np.array([s]))[0]


def test_new_vehicles_lack_a_full_history_and_departed_ones_free_their_slot():
    buf = HistoryBuffer(h=2, capacity=2)
    slots, new = buf.slots(["a", "b"])
    assert new == [0, 1]
    buf.record(slots, np.zeros((2, 2)), np.zeros(2), np.zeros(2))
    buf.record(slots, np.zeros((2, 2)), np.zeros(2), np.zeros(2))
    slots2, new2 = buf.slots(["b", "c"])  # a left, c arrived in a's slot
    assert new2 == [1] and slots2[1] == slots[0] and "a" not in buf.slot_of
    buf.record(slots2, np.zeros((2, 2)), np.zeros(2), np.zeros(2))
    assert buf.full(slots2).tolist() == [True, False]


def test_ring_grows_past_its_capacity():
    buf = HistoryBuffer(h=2, capacity=2)
    ids = [f"v{i}" for i in range(5)]
    slots, _ = buf.slots(ids)
    assert buf.capacity >= 5 and len(set(slots.tolist())) == 5
    buf.record(slots, np.arange(10.0).reshape(5, 2), np.ones(5), np.zeros(5))
    np.testing.assert_array_equal(buf.pos[buf.head, slots], np.arange(10.0).reshape(5, 2))


def test_resample_path_spacing_and_extrapolation():
    path = np.array([[0.0, 0.0], [0.0, 10.0], [10.0, 10.0]])
    pts = resample_path(path, 5.0, 6)
    np.testing.assert_allclose(pts, [[0, 5], [0, 10], [5, 10], [10, 10], [15, 10], [20, 10]])


def test_path_heading_at():
    path = np.array([[0.0, 0.0], [0.0, 10.0], [10.0, 10.0]])
    pts, yaw = path_heading_at(path, np.array([5.0, 15.0]))
    np.testing.assert_allclose(pts, [[0, 5], [5, 10]])
    np.testing.assert_allclose(yaw, [np.pi / 2, 0.0])


def test_circular_mean_wraps():
    # the mean of two headings either side of pi is pi (= -pi), not their arithmetic mean 0
    assert abs(circular_mean(np.array([np.pi - 0.1, -np.pi + 0.1]))) == pytest.approx(np.pi, abs=1e-9)
    assert circular_mean(np.zeros(0)) == 0.0
