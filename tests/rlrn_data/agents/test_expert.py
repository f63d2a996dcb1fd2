"""rlrn_data.agents.expert on hand-built observations: the IDM expert on a simulated point mass (free road,
a steady leader, a braking leader, a cut-in), ghosts in and out of the corridor, and carla-normal's rules."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from rlrn_data.agents.actuator import command_accel
from rlrn_data.agents.expert import (CRUISE, EMERGENCY, FOLLOW, MATCH, MODES, SLOW, ExpertState, decide,
                                     emergency_gap, find_hazard, needed_decel)
from rlrn_data.agents.observation import curve_speed, make_observation
from rlrn_data.config import ExpertConfig, LabelConfig, load_config
from rlrn_data.errors import ConfigError
from rlrn_data.labels import pedals_from_accel

CFG = ExpertConfig()
CARLA = ExpertConfig(behaviour="carla-normal")
LABELS = LabelConfig()
DT = 0.1
SPACING = 5.0
L = 4.6  # [m] every car's length: a box centred at y = L + gap is ``gap`` ahead of the ego's bumper
STRAIGHT = np.column_stack([np.zeros(CFG.path_points), SPACING * np.arange(1, CFG.path_points + 1)])


def obs_of(speed: float, vehicles=(), limit: float = 33.33, path=STRAIGHT, cfg=CFG):
    """One ego at ``speed`` [m/s] on ``path``; vehicles: (x, y, theta, vx, vy[, accel])."""
    k = len(vehicles)
    boxes = np.zeros((1, k, 5))
    vel = np.zeros((1, k, 2))
    acc = np.zeros((1, k))
    for i, v in enumerate(vehicles):
        x, y, th, vx, vy, *a = v
        boxes[0, i] = [x, y, th, L, 1.9]
        vel[0, i] = [vx, vy]
        acc[0, i] = a[0] if a else 0.0
    return make_observation([speed], [[L, 1.9]], [limit], path[None], boxes, vel, np.ones((1, k), bool),
                            SPACING, cfg, acc)


def fresh(cfg=CFG):
    return ExpertState.fresh(1, cfg.state_size)


def drive(v: float, seconds: float, leader=None, leader_accel=lambda t, v: 0.0, cfg=CFG):
    """A point mass driven by the expert through the actuator, behind an optional leader (bumper gap,
    speed). Returns per step: t, v, accel, throttle, brake, mode, gap, the leader's speed."""
    state, out = fresh(cfg), []
    gap, v_l = leader if leader is not None else (None, 0.0)
    a_l = 0.0
    for k in range(int(round(seconds / DT))):
        t = k * DT
        cars = [] if gap is None else [(0.0, L + gap, 0.0, 0.0, v_l, a_l)]
        d = decide(obs_of(v, cars, cfg=cfg), state, cfg, DT, LABELS)
        state = d.state
        a = float(command_accel(d.throttle, d.brake, np.array([v]), LABELS, DT)[0])
        out.append((t, v, a, float(d.throttle[0]), float(d.brake[0]), int(d.mode[0]), gap, v_l))
        v_new = max(v + a * DT, 0.0)
        if gap is not None:
            a_l = leader_accel(t, v_l)
            v_l_new = max(v_l + a_l * DT, 0.0)
            gap += (v_l_new - v_new) * DT
            v_l = v_l_new
        v = v_new
    return out


def test_free_road_accelerates_to_the_cruise_speed_and_holds_it():
    run = drive(20.0, 60.0)
    cruise = 33.33 - CFG.speed_lim_dist
    assert run[-1][1] == pytest.approx(cruise, abs=0.05)
    last = np.array([r[2] for r in run[-200:]])  # the last 20 s: no oscillation
    assert np.abs(last).max() < 0.01
    speeds = np.array([r[1] for r in run])
    assert (np.diff(speeds) >= -1e-9).all() and speeds.max() <= cruise + 0.01  # monotone, no overshoot
    assert all(r[5] == CRUISE and r[4] == 0.0 for r in run)


def test_a_steady_leader_is_followed_at_s0_plus_vT_without_an_emergency():
    v_l = 25.0
    run = drive(30.0, 120.0, leader=(60.0, v_l))
    want = CFG.idm_min_gap + CFG.idm_headway * v_l
    assert run[-1][6] == pytest.approx(want, rel=0.05)
    assert run[-1][1] == pytest.approx(v_l, abs=0.05)
    assert min(r[6] for r in run) > 0.95 * want  # no overshoot into the gap
    assert EMERGENCY not in {r[5] for r in run}
    assert max(r[4] for r in run) < 0.2  # graded: a gentle brake at most


