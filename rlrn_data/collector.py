"""The collector: one SUMO run (a *job*: one split, one seed) -> samples for its partitions.

Per job: start SUMO with the seed; from ``sim.expert_from`` the **expert** (``rlrn_data.agents.expert``)
drives every ego (vehicles of ``sim.ego_vtypes``): each SUMO step the events act on the background
(``rlrn_data.events``: braking leaders, cut-ins), the observation builder turns the states of every
vehicle into each ego's :class:`~rlrn_data.agents.observation.Observation` (their accelerations from
the recorded history), the expert decides throttle and brake for all egos at once, each hazard is
tagged with its cause, and the actuator applies the commands
(:meth:`~rlrn_data.sim.Simulation.apply_control`); SUMO keeps steering and lane changes.

After the warm-up (``sim.warmup`` seconds and until no vehicle waits for insertion), every
``sampling.sample_interval`` — and every ``sampling.critical_every`` history steps while its expert
brakes hard or is in an emergency (critical-state sampling) — each ego (sorted by id) that has a full
history, is on a normal lane and was never in a collision or teleport makes a *scene*: its state at
t, its real neighbours within R (each with a full history and no incident inside the history
window), the planned path, the expert's command at t and why (hazard, gap, mode, cause, emergency
margin, the expert's state before t), and up to ``max(n_ghost)`` ghosts
drawn once per scene. **Which neighbours:** the vehicle the expert reacted to (its hazard) first,
when it is a usable neighbour within R, then the others nearest first; so a sample with N_v
neighbours holds the hazard whenever there is one in range (``hazard_agent`` gives its index).
A scene serves one N_v (:func:`scene_partitions`: of those it has enough neighbours for and that still
need rows, the one with the most rows missing), so a split's scenes spread over the run instead of
filling every N_v from the same few seconds. For every N_g of that N_v that still needs rows, one
sample is made: the ego, the first n_normal neighbours and the first n_ghost ghosts, neighbours and
ghosts shuffled together (a model must never learn "ghost = last index", nor "hazard = first
neighbour"). The N_g variants of a scene share ``scene_id``, the normal neighbours and the label;
variant g+1 adds one ghost to variant g.

**Labels.** ``throttle`` and ``brake`` are the expert's command at t; ``steer`` is the bicycle-model
steer of the yaw rate realised over the next SUMO step (read after it, with ``ego_accel``).
**Counterfactual.** For each variant with ghosts the expert is evaluated again at t on the same
observation plus that variant's ghosts, treated as real vehicles, with the same expert state:
``action_if_ghosts_real`` (steer unchanged: the expert does not steer), ``mode_if_ghosts_real`` and
``ghost_hazard``. With no ghosts it is the label itself.

The BEV of a scene is drawn once (static crop + route + the scene's real agents, or every real vehicle in
view with ``raster.vehicles = all``, + the ego); each ghost variant adds its ghosts' boxes; each agent
image adds one red trajectory. Geometry is batched across all egos of a step.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .agents.expert import EMERGENCY, Decision, ExpertState, decide
from .agents.observation import Observation, make_observation, nearby, observation_from_frame, speed_change
from .agents.tracking import HARD_BRAKE, HazardCauses, PedalFlips
from .config import DatasetConfig
from .errors import ScenarioError
from .events import Events
from .geometry import states_in_frame, world_to_ego, wrap_angle
from .ghosts import Ghosts, SceneContext, draw_mix, sample_ghosts
from .labels import steer_from_yaw_rate
from .network import RoadNetwork
from .raster import BevRasterizer
from .scenario import resolve_scenario
from .schema import COLUMN_NAMES
from .sim import CAR_CLASSES, Simulation

Partition = tuple[int, int]  # (n_normal, n_ghost)
SEEN_BEHIND = 10.0  # [m] the expert sees vehicles this far behind it (alongside, cutting in), and all ahead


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
    ego_collisions: int = 0  # egos (vehicles under the expert) that were in a collision
    ego_teleports: int = 0  # ... that were teleported
    sim_time: float = 0.0
    wall_time: float = 0.0
    expert_time: float = 0.0  # [s] of wall time spent building observations, deciding and applying
    skipped_few_neighbours: int = 0
    scenes_with_hazard: int = 0  # scenes whose expert reacted to a real vehicle
    control_steps: int = 0  # ego steps whose realised acceleration was checked
    unrealised_steps: int = 0  # ... that SUMO did not realise within expert.accel_tolerance
    max_unrealised: float = 0.0  # [m/s^2]
    critical_scenes: int = 0  # scenes taken between the regular ones, while the expert braked hard
    flip_steps: int = 0  # ego steps whose command flipped between a hard brake and a firm throttle within 0.5 s
    events: dict[str, int] = field(default_factory=dict)  # triggered events per kind (rlrn_data.events)
    events_dropped: dict[str, int] = field(default_factory=dict)  # ... due but with no vehicle to act on
    placements: dict[str, int] = field(default_factory=dict)
    kinds: dict[str, int] = field(default_factory=dict)


Rows = dict[str, list]
SinkFn = Callable[[Partition, Rows], None]


def _empty_rows() -> Rows:
    return {name: [] for name in COLUMN_NAMES}


class EgoDriver:
    """The expert at the wheel of every ego of one simulation, one SUMO step at a time.

    Keeps each ego's expert state, checks a new ego once (vClass, route) and hands it to the expert.
    Runs the simulation's events (``rlrn_data.events``: braking leaders and cut-ins around the egos),
    tags each hazard with its cause and counts pedal flips (``rlrn_data.agents.tracking``).
    :meth:`drive` returns what the step's samples need: the egos it drove, their observation, the
    expert state before the step, the decision, the hazards' causes and the planned paths.
    """

    def __init__(self, sim: Simulation, cfg: DatasetConfig):
        self.sim, self.cfg = sim, cfg
        self.ego_types = set(cfg.sim.ego_vtypes)
        self.states: dict[str, tuple[np.ndarray, int]] = {}
        self.known: set[str] = set()
        self.events = Events(cfg.events, sim.seed, lambda vid: sim.vtype(vid) not in self.ego_types)
        self.causes = HazardCauses(cfg.expert)
        self.flips = PedalFlips()

    def _check_new(self, vid: str) -> None:
        sim, vtype = self.sim, self.sim.vtype(vid)
        vclass = sim.vehicle_class(vid)
        if vclass not in CAR_CLASSES:
            raise ScenarioError(f"{sim.scenario.sumocfg}: the egos of vType {vtype!r} have vClass {vclass!r}, "
                                f"which the expert cannot drive (allowed: {', '.join(CAR_CLASSES)}); "
                                f"change the vType or sim.ego_vtypes")
        edges = sim.route_edges(vid)
        if len(edges) < 2:
            raise ScenarioError(f"{sim.scenario.sumocfg}: ego {vid!r} of vType {vtype!r} has a route of "
                                f"{len(edges)} edge(s) ({' '.join(edges) or 'none'}); the egos need routes that "
                                f"keep them driving (e.g. a loop with repeat=...)")
        self.known.add(vid)

    def egos(self) -> list[int]:
        """Rows of the frame that are egos, in the frame's order; a new ego is checked once (its vClass
        and route)."""
        sim = self.sim
        index = sim.index
        for vid in sim.new_vehicles:
            if sim.vtype(vid) in self.ego_types and vid not in self.known:
                self._check_new(vid)
        return sorted(index[v] for v in self.known if v in index)

    def drive(self) -> "Drive | None":
        sim, cfg = self.sim, self.cfg
        frame = sim.frame
        egos = self.egos()
        sim.take_control([frame.ids[i] for i in egos])
        for gone in [v for v in self.states if v not in sim.index]:
            del self.states[gone]
        spacing, count = cfg.sampling.route_spacing, cfg.expert.path_points
        driven, paths = [], []
        for i in egos:
            p = sim.planned_path(frame.ids[i], spacing, count)
            if p is not None:
                driven.append(i)
                paths.append(p)
        if not driven:
            return None
        idx = np.array(driven, np.int64)
        ids = [frame.ids[i] for i in idx]
        self.events.step(sim, ids)
        poses = np.column_stack([frame.pos[idx], frame.yaw[idx]])
        path_ego = world_to_ego(np.stack([p.points for p in paths]), poses[:, None, :])  # (E, P + 1, 2)
        limit = np.array([p.speed_limit for p in paths])
        reach = cfg.expert.lookahead(frame.speed[idx], limit) + 15.0  # a vehicle's centre may lie beyond its gap
        cand = nearby(frame, idx, reach, behind=SEEN_BEHIND)
        obs = observation_from_frame(frame, idx, path_ego[:, 1:], limit, cand, spacing, cfg.expert,
                                     sim.past(cfg.expert.accel_window))
        w = cfg.expert.state_size
        before = ExpertState(np.stack([self.states.get(v, (np.zeros(w, np.float32), 0))[0] for v in ids]),
                             np.array([self.states.get(v, (None, 0))[1] for v in ids], np.int64))
        decision = decide(obs, before, cfg.expert, cfg.sim.step_length, cfg.labels)
        for k, v in enumerate(ids):
            self.states[v] = (decision.state.values[k], int(decision.state.count[k]))
        lead = decision.leader.index
        leaders = [frame.ids[int(cand[k][lead[k]])] if lead[k] >= 0 else "" for k in range(len(ids))]
        causes = self.causes.update(sim.time, ids, [p.lane_id for p in paths], leaders, frame.speed[idx], decision)
        self.flips.update(sim.time, ids, decision.throttle, decision.brake)
        sim.apply_control(idx, decision.throttle, decision.brake)
        return Drive(idx, paths, path_ego, cand, obs, before, decision, causes)


@dataclass
class Drive:
    """The expert's step: egos (E,) indices into the frame, their PlannedPaths, path_ego (E, P + 1, 2)
    [m] foot point + waypoints in each ego's frame, the vehicles each ego saw (indices into the
    frame, in the observation's order), the observation, the expert state before, the decision and
    the causes (E,) of its hazards (``rlrn_data.agents.tracking.HAZARD_CAUSES``)."""

    egos: np.ndarray
    paths: list
    path_ego: np.ndarray
    candidates: list[np.ndarray]
    obs: Observation
    before: ExpertState
    decision: Decision
    causes: np.ndarray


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
    h, hs, ss, cs = s.history_len, cfg.history_stride, cfg.sample_stride, cfg.critical_stride
    warm_steps = int(round(cfg.sim.warmup / cfg.sim.step_length))
    max_steps = int(round(cfg.sim.max_sim_time / cfg.sim.step_length))
    # recording starts early enough to have a full history at the first sample
    first_record = max(0, warm_steps - (h - 1) * hs - hs)

    with Simulation(scenario, cfg, job.seed) as sim:
        driver = EgoDriver(sim, cfg)
        step = 0
        checked = False
        settled = False
        pending: list[Pending] = []  # scenes of the last sample step, waiting for their realised motion
        while any(v > 0 for v in need.values()) or pending:
            if step >= max_steps:
                short = ", ".join(f"n_normal={k} n_ghost={g}: {v} missing" for (k, g), v in sorted(need.items()) if v > 0)
                raise ScenarioError(
                    f"job {job.name}: quota not met after sim.max_sim_time = {cfg.sim.max_sim_time:g} s ({short}); "
                    f"the scenario has too few egos with enough neighbours within R = {s.obs_range:g} m "
                    f"({_hazard_figure(stats)}) — raise sim.max_sim_time or sampling.obs_range, or ask for fewer "
                    f"samples")
            step += 1
            record = step >= first_record and step % hs == 0
            sim.step(record)
            if pending:  # the steer at t is the yaw rate realised from t to t + dt
                n_new = _label_pending(sim, cfg, pending, buffers, need)
                pending = []
                for part, rows in buffers.items():
                    if len(rows["sample_id"]) >= cfg.shard_rows:
                        sink(part, rows)
                        buffers[part] = _empty_rows()
                if progress is not None and n_new:
                    progress(n_new)
            if sim.time < cfg.sim.expert_from:
                driver.egos()  # a scenario whose egos the expert cannot drive fails at once
                continue
            t0 = time.perf_counter()
            drive = driver.drive()
            stats.expert_time += time.perf_counter() - t0
            regular = step % ss == 0
            if step < warm_steps or not (regular or (cs and step % cs == 0)) or sim.record_index < h - 1:
                continue
            if not settled:  # warm-up lasts at least sim.warmup and until every vehicle is inserted
                settled = not sim.pending_insertions()
                if not settled:
                    continue
            if not checked:
                _check_usable(sim, driver.ego_types, scenario.sumocfg)
                checked = True
            if drive is None:
                continue
            only = None if regular else critical(drive.decision)
            if only is not None and not only.any():
                continue
            step_ctx = Step(sim, job, cfg, raster, network, rng, stats, drive)
            pending = _sample_step(step_ctx, need, only)
        for part, rows in buffers.items():
            if rows["sample_id"]:
                sink(part, rows)
        stats.steps = step
        stats.sim_time = sim.time
        stats.collisions = sim.collisions
        stats.teleports = sim.teleports
        stats.incident_vehicles = len(sim.incident_vehicles)
        egos = driver.known
        stats.ego_collisions = sum(1 for v in sim.collided_vehicles if v in egos)
        stats.ego_teleports = sum(1 for v in sim.teleported_vehicles if v in egos)
        stats.control_steps, stats.unrealised_steps = sim.control_steps, sim.unrealised_steps
        stats.max_unrealised = sim.max_unrealised
        stats.flip_steps = driver.flips.flips
        stats.events, stats.events_dropped = dict(driver.events.stats.triggered), dict(driver.events.stats.dropped)
    if stats.scenes and stats.scenes_with_hazard == 0:
        raise ScenarioError(f"job {job.name}: the egos never met a hazard in {stats.sim_time:g} s ({_hazard_figure(stats)}): "
                            f"the traffic does not interact, so ghosts could change nothing; use denser or slower "
                            f"background traffic")
    stats.wall_time = time.perf_counter() - t_wall
    return stats


def _hazard_figure(stats: JobStats) -> str:
    share = stats.scenes_with_hazard / stats.scenes if stats.scenes else 0.0
    return f"scenes whose expert has a real hazard vehicle: {stats.scenes_with_hazard} of {stats.scenes} ({share:.1%})"


def _check_usable(sim: Simulation, ego_types: set[str], sumocfg) -> None:
    ids = sim.current_ids
    if not ids:
        raise ScenarioError(f"{sumocfg}: no vehicles are driving after warm-up; the scenario has no usable vehicles")
    if not any(sim.vtype(v) in ego_types for v in ids):
        seen = sorted({sim.vtype(v) for v in ids})
        raise ScenarioError(f"{sumocfg}: no vehicle of vType {sorted(ego_types)} (the egos) after warm-up; "
                            f"vTypes present: {', '.join(seen)} — set sim.ego_vtypes")


@dataclass
class Step:
    """What every scene of one sample step shares: the run's objects and the expert's step."""

    sim: Simulation
    job: Job
    cfg: DatasetConfig
    raster: BevRasterizer
    network: RoadNetwork
    rng: np.random.Generator
    stats: JobStats
    drive: Drive


@dataclass
class Scene:
    """One ego at one step, built by :func:`_scene_of` from the expert's step.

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


