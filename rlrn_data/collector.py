"""The collector: one SUMO run (a *job*: one split, one seed) -> samples for its partitions.

Per job: start SUMO with the seed, warm up ``sim.warmup`` seconds and until no vehicle waits for
insertion, then every
``sampling.sample_interval`` make a *scene* for each ego (vehicles of ``sim.ego_vtypes``, sorted by
id) that has a full history, is on a normal lane and was never in a collision or teleport. A scene
is the ego's state at t, its real neighbours within R sorted by distance (each with a full history
and no incident inside the history window), its planned path, its expert action, and up to
``max(n_ghost)`` ghosts drawn once per scene. For every (n_normal, n_ghost) partition of the split
that still needs rows and for which the scene has at least n_normal neighbours, one sample is made:
the ego, the n_normal nearest neighbours and the first n_ghost ghosts, neighbours and ghosts
shuffled together (a model must never learn "ghost = last index"). So the N_g variants of a scene
share ``scene_id``, the normal neighbours and the label; variant g+1 adds one ghost to variant g.

The BEV of a scene is drawn once (static crop + route + every real vehicle in view + the ego); each
ghost variant adds its ghosts' boxes; each agent image adds one red trajectory. Geometry is batched
across all egos of a step.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .config import DatasetConfig
from .errors import ScenarioError
from .geometry import wrap_angle, world_to_ego
from .ghosts import Ghosts, SceneContext, draw_mix, heading_dir, sample_ghosts
from .labels import expert_action
from .network import RoadNetwork
from .raster import BevRasterizer
from .scenario import resolve_scenario
from .schema import columns
from .sim import Simulation, resample_path

Partition = tuple[int, int]  # (n_normal, n_ghost)


@dataclass(frozen=True)
class Job:
    """One SUMO run: a split, a seed and how many rows each partition needs from it."""

    split: str
    seed: int
    quotas: tuple[tuple[Partition, int], ...]

    @property
    def name(self) -> str:
        return f"{self.split}-s{self.seed:06d}"

    @property
    def total(self) -> int:
        return sum(q for _, q in self.quotas)


def plan_jobs(cfg: DatasetConfig) -> list[Job]:
    """Jobs of every split; a partition's rows are spread evenly over the split's seeds."""
    jobs = []
    for split in cfg.splits:
        n = len(split.seeds)
        for j, seed in enumerate(split.seeds):
            quotas = []
            for part in split.partitions:
                total = split.samples_per_partition
                quotas.append((part, total // n + (1 if j < total % n else 0)))
            jobs.append(Job(split.name, seed, tuple(q for q in quotas if q[1] > 0)))
    return jobs


@dataclass
class JobStats:
    steps: int = 0
    scenes: int = 0
    samples: int = 0
    collisions: int = 0
    teleports: int = 0
    incident_vehicles: int = 0
    sim_time: float = 0.0
    wall_time: float = 0.0
    skipped_few_neighbours: int = 0
    placements: dict[str, int] = field(default_factory=dict)
    kinds: dict[str, int] = field(default_factory=dict)


Rows = dict[str, list]
SinkFn = Callable[[Partition, Rows], None]


def run_job(job: Job, cfg: DatasetConfig, sink: SinkFn, progress: Callable[[int], None] | None = None) -> JobStats:
    """Simulate one job and hand each partition's rows to ``sink`` (in chunks of shard_rows)."""
    t_wall = time.perf_counter()
    scenario = resolve_scenario(cfg.sim.scenario)
    network = RoadNetwork.from_file(scenario.net_file)
    raster = BevRasterizer(network, cfg.raster)
    rng = np.random.default_rng(job.seed)
    need = {p: q for p, q in job.quotas}
    buffers: dict[Partition, Rows] = {p: _empty_rows() for p in need}
    stats = JobStats()
    s = cfg.sampling
    h, hs, ss = s.history_len, cfg.history_stride, cfg.sample_stride
    dt_hist = s.history_interval
    warm_steps = int(round(cfg.sim.warmup / cfg.sim.step_length))
    max_steps = int(round(cfg.sim.max_sim_time / cfg.sim.step_length))
    # recording starts early enough to have a full history at the first sample
    first_record = max(0, warm_steps - (h - 1) * hs - hs)
    ego_types = set(cfg.sim.ego_vtypes)

    with Simulation(scenario, cfg, job.seed) as sim:
        step = 0
        checked = False
        settled = False
        while any(v > 0 for v in need.values()):
            if step >= max_steps:
                short = ", ".join(f"n_normal={k} n_ghost={g}: {v} missing" for (k, g), v in sorted(need.items()) if v > 0)
                raise ScenarioError(
                    f"job {job.name}: quota not met after sim.max_sim_time = {cfg.sim.max_sim_time:g} s ({short}); "
                    f"the scenario has too few egos with enough neighbours within R = {s.obs_range:g} m — "
                    f"raise sim.max_sim_time or sampling.obs_range, or ask for fewer samples")
            step += 1
            record = step >= first_record and step % hs == 0
            sim.step(record)
            if step < warm_steps or step % ss != 0 or sim.record_index < h - 1:
                continue
            if not settled:  # warm-up lasts at least sim.warmup and until every vehicle is inserted
                settled = not sim.ls.simulation.getPendingVehicles()
                if not settled:
                    continue
            if not checked:
                _check_usable(sim, ego_types, scenario.sumocfg)
                checked = True
            n_new = _sample_step(sim, job, cfg, raster, network, rng, need, buffers, stats,
                                 ego_types, h, dt_hist)
            for part, rows in buffers.items():
                if len(rows["sample_id"]) >= cfg.shard_rows:
                    sink(part, rows)
                    buffers[part] = _empty_rows()
            if progress is not None and n_new:
                progress(n_new)
        for part, rows in buffers.items():
            if rows["sample_id"]:
                sink(part, rows)
        stats.steps = step
        stats.sim_time = sim.time
        stats.collisions = sim.collisions
        stats.teleports = sim.teleports
        stats.incident_vehicles = len(sim.incident_vehicles)
    stats.wall_time = time.perf_counter() - t_wall
    return stats


