"""Closed loop: a driver at the wheel of egos of a SUMO run, ghosts that persist, and what happened.

One *episode* is one SUMO run of the dataset's scenario with a seed. It steps exactly as a
collector job does (:func:`rlrn_data.collector.run_job`): SUMO's own model drives until
``sim.expert_from``, then the expert drives every ego. At the first history step after
``sim.warmup`` with every vehicle inserted (the *handover*), the first ``loop.egos`` usable egos
(by id) pass to the driver under test for ``loop.duration`` seconds; the other egos keep the expert.

**Drivers** (:data:`DRIVERS`):

* ``expert`` — the rule-based expert on the real vehicles: the reference. Lateral control is SUMO's
  (LC2013), as in the dataset.
* ``fooled-expert`` — the same expert with the ego's ghosts taken for real vehicles, with its own
  PID state: the harm ghosts can do in the loop.
* ``policy`` — a learned model, through a callable ``policy(inputs) -> (B, 3)`` actions (steer,
  throttle, brake) that the caller provides (:mod:`rlrn_model.drive` wraps a trained run). It sees
  each ego through the collector's own scene code: :func:`rlrn_data.collector._scene_of` picks the
  ego's real neighbours within R (the expert's hazard first, then the nearest, ``loop.neighbours`` of
  them), :func:`rlrn_data.collector.scene_base` draws the BEV base, the ghosts are added to it with
  ``add_boxes`` and every agent gets its history line with ``agent_images`` — the calls that write a
  dataset row, so the same state gives the same row (``tests/rlrn_data/test_loop.py`` checks this
  against a built dataset). The policy acts on the history's grid (every
  ``sampling.history_interval``, when the newest history state is the current one, as in every
  training row) and its command is held for the SUMO steps in between. All egos of a step go to the
  policy in one batch.

**Actuation.** Every driver's throttle and brake go through the expert's actuator
(:meth:`~rlrn_data.sim.Simulation.apply_control`). A policy's **steer** maps to lane keeping and
lane changes in one of two ways (``loop.steer``):

* ``sumo`` (the default): lane keeping, and SUMO's LC2013 changes lanes for the policy's ego as it
  does for the expert's (and did in the dataset); the steer is scored against the realised one
  (``steer_error``) but moves nothing. Why the default: the steer of a lane change is small (its
  bicycle-model peak is about 0.007 at 25 m/s over a 3 s change) and the quick models' steer is off
  by 0.004 (baseline) to 0.010 (rlrn-t) on average in the loop, so a steer-driven lane change
  follows the noise: on ``default`` the ``lanes`` mapping asked rlrn-t's ego for a lane change every
  1.4 s and baseline's every 4 s. The closed loop
  then compares what ghosts act on, the pedals, with the lateral behaviour held equal.
* ``lanes`` (:func:`lateral_step`): SUMO keeps the lane; the steer, less the steer that the lane's
  curvature needs, is dead-reckoned into a lateral offset (bicycle model, with a leak
  ``lateral.leak_time``); when the offset passes ``lateral.offset_threshold`` (half a lane), the ego
  asks SUMO for a lane change to that side (``changeLaneRelative``; SUMO makes it when it is safe)
  and the offset restarts. SUMO's own lane changes for that ego are limited to the strategic ones
  its route needs (:data:`~rlrn_data.sim.LANE_CHANGE_STRATEGIC_ONLY`).

**Ghost tracks** (:class:`GhostTracks`). Per ego, births are a Poisson process of rate
``ghosts.rate`` on the history grid, each ghost living a log-normal time (median
``ghosts.lifetime_median``), at most ``ghosts.max_alive`` at once. A ghost is born exactly as a
dataset ghost is drawn (:func:`rlrn_data.ghosts.sample_ghosts` with the dataset's placements, kinds
and context), with its h-state history; from then on it moves by its own kinematics: the constant
acceleration and yaw rate of its last history step, in the world frame, blind to the traffic. It
appears in its ego's neighbour list and BEV (and to the fooled expert) while within R of the ego.
The schedule (birth steps, lifetimes) comes from a generator seeded by (episode seed, ego rank) and
each birth's draws from one seeded by (episode seed, ego rank, birth number): every driver meets the
same ghosts, placed relative to where its ego is at the birth. ``ghosts="none"`` draws nothing.

**Measured** (:class:`EpisodeLog`, per driven ego and SUMO step): speed, realised acceleration, the
command, the *shadow expert*'s command (the expert on the real state, with its own PID state, for
every driver), the speed limit, the follower's time to collision, and the collisions the ego was in
(SUMO's collision check is on; teleports are off in the loop, ``--time-to-teleport -1``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .agents.expert import ExpertState, decide
from .agents.observation import make_observation
from .collector import Drive, EgoDriver, Job, JobStats, Step, _agent_hist, _scene_of, scene_base
from .config import DatasetConfig
from .errors import ConfigError, ScenarioError
from .geometry import ego_to_world, states_in_frame, world_to_ego, wrap_angle
from .ghosts import SceneContext, draw_mix, sample_ghosts
from .labels import steer_from_yaw_rate, yaw_rate_of_steer
from .network import RoadNetwork
from .raster import BevRasterizer
from .scenario import resolve_scenario
from .sim import LANE_CHANGE_STRATEGIC_ONLY, Simulation

DRIVERS = ("expert", "fooled-expert", "policy")
GHOST_MODES = ("none", "on")
STEER_MODES = ("sumo", "lanes")
FOLLOWER_REACH = 200.0  # [m] the follower is looked for this far back


@dataclass(frozen=True)
class GhostTrackConfig:
    """Ghosts that persist in the loop; placements and kinds are the dataset's (``ghosts``)."""

    rate: float = 0.2  # [1/s] births per ego and second (a Poisson process on the history grid)
    lifetime_median: float = 2.0  # [s] median of the log-normal lifetime
    lifetime_sigma: float = 0.5  # [-] std of the lifetime's logarithm
    max_alive: int = 2  # [ghosts] per ego at once (the dataset's largest n_ghost); a birth beyond is skipped