def test_a_leader_braking_at_6_is_followed_with_graded_braking_and_no_collision():
    v0 = 25.0
    gap0 = CFG.idm_min_gap + CFG.idm_headway * v0
    run = drive(v0, 20.0, leader=(gap0, v0), leader_accel=lambda t, v: -6.0 if 2.0 <= t and v > 5.0 else 0.0)
    gaps = np.array([r[6] for r in run])
    assert gaps.min() > CFG.emergency_gap  # no collision, and the emergency margin is kept
    brakes = np.array([r[4] for r in run])
    modes = np.array([r[5] for r in run])
    onset = int(np.flatnonzero(brakes > 0.05)[0])
    assert 2.0 <= run[onset][0] <= 2.6  # the ego reacts within a few tenths of a second
    assert brakes.max() >= 0.5  # and brakes hard, as the leader does
    graded = np.unique(np.round(brakes[brakes > 0], 2))
    assert len(graded) > 10  # many levels, not bang-bang
    assert not (modes[: int(2.0 / DT)] == EMERGENCY).any()  # no emergency while the leader keeps its speed
    need = np.array([float(needed_decel(r[1], r[7], r[6], CFG)) for r in run])
    assert ((modes == EMERGENCY) == (need > CFG.idm_decel)).all()  # an emergency exactly where b is not enough
    assert (modes == EMERGENCY).mean() < 0.1


def test_emergency_is_the_needed_deceleration_above_b():
    v, v_h = 25.0, 15.0
    edge = float(emergency_gap(v, v_h, CFG))
    assert edge == pytest.approx(CFG.emergency_gap + 10.0 ** 2 / (2 * CFG.idm_decel))
    assert float(needed_decel(v, v_h, edge, CFG)) == pytest.approx(CFG.idm_decel)
    inside = decide(obs_of(v, [(0.0, L + edge - 0.5, 0.0, 0.0, v_h)]), fresh(), CFG, DT, LABELS)
    outside = decide(obs_of(v, [(0.0, L + edge + 0.5, 0.0, 0.0, v_h)]), fresh(), CFG, DT, LABELS)
    assert inside.mode[0] == EMERGENCY and outside.mode[0] == SLOW
    assert inside.margin[0] == pytest.approx(-0.5, abs=1e-4) and outside.margin[0] == pytest.approx(0.5, abs=1e-4)
    # an emergency brakes at least at emergency_gain x the need (harder where the IDM asks for more)
    need = float(needed_decel(v, v_h, edge - 0.5, CFG))
    assert float(inside.accel[0]) <= -CFG.emergency_gain * need + 1e-4
    # on either side of the line the pedals differ by little: no knife edge
    assert abs(float(inside.brake[0]) - float(outside.brake[0])) < 0.25


def test_a_cut_in_at_8_m_is_an_immediate_hard_brake_when_it_closes_in_and_a_gentle_one_when_it_does_not():
    v = 25.0
    slower = decide(obs_of(v, [(0.0, L + 8.0, 0.0, 0.0, v - 6.0)]), fresh(), CFG, DT, LABELS)
    assert slower.mode[0] == EMERGENCY and slower.brake[0] >= 0.5
    same = drive(v, 3.0, leader=(8.0, v))
    assert same[0][4] > 0.1 and same[0][5] == SLOW  # it brakes at once, to open the gap ...
    assert max(r[4] for r in same) < 0.5 and EMERGENCY not in {r[5] for r in same}  # ... without a hard brake
    faster = decide(obs_of(v, [(0.0, L + 8.0, 0.0, 0.0, v + 3.0)]), fresh(), CFG, DT, LABELS)
    assert faster.brake[0] < 0.1  # a car that drives away is not braked for as if it stood


def test_the_release_is_jerk_limited_so_a_hard_brake_is_never_followed_by_a_firm_throttle():
    state = fresh()
    d = decide(obs_of(25.0, [(0.0, L + 8.0, 0.0, 0.0, 19.0)]), state, CFG, DT, LABELS)
    assert d.brake[0] >= 0.5
    state = d.state
    accel = [float(d.accel[0])]
    for _ in range(10):  # the hazard is gone: the ego may accelerate again, gradually
        d = decide(obs_of(25.0), state, CFG, DT, LABELS)
        state = d.state
        accel.append(float(d.accel[0]))
        assert d.throttle[0] < 0.3
    assert np.diff(accel).max() <= CFG.max_jerk * DT + 1e-5


