"""A libsumo session and the rolling history of every vehicle's state.

libsumo runs one simulation per process at a time (it can be restarted after ``close``); the
collector runs one :class:`Simulation` per worker process. States are read with plain getters
(measured faster than subscriptions in libsumo) once per *record* step — every
``history_stride`` SUMO steps — for all vehicles into arrays.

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
import math
from dataclasses import dataclass, field

import numpy as np

from .config import DatasetConfig
from .errors import ScenarioError
from .geometry import sumo_angle_to_yaw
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


class Simulation:
    """One libsumo run of a scenario with a seed. Use as a context manager (closes SUMO)."""

    def __init__(self, scenario: Scenario, cfg: DatasetConfig, seed: int):
        self.scenario = scenario
        self.cfg = cfg
        self.seed = seed
        self.ls = import_libsumo()
        self.step_index = 0
        self.record_index = -1
        self.collisions = 0
        self.teleports = 0
        self.incident_vehicles: set[str] = set()
        self.history = HistoryBuffer(h=cfg.sampling.history_len)
        self._lane_shapes: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self._vtype_of: dict[str, str] = {}
        self._vias: dict[tuple[str, str], str] = {}
        self._geo_ratio: dict[str, float] = {}
        self._started = False

    # -- lifecycle ---------------------------------------------------------------------------
    def command(self) -> list[str]:
        s = self.cfg.sim
        return ["sumo", "-c", str(self.scenario.sumocfg), "--seed", str(self.seed),
                "--step-length", repr(s.step_length), "--collision.action", "warn",
                "--collision.check-junctions", "true", "--lanechange.duration", repr(s.lanechange_duration),
                "--no-step-log", "true", "--no-warnings", "true", "--duration-log.disable", "true",
                "--verbose", "false"]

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

    def step(self, record: bool) -> None:
        """Advance one SUMO step; count incidents; if ``record``, read all states into history."""
        ls = self.ls
        ls.simulationStep()
        self.step_index += 1
        cols = ls.simulation.getCollisions()
        tele = ls.simulation.getStartingTeleportIDList()
        if cols or tele:
            self.collisions += len(cols)
            self.teleports += len(tele)
            involved = {c.collider for c in cols} | {c.victim for c in cols} | set(tele)
            self.incident_vehicles |= involved
            for vid in involved:
                s = self.history.slot_of.get(vid)
                if s is not None:
                    self.history.last_incident[s] = self.record_index + 1
        if record:
            self._record()

    def _record(self) -> None:
        ls = self.ls
        v = ls.vehicle
        ids = list(v.getIDList())
        slots, new = self.history.slots(ids)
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
        speed = np.fromiter(map(v.getSpeed, ids), np.float64, n) * r
        yaw = sumo_angle_to_yaw(angle)
        half = 0.5 * self.history.length[slots]
        centre = front - half[:, None] * np.stack([np.cos(yaw), np.sin(yaw)], 1)
        self.record_index += 1
        # the incident stamp was set against the upcoming record index; keep it
        self.history.record(slots, centre, speed, yaw)
        self.current_ids = ids
        self.current_slots = slots

    def lane_ratio(self, lane: str) -> float:
        """The (cached) shape-to-length ratio of a lane; see :meth:`_lane_ratio`."""
        hit = self._geo_ratio.get(lane)
        return self._lane_ratio(lane) if hit is None else hit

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

    def vtype(self, vid: str) -> str:
        return self._vtype_of.get(vid, "")

    # -- per-ego queries at sample time ------------------------------------------------------
    def lane_shape(self, lane_id: str) -> tuple[np.ndarray, np.ndarray]:
        """(points (P, 2), cumulative arc length (P,)) of a lane's centre line, cached."""
        hit = self._lane_shapes.get(lane_id)
        if hit is None:
            pts = np.asarray(self.ls.lane.getShape(lane_id), dtype=np.float64)
            seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
            hit = (pts, np.concatenate([[0.0], np.cumsum(seg)]))
            self._lane_shapes[lane_id] = hit
        return hit

    def planned_path(self, vid: str, length: float, centre_offset: float) -> tuple[np.ndarray, int, str] | None:
        """The ego's planned path ahead along its best lanes, in world coordinates.

        Returns (points (P, 2) starting at the ego's centre projected on the lane, command, lane id)
        or None when the ego is on a junction-internal lane (no best-lane information there).
        ``command``: 0 keep lane, 1 change left, 2 change right (SUMO best-lanes offset).
        """
        v = self.ls.vehicle
        lane_id = v.getLaneID(vid)
        if not lane_id or lane_id.startswith(":"):
            return None
        lane_pos = v.getLanePosition(vid) - centre_offset
        best = v.getBestLanes(vid)
        entry = next((b for b in best if b[0] == lane_id), None)
        if entry is None:
            return None
        offset = int(entry[3])
        command = 0 if offset == 0 else (1 if offset > 0 else 2)
        target = entry
        if offset != 0:
            edge, _, idx = lane_id.rpartition("_")
            want = f"{edge}_{int(idx) + offset}"
            target = next((b for b in best if b[0] == want), entry)
        nxt = [ln for ln in target[5] if ln and not ln.startswith(":")]
        if nxt and nxt[0] == target[0]:  # SUMO lists the lane itself first
            nxt = nxt[1:]
        lanes = [target[0]]
        for ln in nxt:  # put the junction-internal lane between two lanes, so the path is continuous
            via = self._via(lanes[-1], ln)
            if via:
                lanes.append(via)
            lanes.append(ln)
        pieces = []
        got = 0.0
        start = max(lane_pos, 0.0)
        for k, ln in enumerate(lanes):
            pts, cum = self.lane_shape(ln)
            if k == 0:
                # SUMO measures positions along the edge's length; a curved lane's shape is longer
                # (outer) or shorter (inner), so scale to the shape's arc length
                scale = cum[-1] / max(self.ls.lane.getLength(ln), 1e-9)
                s0 = min(start * scale, cum[-1])
                keep = cum > s0
                first = _interp_polyline(pts, cum, np.array([s0]))
                pts = np.concatenate([first, pts[keep]])
                got += cum[-1] - s0
            else:
                got += cum[-1]
            pieces.append(pts)
            if got >= length:
                break
        path = np.concatenate(pieces)
        # drop repeated points at lane joints
        keep = np.concatenate([[True], np.linalg.norm(np.diff(path, axis=0), axis=1) > 1e-6])
        return path[keep], command, lane_id


    def _via(self, from_lane: str, to_lane: str) -> str:
        """The internal lane that connects two consecutive lanes ('' if none), cached."""
        key = (from_lane, to_lane)
        hit = self._vias.get(key)
        if hit is None:
            hit = next((link[4] for link in self.ls.lane.getLinks(from_lane) if link[0] == to_lane), "") or ""
            self._vias[key] = hit
        return hit


