"""The geometry of the scenarios and the writer of their SUMO XML sources.

Every scenario is a divided highway laid along one closed *centreline*: an "egg" made of two end
circles of different radii joined by their outer tangents, optionally with a gentle S-bend on the
north straight. The centreline is traversed counter-clockwise (increasing arclength ``s``, starting
at the west end of the south straight). Two one-way carriageways run beside it, separated by a
median (right-hand traffic):

- carriageway ``A`` drives counter-clockwise on the *outside* of the centreline;
- carriageway ``B`` drives clockwise on the *inside*.

Each edge's shape is its left (median-side) border and its lanes spread to the right
(``spreadType="right"``), so a lane added on the right (a deceleration or acceleration lane) leaves
the other lanes where they are. Distances along a carriageway (``u``, [m]) are centreline distances
in its driving direction, starting where ``s = 0``.

An *interchange* on a carriageway is, in driving direction: a deceleration lane that opens on the
right, the diverge of a one-lane off-ramp, a short local road beside the highway, a one-lane on-ramp
and an acceleration lane that ends (its vehicles must merge left). The local road joins the off-ramp
to the on-ramp, so vehicles that leave come back and the population is constant.

``python -m sumo_scenarios.layout`` rewrites the ``.nod/.edg/.con/.typ/.rou.xml`` sources of every
scenario from the parameters below (``--check`` only compares); ``python -m sumo_scenarios.build``
then turns the sources into the ``.net.xml`` with netconvert. Both outputs are committed.
"""

from __future__ import annotations

import argparse
import math
import random
import sys
from dataclasses import dataclass
from pathlib import Path

from rlrn_common.files import write_atomic

from . import SCENARIO_ROOT


@dataclass(frozen=True)
class Interchange:
    """Off-ramp -> local road -> on-ramp on one carriageway (lengths along the highway, [m])."""

    start: float  # [m] distance u where the deceleration lane opens
    decel: float = 120.0  # [m] deceleration lane (4th lane on the right)
    ramp: float = 130.0  # [m] along-road extent of the off-ramp and of the on-ramp
    local: float = 140.0  # [m] local road between them
    accel: float = 200.0  # [m] acceleration lane after the on-ramp joins
    offset: float = 40.0  # [m] lateral distance of the local road from the highway's right border

    def nodes(self) -> dict[str, float]:
        """Distances u of the interchange's points, in driving order."""
        d = self.start + self.decel
        x = d + self.ramp
        y = x + self.local
        m = y + self.ramp
        return {"decel": self.start, "diverge": d, "local_start": x, "local_end": y, "merge": m,
                "accel_end": m + self.accel}


@dataclass(frozen=True)
class Bump:
    """A gentle symmetric S-bend on the north straight: +angle, -2 angle, +angle."""

    radius: float  # [m]
    angle: float  # [deg] of the first and last arc; negative bends outwards
    straight: float  # [m] straight pieces between the arcs
    start: float  # [m] from the east end of the north straight


@dataclass(frozen=True)
class Fleet:
    """Vehicles per carriageway, and which of them take the ramps (routes repeat every lap)."""

    basic: int  # vType "basic" per carriageway
    behaviour: int  # vType "behaviour" (the egos) per carriageway
    basic_ramp_share: float  # share of basic vehicles whose route uses at least one interchange
    behaviour_ramp_share: float


@dataclass(frozen=True)
class Layout:
    """All the parameters of one scenario; the sources are a pure function of it."""

    name: str
    big_radius: float  # [m] centreline radius of the east end
    small_radius: float  # [m] centreline radius of the west end
    centre_distance: float  # [m] between the centres of the two end circles
    bump: Bump | None
    speed: float  # [m/s] highway speed limit
    small_end_speed: float  # [m/s] speed limit around the tight west end
    ramp_speed: float  # [m/s] on- and off-ramps
    local_speed: float  # [m/s] local roads
    interchanges: dict[str, tuple[Interchange, ...]]  # carriageway ("A"/"B") -> interchanges
    fleet: Fleet
    seed: int  # of the placement jitter and the route assignment (the sources are deterministic)
    lanes: int = 3
    lane_width: float = 3.5  # [m]
    median: float = 4.0  # [m] between the two carriageways' left borders
    repeat: int = 1000  # laps in every route (``repeat`` attribute): > 20 h of driving


