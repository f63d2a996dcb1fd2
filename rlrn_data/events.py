"""Real emergencies for the egos: background leaders that brake hard, background vehicles that cut in.

On a highway of steady traffic an IDM driver almost never needs to brake hard, so without events a
dataset holds no hard brake for a learner to learn and nothing for a ghost to imitate. Two kinds of
event act on the **background** vehicles (never on an ego), through :class:`~rlrn_data.sim.Simulation`
(the only code that talks to SUMO); the settings are :class:`~rlrn_data.config.EventConfig`:

* **braking leader** — the ego's leader in its lane (within ``brake_reach`` metres) brakes at
  ``brake_decel`` to ``brake_to`` of its speed (SUMO's ``slowDown``, with its own deceleration limit
  lifted: speed mode without bit 2, so up to its ``emergencyDecel``), holds that speed
  ``brake_hold`` seconds, then drives on under SUMO's model again;
* **cut-in** — a vehicle in the lane beside the ego whose rear is ``cut_in_gap`` metres ahead of the
  ego's front changes into the ego's lane at once (a TraCI lane change that only avoids an immediate
  collision: it does not wait for the gap SUMO's own model would want), shedding ``cut_in_slower``
  m/s meanwhile, and stays there ``CUT_IN_HOLD`` seconds.

**Schedules.** Each ego has one Poisson process per kind, of rate ``brake_rate`` or ``cut_in_rate``,
drawn from a generator seeded by (job seed, kind, the ego's id): the schedule does not depend on the
other egos, nor on who drives, so every driver of a closed-loop episode meets the same schedule. An
event that is due but finds no vehicle to act on is tried again every step for ``retry`` seconds and
then dropped (counted). Events start when the expert takes over (``sim.expert_from``).
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .config import EventConfig

KINDS = ("brake", "cut_in")
SPEED_MODE_DEFAULT = 31  # SUMO's default speed mode
SPEED_MODE_FREE_DECEL = 31 & ~0b100  # ... without "regard the maximum deceleration": brake up to emergencyDecel
LANE_CHANGE_FORCED = 0b01_0000_0000  # TraCI lane changes that only avoid immediate collisions, nothing of SUMO's own
CUT_IN_HOLD = 5.0  # [s] a cutter stays in the ego's lane this long before SUMO's lane changing is back
CUT_IN_MARGIN = 1.0  # [s] ... and the ego must not be able to reach it within the lane change plus this
CUT_IN_ROOM = 3.0  # [s] ... nor the cutter the ego's leader within this
MIN_ROOM = 5.0  # [m] ... with at least this bumper gap left in front of the cutter


@dataclass
class _Active:
    """A background vehicle under an event: what to do next and when."""

    kind: str
    ego: str
    until: float  # [s] the end of the current phase
    phase: str  # brake: braking -> holding; cut_in: changing
    speed: float  # [m/s] the speed it slows to
    restore_speed_mode: int = SPEED_MODE_DEFAULT
    restore_lc_mode: int = -1  # -1: the lane-change mode was not changed
    hold: float = 0.0  # [s] brake: how long it holds the low speed


@dataclass
class EventStats:
    """What the events did in one run: per kind, triggered and dropped (due, but nobody to act on)."""

    triggered: dict[str, int] = field(default_factory=lambda: {k: 0 for k in KINDS})
    dropped: dict[str, int] = field(default_factory=lambda: {k: 0 for k in KINDS})


class Events:
    """The events of one simulation; call :meth:`step` once per SUMO step with the egos present."""

    def __init__(self, cfg: EventConfig, seed: int, background: Callable[[str], bool]):
        self.cfg, self.seed = cfg, seed
        self.is_background = background  # vid -> True for a vehicle events may act on
        self.stats = EventStats()
        self._rng: dict[tuple[str, str], np.random.Generator] = {}
        self._due: dict[tuple[str, str], float] = {}
        self._active: dict[str, _Active] = {}
        self.rates = {"brake": cfg.brake_rate, "cut_in": cfg.cut_in_rate}

    def _next(self, key: tuple[str, str], now: float) -> None:
        rate = self.rates[key[1]]
        self._due[key] = now + (self._rng[key].exponential(1.0 / rate) if rate > 0 else np.inf)

    def step(self, sim, egos: list[str]) -> None:
        """Advance the running events and start the due ones for ``egos`` (vehicle ids)."""
        now = sim.time
        self._advance(sim, now)
        if self.rates["brake"] <= 0 and self.rates["cut_in"] <= 0:
            return
        for ego in egos:
            for kind in KINDS:
                key = (ego, kind)
                if key not in self._rng:
                    self._rng[key] = np.random.default_rng(schedule_seed(self.seed, kind, ego))
                    self._next(key, now)
                due = self._due[key]
                if now < due:
                    continue
                if self._start(sim, ego, kind, self._rng[key], now):
                    self.stats.triggered[kind] += 1
                    self._next(key, now)
                elif now - due > self.cfg.retry:
                    self.stats.dropped[kind] += 1
                    self._next(key, now)

    # -- starting -------------------------------------------------------------------------------
    def _free(self, sim, vid: str) -> bool:
        return bool(vid) and vid in sim.index and vid not in self._active and self.is_background(vid)

    def _start(self, sim, ego: str, kind: str, rng: np.random.Generator, now: float) -> bool:
        c = self.cfg
        if kind == "brake":
            vid, gap = sim.leader(ego, c.brake_reach)
            if not self._free(sim, vid):
                return False
            v = sim.speed_of(vid)
            if v < 3.0:  # a leader that is (almost) standing has no hard brake left to give
                return False
            decel = rng.uniform(*c.brake_decel)
            target = v * rng.uniform(*c.brake_to)
            mode = sim.speed_mode(vid)
            sim.set_speed_mode(vid, SPEED_MODE_FREE_DECEL)
            duration = max((v - target) / decel, sim.cfg.sim.step_length)
            sim.slow_down(vid, target, duration)
            self._active[vid] = _Active("brake", ego, now + duration, "braking", target, restore_speed_mode=mode,
                                        hold=rng.uniform(*c.brake_hold))
            return True
        lo, hi = c.cut_in_gap
        lane = sim.lane_index(ego)
        slower = rng.uniform(*c.cut_in_slower)
        v_ego = sim.speed_of(ego)
        change = max(sim.cfg.sim.lanechange_duration, sim.cfg.sim.step_length) + CUT_IN_MARGIN
        # the cutter must be in front of the ego when it arrives in the lane: the ego may not reach its rear
        # within the lane change (SUMO moves it sideways over sim.lanechange_duration), or it would sweep into
        # the ego's side
        # ... and it must have room in front of it in the ego's lane: it gets behind the ego's leader with
        # CUT_IN_ROOM seconds to spare before it could reach it (else it rear-ends that leader as it arrives)
        lead, lead_gap = sim.leader(ego, 500.0)
        v_lead = sim.speed_of(lead) if lead else 0.0
        options = [(vid, gap) for side in ("left", "right") for vid, gap in sim.leaders_beside(ego, side)
                   if lo <= gap <= hi and self._free(sim, vid)
                   and gap > (v_ego - sim.speed_of(vid) + slower) * change
                   and lead_gap - gap - sim.length_of(vid) > MIN_ROOM + max(sim.speed_of(vid) - v_lead, 0.0) * CUT_IN_ROOM]
        if not options:
            return False
        vid, gap = options[int(rng.integers(len(options)))]
        lc_mode = sim.lane_change_mode(vid)
        sim.set_lane_change_mode(vid, LANE_CHANGE_FORCED)
        if not sim.change_lane_to(vid, lane, CUT_IN_HOLD):
            sim.set_lane_change_mode(vid, lc_mode)
            return False
        v = sim.speed_of(vid)
        target = max(v - slower, 0.0)
        mode = sim.speed_mode(vid)
        if slower > 0:
            sim.slow_down(vid, target, max(sim.cfg.sim.lanechange_duration, 1.0))
        self._active[vid] = _Active("cut_in", ego, now + CUT_IN_HOLD, "changing", target, restore_speed_mode=mode,
                                    restore_lc_mode=lc_mode)
        return True

    # -- running --------------------------------------------------------------------------------
    def _advance(self, sim, now: float) -> None:
        for vid in list(self._active):
            a = self._active[vid]
            if vid not in sim.index:  # it left the simulation
                del self._active[vid]
                continue
            if now < a.until:
                continue
            if a.kind == "brake" and a.phase == "braking":
                sim.hold_speed(vid, a.speed)
                a.phase, a.until = "holding", now + a.hold
                continue
            sim.release_speed(vid)
            sim.set_speed_mode(vid, a.restore_speed_mode)
            if a.restore_lc_mode >= 0:
                sim.set_lane_change_mode(vid, a.restore_lc_mode)
            del self._active[vid]


def schedule_seed(seed: int, kind: str, ego: str) -> list[int]:
    """The seed sequence of one ego's schedule of one kind: (job seed, kind, crc32 of the ego's id)."""
    return [seed, KINDS.index(kind), zlib.crc32(ego.encode())]
