"""The drivers that the closed loop puts at the wheel of the egos it takes over from the expert
(:class:`rlrn_data.egos.EgoDriver`, which drives every ego every step, in the collector and the loop).

**Drivers** (:class:`Driver`): ``act(step) -> {vehicle id: Action}`` for the egos the
loop hands over, on a :class:`DriverStep`. A new driver is a class, not a branch of the loop (a test
writes one that always brakes 0.3):

* :class:`ExpertDriver` — the expert's own command (the reference; nothing to apply again);
* :class:`FooledExpertDriver` — the expert with the ego's ghosts taken for real, with its own PID state;
* :class:`PolicyDriver` — a learned model, ``policy(inputs) -> (B, 3)`` on :func:`policy_inputs`, deciding
  on the history grid (when the newest history state is the current one, as in every training row) and
  holding its command in between; all egos of a step in one batch;
* :class:`MixtureDriver` — DAgger's mixture (Ross et al., 2011): per ego and segment of ``segment`` seconds
  the expert with probability ``beta``, else the policy; both act every step, so a switch never meets a
  stale command. At beta = 1 it is the expert, at beta = 0 the policy.

:func:`ghosts_in_path` names the ghost in an ego's path, the one the expert would follow were it real: what
the closed loop puts a phantom brake down to. :func:`ghost_births` gives the egos their persistent ghost
tracks (:mod:`rlrn_data.ghost_tracks`), drawn as the dataset draws a ghost, in the loop and in DAgger's
rollouts with ``rollout.ghosts = "tracks"``.

**Controls of a collector job** (``run_job(control=...)``, called every step after the expert's command):
:class:`MixtureControl` (DAgger's rollouts) and :class:`PerturbedControl` (the expert's own command with
DART's noise, ``perturb``).
"""

from __future__ import annotations

import math
import time
import zlib
from dataclasses import dataclass
from typing import Callable, NamedTuple, Protocol, Sequence

import numpy as np

from .agents.expert import ExpertState, decide, find_hazard
from .agents.observation import Observation, make_observation, with_ghosts
from .config import ExpertConfig
from .geometry import states_in_frame
from .ghost_tracks import GhostTrack, GhostTrackConfig, GhostTracks, track_from_sample
from .ghosts import Ghosts, draw_mix, sample_ghosts
from .scene import SceneStep, ghost_boxes, ghost_context, loop_scene, model_row

# -- drivers of the closed loop ---------------------------------------------------------------------

class Action(NamedTuple):
    """One ego's command: steer, throttle [0, 1], brake [0, 1]; ``decided``: chosen this step (not held);
    ``expert``: the expert's own command, which :class:`EgoDriver` applied already (the loop applies the others)."""

    steer: float
    throttle: float
    brake: float
    decided: bool = True
    expert: bool = False


@dataclass
class DriverStep:
    """One SUMO step of the closed loop as a driver sees it: the scene step (the expert's step included),
    the driven egos present ``(rank, vehicle id)``, each one's row in the drive, whether this is a
    history step, the ghosts in range of an ego (``ghosts(rank, vid)``) and its model row and agent ids
    (``row(rank, vid)``, made once per step and ego)."""

    scene: SceneStep
    present: list[tuple[int, str]]
    row_of: dict[str, int]
    record: bool
    ghosts: Callable[[int, str], list]
    row: Callable[[int, str], tuple[dict, list[str]]]


class Driver(Protocol):
    """Drives the handed-over egos. ``kind`` names it in the log; ``steers``: its steer asks for lane
    changes under ``loop.steer = lanes``."""

    kind: str
    steers: bool

    def act(self, step: DriverStep) -> dict[str, Action]: ...


class ExpertDriver:
    """The rule-based expert on the real vehicles (its command is the one :class:`EgoDriver` applied)."""

    kind, steers = "expert", False

    def act(self, step: DriverStep) -> dict[str, Action]:
        dec = step.scene.drive.decision
        return {vid: Action(0.0, float(dec.throttle[step.row_of[vid]]), float(dec.brake[step.row_of[vid]]),
                            expert=True) for _, vid in step.present}


