"""Ghosts that persist in the closed loop (:mod:`rlrn_data.loop`): their schedule, birth and motion.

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

Why the motion is SUMO's Euler update (the new speed and heading first, then the position moves by the
new velocity times the step): it is how SUMO moves the real vehicles around the ghost, and how
:func:`rlrn_data.ghosts.phantom_history` integrates a dataset phantom's history, so a ghost's track in
the loop is the history the dataset would have drawn for it (``tests/rlrn_data/test_ghost_tracks.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .geometry import ego_to_world, world_to_ego, wrap_angle

__all__ = ["GhostTrack", "GhostTrackConfig", "GhostTracks", "track_from_sample"]


@dataclass(frozen=True)
class GhostTrackConfig:
    """Ghosts that persist in the loop; placements and kinds are the dataset's (``ghosts``)."""

    rate: float = 0.2  # [1/s] births per ego and second (a Poisson process on the history grid)
    lifetime_median: float = 2.0  # [s] median of the log-normal lifetime
    lifetime_sigma: float = 0.5  # [-] std of the lifetime's logarithm
    max_alive: int = 2  # [ghosts] per ego at once (the dataset's largest n_ghost); a birth beyond is skipped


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
        """One SUMO step of its own kinematics (constant acceleration and yaw rate; speed >= 0), with
        SUMO's Euler update as the real vehicles around it: the new speed and heading first, then the
        position moves by the new velocity times ``dt`` (as :func:`rlrn_data.ghosts.phantom_history`)."""
        v1 = max(self.now_speed + self.accel * dt, 0.0)
        yaw1 = float(wrap_angle(self.now_yaw + self.yaw_rate * dt))
        self.now_pos = self.now_pos + v1 * dt * np.array([math.cos(yaw1), math.sin(yaw1)])
        self.now_yaw = yaw1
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
    """The ghosts of the driven egos, their schedule and their motion (see the module docstring). An ego is
    its rank r: in the loop its place in the driven list, in DAgger's rollouts
    (:class:`rlrn_data.drivers.MixtureControl`) a hash of its id; an ego's schedule starts at its first
    :meth:`due`, so it depends on the seed and the rank alone."""

    def __init__(self, cfg: GhostTrackConfig, seed: int, enabled: bool, interval: float):
        self.cfg, self.seed, self.enabled, self.interval = cfg, seed, enabled, interval
        self.schedule: dict[int, np.random.Generator] = {}
        self.births: dict[int, int] = {}
        self.alive: dict[int, list[GhostTrack]] = {}
        self.born_total = 0

    def due(self, rank: int, now: float) -> tuple[float, int] | None:
        """At a history step: whether ego ``rank`` gets a ghost now; (lifetime [s], birth number) or
        None. Drawn whether or not ghosts are enabled or room is left, so the schedule is a
        function of the seed alone."""
        if rank not in self.schedule:
            self.schedule[rank] = np.random.default_rng([self.seed, rank, 0x6057])
            self.births.setdefault(rank, 0)
            self.alive.setdefault(rank, [])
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
        self.alive.setdefault(rank, []).append(track)
        self.born_total += 1

    def step(self, now: float, dt: float, record: bool, h: int) -> None:
        for tracks in self.alive.values():
            tracks[:] = [t for t in tracks if t.dies > now]
            for t in tracks:
                if t.born < now:
                    t.move(dt)
                if record and t.born < now:
                    t.record(h)

    def visible(self, rank: int, pose: np.ndarray, obs_range: float) -> list[GhostTrack]:
        """The ego's live ghosts within R of it now, oldest first."""
        out = []
        for t in self.alive.get(rank, ()):
            d = world_to_ego(t.now_pos, pose)
            if math.hypot(d[0], d[1]) <= obs_range:
                out.append(t)
        return out

