"""World <-> ego frame transforms and angle wrapping, batched with numpy.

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

import numpy as np

__all__ = [
    "wrap_angle",
    "sumo_angle_to_yaw",
    "world_to_ego",
    "ego_to_world",
    "pose_world_to_ego",
    "pose_ego_to_world",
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
