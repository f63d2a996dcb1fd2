"""A SUMO road network as numpy arrays: lanes, their neighbours, junction polygons, lane-centre points
and a grid hash (:class:`PointGrid`, also used by the rasteriser for the lane markings).

Parsed straight from a ``.net.xml`` (or ``.net.xml.gz``) with :mod:`xml.etree.ElementTree`; no
sumolib. World coordinates are SUMO's network coordinates: ``x`` east, ``y`` north, metres; a world
yaw is in radians counter-clockwise from +x (see :mod:`rlrn_data.geometry`).

Only lanes open to passenger cars are kept (``allow`` names ``passenger`` or ``all``, or no
``allow`` and a ``disallow`` that names neither); the ids of the others are in
``RoadNetwork.excluded_lane_ids``. Walking areas and crossings are always left out. Internal lanes
(edge ids starting with ``:``, the lanes through junctions) are kept, flagged ``internal``, for
the drivable area; the resampled lane-centre points cover non-internal lanes only.
"""

from __future__ import annotations

import gzip
import math
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

import numpy as np

from .errors import ScenarioError
from .geometry import resample_polyline

__all__ = ["Lane", "PointGrid", "RoadNetwork", "load_network", "DEFAULT_LANE_WIDTH", "DEFAULT_LANE_SPEED"]

DEFAULT_LANE_WIDTH = 3.2  # [m] SUMO's default lane width
DEFAULT_LANE_SPEED = 13.89  # [m/s] SUMO's default lane speed
_SKIPPED_FUNCTIONS = ("walkingarea", "crossing")


@dataclass(frozen=True, eq=False)
class Lane:
    """One lane of the network.

    Shapes: shape (P, 2) float64 world centre line [m], P >= 2.
    """

    id: str
    edge_id: str
    index: int  # SUMO lane index, 0 = rightmost
    width: float  # [m]
    speed: float  # [m/s] speed limit
    shape: np.ndarray = field(repr=False)  # (P, 2) [m] world centre line
    internal: bool = False  # a lane of an internal (junction) edge, id starting with ':'

    @property
    def length(self) -> float:
        """[m] polyline length of the centre line."""
        return float(np.linalg.norm(np.diff(self.shape, axis=0), axis=1).sum())


def _parse_shape(text: str | None) -> np.ndarray:
    """``"x,y x,y ..."`` (an optional z is dropped) -> (P, 2) float64; empty -> (0, 2)."""
    if not text:
        return np.zeros((0, 2), dtype=np.float64)
    pts = [tuple(float(v) for v in p.split(",")[:2]) for p in text.split()]
    return np.asarray(pts, dtype=np.float64).reshape(-1, 2)


def _allows_passenger(lane: ET.Element) -> bool:
    allow = lane.get("allow")
    if allow is not None:
        classes = allow.split()
        return "passenger" in classes or "all" in classes
    disallow = lane.get("disallow")
    if disallow is not None:
        classes = disallow.split()
        return not ("passenger" in classes or "all" in classes)
    return True


def _read_root(path: str) -> ET.Element:
    if not os.path.isfile(path):
        raise ScenarioError(f"{path}: SUMO network file not found")
    try:
        if path.endswith(".gz"):
            with gzip.open(path, "rb") as fh:
                root = ET.parse(fh).getroot()
        else:
            root = ET.parse(path).getroot()
    except ET.ParseError as e:
        raise ScenarioError(f"{path}: not a SUMO network (XML parse error: {e})") from None
    except (OSError, EOFError) as e:
        raise ScenarioError(f"{path}: cannot read SUMO network ({e})") from None
    if root.tag != "net":
        raise ScenarioError(f"{path}: not a SUMO network (root element <{root.tag}>, expected <net>)")
    return root