HIGHWAY = Layout(
    name="highway",
    big_radius=300.0, small_radius=150.0, centre_distance=800.0,
    bump=Bump(radius=1000.0, angle=-5.0, straight=80.0, start=140.0),
    speed=33.33, small_end_speed=27.78, ramp_speed=16.67, local_speed=13.89,
    interchanges={
        "A": (Interchange(start=40.0), Interchange(start=1000.0)),
        "B": (Interchange(start=470.0), Interchange(start=2270.0)),
    },
    fleet=Fleet(basic=150, behaviour=10, basic_ramp_share=0.2, behaviour_ramp_share=0.0),
    seed=4,
)

TINY = Layout(
    name="tiny",
    big_radius=80.0, small_radius=50.0, centre_distance=140.0,
    bump=None,
    speed=22.22, small_end_speed=19.44, ramp_speed=13.89, local_speed=11.11,
    interchanges={
        "A": (Interchange(start=40.0, decel=50.0, ramp=60.0, local=40.0, accel=90.0, offset=15.0),),
        "B": (),
    },
    fleet=Fleet(basic=20, behaviour=3, basic_ramp_share=0.2, behaviour_ramp_share=0.0),
    seed=4,
)

LAYOUTS = {layout.name: layout for layout in (HIGHWAY, TINY)}


# -- the centreline --------------------------------------------------------------------------------

@dataclass(frozen=True)
class _Piece:
    s0: float  # [m] arclength at the start
    length: float  # [m]
    x: float
    y: float
    heading: float  # [rad] at the start, counter-clockwise from +x
    curvature: float  # [1/m], > 0 turns left

    def pose(self, t: float) -> tuple[float, float, float]:
        k, h = self.curvature, self.heading
        if k == 0.0:
            return self.x + t * math.cos(h), self.y + t * math.sin(h), h
        h1 = h + k * t
        return self.x + (math.sin(h1) - math.sin(h)) / k, self.y - (math.cos(h1) - math.cos(h)) / k, h1


class Centreline:
    """The closed centreline as straights and arcs; ``pose(s)`` for any arclength s (wraps)."""

    def __init__(self, layout: Layout):
        r1, r2, d = layout.big_radius, layout.small_radius, layout.centre_distance
        alpha = math.asin((r1 - r2) / d)
        straight = d * math.cos(alpha)
        # (length, curvature) pieces, counter-clockwise from the west end of the south straight
        spec: list[tuple[float, float]] = [(straight, 0.0), (r1 * (math.pi + 2 * alpha), 1.0 / r1)]
        if layout.bump is None:
            spec.append((straight, 0.0))
        else:
            b = layout.bump
            a = math.radians(b.angle)
            arc = abs(b.radius * a)
            k = math.copysign(1.0 / b.radius, a)
            extent = 4 * b.radius * math.sin(abs(a)) + 2 * b.straight * math.cos(a)
            rest = straight - b.start - extent
            if rest < 0:
                raise ValueError(f"{layout.name}: the bump does not fit on the north straight")
            spec += [(b.start, 0.0), (arc, k), (b.straight, 0.0), (2 * arc, -k), (b.straight, 0.0),
                     (arc, k), (rest, 0.0)]
        spec.append((r2 * (math.pi - 2 * alpha), 1.0 / r2))
        # start point: on the small circle (centre at the origin), below it
        heading = -alpha
        x, y = r2 * math.sin(heading), -r2 * math.cos(heading)
        self.pieces: list[_Piece] = []
        s = 0.0
        for length, k in spec:
            piece = _Piece(s, length, x, y, heading, k)
            self.pieces.append(piece)
            x, y, heading = piece.pose(length)
            s += length
        self.length = s
        if math.hypot(x - self.pieces[0].x, y - self.pieces[0].y) > 1e-6:
            raise AssertionError(f"{layout.name}: centreline does not close")
        last = self.pieces[-1]
        self.small_end = (last.s0, last.s0 + last.length)

    def piece_at(self, s: float) -> _Piece:
        s %= self.length
        for p in self.pieces:
            if s < p.s0 + p.length:
                return p
        return self.pieces[-1]

    def pose(self, s: float) -> tuple[float, float, float]:
        p = self.piece_at(s)
        return p.pose((s % self.length) - p.s0)

    def breakpoints(self) -> list[float]:
        return [p.s0 for p in self.pieces]


