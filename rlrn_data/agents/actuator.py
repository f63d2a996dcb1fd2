"""From a command (throttle, brake) to the acceleration a vehicle gets: the forward longitudinal model.

Used by the collector for the expert's commands, and meant for a learned policy driving in the loop
(both act through :meth:`rlrn_data.sim.Simulation.apply_control`). The acceleration is
:func:`rlrn_data.labels.accel_of_pedals` (drive and brake force less drag and rolling resistance;
the inverse of the labels' model), floored at ``-speed / dt``: brakes stop a car, they do not drive it
backwards. SUMO realises it with ``vehicle.setSpeed`` to ``speed + accel * dt`` under speed mode 0
(no safe-speed, acceleration or deceleration limits of SUMO's own), rather than
``vehicle.setAcceleration``: setSpeed acts in exactly the next step, which is the step the command
is the label of, and its result is checked (``getAcceleration``) every step against the command.
"""

from __future__ import annotations

import numpy as np

from ..config import LabelConfig
from ..labels import accel_of_pedals


def command_accel(throttle: np.ndarray, brake: np.ndarray, speed: np.ndarray, labels: LabelConfig,
                  dt: float) -> np.ndarray:
    """[m/s^2] over ground. Shapes: throttle, brake in [0, 1], speed [m/s] (...) -> (...)."""
    speed = np.asarray(speed, dtype=np.float64)
    return np.maximum(accel_of_pedals(throttle, brake, speed, labels), -speed / dt)
