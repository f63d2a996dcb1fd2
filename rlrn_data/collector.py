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
brakes hard or is in an emergency (critical-state sampling; a DAgger round's rollouts may have their
own intervals of both, ``rollout.sample_interval`` and ``rollout.critical_interval``) — each ego
(sorted by id) that has a full history, is on a normal lane and was never in a collision or
teleport makes a *scene*: its state at t, its real neighbours within R (each with a full history and no incident inside the history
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

from .agents.expert import Decision, decide
from .agents.observation import speed_change, with_ghosts
from .config import MAX_SEED, DatasetConfig
from .egos import Drive, EgoDriver
from .errors import ScenarioError
from .ghosts import Ghosts, draw_mix, sample_ghosts
from .intervals import is_critical
from .labels import steer_from_yaw_rate
from .network import RoadNetwork
from .raster import BevRasterizer
from .scenario import resolve_scenario
from .scene import Partition, Scene, SceneStep, agent_hist, ghost_boxes, ghost_context, scene_base, scene_of
from .schema import COLUMN_NAMES
from .geometry import wrap_angle
from .sim import Simulation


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
    rollout: dict[str, int] = field(default_factory=dict)  # ego steps by who drove: the expert and the policy
    #                                                          (DAgger), or the expert and perturbed (perturb)
    episodes: int = 1  # SUMO runs of the job (a rollout starts another once half of an episode's egos crashed)


Rows = dict[str, list]
SinkFn = Callable[[Partition, Rows], None]


def _empty_rows() -> Rows:
    return {name: [] for name in COLUMN_NAMES}


EPISODE_SEED_STRIDE = 1_000_000  # a rollout's or perturbed job's episode e >= 1 runs SUMO with seed + e * stride


def episode_seed(seed: int, episode: int) -> int:
    """SUMO's seed for episode ``episode`` of a job of seed ``seed``: the seed itself for episode 0 (a build
    of the expert's own states has no other; a rollout or a perturbed build starts more once half of an
    episode's egos have crashed), ``seed + episode * EPISODE_SEED_STRIDE`` after it. Rollout
    seeds are ``rlrn_model.dagger.ROLLOUT_SEED`` + 100 k + j < 10^6, so no episode seed is a seed of a
    dataset, of another rollout job or of the loop's evaluation episodes (2001.. with a few episodes)."""
    out = seed + episode * EPISODE_SEED_STRIDE
    if out > MAX_SEED:
        raise ScenarioError(f"seed {seed}: episode {episode} would need SUMO seed {out}, above {MAX_SEED}")
    return out


@dataclass
class _Collect:
    """What a job's episodes share: the job, its settings, outputs and sampling state."""

    job: Job
    cfg: DatasetConfig
    sink: SinkFn
    progress: Callable[[int], None] | None
    control: Callable[[SceneStep, bool], None] | None
    raster: BevRasterizer
    network: RoadNetwork
    rng: np.random.Generator  # ghosts and shuffles, one stream over the job's episodes
    need: dict[Partition, int]
    buffers: dict[Partition, Rows]
    stats: JobStats
    checked: bool = False  # the scenario's vehicles were checked (once per job)


def run_job(job: Job, cfg: DatasetConfig, sink: SinkFn, progress: Callable[[int], None] | None = None,
            control: Callable[[SceneStep, bool], None] | None = None) -> JobStats:
    """Simulate one job and hand each partition's rows to ``sink`` (in chunks of shard_rows).

    ``control(step, record)``: from the end of the warm-up on, called every step after the expert has
    decided and applied its commands, to drive the egos otherwise (DAgger's mixture,
    :class:`rlrn_data.drivers.MixtureControl`); the rows keep the expert's decisions as labels.

    **Episodes.** A build of the expert's states is one SUMO run. A rollout's policy may crash its egos,
    and an ego in a collision is left out of sampling; collisions are data, not errors, so once half of an
    episode's egos (or more) have been in a collision, the job starts a new episode: a fresh SUMO run with
    :func:`episode_seed`, its own warm-up, and ``control.new_episode(seed)`` when the control has one (the
    job gives up, with its one-line error, when too little of ``sim.max_sim_time`` is left for a warm-up). The
    rows of episode e >= 1 have ``-e<e>`` in their ``scene_id`` (``<split>-s<seed>-e<e>-t<step>-<ego>``);
    their ``seed`` column stays the job's. ``sim.max_sim_time`` bounds the simulated time of all episodes
    together, warm-ups included; ``stats.episodes`` counts them."""
    t_wall = time.perf_counter()
    scenario = resolve_scenario(cfg.sim.scenario)
    network = RoadNetwork.from_file(scenario.net_file)
    run = _Collect(job, cfg, sink, progress, control, BevRasterizer(network, cfg.raster), network,
                   np.random.default_rng(job.seed), {p: q for p, q in job.quotas},
                   {p: _empty_rows() for p, _ in job.quotas}, JobStats())
    steps_left = int(round(cfg.sim.max_sim_time / cfg.sim.step_length))
    warm_steps = int(round(cfg.sim.warmup / cfg.sim.step_length))
    episode, egos = 0, 0
    while True:
        seed = episode_seed(job.seed, episode)
        with Simulation(scenario, cfg, seed) as sim:
            driver = EgoDriver(sim, cfg)
            if episode and hasattr(control, "new_episode"):
                control.new_episode(seed)
            end, steps = _run_episode(run, sim, driver, episode, steps_left)
            _count_run(run.stats, sim, driver, steps)
            egos += len(driver.known)
        steps_left -= steps
        run.stats.episodes = episode + 1
        if end == "done":
            break
        if end == "time" or steps_left <= warm_steps:  # no time left for another episode to pass its warm-up
            crashed = run.stats.ego_collisions if control is not None else 0  # a policy's crashes, or none
            raise _quota_not_met(job, cfg, run.need, run.stats, crashed, egos)
        episode += 1
    _flush(run.buffers, sink, 1)
    if control is not None:
        run.stats.rollout = dict(getattr(control, "steps", {}))
    stats = run.stats
    if stats.scenes and stats.scenes_with_hazard == 0:
        raise ScenarioError(f"job {job.name}: the egos never met a hazard in {stats.sim_time:g} s ({_hazard_figure(stats)}): "
                            f"the traffic does not interact, so ghosts could change nothing; use denser or slower "
                            f"background traffic")
    stats.wall_time = time.perf_counter() - t_wall
    return stats


def _run_episode(run: _Collect, sim: Simulation, driver: EgoDriver, episode: int, max_steps: int) -> tuple[str, int]:
    """Drive one episode until the job's quota is met (``"done"``), half of its egos or more have been in a
    collision in a rollout (``"crashed"``), or ``max_steps`` are spent (``"time"``). Returns why, and the
    steps it ran."""
    job, cfg, need, stats, control = run.job, run.cfg, run.need, run.stats, run.control
    s = cfg.sampling
    h, hs, ss, cs = s.history_len, cfg.history_stride, cfg.sample_stride, cfg.critical_stride
    warm_steps = int(round(cfg.sim.warmup / cfg.sim.step_length))
    # recording starts early enough to have a full history at the first sample
    first_record = max(0, warm_steps - (h - 1) * hs - hs)
    step, settled = 0, False
    pending: list[Pending] = []  # scenes of the last sample step, waiting for their realised motion
    while any(v > 0 for v in need.values()) or pending:
        if step >= max_steps:
            return "time", step
        if control is not None and not pending and _crashed_half(sim, driver):
            return "crashed", step
        step += 1
        record = step >= first_record and step % hs == 0
        sim.step(record)
        if pending:  # the steer at t is the yaw rate realised from t to t + dt
            n_new = _label_pending(sim, cfg, pending, run.buffers, need)
            pending = []
            _flush(run.buffers, run.sink, cfg.shard_rows)
            if run.progress is not None and n_new:
                run.progress(n_new)
        if sim.time < cfg.sim.expert_from:
            driver.egos()  # a scenario whose egos the expert cannot drive fails at once
            continue
        t0 = time.perf_counter()
        drive = driver.drive()
        stats.expert_time += time.perf_counter() - t0
        if control is not None and drive is not None and step >= warm_steps:
            control(SceneStep(sim, cfg, run.raster, run.network, drive), record)
        regular = step % ss == 0
        if step < warm_steps or not (regular or (cs and step % cs == 0)) or sim.record_index < h - 1:
            continue
        if not settled:  # warm-up lasts at least sim.warmup and until every vehicle is inserted
            settled = not sim.pending_insertions()
            if not settled:
                continue
        if not run.checked:
            _check_usable(sim, driver.ego_types, sim.scenario.sumocfg)
            run.checked = True
        if drive is None:
            continue
        only = None if regular else critical(drive.decision)
        if only is not None and not only.any():
            continue
        live = getattr(control, "ghosts_of", None) if cfg.rollout.ghosts == "tracks" else None
        pending = _sample_step(Step(sim, cfg, run.raster, run.network, drive, job=job, rng=run.rng, stats=stats,
                                    episode=episode, live_ghosts=live), need, only)
    return "done", step


def _crashed_half(sim: Simulation, driver: EgoDriver) -> bool:
    """Half of the episode's egos or more have been in a collision (they are out of sampling for good)."""
    known = driver.known
    return bool(known) and 2 * sum(1 for v in sim.collided_vehicles if v in known) >= len(known)


def _flush(buffers: dict[Partition, Rows], sink: SinkFn, at_least: int) -> None:
    """Hand every partition's buffered rows to ``sink`` once it holds ``at_least`` rows (1: all that are left)."""
    for part, rows in buffers.items():
        if rows["sample_id"] and len(rows["sample_id"]) >= at_least:
            sink(part, rows)
            buffers[part] = _empty_rows()


def _quota_not_met(job: Job, cfg: DatasetConfig, need: dict[Partition, int], stats: JobStats, crashed: int = 0,
                   egos: int = 0) -> ScenarioError:
    """The one-line error of a job that ran to ``sim.max_sim_time`` short of its quota. In a rollout
    (``crashed``: the egos that a policy drove into a collision over the job's episodes, left out of
    sampling from then on) it names the policy, not the scenario."""
    short = ", ".join(f"n_normal={k} n_ghost={g}: {v} missing" for (k, g), v in sorted(need.items()) if v > 0)
    if crashed:
        runs = f" in {stats.episodes} episodes" if stats.episodes > 1 else ""
        if not cfg.rollout.run:  # the expert with perturb's noise crashed them
            return ScenarioError(
                f"job {job.name}: quota not met after sim.max_sim_time = {cfg.sim.max_sim_time:g} s ({short}): "
                f"the perturbed expert drove {crashed} of the {egos} egos into a collision{runs}, and an ego in a "
                f"collision is left out of sampling; raise sim.max_sim_time, perturb less (a lower perturb.share, "
                f"a higher perturb.brake_scale) or ask for fewer samples (splits.{job.split}.samples_per_partition)")
        return ScenarioError(
            f"job {job.name}: quota not met after sim.max_sim_time = {cfg.sim.max_sim_time:g} s ({short}): the "
            f"policy drove {crashed} of the {egos} egos into a collision{runs}, and an ego in a collision is left "
            f"out of sampling; raise sim.max_sim_time, roll out a safer policy (a later DAgger round, a larger "
            f"--beta0) or ask for fewer samples (--samples)")
    return ScenarioError(
        f"job {job.name}: quota not met after sim.max_sim_time = {cfg.sim.max_sim_time:g} s ({short}); "
        f"the scenario has too few egos with enough neighbours within R = {cfg.sampling.obs_range:g} m "
        f"({_hazard_figure(stats)}) — raise sim.max_sim_time or sampling.obs_range, or ask for fewer samples")


def _count_run(stats: JobStats, sim: Simulation, driver: EgoDriver, steps: int) -> None:
    """An episode's figures added to ``stats``: steps, incidents (all, and the egos'), actuation, flips,
    events (a job of several episodes sums them; ``max_unrealised`` is the largest)."""
    stats.steps += steps
    stats.sim_time += sim.time
    stats.collisions += sim.collisions
    stats.teleports += sim.teleports
    stats.incident_vehicles += len(sim.incident_vehicles)
    egos = driver.known
    stats.ego_collisions += sum(1 for v in sim.collided_vehicles if v in egos)
    stats.ego_teleports += sum(1 for v in sim.teleported_vehicles if v in egos)
    stats.control_steps += sim.control_steps
    stats.unrealised_steps += sim.unrealised_steps
    stats.max_unrealised = max(stats.max_unrealised, sim.max_unrealised)
    stats.flip_steps += driver.flips.flips
    for total, counts in ((stats.events, driver.events.stats.triggered), (stats.events_dropped, driver.events.stats.dropped)):
        for kind, n in counts.items():
            total[kind] = total.get(kind, 0) + n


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
class Step(SceneStep):
    """A sample step of a job: the scene step, and the job, its generator (ghosts, shuffles) and counts."""

    job: Job
    rng: np.random.Generator
    stats: JobStats
    episode: int = 0  # the job's SUMO run (rollouts: see run_job)
    live_ghosts: Callable[[str, np.ndarray, int], Ghosts] | None = None  # a rollout's ghost tracks by ego:
    #   (vehicle id, pose (3,), h) -> its ghosts in view (rollout.ghosts = "tracks": MixtureControl.ghosts_of)


@dataclass
class Pending:
    """The rows of one scene before its steer is known: the yaw rate from t to t + dt, read after
    the next SUMO step."""

    ego_id: str
    yaw: float  # [rad] world yaw at t
    speed: float  # [m/s] over ground at t
    rows: list[tuple[Partition, dict]]


def critical(decision: Decision) -> np.ndarray:
    """(E,) bool: the egos whose expert brakes hard or is in an emergency (critical-state sampling: every
    ``sampling.critical_every`` history intervals, or a rollout's ``rollout.critical_interval``)."""
    return is_critical(decision.brake, decision.mode)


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
        sc = scene_of(step, e, int(ego), usable, open_parts, need)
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
    hists = np.split(agent_hist(hist, slots[np.concatenate([sc.agents for sc in scenes])], hist.order(),
                                 poses[owner]), np.cumsum(counts)[:-1])
    statics = step.raster.static(poses)
    pending = []
    for k, sc in enumerate(scenes):
        sc.hist, sc.static, sc.speed = hists[k], statics[k], float(frame.speed[sc.ego])
        pending.append(Pending(sc.ego_id, float(sc.pose[2]), sc.speed, _make_scene(step, sc)))
    return pending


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


def _scene_ghosts(step: Step, sc: Scene, agent_size: np.ndarray, n: int) -> Ghosts:
    """The scene's n ghosts: in a rollout with ``rollout.ghosts = "tracks"``, first the ghost tracks its
    ego meets in view now (the states the policy drove with them, oldest first); the rest drawn from the
    local traffic around the ego (rlrn_data.ghosts), as the dataset draws them."""
    cfg, s = step.cfg, step.cfg.sampling
    h = s.history_len
    live = step.live_ghosts(sc.ego_id, sc.pose, h) if step.live_ghosts is not None else None
    have = Ghosts(live.hist[:n], live.size[:n], live.kind[:n], live.placement[:n]) if live is not None else None
    m = n - (len(have.kind) if have is not None else 0)
    if m == 0:
        ghosts = have if have is not None else Ghosts(np.zeros((0, h, 5)), np.zeros((0, 2)), (), ())
    else:
        mix = draw_mix(m, cfg.ghosts, step.rng)
        ctx = ghost_context(step, sc, agent_size[1:], lanes="lane" in mix[1])
        ghosts = sample_ghosts(m, ctx, cfg.ghosts, s.obs_range, h, s.history_interval,
                               (cfg.raster.vehicle_length, cfg.raster.vehicle_width), step.rng, mix,
                               substeps=cfg.history_stride)
        if have is not None and have.kind:
            ghosts = Ghosts(np.concatenate([have.hist, ghosts.hist]), np.concatenate([have.size, ghosts.size]),
                            have.kind + tuple(ghosts.kind), have.placement + tuple(ghosts.placement))
    for kd, pl in zip(ghosts.kind, ghosts.placement):
        step.stats.kinds[kd] = step.stats.kinds.get(kd, 0) + 1
        step.stats.placements[pl] = step.stats.placements.get(pl, 0) + 1
    return ghosts


def fooled_decisions(drive: Drive, e: int, ghosts: Ghosts, cfg: DatasetConfig) -> tuple[Decision, int]:
    """The expert of the drive's ego ``e`` again, with the first g = 1..G ghosts treated as real
    (:func:`~rlrn_data.agents.observation.with_ghosts`), with the same PID state. Returns (a Decision of G
    rows, the real count: a hazard index at or above it is a ghost)."""
    n_ghost = len(ghosts.kind)
    w = cfg.expert.accel_window
    now = ghosts.hist[:, -1]
    g_accel = speed_change(now[:, 2:4], ghosts.hist[:, -1 - w, 2:4], w * cfg.sampling.history_interval)
    fooled = with_ghosts(drive.obs, e, ghost_boxes(now, ghosts.size), now[:, 2:4], g_accel, range(1, n_ghost + 1),
                         cfg.sampling.route_spacing, cfg.expert)
    return (decide(fooled, drive.before.take(np.full(n_ghost, e)), cfg.expert, cfg.sim.step_length, cfg.labels),
            int(drive.obs.mask[e].sum()))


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
        bases.append(raster.add_boxes(bases[-1], ghost_boxes(ghosts.hist[g: g + 1, -1], ghosts.size[g: g + 1]), ego_box))
    step.stats.scenes += 1
    run = f"-e{step.episode}" if step.episode else ""  # episode 0 keeps the ids of a build without episodes
    scene_id = f"{job.split}-s{job.seed}{run}-t{sim.step_index}-{sc.ego_id}"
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