class Carriageway:
    """One direction: maps (u, lateral) to world x, y; lateral is measured to the driver's right."""

    def __init__(self, name: str, centreline: Centreline):
        self.name, self.c = name, centreline
        self.sign = 1.0 if name == "A" else -1.0  # A follows s, B runs against it

    def s_of(self, u: float) -> float:
        return (self.sign * u) % self.c.length

    def point(self, u: float, lateral: float) -> tuple[float, float]:
        x, y, h = self.c.pose(self.s_of(u))
        # right of the driving direction: for A (along s) (sin h, -cos h); for B the opposite
        return x + self.sign * lateral * math.sin(h), y - self.sign * lateral * math.cos(h)

    def curvature(self, u: float) -> float:
        """Of the centreline at u [1/m] (absolute value)."""
        return abs(self.c.piece_at(self.s_of(u)).curvature)

    def u_breakpoints(self, u0: float, u1: float) -> list[float]:
        """Distances u in (u0, u1) where a centreline piece starts or ends."""
        out = []
        length = self.c.length
        for s in self.c.breakpoints():
            u = s if self.sign > 0 else (length - s) % length
            for k in range(-1, 3):
                v = u + k * length
                if u0 < v < u1:
                    out.append(v)
        return sorted(out)

    def polyline(self, u0: float, u1: float, lateral, max_angle: float = 0.5, max_step: float = 4.0,
                 varying: bool = False) -> list[tuple[float, float]]:
        """Shape from u0 to u1 at ``lateral(u)`` [m]; a vertex at least every ``max_angle`` degrees of
        centreline heading (or ``max_step`` metres, where the lateral offset varies or on curves)."""
        cuts = [u0, *self.u_breakpoints(u0, u1), u1]
        us: list[float] = []
        for a, b in zip(cuts, cuts[1:]):
            k = self.curvature((a + b) / 2)
            step = math.inf
            if k > 0:
                step = min(max_step, math.radians(max_angle) / k)
            if varying:
                step = min(step, max_step)
            n = max(1, math.ceil((b - a) / step - 1e-9)) if math.isfinite(step) else 1
            us += [a + (b - a) * i / n for i in range(n)]
        us.append(u1)
        return [self.point(u, lateral(u)) for u in us]


def _smoothstep(t: float) -> float:
    t = min(1.0, max(0.0, t))
    return t * t * (3 - 2 * t)


# -- the network sources -------------------------------------------------------------------------

@dataclass
class _Edge:
    id: str
    frm: str
    to: str
    type: str
    shape: list[tuple[float, float]]
    lanes: int | None = None  # None: the type's
    speed: float | None = None
    u0: float = 0.0
    u1: float = 0.0
    mainline: bool = False
    accel_lane: bool = False  # lane 0 is an acceleration lane


@dataclass
class _Network:
    nodes: dict[str, tuple[float, float]]
    edges: list[_Edge]
    connections: list[tuple[str, str, int, int]]  # (from, to, fromLane, toLane)
    routes: dict[str, list[str]]  # route id -> edges of one lap, per carriageway variant
    route_carriageway: dict[str, str]
    route_interchanges: dict[str, tuple[int, ...]]


def _fmt(v: float) -> str:
    return f"{v:.2f}"


def _shape(points: list[tuple[float, float]]) -> str:
    return " ".join(f"{_fmt(x)},{_fmt(y)}" for x, y in points)


