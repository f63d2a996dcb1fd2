"""What the expert (and later a learned policy in the loop) sees: one builder, two entry points.

After nuPlan's feature builders (``get_features_from_simulation`` in the loop,
``get_features_from_scenario`` offline), :class:`Observation` is made either

* **from the simulation** (:func:`observation_from_frame`): the states of every vehicle SUMO reports
  at a step, in each ego's frame — what drives the egos and labels the samples; or
* **from recorded samples** (:func:`observation_from_samples`): the agents of dataset rows, optionally
  with their ghosts — the offline re-evaluation (``action_if_ghosts_real``) and the replay check.

Both go through :func:`make_observation`, so the same vehicles give the same numbers: every array is
rounded to float32, the precision of the dataset's columns, before the expert reads it. A vehicle's
state in an ego's frame is :func:`rlrn_data.geometry.states_in_frame` (the ``agent_hist`` state), its
box adds its length and width (``agent_size``). A vehicle's acceleration is its change of speed over
the last ``expert.accel_window`` history states (:func:`speed_change`), from the states a dataset
row holds, so the two entry points agree on it too.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..config import ExpertConfig
from ..geometry import states_in_frame, wrap_angle


@dataclass(frozen=True)
class Observation:
    """E egos at one time, each in its own frame at that time (x right, y ahead), float32.

    Shapes: ego_speed (E,) [m/s] over ground; ego_size (E, 2) [m] length, width; speed_limit (E,) [m/s]
    the lowest limit ahead (``ExpertConfig.limit_lookahead``); curve_speed (E,) [m/s] the speed the
    path's curvature allows now; path (E, P, 2) [m] planned-path waypoints every
    ``sampling.route_spacing`` from the ego (the route ``N`` is the first ``route_points``);
    boxes (E, K, 5) x, y, theta, length, width of the other vehicles; velocity (E, K, 2) [m/s] their
    ground velocity in the ego frame; accel (E, K) [m/s^2] their change of speed (:func:`speed_change`;
    0 where unknown); mask (E, K) bool, False on padding.
    """

    ego_speed: np.ndarray
    ego_size: np.ndarray
    speed_limit: np.ndarray
    curve_speed: np.ndarray
    path: np.ndarray
    boxes: np.ndarray
    velocity: np.ndarray
    mask: np.ndarray
    accel: np.ndarray


def speed_change(velocity_now, velocity_then, dt: float) -> np.ndarray:
    """[m/s^2] the rate of change of speed between two velocities ``dt`` [s] apart, each first rounded to
    float32 (the dataset's precision, so that a row gives what the simulation gave).
    Shapes: (..., 2), (..., 2) -> (...) float32."""
    now = np.asarray(velocity_now, dtype=np.float32).astype(np.float64)
    then = np.asarray(velocity_then, dtype=np.float32).astype(np.float64)
    return ((np.hypot(now[..., 0], now[..., 1]) - np.hypot(then[..., 0], then[..., 1])) / dt).astype(np.float32)


def curve_speed(path: np.ndarray, spacing: float, cfg: ExpertConfig) -> np.ndarray:
    """The highest speed from which every curve of the path can be taken at ``max_lateral_accel``,
    braking at ``curve_decel`` towards it: ``min_i sqrt(a_lat / kappa_i + 2 b s_i)``.

    The curvature at waypoint i is the heading change from segment i to segment i + 2 over the
    ``2 spacing`` between them (the segment from the ego to the first waypoint is left out: during a
    lane change it points across lanes). Shapes: path (E, P, 2) [m] -> (E,) [m/s]; inf on a straight path.
    """
    p = np.asarray(path, dtype=np.float64)
    seg = np.diff(p, axis=1)  # (E, P-1, 2)
    if seg.shape[1] < 3:
        return np.full(len(p), np.inf)
    heading = np.arctan2(seg[..., 1], seg[..., 0])
    turn = np.abs(wrap_angle(heading[:, 2:] - heading[:, :-2]))  # (E, P-3)
    kappa = turn / (2.0 * spacing)
    s = spacing * (np.arange(turn.shape[1]) + 2.0)  # arc length of the middle waypoint
    with np.errstate(divide="ignore"):
        v2 = cfg.max_lateral_accel / kappa + 2.0 * cfg.curve_decel * s[None, :]
    return np.sqrt(v2.min(axis=1))


def make_observation(ego_speed, ego_size, speed_limit, path, boxes, velocity, mask, spacing: float,
                     cfg: ExpertConfig, accel=None) -> Observation:
    """The one constructor: rounds everything to float32 and derives the curve speed from the path.

    Shapes as in :class:`Observation` (anything array-like); ``accel`` None: zeros."""
    f32 = lambda a: np.ascontiguousarray(a, dtype=np.float32)  # noqa: E731
    path32 = f32(path)
    mask = np.ascontiguousarray(mask, dtype=bool)
    accel = np.zeros(mask.shape, np.float32) if accel is None else f32(accel)
    return Observation(f32(ego_speed), f32(ego_size), f32(speed_limit),
                       curve_speed(path32, spacing, cfg).astype(np.float32), path32, f32(boxes), f32(velocity),
                       mask, np.where(mask, accel, np.float32(0.0)))


@dataclass(frozen=True)
class Past:
    """Every vehicle of a :class:`Frame`, ``dt`` seconds earlier (from the recorded history), for the
    vehicles' accelerations. Shapes: pos (V, 2) [m], yaw (V,) [rad], speed (V,) [m/s], valid (V,) bool
    (False: not recorded then)."""

    pos: np.ndarray
    yaw: np.ndarray
    speed: np.ndarray
    valid: np.ndarray
    dt: float


@dataclass(frozen=True)
class Frame:
    """Every vehicle SUMO reports at one step, world frame. Shapes: pos (V, 2) [m] centres,
    yaw (V,) [rad], speed (V,) [m/s] over ground, size (V, 2) [m] length, width."""

    ids: Sequence[str]
    pos: np.ndarray
    yaw: np.ndarray
    speed: np.ndarray
    size: np.ndarray

    def pose(self, i: int) -> np.ndarray:
        """Vehicle ``i``'s world pose (3,): x, y [m], yaw [rad] (the frame of its scenes)."""
        return np.array([self.pos[i, 0], self.pos[i, 1], self.yaw[i]])


def nearby(frame: Frame, egos: np.ndarray, ahead: np.ndarray, behind: float) -> list[np.ndarray]:
    """Indices of the other vehicles each ego sees: within ``ahead[e]`` metres of it, and no further
    than ``behind`` metres back along its heading (a vehicle behind can never be a hazard; the few
    metres let a car cutting in alongside count). Nearest first.

    Shapes: egos (E,) indices into the frame, ahead (E,) [m] -> E arrays of indices."""
    dx = frame.pos[None, :, 0] - frame.pos[egos, None, 0]  # (E, V)
    dy = frame.pos[None, :, 1] - frame.pos[egos, None, 1]
    d = np.hypot(dx, dy)
    along = dx * np.cos(frame.yaw[egos])[:, None] + dy * np.sin(frame.yaw[egos])[:, None]
    d[np.arange(len(egos)), egos] = np.inf
    keep = (d <= np.asarray(ahead)[:, None]) & (along >= -behind)
    out = []
    for e in range(len(egos)):
        idx = np.flatnonzero(keep[e])
        out.append(idx[np.argsort(d[e, idx], kind="stable")])
    return out


def observation_from_frame(frame: Frame, egos: np.ndarray, path: np.ndarray, speed_limit: np.ndarray,
                           candidates: Sequence[np.ndarray], spacing: float, cfg: ExpertConfig,
                           past: Past | None = None) -> Observation:
    """The closed-loop entry point: egos ``egos`` (E,) of ``frame`` with their planned paths
    (E, P, 2) [m, ego frame] and limits (E,) [m/s], seeing the vehicles ``candidates[e]`` (indices
    into the frame, e.g. from :func:`nearby`); ``past`` gives their accelerations (None: zeros). Every
    state is taken into the ego frame exactly as a dataset row's ``agent_hist`` is."""
    e_count = len(egos)
    k_max = max((len(c) for c in candidates), default=0)
    boxes = np.zeros((e_count, k_max, 5))
    velocity = np.zeros((e_count, k_max, 2))
    accel = np.zeros((e_count, k_max), np.float32)
    mask = np.zeros((e_count, k_max), bool)
    poses = np.column_stack([frame.pos[egos], frame.yaw[egos]])
    if k_max:
        sel = np.zeros((e_count, k_max), np.int64)
        for e, c in enumerate(candidates):
            sel[e, : len(c)] = c
            mask[e, : len(c)] = True
        state = states_in_frame(frame.pos[sel], frame.yaw[sel], frame.speed[sel], poses[:, None, :])
        boxes[..., :2] = state[..., :2]
        boxes[..., 2] = state[..., 4]
        boxes[..., 3:] = frame.size[sel]
        velocity = state[..., 2:4]
        if past is not None:
            then = states_in_frame(past.pos[sel], past.yaw[sel], past.speed[sel], poses[:, None, :])
            accel = np.where(past.valid[sel], speed_change(velocity, then[..., 2:4], past.dt), np.float32(0.0))
    return make_observation(frame.speed[egos], frame.size[egos], speed_limit, path, boxes, velocity, mask,
                            spacing, cfg, accel)


def observation_from_samples(ego_speed: np.ndarray, speed_limit: np.ndarray, expert_path: np.ndarray,
                             agent_hist: np.ndarray, agent_size: np.ndarray, use: np.ndarray, spacing: float,
                             cfg: ExpertConfig, history_interval: float) -> Observation:
    """The offline entry point: dataset rows. Agent 0 is the ego; ``use`` picks which of the other
    agents the expert sees (e.g. ``~agent_is_ghost`` for the real expert, all for the fooled one).

    Shapes: ego_speed (E,), speed_limit (E,), expert_path (E, P, 2), agent_hist (E, N, h, 5) the agents'
    histories (``agent_hist``; the accelerations come from their last ``cfg.accel_window`` + 1 states,
    ``history_interval`` [s] apart), agent_size (E, N, 2), use (E, N) bool -> vehicles K = N - 1 (the
    agents 1..N-1 in their order; unused ones masked)."""
    agent_hist = np.asarray(agent_hist)
    now = agent_hist[:, 1:, -1]
    w = cfg.accel_window
    accel = speed_change(now[..., 2:4], agent_hist[:, 1:, -1 - w, 2:4], w * history_interval)
    boxes = np.concatenate([now[..., :2], now[..., 4:5], agent_size[:, 1:]], axis=-1)
    return make_observation(ego_speed, agent_size[:, 0], speed_limit, expert_path, boxes, now[..., 2:4],
                            use[:, 1:], spacing, cfg, accel)


def with_ghosts(obs: Observation, e: int, boxes: np.ndarray, velocity: np.ndarray, accel: np.ndarray,
                counts: Sequence[int], spacing: float, cfg: ExpertConfig) -> Observation:
    """Ego ``e`` of ``obs`` again, once per entry of ``counts``, with its first ``counts[j]`` ghosts taken for
    real vehicles: the fooled expert's observation (the collector's counterfactual, with counts 1..G, and
    the closed loop's fooled expert, with every ghost in range).

    Same real vehicles (every one it saw) and ego; the ghosts are appended after the real vehicles, so a
    hazard index >= the real count is a ghost. Shapes: boxes (G, 5) x, y, theta, length, width in the
    ego frame; velocity (G, 2); accel (G,) -> an Observation of len(counts) rows."""
    real = obs.mask[e]
    k_real, width = int(real.sum()), int(real.sum()) + (max(counts) if len(counts) else 0)
    rows = len(counts)
    b = np.zeros((rows, width, 5))
    v = np.zeros((rows, width, 2))
    a = np.zeros((rows, width), np.float32)
    m = np.zeros((rows, width), bool)
    b[:, :k_real], v[:, :k_real], a[:, :k_real], m[:, :k_real] = (obs.boxes[e, real], obs.velocity[e, real],
                                                                  obs.accel[e, real], True)
    for j, g in enumerate(counts):
        b[j, k_real: k_real + g], v[j, k_real: k_real + g] = boxes[:g], velocity[:g]
        a[j, k_real: k_real + g], m[j, k_real: k_real + g] = accel[:g], True
    rep = lambda x: np.repeat(x[e: e + 1], rows, axis=0)  # noqa: E731
    return make_observation(rep(obs.ego_speed), rep(obs.ego_size), rep(obs.speed_limit), rep(obs.path), b, v, m,
                            spacing, cfg, a)
