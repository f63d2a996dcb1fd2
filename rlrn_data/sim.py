"""A libsumo session: the only code of rlrn that calls libsumo.

libsumo runs one simulation per process at a time (it can be restarted after ``close``); the
collector runs one :class:`Simulation` per worker process. Every step, the states of all vehicles are
read with plain getters (measured faster than subscriptions in libsumo) into a
:class:`~rlrn_data.agents.observation.Frame`, which the expert needs every step; every
``history_stride`` steps they also go into the rolling history (:class:`HistoryBuffer`).
Controlled vehicles (the egos) get their speed from :meth:`Simulation.apply_control`, and every step
checks that SUMO realised the commanded acceleration (``control_steps``, ``unrealised_steps``).

Positions: SUMO reports the front-bumper middle; we store the vehicle **centre**
(``front - length/2 * heading``), which is what the BEV boxes and the histories use.
Speeds: SUMO advances a vehicle along its edge's length, but a curved lane's shape is longer
(outer lanes) or shorter (inner lanes) than that, so positions move by ``speed * shape/length``.
We store this over-ground speed (SUMO's speed times the lane's shape-to-length ratio), so that
recorded velocities agree with recorded positions; the labels use it too.
World yaw: radians counter-clockwise from +x (east); SUMO's angle is degrees clockwise from north.
"""

from __future__ import annotations

import contextlib
import io
from dataclasses import dataclass, field

import numpy as np

from .config import DatasetConfig
from .errors import ScenarioError
from .agents.actuator import command_accel
from .agents.observation import Frame, Past
from .geometry import interp_polyline, sumo_angle_to_yaw
from .scenario import Scenario


def import_libsumo():
    """Import libsumo without its harmless banner about pyarrow's version (it ships its own Arrow)."""
    with contextlib.redirect_stdout(io.StringIO()):
        import libsumo  # noqa: PLC0415
    return libsumo


@dataclass
class HistoryBuffer:
    """Ring of the last ``h`` record steps for up to ``capacity`` vehicle slots.

    Shapes: pos (h, C, 2) [m], speed (h, C) [m/s], yaw (h, C) [rad], valid (h, C) bool.
    Ring entry ``(head - k) % h`` holds the state k record steps ago.
    """

    h: int
    capacity: int = 1024
    slot_of: dict[str, int] = field(default_factory=dict)
    head: int = -1

    def __post_init__(self) -> None:
        self.pos = np.zeros((self.h, self.capacity, 2))
        self.speed = np.zeros((self.h, self.capacity))
        self.yaw = np.zeros((self.h, self.capacity))
        self.valid = np.zeros((self.h, self.capacity), dtype=bool)
        self.length = np.zeros(self.capacity)
        self.width = np.zeros(self.capacity)
        self.free = list(range(self.capacity - 1, -1, -1))
        self.last_incident = np.full(self.capacity, -10**9, dtype=np.int64)  # record index

    def _grow(self) -> None:
        c = self.capacity
        self.pos = np.concatenate([self.pos, np.zeros((self.h, c, 2))], 1)
        self.speed = np.concatenate([self.speed, np.zeros((self.h, c))], 1)
        self.yaw = np.concatenate([self.yaw, np.zeros((self.h, c))], 1)
        self.valid = np.concatenate([self.valid, np.zeros((self.h, c), bool)], 1)
        self.length = np.concatenate([self.length, np.zeros(c)])
        self.width = np.concatenate([self.width, np.zeros(c)])
        self.last_incident = np.concatenate([self.last_incident, np.full(c, -10**9, np.int64)])
        self.free = list(range(2 * c - 1, c - 1, -1)) + self.free
        self.capacity = 2 * c

    def slots(self, ids: list[str]) -> tuple[np.ndarray, list[int]]:
        """Slots of ``ids`` (new ones allocated); slots of vehicles gone since are freed.

        Returns (slots (V,), indices into ids of the newly allocated vehicles)."""
        present = set(ids)
        for vid in [v for v in self.slot_of if v not in present]:
            s = self.slot_of.pop(vid)
            self.valid[:, s] = False
            self.last_incident[s] = -10**9
            self.free.append(s)
        out = np.empty(len(ids), dtype=np.int64)
        new: list[int] = []
        for i, vid in enumerate(ids):
            s = self.slot_of.get(vid)
            if s is None:
                if not self.free:
                    self._grow()
                s = self.free.pop()
                self.slot_of[vid] = s
                new.append(i)
            out[i] = s
        return out, new

    def record(self, slots: np.ndarray, pos: np.ndarray, speed: np.ndarray, yaw: np.ndarray) -> None:
        """Shapes: slots (V,), pos (V, 2), speed (V,), yaw (V,)."""
        self.head = (self.head + 1) % self.h
        self.valid[self.head] = False
        self.valid[self.head, slots] = True
        self.pos[self.head, slots] = pos
        self.speed[self.head, slots] = speed
        self.yaw[self.head, slots] = yaw

    def order(self) -> np.ndarray:
        """Ring indices oldest -> newest, shape (h,)."""
        return (self.head + 1 + np.arange(self.h)) % self.h

    def full(self, slots: np.ndarray) -> np.ndarray:
        """Shapes: slots (V,) -> (V,) bool, True where all h states are recorded."""
        return self.valid[:, slots].all(axis=0)