def test_a_ghost_in_the_corridor_flips_the_decision_one_outside_does_not():
    real = [(3.5, 12.0, 0.0, 0.0, 24.0), (0.0, L + 60.0, 0.0, 0.0, 24.0)]  # next lane, a leader far ahead
    clean = decide(obs_of(24.0, real), fresh(), CFG, DT, LABELS)
    ahead = decide(obs_of(24.0, real + [(0.0, L + 12.0, 0.0, 0.0, 20.0)]), fresh(), CFG, DT, LABELS)
    beside = decide(obs_of(24.0, real + [(-3.5, 10.0, 0.0, 0.0, 20.0)]), fresh(), CFG, DT, LABELS)
    assert clean.brake[0] == 0.0
    assert ahead.hazard[0] == 2 and ahead.brake[0] - clean.brake[0] + clean.throttle[0] - ahead.throttle[0] > 0.2
    assert (beside.throttle[0], beside.brake[0], beside.mode[0]) == (clean.throttle[0], clean.brake[0], clean.mode[0])


def test_a_far_leader_is_no_hazard_and_changes_nothing():
    alone = decide(obs_of(25.0), fresh(), CFG, DT, LABELS)
    far = decide(obs_of(25.0, [(0.0, L + 85.0, 0.0, 0.0, 25.0)]), fresh(), CFG, DT, LABELS)  # look-ahead 92 m
    assert far.hazard[0] == -1 and far.mode[0] == CRUISE and math.isnan(far.gap[0])
    assert (far.throttle[0], far.brake[0]) == (alone.throttle[0], alone.brake[0])
    assert far.leader.index[0] == 0  # the corridor leader is still reported


def test_pedals_invert_the_actuator_and_the_state_replays():
    d = decide(obs_of(20.0, [(0.0, L + 25.0, 0.0, 0.0, 18.0)]), fresh(), CFG, DT, LABELS)
    got = float(command_accel(d.throttle, d.brake, np.array([20.0]), LABELS, DT)[0])
    assert got == pytest.approx(float(d.accel[0]), abs=1e-5)
    t, b = pedals_from_accel(np.array([float(d.accel[0])]), np.array([20.0]), LABELS)
    assert (float(t[0]), float(b[0])) == pytest.approx((float(d.throttle[0]), float(d.brake[0])), abs=1e-6)
    assert not (d.throttle[0] > 0 and d.brake[0] > 0)
    again = decide(obs_of(20.0, [(0.0, L + 25.0, 0.0, 0.0, 18.0)]), fresh(), CFG, DT, LABELS)
    assert (again.throttle[0], again.brake[0], again.mode[0]) == (d.throttle[0], d.brake[0], d.mode[0])
    assert d.state.values.shape == (1, CFG.state_size) and d.state.count[0] == 1


def test_the_braking_leaders_acceleration_tempers_the_reaction_to_a_close_car():
    """The constant-acceleration heuristic: a close leader that accelerates away needs less braking than
    one that brakes."""
    away = decide(obs_of(25.0, [(0.0, L + 12.0, 0.0, 0.0, 25.0, 1.0)]), fresh(), CFG, DT, LABELS)
    braking = decide(obs_of(25.0, [(0.0, L + 12.0, 0.0, 0.0, 25.0, -4.0)]), fresh(), CFG, DT, LABELS)
    assert braking.accel[0] < away.accel[0]


def test_only_the_nearest_vehicle_in_the_corridor_counts():
    near, far = (0.0, L + 25.0, 0.0, 0.0, 25.0), (0.0, L + 10.0, 0.0, 0.0, 10.0)
    for cfg in (CFG, CARLA):
        d = decide(obs_of(25.0, [near, far], cfg=cfg), fresh(cfg), cfg, DT, LABELS)
        assert d.hazard[0] == 1 and d.gap[0] == pytest.approx(10.0, abs=1e-4)


@pytest.mark.parametrize("vehicle, hazard", [
    ((3.5, 20.0, 0.0, 0.0, 10.0), False),  # the next lane, 3.5 m to the right
    ((-3.5, 20.0, 0.0, 0.0, 10.0), False),  # the next lane on the left
    ((2.2, 20.0, 0.3, 0.0, 10.0), True),  # cutting in from the right: its nose reaches into the corridor
    ((0.0, -15.0, 0.0, 0.0, 30.0), False),  # behind the ego
    ((0.0, L + 160.0, 0.0, 0.0, 0.0), False),  # beyond the look-ahead (about 121 m at 25 m/s)
])
def test_corridor(vehicle, hazard):
    assert (find_hazard(obs_of(25.0, [vehicle]), CFG).index[0] == 0) == hazard