def _network(layout: Layout) -> _Network:
    centre = Centreline(layout)
    length = centre.length
    left = layout.median / 2  # lateral of the carriageway's left border
    right = left + layout.lanes * layout.lane_width  # of its right border (without added lanes)
    nodes: dict[str, tuple[float, float]] = {}
    edges: list[_Edge] = []
    connections: list[tuple[str, str, int, int]] = []
    routes: dict[str, list[str]] = {}
    route_cw: dict[str, str] = {}
    route_x: dict[str, tuple[int, ...]] = {}
    for cw_name in ("A", "B"):
        cw = Carriageway(cw_name, centre)
        # points of the mainline where an edge must end: speed zone of the west end + interchanges
        s_a, s_b = centre.small_end  # the west end is the last centreline piece: s_b == length
        zone = (s_a, length) if cw.sign > 0 else (0.0, length - s_a)
        marks: dict[float, str] = {zone[0] % length: "zone", zone[1] % length: "zone"}
        xs = layout.interchanges.get(cw_name, ())
        for i, x in enumerate(xs, 1):
            for role, u in x.nodes().items():
                if role in ("local_start", "local_end"):
                    continue
                if not 0.0 <= u < length:
                    raise ValueError(f"{layout.name}: interchange {cw_name}{i} leaves the lap")
                marks[u] = f"x{i}.{role}"
        cuts = sorted(marks)
        if cuts[0] > 1e-9:
            cuts.insert(0, 0.0)
            marks[0.0] = "start"
        in_zone = lambda u: zone[0] <= u < zone[1]  # noqa: E731
        main_ids = []
        for k, u0 in enumerate(cuts):
            u1 = cuts[k + 1] if k + 1 < len(cuts) else length
            nid = f"{cw_name}{k}"
            nodes[nid] = cw.point(u0, left)
            eid = f"{cw_name}{k}"
            to = f"{cw_name}{k + 1}" if k + 1 < len(cuts) else f"{cw_name}0"
            role = marks[u0]
            lanes = layout.lanes + 1 if role.endswith((".decel", ".merge")) else None
            edges.append(_Edge(eid, nid, to, "highway", cw.polyline(u0, u1, lambda u: left),
                               lanes=lanes, speed=layout.small_end_speed if in_zone(u0) else None,
                               u0=u0, u1=u1, mainline=True, accel_lane=role.endswith(".merge")))
            main_ids.append(eid)
        by_role = {marks[e.u0]: e for e in edges if e.mainline and e.id.startswith(cw_name)}
        n = layout.lanes
        # lane-level connections around each interchange, and its ramps
        detours: dict[int, tuple[str, list[str], str]] = {}  # i -> (decel edge, ramp edges, accel edge)
        for i, x in enumerate(xs, 1):
            pts = x.nodes()
            decel, mid = by_role[f"x{i}.decel"], by_role[f"x{i}.diverge"]
            accel, post = by_role[f"x{i}.merge"], by_role[f"x{i}.accel_end"]
            pre = main_ids[main_ids.index(decel.id) - 1]  # cyclic
            connections += [(pre, decel.id, j, j + 1) for j in range(n)]
            connections += [(decel.id, mid.id, j + 1, j) for j in range(n)]
            connections.append((decel.id, f"{cw_name}_off{i}", 0, 0))
            connections += [(mid.id, accel.id, j, j + 1) for j in range(n)]
            connections.append((f"{cw_name}_on{i}", accel.id, 0, 0))
            connections += [(accel.id, post.id, j + 1, j) for j in range(n)]  # lane 0 ends: merge left
            far = right + x.offset
            u_d, u_x, u_y, u_m = pts["diverge"], pts["local_start"], pts["local_end"], pts["merge"]
            nx, ny = f"{cw_name}_x{i}a", f"{cw_name}_x{i}b"
            nodes[nx] = cw.point(u_x, far)
            nodes[ny] = cw.point(u_y, far)
            def out(u, a=u_d, b=u_x):  # off-ramp: from the highway's right border out to the local road
                return right + x.offset * _smoothstep((u - a) / (b - a))

            def back(u, a=u_y, b=u_m):  # on-ramp: back in
                return right + x.offset * (1.0 - _smoothstep((u - a) / (b - a)))

            off = _Edge(f"{cw_name}_off{i}", mid.frm, nx, "ramp", cw.polyline(u_d, u_x, out, varying=True),
                        u0=u_d, u1=u_x)
            loc = _Edge(f"{cw_name}_local{i}", nx, ny, "local", cw.polyline(u_x, u_y, lambda u, f=far: f),
                        u0=u_x, u1=u_y)
            on = _Edge(f"{cw_name}_on{i}", ny, accel.frm, "ramp", cw.polyline(u_y, u_m, back, varying=True),
                       u0=u_y, u1=u_m)
            edges += [off, loc, on]
            connections += [(off.id, loc.id, 0, 0), (loc.id, on.id, 0, 0)]
            detours[i] = (decel.id, [off.id, loc.id, on.id], accel.id)
        # route variants: every subset of the interchanges (in practice: none, each one, all)
        subsets: list[tuple[int, ...]] = [()] + [(i,) for i in detours]
        if len(detours) > 1:
            subsets.append(tuple(detours))
        for sub in subsets:
            lap: list[str] = []
            until = None  # while on a detour: the mainline edge where it rejoins
            for eid in main_ids:
                if until is not None and eid != until:
                    continue
                until = None
                lap.append(eid)
                leave = next((i for i in sub if detours[i][0] == eid), None)
                if leave is not None:
                    lap += detours[leave][1]
                    until = detours[leave][2]
            rid = f"{cw_name}_main" if not sub else f"{cw_name}_via" + "".join(str(i) for i in sub)
            routes[rid] = lap
            route_cw[rid] = cw_name
            route_x[rid] = sub
    return _Network(nodes, edges, connections, routes, route_cw, route_x)