CAR_CLASSES = ("passenger", "private", "taxi", "hov", "evehicle", "emergency", "authority", "army", "vip",
               "delivery", "custom1", "custom2")  # road vehicles the expert can drive as a car
SPEED_MODE_EXPERT = 0  # no SUMO safe speed, acceleration or deceleration limits: the expert decides


@dataclass
class PlannedPath:
    """A vehicle's planned path at one step, world frame.

    Shapes: points (P + 1, 2) [m]: the foot point on the path (the vehicle's centre projected on its
    lane) then a waypoint every ``spacing`` metres. ``command`` 0 keep lane, 1 change left, 2 change
    right (SUMO's best-lanes offset); ``speed_limit`` [m/s] the lowest lane limit within the look-ahead.
    """

    points: np.ndarray
    command: int
    lane_id: str
    speed_limit: float


@dataclass
class _Plan:
    """The lanes ahead of a vehicle as one polyline, kept while its best lanes stay the same."""

    key: tuple
    pts: np.ndarray  # (Q, 2) world polyline from the start of the first (target) lane
    cum: np.ndarray  # (Q,) arc length
    start: dict[str, float]  # arc length at which each lane of the plan begins
    scale: dict[str, float]  # shape-to-length ratio of each lane of the plan
    lim_lo: np.ndarray  # (L,) [m] where each lane's stretch begins ...
    lim_hi: np.ndarray  # (L,) [m] ... and ends
    lim_v: np.ndarray  # (L,) [m/s] its speed limit
    command: int


# laneChangeMode: strategic changes (to stay on the route) and TraCI requests that respect safety
# gaps; no cooperative, speed-gain or keep-right changes of SUMO's own (bits 0-1 = 1, bits 8-9 = 2, 10-11 = 1)
LANE_CHANGE_STRATEGIC_ONLY = 0b0110_0000_0001