class PointGrid:
    """Uniform grid hash of 2-D points (points sorted by cell, CSR offsets per cell): radius and box queries.

    Args:
        points: (M, 2) float64 [m], indexed by the queries' answers.
        cell: cell side [m]; enlarged on very large extents so that the dense offset table keeps
            at most ``max_cells`` cells.
    """

    def __init__(self, points: np.ndarray, cell: float, max_cells: float = 4e6) -> None:
        if cell <= 0:
            raise ValueError("the grid cell must be > 0 m")
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        self.points = pts
        self._origin = pts.min(axis=0) if len(pts) else np.zeros(2)
        extent = (pts.max(axis=0) - self._origin) if len(pts) else np.zeros(2)
        n_cells = float(np.prod(extent / cell + 1))
        if n_cells > max_cells:
            cell *= math.sqrt(n_cells / max_cells)
        self.cell = float(cell)
        self._nx, self._ny = (int(v) for v in np.floor(extent / cell).astype(np.int64) + 1)
        self._n_cells = np.array([self._nx, self._ny], dtype=np.int64)
        ij = np.floor((pts - self._origin) / cell).astype(np.int64)
        key = ij[:, 0] * self._ny + ij[:, 1]
        self._order = np.argsort(key, kind="stable")
        counts = np.bincount(key, minlength=self._nx * self._ny)
        self._starts = np.concatenate(([0], np.cumsum(counts)))

    def within(self, xy: np.ndarray, radius: float) -> np.ndarray:
        """Indices of the points within ``radius`` m of ``xy`` (<=), ascending.

        Shapes: xy (2,) -> (Q,) int64.
        """
        x, y = (float(v) for v in np.asarray(xy, dtype=np.float64).reshape(2))
        if len(self.points) == 0 or not radius >= 0:
            return np.zeros(0, dtype=np.int64)
        ox, oy = self._origin
        c = self.cell
        i0 = max(int(math.floor(max((x - radius - ox) / c, -1.0))), 0)
        i1 = min(int(math.floor(min((x + radius - ox) / c, self._nx))), self._nx - 1)
        j0 = max(int(math.floor(max((y - radius - oy) / c, -1.0))), 0)
        j1 = min(int(math.floor(min((y + radius - oy) / c, self._ny))), self._ny - 1)
        if i0 > i1 or j0 > j1:
            return np.zeros(0, dtype=np.int64)
        # for a fixed column i the cells j0..j1 are one contiguous run of the sorted points
        cols = np.arange(i0, i1 + 1, dtype=np.int64) * self._ny
        starts = self._starts[cols + j0]
        lengths = self._starts[cols + j1 + 1] - starts
        total = int(lengths.sum())
        if total == 0:
            return np.zeros(0, dtype=np.int64)
        offsets = np.cumsum(lengths) - lengths
        cand = self._order[np.arange(total, dtype=np.int64) - np.repeat(offsets - starts, lengths)]
        d = np.take(self.points, cand, axis=0) - (x, y)  # (row gathers: take is fast)
        return np.sort(cand[d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] <= radius * radius])

    def within_many(self, xy: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
        """Every (query, point) pair closer than ``radius`` m (<=), in one batch of numpy calls.

        Shapes: xy (S, 2) -> query (T,) int64 ascending, index (T,) int64 into ``points``.
        """
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        if not radius >= 0:
            empty = np.zeros(0, dtype=np.int64)
            return empty, empty
        query, cand = self.candidates_many(xy - radius, xy + radius)
        d = np.take(self.points, cand, axis=0) - np.take(xy, query, axis=0)
        keep = d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] <= radius * radius
        return query[keep], cand[keep]

    def candidates_many(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Every (query, point) pair of a point in a cell that overlaps the query's box: a superset
        of the points in the box [lo, hi], for the caller to filter.

        Shapes: lo (S, 2), hi (S, 2) [m] -> query (T,) int64 ascending, index (T,) int64 into
        ``points`` (in cell order within a query).
        """
        lo = np.asarray(lo, dtype=np.float64).reshape(-1, 2)
        hi = np.asarray(hi, dtype=np.float64).reshape(-1, 2)
        empty = np.zeros(0, dtype=np.int64)
        if len(self.points) == 0 or len(lo) == 0:
            return empty, empty
        n = self._n_cells
        # cell ranges c0..c1, clipped in float first (far-away boxes cannot overflow): c0 in
        # [0, n], c1 in [-1, n - 1] (fmin/fmax: NaN too), empty where c1 < c0 or a bound is NaN
        c0 = np.floor(np.fmin(np.fmax((lo - self._origin) / self.cell, 0.0), n)).astype(np.int64)
        c1 = np.floor(np.fmin(np.fmax((hi - self._origin) / self.cell, -1.0), n - 1)).astype(np.int64)
        ok = np.isfinite(lo).all(axis=1) & np.isfinite(hi).all(axis=1) & (c1[:, 1] >= c0[:, 1])
        n_cols = np.maximum(c1[:, 0] - c0[:, 0] + 1, 0) * ok  # (S,)
        width = int(n_cols.max())
        if width == 0:
            return empty, empty
        # for a fixed column i the cells j0..j1 are one contiguous run of the sorted points
        step = np.arange(width, dtype=np.int64)
        used = step < n_cols[:, None]
        cols = np.minimum(c0[:, :1] + step, n[0] - 1) * self._ny  # (S, width)
        starts = self._starts[cols + np.minimum(c0[:, 1:], n[1] - 1)].reshape(-1)
        ends = self._starts[cols + np.maximum(c1[:, 1:], 0) + 1].reshape(-1)
        lengths = (ends - starts) * used.reshape(-1)
        total = int(lengths.sum())
        if total == 0:
            return empty, empty
        offsets = np.cumsum(lengths) - lengths
        run = np.arange(total, dtype=np.int64) - np.repeat(offsets - starts, lengths)
        query = np.repeat(np.repeat(np.arange(len(lo), dtype=np.int64), width), lengths)
        return query, self._order[run]


class RoadNetwork:
    """Lanes (passenger-car lanes only), junction polygons, bounds and a point grid of a SUMO net.

    Attributes:
        source: the file it was read from ('' when built in memory).
        lanes: tuple of :class:`Lane`, internal lanes included; ``lane_ids[i] == lanes[i].id``.
        lane_ids: tuple of str.
        excluded_lane_ids: ids of lanes not open to passenger cars (left out of ``lanes``).
        junctions: tuple of (J, 2) float64 polygons (junction ``shape``, >= 3 points each).
        junction_ids: tuple of str, one per polygon.
        bounds: (xmin, ymin, xmax, ymax) [m] enclosing the drivable area: the bounding box of each
            lane's centre line padded by half its width on every side, and the junction polygons.
        lane_points: (M, 2) float64 world points every ~``point_spacing`` m on the centre lines of
            the non-internal lanes.
        lane_point_heading: (M,) float64 world yaw of the lane at each point.
        lane_point_lane: (M,) int64 index into ``lane_ids``.
        lane_point_s: (M,) float64 arc length [m] of each point along its lane.
        lane_right_neighbour: (L,) int64 index into ``lanes`` of the lane of the same edge with
            SUMO index one lower (the lane to the right), -1 where there is none (the rightmost
            lane, or its neighbour is not open to cars); ``lane_left_neighbour`` likewise, one higher.
    """

    def __init__(self, lanes: list[Lane] | tuple[Lane, ...], junctions: dict[str, np.ndarray] | None = None,
                 *, excluded_lane_ids: tuple[str, ...] = (), source: str = "",
                 point_spacing: float = 1.0, cell_size: float = 10.0) -> None:
        if point_spacing <= 0 or cell_size <= 0:
            raise ValueError("point_spacing and cell_size must be > 0 m")
        self.source = source
        self.lanes: tuple[Lane, ...] = tuple(lanes)
        self.lane_ids: tuple[str, ...] = tuple(lane.id for lane in self.lanes)
        self._lane_index = {lid: i for i, lid in enumerate(self.lane_ids)}
        self.excluded_lane_ids: tuple[str, ...] = tuple(excluded_lane_ids)
        junctions = junctions or {}
        self.junction_ids: tuple[str, ...] = tuple(junctions)
        self.junctions: tuple[np.ndarray, ...] = tuple(np.asarray(junctions[j], dtype=np.float64)
                                                       for j in self.junction_ids)
        self.point_spacing = float(point_spacing)
        self.bounds = self._compute_bounds()
        self._build_neighbours()
        self._build_points()
        self._grid = PointGrid(self.lane_points, float(cell_size))

    # -- construction -------------------------------------------------------------------------
    @classmethod
    def from_file(cls, path: str | os.PathLike, *, point_spacing: float = 1.0,
                  cell_size: float = 10.0) -> "RoadNetwork":
        """Parse a SUMO ``.net.xml`` (or ``.net.xml.gz``); raises ScenarioError naming the file."""
        path = os.fspath(path)
        root = _read_root(path)
        lanes: list[Lane] = []
        excluded: list[str] = []
        for edge in root.iter("edge"):
            edge_id = edge.get("id", "")
            function = edge.get("function", "normal")
            for lane_el in edge.iter("lane"):
                lane_id = lane_el.get("id", "")
                if function in _SKIPPED_FUNCTIONS or not _allows_passenger(lane_el):
                    excluded.append(lane_id)
                    continue
                try:
                    shape = _parse_shape(lane_el.get("shape"))
                    width = float(lane_el.get("width", DEFAULT_LANE_WIDTH))
                    speed = float(lane_el.get("speed", DEFAULT_LANE_SPEED))
                    index = int(lane_el.get("index", "0"))
                except ValueError as e:
                    raise ScenarioError(f"{path}: lane {lane_id!r} has a malformed attribute ({e})") from None
                if len(shape) < 2:
                    continue  # a lane without geometry draws nothing and holds no point
                if width <= 0:
                    width = DEFAULT_LANE_WIDTH  # SUMO writes -1 for "default"
                lanes.append(Lane(id=lane_id, edge_id=edge_id, index=index, width=width, speed=speed,
                                  shape=shape, internal=function == "internal" or edge_id.startswith(":")))
        junctions: dict[str, np.ndarray] = {}
        for j in root.iter("junction"):
            if j.get("type") == "internal":
                continue
            try:
                poly = _parse_shape(j.get("shape"))
            except ValueError as e:
                raise ScenarioError(f"{path}: junction {j.get('id')!r} has a malformed shape ({e})") from None
            if len(poly) >= 3:
                junctions[j.get("id", "")] = poly
        if not lanes:
            raise ScenarioError(f"{path}: the SUMO network has no lane open to passenger cars")
        return cls(lanes, junctions, excluded_lane_ids=tuple(excluded), source=path,
                   point_spacing=point_spacing, cell_size=cell_size)

    def _compute_bounds(self) -> tuple[float, float, float, float]:
        mins, maxs = [], []
        for lane in self.lanes:
            mins.append(lane.shape.min(axis=0) - lane.width / 2)
            maxs.append(lane.shape.max(axis=0) + lane.width / 2)
        for poly in self.junctions:
            mins.append(poly.min(axis=0))
            maxs.append(poly.max(axis=0))
        if not mins:
            return (0.0, 0.0, 0.0, 0.0)
        lo = np.min(mins, axis=0)
        hi = np.max(maxs, axis=0)
        return (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))

    def _build_points(self) -> None:
        pts, heads, lane_idx, ss = [], [], [], []
        for i, lane in enumerate(self.lanes):
            if lane.internal:
                continue
            p, h, s = resample_polyline(lane.shape, self.point_spacing)
            pts.append(p)
            heads.append(h)
            ss.append(s)
            lane_idx.append(np.full(len(p), i, dtype=np.int64))
        self.lane_points = np.concatenate(pts) if pts else np.zeros((0, 2))
        self.lane_point_heading = np.concatenate(heads) if heads else np.zeros(0)
        self.lane_point_s = np.concatenate(ss) if ss else np.zeros(0)
        self.lane_point_lane = np.concatenate(lane_idx) if lane_idx else np.zeros(0, dtype=np.int64)

    def _build_neighbours(self) -> None:
        """``lane_right_neighbour`` / ``lane_left_neighbour``: the kept lanes of the same edge with
        SUMO index one lower / higher (-1: none)."""
        by_edge: dict[tuple[str, int], int] = {}
        for i, lane in enumerate(self.lanes):
            by_edge.setdefault((lane.edge_id, lane.index), i)
        self.lane_right_neighbour = np.array([by_edge.get((lane.edge_id, lane.index - 1), -1)
                                              for lane in self.lanes], dtype=np.int64).reshape(-1)
        self.lane_left_neighbour = np.array([by_edge.get((lane.edge_id, lane.index + 1), -1)
                                             for lane in self.lanes], dtype=np.int64).reshape(-1)

    # -- queries ------------------------------------------------------------------------------
    def lane(self, lane_id: str) -> Lane:
        """The lane of that id; a KeyError names a few known ids."""
        try:
            return self.lanes[self._lane_index[lane_id]]
        except KeyError:
            known = ", ".join(self.lane_ids[:5])
            raise KeyError(f"no passenger lane {lane_id!r} in {self.source or 'the network'} "
                           f"(e.g. {known}, ...)") from None

    def lane_shape(self, lane_id: str) -> np.ndarray:
        """Shapes: -> (P, 2) float64 world centre line of the lane."""
        return self.lane(lane_id).shape

    def points_within(self, xy: np.ndarray, radius: float) -> np.ndarray:
        """Indices into ``lane_points`` of the points within ``radius`` m of ``xy`` (<=), ascending.

        Shapes: xy (2,) -> (Q,) int64.
        """
        return self._grid.within(xy, radius)

    def __repr__(self) -> str:
        n_int = sum(lane.internal for lane in self.lanes)
        return (f"RoadNetwork({self.source!r}: {len(self.lanes) - n_int} lanes + {n_int} internal, "
                f"{len(self.junctions)} junctions, {len(self.excluded_lane_ids)} excluded, "
                f"bounds={tuple(round(b, 1) for b in self.bounds)})")


def load_network(path: str | os.PathLike, **kwargs) -> RoadNetwork:
    """Same as :meth:`RoadNetwork.from_file`."""
    return RoadNetwork.from_file(path, **kwargs)
