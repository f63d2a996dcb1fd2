"""The history ring of rlrn_data.sim (no SUMO needed)."""

import numpy as np

from rlrn_data.sim import HistoryBuffer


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