@dataclass(frozen=True)
class LateralConfig:
    """From a policy's steer to lane keeping and lane changes (:func:`lateral_step`)."""

    offset_threshold: float = 1.6  # [m] dead-reckoned lateral offset that asks for a lane change (half a lane)
    leak_time: float = 4.0  # [s] the dead-reckoned heading and offset decay with this time constant
    hold: float = 5.0  # [s] a requested lane change holds the new lane this long (changeLaneRelative)


@dataclass(frozen=True)
class LoopConfig:
    """One closed-loop setting; the dataset's config gives the scenario, expert, ghosts and BEV."""

    duration: float = 120.0  # [s] driven by the driver under test per episode, after the handover
    egos: int = 1  # [vehicles] the first this many usable egos (by id) pass to the driver
    neighbours: int = 3  # [vehicles] real neighbours a policy sees (the training N_v)
    steer: str = "sumo"  # how a policy's steer acts: sumo (lane keeping, SUMO's lane changes) | lanes (see above)
    ghosts: GhostTrackConfig = field(default_factory=GhostTrackConfig)
    lateral: LateralConfig = field(default_factory=LateralConfig)

    def check(self) -> None:
        if self.steer not in STEER_MODES:
            raise ConfigError(f"loop.steer = {self.steer!r} is not a steer mapping (known: {', '.join(STEER_MODES)})")
        for name, value, ok, allowed in (
            ("duration", self.duration, 0 < self.duration < 1e6, "> 0 s, finite"),
            ("egos", self.egos, self.egos >= 1, ">= 1"),
            ("neighbours", self.neighbours, self.neighbours >= 0, ">= 0"),
            ("ghosts.rate", self.ghosts.rate, 0 <= self.ghosts.rate < 1e6, ">= 0 per s, finite"),
            ("ghosts.lifetime_median", self.ghosts.lifetime_median, 0 < self.ghosts.lifetime_median < 1e6,
             "> 0 s, finite"),
            ("ghosts.lifetime_sigma", self.ghosts.lifetime_sigma, 0 <= self.ghosts.lifetime_sigma < 10, "[0, 10)"),
            ("ghosts.max_alive", self.ghosts.max_alive, self.ghosts.max_alive >= 1, ">= 1"),
            ("lateral.offset_threshold", self.lateral.offset_threshold, 0 < self.lateral.offset_threshold < 1e6,
             "> 0 m, finite"),
            ("lateral.leak_time", self.lateral.leak_time, 0 < self.lateral.leak_time < 1e9, "> 0 s, finite"),
        ):
            if not ok:
                raise ConfigError(f"loop.{name} = {value!r} is out of range (allowed: {allowed})")


# -- steer -> lane keeping and lane changes ----------------------------------------------------


def path_curvature(path: np.ndarray, spacing: float) -> np.ndarray:
    """Signed curvature [1/m] (positive: the path bends left) of the first stretch of each planned
    path, from the heading change between its first and third segment. Shapes: (E, P, 2) -> (E,)."""
    p = np.asarray(path, dtype=np.float64)
    if p.shape[1] < 4:
        return np.zeros(len(p))
    seg = np.diff(p[:, :4], axis=1)
    heading = np.arctan2(seg[..., 1], seg[..., 0])
    return wrap_angle(heading[:, 2] - heading[:, 0]) / (2.0 * spacing)


