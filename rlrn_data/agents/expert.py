"""The rule-based expert that drives the egos: ``decide(observation, state, cfg, dt) -> Decision``.

A pure function over plain arrays (no libsumo): the collector runs it on the real vehicles that
SUMO reports, and again, offline, on the real vehicles plus a sample's ghosts (the *fooled* expert
of ``action_if_ghosts_real``). Both see an :class:`~rlrn_data.agents.observation.Observation` from
the one observation builder, so the two calls differ only in the vehicles they are given.

The rules are those of CARLA's ``BehaviorAgent`` with its "normal" behaviour (PythonAPI/carla/
agents/navigation: ``behavior_agent.py`` decides a target speed from the vehicle ahead,
``controller.py`` turns it into pedals), in SI units; every constant is a field of
:class:`~rlrn_data.config.ExpertConfig`:

1. **Hazard** — the nearest other vehicle whose box overlaps the ego's *corridor* (the planned path,
   ``ego width / 2 + corridor_margin`` to each side) ahead of the ego, within the look-ahead
   (the hazard zone ``max(min_proximity, proximity_time x speed limit)``, or the stopping distance
   if longer). Its *gap* is the bumper-to-bumper distance along the path, its speed the component of
   its velocity along the path. CARLA's zone is ``max(10 m, limit [km/h] / 3)``; the stopping-distance
   extension keeps a 120 km/h ego from running into a stopped car it saw too late.
2. **Emergency stop** — if ``gap < braking_distance + braking_time v + max(v - v_h, 0)^2 /
   (2 emergency_decel)``: throttle 0, brake ``max_brake`` (CARLA: ``gap < braking_distance``, at town
   speeds; the extra terms scale it to a highway and to a fast approach).
3. **Car following** (a hazard inside the hazard zone) — ``ttc = gap / max(min_closing_speed, v - v_h)``;
   ``ttc < safety_time``: target ``v_h - speed_decrease`` (slow down below it); ``ttc < 2 safety_time``:
   target ``max(min_speed, v_h)`` (match it); otherwise cruise. Every target is capped by the cruise speed.
4. **Cruise** — ``min(max_speed, speed limit - speed_lim_dist, curve speed)``; the curve speed is the
   observation's (``sqrt(max_lateral_accel / curvature)`` along the path, reachable at ``curve_decel``).
5. **Longitudinal PID** (CARLA's ``PIDLongitudinalController``) — ``u = kp e + kd de/dt + ki sum(e) dt``
   over the last ``pid_window`` speed errors ``e = target - v``, clipped to [-1, 1];
   ``u >= 0`` is throttle ``min(u, max_throttle)``, else brake ``min(-u, max_brake)``: never both.
   The error window is the expert's only state. It is carried per ego, recorded in every sample
   (``pid_errors``, ``pid_count``) and given back unchanged to the offline re-evaluation, so the
   fooled expert starts from the same state. An emergency stop leaves it untouched (CARLA's
   ``emergency_stop`` bypasses the PID).

Steering is not decided here: SUMO keeps the lane and changes lanes (LC2013), and the steer label is
the bicycle-model steer of the realised yaw rate (``rlrn_data.labels``).

Everything is batched over E egos (the vehicles of ego ``e`` are row ``e`` of the padded
observation), so one call decides every ego of a SUMO step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config import ExpertConfig
from ..geometry import project_on_paths
from .observation import Observation

# what the expert did, per ego (the ``expert_mode`` column)
CRUISE, FOLLOW, MATCH, SLOW, EMERGENCY = 0, 1, 2, 3, 4
MODES = ("cruise", "follow", "match", "slow", "emergency")  # follow = hazard in the zone, TTC >= 2T


@dataclass(frozen=True)
class PidState:
    """The speed errors of the last ``pid_window`` steps, newest last. Shapes: errors (E, W) float32
    [m/s] (only the last ``count`` entries are used), count (E,) int64 in [0, W]."""

    errors: np.ndarray
    count: np.ndarray

    @classmethod
    def fresh(cls, n: int, window: int) -> "PidState":
        return cls(np.zeros((n, window), np.float32), np.zeros(n, np.int64))

    def take(self, index) -> "PidState":
        return PidState(self.errors[index], self.count[index])


@dataclass(frozen=True)
class Decision:
    """The command of E egos and why. Shapes: (E,) each.

    throttle, brake float32 in [0, 1] (never both > 0); mode int8 (see ``MODES``); hazard int64 index
    into the observation's vehicles, -1 when the expert reacted to none; gap float32 [m] bumper gap to
    that vehicle (NaN when none); target float32 [m/s] the PID's target speed (NaN in an emergency);
    state the PID state after this step.
    """

    throttle: np.ndarray
    brake: np.ndarray
    mode: np.ndarray
    hazard: np.ndarray
    gap: np.ndarray
    target: np.ndarray
    state: PidState


def find_hazard(obs: Observation, cfg: ExpertConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The nearest vehicle in each ego's corridor within its look-ahead.

    Shapes -> index (E,) int64 into the vehicles (-1: none), gap (E,) [m] (inf: none), speed (E,)
    [m/s] of that vehicle along the path (0: none).
    """
    e_count, k_count = obs.mask.shape
    index = np.full(e_count, -1, np.int64)
    gap = np.full(e_count, np.inf)
    speed = np.zeros(e_count)
    if k_count == 0 or e_count == 0:
        return index, gap, speed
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
    return index, gap, speed


def decide(obs: Observation, state: PidState, cfg: ExpertConfig, dt: float) -> Decision:
    """The expert's command for each ego of ``obs`` (see the module docstring for the rules).

    ``dt`` [s] is the control period (the SUMO step): it scales the PID's integral and derivative.
    Shapes: obs with E egos, state with E rows -> Decision of E rows.
    """
    v = obs.ego_speed.astype(np.float64)
    limit = obs.speed_limit.astype(np.float64)
    hazard, gap, v_h = find_hazard(obs, cfg)
    has = hazard >= 0
    emergency = has & (gap < cfg.emergency_distance(v, v_h))
    in_zone = has & (gap <= cfg.proximity(limit))
    reacted = emergency | in_zone

    cruise = np.maximum(np.minimum(np.minimum(cfg.max_speed, limit - cfg.speed_lim_dist),
                                   obs.curve_speed.astype(np.float64)), 0.0)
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
    errors = np.concatenate([state.errors[:, 1:], error[:, None]], axis=1)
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
    new_state = PidState(np.where(keep, state.errors, errors).astype(np.float32),
                         np.where(emergency, state.count, count))
    mode = np.full(len(v), CRUISE, np.int8)
    mode[in_zone] = FOLLOW
    mode[match] = MATCH
    mode[slow] = SLOW
    mode[emergency] = EMERGENCY
    target = np.where(emergency, np.float32(np.nan), target)
    return Decision(throttle.astype(np.float32), brake.astype(np.float32), mode, np.where(reacted, hazard, -1),
                    np.where(reacted, gap, np.nan).astype(np.float32), target, new_state)
