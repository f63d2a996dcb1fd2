"""The vehicle model of the labels: steer from the realised yaw rate, and the longitudinal model
that links throttle/brake to an acceleration (the settings are in :class:`LabelConfig`).

SUMO moves vehicles kinematically and has no pedals or steering wheel. The egos are driven by the
rule-based expert (``rlrn_data.agents.expert``), whose throttle and brake *commands* are the labels;
:func:`accel_of_pedals` (through ``rlrn_data.agents.actuator``) turns a command into the acceleration
SUMO applies. SUMO keeps the steering, so the steer label is what a car would need for the recorded
motion: the yaw rate over the step after t (the step the command at t acts on), through a bicycle
model. A label taken from the motion *before* t would be a function of the ego's own recorded
history, which a model could simply read off.

* **steer** — kinematic bicycle model: a yaw rate ``omega`` at speed ``v`` needs the front-wheel
  angle ``delta = atan(omega * L / v)``; ``steer = -delta / delta_max`` clipped to [-1, 1].
  Sign: CARLA's, positive steer turns **right** (clockwise), while ``omega`` is positive
  counter-clockwise. Below ``min_steer_speed`` the yaw rate says nothing about the wheels: steer 0.
* **throttle / brake** — longitudinal model: the tractive force is
  ``F = m a + 0.5 rho c_dA v^2 + c_rr m g`` (inertia, aerodynamic drag, rolling resistance).
  ``F >= 0`` is throttle ``F / (m a_drive_max)``, ``F < 0`` is brake ``-F / (m a_brake_max)``, each
  clipped to [0, 1]; never both. Steady cruising (a = 0) therefore needs a small positive throttle.

All functions take numpy arrays (any shape, broadcast); :func:`pedals_from_accel` and
:func:`accel_of_pedals` are exact inverses of each other up to clipping, as are the two steer maps.
"""

from __future__ import annotations

import numpy as np

from .config import LabelConfig


def steer_from_yaw_rate(yaw_rate: np.ndarray, speed: np.ndarray, cfg: LabelConfig) -> np.ndarray:
    """Shapes: yaw_rate [rad/s] (...), speed [m/s] (...) -> steer in [-1, 1] (...), + = right."""
    yaw_rate = np.asarray(yaw_rate, dtype=np.float64)
    speed = np.asarray(speed, dtype=np.float64)
    safe_v = np.maximum(speed, max(cfg.min_steer_speed, 1e-6))
    delta = np.arctan(yaw_rate * cfg.wheelbase / safe_v)
    steer = -delta / np.deg2rad(cfg.max_steer_angle)
    steer = np.where(speed < cfg.min_steer_speed, 0.0, steer)
    return np.clip(steer, -1.0, 1.0)


def yaw_rate_of_steer(steer: np.ndarray, speed: np.ndarray, cfg: LabelConfig) -> np.ndarray:
    """Forward bicycle model, the inverse of :func:`steer_from_yaw_rate`: steer, speed -> yaw rate."""
    delta = -np.asarray(steer, dtype=np.float64) * np.deg2rad(cfg.max_steer_angle)
    return np.asarray(speed, dtype=np.float64) * np.tan(delta) / cfg.wheelbase


def resistance_force(speed: np.ndarray, cfg: LabelConfig) -> np.ndarray:
    """Drag plus rolling resistance [N] at speed [m/s]; rolling resistance only while moving."""
    v = np.asarray(speed, dtype=np.float64)
    drag = 0.5 * cfg.air_density * cfg.drag_area * v * v
    rolling = np.where(v > 0.0, cfg.rolling_resistance * cfg.mass * cfg.gravity, 0.0)
    return drag + rolling


def pedals_from_accel(accel: np.ndarray, speed: np.ndarray, cfg: LabelConfig) -> tuple[np.ndarray, np.ndarray]:
    """Shapes: accel [m/s^2] (...), speed [m/s] (...) -> (throttle, brake), each in [0, 1] (...)."""
    accel = np.asarray(accel, dtype=np.float64)
    force = cfg.mass * accel + resistance_force(speed, cfg)
    throttle = np.clip(force / (cfg.mass * cfg.max_drive_accel), 0.0, 1.0)
    brake = np.clip(-force / (cfg.mass * cfg.max_brake_decel), 0.0, 1.0)
    return throttle, brake


def accel_of_pedals(throttle: np.ndarray, brake: np.ndarray, speed: np.ndarray, cfg: LabelConfig) -> np.ndarray:
    """Forward longitudinal model, the inverse of :func:`pedals_from_accel` (unclipped region)."""
    force = (np.asarray(throttle) * cfg.mass * cfg.max_drive_accel
             - np.asarray(brake) * cfg.mass * cfg.max_brake_decel)
    return (force - resistance_force(speed, cfg)) / cfg.mass