class Simulation:
    """One libsumo run of a scenario with a seed. Use as a context manager (closes SUMO)."""

    def __init__(self, scenario: Scenario, cfg: DatasetConfig, seed: int, teleports: bool = True):
        self.scenario = scenario
        self.teleports_allowed = teleports  # False: --time-to-teleport -1 (the closed loop: a jam stays a jam)
        self.step_collisions: list[tuple[str, str]] = []  # (collider, victim) of the last step
        self.cfg = cfg
        self.seed = seed
        self.ls = import_libsumo()
        self.step_index = 0
        self.record_index = -1
        self.last_record_step = -1
        self.collisions = 0
        self.teleports = 0
        self.incident_vehicles: set[str] = set()
        self.collided_vehicles: set[str] = set()  # colliders and victims
        self.teleported_vehicles: set[str] = set()
        self.history = HistoryBuffer(h=cfg.sampling.history_len)
        self.control_steps = 0  # steps of a controlled vehicle whose realisation was checked
        self.unrealised_steps = 0  # ... of which SUMO missed the commanded acceleration
        self.max_unrealised = 0.0  # [m/s^2] the largest miss
        self._lane_shapes: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self._lane_speed: dict[str, float] = {}
        self._vtype_of: dict[str, str] = {}
        self._vias: dict[tuple[str, str], str] = {}
        self._geo_ratio: dict[str, float] = {}
        self._plans: dict[str, _Plan] = {}
        self._controlled: set[str] = set()
        self._commanded: dict[str, float] = {}  # vid -> along-lane acceleration asked for this step
        self.index: dict[str, int] = {}  # vehicle id -> row of the frame
        self.new_vehicles: list[str] = []
        self.frame: Frame | None = None
        self._started = False

    # -- lifecycle ---------------------------------------------------------------------------
    def command(self) -> list[str]:
        s = self.cfg.sim
        return ["sumo", "-c", str(self.scenario.sumocfg), "--seed", str(self.seed),
                "--step-length", repr(s.step_length), "--collision.action", "warn",
                "--collision.check-junctions", str(s.check_junction_collisions).lower(),
                "--collision.mingap-factor", repr(s.collision_mingap_factor),
                "--lanechange.duration", repr(s.lanechange_duration),
                "--no-step-log", "true", "--no-warnings", "true", "--duration-log.disable", "true",
                "--verbose", "false"] + ([] if self.teleports_allowed else ["--time-to-teleport", "-1"])

    def __enter__(self) -> "Simulation":
        try:
            self.ls.start(self.command())
        except Exception as e:  # libsumo raises TraCIException / FatalTraCIError with SUMO's message
            msg = str(e).strip().splitlines()[-1] if str(e).strip() else type(e).__name__
            raise ScenarioError(f"SUMO could not load {self.scenario.sumocfg}: {msg}") from None
        self._started = True
        return self

    def __exit__(self, *exc) -> None:
        if self._started:
            with contextlib.suppress(Exception):
                self.ls.close()
            self._started = False

    # -- stepping ----------------------------------------------------------------------------
    @property
    def time(self) -> float:
        return self.step_index * self.cfg.sim.step_length

    def step(self, record: bool, read: bool = True) -> None:
        """Advance one SUMO step; count incidents; check the controlled vehicles' accelerations;
        read every vehicle's state into :attr:`frame`, and into the history if ``record``
        (``read=False``: SUMO's step alone, for the benchmark; the frame goes stale)."""
        ls = self.ls
        try:
            ls.simulationStep()
        except Exception as e:  # a FatalTraCIError from SUMO itself
            raise ScenarioError(f"SUMO stopped at t = {self.time:g} s: {str(e).strip() or type(e).__name__}") from None
        self.step_index += 1
        cols = ls.simulation.getCollisions()
        tele = ls.simulation.getStartingTeleportIDList()
        self.step_collisions = [(c.collider, c.victim) for c in cols]
        if cols or tele:
            self.collisions += len(cols)
            self.teleports += len(tele)
            collided = {c.collider for c in cols} | {c.victim for c in cols}
            self.collided_vehicles |= collided
            self.teleported_vehicles |= set(tele)
            involved = collided | set(tele)
            self.incident_vehicles |= involved
            for vid in involved:
                s = self.history.slot_of.get(vid)
                if s is not None:
                    self.history.last_incident[s] = self.record_index + 1
        if read:
            self._read(record)
        if self._commanded:
            self._check_realised()

    def _read(self, record: bool) -> None:
        v = self.ls.vehicle
        ids = list(v.getIDList())
        slots, new = self.history.slots(ids)
        self.new_vehicles = [ids[i] for i in new]  # inserted since the last step
        for i in new:
            vid = ids[i]
            s = slots[i]
            self.history.length[s] = v.getLength(vid)
            self.history.width[s] = v.getWidth(vid)
            self._vtype_of[vid] = v.getTypeID(vid)
        n = len(ids)
        # map() over libsumo's getters is the cheapest per-vehicle loop Python offers
        front = np.array(list(map(v.getPosition, ids)), dtype=np.float64).reshape(n, 2)
        angle = np.fromiter(map(v.getAngle, ids), np.float64, n)
        ratio = self._geo_ratio
        lanes = list(map(v.getLaneID, ids))
        r = np.fromiter((ratio[ln] if ln in ratio else self._lane_ratio(ln) for ln in lanes), np.float64, n)
        raw = np.fromiter(map(v.getSpeed, ids), np.float64, n)
        speed = raw * r
        yaw = sumo_angle_to_yaw(angle)
        length, width = self.history.length[slots], self.history.width[slots]
        centre = front - (0.5 * length)[:, None] * np.stack([np.cos(yaw), np.sin(yaw)], 1)
        self.frame = Frame(ids, centre, yaw, speed, np.stack([length, width], 1))
        self.current_ids, self.current_slots = ids, slots
        self._raw_speed, self._ratio = raw, r
        self.index = {vid: i for i, vid in enumerate(ids)}  # vehicle id -> row of the frame
        if record:
            self.record_index += 1
            self.last_record_step = self.step_index
            # the incident stamp was set against the upcoming record index; keep it
            self.history.record(slots, centre, speed, yaw)

    def past(self, window: int) -> Past:
        """Every vehicle of :attr:`frame` about ``window`` history intervals ago, from the history:
        ``window`` records before the newest at a record step (the state a dataset row holds there),
        ``window - 1`` records before otherwise. Vehicles not recorded then are not ``valid``."""
        hist, slots = self.history, self.current_slots
        back = window if self.last_record_step == self.step_index else window - 1
        j = (hist.head - back) % hist.h
        dt = back * self.cfg.history_stride * self.cfg.sim.step_length + \
            (self.step_index - self.last_record_step) * self.cfg.sim.step_length
        valid = hist.valid[j, slots] & (self.record_index >= back)
        return Past(hist.pos[j, slots], hist.yaw[j, slots], hist.speed[j, slots], valid, dt)

    def usable(self) -> np.ndarray:
        """Per vehicle of the frame: a full history and no incident inside its window (what a scene's
        agents must have). Shapes: (V,) bool."""
        h, slots = self.history.h, self.current_slots
        return self.history.full(slots) & (self.history.last_incident[slots] <= self.record_index - h)

    def pending_insertions(self) -> bool:
        """Whether vehicles still wait to be inserted (the warm-up lasts until none do)."""
        return bool(self.ls.simulation.getPendingVehicles())

    # -- control -----------------------------------------------------------------------------
    def take_control(self, vids) -> None:
        """Hand the speed of ``vids`` to :meth:`apply_control` (SUMO keeps steering and lane changes)."""
        for vid in vids:
            if vid not in self._controlled:
                self.ls.vehicle.setSpeedMode(vid, SPEED_MODE_EXPERT)
                self._controlled.add(vid)

    def apply_control(self, index: np.ndarray, throttle: np.ndarray, brake: np.ndarray) -> None:
        """Command the vehicles ``index`` (into :attr:`frame`) for the next step.

        The command becomes an over-ground acceleration through the forward longitudinal model
        (:func:`rlrn_data.agents.actuator.command_accel`); SUMO gets the along-lane speed that
        realises it (over-ground speeds are SUMO's times the lane ratio). Shapes: (E,) each."""
        dt = self.cfg.sim.step_length
        accel = command_accel(throttle, brake, self.frame.speed[index], self.cfg.labels, dt)
        raw, ratio = self._raw_speed[index], self._ratio[index]
        target = np.maximum(raw + accel * dt / ratio, 0.0)
        set_speed = self.ls.vehicle.setSpeed
        ids = self.current_ids
        for k, i in enumerate(index):
            vid = ids[i]
            set_speed(vid, float(target[k]))
            self._commanded[vid] = float((target[k] - raw[k]) / dt)

    def follower(self, vid: str, reach: float) -> tuple[str, float]:
        """The vehicle behind ``vid`` in its lane within ``reach`` [m] and the bumper gap [m] to it
        (SUMO's gap plus the follower's minGap); ("", inf) when there is none."""
        v = self.ls.vehicle
        fid, gap = v.getFollower(vid, reach)
        if not fid or gap < -1e3:  # SUMO reports ("", -1) without a follower
            return "", float("inf")
        return fid, float(gap) + float(v.getMinGap(fid))

    def lane_index(self, vid: str) -> int:
        return int(self.ls.vehicle.getLaneIndex(vid))

    # -- events (rlrn_data.events): background vehicles told what to do --------------------------
    def leader(self, vid: str, reach: float) -> tuple[str, float]:
        """The vehicle ahead of ``vid`` on its lanes within ``reach`` [m] and the bumper gap to it (SUMO's
        gap plus ``vid``'s minGap); ("", inf) when there is none."""
        v = self.ls.vehicle
        found = v.getLeader(vid, reach)
        if not found or not found[0]:
            return "", float("inf")
        return found[0], float(found[1]) + float(v.getMinGap(vid))

    def leaders_beside(self, vid: str, side: str) -> list[tuple[str, float]]:
        """Vehicles ahead of ``vid`` in the lane to its ``side`` (left | right) and the bumper gap from its
        front to their rear (SUMO's gap plus its minGap); [] where there is no such lane."""
        v = self.ls.vehicle
        found = v.getLeftLeaders(vid, False) if side == "left" else v.getRightLeaders(vid, False)
        gap0 = float(v.getMinGap(vid))
        return [(fid, float(gap) + gap0) for fid, gap in found if fid]

    def length_of(self, vid: str) -> float:
        """[m] ``vid``'s length."""
        i = self.index.get(vid)
        return float(self.frame.size[i, 0]) if i is not None else float(self.ls.vehicle.getLength(vid))

    def speed_of(self, vid: str) -> float:
        """[m/s] SUMO's speed of ``vid`` now."""
        return float(self.ls.vehicle.getSpeed(vid))

    def speed_mode(self, vid: str) -> int:
        return int(self.ls.vehicle.getSpeedMode(vid))

    def set_speed_mode(self, vid: str, mode: int) -> None:
        self.ls.vehicle.setSpeedMode(vid, int(mode))

    def lane_change_mode(self, vid: str) -> int:
        return int(self.ls.vehicle.getLaneChangeMode(vid))

    def slow_down(self, vid: str, speed: float, duration: float) -> None:
        """SUMO's ``slowDown``: the speed of ``vid`` goes linearly to ``speed`` [m/s] in ``duration`` [s]."""
        self.ls.vehicle.slowDown(vid, float(speed), float(duration))

    def hold_speed(self, vid: str, speed: float) -> None:
        """``vid`` drives at ``speed`` [m/s] (within its speed mode's limits) until :meth:`release_speed`."""
        self.ls.vehicle.setSpeed(vid, float(speed))

    def release_speed(self, vid: str) -> None:
        """``vid`` drives under SUMO's car-following model again."""
        self.ls.vehicle.setSpeed(vid, -1.0)

    def change_lane_to(self, vid: str, lane: int, duration: float) -> bool:
        """Ask SUMO to move ``vid`` to lane index ``lane`` of its edge and keep it there ``duration`` [s];
        False where that lane does not exist on its edge."""
        v = self.ls.vehicle
        edge = v.getRoadID(vid)
        if not edge or edge.startswith(":") or not 0 <= lane < self.ls.edge.getLaneNumber(edge):
            return False
        v.changeLane(vid, int(lane), float(duration))
        return True

    def set_lane_change_mode(self, vid: str, mode: int) -> None:
        """SUMO's laneChangeMode bit set for ``vid`` (see :data:`LANE_CHANGE_STRATEGIC_ONLY`)."""
        self.ls.vehicle.setLaneChangeMode(vid, mode)

    def change_lane(self, vid: str, direction: int, duration: float) -> None:
        """Ask SUMO to move ``vid`` one lane left (+1) or right (-1) and stay there ``duration`` [s];
        SUMO makes the change when it is safe (and ignores it where there is no such lane)."""
        self.ls.vehicle.changeLaneRelative(vid, int(direction), float(duration))

    def _check_realised(self) -> None:
        got = self.ls.vehicle.getAcceleration
        tol = self.cfg.expert.accel_tolerance
        for vid, want in self._commanded.items():
            if vid in self.index and vid not in self.incident_vehicles:
                miss = abs(got(vid) - want)
                self.control_steps += 1
                if miss > tol:
                    self.unrealised_steps += 1
                    self.max_unrealised = max(self.max_unrealised, miss)
        self._commanded.clear()

    def motion(self, vids: list[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Of ``vids`` now: present (E,) bool, world yaw (E,) [rad] and the acceleration SUMO applied in
        the last step (E,) [m/s^2], over ground (NaN where absent)."""
        present = np.array([vid in self.index for vid in vids], bool)
        yaw = np.full(len(vids), np.nan)
        accel = np.full(len(vids), np.nan)
        got = self.ls.vehicle.getAcceleration
        for k, vid in enumerate(vids):
            i = self.index.get(vid)
            if i is not None:
                yaw[k] = self.frame.yaw[i]
                accel[k] = got(vid) * self._ratio[i]
        return present, yaw, accel

    # -- vehicles ----------------------------------------------------------------------------
    def vtype(self, vid: str) -> str:
        return self._vtype_of.get(vid, "")

    def vehicle_class(self, vid: str) -> str:
        return self.ls.vehicle.getVehicleClass(vid)

    def route_edges(self, vid: str) -> tuple[str, ...]:
        return tuple(self.ls.vehicle.getRoute(vid))

    # -- lanes -------------------------------------------------------------------------------
    def _lane_ratio(self, lane: str) -> float:
        """Shape arc length over SUMO length of a lane: SUMO advances vehicles along the edge's
        length, so on a curved lane the centre moves over ground ``speed * ratio``."""
        r = 1.0
        if lane:
            pts, cum = self.lane_shape(lane)
            length = self.ls.lane.getLength(lane)
            if length > 0.1 and cum[-1] > 0.1:
                r = float(cum[-1] / length)
        self._geo_ratio[lane] = r
        return r

    def lane_shape(self, lane_id: str) -> tuple[np.ndarray, np.ndarray]:
        """(points (P, 2), cumulative arc length (P,)) of a lane's centre line, cached."""
        hit = self._lane_shapes.get(lane_id)
        if hit is None:
            pts = np.asarray(self.ls.lane.getShape(lane_id), dtype=np.float64)
            seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
            hit = (pts, np.concatenate([[0.0], np.cumsum(seg)]))
            self._lane_shapes[lane_id] = hit
        return hit

    def lane_speed(self, lane_id: str) -> float:
        hit = self._lane_speed.get(lane_id)
        if hit is None:
            hit = self._lane_speed[lane_id] = float(self.ls.lane.getMaxSpeed(lane_id))
        return hit

    def _via(self, from_lane: str, to_lane: str) -> str:
        """The internal lane that connects two consecutive lanes ('' if none), cached."""
        key = (from_lane, to_lane)
        hit = self._vias.get(key)
        if hit is None:
            hit = next((link[4] for link in self.ls.lane.getLinks(from_lane) if link[0] == to_lane), "") or ""
            self._vias[key] = hit
        return hit

    # -- planned paths -----------------------------------------------------------------------
    def planned_path(self, vid: str, spacing: float, count: int) -> PlannedPath | None:
        """The vehicle's planned path ahead along its best lanes: the foot point and ``count``
        waypoints every ``spacing`` metres (world frame), its route command and the speed limit ahead.

        None when SUMO gives no best lanes (a junction-internal lane the current plan does not cover).
        The plan (the lanes ahead as one polyline) is made when the vehicle enters a lane whose best
        lanes differ from the plan's, or when the polyline runs short; otherwise the step only looks up
        where the vehicle is on it.
        """
        v = self.ls.vehicle
        lane_id = v.getLaneID(vid)
        if not lane_id:
            return None
        i = self.index.get(vid)
        half = 0.5 * float(self.frame.size[i, 0]) if i is not None else 0.0
        lane_pos = v.getLanePosition(vid) - half
        need = spacing * count + 1.0
        plan = self._plans.get(vid)
        if lane_id.startswith(":"):
            if plan is None or lane_id not in plan.start:
                return None
        elif plan is None or plan.key[0] != lane_id:  # SUMO's best lanes are per lane: ask on a new lane only
            key = self._plan_key(vid, lane_id)
            if key is None:
                return None
            if plan is None or plan.key != key:
                plan = self._plans[vid] = self._build_plan(key, need)
        s0 = plan.start[lane_id] + lane_pos * plan.scale.get(lane_id, 1.0)
        if lane_id in plan.start and s0 + need > plan.cum[-1] and not lane_id.startswith(":"):
            plan = self._plans[vid] = self._build_plan(plan.key, need)
            s0 = plan.start[lane_id] + lane_pos * plan.scale.get(lane_id, 1.0)
        s0 = max(s0, 0.0)
        s = s0 + spacing * np.arange(count + 1)
        pts = interp_polyline(plan.pts, plan.cum, np.minimum(s, plan.cum[-1]))
        beyond = s > plan.cum[-1]
        if beyond.any():  # the plan ends (a route that ends): straight on
            d = plan.pts[-1] - plan.pts[-2]
            pts[beyond] = plan.pts[-1] + (s[beyond] - plan.cum[-1])[:, None] * d / max(np.hypot(*d), 1e-9)
        ahead = (plan.lim_hi > s0) & (plan.lim_lo < s0 + self.cfg.expert.limit_lookahead)
        limit = float(plan.lim_v[ahead].min()) if ahead.any() else float(plan.lim_v[-1])
        return PlannedPath(pts, plan.command, lane_id, limit)

    def _plan_key(self, vid: str, lane_id: str) -> tuple | None:
        best = self.ls.vehicle.getBestLanes(vid)
        entry = next((b for b in best if b[0] == lane_id), None)
        if entry is None:
            return None
        offset = int(entry[3])
        target = entry
        if offset != 0:
            edge, _, idx = lane_id.rpartition("_")
            want = f"{edge}_{int(idx) + offset}"
            target = next((b for b in best if b[0] == want), entry)
        nxt = tuple(ln for ln in target[5] if ln and not ln.startswith(":"))
        if nxt and nxt[0] == target[0]:  # SUMO lists the lane itself first
            nxt = nxt[1:]
        return (lane_id, offset, target[0], nxt)

    def _build_plan(self, key: tuple, need: float) -> _Plan:
        lane_id, offset, target, nxt = key
        command = 0 if offset == 0 else (1 if offset > 0 else 2)
        lanes = [target]
        for ln in nxt:  # the junction-internal lane between two lanes keeps the path continuous
            via = self._via(lanes[-1], ln)
            if via:
                lanes.append(via)
            lanes.append(ln)
        pieces, start, scale, lo, hi, lim = [], {}, {}, [], [], []
        got = 0.0
        first_len = self.lane_shape(target)[1][-1]
        for ln in lanes:
            pts, cum = self.lane_shape(ln)
            start[ln] = got
            # SUMO measures positions along the edge's length; a curved lane's shape is longer (outer) or
            # shorter (inner), so positions scale to the shape's arc length
            scale[ln] = cum[-1] / max(self.ls.lane.getLength(ln), 1e-9)
            lo.append(got)
            hi.append(got + cum[-1])
            lim.append(self.lane_speed(ln))
            pieces.append(pts)
            got += cum[-1]
            if got >= first_len + 2.0 * need:
                break
        if lane_id != target:  # a lane change ahead: the current lane maps onto the target lane
            start[lane_id], scale[lane_id] = 0.0, scale[target]
        path = np.concatenate(pieces)
        keep = np.concatenate([[True], np.linalg.norm(np.diff(path, axis=0), axis=1) > 1e-6])  # lane joints
        path = path[keep]
        seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
        return _Plan(key, path, np.concatenate([[0.0], np.cumsum(seg)]), start, scale, np.array(lo), np.array(hi),
                     np.array(lim), command)
