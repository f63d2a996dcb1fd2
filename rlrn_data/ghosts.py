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
  It is integrated with **the simulator's own update**, not the exact kinematics: SUMO's default
  (Euler) step moves a vehicle by its *new* speed times the step, so over one history interval of
  two 0.1 s steps a real car's mean speed is v_new - dv/4, where exact kinematics give v_new - dv/2.
  Integrated exactly (content versions up to 7), every accelerating phantom was told from a real car
  by that difference alone (measured on a DAgger round's rows: the ratio was 0.249 for every real
  car and displaced ghost, 0.500 for every phantom): a tell of the generator, not of ghosts.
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
from .geometry import circular_mean, path_heading_at, wrap_angle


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


_GRID_CACHE: dict[tuple[int, float, int], tuple[np.ndarray, np.ndarray]] = {}


def _grid(h: int, dt: float, substeps: int) -> tuple[np.ndarray, np.ndarray]:
    """Fine time grid before t (1, T) and the indices of the h recorded states on it, oldest first."""
    key = (h, dt, substeps)
    hit = _GRID_CACHE.get(key)
    if hit is None:
        tau = np.linspace(0.0, (h - 1) * dt, (h - 1) * substeps + 1)[None, :]
        hit = (tau, np.arange(h)[::-1] * substeps)
        _GRID_CACHE[key] = hit
    return hit


def phantom_history(pos: np.ndarray, theta: np.ndarray, speed: np.ndarray, accel: np.ndarray,
                    yaw_rate: np.ndarray, h: int, dt: float, substeps: int) -> np.ndarray:
    """Integrate constant-acceleration, constant-yaw-rate motions backwards from their current states.

    ``substeps`` is the number of simulator steps per history interval ``dt`` (``dt / sim.step_length``):
    the motion is integrated on that grid with the simulator's update (the position moves by the
    *newer* state's velocity times the step, SUMO's Euler default), so a phantom's positions relate
    to its speeds exactly as a real vehicle's do (see the module docstring).

    Shapes: pos (G, 2), theta/speed/accel/yaw_rate (G,) -> (G, h, 5) states (x, y, vx, vy, theta),
    oldest first, the last equal to the current state. Speed is kept >= 0 along the way (a car does
    not drive backwards). A single ghost may be given with pos (2,) and scalars -> (h, 5)."""
    if substeps < 1:
        raise ValueError(f"substeps = {substeps}: at least one simulator step per history interval")
    single = np.ndim(pos) == 1
    pos = np.atleast_2d(pos)
    theta, speed, accel, yaw_rate = (np.atleast_1d(np.asarray(a, dtype=np.float64))[:, None]
                                     for a in (theta, speed, accel, yaw_rate))
    tau, k = _grid(h, dt, substeps)
    th = theta - yaw_rate * tau  # (G, T), tau = time before t
    v = np.maximum(speed - accel * tau, 0.0)
    vel = np.empty((*th.shape, 2))
    vel[..., 0] = -v * np.sin(th)  # heading_dir, inlined
    vel[..., 1] = v * np.cos(th)
    # forward, p(t - tau_j) = p(t - tau_{j+1}) + vel(t - tau_j) * step: backwards, a cumulative sum of
    # the newer state's velocity of every step
    disp = np.zeros_like(vel)
    np.cumsum((dt / substeps) * vel[:, :-1], axis=1, out=disp[:, 1:])
    out = np.empty((len(pos), h, 5))
    out[..., :2] = pos[:, None, :] - disp[:, k]
    out[..., 2:4] = vel[:, k]
    out[..., 4] = wrap_angle(th[:, k])
    return out[0] if single else out


def draw_mix(n: int, cfg: GhostConfig, rng: np.random.Generator) -> tuple[list[str], list[str]]:
    """The kind and placement of each of ``n`` ghosts, drawn from the configured mixes."""
    kinds, places = [], []
    for _ in range(n):
        kinds.append(_choice(rng, cfg.kinds))
        places.append(_choice(rng, cfg.placements))
    return kinds, places