def _check_usable(sim: Simulation, ego_types: set[str], sumocfg) -> None:
    ids = sim.current_ids
    if not ids:
        raise ScenarioError(f"{sumocfg}: no vehicles are driving after warm-up; the scenario has no usable vehicles")
    if not any(sim.vtype(v) in ego_types for v in ids):
        seen = sorted({sim.vtype(v) for v in ids})
        raise ScenarioError(f"{sumocfg}: no vehicle of vType {sorted(ego_types)} (the egos) after warm-up; "
                            f"vTypes present: {', '.join(seen)} — set sim.ego_vtypes")


COLUMN_NAMES = tuple(c.name for c in columns(2, 1))  # the names do not depend on the sizes


def _empty_rows() -> Rows:
    return {name: [] for name in COLUMN_NAMES}


def _sample_step(sim: Simulation, job: Job, cfg: DatasetConfig, raster: BevRasterizer, network: RoadNetwork,
                 rng: np.random.Generator, need: dict[Partition, int], buffers: dict[Partition, Rows],
                 stats: JobStats, ego_types: set[str], h: int, dt_hist: float) -> int:
    """Make the scenes of one sample step. Returns the number of samples added."""
    hist = sim.history
    s = cfg.sampling
    ids, slots = sim.current_ids, sim.current_slots
    order = hist.order()
    head = hist.head
    full = hist.full(slots)
    clean = hist.last_incident[slots] <= sim.record_index - h  # no incident in the window
    usable = full & clean
    pos_now = hist.pos[head, slots]  # (V, 2)
    yaw_now = hist.yaw[head, slots]
    speed_now = hist.speed[head, slots]
    egos = sorted(i for i, vid in enumerate(ids)
                  if usable[i] and sim.vtype(vid) in ego_types and vid not in sim.incident_vehicles)
    if not egos:
        return 0
    view_radius = cfg.raster.size * cfg.raster.meters_per_pixel * 0.75 + cfg.raster.vehicle_length
    ctx_range = cfg.ghosts.context_range
    path_len = max(s.obs_range, s.route_points * s.route_spacing) + 10.0
    scenes = []
    for e in egos:
        open_parts = [p for p, q in need.items() if q > 0]
        if not open_parts:
            break
        vid = ids[e]
        pose = np.array([pos_now[e, 0], pos_now[e, 1], yaw_now[e]])
        rel = world_to_ego(pos_now, pose)  # (V, 2)
        dist = np.hypot(rel[:, 0], rel[:, 1])
        dist[e] = np.inf
        cand = np.flatnonzero(usable & (dist <= s.obs_range))
        cand = cand[np.argsort(dist[cand], kind="stable")]
        parts = [p for p in open_parts if p[0] <= len(cand)]
        if not parts:
            stats.skipped_few_neighbours += 1
            continue
        planned = sim.planned_path(vid, path_len, 0.5 * hist.length[slots[e]])
        if planned is None:
            continue
        path_w, command, lane_id = planned
        scenes.append((e, vid, pose, rel, dist, cand, parts, path_w, command, lane_id))
        for p in parts:  # reserve now so later egos of this step do not overfill
            need[p] -= 1
    if not scenes:
        return 0
    statics = raster.static(np.stack([sc[2] for sc in scenes]))
    # expert actions of every ego of this step at once, from its own kinematics
    ego_idx = np.array([sc[0] for sc in scenes])
    prev = (hist.head - 1) % h
    yaw_rate = wrap_angle(yaw_now[ego_idx] - hist.yaw[prev, slots[ego_idx]]) / dt_hist
    speed = speed_now[ego_idx]
    accel = np.array([sim.ls.vehicle.getAcceleration(sc[1]) for sc in scenes])
    actions = expert_action(yaw_rate, speed, accel, cfg.labels)
    # histories of every scene's agents (ego + nearest neighbours) in one gather and transform
    sels = [np.concatenate([[sc[0]], sc[5][: max(p[0] for p in sc[6])]]) for sc in scenes]
    poses = np.stack([sc[2] for sc in scenes])
    owner = np.repeat(np.arange(len(scenes)), [len(x) for x in sels])
    all_hists = np.split(_agent_hist(hist, slots[np.concatenate(sels)], order, poses[owner]),
                         np.cumsum([len(x) for x in sels])[:-1])
    added = 0
    for k, (e, vid, pose, rel, dist, _cand, parts, path_w, command, lane_id) in enumerate(scenes):
        kin = (float(yaw_rate[k]), float(speed[k]), float(accel[k]), actions[k])
        added += _make_scene(sim, job, cfg, raster, network, rng, buffers, stats, statics[k], e, vid, pose,
                             rel, dist, sels[k], all_hists[k], parts, path_w, command, lane_id, slots, yaw_now,
                             speed_now, h, dt_hist, view_radius, ctx_range, kin)
    return added


