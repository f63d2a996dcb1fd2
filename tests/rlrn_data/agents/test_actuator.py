"""rlrn_data.agents.actuator and Simulation.apply_control: a command becomes the acceleration SUMO applies."""

from __future__ import annotations

import numpy as np
import pytest

from rlrn_data.agents.actuator import command_accel
from rlrn_data.config import get_preset
from rlrn_data.labels import accel_of_pedals, pedals_from_accel
from rlrn_data.scenario import resolve_scenario
from rlrn_data.sim import Simulation


def test_command_accel_is_the_forward_model_floored_at_a_stop():
    cfg = get_preset("tiny").labels
    t, b, v = np.array([0.5, 0.0, 0.0]), np.array([0.0, 0.5, 1.0]), np.array([20.0, 20.0, 0.3])
    a = command_accel(t, b, v, cfg, 0.1)
    np.testing.assert_allclose(a[:2], accel_of_pedals(t[:2], b[:2], v[:2], cfg))
    assert a[2] == pytest.approx(-3.0)  # full brake at 0.3 m/s stops the car, it does not reverse it
    th, br = pedals_from_accel(a[:2], v[:2], cfg)
    np.testing.assert_allclose(np.stack([th, br]), np.stack([t[:2], b[:2]]), atol=1e-12)


def test_sumo_realises_the_commanded_acceleration():
    """Drive the tiny scenario's egos with varying commands: every step SUMO applies what was asked.

    SUMO applies it along the lane (the realisation check, ``unrealised_steps``); over ground the
    acceleration also changes by the lane's shape-to-length ratio when a vehicle moves onto a lane
    of another curvature, a step now and then."""
    cfg = get_preset("tiny")
    rng = np.random.default_rng(0)
    with Simulation(resolve_scenario("tiny"), cfg, seed=1) as sim:
        for _ in range(50):
            sim.step(record=False)
        egos = [i for i, vid in enumerate(sim.frame.ids) if sim.vtype(vid) == "behaviour"]
        ids = [sim.frame.ids[i] for i in egos]
        sim.take_control(ids)
        close = []
        for step in range(100):
            idx = np.array([sim.index[v] for v in ids])
            speed = sim.frame.speed[idx]
            throttle = np.where(step % 20 < 10, rng.uniform(0.2, 0.7, len(idx)), 0.0)
            brake = np.where(step % 20 < 10, 0.0, rng.uniform(0.05, 0.3, len(idx)))
            want = command_accel(throttle, brake, speed, cfg.labels, cfg.sim.step_length)
            sim.apply_control(idx, throttle, brake)
            sim.step(record=False)
            present, _, accel = sim.motion(ids)
            assert present.all()
            close.append(np.abs(accel - want) < 0.02)
        assert sim.control_steps >= 0.9 * 100 * len(ids) and sim.unrealised_steps == 0  # (steps after a collision
        #                                                  of this random driving are not checked)
        assert np.mean(close) > 0.97
