"""Ghost vehicles: false-positive detections injected around the ego (paper Section V-A).

The paper: "ghost vehicles are randomly generated around the ego-vehicle. The initial speed and
heading of ghost vehicles are generated according to a Gaussian distribution in which the mean value
is defined as the average speed and orientation of all vehicles at each moment." Here:

* **averages** — over the *real* vehicles (ego included) within ``ghosts.context_range`` of the ego
  at time t; the heading average is the circular mean of headings relative to the ego. On a loop a
  global average heading is meaningless, so the local one is used.
* **current state** — speed ~ N(mean speed, ``speed_sigma``) clipped at 0; heading
  ~ N(mean heading, ``heading_sigma``) for ``uniform`` placement, or the lane's direction
  ~ N(lane heading, ``lane_heading_sigma``) for ``lane`` and ``ahead``.
* **history** — a ``phantom`` gets a full h-state history of its *own* kinematics: a constant
  acceleration ~ N(0, ``accel_sigma``) and a constant yaw rate ~ N(0, ``yaw_rate_sigma``),
  integrated backwards from its current state. It is blind to traffic and road: physically smooth,
  but it does not follow lanes or react to neighbours — that is what a model can learn.
  A ``displaced`` ghost is a copy of a real neighbour's whole history, translated so that its
  current position is the sampled (wrong) one; headings and speeds are the source's.
* **placement** — ``uniform``: uniform over the annulus ``min_distance <= r <= R`` around the ego
  (the paper); ``lane``: uniform over lane centre-line points within that annulus, heading along
  the lane (harder to tell apart); ``ahead``: on the ego's planned path at an arc length uniform in
  [``min_distance``, braking distance v^2 / (2 ``ahead_decel``)] (capped to R): the
  phantom-braking case. Without lane points (or path) in range a ghost falls back to ``uniform``
  and its row records the placement actually used.

All quantities are in the ego frame at t (x right, y ahead, theta CCW from ahead).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import GhostConfig
from .geometry import wrap_angle
from .sim import circular_mean, path_heading_at


@dataclass(frozen=True)
class SceneContext:
    """What ghost sampling may look at, all in the ego frame at t.

    Shapes: context_heading (V,) [rad], context_speed (V,) [m/s] of real vehicles within
    context_range (ego included); neighbour_hist (K, h, 5) real neighbours within R;
    neighbour_size (K, 2) [m]; lane_points (M, 2) [m] and lane_heading (M,) [rad] within R;
    path (P, 2) [m] the ego's planned path (may be empty).
    """

    ego_speed: float
    context_heading: np.ndarray
    context_speed: np.ndarray
    neighbour_hist: np.ndarray
    neighbour_size: np.ndarray
    lane_points: np.ndarray
    lane_heading: np.ndarray
    path: np.ndarray


@dataclass(frozen=True)
class Ghosts:
    """Shapes: hist (G, h, 5), size (G, 2); kind, placement: G strings each."""

    hist: np.ndarray
    size: np.ndarray
    kind: tuple[str, ...]
    placement: tuple[str, ...]


def heading_dir(theta: np.ndarray) -> np.ndarray:
    """Unit direction (..., 2) in the ego frame of a relative heading theta (CCW from ahead)."""
    return np.stack([-np.sin(theta), np.cos(theta)], axis=-1)


def _choice(rng: np.random.Generator, mix: tuple[tuple[str, float], ...]) -> str:
    """One name of a (name, weight) mix; a single uniform draw."""
    total = sum(float(w) for _, w in mix)
    u = rng.random() * total
    acc = 0.0
    for name, w in mix:
        acc += float(w)
        if u < acc:
            return name
    return mix[-1][0]


def phantom_history(pos: np.ndarray, theta: float, speed: float, accel: float, yaw_rate: float,
                    h: int, dt: float, substeps: int = 8) -> np.ndarray:
    """Integrate a constant-acceleration, constant-yaw-rate motion backwards from its current state.

    Shapes: pos (2,) -> (h, 5) states (x, y, vx, vy, theta), oldest first, the last equal to the
    current state. Speed is kept >= 0 along the way (a car does not drive backwards)."""
    n = (h - 1) * substeps
    tau = np.linspace(0.0, (h - 1) * dt, n + 1)  # time before t
    th = theta - yaw_rate * tau
    v = np.maximum(speed - accel * tau, 0.0)
    vel = v[:, None] * heading_dir(th)
    # p(t - tau) = p(t) - integral_0^tau vel; trapezoid on the fine grid
    step = np.diff(tau)[:, None] * 0.5 * (vel[1:] + vel[:-1])
    disp = np.concatenate([np.zeros((1, 2)), np.cumsum(step, axis=0)])
    p = pos[None, :] - disp
    k = np.arange(h)[::-1] * substeps  # oldest first
    out = np.concatenate([p[k], vel[k], wrap_angle(th[k])[:, None]], axis=1)
    return out


def sample_ghosts(n: int, ctx: SceneContext, cfg: GhostConfig, obs_range: float, h: int, dt: float,
                  default_size: tuple[float, float], rng: np.random.Generator) -> Ghosts:
    """Draw ``n`` ghosts for one scene. Shapes: see :class:`SceneContext` -> :class:`Ghosts`."""
    mean_speed = float(ctx.context_speed.mean()) if len(ctx.context_speed) else ctx.ego_speed
    mean_heading = circular_mean(ctx.context_heading)
    r_min = min(cfg.min_distance, 0.9 * obs_range)
    hists, sizes, kinds, places = [], [], [], []
    lane_ok = None
    if len(ctx.lane_points):
        d = np.linalg.norm(ctx.lane_points, axis=1)
        lane_ok = np.flatnonzero((d >= r_min) & (d <= obs_range))
    for _ in range(n):
        kind = _choice(rng, cfg.kinds)
        place = _choice(rng, cfg.placements)
        if kind == "displaced" and len(ctx.neighbour_hist) == 0:
            kind = "phantom"
        if place == "lane" and (lane_ok is None or len(lane_ok) == 0):
            place = "uniform"
        if place == "ahead" and len(ctx.path) < 2:
            place = "uniform"
        speed = max(float(rng.normal(mean_speed, cfg.speed_sigma)), 0.0)
        if place == "uniform":
            r = np.sqrt(rng.uniform(r_min ** 2, obs_range ** 2))
            phi = rng.uniform(0.0, 2 * np.pi)
            pos = np.array([r * np.cos(phi), r * np.sin(phi)])
            theta = float(rng.normal(mean_heading, np.deg2rad(cfg.heading_sigma)))
        elif place == "lane":
            j = int(lane_ok[rng.integers(len(lane_ok))])
            pos = ctx.lane_points[j].copy()
            theta = float(ctx.lane_heading[j] + rng.normal(0.0, np.deg2rad(cfg.lane_heading_sigma)))
        else:  # ahead
            brake_dist = ctx.ego_speed ** 2 / (2.0 * cfg.ahead_decel)
            s_hi = float(np.clip(brake_dist, r_min + 1.0, obs_range))
            s = rng.uniform(r_min, s_hi)
            pts, yaw = path_heading_at(ctx.path, np.array([s]))
            pos = pts[0]
            # path yaw is in the ego frame's math convention (CCW from +x); heading CCW from +y
            theta = float(yaw[0] - np.pi / 2 + rng.normal(0.0, np.deg2rad(cfg.lane_heading_sigma)))
        theta = float(wrap_angle(theta))
        if kind == "phantom":
            a = float(rng.normal(0.0, cfg.accel_sigma))
            w = float(rng.normal(0.0, cfg.yaw_rate_sigma))
            hist = phantom_history(pos, theta, speed, a, w, h, dt)
            size = np.asarray(default_size, dtype=np.float64)
        else:
            j = int(rng.integers(len(ctx.neighbour_hist)))
            hist = ctx.neighbour_hist[j].astype(np.float64).copy()
            hist[:, :2] += pos - hist[-1, :2]
            size = ctx.neighbour_size[j].astype(np.float64)
        hists.append(hist)
        sizes.append(size)
        kinds.append(kind)
        places.append(place)
    if n == 0:
        return Ghosts(np.zeros((0, h, 5)), np.zeros((0, 2)), (), ())
    return Ghosts(np.stack(hists), np.stack(sizes), tuple(kinds), tuple(places))
