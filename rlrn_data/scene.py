"""One scene builder for the collector and the closed loop (nuPlan's feature builder, with two callers).

A *scene* is one ego at one step: its real neighbours within R (the expert's hazard first, then the
nearest), their histories in the ego frame, the planned path and route command, and the BEV base that
every agent image of the scene shares. The collector (:mod:`rlrn_data.collector`) makes dataset rows of
scenes; the closed loop (:mod:`rlrn_data.loop`) makes the same model rows of the egos it drives, with
the same calls, so the same state gives the same row (``tests/rlrn_data/test_loop.py``). Here:

* :class:`SceneStep` — what every scene of one step shares (the run's objects and the expert's step);
* :func:`scene_of`, :func:`scene_partitions`, :func:`loop_scene` — which neighbours;
* :func:`agent_hist` — the agent histories;
* :func:`ghost_context` — the traffic a scene's ghosts are drawn from (rlrn_data.ghosts);
* :func:`ghost_boxes` — ghosts' current states as raster/expert boxes;
* :func:`scene_base` — the BEV base; :func:`model_row` — the model's inputs of one ego.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol, Sequence

import numpy as np

from .config import DatasetConfig
from .geometry import states_in_frame, world_to_ego, wrap_angle
from .ghosts import SceneContext
from .network import RoadNetwork
from .raster import BevRasterizer
from .sim import Simulation

if TYPE_CHECKING:
    from .egos import Drive

Partition = tuple[int, int]  # (n_normal, n_ghost)


@dataclass
class SceneStep:
    """What every scene of one step shares: the run's objects and the expert's step (:class:`Drive`)."""

    sim: Simulation
    cfg: DatasetConfig
    raster: BevRasterizer
    network: RoadNetwork
    drive: "Drive"


@dataclass
class Scene:
    """One ego at one step, built by :func:`scene_of` from the expert's step.

    ``e``: row of the ego in the drive; ``agents`` (1+K,) frame indices of the ego and its K usable
    neighbours (hazard first, then nearest); hist (1+K, h, 5); path (P + 1, 2) [m] foot point and
    waypoints in the ego frame; rel (V, 2), dist (V,) every vehicle in the ego's frame."""

    e: int
    ego: int
    ego_id: str
    pose: np.ndarray
    rel: np.ndarray
    dist: np.ndarray
    agents: np.ndarray
    hazard_id: str | None
    parts: list[Partition]
    path: np.ndarray
    command: int
    lane_id: str
    hist: np.ndarray | None = None
    static: np.ndarray | None = None
    speed: float = 0.0  # [m/s] over ground at t


def scene_partitions(open_parts: list[Partition], neighbours: int, need: dict[Partition, int]) -> list[Partition]:
    """The partitions one scene fills: one N_v, every N_g of it that still needs rows.

    Of the N_v values the scene can serve (at least N_v usable neighbours) and that still need rows, the
    one with the most rows missing (ties: the smallest). One N_v per scene spreads a split over time,
    rather than filling every N_v from the same few seconds of traffic, and keeps the N_g variants of a
    scene together (the paired comparisons need them)."""
    fits = [p for p in open_parts if p[0] <= neighbours]
    if not fits:
        return []
    missing: dict[int, int] = {}
    for k, g in fits:
        missing[k] = missing.get(k, 0) + need[(k, g)]
    best = min(missing, key=lambda k: (-missing[k], k))
    return [p for p in fits if p[0] == best]


def scene_of(step: SceneStep, e: int, ego: int, usable: np.ndarray, open_parts: list[Partition],
              need: dict[Partition, int]) -> Scene | None:
    """The scene of the drive's ego ``e`` (frame index ``ego``), or None with too few neighbours."""
    frame, drive, s = step.sim.frame, step.drive, step.cfg.sampling
    pose = frame.pose(ego)
    rel = world_to_ego(frame.pos, pose)  # (V, 2)
    dist = np.hypot(rel[:, 0], rel[:, 1])
    dist[ego] = np.inf
    cand = np.flatnonzero(usable & (dist <= s.obs_range))
    cand = cand[np.argsort(dist[cand], kind="stable")]
    k = int(drive.decision.hazard[e])
    hazard = int(drive.candidates[e][k]) if k >= 0 else -1
    if hazard >= 0 and hazard in cand:  # the expert's hazard first, then the nearest
        cand = np.concatenate([[hazard], cand[cand != hazard]])
    parts = scene_partitions(open_parts, len(cand), need)
    if not parts:
        return None
    agents = np.concatenate([[ego], cand[: max(p[0] for p in parts)]]).astype(np.int64)
    p = drive.paths[e]
    return Scene(e, ego, frame.ids[ego], pose, rel, dist, agents, frame.ids[hazard] if hazard >= 0 else None, parts,
                 drive.path_ego[e], p.command, p.lane_id)