def _interp_polyline(pts: np.ndarray, cum: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Points at arc lengths ``s`` (K,) along a polyline ``pts`` (P, 2) with arc lengths ``cum`` (P,)."""
    if len(pts) == 1:
        return np.repeat(pts, len(s), axis=0)
    x = np.interp(s, cum, pts[:, 0])
    y = np.interp(s, cum, pts[:, 1])
    return np.stack([x, y], axis=1)


def resample_path(path: np.ndarray, spacing: float, count: int) -> np.ndarray:
    """Waypoints at arc lengths spacing, 2*spacing, ... (count, 2) along ``path`` (P, 2).

    Beyond the path's end the last segment's direction is extrapolated."""
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1) if len(path) > 1 else np.zeros(0)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    s = spacing * np.arange(1, count + 1)
    out = _interp_polyline(path, cum, np.minimum(s, cum[-1]))
    beyond = s > cum[-1]
    if beyond.any() and len(path) > 1:
        d = path[-1] - path[-2]
        d = d / max(np.linalg.norm(d), 1e-9)
        out[beyond] = path[-1] + (s[beyond] - cum[-1])[:, None] * d
    return out


def path_heading_at(path: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Points (K, 2) and world yaw (K,) at arc lengths ``s`` (K,) along ``path`` (P >= 2, 2)."""
    seg_vec = np.diff(path, axis=0)
    seg = np.linalg.norm(seg_vec, axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    s = np.clip(s, 0.0, cum[-1])
    pts = _interp_polyline(path, cum, s)
    idx = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(seg) - 1)
    yaw = np.arctan2(seg_vec[idx, 1], seg_vec[idx, 0])
    return pts, yaw


def circular_mean(angles: np.ndarray) -> float:
    """Mean direction of angles [rad]; 0 for an empty input."""
    if len(angles) == 0:
        return 0.0
    return math.atan2(float(np.sin(angles).sum()), float(np.cos(angles).sum()))