def lateral_step(steer: np.ndarray, speed: np.ndarray, curvature: np.ndarray, heading: np.ndarray,
                 offset: np.ndarray, dt: float, cfg: LateralConfig, labels) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One control period of the steer mapping, batched over E egos.

    The yaw rate the steer asks for (:func:`rlrn_data.labels.yaw_rate_of_steer`) less the one the
    lane's curvature needs (``speed x curvature``) turns a dead-reckoned heading (relative to the
    lane) [rad]; the heading moves a dead-reckoned lateral offset [m], positive to the left. Both
    decay by ``exp(-dt / leak_time)``, so a small bias never adds up to a lane change. Where
    ``|offset| > offset_threshold`` the request is +1 (left) or -1 (right) and heading and offset
    restart at 0; elsewhere 0 (keep the lane).

    Shapes: steer, speed [m/s], curvature [1/m], heading, offset (E,) -> request (E,) int in {-1, 0, 1},
    heading (E,), offset (E,).
    """
    v = np.asarray(speed, dtype=np.float64)
    excess = yaw_rate_of_steer(np.asarray(steer, dtype=np.float64), v, labels) - v * np.asarray(curvature)
    keep = math.exp(-dt / cfg.leak_time)
    heading = (np.asarray(heading, dtype=np.float64) + excess * dt) * keep
    offset = (np.asarray(offset, dtype=np.float64) + v * np.sin(heading) * dt) * keep
    request = np.where(offset > cfg.offset_threshold, 1, np.where(offset < -cfg.offset_threshold, -1, 0))
    moved = request != 0
    heading = np.where(moved, 0.0, heading)
    offset = np.where(moved, 0.0, offset)
    return request.astype(np.int64), heading, offset


# -- ghost tracks ---------------------------------------------------------------------------------


@dataclass
class GhostTrack:
    """One ghost in the world frame: its recorded states on the history grid (oldest first, the last
    the current one at record steps), and its motion parameters. Shapes: pos (h', 2) [m], yaw (h',)
    [rad], speed (h',) [m/s]; now_* the state at the current SUMO step."""

    born: float  # [s]
    dies: float  # [s]
    kind: str
    placement: str
    size: np.ndarray  # (2,) [m] length, width
    accel: float  # [m/s^2] along its heading
    yaw_rate: float  # [rad/s]
    pos: np.ndarray
    yaw: np.ndarray
    speed: np.ndarray
    now_pos: np.ndarray
    now_yaw: float
    now_speed: float

    def move(self, dt: float) -> None:
        """One SUMO step of its own kinematics (constant acceleration and yaw rate; speed >= 0)."""
        v0 = self.now_speed
        v1 = max(v0 + self.accel * dt, 0.0)
        yaw_mid = self.now_yaw + 0.5 * self.yaw_rate * dt
        self.now_pos = self.now_pos + 0.5 * (v0 + v1) * dt * np.array([math.cos(yaw_mid), math.sin(yaw_mid)])
        self.now_yaw = float(wrap_angle(self.now_yaw + self.yaw_rate * dt))
        self.now_speed = v1

    def record(self, h: int) -> None:
        """Append the current state to its history (kept to the last h)."""
        self.pos = np.vstack([self.pos, self.now_pos])[-h:]
        self.yaw = np.append(self.yaw, self.now_yaw)[-h:]
        self.speed = np.append(self.speed, self.now_speed)[-h:]


def track_from_sample(hist: np.ndarray, size: np.ndarray, kind: str, placement: str, pose: np.ndarray,
                      now: float, lifetime: float, interval: float) -> GhostTrack:
    """A track from a dataset ghost: its history (h, 5) in the ego frame of ``pose`` (3,) at ``now``
    [s]; the motion parameters are those of its last history step."""
    pos = ego_to_world(hist[:, :2], pose)
    yaw = wrap_angle(hist[:, 4] + pose[2])
    speed = np.hypot(hist[:, 2], hist[:, 3])
    accel = float((speed[-1] - speed[-2]) / interval) if len(speed) > 1 else 0.0
    yaw_rate = float(wrap_angle(yaw[-1] - yaw[-2]) / interval) if len(yaw) > 1 else 0.0
    return GhostTrack(now, now + lifetime, kind, placement, np.asarray(size, np.float64), accel, yaw_rate,
                      pos, yaw, speed, pos[-1].copy(), float(yaw[-1]), float(speed[-1]))


class GhostTracks:
    """The ghosts of the driven egos (rank r = the ego's place in the driven list), their schedule
    and their motion (see the module docstring)."""

    def __init__(self, cfg: GhostTrackConfig, seed: int, ranks: int, enabled: bool, interval: float):
        self.cfg, self.seed, self.enabled, self.interval = cfg, seed, enabled, interval
        self.schedule = [np.random.default_rng([seed, r, 0x6057]) for r in range(ranks)]
        self.births = [0] * ranks
        self.alive: list[list[GhostTrack]] = [[] for _ in range(ranks)]
        self.born_total = 0

    def due(self, rank: int, now: float) -> tuple[float, int] | None:
        """At a history step: whether ego ``rank`` gets a ghost now; (lifetime [s], birth number) or
        None. Drawn whether or not ghosts are enabled or room is left, so the schedule is a
        function of the seed alone."""
        g = self.schedule[rank]
        born = g.random() < 1.0 - math.exp(-self.cfg.rate * self.interval)
        life = float(self.cfg.lifetime_median * math.exp(self.cfg.lifetime_sigma * g.standard_normal()))
        if not born:
            return None
        k = self.births[rank]
        self.births[rank] += 1
        self.alive[rank] = [t for t in self.alive[rank] if t.dies > now]
        if not self.enabled or len(self.alive[rank]) >= self.cfg.max_alive:
            return None
        return life, k

    def birth_rng(self, rank: int, k: int) -> np.random.Generator:
        return np.random.default_rng([self.seed, rank, k, 0xB127])

    def add(self, rank: int, track: GhostTrack) -> None:
        self.alive[rank].append(track)
        self.born_total += 1

    def step(self, now: float, dt: float, record: bool, h: int) -> None:
        for tracks in self.alive:
            tracks[:] = [t for t in tracks if t.dies > now]
            for t in tracks:
                if t.born < now:
                    t.move(dt)
                if record and t.born < now:
                    t.record(h)

    def visible(self, rank: int, pose: np.ndarray, obs_range: float) -> list[GhostTrack]:
        """The ego's live ghosts within R of it now, oldest first."""
        out = []
        for t in self.alive[rank]:
            d = world_to_ego(t.now_pos, pose)
            if math.hypot(d[0], d[1]) <= obs_range:
                out.append(t)
        return out


# -- one episode ------------------------------------------------------------------------------------


@dataclass
class EpisodeLog:
    """What happened to the driven egos, one entry per ego and SUMO step after the handover.

    Per step arrays (lists, one value per driven ego present): ``ego`` rank, ``t`` [s], ``speed``
    [m/s], ``accel`` [m/s^2] realised in the step before, ``limit`` [m/s], ``throttle``/``brake``/
    ``steer`` the command, ``expert_throttle``/``expert_brake`` the shadow expert's, ``decided`` True
    where the driver chose a new command this step, ``ttc`` [s] of the follower (inf: not closing),
    ``ghosts`` live ghosts in range, ``realised_steer`` the bicycle-model steer of the yaw rate over
    the step before. ``collisions``: (rank, role, other) with role ``victim`` (hit from behind by a
    follower, or side-swiped) or ``collider``, each pair once per episode."""

    seed: int
    driver: str
    ghosts: str
    dt: float
    egos: list[str]
    steps: dict[str, list] = field(default_factory=lambda: {k: [] for k in (
        "ego", "t", "speed", "accel", "limit", "throttle", "brake", "steer", "expert_throttle", "expert_brake",
        "decided", "ttc", "ghosts", "realised_steer")})
    collisions: list[tuple[int, str, str]] = field(default_factory=list)
    lane_change_requests: int = 0
    ghosts_born: int = 0
    teleports: int = 0
    sim_steps: int = 0
    policy_time: float = 0.0  # [s] wall time in the policy's forward passes
    loop_time: float = 0.0  # [s] wall time of the steps after the handover
    frames: list[np.ndarray] = field(default_factory=list)

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: np.asarray(v) for k, v in self.steps.items()}


