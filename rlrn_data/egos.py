"""The expert at the wheel of every ego, one SUMO step at a time (:class:`EgoDriver`), and what a step's
scenes need of it (:class:`Drive`). The collector and the closed loop both run it every step."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .agents.expert import Decision, ExpertState, decide
from .agents.observation import Observation, nearby, observation_from_frame
from .agents.tracking import HazardCauses, PedalFlips
from .config import DatasetConfig
from .errors import ScenarioError
from .events import Events
from .geometry import world_to_ego
from .sim import CAR_CLASSES, Simulation

SEEN_BEHIND = 10.0  # [m] the expert sees vehicles this far behind it (alongside, cutting in), and all ahead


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
