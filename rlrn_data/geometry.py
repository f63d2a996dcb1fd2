"""The geometry of rlrn_data, batched with numpy: frames, angles, boxes and polylines.

One module for every geometric helper (frames, headings, box corners, polyline resampling,
simplification, offsets and projection), each with its tests in ``tests/rlrn_data/test_geometry.py``.

Conventions (see also ``rlrn_data.config``):

* **world**: SUMO network coordinates, ``X`` east, ``Y`` north, metres; a world yaw is in radians
  counter-clockwise from +X (east). (SUMO's TraCI *angle* is degrees clockwise from north; convert
  it with :func:`sumo_angle_to_yaw`.)
* **ego frame** at a pose ``(X0, Y0, yaw0)``: origin at the ego's centre, ``x`` lateral, positive to
  the ego's RIGHT, ``y`` longitudinal, positive AHEAD, metres. With the heading unit vector
  ``h = (cos yaw0, sin yaw0)`` and the right unit vector ``r = (sin yaw0, -cos yaw0)``::

      x = (P - P0) . r = dX sin(yaw0) - dY cos(yaw0)
      y = (P - P0) . h = dX cos(yaw0) + dY sin(yaw0)
      P = P0 + x r + y h

* **relative heading** ``theta = wrap(yaw - yaw0)``, positive counter-clockwise (to the left); a
  vehicle with relative heading ``theta`` points along ``(-sin theta, cos theta)`` in the ego frame.

Every function broadcasts: ``ego_pose`` may be ``(3,)`` or any ``(..., 3)`` that broadcasts with
the leading axes of the points (e.g. poses ``(S, 1, 3)`` against points ``(S, K, 2)``).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "wrap_angle",
    "sumo_angle_to_yaw",
    "world_to_ego",
    "ego_to_world",
    "pose_world_to_ego",
    "pose_ego_to_world",
    "heading_dir",
    "circular_mean",
    "box_corners",
    "arc_lengths",
    "interp_polyline",
    "path_heading_at",
    "resample_polyline",
    "clean_polyline",
    "simplify_polyline",
    "subdivide_polyline",
    "offset_polylines",
    "project_on_paths",
    "states_in_frame",
]


def wrap_angle(a: np.ndarray | float) -> np.ndarray | float:
    """Angles wrapped to (-pi, pi].

    Shapes: a (...) -> (...). A Python float in gives a numpy float back.
    """
    a = np.asarray(a, dtype=np.float64)
    two_pi = 2.0 * np.pi
    out = np.pi - np.mod(np.pi - a, two_pi)
    return out[()] if out.ndim == 0 else out


def sumo_angle_to_yaw(angle_deg: np.ndarray | float) -> np.ndarray | float:
    """TraCI's vehicle angle (degrees, clockwise from north) -> world yaw (rad, CCW from east), wrapped.

    Shapes: angle_deg (...) -> (...).
    """
    return wrap_angle(np.deg2rad(90.0 - np.asarray(angle_deg, dtype=np.float64)))


def _split_pose(ego_pose: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    pose = np.asarray(ego_pose, dtype=np.float64)
    if pose.shape[-1:] != (3,):
        raise ValueError(f"ego_pose must have shape (..., 3) [x, y, yaw], got {pose.shape}")
    return pose[..., 0], pose[..., 1], np.cos(pose[..., 2]), np.sin(pose[..., 2])


def world_to_ego(xy_world: np.ndarray, ego_pose: np.ndarray) -> np.ndarray:
    """World points -> ego frame (x right, y ahead), metres.

    Shapes: xy_world (..., 2), ego_pose (3,) or broadcastable (..., 3) -> (..., 2) float64.
    """
    p = np.asarray(xy_world, dtype=np.float64)
    x0, y0, c, s = _split_pose(ego_pose)
    dx = p[..., 0] - x0
    dy = p[..., 1] - y0
    return np.stack((dx * s - dy * c, dx * c + dy * s), axis=-1)


def ego_to_world(xy_ego: np.ndarray, ego_pose: np.ndarray) -> np.ndarray:
    """Inverse of :func:`world_to_ego`: ego-frame points (x right, y ahead) -> world.

    Shapes: xy_ego (..., 2), ego_pose (3,) or broadcastable (..., 3) -> (..., 2) float64.
    """
    p = np.asarray(xy_ego, dtype=np.float64)
    x0, y0, c, s = _split_pose(ego_pose)
    x = p[..., 0]
    y = p[..., 1]
    return np.stack((x0 + x * s + y * c, y0 - x * c + y * s), axis=-1)


def pose_world_to_ego(pose_world: np.ndarray, ego_pose: np.ndarray) -> np.ndarray:
    """World poses [X, Y, yaw] -> ego-frame poses [x, y, theta], theta wrapped to (-pi, pi].

    Shapes: pose_world (..., 3), ego_pose (3,) or broadcastable (..., 3) -> (..., 3) float64.
    """
    p = np.asarray(pose_world, dtype=np.float64)
    ego = np.asarray(ego_pose, dtype=np.float64)
    xy = world_to_ego(p[..., :2], ego)
    theta = wrap_angle(p[..., 2] - ego[..., 2])
    return np.concatenate((xy, np.asarray(theta)[..., None]), axis=-1)


def pose_ego_to_world(pose_ego: np.ndarray, ego_pose: np.ndarray) -> np.ndarray:
    """Inverse of :func:`pose_world_to_ego`: ego-frame [x, y, theta] -> world [X, Y, yaw], yaw wrapped.

    Shapes: pose_ego (..., 3), ego_pose (3,) or broadcastable (..., 3) -> (..., 3) float64.
    """
    p = np.asarray(pose_ego, dtype=np.float64)
    ego = np.asarray(ego_pose, dtype=np.float64)
    xy = ego_to_world(p[..., :2], ego)
    yaw = wrap_angle(p[..., 2] + ego[..., 2])
    return np.concatenate((xy, np.asarray(yaw)[..., None]), axis=-1)


# -- headings and boxes in the ego frame ----------------------------------------------------------


def heading_dir(theta: np.ndarray) -> np.ndarray:
    """Unit direction in the ego frame of a relative heading theta (CCW from ahead).

    Shapes: theta (...) -> (..., 2).
    """
    theta = np.asarray(theta, dtype=np.float64)
    return np.stack([-np.sin(theta), np.cos(theta)], axis=-1)


def circular_mean(angles: np.ndarray) -> float:
    """Mean direction of angles [rad]; 0 for an empty input. Shapes: angles (K,) -> scalar."""
    angles = np.asarray(angles, dtype=np.float64)
    if len(angles) == 0:
        return 0.0
    return math.atan2(float(np.sin(angles).sum()), float(np.cos(angles).sum()))


def box_corners(boxes: np.ndarray) -> np.ndarray:
    """Corners (front-left, front-right, rear-right, rear-left) of boxes [x, y, theta, length, width].

    A box with relative heading ``theta`` points along ``(-sin theta, cos theta)`` of the ego frame.
    Shapes: boxes (..., 5) -> (..., 4, 2), metres, same frame as the boxes.
    """
    b = np.asarray(boxes, dtype=np.float64)
    c, s = np.cos(b[..., 2]), np.sin(b[..., 2])
    half_l, half_w = b[..., 3] / 2.0, b[..., 4] / 2.0
    fwd = np.stack((-s, c), axis=-1) * half_l[..., None]  # heading theta CCW from "ahead"
    right = np.stack((c, s), axis=-1) * half_w[..., None]
    centre = b[..., :2]
    return np.stack((centre + fwd - right, centre + fwd + right, centre - fwd + right, centre - fwd - right),
                    axis=-2)


# -- polylines ------------------------------------------------------------------------------------


def arc_lengths(path: np.ndarray) -> np.ndarray:
    """Cumulative arc length [m] at every vertex of a polyline. Shapes: path (P, 2) -> (P,), starting at 0."""
    path = np.asarray(path, dtype=np.float64)
    if len(path) < 2:
        return np.zeros(len(path))
    d = np.diff(path, axis=0)
    return np.concatenate([[0.0], np.cumsum(np.hypot(d[:, 0], d[:, 1]))])


def interp_polyline(pts: np.ndarray, cum: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Points at arc lengths ``s`` (K,) along a polyline ``pts`` (P, 2) with arc lengths ``cum`` (P,).

    ``s`` outside [0, cum[-1]] is clamped to the ends. Shapes -> (K, 2).
    """
    if len(pts) == 1:
        return np.repeat(pts, len(s), axis=0)
    x = np.interp(s, cum, pts[:, 0])
    y = np.interp(s, cum, pts[:, 1])
    return np.stack([x, y], axis=1)