@dataclass
class Pending:
    """The rows of one scene before its steer is known: the yaw rate from t to t + dt, read after
    the next SUMO step."""

    ego_id: str
    yaw: float  # [rad] world yaw at t
    speed: float  # [m/s] over ground at t
    rows: list[tuple[Partition, dict]]


def critical(decision: Decision) -> np.ndarray:
    """(E,) bool: the egos whose expert brakes hard or is in an emergency (``sampling.critical_interval``)."""
    return (decision.brake >= HARD_BRAKE) | (decision.mode == EMERGENCY)


def _sample_step(step: Step, need: dict[Partition, int], only: np.ndarray | None = None) -> list[Pending]:
    """Make the scenes of one sample step (of the egos ``only`` marks, None: all), each waiting for its
    steer (see :func:`_label_pending`)."""
    sim, drive = step.sim, step.drive
    hist = sim.history
    frame, ids, slots = sim.frame, sim.current_ids, sim.current_slots
    usable = sim.usable()
    scenes: list[Scene] = []
    for e, ego in enumerate(drive.egos):
        open_parts = [p for p, q in need.items() if q > 0]
        if not open_parts:
            break
        if only is not None and not only[e]:
            continue
        if not usable[ego] or ids[ego] in sim.incident_vehicles or drive.paths[e].lane_id.startswith(":"):
            continue
        sc = _scene_of(step, e, int(ego), usable, open_parts, need)
        if sc is None:
            step.stats.skipped_few_neighbours += 1
            continue
        scenes.append(sc)
        if only is not None:
            step.stats.critical_scenes += 1
        for p in sc.parts:  # reserve now so later egos of this step do not overfill
            need[p] -= 1
    if not scenes:
        return []
    # batched over the scenes of the step: static crops and agent histories
    poses = np.stack([sc.pose for sc in scenes])
    counts = [len(sc.agents) for sc in scenes]
    owner = np.repeat(np.arange(len(scenes)), counts)
    hists = np.split(_agent_hist(hist, slots[np.concatenate([sc.agents for sc in scenes])], hist.order(),
                                 poses[owner]), np.cumsum(counts)[:-1])
    statics = step.raster.static(poses)
    pending = []
    for k, sc in enumerate(scenes):
        sc.hist, sc.static, sc.speed = hists[k], statics[k], float(frame.speed[sc.ego])
        pending.append(Pending(sc.ego_id, float(sc.pose[2]), sc.speed, _make_scene(step, sc)))
    return pending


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


