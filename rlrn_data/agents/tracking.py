"""What the expert's decisions look like over time, per ego: why its hazard is one, and pedal flips.

* :class:`HazardCauses` tags the vehicle the expert reacts to with a cause (the ``hazard_cause``
  column, :data:`HAZARD_CAUSES`), in this order of precedence:

  - ``cut_in`` — it became the ego's corridor leader less than ``expert.cut_in_window`` seconds ago,
    already inside the gap the expert keeps (``idm_min_gap + v idm_headway`` at the ego's speed then),
    while the ego kept its lane (a leader the ego changed lanes behind is not a cut-in);
  - ``leader_braking`` — it decelerates harder than ``expert.braking_accel``;
  - ``closing`` — the ego is faster than it by more than ``expert.closing_speed``;
  - ``following`` — none of these: the ego follows it;
  - ``none`` — the expert reacts to no vehicle.

* :class:`PedalFlips` counts the ego steps where the command flips between a hard brake
  (``brake >= HARD_BRAKE``) and a firm throttle (``throttle >= FLIP_THROTTLE``) within
  ``FLIP_WINDOW`` seconds, either way: the chatter of an expert that drives up to its emergency line.
"""

from __future__ import annotations

import numpy as np

from ..config import ExpertConfig

HAZARD_CAUSES = ("none", "following", "closing", "leader_braking", "cut_in")
HARD_BRAKE = 0.5  # [-] a brake command at least this is a hard brake (about 4.5 m/s^2 at brake 1 = 8 m/s^2)
FLIP_THROTTLE = 0.3  # [-] a throttle at least this, within FLIP_WINDOW of a hard brake, is a flip
FLIP_WINDOW = 0.5  # [s]


class HazardCauses:
    """Per ego: which vehicle leads it in its corridor, since when, at what gap, and whether the ego had
    kept its lane then; :meth:`update` gives each reacted hazard its cause."""

    def __init__(self, cfg: ExpertConfig):
        self.cfg = cfg
        self._onset: dict[str, tuple[str, float, float, bool]] = {}  # ego -> (leader, since, gap then, lane kept)
        self._lane: dict[str, tuple[str, float]] = {}  # ego -> (lane id, when it last changed lanes)

    def update(self, now: float, egos: list[str], lanes: list[str], leaders: list[str], speed: np.ndarray,
               decision) -> np.ndarray:
        """Shapes: egos, lanes (the ego's lane id), leaders (its corridor leader's id, '' none), speed [m/s]:
        E each; ``decision`` the expert's Decision of the same E egos -> (E,) int8 indices into
        HAZARD_CAUSES."""
        cfg = self.cfg
        out = np.zeros(len(egos), np.int8)
        lead = decision.leader
        for e, (ego, lane, leader) in enumerate(zip(egos, lanes, leaders)):
            prev_lane, changed = self._lane.get(ego, (lane, -np.inf))
            edge, _, _ = lane.rpartition("_")
            if lane != prev_lane and edge == prev_lane.rpartition("_")[0]:  # same edge, another lane: a change
                changed = now
            self._lane[ego] = (lane, changed)
            onset = self._onset.get(ego)
            if leader and (onset is None or onset[0] != leader):
                keep = cfg.idm_min_gap + cfg.idm_headway * float(speed[e])
                onset = (leader, now, float(lead.gap[e]), now - changed > cfg.cut_in_window and lead.gap[e] < keep)
                self._onset[ego] = onset
            elif not leader:
                self._onset.pop(ego, None)
                onset = None
            if decision.hazard[e] < 0:
                continue
            if onset is not None and onset[3] and now - onset[1] <= cfg.cut_in_window:
                out[e] = HAZARD_CAUSES.index("cut_in")
            elif lead.accel[e] < -cfg.braking_accel:
                out[e] = HAZARD_CAUSES.index("leader_braking")
            elif speed[e] - lead.speed[e] > cfg.closing_speed:
                out[e] = HAZARD_CAUSES.index("closing")
            else:
                out[e] = HAZARD_CAUSES.index("following")
        present = set(egos)
        for gone in [g for g in self._lane if g not in present]:
            self._lane.pop(gone, None)
            self._onset.pop(gone, None)
        return out


class PedalFlips:
    """Counts flip steps (see the module docstring) over the steps it is shown."""

    def __init__(self):
        self._throttle: dict[str, float] = {}  # ego -> last time of a firm throttle
        self._brake: dict[str, float] = {}  # ego -> last time of a hard brake
        self.steps = 0
        self.flips = 0

    def update(self, now: float, egos: list[str], throttle: np.ndarray, brake: np.ndarray) -> None:
        for ego, t, b in zip(egos, throttle, brake):
            self.steps += 1
            firm, hard = t >= FLIP_THROTTLE, b >= HARD_BRAKE
            if (hard and now - self._throttle.get(ego, -np.inf) <= FLIP_WINDOW + 1e-9) or \
                    (firm and now - self._brake.get(ego, -np.inf) <= FLIP_WINDOW + 1e-9):
                self.flips += 1
            if firm:
                self._throttle[ego] = now
            if hard:
                self._brake[ego] = now