class FooledExpertDriver:
    """The expert with every ghost in range of its ego taken for a real vehicle, with its own PID state
    (started from the real expert's at the first step): the harm ghosts can do in the loop."""

    kind, steers = "fooled-expert", False

    def __init__(self) -> None:
        self.state: dict[str, tuple[np.ndarray, int]] = {}

    def act(self, step: DriverStep) -> dict[str, Action]:
        sim, cfg, drive = step.scene.sim, step.scene.cfg, step.scene.drive
        out = {}
        for r, vid in step.present:
            e = step.row_of[vid]
            ghosts = step.ghosts(r, vid)
            now = ghost_states(ghosts, sim.frame.pose(int(drive.egos[e])))
            sizes = np.stack([t.size for t in ghosts]) if ghosts else np.zeros((0, 2))
            obs = with_ghosts(drive.obs, e, ghost_boxes(now, sizes), now[:, 2:4],
                              np.array([t.accel for t in ghosts], np.float64),  # a ghost's own, constant
                              [len(ghosts)], cfg.sampling.route_spacing, cfg.expert)
            errors, count = self.state.get(vid, (drive.before.values[e], int(drive.before.count[e])))
            d = decide(obs, ExpertState(errors[None], np.array([count])), cfg.expert, cfg.sim.step_length, cfg.labels)
            self.state[vid] = (d.state.values[0], int(d.state.count[0]))
            out[vid] = Action(0.0, float(d.throttle[0]), float(d.brake[0]))
        return out


def ghost_states(tracks: list, pose: np.ndarray) -> np.ndarray:
    """The current states (G, 5) x, y, vx, vy, theta of ghost tracks in an ego frame ``pose`` (3,)."""
    if not tracks:
        return np.zeros((0, 5))
    pos = np.stack([t.now_pos for t in tracks])
    return states_in_frame(pos, np.array([t.now_yaw for t in tracks]), np.array([t.now_speed for t in tracks]), pose)


def ghosts_in_path(obs: Observation, rows: Sequence[int], ghosts: Sequence[list], poses: Sequence[np.ndarray],
                   spacing: float, cfg: ExpertConfig) -> list[tuple[str, float, float]]:
    """Per ego row ``rows[k]`` of ``obs`` (the expert's observation of the step): of its ghost tracks
    ``ghosts[k]`` (the ego's world pose ``poses[k]`` (3,)), the one the expert would follow were they real,
    the nearest in its corridor (its planned path, ego width / 2 + ``corridor_margin`` to each side) within
    its look-ahead (:func:`~rlrn_data.agents.expert.find_hazard` on the ghosts alone): its ``kind/placement``,
    bumper gap [m] along the path and birth time [s]; ("", inf, inf) where none. The closed loop logs it at
    every step."""
    out = [("", math.inf, math.inf)] * len(rows)
    width = max((len(t) for t in ghosts), default=0)
    if width == 0:
        return out
    boxes, velocity = np.zeros((len(rows), width, 5)), np.zeros((len(rows), width, 2))
    mask = np.zeros((len(rows), width), bool)
    for k, (tracks, pose) in enumerate(zip(ghosts, poses)):
        if tracks:
            now = ghost_states(tracks, pose)
            boxes[k, :len(tracks)] = ghost_boxes(now, np.stack([t.size for t in tracks]))
            velocity[k, :len(tracks)], mask[k, :len(tracks)] = now[:, 2:4], True
    e = np.asarray(rows, np.int64)
    hazard = find_hazard(make_observation(obs.ego_speed[e], obs.ego_size[e], obs.speed_limit[e], obs.path[e], boxes,
                                          velocity, mask, spacing, cfg), cfg)
    for k, j in enumerate(hazard.index.tolist()):
        if j >= 0:
            g = ghosts[k][j]
            out[k] = (f"{g.kind}/{g.placement}", float(hazard.gap[k]), float(g.born))
    return out