PolicyFn = Callable[[dict[str, np.ndarray]], np.ndarray]
FrameFn = Callable[[np.ndarray, dict], np.ndarray]  # (BEV c_0 (H, W, 3), what happened) -> a video frame


def policy_inputs(rows: list[dict]) -> dict[str, np.ndarray]:
    """A batch as a model reads it (``rlrn_model.runs.MODEL_KEYS``) from per-ego rows, agents padded:
    agent_hist (B, N, h, 5) float32, agent_mask (B, N) bool, bev (B, N, H, W, 3) uint8, route (B, P, 2)
    float32, route_command (B,) int64."""
    n = max(len(r["agent_hist"]) for r in rows)
    b = len(rows)
    h = rows[0]["agent_hist"].shape[1]
    hw = rows[0]["bev"].shape[1:]
    hist = np.zeros((b, n, h, 5), np.float32)
    bev = np.zeros((b, n, *hw), np.uint8)
    mask = np.zeros((b, n), bool)
    for i, r in enumerate(rows):
        k = len(r["agent_hist"])
        hist[i, :k], bev[i, :k], mask[i, :k] = r["agent_hist"], r["bev"], True
    return {"agent_hist": hist, "agent_mask": mask, "bev": bev,
            "route": np.stack([r["route"] for r in rows]).astype(np.float32),
            "route_command": np.array([r["route_command"] for r in rows], np.int64)}