def agent_hist(hist, slots_sel: np.ndarray, order: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """States of vehicles over the ring (oldest first), each in its own ego's frame at t.

    Shapes: slots_sel (K,), order (h,), pose (K, 3) the ego pose of each vehicle's scene -> (K, h, 5)."""
    ix = np.ix_(order, slots_sel)  # gather only the K columns of the ring
    out = states_in_frame(hist.pos[ix], hist.yaw[ix], hist.speed[ix], pose[None])  # (h, K, 5)
    return np.ascontiguousarray(out.transpose(1, 0, 2))


def scene_base(step: SceneStep, sc: Scene) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """What every agent image of a scene shares, before ghosts: route (P, 2) [m] (the paper's N: the
    expert path's first ``route_points`` waypoints), the BEV base (H, W, 3) uint8 (static crop, the
    route from the ego, the vehicles of ``raster.vehicles`` — the scene's real agents, the perceived
    object list of the paper's Fig. 1, or every real vehicle in view — and the ego on top) and the
    ego's box (5,). The collector and the closed loop both draw a scene with this."""
    cfg, frame, drive = step.cfg, step.sim.frame, step.drive
    length, width = frame.size[:, 0], frame.size[:, 1]
    route = drive.obs.path[sc.e][: cfg.sampling.route_points]
    if cfg.raster.vehicles == "agents":
        in_view = sc.agents[1:]
    else:
        view_radius = cfg.raster.size * cfg.raster.meters_per_pixel * 0.75 + cfg.raster.vehicle_length
        in_view = np.flatnonzero(sc.dist <= view_radius)
    boxes = np.column_stack([sc.rel[in_view], wrap_angle(frame.yaw[in_view] - sc.pose[2]),
                             length[in_view], width[in_view]])
    ego_box = np.array([0.0, 0.0, 0.0, length[sc.ego], width[sc.ego]])
    return route, step.raster.draw_base(sc.static, np.vstack([[0.0, 0.0], route]), boxes, ego_box), ego_box


def loop_scene(step: SceneStep, e: int, neighbours: int) -> Scene | None:
    """The scene of the drive's ego ``e`` with up to ``neighbours`` usable real neighbours within R (hazard
    first), its histories and speed filled in; a scene with fewer has them all (the closed loop's)."""
    sim = step.sim
    usable = sim.usable()
    ego = int(step.drive.egos[e])
    pose = sim.frame.pose(ego)
    dist = np.hypot(*world_to_ego(sim.frame.pos, pose).T)
    dist[ego] = np.inf
    k = min(neighbours, int((usable & (dist <= step.cfg.sampling.obs_range)).sum()))
    sc = scene_of(step, e, ego, usable, [(k, 0)], {(k, 0): 1})
    if sc is None:
        return None
    hist = sim.history
    sc.hist = agent_hist(hist, sim.current_slots[sc.agents], hist.order(), np.repeat(sc.pose[None], len(sc.agents), 0))
    sc.speed = float(sim.frame.speed[ego])
    return sc


def ghost_context(step: SceneStep, sc: Scene, neighbour_size: np.ndarray, lanes: bool = True) -> SceneContext:
    """The traffic around a scene that its ghosts are drawn from (:func:`rlrn_data.ghosts.sample_ghosts`):
    the vehicles within ``ghosts.context_range`` (and the ego), the neighbours' histories and sizes (K, 2),
    the lane points in view (``lanes``: only the ``lane`` placement needs them) and the path."""
    cfg, s, frame = step.cfg, step.cfg.sampling, step.sim.frame
    in_ctx = sc.dist <= cfg.ghosts.context_range
    in_ctx[sc.ego] = True
    lane_idx = step.network.points_within(sc.pose[:2], s.obs_range) if lanes else np.zeros(0, np.int64)
    return SceneContext(
        ego_speed=sc.speed,
        context_heading=wrap_angle(frame.yaw[in_ctx] - sc.pose[2]),
        context_speed=frame.speed[in_ctx],
        neighbour_hist=sc.hist[1:],
        neighbour_size=neighbour_size,
        lane_points=world_to_ego(step.network.lane_points[lane_idx], sc.pose).reshape(-1, 2),
        lane_heading=wrap_angle(step.network.lane_point_heading[lane_idx] - sc.pose[2]),
        path=sc.path,
    )


def ghost_boxes(now: np.ndarray, size: np.ndarray) -> np.ndarray:
    """Boxes (G, 5) x, y, theta, length, width of ghosts from their current states (G, 5) x, y, vx, vy,
    theta and sizes (G, 2): what the raster draws and the fooled expert sees."""
    return np.column_stack([now[:, :2], now[:, 4], size]) if len(now) else np.zeros((0, 5))


class GhostLike(Protocol):
    """A ghost with its history in the world frame (the closed loop's tracks): pos (h, 2), yaw (h,),
    speed (h,), size (2,)."""

    pos: np.ndarray
    yaw: np.ndarray
    speed: np.ndarray
    size: np.ndarray


def model_row(step: SceneStep, e: int, neighbours: int, ghosts: Sequence[GhostLike],
              rng: np.random.Generator) -> tuple[dict, list[str]]:
    """The model inputs of the drive's ego ``e`` now, as a dataset row holds them (ego first, then its
    neighbours and ghosts shuffled together by ``rng``), and the agents' ids: agent_hist (N, h, 5)
    float32, bev (N, H, W, 3) uint8, route (P, 2) float32, route_command, agent_is_ghost (N,)."""
    sc = loop_scene(step, e, neighbours)
    sc.static = step.raster.static(sc.pose[None])[0]
    route, base, ego_box = scene_base(step, sc)
    h = step.cfg.sampling.history_len
    g_hist = (np.stack([states_in_frame(t.pos, t.yaw, t.speed, sc.pose) for t in ghosts])
              if ghosts else np.zeros((0, h, 5)))
    if ghosts:
        base = step.raster.add_boxes(base, ghost_boxes(g_hist[:, -1], np.stack([t.size for t in ghosts])), ego_box)
    all_hist = np.concatenate([sc.hist, g_hist]).astype(np.float32)
    ids = [step.sim.frame.ids[i] for i in sc.agents] + [f"ghost{j}" for j in range(len(ghosts))]
    k = len(sc.agents)
    members = np.arange(1, len(all_hist))
    order = np.concatenate([[0], members[rng.permutation(len(members))]]).astype(np.int64)
    row = {"agent_hist": all_hist[order], "bev": step.raster.agent_images(base, all_hist[order][:, :, :2]),
           "route": route.astype(np.float32), "route_command": sc.command, "agent_is_ghost": order >= k}
    return row, [ids[i] for i in order]