def path_heading_at(path: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Points (K, 2) and yaw (K,) [rad, CCW from +x of the path's frame] at arc lengths ``s`` (K,)
    along ``path`` (P >= 2, 2); ``s`` is clamped to the path."""
    seg_vec = np.diff(path, axis=0)
    cum = arc_lengths(path)
    s = np.clip(s, 0.0, cum[-1])
    pts = interp_polyline(path, cum, s)
    idx = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(seg_vec) - 1)
    yaw = np.arctan2(seg_vec[idx, 1], seg_vec[idx, 0])
    return pts, yaw


def resample_polyline(shape: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points every ~``spacing`` metres along a polyline, both ends included.

    Shapes: shape (P, 2) -> points (Q, 2), heading (Q,) yaw of the segment under each point,
    s (Q,) arc length [m].
    """
    seg = np.diff(shape, axis=0)
    seg_len = np.hypot(seg[:, 0], seg[:, 1])
    keep = seg_len > 1e-9
    if not keep.any():
        return np.zeros((0, 2)), np.zeros(0), np.zeros(0)
    seg, seg_len = seg[keep], seg_len[keep]
    start = shape[:-1][keep]
    cum = np.concatenate(([0.0], np.cumsum(seg_len)))
    total = cum[-1]
    n = max(1, int(math.ceil(total / spacing - 1e-9)))
    s = np.linspace(0.0, total, n + 1)
    k = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(seg_len) - 1)
    t = (s - cum[k]) / seg_len[k]
    pts = start[k] + seg[k] * t[:, None]
    heading = np.arctan2(seg[k, 1], seg[k, 0])
    return pts, heading, s


def clean_polyline(pts: np.ndarray) -> np.ndarray | None:
    """A polyline without repeated points, or None where it has no length.

    Shapes: pts (P, 2) -> (Q, 2), Q >= 2, or None.
    """
    d = np.diff(pts, axis=0)
    keep = np.hypot(d[:, 0], d[:, 1]) > 1e-6
    if not keep.any():
        return None
    return np.concatenate((pts[:1], pts[1:][keep]))


def simplify_polyline(pts: np.ndarray, tolerance: float) -> np.ndarray:
    """Douglas-Peucker: the fewest of the polyline's points (both ends kept) that leave every
    dropped point within ``tolerance`` of the simplified line. Shapes: pts (P, 2) -> (Q, 2), Q >= 2.
    """
    keep = np.zeros(len(pts), dtype=bool)
    keep[0] = keep[-1] = True
    stack = [(0, len(pts) - 1)]
    while stack:
        i, j = stack.pop()
        if j - i < 2:
            continue
        a, ab = pts[i], pts[j] - pts[i]
        p = pts[i + 1:j] - a
        t = np.clip(p @ ab / max(float(ab @ ab), 1e-24), 0.0, 1.0)  # distance to the segment
        off = p - t[:, None] * ab
        dist = np.hypot(off[:, 0], off[:, 1])
        m = int(np.argmax(dist))
        if dist[m] > tolerance:
            keep[i + 1 + m] = True
            stack += [(i, i + 1 + m), (i + 1 + m, j)]
    return pts[keep]


def subdivide_polyline(pts: np.ndarray, max_len: float) -> np.ndarray:
    """The polyline with points inserted so that no segment is longer than ``max_len``; the
    original points are kept exactly. Shapes: pts (P, 2), P >= 2 -> (Q, 2), Q >= P.
    """
    d = np.diff(pts, axis=0)
    n_sub = np.maximum(np.ceil(np.hypot(d[:, 0], d[:, 1]) / max_len), 1).astype(np.int64)
    if (n_sub == 1).all():
        return pts
    seg = np.repeat(np.arange(len(d)), n_sub)
    k = np.arange(len(seg)) - np.repeat(np.cumsum(n_sub) - n_sub, n_sub)  # step k of n_sub
    inner = pts[:-1][seg] + d[seg] * (k / n_sub[seg])[:, None]  # k = 0: the segment's start
    return np.concatenate((inner, pts[-1:]))


def offset_polylines(pts: np.ndarray, offset: float) -> list[np.ndarray]:
    """The two borders of a lane, [left, right]: its centre line shifted by +-offset along the
    vertex normals (left = +offset along the left normal of the direction of travel).

    Inner vertices use the miter of the two segment normals (limited to 2x the offset at sharp
    bends). Shapes: pts (P, 2), P >= 2, no repeated points -> [(P, 2), (P, 2)].
    """
    t = np.diff(pts, axis=0)
    t /= np.hypot(t[:, 0], t[:, 1])[:, None]
    seg_n = np.stack((-t[:, 1], t[:, 0]), axis=-1)  # left normals
    n = np.empty_like(pts)
    n[0], n[-1] = seg_n[0], seg_n[-1]
    if len(pts) > 2:
        avg = seg_n[:-1] + seg_n[1:]
        norm = np.hypot(avg[:, 0], avg[:, 1])
        norm = np.where(norm < 1e-9, 1.0, norm)
        miter = avg / norm[:, None]
        cos_half = np.clip((miter * seg_n[1:]).sum(axis=1), 0.5, 1.0)
        n[1:-1] = miter / cos_half[:, None]
    return [pts + offset * n, pts - offset * n]


def project_on_paths(points: np.ndarray, paths: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each point's nearest position on its path, batched: arc length, signed offset and tangent.

    Shapes: points (E, K, 2), paths (E, P, 2) with P >= 2 (a path per leading index, e.g. per ego)
    -> s (E, K) [m] arc length of the foot point (clamped to the path), d (E, K) [m] signed distance,
    positive to the right of the direction of travel (the ego frame's +x convention), tangent
    (E, K, 2) unit direction of the path at the foot point. Zero-length segments are skipped.

    Point-to-segment distances go through dot products (batched matrix products), so no (E, K, S, 2)
    array is ever made: ``|p - a|^2 = |p|^2 - 2 p.a + |a|^2`` and ``(p - a).u = p.u - a.u``.
    """
    p = np.asarray(points, dtype=np.float64)
    a = np.asarray(paths, dtype=np.float64)
    start = a[:, :-1]  # (E, S, 2)
    seg = a[:, 1:] - start
    length = np.hypot(seg[..., 0], seg[..., 1])  # (E, S)
    ok = length > 1e-9
    u = seg / np.where(ok, length, 1.0)[..., None]
    cum = np.concatenate([np.zeros((len(a), 1)), np.cumsum(length, axis=1)], axis=1)  # (E, P)
    proj = p @ u.transpose(0, 2, 1) - (start * u).sum(-1)[:, None, :]  # (E, K, S) along each segment
    rel2 = (p * p).sum(-1)[..., None] - 2.0 * (p @ start.transpose(0, 2, 1)) + (start * start).sum(-1)[:, None, :]
    t = np.clip(proj, 0.0, length[:, None, :])
    dist2 = np.where(ok[:, None, :], rel2 - 2.0 * t * proj + t * t, np.inf)
    j = np.argmin(dist2, axis=2)  # (E, K) nearest segment
    t_j = np.take_along_axis(t, j[..., None], axis=2)[..., 0]
    s = np.take_along_axis(cum[:, :-1], j, axis=1) + t_j
    ux = np.take_along_axis(u[..., 0], j, axis=1)
    uy = np.take_along_axis(u[..., 1], j, axis=1)
    ax = np.take_along_axis(start[..., 0], j, axis=1)
    ay = np.take_along_axis(start[..., 1], j, axis=1)
    # right of the tangent (ux, uy) is (uy, -ux), perpendicular to it: the offset is (p - a) . right
    d = (p[..., 0] - ax) * uy - (p[..., 1] - ay) * ux
    return s, d, np.stack([ux, uy], axis=-1)


def states_in_frame(pos: np.ndarray, yaw: np.ndarray, speed: np.ndarray, ego_pose: np.ndarray) -> np.ndarray:
    """World states -> the paper's o_i = (x, y, vx, vy, theta) in an ego frame.

    ``vx, vy`` is the ground velocity ``speed * heading`` expressed in the ego frame (no subtraction
    of the ego's velocity), ``theta`` the relative heading. Every recorded agent state and every
    vehicle the expert sees is computed here. Shapes: pos (..., 2) [m], yaw (...) [rad],
    speed (...) [m/s], ego_pose broadcastable (..., 3) -> (..., 5) float64.
    """
    pose = np.asarray(ego_pose, dtype=np.float64)
    rel = world_to_ego(pos, pose)
    theta = wrap_angle(np.asarray(yaw, dtype=np.float64) - pose[..., 2])
    vel = np.asarray(speed, dtype=np.float64)[..., None] * heading_dir(theta)
    return np.concatenate([rel, vel, np.asarray(theta)[..., None]], axis=-1)
