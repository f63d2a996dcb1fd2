"""The rule-based expert that drives the egos: ``decide(observation, state, cfg, dt, labels) -> Decision``.

A pure function over plain arrays (no libsumo): the collector runs it on the real vehicles that
SUMO reports, and again, offline, on the real vehicles plus a sample's ghosts (the *fooled* expert
of ``action_if_ghosts_real``). Both see an :class:`~rlrn_data.agents.observation.Observation` from
the one observation builder, so the two calls differ only in the vehicles they are given. Every
constant is a field of :class:`~rlrn_data.config.ExpertConfig`; ``expert.behaviour`` picks one of
two named behaviours. Both share the first and the last layer (after CARLA's agents: decide, then
control):

* **Hazard** (:func:`find_hazard`) — the nearest other vehicle whose box overlaps the ego's
  *corridor* (the planned path, ``ego width / 2 + corridor_margin`` to each side) ahead of the ego,
  within the look-ahead (``ExpertConfig.lookahead``: the hazard zone, or the stopping distance if
  longer). Its *gap* is the bumper-to-bumper distance along the path, its speed the component of its
  velocity along the path, its acceleration its change of speed (``Observation.accel``).
* **Cruise** — ``min(max_speed, speed limit - speed_lim_dist, curve speed)``; the curve speed is the
  observation's (``sqrt(max_lateral_accel / curvature)`` along the path, reachable at ``curve_decel``).
* **Pedals** — throttle or brake (never both) through the labels' longitudinal model
  (:func:`rlrn_data.labels.pedals_from_accel`, the inverse of the actuator's ``accel_of_pedals``),
  throttle at most ``max_throttle``, brake at most ``max_brake``.

**idm** (the default; Treiber's Intelligent Driver Model as PDM-Lite and PDM-Closed use it):

1. *Desired acceleration* — the ACC model (Kesting, Treiber and Helbing 2010): the improved IDM
   (IIDM, Treiber and Kesting 2013) over the hazard, ``s* = s0 + max(0, v T + v dv / (2 sqrt(a b)))``
   with ``dv = v - v_h``; on a free road ``a (1 - (v / v0)^delta)`` below the cruise speed ``v0`` and
   ``-b (1 - (v0 / v)^(a delta / b))`` above it, so that a follower settles at exactly ``s0 + v T``
   behind a steady leader. Where the IIDM brakes harder than the constant-acceleration heuristic
   ``a_CAH`` (what the kinematics of ego and leader need, the leader keeping its acceleration) it is
   mixed with it, ``(1 - c) a_IIDM + c (a_CAH + b tanh((a_IIDM - a_CAH) / b))``: a close vehicle that
   cuts in but drives away is braked for gently, one that closes in hard. Graded and continuous: no
   distance line that the ego drives up to. A leader whose influence is below ``react_accel`` is
   ignored (no hazard), so that a row's agents give its label.
2. *Emergency* — when the kinematically needed deceleration ``max(v - v_h, 0)^2 / (2 (gap -
   emergency_gap))`` exceeds the comfortable ``b``, i.e. the gap is below :func:`emergency_gap`. The
   expert then brakes at ``emergency_gain`` x that need (at least ``b``), at once.
3. *Control* — the acceleration rises at most ``max_jerk`` per second (the brake is released and the
   throttle pressed gradually, so a hard brake is never followed by a firm throttle within a second;
   braking itself may begin at once, as a driver's foot does), plus ``speed_feedback`` x (the speed
   the last command planned - the speed reached), then the pedals. The state carried from step to step (``expert_state``) is the last commanded acceleration,
   the speed it planned and the emergency flag.

**carla-normal** (CARLA's ``BehaviorAgent`` with its "normal" behaviour, kept to compare against):

1. *Emergency stop* — ``gap < braking_distance + braking_time v + max(v - v_h, 0)^2 /
   (2 emergency_decel)``: throttle 0, brake ``max_brake``.
2. *Car following* (a hazard inside the hazard zone) — ``ttc = gap / max(min_closing_speed, v - v_h)``;
   ``ttc < safety_time``: target ``v_h - speed_decrease``; ``ttc < 2 safety_time``: target
   ``max(min_speed, v_h)``; otherwise cruise. Every target is capped by the cruise speed.
3. *Longitudinal PID* (CARLA's ``PIDLongitudinalController``) over the last ``pid_window`` speed
   errors; ``u >= 0`` is throttle, else brake. Its error window is the state (an emergency stop leaves
   it untouched).

The state before a step is recorded in every sample (``expert_state``, ``expert_state_count``) and
given back unchanged to the offline re-evaluation, so the fooled expert starts from the same state and
a row replays to its label exactly. Steering is not decided here: SUMO keeps the lane and changes
lanes (LC2013), and the steer label is the bicycle-model steer of the realised yaw rate.

Everything is batched over E egos (the vehicles of ego ``e`` are row ``e`` of the padded observation),
so one call decides every ego of a SUMO step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config import ExpertConfig, LabelConfig
from ..geometry import project_on_paths
from ..labels import pedals_from_accel
from .actuator import command_accel
from .observation import Observation

# what the expert did, per ego (the ``expert_mode`` column)
CRUISE, FOLLOW, MATCH, SLOW, EMERGENCY = 0, 1, 2, 3, 4
MODES = ("cruise", "follow", "match", "slow", "emergency")  # idm: follow = reacting without braking, slow =
#                                                             braking for the hazard; match is carla-normal's only
REACT_ACCEL = 0.1  # [m/s^2] idm: a leader that lowers the free-road acceleration by less than this is no hazard
MIN_GAP = 0.1  # [m] gaps are floored at this in the divisions


@dataclass(frozen=True)
class ExpertState:
    """What the expert carries from one step to the next, per ego. Shapes: values (E, W) float32 (W =
    ``ExpertConfig.state_size``), count (E,) int64: carla-normal the last ``count`` speed errors [m/s],
    newest last; idm ``count`` 0 (fresh) or 1, values [last commanded acceleration [m/s^2], the speed it
    planned for now [m/s], 1 if that step was an emergency]."""

    values: np.ndarray
    count: np.ndarray

    @classmethod
    def fresh(cls, n: int, size: int) -> "ExpertState":
        return cls(np.zeros((n, size), np.float32), np.zeros(n, np.int64))

    def take(self, index) -> "ExpertState":
        return ExpertState(self.values[index], self.count[index])


@dataclass(frozen=True)
class Hazard:
    """The vehicle each ego would react to. Shapes: (E,) each. index int64 into the observation's
    vehicles (-1: none), gap [m] bumper gap along the path (inf: none), speed [m/s] along the path,
    accel [m/s^2] its change of speed (0: none)."""

    index: np.ndarray
    gap: np.ndarray
    speed: np.ndarray
    accel: np.ndarray


@dataclass(frozen=True)
class Decision:
    """The command of E egos and why. Shapes: (E,) each.

    throttle, brake float32 in [0, 1] (never both > 0); mode int8 (see ``MODES``); hazard int64 index
    into the observation's vehicles, -1 when the expert reacted to none; gap float32 [m] bumper gap to
    that vehicle (NaN when none); margin float32 [m] that gap minus :func:`emergency_gap` (NaN when
    none); target float32 [m/s] the speed the command aims at (carla-normal: the PID's target, NaN in an
    emergency; idm: the speed it plans for the next step); accel float32 [m/s^2] the acceleration the
    command gives (the actuator's); leader the corridor leader (:func:`find_hazard`), reacted to or not;
    state the state after this step.
    """

    throttle: np.ndarray
    brake: np.ndarray
    mode: np.ndarray
    hazard: np.ndarray
    gap: np.ndarray
    margin: np.ndarray
    target: np.ndarray
    accel: np.ndarray
    leader: Hazard
    state: ExpertState


def find_hazard(obs: Observation, cfg: ExpertConfig) -> Hazard:
    """The nearest vehicle in each ego's corridor within its look-ahead (see the module docstring)."""
    e_count, k_count = obs.mask.shape
    index = np.full(e_count, -1, np.int64)
    gap = np.full(e_count, np.inf)
    speed = np.zeros(e_count)
    accel = np.zeros(e_count)
    if k_count == 0 or e_count == 0:
        return Hazard(index, gap, speed, accel)
    boxes = obs.boxes.astype(np.float64)
    path = np.concatenate([np.zeros((e_count, 1, 2)), obs.path.astype(np.float64)], axis=1)  # from the ego
    s, d, tangent = project_on_paths(boxes[..., :2], path)
    heading = np.stack([-np.sin(boxes[..., 2]), np.cos(boxes[..., 2])], axis=-1)  # (E, K, 2)
    cos_phi = np.abs((heading * tangent).sum(-1))
    sin_phi = np.abs(heading[..., 0] * tangent[..., 1] - heading[..., 1] * tangent[..., 0])
    half_l, half_w = boxes[..., 3] / 2.0, boxes[..., 4] / 2.0
    lateral = half_l * sin_phi + half_w * cos_phi  # half extent across the path
    along = half_l * cos_phi + half_w * sin_phi  # half extent along the path
    ego_l = obs.ego_size[:, 0].astype(np.float64)[:, None]
    ego_w = obs.ego_size[:, 1].astype(np.float64)[:, None]
    gaps = np.maximum(s - along - ego_l / 2.0, 0.0)
    reach = cfg.lookahead(obs.ego_speed.astype(np.float64), obs.speed_limit.astype(np.float64))[:, None]
    inside = (obs.mask & (s > 1e-6) & (np.abs(d) - lateral < ego_w / 2.0 + cfg.corridor_margin)
              & (gaps <= reach))
    gaps = np.where(inside, gaps, np.inf)
    best = np.argmin(gaps, axis=1)
    rows = np.arange(e_count)
    found = np.isfinite(gaps[rows, best])
    index[found] = best[found]
    gap[found] = gaps[rows, best][found]
    vel = obs.velocity.astype(np.float64)[rows, best]
    speed[found] = np.maximum((vel * tangent[rows, best]).sum(-1), 0.0)[found]
    accel[found] = obs.accel.astype(np.float64)[rows, best][found]
    return Hazard(index, gap, speed, accel)


def cruise_speed(obs: Observation, cfg: ExpertConfig) -> np.ndarray:
    """[m/s] (E,) the speed on a free road: the ceiling, the limit ahead less a margin, the curve speed."""
    limit = obs.speed_limit.astype(np.float64)
    return np.maximum(np.minimum(np.minimum(cfg.max_speed, limit - cfg.speed_lim_dist),
                                 obs.curve_speed.astype(np.float64)), 0.0)


def decide(obs: Observation, state: ExpertState, cfg: ExpertConfig, dt: float, labels: LabelConfig) -> Decision:
    """The expert's command for each ego of ``obs`` (see the module docstring for the rules).

    ``dt`` [s] is the control period (the SUMO step); ``labels`` the vehicle model of the pedals.
    Shapes: obs with E egos, state with E rows -> Decision of E rows.
    """
    if cfg.behaviour == "carla-normal":
        return _decide_carla(obs, state, cfg, dt, labels)
    return _decide_idm(obs, state, cfg, dt, labels)


# -- idm ------------------------------------------------------------------------------------------


def needed_decel(v, v_h, gap, cfg: ExpertConfig) -> np.ndarray:
    """[m/s^2] >= 0: the constant deceleration that sheds the closing speed ``v - v_h`` before the gap
    falls to ``emergency_gap``: ``max(v - v_h, 0)^2 / (2 (gap - emergency_gap))``. The leader's own
    acceleration is left out here (it is in the desired acceleration): a leader that brakes shows up in
    the closing speed within a few tenths of a second, while its momentary deceleration alone (SUMO's
    drivers brake at up to 4.5 m/s^2 for their own leaders) would make every braking leader an
    emergency. Shapes broadcast."""
    v, v_h, gap = (np.asarray(x, dtype=np.float64) for x in (v, v_h, gap))
    s = np.maximum(gap - cfg.emergency_gap, MIN_GAP)
    return np.maximum(v - v_h, 0.0) ** 2 / (2.0 * s)


def emergency_gap(v, v_h, cfg: ExpertConfig) -> np.ndarray:
    """[m] idm: the bumper gap below which :func:`needed_decel` exceeds ``idm_decel`` (an emergency):
    ``emergency_gap + max(v - v_h, 0)^2 / (2 idm_decel)``. Shapes broadcast."""
    dv = np.maximum(np.asarray(v, dtype=np.float64) - np.asarray(v_h, dtype=np.float64), 0.0)
    return cfg.emergency_gap + dv * dv / (2.0 * cfg.idm_decel)


def _cah(v, v_h, a_l, s) -> np.ndarray:
    """The constant-acceleration heuristic (Kesting et al. 2010, eq. 4) [m/s^2]: the acceleration that
    avoids a collision at gap ``s`` if the leader keeps its acceleration ``a_l``. Shapes broadcast."""
    dv = v - v_h
    with np.errstate(all="ignore"):
        first = v * v * a_l / np.maximum(v_h * v_h - 2.0 * s * a_l, 1e-9)
        second = a_l - np.maximum(dv, 0.0) ** 2 / (2.0 * s)
        return np.where(v_h * dv <= -2.0 * s * a_l, first, second)


def idm_accel(v, v0, has, gap, v_h, a_h, cfg: ExpertConfig) -> tuple[np.ndarray, np.ndarray]:
    """The desired acceleration of the ACC model (IIDM mixed with the heuristic, see the module
    docstring) and the free-road one [m/s^2]. Shapes: (E,) each; ``has`` False: no leader."""
    a, b, delta, c = cfg.idm_accel, cfg.idm_decel, cfg.idm_delta, cfg.idm_coolness
    v0 = np.maximum(v0, 0.1)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        free = np.where(v <= v0, a * (1.0 - (v / v0) ** delta),
                        -b * (1.0 - (v0 / np.maximum(v, 1e-9)) ** (a * delta / b)))
        s = np.maximum(gap, MIN_GAP)
        dv = v - v_h
        s_star = cfg.idm_min_gap + np.maximum(0.0, v * cfg.idm_headway + v * dv / (2.0 * np.sqrt(a * b)))
        z = np.where(has, s_star / s, 0.0)
        below = np.where(z >= 1.0, a * (1.0 - z * z),
                         free * (1.0 - z ** (2.0 * a / np.maximum(free, 1e-9))))
        above = free + np.where(z >= 1.0, a * (1.0 - z * z), 0.0)
        iidm = np.where(v <= v0, below, above)
        cah = _cah(v, v_h, np.minimum(a_h, a), s)
        mixed = (1.0 - c) * iidm + c * (cah + b * np.tanh((iidm - cah) / b))
        acc = np.where(iidm >= cah, iidm, mixed)
    return np.where(has, acc, free), free


def _decide_idm(obs: Observation, state: ExpertState, cfg: ExpertConfig, dt: float, labels: LabelConfig) -> Decision:
    v = obs.ego_speed.astype(np.float64)
    hz = find_hazard(obs, cfg)
    has = hz.index >= 0
    gap = np.where(has, hz.gap, 1e6)  # [m] no leader: far away (finite, so that no term is inf * 0)
    desired, free = idm_accel(v, cruise_speed(obs, cfg), has, gap, hz.speed, hz.accel, cfg)
    reacted = has & (desired < free - REACT_ACCEL)
    desired = np.where(reacted, desired, free)  # a leader too far to matter changes nothing
    threshold = emergency_gap(v, hz.speed, cfg)
    emergency = reacted & (gap < threshold)
    need = needed_decel(v, hz.speed, gap, cfg)
    full = cfg.max_brake * labels.max_brake_decel
    target = np.where(emergency, np.minimum(desired, -cfg.emergency_gain * np.maximum(need, cfg.idm_decel)), desired)

    prev = state.values.astype(np.float64)
    warm = state.count > 0
    target = target + np.where(warm, cfg.speed_feedback * (prev[:, 1] - v), 0.0)
    hi = np.where(warm, prev[:, 0] + cfg.max_jerk * dt, np.inf)  # releasing the brake, pressing the throttle
    accel = np.clip(np.minimum(target, hi), -full, cfg.idm_accel)
    throttle, brake = pedals_from_accel(accel, v, labels)
    throttle = np.minimum(throttle, cfg.max_throttle).astype(np.float32)
    brake = np.minimum(brake, cfg.max_brake).astype(np.float32)
    applied = command_accel(throttle, brake, v, labels, dt)
    planned = np.maximum(v + applied * dt, 0.0)
    new_state = ExpertState(np.stack([applied, planned, emergency.astype(np.float64)], axis=1).astype(np.float32),
                            np.ones(len(v), np.int64))
    mode = np.full(len(v), CRUISE, np.int8)
    mode[reacted] = FOLLOW
    mode[reacted & (brake > 0)] = SLOW
    mode[emergency] = EMERGENCY
    return Decision(throttle, brake, mode, np.where(reacted, hz.index, -1),
                    np.where(reacted, gap, np.nan).astype(np.float32),
                    np.where(reacted, gap - threshold, np.nan).astype(np.float32), planned.astype(np.float32),
                    applied.astype(np.float32), hz, new_state)


# -- carla-normal ---------------------------------------------------------------------------------


def _decide_carla(obs: Observation, state: ExpertState, cfg: ExpertConfig, dt: float,
                  labels: LabelConfig) -> Decision:
    v = obs.ego_speed.astype(np.float64)
    limit = obs.speed_limit.astype(np.float64)
    hz = find_hazard(obs, cfg)
    hazard, gap, v_h = hz.index, hz.gap, hz.speed
    has = hazard >= 0
    threshold = cfg.emergency_distance(v, v_h)
    emergency = has & (gap < threshold)
    in_zone = has & (gap <= cfg.proximity(limit))
    reacted = emergency | in_zone

    cruise = cruise_speed(obs, cfg)
    with np.errstate(divide="ignore", invalid="ignore"):
        ttc = gap / np.maximum(cfg.min_closing_speed, v - v_h)
    slow = in_zone & (ttc < cfg.safety_time)
    match = in_zone & ~slow & (ttc < 2.0 * cfg.safety_time)
    target = cruise.copy()
    target[slow] = np.minimum(np.maximum(v_h[slow] - cfg.speed_decrease, 0.0), cruise[slow])
    target[match] = np.minimum(np.maximum(v_h[match], cfg.min_speed), cruise[match])
    target = target.astype(np.float32)

    # PID over the window of speed errors (float32, so that a recorded state replays exactly)
    error = (target.astype(np.float64) - v).astype(np.float32)
    errors = np.concatenate([state.values[:, 1:], error[:, None]], axis=1)
    count = np.minimum(state.count + 1, cfg.pid_window)
    window = np.arange(cfg.pid_window)[None, :] >= cfg.pid_window - count[:, None]
    e = error.astype(np.float64)
    enough = count >= 2
    de = np.where(enough, (e - errors[:, -2].astype(np.float64)) / dt, 0.0)
    ie = np.where(enough, np.where(window, errors, 0.0).astype(np.float64).sum(axis=1) * dt, 0.0)
    u = np.clip(cfg.kp * e + cfg.kd * de + cfg.ki * ie, -1.0, 1.0)
    throttle = np.minimum(np.maximum(u, 0.0), cfg.max_throttle)
    brake = np.minimum(np.maximum(-u, 0.0), cfg.max_brake)

    throttle[emergency], brake[emergency] = 0.0, cfg.max_brake
    keep = emergency[:, None]
    new_state = ExpertState(np.where(keep, state.values, errors).astype(np.float32),
                            np.where(emergency, state.count, count))
    mode = np.full(len(v), CRUISE, np.int8)
    mode[in_zone] = FOLLOW
    mode[match] = MATCH
    mode[slow] = SLOW
    mode[emergency] = EMERGENCY
    throttle, brake = throttle.astype(np.float32), brake.astype(np.float32)
    return Decision(throttle, brake, mode, np.where(reacted, hazard, -1),
                    np.where(reacted, gap, np.nan).astype(np.float32),
                    np.where(reacted, gap - threshold, np.nan).astype(np.float32),
                    np.where(emergency, np.float32(np.nan), target),
                    command_accel(throttle, brake, v, labels, dt).astype(np.float32), hz, new_state)