def test_a_lane_change_path_brings_the_target_lane_into_the_corridor():
    """On a path that bends into the left lane, the car ahead in that lane is the hazard."""
    bend = STRAIGHT.copy()
    bend[:, 0] = -np.clip((bend[:, 1] - 5.0) / 20.0, 0.0, 1.0) * 3.5
    car = (-3.5, L + 30.0, 0.0, 0.0, 20.0)
    assert decide(obs_of(25.0, [car], path=bend), fresh(), CFG, DT, LABELS).hazard[0] == 0
    assert decide(obs_of(25.0, [car]), fresh(), CFG, DT, LABELS).hazard[0] == -1


def test_batched_equals_one_by_one():
    rng = np.random.default_rng(0)
    from rlrn_data.agents.observation import Observation

    for cfg in (CFG, CARLA):
        cases = [obs_of(float(rng.uniform(5, 33)), [(float(rng.normal(0, 2)), float(rng.uniform(5, 80)), 0.0, 0.0,
                                                      float(rng.uniform(0, 30)), float(rng.normal(0, 2)))
                                                     for _ in range(3)], cfg=cfg) for _ in range(8)]
        batch = Observation(*(np.concatenate([getattr(c, f) for c in cases]) for f in Observation.__dataclass_fields__))
        together = decide(batch, ExpertState.fresh(8, cfg.state_size), cfg, DT, LABELS)
        for i, c in enumerate(cases):
            one = decide(c, fresh(cfg), cfg, DT, LABELS)
            assert (one.throttle[0], one.brake[0], one.mode[0], one.hazard[0]) == (
                together.throttle[i], together.brake[i], together.mode[i], together.hazard[i])


def test_curve_speed():
    assert math.isinf(float(curve_speed(STRAIGHT[None], SPACING, CFG)[0]))
    r = 150.0  # a circle to the left: waypoints every 5 m of arc
    phi = SPACING * np.arange(1, CFG.path_points + 1) / r
    circle = np.column_stack([-(r - r * np.cos(phi)), r * np.sin(phi)])
    v = float(curve_speed(circle[None], SPACING, CFG)[0])
    assert v == pytest.approx(math.sqrt(CFG.max_lateral_accel * r + 2 * CFG.curve_decel * 2 * SPACING), rel=0.01)
    for cfg in (CFG, CARLA):  # 30 m/s is too fast for R = 150 m: both slow down
        d = decide(obs_of(30.0, path=circle, cfg=cfg), fresh(cfg), cfg, DT, LABELS)
        assert d.brake[0] > 0 and d.mode[0] == CRUISE


def test_hazard_speed_is_along_the_path_and_its_acceleration_is_the_observations():
    hz = find_hazard(obs_of(20.0, [(0.0, 20.0, 0.0, 3.0, 12.0, -2.5)]), CFG)
    assert hz.speed[0] == pytest.approx(12.0, abs=1e-5) and hz.accel[0] == pytest.approx(-2.5, abs=1e-6)


# -- carla-normal: CARLA's BehaviorAgent rules, kept to compare against -----------------------------------


def carla(speed, vehicles=(), state=None, path=STRAIGHT):
    return decide(obs_of(speed, vehicles, path=path, cfg=CARLA), state or fresh(CARLA), CARLA, DT, LABELS)


def test_carla_no_hazard_cruises_towards_the_limit():
    d = carla(25.0)
    assert d.mode[0] == CRUISE and d.hazard[0] == -1 and math.isnan(d.gap[0])
    assert d.target[0] == pytest.approx(33.33 - CARLA.speed_lim_dist, abs=1e-4)
    assert d.throttle[0] == pytest.approx(CARLA.max_throttle) and d.brake[0] == 0.0  # 7.5 m/s short: full throttle
    at_target = carla(float(d.target[0]))
    assert at_target.throttle[0] == 0.0 and at_target.brake[0] == 0.0


def test_carla_leader_inside_the_braking_distance_is_an_emergency_stop():
    v = 25.0
    limit_gap = CARLA.braking_distance + CARLA.braking_time * v  # no closing speed: the leader drives at v too
    d = carla(v, [(0.0, L + limit_gap - 1.0, 0.0, 0.0, v)])
    assert d.mode[0] == EMERGENCY and d.hazard[0] == 0
    assert d.brake[0] == CARLA.max_brake and d.throttle[0] == 0.0
    assert d.gap[0] == pytest.approx(limit_gap - 1.0, abs=1e-4) and d.margin[0] == pytest.approx(-1.0, abs=1e-4)
    assert d.state.count[0] == 0  # the emergency stop bypasses the PID: its state is unchanged


