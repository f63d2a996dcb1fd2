"""The collector: one SUMO run (a *job*: one split, one seed) -> samples for its partitions.

Per job: start SUMO with the seed, warm up ``sim.warmup`` seconds and until no vehicle waits for
insertion, then every
``sampling.sample_interval`` make a *scene* for each ego (vehicles of ``sim.ego_vtypes``, sorted by
id) that has a full history, is on a normal lane and was never in a collision or teleport. A scene
is the ego's state at t, its real neighbours within R sorted by distance (each with a full history
and no incident inside the history window), its planned path, its expert action (the motion from t
to t + dt, read after the next SUMO step: see rlrn_data.labels), and up to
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
from .geometry import sumo_angle_to_yaw, wrap_angle, world_to_ego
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
    warm_steps = int(round(cfg.sim.warmup / cfg.sim.step_length))
    max_steps = int(round(cfg.sim.max_sim_time / cfg.sim.step_length))
    # recording starts early enough to have a full history at the first sample
    first_record = max(0, warm_steps - (h - 1) * hs - hs)
    ego_types = set(cfg.sim.ego_vtypes)

    with Simulation(scenario, cfg, job.seed) as sim:
        step = 0
        checked = False
        settled = False
        pending: list[Pending] = []  # scenes of the last sample step, waiting for their expert action
        while any(v > 0 for v in need.values()) or pending:
            if step >= max_steps:
                short = ", ".join(f"n_normal={k} n_ghost={g}: {v} missing" for (k, g), v in sorted(need.items()) if v > 0)
                raise ScenarioError(
                    f"job {job.name}: quota not met after sim.max_sim_time = {cfg.sim.max_sim_time:g} s ({short}); "
                    f"the scenario has too few egos with enough neighbours within R = {s.obs_range:g} m — "
                    f"raise sim.max_sim_time or sampling.obs_range, or ask for fewer samples")
            step += 1
            record = step >= first_record and step % hs == 0
            sim.step(record)
            if pending:  # the action taken at t is the motion from t to t + dt
                n_new = _label_pending(sim, cfg, pending, buffers, need)
                pending = []
                for part, rows in buffers.items():
                    if len(rows["sample_id"]) >= cfg.shard_rows:
                        sink(part, rows)
                        buffers[part] = _empty_rows()
                if progress is not None and n_new:
                    progress(n_new)
            if step < warm_steps or step % ss != 0 or sim.record_index < h - 1:
                continue
            if not settled:  # warm-up lasts at least sim.warmup and until every vehicle is inserted
                settled = not sim.ls.simulation.getPendingVehicles()
                if not settled:
                    continue
            if not checked:
                _check_usable(sim, ego_types, scenario.sumocfg)
                checked = True
            pending = _sample_step(sim, job, cfg, raster, network, rng, need, stats, ego_types, h)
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


@dataclass
class Step:
    """What every scene of one sample step shares. Shapes over the V vehicles present:
    slots (V,), pos (V, 2) [m], yaw (V,) [rad], speed (V,) [m/s]."""

    sim: Simulation
    job: Job
    cfg: DatasetConfig
    raster: BevRasterizer
    network: RoadNetwork
    rng: np.random.Generator
    stats: JobStats
    slots: np.ndarray
    pos: np.ndarray
    yaw: np.ndarray
    speed: np.ndarray


@dataclass
class Scene:
    """One ego at one step. rel (V, 2) and dist (V,): every vehicle in this ego's frame;
    agents (1+K,) indices of the ego and its K nearest usable neighbours; hist (1+K, h, 5)."""

    ego: int
    ego_id: str
    pose: np.ndarray
    rel: np.ndarray
    dist: np.ndarray
    agents: np.ndarray
    parts: list[Partition]
    path_world: np.ndarray
    command: int
    lane_id: str
    hist: np.ndarray | None = None
    static: np.ndarray | None = None
    speed: float = 0.0  # [m/s] over ground at t


@dataclass
class Pending:
    """The rows of one scene before its label is known: the action taken at t is the ego's motion
    from t to t + dt, read after the next SUMO step."""

    ego_id: str
    yaw: float  # [rad] world yaw at t
    speed: float  # [m/s] over ground at t
    rows: list[tuple[Partition, dict]]


def _sample_step(sim: Simulation, job: Job, cfg: DatasetConfig, raster: BevRasterizer, network: RoadNetwork,
                 rng: np.random.Generator, need: dict[Partition, int], stats: JobStats, ego_types: set[str],
                 h: int) -> list[Pending]:
    """Make the scenes of one sample step, each waiting for its label (see :func:`_label_pending`)."""
    hist = sim.history
    s = cfg.sampling
    ids, slots = sim.current_ids, sim.current_slots
    usable = hist.full(slots) & (hist.last_incident[slots] <= sim.record_index - h)  # no incident in the window
    step = Step(sim, job, cfg, raster, network, rng, stats, slots,
                hist.pos[hist.head, slots], hist.yaw[hist.head, slots], hist.speed[hist.head, slots])
    egos = sorted(i for i, vid in enumerate(ids)
                  if usable[i] and sim.vtype(vid) in ego_types and vid not in sim.incident_vehicles)
    path_len = max(s.obs_range, s.route_points * s.route_spacing) + 10.0
    scenes: list[Scene] = []
    for e in egos:
        open_parts = [p for p, q in need.items() if q > 0]
        if not open_parts:
            break
        pose = np.array([step.pos[e, 0], step.pos[e, 1], step.yaw[e]])
        rel = world_to_ego(step.pos, pose)  # (V, 2)
        dist = np.hypot(rel[:, 0], rel[:, 1])
        dist[e] = np.inf
        cand = np.flatnonzero(usable & (dist <= s.obs_range))
        cand = cand[np.argsort(dist[cand], kind="stable")]
        parts = [p for p in open_parts if p[0] <= len(cand)]
        if not parts:
            stats.skipped_few_neighbours += 1
            continue
        planned = sim.planned_path(ids[e], path_len, 0.5 * hist.length[slots[e]])
        if planned is None:
            continue
        agents = np.concatenate([[e], cand[: max(p[0] for p in parts)]])
        scenes.append(Scene(e, ids[e], pose, rel, dist, agents, parts, *planned))
        for p in parts:  # reserve now so later egos of this step do not overfill
            need[p] -= 1
    if not scenes:
        return []
    # batched over the scenes of the step: static crops and agent histories
    poses = np.stack([sc.pose for sc in scenes])
    counts = [len(sc.agents) for sc in scenes]
    owner = np.repeat(np.arange(len(scenes)), counts)
    hists = np.split(_agent_hist(hist, slots[np.concatenate([sc.agents for sc in scenes])], hist.order(),
                                 poses[owner]), np.cumsum(counts)[:-1])
    statics = raster.static(poses)
    pending = []
    for k, sc in enumerate(scenes):
        sc.hist, sc.static, sc.speed = hists[k], statics[k], float(step.speed[sc.ego])
        pending.append(Pending(sc.ego_id, float(sc.pose[2]), sc.speed, _make_scene(step, sc)))
    return pending


def _label_pending(sim: Simulation, cfg: DatasetConfig, pending: list[Pending], buffers: dict[Partition, Rows],
                   need: dict[Partition, int]) -> int:
    """After the step t -> t + dt: the expert action of each pending scene, then its rows into the buffers.

    The action at t is the motion that follows it: the acceleration SUMO applied over the step
    (over ground, like the speeds) and the yaw rate from the heading change over the step. A scene
    whose ego collided, teleported or left during the step is dropped and its rows are made again
    later. Returns the rows added."""
    v = sim.ls.vehicle
    present = set(v.getIDList())
    keep = [p for p in pending if p.ego_id in present and p.ego_id not in sim.incident_vehicles]
    for p in pending:
        if p not in keep:
            for part, _ in p.rows:
                need[part] += 1
    if not keep:
        return 0
    dt = cfg.sim.step_length
    yaw_next = sumo_angle_to_yaw(np.array([v.getAngle(p.ego_id) for p in keep]))
    ratio = np.array([sim.lane_ratio(v.getLaneID(p.ego_id)) for p in keep])
    accel = np.array([v.getAcceleration(p.ego_id) for p in keep]) * ratio
    yaw_rate = wrap_angle(yaw_next - np.array([p.yaw for p in keep])) / dt
    speed = np.array([p.speed for p in keep])
    actions = expert_action(yaw_rate, speed, accel, cfg.labels)
    added = 0
    for k, p in enumerate(keep):
        label = {"steer": float(actions[k, 0]), "throttle": float(actions[k, 1]), "brake": float(actions[k, 2]),
                 "ego_speed": p.speed, "ego_accel": float(accel[k]), "ego_yaw_rate": float(yaw_rate[k])}
        for part, row in p.rows:
            rows = buffers[part]
            for name, value in row.items():
                rows[name].append(value)
            for name, value in label.items():
                rows[name].append(value)
            added += 1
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


def _scene_ghosts(step: Step, sc: Scene, path: np.ndarray, agent_size: np.ndarray, n: int) -> Ghosts:
    """The scene's n ghosts, drawn from the local traffic around the ego (rlrn_data.ghosts)."""
    cfg, s = step.cfg, step.cfg.sampling
    h = s.history_len
    if n == 0:
        return Ghosts(np.zeros((0, h, 5)), np.zeros((0, 2)), (), ())
    in_ctx = sc.dist <= cfg.ghosts.context_range
    in_ctx[sc.ego] = True
    mix = draw_mix(n, cfg.ghosts, step.rng)
    lane_idx = step.network.points_within(sc.pose[:2], s.obs_range) if "lane" in mix[1] else np.zeros(0, np.int64)
    ctx = SceneContext(
        ego_speed=sc.speed,
        context_heading=wrap_angle(step.yaw[in_ctx] - sc.pose[2]),
        context_speed=step.speed[in_ctx],
        neighbour_hist=sc.hist[1:],
        neighbour_size=agent_size[1:],
        lane_points=world_to_ego(step.network.lane_points[lane_idx], sc.pose).reshape(-1, 2),
        lane_heading=wrap_angle(step.network.lane_point_heading[lane_idx] - sc.pose[2]),
        path=path,
    )
    ghosts = sample_ghosts(n, ctx, cfg.ghosts, s.obs_range, h, s.history_interval,
                           (cfg.raster.vehicle_length, cfg.raster.vehicle_width), step.rng, mix)
    for kd, pl in zip(ghosts.kind, ghosts.placement):
        step.stats.kinds[kd] = step.stats.kinds.get(kd, 0) + 1
        step.stats.placements[pl] = step.stats.placements.get(pl, 0) + 1
    return ghosts


