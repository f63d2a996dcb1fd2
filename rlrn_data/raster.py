"""The ego-centred BEV images c_i of a scene (paper, Section III): static map, route, vehicles, trajectory.

Every c_i of a sample shows the same scene; only the red history line of agent i differs.

Pixel convention (one for every layer). An image is ``(H, W, 3)`` uint8 **RGB**, ``H = W =
cfg.size``, ``mpp = cfg.meters_per_pixel``. A point ``(x, y)`` of the ego frame (x right, y ahead,
metres; see :mod:`rlrn_data.geometry`) has the continuous image coordinates::

    col = W / 2 + x / mpp        row = H / 2 - y / mpp

where pixel ``[r, c]`` covers ``[c, c + 1) x [r, r + 1)``, so its centre is ``(c + 0.5, r + 0.5)``
and the point falls into pixel ``[floor(row), floor(col)]``. The ego centre is the centre of the
image (the corner shared by the four middle pixels when the size is even), its heading points up
(towards row 0) and its right is towards the last column. OpenCV addresses pixel centres at integers,
so the draw calls receive ``(col - 0.5, row - 0.5)`` as fixed-point integers with ``SHIFT``
fractional bits (sub-pixel accuracy, integer maths, deterministic).

Layers, in draw order, with their RGB colours (module constants):

1. static: background ``BACKGROUND`` and the drivable area ``DRIVABLE`` (each lane's centre line
   +- half its width, internal lanes included, and the junction polygons), pre-rendered once per
   network into a world-aligned canvas (north up) at ``cfg.meters_per_pixel`` and cropped per frame
   with ``cv2.warpAffine(INTER_NEAREST)`` (filled areas survive the nearest-neighbour rotation;
   their edges are within about a pixel, as the canvas is sampled a second time by the crop); then
   the lane markings ``LANE_MARKING``, drawn per frame in the ego frame as exact 1 px ``LINE_8``
   lines: one line per boundary of the lanes of a normal edge (the separators between neighbours
   and the two outer borders, each drawn once), none on internal (junction) lanes. The marking
   lines are simplified (to ``MARKING_TOLERANCE`` px) and cut once per network into chunks of at
   most ``MARKING_PIECE`` m held in a grid hash; a frame selects the chunks that reach its view
   and draws them with one ``cv2.polylines`` call, the points of every frame transformed in one
   batch. 1 px wide: one pixel per row (or column) along the line, 8-connected, unbroken; on
   the border within half a pixel on axis-aligned lines, about a pixel on diagonals (OpenCV's
   fixed-point ``LINE_8`` steps the line from its clipped start);
2. the route ``ROUTE`` (polyline of the waypoints, ``ROUTE_THICKNESS`` px);
3. every detected vehicle ``VEHICLE`` (ghosts look the same), each box filled on its own;
4. the ego ``EGO``;
5. in c_i only: agent i's history ``TRAJECTORY`` (``cfg.trajectory_thickness`` px), over everything.

Filled boxes follow OpenCV's rule: a box covers every pixel it overlaps (the outline is drawn too),
so even a box smaller than a pixel shows. Lines use ``cv2.LINE_8`` (no anti-aliasing): flat colours,
byte-identical output for the same input, good compression.

The work splits so that the caller can reuse a base image across the ghost variants of a scene:
:meth:`BevRasterizer.static` (crops, batched across frames) -> :meth:`~BevRasterizer.draw_base`
(route + vehicles + ego) -> :meth:`~BevRasterizer.add_boxes` (more vehicles, e.g. ghosts, ego kept
on top) -> :meth:`~BevRasterizer.agent_images` (N copies, one red line each).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from .config import RasterConfig
from .errors import ConfigError
from .geometry import (clean_polyline, ego_to_world, offset_polylines, simplify_polyline,  # noqa: F401
                       subdivide_polyline, world_to_ego, wrap_angle)  # the frame helpers are re-exported
from .network import PointGrid, RoadNetwork

__all__ = [
    "BevRasterizer",
    "ego_to_pixel",
    "pixel_to_ego",
    "world_to_ego",
    "ego_to_world",
    "wrap_angle",
    "BACKGROUND",
    "DRIVABLE",
    "LANE_MARKING",
    "ROUTE",
    "VEHICLE",
    "EGO",
    "TRAJECTORY",
    "ROUTE_THICKNESS",
    "SHIFT",
    "MAX_CANVAS_PIXELS",
    "MARKING_PIECE",
    "MARKING_TOLERANCE",
]

# colours, RGB uint8 (images are stored RGB)
BACKGROUND = (0, 0, 0)
DRIVABLE = (70, 70, 70)
LANE_MARKING = (200, 200, 200)
ROUTE = (0, 200, 0)
VEHICLE = (0, 128, 255)
EGO = (255, 255, 0)
TRAJECTORY = (255, 0, 0)

ROUTE_THICKNESS = 1  # [px] of the route polyline
LANE_MARKING_THICKNESS = 1  # [px]
MARKING_PIECE = 20.0  # [m] longest chunk of a marking line (the items of its grid hash)
MARKING_CELL = 20.0  # [m] cell of the grid hash of the marking chunks (by their centres)
MARKING_TOLERANCE = 0.1  # [px] marking lines are simplified (Douglas-Peucker) to within this
SHIFT = 4  # fractional bits of the fixed-point coordinates handed to OpenCV (1/16 px)
MAX_CANVAS_PIXELS = 64_000_000  # [px] the static canvas (3 bytes per px) may not exceed this
_FIX = float(1 << SHIFT)
_COORD_LIMIT = float(1 << 26)  # [1/16 px] clamp far-away points so int32 never overflows


def ego_to_pixel(xy_ego: np.ndarray, cfg: RasterConfig) -> np.ndarray:
    """Ego-frame metres -> continuous image coordinates [col, row] (pixel centres at +0.5).

    Shapes: xy_ego (..., 2) -> (..., 2) float64.
    """
    p = np.asarray(xy_ego, dtype=np.float64)
    half = cfg.size / 2.0
    return np.stack((half + p[..., 0] / cfg.meters_per_pixel, half - p[..., 1] / cfg.meters_per_pixel), axis=-1)


def pixel_to_ego(colrow: np.ndarray, cfg: RasterConfig) -> np.ndarray:
    """Inverse of :func:`ego_to_pixel`; the centre of pixel [r, c] is ``(c + 0.5, r + 0.5)``.

    Shapes: colrow (..., 2) -> (..., 2) float64 ego-frame metres.
    """
    p = np.asarray(colrow, dtype=np.float64)
    half = cfg.size / 2.0
    return np.stack(((p[..., 0] - half) * cfg.meters_per_pixel, (half - p[..., 1]) * cfg.meters_per_pixel), axis=-1)


class BevRasterizer:
    """Ego-centred BEV images of one road network.

    The drivable area is rendered once, here, and the lane markings are cut into chunks held in a
    grid hash; the per-frame work is a crop and a few dozen OpenCV draw calls on small images,
    with every coordinate transform batched in numpy.

    Args:
        network: the road network (its drivable lanes and junctions are drawn).
        cfg: image size [px], meters_per_pixel [m/px], default vehicle footprint [m],
            trajectory_thickness [px].
        max_canvas_pixels: guard on the static canvas [px]; a larger canvas raises ConfigError.
    """

    def __init__(self, network: RoadNetwork, cfg: RasterConfig,
                 max_canvas_pixels: int = MAX_CANVAS_PIXELS) -> None:
        self.network = network
        self.cfg = cfg
        self.size = cfg.size
        self.mpp = float(cfg.meters_per_pixel)
        self.shape = (cfg.size, cfg.size, 3)
        # the crop of a frame reaches half the view diagonal from the ego in any direction
        self._margin_px = int(math.ceil(cfg.size / math.sqrt(2.0))) + 2
        xmin, ymin, xmax, ymax = network.bounds
        h, w = self._canvas_shape(self.mpp)
        if h * w > max_canvas_pixels:
            raise ConfigError(
                f"raster: the static map of {network.source or 'the network'} "
                f"({xmax - xmin:.0f} m x {ymax - ymin:.0f} m) would be a {w} x {h} px canvas = "
                f"{h * w / 1e6:.1f} Mpx at raster.meters_per_pixel = {self.mpp:g} (limit "
                f"{max_canvas_pixels / 1e6:.1f} Mpx); use raster.meters_per_pixel >= "
                f"{self._min_mpp(max_canvas_pixels):.2f}")
        # canvas continuous coords: U = (X - X0) / mpp (east), V = (Y1 - Y) / mpp (north up)
        self._x0 = xmin - self._margin_px * self.mpp
        self._y1 = ymax + self._margin_px * self.mpp
        self.canvas = np.empty((h, w, 3), dtype=np.uint8)
        self.canvas[...] = BACKGROUND
        self._render_static()
        # ego frame [m] -> OpenCV fixed point: X = o + k x, Y = o - k y (k = 2^SHIFT / mpp)
        k = _FIX / self.mpp
        o = (cfg.size / 2.0 - 0.5) * _FIX
        self._pt_k, self._pt_o = k, o
        self._build_markings()
        self._pt_scale = np.array([k, -k])
        self._pt_offset = np.array([o, o])
        self._cos_sin_phase = np.array([0.0, math.pi / 2.0])  # cos(theta - phase) = [cos, sin]
        self._default_lw = np.array([cfg.vehicle_length, cfg.vehicle_width])
        # corners j = FL, FR, RR, RL: centre + u_j (L/2) fwd + v_j (W/2) right, fwd = (-s, c),
        # right = (c, s); as a matrix on q = [x, y, cL, sL, cW, sW]
        u = np.array([1.0, 1.0, -1.0, -1.0])
        v = np.array([-1.0, 1.0, 1.0, -1.0])
        mat = np.zeros((6, 8))
        mat[0, 0::2] = k
        mat[3, 0::2] = -0.5 * k * u
        mat[4, 0::2] = 0.5 * k * v
        mat[1, 1::2] = -k
        mat[2, 1::2] = -0.5 * k * u
        mat[5, 1::2] = -0.5 * k * v
        self._corner_mat = mat
        self._corner_off = np.full(8, o)
        self._default_ego_fixed, _ = self._boxes_fixed(
            np.array([[0.0, 0.0, 0.0, cfg.vehicle_length, cfg.vehicle_width]]))

    # -- static canvas ------------------------------------------------------------------------
    def _canvas_shape(self, mpp: float) -> tuple[int, int]:
        xmin, ymin, xmax, ymax = self.network.bounds
        w = int(math.ceil((xmax - xmin) / mpp)) + 2 * self._margin_px
        h = int(math.ceil((ymax - ymin) / mpp)) + 2 * self._margin_px
        return h, w

    def _min_mpp(self, limit: int) -> float:
        lo, hi = self.mpp, self.mpp
        while math.prod(self._canvas_shape(hi)) > limit:
            hi *= 2.0
        for _ in range(50):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if math.prod(self._canvas_shape(mid)) > limit else (lo, mid)
        return math.ceil(hi * 100.0) / 100.0

    def _world_to_canvas_fixed(self, xy: np.ndarray) -> np.ndarray:
        """Shapes: xy (..., 2) world [m] -> (..., 2) int32 OpenCV fixed-point canvas coordinates."""
        xy = np.asarray(xy, dtype=np.float64)
        u = (xy[..., 0] - self._x0) / self.mpp - 0.5
        v = (self._y1 - xy[..., 1]) / self.mpp - 0.5
        return np.rint(np.stack((u, v), axis=-1) * _FIX).astype(np.int32)

    def _render_static(self) -> None:
        canvas = self.canvas
        lanes = self.network.lanes
        # drivable: one rectangle per centre-line segment (centre +- width/2) and a disc of the
        # lane's half width at every inner vertex (a round join closes the wedge of a bend)
        seg_a, seg_b, seg_hw, joints, joint_r = [], [], [], [], []
        for lane in lanes:
            pts = clean_polyline(lane.shape)
            if pts is None:
                continue
            seg_a.append(pts[:-1])
            seg_b.append(pts[1:])
            seg_hw.append(np.full(len(pts) - 1, lane.width / 2.0))
            if len(pts) > 2:
                joints.append(pts[1:-1])
                joint_r.append(np.full(len(pts) - 2, lane.width / 2.0))
        if seg_a:
            a, b, hw = np.concatenate(seg_a), np.concatenate(seg_b), np.concatenate(seg_hw)
            t = b - a
            n = np.stack((-t[:, 1], t[:, 0]), axis=-1) / np.hypot(t[:, 0], t[:, 1])[:, None] * hw[:, None]
            quads = self._world_to_canvas_fixed(np.stack((a + n, b + n, b - n, a - n), axis=1))
            for q in quads:
                cv2.fillConvexPoly(canvas, q, DRIVABLE, cv2.LINE_8, SHIFT)
        if joints:
            centres = self._world_to_canvas_fixed(np.concatenate(joints))
            radii = np.rint(np.concatenate(joint_r) / self.mpp * _FIX).astype(np.int64)
            for (cu, cv), r in zip(centres.tolist(), radii.tolist()):
                cv2.circle(canvas, (cu, cv), r, DRIVABLE, -1, cv2.LINE_8, SHIFT)
        for poly in self.network.junctions:
            cv2.fillPoly(canvas, [self._world_to_canvas_fixed(poly)], DRIVABLE, cv2.LINE_8, SHIFT)

    def _build_markings(self) -> None:
        """The lane markings as world polylines cut into chunks, and a grid hash of the chunks.

        Every non-internal lane gives its left border (the separator from its left neighbour, or
        the edge's outer line), and its right border too where it has no right neighbour (the
        other outer line): each boundary of an edge once. A line is simplified to within
        ``MARKING_TOLERANCE`` px and its segments are split to at most ``MARKING_PIECE``; a chunk
        is the longest run of whole segments from the end of the previous one that stays within
        ``MARKING_PIECE`` (at least one segment): a slice of the point array that shares its last
        point with the next chunk of the line.
        """
        net = self.network
        tolerance = MARKING_TOLERANCE * self.mpp
        lines = []
        for i, lane in enumerate(net.lanes):
            centre = None if lane.internal else clean_polyline(lane.shape)
            if centre is None:
                continue
            left, right = offset_polylines(centre, lane.width / 2.0)
            for line in ((left, right) if net.lane_right_neighbour[i] < 0 else (left,)):
                lines.append(subdivide_polyline(simplify_polyline(line, tolerance), MARKING_PIECE))
        first, last = [], []  # chunk c = points first[c]..last[c] of the concatenated lines
        n_pts = 0
        for line in lines:
            arc = np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(line, axis=0).T))))
            i = 0
            while i < len(line) - 1:
                j = max(int(np.searchsorted(arc, arc[i] + MARKING_PIECE, side="right")) - 1, i + 1)
                first.append(n_pts + i)
                last.append(n_pts + j)
                i = j
            n_pts += len(line)
        pts = np.concatenate(lines) if lines else np.zeros((0, 2))
        first = np.asarray(first, dtype=np.int64).reshape(-1)
        count = np.asarray(last, dtype=np.int64).reshape(-1) - first + 1
        # bounding circle of each chunk: the centre of its box, the radius to its farthest point
        chunk_pts = pts[_ranges(first, count)]
        offsets = np.cumsum(count) - count
        if len(first):
            centre = 0.5 * (np.minimum.reduceat(chunk_pts, offsets) + np.maximum.reduceat(chunk_pts, offsets))
            d = chunk_pts - np.repeat(centre, count, axis=0)
            reach = np.maximum.reduceat(np.hypot(d[:, 0], d[:, 1]), offsets)
        else:
            centre, reach = np.zeros((0, 2)), np.zeros(0)
        self._marking_points = pts  # (P, 2) world [m]
        self._marking_first = first  # (C,) first point of each chunk
        self._marking_count = count  # (C,) its number of points, >= 2
        self._marking_joined = np.zeros(len(first), dtype=bool)  # (C,) continues chunk c - 1
        self._marking_joined[1:] = first[1:] == first[:-1] + count[:-1] - 1
        self._marking_grid = PointGrid(centre, MARKING_CELL)
        # a chunk can touch the view only if its circle reaches the view square, half the size
        # from the ego, + a pixel (a line lights the pixels it passes near)
        self._marking_half_view = (self.size / 2.0 + 1.0) * self.mpp  # [m]
        self._marking_reach_max = float(reach.max()) if len(reach) else 0.0  # [m]
        self._marking_reach_fixed = (reach + self._marking_half_view) * (_FIX / self.mpp)  # (C,) [1/16 px]

    # -- per frame ----------------------------------------------------------------------------
    def static(self, ego_pose_world: np.ndarray) -> np.ndarray:
        """Static layers around each ego pose, ego at the centre, heading up: the drivable crop
        and the lane markings.

        Shapes: ego_pose_world (S, 3) [X, Y, yaw] world -> (S, H, W, 3) uint8; a single pose (3,)
        gives (H, W, 3).
        """
        poses = np.asarray(ego_pose_world, dtype=np.float64)
        single = poses.ndim == 1
        poses = poses.reshape(-1, 3)
        if not np.isfinite(poses).all():
            bad = int(np.flatnonzero(~np.isfinite(poses).all(axis=1))[0])
            raise ValueError(f"ego pose {bad} is not finite: {poses[bad].tolist()}")
        out = self._crop(poses)
        self._draw_markings(out, poses)
        return out[0] if single else out

    def _crop(self, poses: np.ndarray) -> np.ndarray:
        """The drivable canvas around each pose. Shapes: poses (S, 3) finite -> (S, H, W, 3) uint8."""
        n_frames = len(poses)
        size, mpp = self.size, self.mpp
        out = np.empty((n_frames, size, size, 3), dtype=np.uint8)
        c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
        # ego position in canvas index coordinates (pixel centres at integers)
        eu = (poses[:, 0] - self._x0) / mpp - 0.5
        ev = (self._y1 - poses[:, 1]) / mpp - 0.5
        # output pixel index (col, row) -> ego offset in px: cx = col + 0.5 - W/2, ry = H/2 - row - 0.5
        # canvas index: u = eu + cx sin + ry cos,  v = ev + cx cos - ry sin
        k = 0.5 - size / 2.0  # cx = col + k, ry = -(row + k)
        tu = eu + k * s - k * c
        tv = ev + k * c + k * s
        # crop a region of interest around the ego (keeps OpenCV's int16 source coordinates small)
        m = self._margin_px
        h_c, w_c = self.canvas.shape[:2]
        r0 = np.clip(np.floor(ev).astype(np.int64) - m, 0, h_c)
        r1 = np.clip(np.floor(ev).astype(np.int64) + m + 2, 0, h_c)
        c0 = np.clip(np.floor(eu).astype(np.int64) - m, 0, w_c)
        c1 = np.clip(np.floor(eu).astype(np.int64) + m + 2, 0, w_c)
        mats = np.empty((n_frames, 2, 3), dtype=np.float64)
        mats[:, 0, 0], mats[:, 0, 1], mats[:, 0, 2] = s, -c, tu - c0
        mats[:, 1, 0], mats[:, 1, 1], mats[:, 1, 2] = c, s, tv - r0
        flags, border = cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP, cv2.BORDER_CONSTANT
        dsize = (size, size)
        canvas, warp = self.canvas, cv2.warpAffine
        for img, mat, a, b, cc, d in zip(out, mats, r0.tolist(), r1.tolist(), c0.tolist(), c1.tolist()):
            if a >= b or cc >= d:
                img[...] = BACKGROUND  # the ego is far outside the map
                continue
            # positional arguments: src, M, dsize, dst, flags, borderMode, borderValue
            warp(canvas[a:b, cc:d], mat, dsize, img, flags, border, BACKGROUND)
        return out

    def _draw_markings(self, out: np.ndarray, poses: np.ndarray) -> None:
        """The lane-marking chunks near each pose, one ``cv2.polylines`` call per frame.

        The grid hash gives the chunks under the box around each (rotated) view; those whose
        circle reaches the view square are kept; consecutive kept chunks of a line are joined
        into one polyline (a run); the points of every frame go through one batched world ->
        fixed-point transform. Shapes: out (S, H, W, 3) uint8, drawn in place; poses (S, 3)
        finite world [X, Y, yaw].
        """
        c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
        ex, ey = poses[:, 0], poses[:, 1]
        # per frame: world [m] -> fixed point, X = m0 Xw + m1 Yw + m2, Y = m3 Xw + m4 Yw + m5
        # (ego x = dX s - dY c, y = dX c + dY s of the offset from the ego; X = o + k x, Y = o - k y)
        k, o = self._pt_k, self._pt_o
        mat = np.empty((len(poses), 6))
        mat[:, 0], mat[:, 1] = k * s, -k * c
        mat[:, 3], mat[:, 4] = mat[:, 1], -mat[:, 0]
        mat[:, 2] = o - mat[:, 0] * ex - mat[:, 1] * ey
        mat[:, 5] = o - mat[:, 3] * ex - mat[:, 4] * ey
        box = (self._marking_half_view + self._marking_reach_max) * (np.abs(c) + np.abs(s))  # (S,) [m]
        frame, chunk = self._marking_grid.candidates_many(poses[:, :2] - box[:, None],
                                                          poses[:, :2] + box[:, None])
        if not len(chunk):
            return
        centre = np.take(self._marking_grid.points, chunk, axis=0)  # (row gathers: take is fast)
        m = np.take(mat, frame, axis=0)  # (T, 6)
        reach = self._marking_reach_fixed[chunk]
        keep = np.abs(m[:, 0] * centre[:, 0] + m[:, 1] * centre[:, 1] + (m[:, 2] - o)) <= reach
        keep &= np.abs(m[:, 3] * centre[:, 0] + m[:, 4] * centre[:, 1] + (m[:, 5] - o)) <= reach
        # runs: kept chunks in (frame, chunk) order, a new run where the next one does not follow
        n_chunks = len(self._marking_first)
        key = np.sort(frame[keep] * n_chunks + chunk[keep])
        if not len(key):
            return
        frame, chunk = np.divmod(key, n_chunks)
        new = np.ones(len(key), dtype=bool)
        new[1:] = (np.diff(key) != 1) | ~self._marking_joined[chunk[1:]]
        starts = np.flatnonzero(new)
        ends = np.append(starts[1:], len(key)) - 1
        first = self._marking_first[chunk[starts]]
        count = self._marking_first[chunk[ends]] + self._marking_count[chunk[ends]] - first
        run_frame = frame[starts]
        w = np.take(self._marking_points, _ranges(first, count), axis=0)  # (G, 2) world [m]
        m = np.repeat(np.take(mat, run_frame, axis=0), count, axis=0)  # (G, 6)
        f = np.empty_like(w)
        f[:, 0] = m[:, 0] * w[:, 0] + m[:, 1] * w[:, 1] + m[:, 2]
        f[:, 1] = m[:, 3] * w[:, 0] + m[:, 4] * w[:, 1] + m[:, 5]
        fixed = np.rint(f, out=f).astype(np.int32)
        ends = np.cumsum(count)
        lines = [fixed[a:b] for a, b in zip((ends - count).tolist(), ends.tolist())]
        bounds = np.searchsorted(run_frame, np.arange(len(out) + 1)).tolist()
        poly, colour, thick, line8 = cv2.polylines, LANE_MARKING, LANE_MARKING_THICKNESS, cv2.LINE_8
        for img, a, b in zip(out, bounds[:-1], bounds[1:]):
            if a < b:
                poly(img, lines[a:b], False, colour, thick, line8, SHIFT)

    # -- fixed-point geometry (a handful of numpy calls per array, whatever its size) -----------
    def _cast(self, f: np.ndarray, item_ndim: int) -> tuple[np.ndarray, np.ndarray | None]:
        """Float fixed-point coordinates -> int32, and which items are finite.

        Shapes: f (..., *item) float64 (modified) -> (..., *item) int32, ok (...) bool or None
        when every value is finite (the fast path); non-finite items come back as zeros.
        """
        ok = None
        flat = f.reshape(-1)
        # one call checks both: the sum of squares is finite and small only if every value is
        if not flat @ flat < _COORD_LIMIT * _COORD_LIMIT:
            finite = np.isfinite(f).all(axis=tuple(range(-item_ndim, 0)))
            if not finite.all():
                ok = finite
                f[~finite] = 0.0
            np.clip(f, -_COORD_LIMIT, _COORD_LIMIT, out=f)
        np.rint(f, out=f)
        return f.astype(np.int32), ok

    def _points_fixed(self, xy_ego: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """Shapes: xy_ego (..., 2) ego frame [m] -> (..., 2) int32 OpenCV fixed point, ok (...) or None."""
        f = np.multiply(xy_ego, self._pt_scale)
        f += self._pt_offset
        return self._cast(f, 1)

    def _boxes_fixed(self, boxes: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """Corners of boxes in OpenCV fixed point, FL, FR, RR, RL (see :func:`box_corners`).

        Shapes: boxes (..., 5) [x, y, theta, length, width] or (..., 3) [x, y, theta] with the
        footprint of ``cfg``, ego frame [m, m, rad CCW] -> corners (..., 4, 2) int32, ok (...) or None.
        """
        b = np.asarray(boxes, dtype=np.float64)
        if b.shape[-1] not in (3, 5):
            raise ValueError(f"boxes must have shape (..., 5) [x, y, theta, length, width] or (..., 3) "
                             f"[x, y, theta], got {b.shape}")
        q = np.empty(b.shape[:-1] + (6,), dtype=np.float64)  # [x, y, cL, sL, cW, sW]
        q[..., :2] = b[..., :2]
        cs = np.cos(b[..., 2:3] - self._cos_sin_phase)  # [cos theta, sin theta]
        lw = b[..., 3:5] if b.shape[-1] == 5 else self._default_lw
        # (..., 2, 1) * (..., 1, 2) -> [[cL, cW], [sL, sW]], stored as [cL, sL, cW, sW]
        np.multiply(cs[..., None, :], lw[..., :, None], out=q[..., 2:].reshape(q.shape[:-1] + (2, 2)))
        f = q @ self._corner_mat
        f += self._corner_off
        fixed, ok = self._cast(f, 1)
        return fixed.reshape(b.shape[:-1] + (4, 2)), ok

    # -- drawing ------------------------------------------------------------------------------
    @staticmethod
    def _fill(img: np.ndarray, corners: np.ndarray, ok: np.ndarray | None, color: tuple) -> None:
        """Shapes: img (H, W, 3), corners (K, 4, 2) int32, ok (K,) or None: one fill per box."""
        fill, line8 = cv2.fillConvexPoly, cv2.LINE_8
        for box in (corners if ok is None else corners[ok]):
            fill(img, box, color, line8, SHIFT)

    @staticmethod
    def _polyline(img: np.ndarray, pts: np.ndarray, ok: np.ndarray | None, color: tuple,
                  thickness: int) -> None:
        """Shapes: img (H, W, 3), pts (P, 2) int32, ok (P,) or None. Drops non-finite points; one
        point draws a dot, none draws nothing."""
        if ok is not None:
            pts = pts[ok]
        if len(pts) == 1:
            pts = np.concatenate((pts, pts))
        if len(pts):
            cv2.polylines(img, [pts], False, color, thickness, cv2.LINE_8, SHIFT)

    def _ego_fixed(self, ego_box: np.ndarray | None) -> tuple[np.ndarray, np.ndarray | None]:
        if ego_box is None:
            return self._default_ego_fixed, None
        return self._boxes_fixed(np.asarray(ego_box, dtype=np.float64).reshape(1, -1))

    def draw_boxes(self, img: np.ndarray, boxes: np.ndarray, color: tuple = VEHICLE,
                   inplace: bool = False) -> np.ndarray:
        """Filled rotated rectangles, each drawn on its own (overlaps leave no hole).

        Shapes: img (H, W, 3) uint8, boxes (K, 5) [x, y, theta, length, width] or (K, 3) [x, y,
        theta], ego frame [m, m, rad CCW] -> (H, W, 3) uint8, a copy unless ``inplace``. Rows
        holding NaN (padding) are skipped.
        """
        out = img if inplace else img.copy()
        b = np.asarray(boxes, dtype=np.float64)
        if b.size:
            corners, ok = self._boxes_fixed(b.reshape(-1, b.shape[-1]))
            self._fill(out, corners, ok, color)
        return out

    def draw_route(self, img: np.ndarray, route: np.ndarray, inplace: bool = False) -> np.ndarray:
        """The route: a green polyline through its waypoints (NaN waypoints are dropped).

        Shapes: img (H, W, 3) uint8, route (P, 2) ego frame [m] -> (H, W, 3) uint8, a copy
        unless ``inplace``.
        """
        out = img if inplace else img.copy()
        pts, ok = self._points_fixed(np.asarray(route, dtype=np.float64).reshape(-1, 2))
        self._polyline(out, pts, ok, ROUTE, ROUTE_THICKNESS)
        return out

    def draw_base(self, static_img: np.ndarray, route: np.ndarray | None, boxes: np.ndarray | None,
                  ego_box: np.ndarray | None = None) -> np.ndarray:
        """Static crop + route + vehicles + ego: the part that every c_i of a scene shares.

        Shapes: static_img (H, W, 3) uint8; route (P, 2) ego frame [m] or None; boxes (K, 5)
        [x, y, theta, length, width] or (K, 3) [x, y, theta] or None; ego_box (5,) or None (the
        ego at the origin, heading up, with ``cfg``'s footprint) -> (H, W, 3) uint8, a new array.
        """
        out = static_img.copy()
        if route is not None:
            self.draw_route(out, route, inplace=True)
        if boxes is not None:
            self.draw_boxes(out, boxes, VEHICLE, inplace=True)
        self._fill(out, *self._ego_fixed(ego_box), EGO)
        return out

    def add_boxes(self, base: np.ndarray, boxes: np.ndarray, ego_box: np.ndarray | None = None) -> np.ndarray:
        """A base image with more vehicles (e.g. the ghosts of one variant), the ego redrawn on top.

        ``add_boxes(draw_base(s, r, A, e), B, e)`` equals ``draw_base(s, r, concat(A, B), e)``
        byte for byte. Shapes: base (H, W, 3) uint8, boxes (K, 5) or (K, 3), ego_box (5,) or
        None -> (H, W, 3) uint8, a new array.
        """
        out = self.draw_boxes(base, boxes, VEHICLE)
        self._fill(out, *self._ego_fixed(ego_box), EGO)
        return out

    def agent_images(self, base: np.ndarray, trajectories: np.ndarray) -> np.ndarray:
        """c_0..c_{N-1}: N copies of the base, agent i's history as a red polyline in image i.

        Shapes: base (H, W, 3) uint8, trajectories (N, h, 2) ego frame [m], oldest first (NaN
        points, e.g. the padding of a short history, are dropped) -> (N, H, W, 3) uint8.
        """
        traj = np.asarray(trajectories, dtype=np.float64)
        if traj.ndim != 3 or traj.shape[-1] != 2:
            raise ValueError(f"trajectories must have shape (N, h, 2), got {traj.shape}")
        out = np.empty((traj.shape[0],) + base.shape, dtype=np.uint8)
        out[...] = base
        self._draw_trajectories(out, *self._points_fixed(traj))
        return out

    def _draw_trajectories(self, out: np.ndarray, pts: np.ndarray, ok: np.ndarray | None) -> None:
        """Shapes: out (N, H, W, 3) uint8, drawn in place; pts (N, h, 2) int32; ok (N, h) or None."""
        thick = self.cfg.trajectory_thickness
        if ok is None and pts.shape[1] >= 2:
            poly, red, line8 = cv2.polylines, TRAJECTORY, cv2.LINE_8
            for img, line in zip(out, pts):
                poly(img, [line], False, red, thick, line8, SHIFT)
        else:
            for i in range(len(out)):
                self._polyline(out[i], pts[i], None if ok is None else ok[i], TRAJECTORY, thick)


def _ranges(first: np.ndarray, count: np.ndarray) -> np.ndarray:
    """``concatenate([arange(f, f + n) for f, n in zip(first, count)])`` in a few numpy calls.

    Shapes: first (R,) int64, count (R,) int64 >= 0 -> (sum(count),) int64.
    """
    offsets = np.cumsum(count) - count
    return np.arange(int(count.sum()), dtype=np.int64) - np.repeat(offsets - first, count)