def _scene_of(step: Step, e: int, ego: int, usable: np.ndarray, open_parts: list[Partition],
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


def _label_pending(sim: Simulation, cfg: DatasetConfig, pending: list[Pending], buffers: dict[Partition, Rows],
                   need: dict[Partition, int]) -> int:
    """After the step t -> t + dt: the realised motion of each pending scene, then its rows into the buffers.

    The steer at t is the bicycle-model steer of the yaw rate over the step; ``ego_accel`` is the
    acceleration SUMO applied in it (over ground, like the speeds). A scene whose ego collided,
    teleported or left during the step is dropped and its rows are made again later. Returns the rows
    added."""
    present, yaw_next, accel = sim.motion([p.ego_id for p in pending])
    keep = [k for k, p in enumerate(pending) if present[k] and p.ego_id not in sim.incident_vehicles]
    for k, p in enumerate(pending):
        if k not in keep:
            for part, _ in p.rows:
                need[part] += 1
    if not keep:
        return 0
    dt = cfg.sim.step_length
    speed = np.array([pending[k].speed for k in keep])
    yaw_rate = wrap_angle(yaw_next[keep] - np.array([pending[k].yaw for k in keep])) / dt
    steer = steer_from_yaw_rate(yaw_rate, speed, cfg.labels).astype(np.float32)
    added = 0
    for j, k in enumerate(keep):
        p = pending[k]
        motion = {"steer": float(steer[j]), "ego_speed": p.speed, "ego_accel": float(accel[k]),
                  "ego_yaw_rate": float(yaw_rate[j])}
        for part, row in p.rows:
            row["action_if_ghosts_real"][0] = steer[j]  # the expert does not steer: ghosts leave steer alone
            rows = buffers[part]
            for name, value in row.items():
                rows[name].append(value)
            for name, value in motion.items():
                rows[name].append(value)
            added += 1
    return added


def _agent_hist(hist, slots_sel: np.ndarray, order: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """States of vehicles over the ring (oldest first), each in its own ego's frame at t.

    Shapes: slots_sel (K,), order (h,), pose (K, 3) the ego pose of each vehicle's scene -> (K, h, 5)."""
    ix = np.ix_(order, slots_sel)  # gather only the K columns of the ring
    out = states_in_frame(hist.pos[ix], hist.yaw[ix], hist.speed[ix], pose[None])  # (h, K, 5)
    return np.ascontiguousarray(out.transpose(1, 0, 2))


def _scene_ghosts(step: Step, sc: Scene, agent_size: np.ndarray, n: int) -> Ghosts:
    """The scene's n ghosts, drawn from the local traffic around the ego (rlrn_data.ghosts)."""
    cfg, s = step.cfg, step.cfg.sampling
    h = s.history_len
    if n == 0:
        return Ghosts(np.zeros((0, h, 5)), np.zeros((0, 2)), (), ())
    frame = step.sim.frame
    in_ctx = sc.dist <= cfg.ghosts.context_range
    in_ctx[sc.ego] = True
    mix = draw_mix(n, cfg.ghosts, step.rng)
    lane_idx = step.network.points_within(sc.pose[:2], s.obs_range) if "lane" in mix[1] else np.zeros(0, np.int64)
    ctx = SceneContext(
        ego_speed=sc.speed,
        context_heading=wrap_angle(frame.yaw[in_ctx] - sc.pose[2]),
        context_speed=frame.speed[in_ctx],
        neighbour_hist=sc.hist[1:],
        neighbour_size=agent_size[1:],
        lane_points=world_to_ego(step.network.lane_points[lane_idx], sc.pose).reshape(-1, 2),
        lane_heading=wrap_angle(step.network.lane_point_heading[lane_idx] - sc.pose[2]),
        path=sc.path,
    )
    ghosts = sample_ghosts(n, ctx, cfg.ghosts, s.obs_range, h, s.history_interval,
                           (cfg.raster.vehicle_length, cfg.raster.vehicle_width), step.rng, mix)
    for kd, pl in zip(ghosts.kind, ghosts.placement):
        step.stats.kinds[kd] = step.stats.kinds.get(kd, 0) + 1
        step.stats.placements[pl] = step.stats.placements.get(pl, 0) + 1
    return ghosts


def fooled_decisions(drive: Drive, e: int, ghosts: Ghosts, cfg: DatasetConfig) -> tuple[Decision, int]:
    """The expert of the drive's ego ``e`` again, with the first g = 1..G ghosts treated as real.

    Same observation (every real vehicle it saw), same PID state; the ghosts are appended after the
    real vehicles, so a hazard index >= the real count is a ghost. Returns (a Decision of G rows, the
    real count)."""
    obs = drive.obs
    n_ghost = len(ghosts.kind)
    real = obs.mask[e]
    k_real = int(real.sum())
    g_boxes = np.concatenate([ghosts.hist[:, -1, :2], ghosts.hist[:, -1, 4:5], ghosts.size], axis=1)
    w = cfg.expert.accel_window
    g_accel = speed_change(ghosts.hist[:, -1, 2:4], ghosts.hist[:, -1 - w, 2:4], w * cfg.sampling.history_interval)
    boxes = np.zeros((n_ghost, k_real + n_ghost, 5))
    velocity = np.zeros((n_ghost, k_real + n_ghost, 2))
    accel = np.zeros((n_ghost, k_real + n_ghost), np.float32)
    mask = np.zeros((n_ghost, k_real + n_ghost), bool)
    boxes[:, :k_real] = obs.boxes[e, real]
    velocity[:, :k_real] = obs.velocity[e, real]
    accel[:, :k_real] = obs.accel[e, real]
    mask[:, :k_real] = True
    for g in range(n_ghost):
        boxes[g, k_real: k_real + g + 1] = g_boxes[: g + 1]
        velocity[g, k_real: k_real + g + 1] = ghosts.hist[: g + 1, -1, 2:4]
        accel[g, k_real: k_real + g + 1] = g_accel[: g + 1]
        mask[g, k_real: k_real + g + 1] = True
    rep = lambda a: np.repeat(a[e: e + 1], n_ghost, axis=0)  # noqa: E731
    fooled = make_observation(rep(obs.ego_speed), rep(obs.ego_size), rep(obs.speed_limit), rep(obs.path), boxes,
                              velocity, mask, cfg.sampling.route_spacing, cfg.expert, accel)
    return decide(fooled, drive.before.take(np.full(n_ghost, e)), cfg.expert, cfg.sim.step_length, cfg.labels), k_real


def scene_base(step: Step, sc: Scene) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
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


def _make_scene(step: Step, sc: Scene) -> list[tuple[Partition, dict]]:
    """Ghosts, BEVs, the expert's columns and the rows (all but the realised motion) of every partition
    variant of one scene."""
    sim, job, cfg, raster, drive = step.sim, step.job, step.cfg, step.raster, step.drive
    frame, e = sim.frame, sc.e
    agent_size = frame.size[sc.agents]
    max_g = max(p[1] for p in sc.parts)
    ghosts = _scene_ghosts(step, sc, agent_size, max_g)
    dec = drive.decision
    fooled, k_real = fooled_decisions(drive, e, ghosts, cfg) if max_g else (None, 0)
    if int(dec.hazard[e]) >= 0:
        step.stats.scenes_with_hazard += 1
    route, base, ego_box = scene_base(step, sc)
    bases = [base]
    for g in range(max_g):  # variant g+1 = variant g plus ghost g; the ego stays on top
        gb = np.array([[*ghosts.hist[g, -1, :2], ghosts.hist[g, -1, 4], *ghosts.size[g]]])
        bases.append(raster.add_boxes(bases[-1], gb, ego_box))
    step.stats.scenes += 1
    scene_id = f"{job.split}-s{job.seed}-t{sim.step_index}-{sc.ego_id}"
    # every agent of the scene once: ego, neighbours (hazard first), then ghosts
    k_agents = len(sc.hist)
    all_hist = np.concatenate([sc.hist, ghosts.hist]).astype(np.float32)
    all_size = np.concatenate([agent_size, ghosts.size]).astype(np.float32)
    all_ids = [sim.current_ids[i] for i in sc.agents] + [f"ghost{j}" for j in range(len(ghosts.kind))]
    all_kind = [""] * k_agents + list(ghosts.kind)
    all_place = [""] * k_agents + list(ghosts.placement)
    expert = {
        "speed_limit": float(drive.obs.speed_limit[e]),
        "expert_path": drive.obs.path[e],
        "expert_state": drive.before.values[e],
        "expert_state_count": int(drive.before.count[e]),
        "expert_mode": int(dec.mode[e]),
        "hazard_gap": float(dec.gap[e]),
        "hazard_cause": int(drive.causes[e]),
        "emergency_margin": float(dec.margin[e]),
    }
    label = (float(dec.throttle[e]), float(dec.brake[e]))
    out = []
    for (n_normal, n_ghost) in sc.parts:
        members = np.concatenate([np.arange(1, n_normal + 1), k_agents + np.arange(n_ghost)])
        order = np.concatenate([[0], members[step.rng.permutation(len(members))]])
        ids_v = [all_ids[i] for i in order]
        if n_ghost:
            g = n_ghost - 1
            fooled_action = (float(fooled.throttle[g]), float(fooled.brake[g]))
            fooled_mode, ghost_hazard = int(fooled.mode[g]), bool(fooled.hazard[g] >= k_real)
        else:
            fooled_action, fooled_mode, ghost_hazard = label, int(dec.mode[e]), False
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
            "agent_ids": ids_v,
            "agent_hist": all_hist[order],
            "agent_is_ghost": (order >= k_agents).tolist(),
            "agent_ghost_kind": [all_kind[i] for i in order],
            "agent_ghost_placement": [all_place[i] for i in order],
            "agent_size": all_size[order],
            "route": route,
            "route_command": sc.command,
            "ego_lane_id": sc.lane_id,
            "throttle": label[0],
            "brake": label[1],
            **expert,
            "hazard_agent": ids_v.index(sc.hazard_id) if sc.hazard_id in ids_v else -1,
            "action_if_ghosts_real": np.array([0.0, *fooled_action], np.float32),  # steer: see _label_pending
            "mode_if_ghosts_real": fooled_mode,
            "ghost_hazard": ghost_hazard,
            "bev": raster.agent_images(bases[n_ghost], all_hist[order][:, :, :2]),
        }))
    step.stats.samples += len(out)
    return out
