"""rlrn_data.agents.expert on hand-built observations: each rule, the PID, and ghosts in and out of the corridor."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rlrn_data.agents.expert import CRUISE, EMERGENCY, FOLLOW, MATCH, MODES, SLOW, PidState, decide, find_hazard
from rlrn_data.agents.observation import curve_speed, make_observation
from rlrn_data.config import ExpertConfig, load_config
from rlrn_data.errors import ConfigError

CFG = ExpertConfig()
DT = 0.1
SPACING = 5.0
STRAIGHT = np.column_stack([np.zeros(CFG.path_points), SPACING * np.arange(1, CFG.path_points + 1)])


def obs_of(speed: float, vehicles=(), limit: float = 33.33, path=STRAIGHT):
    """One ego at ``speed`` [m/s] on ``path``; vehicles: (x, y, theta, vx, vy[, length, width])."""
    k = len(vehicles)
    boxes = np.zeros((1, k, 5))
    vel = np.zeros((1, k, 2))
    for i, v in enumerate(vehicles):
        x, y, th, vx, vy, *size = v
        boxes[0, i] = [x, y, th, *(size or (4.6, 1.9))]
        vel[0, i] = [vx, vy]
    return make_observation([speed], [[4.6, 1.9]], [limit], path[None], boxes, vel, np.ones((1, k), bool),
                            SPACING, CFG)


def fresh():
    return PidState.fresh(1, CFG.pid_window)


def test_no_hazard_cruises_towards_the_limit():
    d = decide(obs_of(25.0), fresh(), CFG, DT)
    assert d.mode[0] == CRUISE and d.hazard[0] == -1 and math.isnan(d.gap[0])
    assert d.target[0] == pytest.approx(33.33 - CFG.speed_lim_dist, abs=1e-4)
    assert d.throttle[0] == pytest.approx(CFG.max_throttle) and d.brake[0] == 0.0  # 7.5 m/s short: full throttle
    at_target = decide(obs_of(float(d.target[0])), fresh(), CFG, DT)
    assert at_target.throttle[0] == 0.0 and at_target.brake[0] == 0.0


def test_leader_inside_the_braking_distance_is_an_emergency_stop():
    v = 25.0
    limit_gap = CFG.braking_distance + CFG.braking_time * v  # no closing speed: the leader drives at v too
    d = decide(obs_of(v, [(0.0, 4.6 + limit_gap - 1.0, 0.0, 0.0, v)]), fresh(), CFG, DT)
    assert d.mode[0] == EMERGENCY and d.hazard[0] == 0
    assert d.brake[0] == CFG.max_brake and d.throttle[0] == 0.0
    assert d.gap[0] == pytest.approx(limit_gap - 1.0, abs=1e-4)
    assert d.state.count[0] == 0  # the emergency stop bypasses the PID: its state is unchanged


def test_closing_speed_lengthens_the_braking_distance():
    v, lead = 30.0, 10.0  # 20 m/s faster: 5 + 21 + 400 / 9 = 70.4 m
    d = decide(obs_of(v, [(0.0, 4.6 + 65.0, 0.0, 0.0, lead)]), fresh(), CFG, DT)
    assert d.mode[0] == EMERGENCY
    far = decide(obs_of(v, [(0.0, 4.6 + 75.0, 0.0, 0.0, lead)]), fresh(), CFG, DT)
    assert far.mode[0] != EMERGENCY


@pytest.mark.parametrize("v, gap, lead, mode, target", [
    # TTC = gap / max(4 m/s, v - lead), bands 3 s and 6 s; the braking distance 5 + 0.7 v + closing^2 / 9
    (15.0, 28.0, 5.0, SLOW, 5.0 - 2.78),  # closing 10 m/s: TTC 2.8 s < 3 s: slow down below it (26.6 m < 28 m)
    (25.0, 38.0, 15.0, MATCH, 15.0),  # TTC 3.8 s in [3, 6): match the leader
    (25.0, 23.0, 24.0, MATCH, 24.0),  # closing 1 m/s, floor 4 m/s: TTC 5.75 s: match
    (25.0, 26.0, 24.0, FOLLOW, 32.5),  # TTC 6.5 s: a hazard in the zone, but the cruise speed
])
def test_ttc_bands_give_the_target_speed(v, gap, lead, mode, target):
    d = decide(obs_of(v, [(0.0, 4.6 + gap, 0.0, 0.0, lead)]), fresh(), CFG, DT)
    assert MODES[d.mode[0]] == MODES[mode]
    assert d.target[0] == pytest.approx(target, abs=1e-3)
    assert d.gap[0] == pytest.approx(gap, abs=1e-4) and d.hazard[0] == 0


def test_only_the_nearest_vehicle_in_the_corridor_counts():
    near, far = (0.0, 4.6 + 25.0, 0.0, 0.0, 25.0), (0.0, 4.6 + 10.0, 0.0, 0.0, 10.0)
    d = decide(obs_of(25.0, [near, far]), fresh(), CFG, DT)
    assert d.hazard[0] == 1 and d.gap[0] == pytest.approx(10.0, abs=1e-4)


@pytest.mark.parametrize("vehicle, hazard", [
    ((3.5, 20.0, 0.0, 0.0, 10.0), False),  # the next lane, 3.5 m to the right
    ((-3.5, 20.0, 0.0, 0.0, 10.0), False),  # the next lane on the left
    ((2.2, 20.0, 0.3, 0.0, 10.0), True),  # cutting in from the right: its nose reaches into the corridor
    ((0.0, -15.0, 0.0, 0.0, 30.0), False),  # behind the ego
    ((0.0, 4.6 + 160.0, 0.0, 0.0, 0.0), False),  # beyond the look-ahead (about 121 m at 25 m/s)
])
def test_corridor(vehicle, hazard):
    d = decide(obs_of(25.0, [vehicle]), fresh(), CFG, DT)
    assert (d.hazard[0] == 0) == hazard


def test_a_ghost_in_the_corridor_flips_the_decision_one_outside_does_not():
    real = [(3.5, 12.0, 0.0, 0.0, 24.0), (0.0, 4.6 + 35.0, 0.0, 0.0, 24.0)]  # next lane, and a leader far ahead
    clean = decide(obs_of(24.0, real), fresh(), CFG, DT)
    ahead = decide(obs_of(24.0, real + [(0.0, 4.6 + 12.0, 0.0, 0.0, 20.0)]), fresh(), CFG, DT)
    beside = decide(obs_of(24.0, real + [(-3.5, 10.0, 0.0, 0.0, 20.0)]), fresh(), CFG, DT)
    assert clean.brake[0] == 0.0 and clean.mode[0] == FOLLOW
    assert ahead.mode[0] == EMERGENCY and ahead.hazard[0] == 2 and ahead.brake[0] == CFG.max_brake
    assert (beside.throttle[0], beside.brake[0], beside.mode[0]) == (clean.throttle[0], clean.brake[0], clean.mode[0])


def test_a_lane_change_path_brings_the_target_lane_into_the_corridor():
    """On a path that bends into the left lane, the car ahead in that lane is the hazard."""
    bend = STRAIGHT.copy()
    bend[:, 0] = -np.clip((bend[:, 1] - 5.0) / 20.0, 0.0, 1.0) * 3.5
    car = (-3.5, 4.6 + 30.0, 0.0, 0.0, 20.0)
    assert decide(obs_of(25.0, [car], path=bend), fresh(), CFG, DT).hazard[0] == 0
    assert decide(obs_of(25.0, [car]), fresh(), CFG, DT).hazard[0] == -1


def test_pid_integrates_over_its_window_and_never_presses_both_pedals():
    state = fresh()
    brakes = []
    for _ in range(15):  # 0.5 m/s above the cruise speed 32.5 m/s, the same error every step
        d = decide(obs_of(33.0), state, CFG, DT)
        assert d.throttle[0] == 0.0
        brakes.append(float(d.brake[0]))
        state = d.state
    e = -0.5
    assert brakes[0] == pytest.approx(-CFG.kp * e, abs=1e-6)  # one error: no integral yet (CARLA)
    assert brakes[-1] == pytest.approx(-(CFG.kp * e + CFG.ki * CFG.pid_window * e * DT), abs=1e-6)
    assert state.count[0] == CFG.pid_window
    for v in np.linspace(20.0, 34.0, 29):  # across the target
        d = decide(obs_of(float(v)), state, CFG, DT)
        assert not (d.throttle[0] > 0 and d.brake[0] > 0)
        assert 0 <= d.throttle[0] <= CFG.max_throttle and 0 <= d.brake[0] <= CFG.max_brake
        state = d.state


def test_batched_equals_one_by_one():
    rng = np.random.default_rng(0)
    cases = [obs_of(float(rng.uniform(5, 33)), [(float(rng.normal(0, 2)), float(rng.uniform(5, 80)), 0.0, 0.0,
                                                  float(rng.uniform(0, 30))) for _ in range(3)]) for _ in range(6)]
    from rlrn_data.agents.observation import Observation

    batch = Observation(*(np.concatenate([getattr(c, f) for c in cases]) for f in Observation.__dataclass_fields__))
    together = decide(batch, PidState.fresh(6, CFG.pid_window), CFG, DT)
    for i, c in enumerate(cases):
        one = decide(c, fresh(), CFG, DT)
        assert (one.throttle[0], one.brake[0], one.mode[0], one.hazard[0]) == (
            together.throttle[i], together.brake[i], together.mode[i], together.hazard[i])


def test_curve_speed():
    assert math.isinf(float(curve_speed(STRAIGHT[None], SPACING, CFG)[0]))
    r = 150.0  # a circle to the left: waypoints every 5 m of arc
    phi = SPACING * np.arange(1, CFG.path_points + 1) / r
    circle = np.column_stack([-(r - r * np.cos(phi)), r * np.sin(phi)])
    v = float(curve_speed(circle[None], SPACING, CFG)[0])
    assert v == pytest.approx(math.sqrt(CFG.max_lateral_accel * r + 2 * CFG.curve_decel * 2 * SPACING), rel=0.01)
    d = decide(obs_of(30.0, path=circle), fresh(), CFG, DT)
    assert d.target[0] == pytest.approx(v, rel=1e-5) and d.brake[0] > 0  # 30 m/s is too fast for R = 150 m


def test_hazard_speed_is_along_the_path():
    _, _, speed = find_hazard(obs_of(20.0, [(0.0, 20.0, 0.0, 3.0, 12.0)]), CFG)
    assert speed[0] == pytest.approx(12.0, abs=1e-5)


@pytest.mark.parametrize("key, value, match", [
    ("expert.safety_time", 0, r"expert.safety_time = 0.0 is out of range \(allowed: > 0\)"),
    ("expert.max_brake", 1.5, r"expert.max_brake = 1.5 is out of range \(allowed: 0 < b <= 1\)"),
    ("expert.pid_window", 0, r"expert.pid_window = 0 is out of range \(allowed: 1..100\)"),
    ("expert.kp", -1, r"expert.kp = -1.0 is out of range \(allowed: >= 0\)"),
    ("expert.path_points", 10, r"expert.path_points = 10 is out of range \(allowed: >= 33: the path"),
    ("expert.brakes", 1, r"unknown setting 'expert.brakes' \(valid at this level: .*braking_distance"),
])
def test_bad_expert_settings_name_the_key_and_range(key, value, match):
    with pytest.raises(ConfigError, match=match):
        load_config("default", overrides={key: value})