def _make_scene(step: Step, sc: Scene) -> list[tuple[Partition, dict]]:
    """Ghosts, BEVs and the rows (all columns but the label's) of every partition variant of one scene."""
    sim, job, cfg, raster = step.sim, step.job, step.cfg, step.raster
    hist, s = sim.history, cfg.sampling
    length, width = hist.length[step.slots], hist.width[step.slots]
    agent_size = np.stack([length[sc.agents], width[sc.agents]], 1)
    path = world_to_ego(sc.path_world, sc.pose)
    route = resample_path(path, s.route_spacing, s.route_points)
    max_g = max(p[1] for p in sc.parts)
    ghosts = _scene_ghosts(step, sc, path, agent_size, max_g)
    # BEV base: every real vehicle in view (perception sees them all), the route from the ego, the ego
    view_radius = cfg.raster.size * cfg.raster.meters_per_pixel * 0.75 + cfg.raster.vehicle_length
    in_view = np.flatnonzero(sc.dist <= view_radius)
    boxes = np.column_stack([sc.rel[in_view], wrap_angle(step.yaw[in_view] - sc.pose[2]),
                             length[in_view], width[in_view]])
    ego_box = np.array([0.0, 0.0, 0.0, length[sc.ego], width[sc.ego]])
    bases = [raster.draw_base(sc.static, np.vstack([[0.0, 0.0], route]), boxes, ego_box)]
    for g in range(max_g):  # variant g+1 = variant g plus ghost g; the ego stays on top
        gb = np.array([[*ghosts.hist[g, -1, :2], ghosts.hist[g, -1, 4], *ghosts.size[g]]])
        bases.append(raster.add_boxes(bases[-1], gb, ego_box))
    step.stats.scenes += 1
    scene_id = f"{job.split}-s{job.seed}-t{sim.step_index}-{sc.ego_id}"
    # every agent of the scene once: ego, neighbours nearest first, then ghosts
    k_real = len(sc.hist)
    all_hist = np.concatenate([sc.hist, ghosts.hist]).astype(np.float32)
    all_size = np.concatenate([agent_size, ghosts.size]).astype(np.float32)
    all_ids = [sim.current_ids[i] for i in sc.agents] + [f"ghost{j}" for j in range(len(ghosts.kind))]
    all_kind = [""] * k_real + list(ghosts.kind)
    all_place = [""] * k_real + list(ghosts.placement)
    route32 = route.astype(np.float32)
    out = []
    for (n_normal, n_ghost) in sc.parts:
        members = np.concatenate([np.arange(1, n_normal + 1), k_real + np.arange(n_ghost)])
        order = np.concatenate([[0], members[step.rng.permutation(len(members))]])
        a_hist = all_hist[order]
        out.append(((n_normal, n_ghost), {
            "sample_id": f"{scene_id}/v{n_normal}g{n_ghost}",
            "scene_id": scene_id,
            "split": job.split,
            "seed": job.seed,
            "step": sim.step_index,
            "sim_time": sim.time,
            "ego_id": sc.ego_id,
            "n_normal": n_normal,
            "n_ghost": n_ghost,
            "n_agents": len(order),
            "agent_ids": [all_ids[i] for i in order],
            "agent_hist": a_hist,
            "agent_is_ghost": (order >= k_real).tolist(),
            "agent_ghost_kind": [all_kind[i] for i in order],
            "agent_ghost_placement": [all_place[i] for i in order],
            "agent_size": all_size[order],
            "route": route32,
            "route_command": sc.command,
            "ego_lane_id": sc.lane_id,
            "bev": raster.agent_images(bases[n_ghost], a_hist[:, :, :2]),
        }))
    step.stats.samples += len(out)
    return out