class Episode:
    """One closed-loop episode (see the module docstring); :meth:`run` returns its :class:`EpisodeLog`."""

    def __init__(self, cfg: DatasetConfig, loop: LoopConfig, seed: int, driver: str, ghosts: str,
                 policy: PolicyFn | None = None, observe: Callable[[int, str, dict], None] | None = None,  # (step, ego, row)
                 frame_fn: FrameFn | None = None, video_seconds: float = 0.0, progress: Callable[[int], None] | None = None,
                 name: str | None = None):
        if driver not in DRIVERS:
            raise ConfigError(f"unknown driver {driver!r} (known: {', '.join(DRIVERS)})")
        if ghosts not in GHOST_MODES:
            raise ConfigError(f"--ghosts {ghosts!r} is not a ghost mode (known: {', '.join(GHOST_MODES)}, both)")
        if driver == "policy" and policy is None:
            raise ConfigError("the policy driver needs a policy")
        loop.check()
        self.cfg, self.loop, self.seed, self.driver, self.ghost_mode = cfg, loop, seed, driver, ghosts
        self.policy, self.observe, self.frame_fn, self.progress = policy, observe, frame_fn, progress
        self.name = name or driver  # shown in the video (e.g. the model's name)
        self.video_frames = int(round(video_seconds / cfg.sampling.history_interval))
        self._rows: dict[str, dict] = {}

    def run(self) -> EpisodeLog:
        cfg, loop = self.cfg, self.loop
        s = cfg.sampling
        scenario = resolve_scenario(cfg.sim.scenario)
        network = RoadNetwork.from_file(scenario.net_file)
        raster = BevRasterizer(network, cfg.raster)
        dt = cfg.sim.step_length
        h, hs = s.history_len, cfg.history_stride
        warm_steps = int(round(cfg.sim.warmup / dt))
        first_record = max(0, warm_steps - (h - 1) * hs - hs)  # as a collector job records
        drive_steps = int(round(loop.duration / dt))
        max_handover = int(round(cfg.sim.max_sim_time / dt))
        log = EpisodeLog(self.seed, self.driver, self.ghost_mode, dt, [])
        job = Job("loop", self.seed, ())
        stats = JobStats()
        with Simulation(scenario, cfg, self.seed, teleports=False) as sim:
            expert = EgoDriver(sim, cfg)
            step, handover = 0, None
            driven: list[str] = []
            tracks: GhostTracks | None = None
            held: dict[str, tuple[float, float, float]] = {}
            fooled_state: dict[str, tuple[np.ndarray, int]] = {}
            lateral = {}
            lanes: dict[str, int] = {}
            seen_pairs: set[tuple[str, str]] = set()
            prev_yaw: dict[str, float] = {}
            t_loop = 0.0
            while handover is None or step < handover + drive_steps - 1:  # drive_steps steps from the handover on
                t0 = time.perf_counter()  # a step after the handover is timed whole: SUMO, expert, ghosts, policy
                step += 1
                record = step >= first_record and step % hs == 0
                sim.step(record)
                if sim.time < cfg.sim.expert_from:
                    expert.egos()
                    continue
                drive = expert.drive()  # the expert at every ego; the shadow expert of the driven ones
                if handover is None:
                    if step > max_handover:
                        raise ScenarioError(f"episode seed {self.seed}: no handover within sim.max_sim_time = "
                                            f"{cfg.sim.max_sim_time:g} s (fewer than {loop.egos} usable egos)")
                    if step < warm_steps or not record or sim.record_index < h - 1 or drive is None \
                            or sim.pending_insertions():
                        continue
                    driven = self._pick_egos(sim, drive, h)
                    if driven is None:
                        continue
                    handover = step
                    log.egos = list(driven)
                    tracks = GhostTracks(loop.ghosts, self.seed, len(driven), self.ghost_mode == "on",
                                         s.history_interval)
                    for vid in driven:
                        lateral[vid] = (0.0, 0.0)
                        lanes[vid] = sim.lane_index(vid)
                        if self.driver == "policy" and loop.steer == "lanes":
                            sim.set_lane_change_mode(vid, LANE_CHANGE_STRATEGIC_ONLY)
                self._count_collisions(sim, driven, seen_pairs, log)
                if drive is None:
                    continue
                tracks.step(sim.time, dt, record, h)
                row_of = {sim.frame.ids[i]: e for e, i in enumerate(drive.egos)}
                present = [(r, vid) for r, vid in enumerate(driven) if vid in row_of and vid in sim.index]
                step_ctx = Step(sim, job, cfg, raster, network, np.random.default_rng(0), stats, drive)
                if record:
                    self._births(step_ctx, tracks, present, row_of)
                decide_now = record if self.driver == "policy" else True
                commands = self._commands(step_ctx, tracks, present, row_of, decide_now, held, fooled_state, log)
                if commands:
                    idx = np.array([sim.index[vid] for _, vid in present], np.int64)
                    thr = np.array([commands[vid][1] for _, vid in present])
                    brk = np.array([commands[vid][2] for _, vid in present])
                    if self.driver != "expert":
                        sim.apply_control(idx, thr, brk)
                    if self.driver == "policy" and decide_now and loop.steer == "lanes":
                        self._lateral(sim, present, row_of, drive, commands, lateral, lanes, log)
                self._log(sim, drive, present, row_of, commands, decide_now, tracks, prev_yaw, log)
                if self.observe is not None and record and self.driver != "policy":  # a policy's rows are seen above
                    for r, vid in present:
                        row, ids = self.scene_row(step_ctx, row_of[vid], self._visible(sim, tracks, r, row_of[vid], drive),
                                                  np.random.default_rng([self.seed, r, sim.step_index]))
                        self.observe(sim.step_index, vid, {**row, "agent_ids": ids})
                if self.frame_fn is not None and record and present and present[0][0] == 0 \
                        and len(log.frames) < self.video_frames:
                    log.frames.append(self._frame(step_ctx, tracks, present[0][1], row_of, commands))
                t_loop += time.perf_counter() - t0
                if self.progress is not None:
                    self.progress(1)
            log.ghosts_born = tracks.born_total if tracks else 0
            log.teleports = sum(1 for v in sim.teleported_vehicles if v in set(driven))
            log.sim_steps = step
            log.loop_time = t_loop
        return log

    # -- pieces of a step -------------------------------------------------------------------------
    def _pick_egos(self, sim: Simulation, drive: Drive, h: int) -> list[str] | None:
        usable = sim.usable()
        ok = sorted(sim.frame.ids[i] for e, i in enumerate(drive.egos)
                    if usable[i] and not drive.paths[e].lane_id.startswith(":")
                    and sim.frame.ids[i] not in sim.incident_vehicles)
        if len(ok) < self.loop.egos:
            total = len(drive.egos)
            if total < self.loop.egos:
                raise ScenarioError(f"{sim.scenario.sumocfg}: {total} egos (vType {', '.join(self.cfg.sim.ego_vtypes)}) "
                                    f"are driving, fewer than --egos {self.loop.egos}")
            return None
        return ok[: self.loop.egos]

    def _count_collisions(self, sim, driven, seen, log) -> None:
        rank = {v: r for r, v in enumerate(driven)}
        for collider, victim in sim.step_collisions:
            if (collider, victim) in seen:
                continue
            if collider in rank:
                seen.add((collider, victim))
                log.collisions.append((rank[collider], "collider", victim))
            elif victim in rank:
                seen.add((collider, victim))
                log.collisions.append((rank[victim], "victim", collider))

    def _visible(self, sim, tracks: GhostTracks, r: int, e: int, drive: Drive) -> list[GhostTrack]:
        i = int(drive.egos[e])
        return tracks.visible(r, sim.frame.pose(i),
                              self.cfg.sampling.obs_range)

    def _ghost_states(self, tracks: list[GhostTrack], pose: np.ndarray) -> np.ndarray:
        """The current states (G, 5) of ghosts in an ego frame (x, y, vx, vy, theta)."""
        if not tracks:
            return np.zeros((0, 5))
        pos = np.stack([t.now_pos for t in tracks])
        return states_in_frame(pos, np.array([t.now_yaw for t in tracks]), np.array([t.now_speed for t in tracks]),
                               pose)

    def _births(self, step: Step, tracks: GhostTracks, present, row_of) -> None:
        sim, cfg = step.sim, step.cfg
        s = cfg.sampling
        for r, vid in present:
            due = tracks.due(r, sim.time)
            if due is None:
                continue
            life, k = due
            sc = self._scene(step, row_of[vid], cfg.sampling.obs_range)
            if sc is None:
                continue
            ctx = _context(step, sc)
            rng = tracks.birth_rng(r, k)
            mix = draw_mix(1, cfg.ghosts, rng)
            g = sample_ghosts(1, ctx, cfg.ghosts, s.obs_range, s.history_len, s.history_interval,
                              (cfg.raster.vehicle_length, cfg.raster.vehicle_width), rng, mix)
            tracks.add(r, track_from_sample(g.hist[0], g.size[0], g.kind[0], g.placement[0], sc.pose, sim.time,
                                            life, s.history_interval))

    def _scene(self, step: Step, e: int, k_max: int | None = None):
        """The collector's scene of the drive's ego ``e`` with up to ``loop.neighbours`` usable real
        neighbours within R (hazard first); a scene with fewer has them all."""
        sim = step.sim
        hist, slots = sim.history, sim.current_slots
        usable = sim.usable()
        ego = int(step.drive.egos[e])
        pose = sim.frame.pose(ego)
        dist = np.hypot(*world_to_ego(sim.frame.pos, pose).T)
        dist[ego] = np.inf
        n_usable = int((usable & (dist <= step.cfg.sampling.obs_range)).sum())
        k = min(self.loop.neighbours, n_usable)
        sc = _scene_of(step, e, ego, usable, [(k, 0)], {(k, 0): 1})
        if sc is None:
            return None
        sc.hist = _agent_hist(hist, slots[sc.agents], hist.order(), np.repeat(sc.pose[None], len(sc.agents), 0))
        sc.speed = float(sim.frame.speed[ego])
        return sc

    def scene_row(self, step: Step, e: int, ghosts: list[GhostTrack], rng: np.random.Generator) -> tuple[dict, list[str]]:
        """The model inputs of the drive's ego ``e`` now, as a dataset row would hold them (ego first,
        then its neighbours and ghosts shuffled together), and the agents' ids."""
        sc = self._scene(step, e)
        sc.static = step.raster.static(sc.pose[None])[0]
        route, base, ego_box = scene_base(step, sc)
        h = step.cfg.sampling.history_len
        g_hist = (np.stack([states_in_frame(t.pos, t.yaw, t.speed, sc.pose) for t in ghosts])
                  if ghosts else np.zeros((0, h, 5)))
        if ghosts:
            g_now = g_hist[:, -1]
            boxes = np.column_stack([g_now[:, :2], g_now[:, 4], np.stack([t.size for t in ghosts])])
            base = step.raster.add_boxes(base, boxes, ego_box)
        all_hist = np.concatenate([sc.hist, g_hist]).astype(np.float32)
        ids = [step.sim.frame.ids[i] for i in sc.agents] + [f"ghost{j}" for j in range(len(ghosts))]
        k = len(sc.agents)
        members = np.arange(1, len(all_hist))
        order = np.concatenate([[0], members[rng.permutation(len(members))]]).astype(np.int64)
        row = {"agent_hist": all_hist[order], "bev": step.raster.agent_images(base, all_hist[order][:, :, :2]),
               "route": route.astype(np.float32), "route_command": sc.command,
               "agent_is_ghost": order >= k}
        return row, [ids[i] for i in order]

    def _commands(self, step: Step, tracks: GhostTracks, present, row_of, decide_now: bool, held, fooled_state,
                  log: EpisodeLog) -> dict[str, tuple[float, float, float]]:
        sim, cfg, drive = step.sim, step.cfg, step.drive
        if not present:
            return {}
        dec = drive.decision
        if self.driver == "expert":
            return {vid: (0.0, float(dec.throttle[row_of[vid]]), float(dec.brake[row_of[vid]])) for _, vid in present}
        if self.driver == "fooled-expert":
            out = {}
            for r, vid in present:
                e = row_of[vid]
                i = int(drive.egos[e])
                pose = sim.frame.pose(i)
                ghosts = tracks.visible(r, pose, cfg.sampling.obs_range)
                gs = self._ghost_states(ghosts, pose)
                obs = drive.obs
                real = obs.mask[e]
                boxes = np.concatenate([obs.boxes[e, real], np.column_stack(
                    [gs[:, :2], gs[:, 4], np.stack([t.size for t in ghosts])]) if ghosts else np.zeros((0, 5))])
                vel = np.concatenate([obs.velocity[e, real], gs[:, 2:4]])
                accel = np.concatenate([obs.accel[e, real], [t.accel for t in ghosts]])  # a ghost's own, constant
                fobs = make_observation(obs.ego_speed[e: e + 1], obs.ego_size[e: e + 1], obs.speed_limit[e: e + 1],
                                        obs.path[e: e + 1], boxes[None], vel[None], np.ones((1, len(boxes)), bool),
                                        cfg.sampling.route_spacing, cfg.expert, accel[None])
                errors, count = fooled_state.get(vid, (drive.before.values[e], int(drive.before.count[e])))
                d = decide(fobs, ExpertState(errors[None], np.array([count])), cfg.expert, cfg.sim.step_length, cfg.labels)
                fooled_state[vid] = (d.state.values[0], int(d.state.count[0]))
                out[vid] = (0.0, float(d.throttle[0]), float(d.brake[0]))
            return out
        # a learned policy, on the history grid, one batch for all egos
        if decide_now:
            rows = []
            for r, vid in present:
                e = row_of[vid]
                i = int(drive.egos[e])
                pose = sim.frame.pose(i)
                ghosts = tracks.visible(r, pose, cfg.sampling.obs_range)
                rng = np.random.default_rng([self.seed, r, sim.step_index])
                row, ids = self.scene_row(step, e, ghosts, rng)
                rows.append(row)
                self._rows[vid] = row
                if self.observe is not None:
                    self.observe(sim.step_index, vid, {**row, "agent_ids": ids})
            t0 = time.perf_counter()
            action = np.asarray(self.policy(policy_inputs(rows)), np.float64)
            log.policy_time += time.perf_counter() - t0
            for k, (r, vid) in enumerate(present):
                held[vid] = (float(action[k, 0]), float(np.clip(action[k, 1], 0, 1)), float(np.clip(action[k, 2], 0, 1)))
        return {vid: held.get(vid, (0.0, 0.0, 0.0)) for _, vid in present}

    def _lateral(self, sim, present, row_of, drive, commands, lateral, lanes, log) -> None:
        cfg = self.cfg
        es = np.array([row_of[vid] for _, vid in present])
        idx = drive.egos[es]
        curv = path_curvature(drive.obs.path[es], cfg.sampling.route_spacing)
        steer = np.array([commands[vid][0] for _, vid in present])
        state = np.array([lateral[vid] for _, vid in present], np.float64).reshape(-1, 2)
        for k, (_, vid) in enumerate(present):  # SUMO moved the ego to another lane: the intent is spent
            lane = sim.lane_index(vid)
            if lane != lanes[vid]:
                state[k] = 0.0
                lanes[vid] = lane
        req, heading, offset = lateral_step(steer, sim.frame.speed[idx], curv, state[:, 0], state[:, 1],
                                            cfg.sampling.history_interval, self.loop.lateral, cfg.labels)
        for k, (_, vid) in enumerate(present):
            lateral[vid] = (float(heading[k]), float(offset[k]))
            if req[k]:
                sim.change_lane(vid, int(req[k]), self.loop.lateral.hold)
                log.lane_change_requests += 1

    def _log(self, sim, drive, present, row_of, commands, decided, tracks, prev_yaw, log: EpisodeLog) -> None:
        if not present:
            return
        dt = self.cfg.sim.step_length
        vids = [vid for _, vid in present]
        _, yaw, accel = sim.motion(vids)
        st = log.steps
        for k, (r, vid) in enumerate(present):
            e = row_of[vid]
            i = int(drive.egos[e])
            v = float(sim.frame.speed[i])
            fid, gap = sim.follower(vid, FOLLOWER_REACH)
            ttc = math.inf
            if fid and fid in sim.index:
                closing = float(sim.frame.speed[sim.index[fid]]) - v
                if closing > 0:
                    ttc = max(gap, 0.0) / closing
            pose = sim.frame.pose(i)
            yr = wrap_angle(yaw[k] - prev_yaw[vid]) / dt if vid in prev_yaw else 0.0
            prev_yaw[vid] = float(yaw[k])
            c = commands[vid]
            st["ego"].append(r)
            st["t"].append(sim.time)
            st["speed"].append(v)
            st["accel"].append(float(accel[k]))
            st["limit"].append(float(drive.obs.speed_limit[e]))
            st["steer"].append(c[0])
            st["throttle"].append(c[1])
            st["brake"].append(c[2])
            st["expert_throttle"].append(float(drive.decision.throttle[e]))
            st["expert_brake"].append(float(drive.decision.brake[e]))
            st["decided"].append(bool(decided))
            st["ttc"].append(ttc)
            st["ghosts"].append(len(tracks.visible(r, pose, self.cfg.sampling.obs_range)))
            st["realised_steer"].append(float(steer_from_yaw_rate(np.array([yr]), np.array([v]), self.cfg.labels)[0]))

    def _frame(self, step: Step, tracks: GhostTracks, vid: str, row_of, commands) -> np.ndarray:
        """One video frame of the first driven ego: its BEV c_0 as the policy sees it (drawn here for
        the experts), the ghosts' boxes in the ego frame, and the pedals."""
        sim, drive, cfg = step.sim, step.drive, step.cfg
        e = row_of[vid]
        i = int(drive.egos[e])
        pose = sim.frame.pose(i)
        ghosts = tracks.visible(0, pose, cfg.sampling.obs_range)
        row = self._rows.get(vid) if self.driver == "policy" else None
        if row is None:
            row, _ = self.scene_row(step, e, ghosts, np.random.default_rng(0))
        gs = self._ghost_states(ghosts, pose)
        boxes = (np.column_stack([gs[:, :2], gs[:, 4], np.stack([t.size for t in ghosts])]) if ghosts
                 else np.zeros((0, 5)))
        c = commands[vid]
        return self.frame_fn(row["bev"][0], {
            "driver": self.name, "ghost_mode": self.ghost_mode, "seed": self.seed, "t": sim.time,
            "speed": float(sim.frame.speed[i]), "steer": c[0], "throttle": c[1], "brake": c[2],
            "expert_throttle": float(drive.decision.throttle[e]), "expert_brake": float(drive.decision.brake[e]),
            "ghost_boxes": boxes})


def _context(step: Step, sc) -> SceneContext:
    """The ghost-sampling context of a scene, as the collector builds it (``_scene_ghosts``)."""
    cfg, s, frame = step.cfg, step.cfg.sampling, step.sim.frame
    in_ctx = sc.dist <= cfg.ghosts.context_range
    in_ctx[sc.ego] = True
    lane_idx = step.network.points_within(sc.pose[:2], s.obs_range)
    return SceneContext(
        ego_speed=sc.speed,
        context_heading=wrap_angle(frame.yaw[in_ctx] - sc.pose[2]),
        context_speed=frame.speed[in_ctx],
        neighbour_hist=sc.hist[1:],
        neighbour_size=frame.size[sc.agents[1:]],
        lane_points=world_to_ego(step.network.lane_points[lane_idx], sc.pose).reshape(-1, 2),
        lane_heading=wrap_angle(step.network.lane_point_heading[lane_idx] - sc.pose[2]),
        path=sc.path,
    )