def _agent_hist(hist, slots_sel: np.ndarray, order: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """States of vehicles over the ring (oldest first), each in its own ego's frame at t.

    Shapes: slots_sel (K,), order (h,), pose (K, 3) the ego pose of each vehicle's scene -> (K, h, 5)."""
    ix = np.ix_(order, slots_sel)  # gather only the K columns of the ring
    pos = hist.pos[ix]  # (h, K, 2)
    yaw = hist.yaw[ix]
    spd = hist.speed[ix]
    rel = world_to_ego(pos, pose[None])
    theta = wrap_angle(yaw - pose[None, :, 2])
    vel = spd[..., None] * heading_dir(theta)
    out = np.concatenate([rel, vel, theta[..., None]], axis=-1)  # (h, K, 5)
    return np.ascontiguousarray(out.transpose(1, 0, 2))


def _make_scene(sim, job, cfg, raster, network, rng, buffers, stats, static, e, vid, pose, rel, dist, sel,
                agent_hist, parts, path_w, command, lane_id, slots, yaw_now, speed_now, h, dt_hist,
                view_radius, ctx_range, kin) -> int:
    hist = sim.history
    s = cfg.sampling
    yaw_rate, speed, accel, action = kin
    # agents: ego + candidates (nearest first)
    agent_size = np.stack([hist.length[slots[sel]], hist.width[slots[sel]]], 1)
    agent_ids = [sim.current_ids[i] for i in sel]
    # route and path in the ego frame
    path = world_to_ego(path_w, pose)
    route = resample_path(path, s.route_spacing, s.route_points)
    # ghosts, drawn once per scene
    max_g = max(p[1] for p in parts)
    ghosts = Ghosts(np.zeros((0, h, 5)), np.zeros((0, 2)), (), ())
    if max_g > 0:
        in_ctx = dist <= ctx_range
        in_ctx[e] = True
        mix = draw_mix(max_g, cfg.ghosts, rng)
        lane_idx = network.points_within(pose[:2], s.obs_range) if "lane" in mix[1] else np.zeros(0, np.int64)
        lane_pts = world_to_ego(network.lane_points[lane_idx], pose) if len(lane_idx) else np.zeros((0, 2))
        lane_hd = wrap_angle(network.lane_point_heading[lane_idx] - pose[2]) if len(lane_idx) else np.zeros(0)
        ctx = SceneContext(
            ego_speed=speed,
            context_heading=wrap_angle(yaw_now[in_ctx] - pose[2]),
            context_speed=speed_now[in_ctx],
            neighbour_hist=agent_hist[1:],
            neighbour_size=agent_size[1:],
            lane_points=lane_pts, lane_heading=lane_hd, path=path,
        )
        ghosts = sample_ghosts(max_g, ctx, cfg.ghosts, s.obs_range, h, dt_hist,
                               (cfg.raster.vehicle_length, cfg.raster.vehicle_width), rng, mix)
        for kd, pl in zip(ghosts.kind, ghosts.placement):
            stats.kinds[kd] = stats.kinds.get(kd, 0) + 1
            stats.placements[pl] = stats.placements.get(pl, 0) + 1
    # BEV base: every real vehicle in view (perception sees them all) and the ego
    in_view = np.flatnonzero((dist <= view_radius))
    theta_view = wrap_angle(yaw_now[in_view] - pose[2])
    boxes = np.column_stack([rel[in_view], theta_view, hist.length[slots[in_view]], hist.width[slots[in_view]]])
    ego_box = np.array([0.0, 0.0, 0.0, hist.length[slots[e]], hist.width[slots[e]]])
    bases = [raster.draw_base(static, np.vstack([[0.0, 0.0], route]), boxes, ego_box)]  # route from the ego
    for g in range(max_g):
        gb = np.array([[*ghosts.hist[g, -1, :2], ghosts.hist[g, -1, 4], *ghosts.size[g]]])
        bases.append(raster.add_boxes(bases[-1], gb, ego_box))  # the ego stays on top
    stats.scenes += 1
    scene_id = f"{job.split}-s{job.seed}-t{sim.step_index}-{vid}"
    added = 0
    # every agent of the scene once: ego, neighbours nearest first, then ghosts
    k_real = len(agent_hist)
    all_hist = np.concatenate([agent_hist, ghosts.hist]).astype(np.float32)
    all_size = np.concatenate([agent_size, ghosts.size]).astype(np.float32)
    all_ids = agent_ids + [f"ghost{j}" for j in range(len(ghosts.kind))]
    all_kind = [""] * k_real + list(ghosts.kind)
    all_place = [""] * k_real + list(ghosts.placement)
    route32 = route.astype(np.float32)
    for (n_normal, n_ghost) in parts:
        members = np.concatenate([np.arange(1, n_normal + 1), k_real + np.arange(n_ghost)])
        order = np.concatenate([[0], members[rng.permutation(len(members))]])
        a_hist = all_hist[order]
        bev = raster.agent_images(bases[n_ghost], a_hist[:, :, :2])
        rows = buffers[(n_normal, n_ghost)]
        rows["sample_id"].append(f"{scene_id}/v{n_normal}g{n_ghost}")
        rows["scene_id"].append(scene_id)
        rows["split"].append(job.split)
        rows["seed"].append(job.seed)
        rows["step"].append(sim.step_index)
        rows["sim_time"].append(sim.time)
        rows["ego_id"].append(vid)
        rows["n_normal"].append(n_normal)
        rows["n_ghost"].append(n_ghost)
        rows["n_agents"].append(len(order))
        rows["agent_ids"].append([all_ids[i] for i in order])
        rows["agent_hist"].append(a_hist)
        rows["agent_is_ghost"].append((order >= k_real).tolist())
        rows["agent_ghost_kind"].append([all_kind[i] for i in order])
        rows["agent_ghost_placement"].append([all_place[i] for i in order])
        rows["agent_size"].append(all_size[order])
        rows["route"].append(route32)
        rows["route_command"].append(command)
        rows["ego_lane_id"].append(lane_id)
        rows["steer"].append(float(action[0]))
        rows["throttle"].append(float(action[1]))
        rows["brake"].append(float(action[2]))
        rows["ego_speed"].append(speed)
        rows["ego_accel"].append(accel)
        rows["ego_yaw_rate"].append(yaw_rate)
        rows["bev"].append(bev)
        added += 1
    stats.samples += added
    return added
