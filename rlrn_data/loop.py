"""Closed loop: a driver at the wheel of egos of a SUMO run, ghosts that persist, and what happened.

One *episode* is one SUMO run of the dataset's scenario with a seed. It steps exactly as a
collector job does (:func:`rlrn_data.collector.run_job`, with the same
:class:`~rlrn_data.egos.EgoDriver`): SUMO's own model drives until ``sim.expert_from``, then the
expert drives every ego. At the first history step after
``sim.warmup`` with every vehicle inserted (the *handover*), the first ``loop.egos`` usable egos
(by id) pass to the driver under test for ``loop.duration`` seconds; the other egos keep the expert.

**Drivers** (:mod:`rlrn_data.drivers`; any :class:`~rlrn_data.drivers.Driver`, or one of :data:`DRIVERS` by
name): ``act(step) -> {ego: Action}`` for the handed-over egos; a new driver is a class, not a branch here.

* ``expert`` — the rule-based expert on the real vehicles: the reference. Lateral control is SUMO's
  (LC2013), as in the dataset.
* ``fooled-expert`` — the same expert with the ego's ghosts taken for real vehicles, with its own
  PID state: the harm ghosts can do in the loop.
* ``policy`` — a learned model, through a callable ``policy(inputs) -> (B, 3)`` actions (steer,
  throttle, brake) that the caller provides (:mod:`rlrn_model.drive` wraps a trained run). It sees
  each ego through the scene builder the collector uses (:mod:`rlrn_data.scene`):
  :func:`~rlrn_data.scene.model_row` picks the ego's real neighbours within R (the expert's hazard
  first, then the nearest, ``loop.neighbours`` of them), draws the BEV base, adds the ghosts' boxes and
  gives every agent its history line — the calls that write a dataset row, so the same state gives the
  same row (``tests/rlrn_data/test_loop.py`` checks this against a built dataset). The policy acts on
  the history's grid (every ``sampling.history_interval``, when the newest history state is the
  current one, as in every training row) and its command is held for the SUMO steps in between. All
  egos of a step go to the policy in one batch.
* :class:`~rlrn_data.drivers.MixtureDriver` — DAgger's mixture of the expert and a policy.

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

**Ghost tracks** (:mod:`rlrn_data.ghost_tracks`): ghosts that persist, born as the dataset draws
them and moved by their own kinematics; every driver meets the same ones.

**Measured** (:class:`EpisodeLog`, per driven ego and SUMO step): speed, realised acceleration, the
command, the *shadow expert*'s command (the expert on the real state, with its own PID state, for
every driver), the speed limit, the follower's time to collision, the shadow expert's corridor leader
(its gap and closing speed, and whether it was among the agents of the driver's last model row), and
the collisions the ego was in, with their time (SUMO's collision check is on; teleports are off in
the loop, ``--time-to-teleport -1``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .config import DatasetConfig
from .drivers import (Driver, DriverStep, ExpertDriver, FooledExpertDriver, PolicyDriver, PolicyFn, ghost_births,
                      ghost_states, ghosts_in_path, policy_inputs)
from .egos import Drive, EgoDriver
from .errors import ConfigError, ScenarioError
from .geometry import wrap_angle
from .ghost_tracks import GhostTrack, GhostTrackConfig, GhostTracks
from .labels import steer_from_yaw_rate, yaw_rate_of_steer
from .network import RoadNetwork
from .raster import BevRasterizer
from .scenario import resolve_scenario
from .scene import SceneStep, ghost_boxes, model_row
from .sim import LANE_CHANGE_STRATEGIC_ONLY, Simulation

# GhostTrackConfig is a part of LoopConfig (``loop.ghosts``), so the loop's settings are importable from here
__all__ = ["DRIVERS", "Episode", "EpisodeLog", "GhostTrackConfig", "LoopConfig", "make_driver", "policy_inputs"]

DRIVERS = ("expert", "fooled-expert", "policy")
GHOST_MODES = ("none", "on")
STEER_MODES = ("sumo", "lanes")
FOLLOWER_REACH = 200.0  # [m] the follower is looked for this far back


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


# -- one episode ------------------------------------------------------------------------------------


@dataclass
class EpisodeLog:
    """What happened to the driven egos, one entry per ego and SUMO step after the handover.

    Per step arrays (lists, one value per driven ego present): ``ego`` rank, ``t`` [s], ``speed``
    [m/s], ``accel`` [m/s^2] realised in the step before, ``limit`` [m/s], ``throttle``/``brake``/
    ``steer`` the command, ``expert_throttle``/``expert_brake`` the shadow expert's, ``decided`` True
    where the driver chose a new command this step, ``ttc`` [s] of the follower (inf: not closing),
    ``ghosts`` live ghosts in range, ``ghost_in_path`` the ``kind/placement`` of the one of them in the ego's
    path, the one the expert would follow were they real (:func:`~rlrn_data.drivers.ghosts_in_path`: the
    nearest in its corridor within its look-ahead; "": none), ``ghost_in_path_gap`` [m] its bumper gap
    along the path (inf: none) and ``ghost_in_path_age`` [s] the time since its birth (nan: none),
    ``realised_steer`` the bicycle-model steer of the yaw rate over the step before, ``lead`` the SUMO id of
    the shadow expert's corridor leader ("": none), ``lead_gap`` [m] the bumper gap to it (inf: none) and
    ``lead_closing`` [m/s] the ego's speed less the leader's along the path (0: none), ``lead_seen`` 1 when
    that leader is among the agents of the driver's newest model row, 0 when not, -1 before the driver made
    one (the experts make none). ``collisions``: (rank, role, other, t [s]) with role
    ``victim`` (hit from behind by a follower, or side-swiped) or ``collider``, each pair once per episode."""

    seed: int
    driver: str
    ghosts: str
    dt: float
    egos: list[str]
    steps: dict[str, list] = field(default_factory=lambda: {k: [] for k in (
        "ego", "t", "speed", "accel", "limit", "throttle", "brake", "steer", "expert_throttle", "expert_brake",
        "decided", "ttc", "ghosts", "ghost_in_path", "ghost_in_path_gap", "ghost_in_path_age", "realised_steer",
        "lead", "lead_gap", "lead_closing", "lead_seen")})
    collisions: list[tuple[int, str, str, float]] = field(default_factory=list)
    lane_change_requests: int = 0
    ghosts_born: int = 0
    teleports: int = 0
    sim_steps: int = 0
    policy_time: float = 0.0  # [s] wall time in the policy's forward passes
    loop_time: float = 0.0  # [s] wall time of the steps after the handover
    frames: list[np.ndarray] = field(default_factory=list)

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: np.asarray(v) for k, v in self.steps.items()}


FrameFn = Callable[[np.ndarray, dict], np.ndarray]  # (BEV c_0 (H, W, 3), what happened) -> a video frame


def make_driver(name: str, policy: PolicyFn | None = None, steers: bool = False) -> Driver:
    """The driver of :data:`DRIVERS` called ``name`` (``policy`` for the ``policy`` one)."""
    if name not in DRIVERS:
        raise ConfigError(f"unknown driver {name!r} (known: {', '.join(DRIVERS)})")
    if name == "expert":
        return ExpertDriver()
    if name == "fooled-expert":
        return FooledExpertDriver()
    if policy is None:
        raise ConfigError("the policy driver needs a policy")
    return PolicyDriver(policy, steers)


@dataclass
class _Run:
    """The state of one running episode that the steps share."""

    sim: Simulation
    expert: EgoDriver
    raster: BevRasterizer
    network: RoadNetwork
    log: EpisodeLog
    driven: list[str] = field(default_factory=list)
    tracks: GhostTracks | None = None
    lateral: dict[str, tuple[float, float]] = field(default_factory=dict)
    lanes: dict[str, int] = field(default_factory=dict)
    seen_pairs: set[tuple[str, str]] = field(default_factory=set)
    prev_yaw: dict[str, float] = field(default_factory=dict)
    seen: dict[str, frozenset] = field(default_factory=dict)  # agent ids of each ego's newest model row


class Episode:
    """One closed-loop episode (see the module docstring); :meth:`run` returns its :class:`EpisodeLog`.

    ``driver``: a :class:`~rlrn_data.drivers.Driver`, or the name of one of :data:`DRIVERS` (``policy``
    with ``policy``). ``observe(step, ego, row)``: the model row of every driven ego at every history step."""

    def __init__(self, cfg: DatasetConfig, loop: LoopConfig, seed: int, driver: str | Driver, ghosts: str,
                 policy: PolicyFn | None = None, observe: Callable[[int, str, dict], None] | None = None,  # (step, ego, row)
                 frame_fn: FrameFn | None = None, video_seconds: float = 0.0, progress: Callable[[int], None] | None = None,
                 name: str | None = None):
        if isinstance(driver, str):
            driver = make_driver(driver, policy, steers=loop.steer == "lanes")
        if ghosts not in GHOST_MODES:
            raise ConfigError(f"--ghosts {ghosts!r} is not a ghost mode (known: {', '.join(GHOST_MODES)}, both)")
        loop.check()
        self.cfg, self.loop, self.seed, self.driver, self.ghost_mode = cfg, loop, seed, driver, ghosts
        self.observe, self.frame_fn, self.progress = observe, frame_fn, progress
        self.name = name or driver.kind  # shown in the video (e.g. the model's name)
        self.video_frames = int(round(video_seconds / cfg.sampling.history_interval))

    def run(self) -> EpisodeLog:
        cfg, loop = self.cfg, self.loop
        scenario = resolve_scenario(cfg.sim.scenario)
        network = RoadNetwork.from_file(scenario.net_file)
        dt, h, hs = cfg.sim.step_length, cfg.sampling.history_len, cfg.history_stride
        warm_steps = int(round(cfg.sim.warmup / dt))
        first_record = max(0, warm_steps - (h - 1) * hs - hs)  # as a collector job records
        drive_steps = int(round(loop.duration / dt))
        max_handover = int(round(cfg.sim.max_sim_time / dt))
        with Simulation(scenario, cfg, self.seed, teleports=False) as sim:
            run = _Run(sim, EgoDriver(sim, cfg), BevRasterizer(network, cfg.raster), network,
                       EpisodeLog(self.seed, self.driver.kind, self.ghost_mode, dt, []))
            step, handover, t_loop = 0, None, 0.0
            while handover is None or step < handover + drive_steps - 1:  # drive_steps steps from the handover on
                t0 = time.perf_counter()  # a step after the handover is timed whole: SUMO, expert, ghosts, policy
                step += 1
                record = step >= first_record and step % hs == 0
                sim.step(record)
                if sim.time < cfg.sim.expert_from:
                    run.expert.egos()
                    continue
                drive = run.expert.drive()  # the expert at every ego; the shadow expert of the driven ones
                if handover is None:
                    if step > max_handover:
                        raise ScenarioError(f"episode seed {self.seed}: no handover within sim.max_sim_time = "
                                            f"{cfg.sim.max_sim_time:g} s (fewer than {loop.egos} usable egos)")
                    if step < warm_steps or not record or sim.record_index < h - 1 or drive is None \
                            or sim.pending_insertions() or not self._hand_over(run, drive):
                        continue
                    handover = step
                self._count_collisions(sim, run.driven, run.seen_pairs, run.log)
                if drive is not None:
                    self._step(run, drive, record)
                t_loop += time.perf_counter() - t0
                if self.progress is not None:
                    self.progress(1)
            run.log.ghosts_born = run.tracks.born_total if run.tracks else 0
            run.log.teleports = sum(1 for v in sim.teleported_vehicles if v in set(run.driven))
            run.log.sim_steps = step
            run.log.loop_time = t_loop
            run.log.policy_time = getattr(self.driver, "policy_time", 0.0)
        return run.log

    # -- pieces of a step -------------------------------------------------------------------------
    def _hand_over(self, run: _Run, drive: Drive) -> bool:
        """Pass the first ``loop.egos`` usable egos to the driver; False while there are too few."""
        driven = self._pick_egos(run.sim, drive)
        if driven is None:
            return False
        run.driven, run.log.egos = driven, list(driven)
        run.tracks = GhostTracks(self.loop.ghosts, self.seed, self.ghost_mode == "on",
                                 self.cfg.sampling.history_interval)
        for vid in driven:
            run.lateral[vid] = (0.0, 0.0)
            run.lanes[vid] = run.sim.lane_index(vid)
            if self.driver.steers and self.loop.steer == "lanes":
                run.sim.set_lane_change_mode(vid, LANE_CHANGE_STRATEGIC_ONLY)
        return True

    def _step(self, run: _Run, drive: Drive, record: bool) -> None:
        """One SUMO step after the handover: ghosts, the driver's commands, their actuation, the log."""
        sim, cfg = run.sim, self.cfg
        run.tracks.step(sim.time, cfg.sim.step_length, record, cfg.sampling.history_len)
        row_of = {sim.frame.ids[i]: e for e, i in enumerate(drive.egos)}
        present = [(r, vid) for r, vid in enumerate(run.driven) if vid in row_of and vid in sim.index]
        scene = SceneStep(sim, cfg, run.raster, run.network, drive)
        if record:
            ghost_births(scene, run.tracks, present, row_of, self.loop.neighbours)
        rows: dict[str, tuple[dict, list[str]]] = {}

        def ghosts(r: int, vid: str) -> list[GhostTrack]:
            return run.tracks.visible(r, sim.frame.pose(int(drive.egos[row_of[vid]])), cfg.sampling.obs_range)

        def row(r: int, vid: str) -> tuple[dict, list[str]]:
            if vid not in rows:  # one shuffle per (episode, ego, step): every driver meets the same row
                rows[vid] = model_row(scene, row_of[vid], self.loop.neighbours, ghosts(r, vid),
                                      np.random.default_rng([self.seed, r, sim.step_index]))
            return rows[vid]

        commands = self.driver.act(DriverStep(scene, present, row_of, record, ghosts, row)) if present else {}
        if commands:
            applied = [vid for _, vid in present if not commands[vid].expert]  # the expert's own: applied already
            if applied:
                sim.apply_control(np.array([sim.index[vid] for vid in applied], np.int64),
                                  np.array([commands[vid].throttle for vid in applied]),
                                  np.array([commands[vid].brake for vid in applied]))
            if self.driver.steers and record and self.loop.steer == "lanes":
                self._lateral(run, present, row_of, drive, commands)
        run.seen.update((vid, frozenset(ids)) for vid, (_, ids) in rows.items())
        self._log(run, drive, present, row_of, commands)
        if self.observe is not None and record:
            for r, vid in present:
                got, ids = row(r, vid)
                self.observe(sim.step_index, vid, {**got, "agent_ids": ids})
        if self.frame_fn is not None and record and present and present[0][0] == 0 \
                and len(run.log.frames) < self.video_frames:
            run.log.frames.append(self._frame(scene, ghosts(*present[0]), row(*present[0])[0], present[0][1], row_of,
                                              commands))

    def _pick_egos(self, sim: Simulation, drive: Drive) -> list[str] | None:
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
                log.collisions.append((rank[collider], "collider", victim, sim.time))
            elif victim in rank:
                seen.add((collider, victim))
                log.collisions.append((rank[victim], "victim", collider, sim.time))

    def _lateral(self, run: _Run, present, row_of, drive, commands) -> None:
        cfg, sim = self.cfg, run.sim
        es = np.array([row_of[vid] for _, vid in present])
        idx = drive.egos[es]
        curv = path_curvature(drive.obs.path[es], cfg.sampling.route_spacing)
        steer = np.array([commands[vid].steer for _, vid in present])
        state = np.array([run.lateral[vid] for _, vid in present], np.float64).reshape(-1, 2)
        for k, (_, vid) in enumerate(present):  # SUMO moved the ego to another lane: the intent is spent
            lane = sim.lane_index(vid)
            if lane != run.lanes[vid]:
                state[k] = 0.0
                run.lanes[vid] = lane
        req, heading, offset = lateral_step(steer, sim.frame.speed[idx], curv, state[:, 0], state[:, 1],
                                            cfg.sampling.history_interval, self.loop.lateral, cfg.labels)
        for k, (_, vid) in enumerate(present):
            run.lateral[vid] = (float(heading[k]), float(offset[k]))
            if req[k]:
                sim.change_lane(vid, int(req[k]), self.loop.lateral.hold)
                run.log.lane_change_requests += 1

    def _log(self, run: _Run, drive, present, row_of, commands) -> None:
        if not present:
            return
        sim, dt = run.sim, self.cfg.sim.step_length
        _, yaw, accel = sim.motion([vid for _, vid in present])
        st = run.log.steps
        poses = [sim.frame.pose(int(drive.egos[row_of[vid]])) for _, vid in present]
        in_view = [run.tracks.visible(r, pose, self.cfg.sampling.obs_range) for (r, _), pose in zip(present, poses)]
        in_path = ghosts_in_path(drive.obs, [row_of[vid] for _, vid in present], in_view, poses,
                                 self.cfg.sampling.route_spacing, self.cfg.expert)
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
            yr = wrap_angle(yaw[k] - run.prev_yaw[vid]) / dt if vid in run.prev_yaw else 0.0
            run.prev_yaw[vid] = float(yaw[k])
            c = commands[vid]
            ahead, ahead_gap, born = in_path[k]
            lead = drive.decision.leader
            k_lead = int(lead.index[e])
            lead_id = sim.frame.ids[int(drive.candidates[e][k_lead])] if k_lead >= 0 else None
            seen = -1 if vid not in run.seen else int(lead_id in run.seen[vid])
            for key, value in (("ego", r), ("t", sim.time), ("speed", v), ("accel", float(accel[k])),
                               ("limit", float(drive.obs.speed_limit[e])), ("steer", c.steer),
                               ("throttle", c.throttle), ("brake", c.brake),
                               ("expert_throttle", float(drive.decision.throttle[e])),
                               ("expert_brake", float(drive.decision.brake[e])), ("decided", bool(c.decided)),
                               ("ttc", ttc), ("ghosts", len(in_view[k])), ("ghost_in_path", ahead),
                               ("ghost_in_path_gap", ahead_gap),
                               ("ghost_in_path_age", sim.time - born if math.isfinite(born) else math.nan),
                               ("realised_steer", float(steer_from_yaw_rate(np.array([yr]), np.array([v]),
                                                                            self.cfg.labels)[0])),
                               ("lead", lead_id or ""), ("lead_gap", float(lead.gap[e]) if k_lead >= 0 else math.inf),
                               ("lead_closing", v - float(lead.speed[e]) if k_lead >= 0 else 0.0), ("lead_seen", seen)):
                st[key].append(value)

    def _frame(self, step: SceneStep, ghosts: list[GhostTrack], row: dict, vid: str, row_of, commands) -> np.ndarray:
        """One video frame of the first driven ego: its BEV c_0 as a policy sees it, the ghosts' boxes in
        the ego frame, and the pedals."""
        sim, drive = step.sim, step.drive
        e = row_of[vid]
        i = int(drive.egos[e])
        now = ghost_states(ghosts, sim.frame.pose(i))
        c = commands[vid]
        return self.frame_fn(row["bev"][0], {
            "driver": self.name, "ghost_mode": self.ghost_mode, "seed": self.seed, "t": sim.time,
            "speed": float(sim.frame.speed[i]), "steer": c.steer, "throttle": c.throttle, "brake": c.brake,
            "expert_throttle": float(drive.decision.throttle[e]), "expert_brake": float(drive.decision.brake[e]),
            "ghost_boxes": ghost_boxes(now, np.stack([t.size for t in ghosts]) if ghosts else np.zeros((0, 2)))})