PolicyFn = Callable[[dict[str, np.ndarray]], np.ndarray]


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


class PolicyDriver:
    """A learned policy on the history grid, one batch for all egos; its command is held in between.
    ``policy_time`` [s]: wall time in its forward passes."""

    kind = "policy"

    def __init__(self, policy: PolicyFn, steers: bool = False):
        self.policy, self.steers = policy, steers
        self.held: dict[str, Action] = {}
        self.policy_time = 0.0

    def act(self, step: DriverStep) -> dict[str, Action]:
        if step.record and step.present:
            rows = [step.row(r, vid)[0] for r, vid in step.present]
            t0 = time.perf_counter()
            action = np.asarray(self.policy(policy_inputs(rows)), np.float64)
            self.policy_time += time.perf_counter() - t0
            for k, (_, vid) in enumerate(step.present):
                self.held[vid] = Action(float(action[k, 0]), float(np.clip(action[k, 1], 0, 1)),
                                        float(np.clip(action[k, 2], 0, 1)))
        return {vid: self.held.get(vid, Action(0.0, 0.0, 0.0))._replace(decided=step.record)
                for _, vid in step.present}


class MixtureDriver:
    """DAgger's mixture of ``expert`` and ``policy`` (see the module docstring): for ego rank r and segment
    k = floor(t / segment), the expert when a draw of a generator seeded by (seed, r, k) is below ``beta``.
    Every driver meets the same draws for the same seed; ``share_expert`` counts the ego steps given to
    the expert."""

    kind, steers = "mixture", False

    def __init__(self, expert: Driver, policy: Driver, beta: float, seed: int, segment: float = 4.0):
        if not 0.0 <= beta <= 1.0:
            raise ValueError(f"beta = {beta!r} is out of range (allowed: [0, 1])")
        if not segment > 0:
            raise ValueError(f"segment = {segment!r} is out of range (allowed: > 0 s)")
        self.expert, self.policy, self.beta, self.seed, self.segment = expert, policy, beta, seed, segment
        self.policy_time = 0.0
        self.steps = {"expert": 0, "policy": 0}

    def expert_at(self, rank: int, t: float) -> bool:
        k = int(t // self.segment)
        return bool(np.random.default_rng([self.seed, rank, k]).random() < self.beta)

    def act(self, step: DriverStep) -> dict[str, Action]:
        a, b = self.expert.act(step), self.policy.act(step)
        self.policy_time = getattr(self.policy, "policy_time", 0.0)
        t = step.scene.sim.time
        out = {}
        for r, vid in step.present:
            by_expert = self.expert_at(r, t)
            self.steps["expert" if by_expert else "policy"] += 1
            out[vid] = a[vid] if by_expert else b[vid]
        return out


class MixtureControl:
    """DAgger's mixture at the wheel of every ego of a collector job (``run_job(control=...)``), from the
    end of the warm-up on: per ego and segment the expert (its command stands) or ``policy``, which sees
    each ego's model row on the history grid: its real neighbours and, with ``ghosts`` (the loop's
    :class:`~rlrn_data.ghost_tracks.GhostTrackConfig`), the ego's ghost tracks in view, born, moved and
    kept as the closed loop's (:class:`~rlrn_data.ghost_tracks.GhostTracks`); without, no ghost (the
    states a policy drives into without ghosts). :meth:`ghosts_of` gives a recorded scene those tracks
    (``rollout.ghosts = "tracks"``). An ego's draws are keyed by a hash of its id, so a job's egos keep
    theirs whatever the order of the frame."""

    def __init__(self, policy: PolicyFn, beta: float, seed: int, segment: float, neighbours: int,
                 ghosts: GhostTrackConfig | None = None):
        self.mixture = MixtureDriver(ExpertDriver(), PolicyDriver(policy), beta, seed, segment)
        self.seed, self.neighbours, self.ghosts = seed, neighbours, ghosts
        self.tracks: GhostTracks | None = None  # made at an episode's first step (it needs the dataset's settings)
        self.obs_range = 0.0  # [m] R, from the same settings
        self.ghosts_born = 0  # in the job's earlier episodes

    @property
    def steps(self) -> dict[str, int]:
        """Ego steps driven by the expert and by the policy, and with ``ghosts`` the ghosts born
        (``ghosts_born``), over every episode of the job."""
        out = dict(self.mixture.steps)
        if self.ghosts is not None:
            out["ghosts_born"] = self.ghosts_born + (self.tracks.born_total if self.tracks is not None else 0)
        return out

    def new_episode(self, seed: int) -> None:
        """A new SUMO run of the job (``run_job``'s episodes), with its seed: fresh draws, no held command,
        no ghost."""
        self.seed = self.mixture.seed = seed
        self.mixture.policy.held.clear()
        self.ghosts_born += self.tracks.born_total if self.tracks is not None else 0
        self.tracks = None

    def ghosts_of(self, vid: str, pose: np.ndarray, h: int) -> Ghosts:
        """The ghost tracks in view of ego ``vid`` at ``pose`` (3,) now, in its frame (none without ``ghosts``)."""
        live = [] if self.tracks is None else self.tracks.visible(ego_rank(vid), pose, self.obs_range)
        return tracks_as_ghosts(live, pose, h)

    def __call__(self, scene: SceneStep, record: bool) -> None:
        sim, drive, cfg = scene.sim, scene.drive, scene.cfg
        row_of = {sim.frame.ids[i]: e for e, i in enumerate(drive.egos)}
        present = sorted(((ego_rank(vid), vid) for vid in row_of), key=lambda p: p[1])
        if self.ghosts is not None:
            if self.tracks is None:
                self.tracks = GhostTracks(self.ghosts, self.seed, True, cfg.sampling.history_interval)
                self.obs_range = cfg.sampling.obs_range
            self.tracks.step(sim.time, cfg.sim.step_length, record, cfg.sampling.history_len)
            if record:
                ghost_births(scene, self.tracks, present, row_of, self.neighbours)
        rows: dict[str, tuple[dict, list[str]]] = {}

        def ghosts(r: int, vid: str) -> list[GhostTrack]:
            if self.tracks is None:
                return []
            return self.tracks.visible(r, sim.frame.pose(int(drive.egos[row_of[vid]])), self.obs_range)

        def row(r: int, vid: str) -> tuple[dict, list[str]]:
            if vid not in rows:
                rows[vid] = model_row(scene, row_of[vid], self.neighbours, ghosts(r, vid),
                                      np.random.default_rng([self.seed, r, sim.step_index]))
            return rows[vid]

        commands = self.mixture.act(DriverStep(scene, present, row_of, record, ghosts, row))
        applied = [vid for _, vid in present if not commands[vid].expert]
        if applied:
            sim.apply_control(np.array([sim.index[vid] for vid in applied], np.int64),
                              np.array([commands[vid].throttle for vid in applied]),
                              np.array([commands[vid].brake for vid in applied]))


def ghost_births(step: SceneStep, tracks: GhostTracks, present: Sequence[tuple[int, str]], row_of: dict[str, int],
                 neighbours: int) -> None:
    """At a history step: the new ghosts of the egos ``present`` (rank, vehicle id) that
    :meth:`~rlrn_data.ghost_tracks.GhostTracks.due` gives one, each drawn as the dataset draws a ghost
    (:func:`rlrn_data.ghosts.sample_ghosts`) in the scene of its ego at the birth, with up to
    ``neighbours`` real neighbours as its context."""
    sim, cfg = step.sim, step.cfg
    s = cfg.sampling
    for r, vid in present:
        due = tracks.due(r, sim.time)
        if due is None:
            continue
        life, k = due
        sc = loop_scene(step, row_of[vid], neighbours)
        if sc is None:
            continue
        ctx = ghost_context(step, sc, sim.frame.size[sc.agents[1:]])
        rng = tracks.birth_rng(r, k)
        mix = draw_mix(1, cfg.ghosts, rng)
        g = sample_ghosts(1, ctx, cfg.ghosts, s.obs_range, s.history_len, s.history_interval,
                          (cfg.raster.vehicle_length, cfg.raster.vehicle_width), rng, mix, substeps=cfg.history_stride)
        tracks.add(r, track_from_sample(g.hist[0], g.size[0], g.kind[0], g.placement[0], sc.pose, sim.time, life,
                                        s.history_interval))


def tracks_as_ghosts(tracks: Sequence[GhostTrack], pose: np.ndarray, h: int) -> Ghosts:
    """Ghost tracks as a scene's ghosts in the ego frame of ``pose`` (3,): histories (G, h, 5) x, y, vx, vy,
    theta, sizes (G, 2), kinds and placements (those they were born with)."""
    if not tracks:
        return Ghosts(np.zeros((0, h, 5)), np.zeros((0, 2)), (), ())
    return Ghosts(np.stack([states_in_frame(t.pos, t.yaw, t.speed, pose) for t in tracks]),
                  np.stack([t.size for t in tracks]), tuple(t.kind for t in tracks), tuple(t.placement for t in tracks))


def ego_rank(vid: str) -> int:
    """An ego's key in the per-segment draws: a hash of its id, so a job's egos keep their draws whatever
    the order of the frame."""
    return zlib.crc32(vid.encode()) & 0x7FFFFFFF


class PerturbedControl:
    """DART's noise in the expert's driving (``DatasetConfig.perturb``; Laskey et al. 2017): per ego and
    segment k = floor(t / ``segment``), when a draw of a generator seeded by (seed, ego rank, k) is below
    ``share``, the ego applies the expert's throttle and ``brake_scale`` of its brake (a driver who reacts
    late). The rows' labels stay the expert's own command: the states are the perturbed ego's, the actions
    what the expert does there. ``steps``: ego steps as the expert decided and perturbed."""

    def __init__(self, perturb, seed: int):
        self.perturb, self.seed = perturb, seed
        self._steps = {"expert": 0, "perturbed": 0}
        self._draw: dict[int, tuple[int, bool]] = {}  # per ego rank: its current segment and its draw

    @property
    def steps(self) -> dict[str, int]:
        return dict(self._steps)

    def new_episode(self, seed: int) -> None:
        """A new SUMO run of the job, with its seed: fresh draws."""
        self.seed = seed
        self._draw.clear()

    def perturbed_at(self, rank: int, t: float) -> bool:
        """Whether ego ``rank`` is perturbed at time ``t`` (one draw per segment, kept until the next)."""
        k = int(t // self.perturb.segment)
        held = self._draw.get(rank)
        if held is None or held[0] != k:
            held = self._draw[rank] = (k, bool(np.random.default_rng([self.seed, rank, k]).random() < self.perturb.share))
        return held[1]

    def __call__(self, scene: SceneStep, record: bool) -> None:
        sim, dec = scene.sim, scene.drive.decision
        chosen = [(e, vid) for e, vid in ((e, sim.frame.ids[i]) for e, i in enumerate(scene.drive.egos))
                  if self.perturbed_at(ego_rank(vid), sim.time)]
        self._steps["perturbed"] += len(chosen)
        self._steps["expert"] += len(scene.drive.egos) - len(chosen)
        if chosen:
            rows = np.array([e for e, _ in chosen], np.int64)
            sim.apply_control(np.array([sim.index[vid] for _, vid in chosen], np.int64),
                              np.asarray(dec.throttle, np.float64)[rows],
                              np.asarray(dec.brake, np.float64)[rows] * self.perturb.brake_scale)


def perturbed_control(job, cfg) -> PerturbedControl | None:
    """The control of a collector job of ``cfg`` (``build``): DART's noise where ``cfg.perturb.share`` > 0
    and the job's split is one of ``cfg.perturb.splits``, else None (the expert drives as it decides)."""
    pt = cfg.perturb
    return PerturbedControl(pt, job.seed) if pt.share > 0 and job.split in pt.splits else None