@pytest.mark.parametrize("v, gap, lead, mode, target", [
    # TTC = gap / max(4 m/s, v - lead), bands 3 s and 6 s; the braking distance 5 + 0.7 v + closing^2 / 9
    (15.0, 28.0, 5.0, SLOW, 5.0 - 2.78),  # closing 10 m/s: TTC 2.8 s < 3 s: slow down below it (26.6 m < 28 m)
    (25.0, 38.0, 15.0, MATCH, 15.0),  # TTC 3.8 s in [3, 6): match the leader
    (25.0, 23.0, 24.0, MATCH, 24.0),  # closing 1 m/s, floor 4 m/s: TTC 5.75 s: match
    (25.0, 26.0, 24.0, FOLLOW, 32.5),  # TTC 6.5 s: a hazard in the zone, but the cruise speed
])
def test_carla_ttc_bands_give_the_target_speed(v, gap, lead, mode, target):
    d = carla(v, [(0.0, L + gap, 0.0, 0.0, lead)])
    assert MODES[d.mode[0]] == MODES[mode]
    assert d.target[0] == pytest.approx(target, abs=1e-3)
    assert d.gap[0] == pytest.approx(gap, abs=1e-4) and d.hazard[0] == 0


def test_carla_pid_integrates_over_its_window_and_never_presses_both_pedals():
    state = fresh(CARLA)
    brakes = []
    for _ in range(15):  # 0.5 m/s above the cruise speed 32.5 m/s, the same error every step
        d = carla(33.0, state=state)
        assert d.throttle[0] == 0.0
        brakes.append(float(d.brake[0]))
        state = d.state
    e = -0.5
    assert brakes[0] == pytest.approx(-CARLA.kp * e, abs=1e-6)  # one error: no integral yet (CARLA)
    assert brakes[-1] == pytest.approx(-(CARLA.kp * e + CARLA.ki * CARLA.pid_window * e * DT), abs=1e-6)
    assert state.count[0] == CARLA.pid_window and CARLA.state_size == CARLA.pid_window


def test_carla_chatters_where_idm_does_not():
    """The reason for the IDM expert: closing on a slower car, CARLA's rules drive up to the emergency line
    and brake fully there, the IDM expert slows down early and smoothly."""
    for cfg, chatters in ((CARLA, True), (CFG, False)):
        run = drive(30.0, 40.0, leader=(80.0, 20.0), cfg=cfg)
        brakes = np.array([r[4] for r in run])
        assert (brakes >= 0.999).any() == chatters


# -- settings -----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("key, value, match", [
    ("expert.behaviour", "carla", r"expert.behaviour = 'carla' is out of range \(allowed: idm, carla-normal\)"),
    ("expert.idm_headway", 0, r"expert.idm_headway = 0.0 is out of range \(allowed: > 0\)"),
    ("expert.idm_accel", -1, r"expert.idm_accel = -1.0 is out of range \(allowed: > 0\)"),
    ("expert.idm_decel", 0, r"expert.idm_decel = 0.0 is out of range \(allowed: > 0\)"),
    ("expert.idm_delta", 0.5, r"expert.idm_delta = 0.5 is out of range \(allowed: 1 <= delta <= 100\)"),
    ("expert.idm_coolness", 1, r"expert.idm_coolness = 1.0 is out of range \(allowed: 0 <= c < 1\)"),
    ("expert.max_jerk", 0, r"expert.max_jerk = 0.0 is out of range \(allowed: > 0\)"),
    ("expert.accel_window", 8, r"expert.accel_window = 8 is out of range \(allowed: < sampling.history_len = 8"),
    ("expert.safety_time", 0, r"expert.safety_time = 0.0 is out of range \(allowed: > 0\)"),
    ("expert.max_brake", 1.5, r"expert.max_brake = 1.5 is out of range \(allowed: 0 < b <= 1\)"),
    ("expert.pid_window", 0, r"expert.pid_window = 0 is out of range \(allowed: 1..100\)"),
    ("expert.path_points", 10, r"expert.path_points = 10 is out of range \(allowed: >= 33: the path"),
    ("expert.brakes", 1, r"unknown setting 'expert.brakes' \(valid at this level: .*braking_distance"),
])
def test_bad_expert_settings_name_the_key_and_range(key, value, match):
    with pytest.raises(ConfigError, match=match):
        load_config("default", overrides={key: value})


def test_carla_normal_is_a_named_behaviour_of_the_same_config():
    cfg = load_config("default", overrides={"expert.behaviour": "carla-normal"})
    assert cfg.expert == dataclasses.replace(ExpertConfig(), behaviour="carla-normal")
    assert cfg.fingerprint() != load_config("default").fingerprint()