def _header(layout: Layout, what: str) -> str:
    return (f'<?xml version="1.0" encoding="UTF-8"?>\n'
            f"<!-- {layout.name}: {what}.\n"
            f"     Written by `python -m sumo_scenarios.layout` from {layout.name.upper()} in\n"
            f"     sumo_scenarios/layout.py: edit the parameters there, not this file. -->\n")


def _nodes_xml(layout: Layout, net: _Network) -> str:
    lines = [_header(layout, "junctions (carriageway A counter-clockwise outside, B clockwise inside)"),
             "<nodes>"]
    for nid, (x, y) in net.nodes.items():
        lines.append(f'    <node id="{nid}" x="{_fmt(x)}" y="{_fmt(y)}" type="priority"/>')
    lines.append("</nodes>")
    return "\n".join(lines) + "\n"


def _edges_xml(layout: Layout, net: _Network) -> str:
    lines = [_header(layout, "edges; each shape is the edge's left (median-side) border, lanes spread right"),
             "<edges>"]
    for e in net.edges:
        attrs = f'id="{e.id}" from="{e.frm}" to="{e.to}" type="{e.type}"'
        if e.lanes is not None:
            attrs += f' numLanes="{e.lanes}"'
        if e.speed is not None:
            attrs += f' speed="{e.speed:.2f}"'
        attrs += f' spreadType="right" shape="{_shape(e.shape)}"'
        if e.accel_lane:
            lines.append(f"    <edge {attrs}>")
            lines.append('        <lane index="0" acceleration="true"/>')
            lines.append("    </edge>")
        else:
            lines.append(f"    <edge {attrs}/>")
    lines.append("</edges>")
    return "\n".join(lines) + "\n"


def _connections_xml(layout: Layout, net: _Network) -> str:
    lines = [_header(layout, "lane connections around the interchanges (the acceleration lane has none: "
                     "it ends)"), "<connections>"]
    for frm, to, fl, tl in net.connections:
        lines.append(f'    <connection from="{frm}" to="{to}" fromLane="{fl}" toLane="{tl}"/>')
    lines.append("</connections>")
    return "\n".join(lines) + "\n"


def _types_xml(layout: Layout) -> str:
    w = layout.lane_width
    return "\n".join([
        _header(layout, "road types"),
        "<types>",
        f'    <type id="highway" priority="3" numLanes="{layout.lanes}" speed="{layout.speed:.2f}" width="{w}" '
        'disallow="pedestrian bicycle moped" oneway="true" spreadType="right"/>',
        f'    <type id="ramp" priority="2" numLanes="1" speed="{layout.ramp_speed:.2f}" width="{w}" '
        'disallow="pedestrian bicycle moped" oneway="true" spreadType="right"/>',
        f'    <type id="local" priority="1" numLanes="1" speed="{layout.local_speed:.2f}" width="{w}" '
        'disallow="pedestrian bicycle moped" oneway="true" spreadType="right"/>',
        "</types>",
    ]) + "\n"