def sample_ghosts(n: int, ctx: SceneContext, cfg: GhostConfig, obs_range: float, h: int, dt: float,
                  default_size: tuple[float, float], rng: np.random.Generator,
                  mix: tuple[list[str], list[str]] | None = None, *, substeps: int) -> Ghosts:
    """Draw ``n`` ghosts for one scene. Shapes: see :class:`SceneContext` -> :class:`Ghosts`.

    ``dt`` [s] is the history interval, ``substeps`` the simulator steps in it (:func:`phantom_history`).

    ``mix`` (from :func:`draw_mix`) lets the caller look at the placements first, e.g. to skip
    finding lane points when no ghost is placed on a lane."""
    mean_speed = float(ctx.context_speed.mean()) if len(ctx.context_speed) else ctx.ego_speed
    mean_heading = circular_mean(ctx.context_heading)
    r_min = min(cfg.min_distance, 0.9 * obs_range)
    if n == 0:
        return Ghosts(np.zeros((0, h, 5)), np.zeros((0, 2)), (), ())
    kinds, places = mix if mix is not None else draw_mix(n, cfg, rng)
    kinds, places = list(kinds), list(places)
    lane_ok = np.zeros(0, np.int64)
    if "lane" in places and len(ctx.lane_points):
        d = np.hypot(ctx.lane_points[:, 0], ctx.lane_points[:, 1])
        lane_ok = np.flatnonzero((d >= r_min) & (d <= obs_range))
    for i in range(n):  # fall back where a mode has nothing to work with
        if kinds[i] == "displaced" and len(ctx.neighbour_hist) == 0:
            kinds[i] = "phantom"
        if (places[i] == "lane" and len(lane_ok) == 0) or (places[i] == "ahead" and len(ctx.path) < 2):
            places[i] = "uniform"
    where = {p: np.array([i for i in range(n) if places[i] == p], np.int64) for p in ("uniform", "lane", "ahead")}
    pos = np.zeros((n, 2))
    theta = np.zeros(n)
    speed = np.maximum(rng.normal(mean_speed, cfg.speed_sigma, n), 0.0)
    u = where["uniform"]
    if len(u):
        r = np.sqrt(rng.uniform(r_min ** 2, obs_range ** 2, len(u)))
        phi = rng.uniform(0.0, 2 * np.pi, len(u))
        pos[u] = np.stack([r * np.cos(phi), r * np.sin(phi)], 1)
        theta[u] = rng.normal(mean_heading, np.deg2rad(cfg.heading_sigma), len(u))
    ln = where["lane"]
    if len(ln):
        j = lane_ok[rng.integers(len(lane_ok), size=len(ln))]
        pos[ln] = ctx.lane_points[j]
        theta[ln] = ctx.lane_heading[j] + rng.normal(0.0, np.deg2rad(cfg.lane_heading_sigma), len(ln))
    a = where["ahead"]
    if len(a):
        brake_dist = ctx.ego_speed ** 2 / (2.0 * cfg.ahead_decel)
        s_hi = float(np.clip(brake_dist, r_min + 1.0, obs_range))
        pts, yaw = path_heading_at(ctx.path, rng.uniform(r_min, s_hi, len(a)))
        pos[a] = pts
        # path yaw is in the ego frame's math convention (CCW from +x); heading is CCW from +y
        theta[a] = yaw - np.pi / 2 + rng.normal(0.0, np.deg2rad(cfg.lane_heading_sigma), len(a))
    theta = wrap_angle(theta)
    accel = rng.normal(0.0, cfg.accel_sigma, n)
    yaw_rate = rng.normal(0.0, cfg.yaw_rate_sigma, n)
    hist = phantom_history(pos, theta, speed, accel, yaw_rate, h, dt, substeps)
    size = np.empty((n, 2))
    size[:] = default_size
    for i in (i for i, k in enumerate(kinds) if k == "displaced"):
        j = int(rng.integers(len(ctx.neighbour_hist)))
        hist[i] = ctx.neighbour_hist[j]
        hist[i, :, :2] += pos[i] - hist[i, -1, :2]
        size[i] = ctx.neighbour_size[j]
    return Ghosts(hist, size, tuple(kinds), tuple(places))
