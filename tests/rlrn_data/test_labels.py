"""Label model: hand-computed cases and exact inverses."""

import math

import numpy as np
import pytest

from rlrn_data.config import LabelConfig
from rlrn_data.labels import (accel_of_pedals, pedals_from_accel, resistance_force,
                              steer_from_yaw_rate, yaw_rate_of_steer)

CFG = LabelConfig()


def test_straight_driving_has_zero_steer():
    assert steer_from_yaw_rate(0.0, 30.0, CFG) == pytest.approx(0.0)


def test_left_turn_is_negative_steer_by_hand():
    # R = 100 m at 20 m/s: omega = 0.2 rad/s (counter-clockwise, a left turn)
    delta = math.atan(0.2 * 2.875 / 20.0)  # front-wheel angle
    expected = -delta / math.radians(70.0)
    assert steer_from_yaw_rate(0.2, 20.0, CFG) == pytest.approx(expected, rel=1e-9)
    assert expected < 0  # CARLA: positive steer turns right


def test_steer_clipped_and_zero_when_stopped():
    assert steer_from_yaw_rate(-50.0, 2.0, CFG) == pytest.approx(1.0)
    assert steer_from_yaw_rate(0.5, 0.2, CFG) == pytest.approx(0.0)


def test_steer_inverse():
    steer = np.linspace(-0.9, 0.9, 7)
    w = yaw_rate_of_steer(steer, 15.0, CFG)
    np.testing.assert_allclose(steer_from_yaw_rate(w, 15.0, CFG), steer, atol=1e-12)


def test_cruising_needs_throttle_by_hand():
    v = 30.0
    drag = 0.5 * 1.225 * 0.51 * v * v  # 281.1 N
    rolling = 0.011 * 1850 * 9.81  # 199.6 N
    assert resistance_force(v, CFG) == pytest.approx(drag + rolling)
    throttle, brake = pedals_from_accel(0.0, v, CFG)
    assert throttle == pytest.approx((drag + rolling) / (1850 * 2.6))
    assert throttle > 0.05 and brake == 0.0


def test_hard_braking_by_hand():
    v, a = 20.0, -3.0
    force = 1850 * a + 0.5 * 1.225 * 0.51 * v * v + 0.011 * 1850 * 9.81
    throttle, brake = pedals_from_accel(a, v, CFG)
    assert throttle == 0.0
    assert brake == pytest.approx(-force / (1850 * CFG.max_brake_decel))


def test_gentle_deceleration_is_coasting_with_little_throttle():
    # a deceleration smaller than the resistances provide still needs a little drive force
    v = 30.0
    a = -0.1
    throttle, brake = pedals_from_accel(a, v, CFG)
    assert brake == 0.0 and 0 < throttle < 0.1


def test_pedals_inverse_and_never_both():
    v = np.full(9, 25.0)
    a = np.linspace(-4.0, 2.0, 9)
    th, br = pedals_from_accel(a, v, CFG)
    assert not np.any((th > 0) & (br > 0))
    np.testing.assert_allclose(accel_of_pedals(th, br, v, CFG), a, atol=1e-12)