VTYPES = """\
    <!-- basic: the background traffic (CARLA's "basic agents"). SUMO's Intelligent Driver Model (time
         gap tau=1 s, comfortable deceleration decel=2.5 m/s^2) and LC2013 lane changing. Slower than the
         egos and varied: desired speeds speedFactor ~ N(0.8, 0.1) of the limit (clipped to [0.5, 1.2]),
         so the egos catch up with them and follow; lcAssertive=1.5 accepts smaller gaps, so they also
         cut in ahead of the egos (from the next lane and from the on-ramps). IDM rather than SUMO's
         default Krauss: a Krauss driver brakes at its full decel whenever its safe speed drops, and an
         ego behind it then braked hard (over 3 m/s^2) about 13 times per 100 km for no reason it could
         see coming; the emergencies come from rlrn_data.events instead, each tagged with its cause. -->
    <vType id="basic" vClass="passenger" length="4.6" width="1.9" minGap="2.5" accel="2.6" decel="2.5"
           emergencyDecel="9.0" tau="1.0" speedFactor="normc(0.8,0.1,0.5,1.2)"
           carFollowModel="IDM" laneChangeModel="LC2013" lcAssertive="1.5" color="0.85,0.75,0.2"/>
    <!-- behaviour: the egos (CARLA's "behaviour agents"). Their speed is set every step by the
         rule-based expert of rlrn_data (speed mode 0), so SUMO's car-following model does not drive
         them; SUMO keeps lane keeping and lane changes (LC2013). lcSpeedGain=0.2: they seldom overtake,
         so they follow the slower traffic, as CARLA's BehaviorAgent does behind slow basic agents.
         accel/decel are what the expert's pedals reach (throttle 1: 2.6 m/s^2, brake 1: 8 m/s^2);
         decel=8 also tells the vehicles around how hard an ego may brake. -->
    <vType id="behaviour" vClass="passenger" length="4.6" width="1.9" minGap="2.5" accel="2.6" decel="8.0"
           emergencyDecel="9.0" tau="1.0" speedFactor="1.2" carFollowModel="Krauss" sigma="0"
           laneChangeModel="LC2013" lcSpeedGain="0.2" lcKeepRight="1.0" color="0.1,0.1,0.1"/>
"""


def _lane_length(cw: Carriageway, e: _Edge, lateral: float) -> float:
    pts = cw.polyline(e.u0, e.u1, lambda u: lateral)
    return sum(math.dist(a, b) for a, b in zip(pts, pts[1:]))


def _routes_xml(layout: Layout, net: _Network) -> str:
    """Every vehicle departs at t=0 on a mainline lane, evenly spread along its carriageway.

    Slot k of a carriageway sits at u = (k + 0.5 + jitter) * lap / n on lane k % lanes (never on a
    deceleration or acceleration lane), so vehicles of one lane are 3 slots (about 57 m on the
    highway) apart. The file lists each carriageway's vehicles from the front (largest u) back: SUMO
    inserts in file order, and a vehicle inserted behind its leader at ``departSpeed="max"`` gets
    the fastest safe speed, so (almost) everything is on the road in the first step.
    """
    rng = random.Random(layout.seed)
    centre = Centreline(layout)
    fleet = layout.fleet
    left = layout.median / 2
    lines = [_header(layout, f"{2 * fleet.basic} basic and {2 * fleet.behaviour} behaviour vehicles; "
                     f"every route is one lap repeated {layout.repeat} times"), "<routes>", VTYPES]
    for rid, lap in net.routes.items():
        lines.append(f'    <route id="{rid}" edges="{" ".join(lap)}" repeat="{layout.repeat}"/>')
    counters = {"basic": 0, "behaviour": 0}
    for cw_name in ("A", "B"):
        cw = Carriageway(cw_name, centre)
        mains = [e for e in net.edges if e.mainline and e.id.startswith(cw_name)]
        variants = [r for r, c in net.route_carriageway.items() if c == cw_name]
        ramp_variants = [r for r in variants if net.route_interchanges[r]]
        n = fleet.basic + fleet.behaviour
        kinds = ["basic"] * n
        for k in range(fleet.behaviour):  # egos evenly among the others
            kinds[int((k + 0.5) * n / fleet.behaviour)] = "behaviour"
        placed = []  # (kind, mainline index, edge, lane, pos) per slot
        for k, kind in enumerate(kinds):
            u = (k + 0.5 + rng.uniform(-0.25, 0.25)) * centre.length / n
            i = next(j for j, e in enumerate(mains) if e.u0 <= u < e.u1)
            while True:  # move forward out of short edges and the first 10 / last 15 m of an edge
                edge = mains[i]
                lane = k % layout.lanes + (1 if (edge.lanes or layout.lanes) > layout.lanes else 0)
                lane_len = _lane_length(cw, edge, left + (lane + 0.5) * layout.lane_width)
                pos = (u - edge.u0) / (edge.u1 - edge.u0) * lane_len
                if lane_len >= 50.0 and pos <= lane_len - 15.0:
                    pos = max(pos, 10.0)
                    break
                i = (i + 1) % len(mains)
                u = mains[i].u0
            placed.append((kind, i, edge, lane, pos))
        # routes: a fixed share of each kind takes the interchanges (cycling through the variants);
        # only vehicles that depart on an edge every variant drives can take them
        route_of = [f"{cw_name}_main"] * n
        for kind, share in (("basic", fleet.basic_ramp_share), ("behaviour", fleet.behaviour_ramp_share)):
            able = [k for k, p in enumerate(placed) if p[0] == kind and
                    all(p[2].id in net.routes[r] for r in ramp_variants)]
            want = round(share * sum(1 for p in placed if p[0] == kind)) if ramp_variants else 0
            for j, k in enumerate(sorted(rng.sample(able, min(want, len(able))))):
                route_of[k] = ramp_variants[j % len(ramp_variants)]
        rows = []
        for k, (kind, i, edge, lane, pos) in enumerate(placed):
            rid = route_of[k]
            vid = f"{'bg' if kind == 'basic' else 'ego'}.{counters[kind]}"
            counters[kind] += 1
            rows.append((i, pos, f'    <vehicle id="{vid}" type="{kind}" route="{rid}" depart="0.00" '
                                 f'departEdge="{net.routes[rid].index(edge.id)}" departLane="{lane}" '
                                 f'departPos="{pos:.2f}" departSpeed="max"/>'))
        lines += [xml for _, _, xml in sorted(rows, key=lambda r: (r[0], r[1]), reverse=True)]
    lines.append("</routes>")
    return "\n".join(lines) + "\n"


def sources(layout: Layout) -> dict[str, str]:
    """File name -> text of every XML source of a scenario (netccfg and sumocfg are hand-written)."""
    net = _network(layout)
    return {
        f"{layout.name}.nod.xml": _nodes_xml(layout, net),
        f"{layout.name}.edg.xml": _edges_xml(layout, net),
        f"{layout.name}.con.xml": _connections_xml(layout, net),
        f"{layout.name}.typ.xml": _types_xml(layout),
        f"{layout.name}.rou.xml": _routes_xml(layout, net),
    }


def write_sources(layout: Layout, folder: Path | None = None) -> list[Path]:
    """Write the sources into ``folder`` (default: the scenario's), each atomically."""
    folder = folder or SCENARIO_ROOT / layout.name
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for name, text in sources(layout).items():
        path = folder / name
        write_atomic(path, text)
        written.append(path)
    return written


def stale_sources(layout: Layout) -> list[str]:
    """Names of the committed sources that differ from what the parameters generate."""
    folder = SCENARIO_ROOT / layout.name
    out = []
    for name, text in sources(layout).items():
        path = folder / name
        if not path.is_file() or path.read_text(encoding="utf-8") != text:
            out.append(name)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m sumo_scenarios.layout",
        description="Write the .nod/.edg/.con/.typ/.rou.xml sources of the SUMO scenarios from the "
                    "parameters in sumo_scenarios/layout.py. Run `python -m sumo_scenarios.build` "
                    "afterwards to regenerate the .net.xml.")
    p.add_argument("names", nargs="*", metavar="NAME", help=f"scenarios (default: all of {', '.join(LAYOUTS)})")
    p.add_argument("--check", action="store_true",
                   help="write nothing; exit 1 if a committed source differs from the parameters")
    args = p.parse_args(argv)
    for name in args.names or LAYOUTS:
        if name not in LAYOUTS:
            p.error(f"unknown scenario {name!r} (known: {', '.join(LAYOUTS)})")
        layout = LAYOUTS[name]
        if args.check:
            stale = stale_sources(layout)
            if stale:
                print(f"{name}: sources out of date with sumo_scenarios/layout.py: {', '.join(stale)} "
                      f"(run python -m sumo_scenarios.layout {name})", file=sys.stderr)
                return 1
        else:
            for path in write_sources(layout):
                print(path.relative_to(SCENARIO_ROOT.parent))
    return 0


if __name__ == "__main__":
    sys.exit(main())
