"""rlrn_data/drivers.py: the loop drives any Driver; the mixture of DAgger is the expert at beta 1 and the
policy at beta 0."""

from __future__ import annotations

import numpy as np
import pytest

from rlrn_data.drivers import Action, ExpertDriver, MixtureDriver, PolicyDriver, policy_inputs
from rlrn_data.loop import Episode, LoopConfig


def test_policy_inputs_pad_agents_and_keep_the_model_keys():
    rows = [{"agent_hist": np.ones((k, 8, 5), np.float32), "bev": np.ones((k, 4, 4, 3), np.uint8),
             "route": np.zeros((8, 2)), "route_command": 1} for k in (2, 4)]
    b = policy_inputs(rows)
    assert b["agent_hist"].shape == (2, 4, 8, 5) and b["bev"].shape == (2, 4, 4, 4, 3)
    assert b["agent_mask"].tolist() == [[True, True, False, False], [True] * 4]
    assert b["route"].dtype == np.float32 and b["route_command"].tolist() == [1, 1]


class AlwaysBrake:
    """A driver of a test's own: brake 0.3 at every step, whatever it sees (no change to the loop)."""

    kind, steers = "always-brake", False

    def __init__(self):
        self.seen_rows = 0

    def act(self, step):
        if step.record:
            self.seen_rows += sum(len(step.row(r, vid)[0]["agent_hist"]) > 0 for r, vid in step.present)
        return {vid: Action(0.0, 0.0, 0.3, step.record) for _, vid in step.present}


def test_a_driver_written_in_a_test_drives_an_episode(tiny_cfg):
    driver = AlwaysBrake()
    log = Episode(tiny_cfg, LoopConfig(duration=6, egos=2), 1, driver, "on").run()
    a = log.arrays()
    assert log.driver == "always-brake" and len(a["brake"]) > 50 and set(a["brake"].tolist()) == {0.3}
    assert a["speed"][a["ego"] == 0][-1] < a["speed"][a["ego"] == 0][0] - 5  # 0.3 brake slows it down
    assert driver.seen_rows == a["decided"].sum() > 0  # the model rows, on the history grid


def _const(b):
    return np.tile([0.0, 0.2, 0.05], (len(b["route"]), 1))


def _log(cfg, driver, seed=3):
    return Episode(cfg, LoopConfig(duration=8, egos=2), seed, driver, "on").run().arrays()


@pytest.mark.parametrize("beta, same_as", [(1.0, "expert"), (0.0, "policy")])
def test_the_mixture_is_the_expert_at_beta_1_and_the_policy_at_beta_0(tiny_cfg, beta, same_as):
    mixture = MixtureDriver(ExpertDriver(), PolicyDriver(_const), beta, seed=7)
    got = _log(tiny_cfg, mixture)
    want = _log(tiny_cfg, ExpertDriver() if same_as == "expert" else PolicyDriver(_const))
    for key in ("speed", "throttle", "brake", "expert_brake", "ttc"):
        np.testing.assert_array_equal(got[key], want[key], err_msg=key)
    assert mixture.steps["policy" if beta == 1.0 else "expert"] == 0


def test_the_mixture_switches_per_ego_and_segment_the_same_way_for_a_seed(tiny_cfg):
    a, b = (MixtureDriver(ExpertDriver(), PolicyDriver(_const), 0.5, seed=7, segment=1.0) for _ in range(2))
    la, lb = _log(tiny_cfg, a), _log(tiny_cfg, b)
    np.testing.assert_array_equal(la["throttle"], lb["throttle"])
    assert a.steps["expert"] > 0 and a.steps["policy"] > 0 and a.steps == b.steps
    draws = [a.expert_at(r, t) for r in range(2) for t in np.arange(0, 20, 1.0)]
    assert draws == [b.expert_at(r, t) for r in range(2) for t in np.arange(0, 20, 1.0)]
    assert a.expert_at(0, 3.2) == a.expert_at(0, 3.9)  # one draw per segment


@pytest.mark.parametrize("kwargs, message", [({"beta": 1.5}, r"beta = 1.5 is out of range \(allowed: \[0, 1\]\)"),
                                              ({"beta": 0.5, "segment": 0}, r"segment = 0 is out of range")])
def test_bad_mixture_settings_name_the_range(kwargs, message):
    with pytest.raises(ValueError, match=message):
        MixtureDriver(ExpertDriver(), PolicyDriver(_const), seed=0, **kwargs)


def test_a_driver_that_crashes_still_finishes_its_episode(tiny_cfg):
    """Collisions are data, not errors: a driver that floors the throttle runs into the traffic, and the
    episode drives on to its end and logs each collision once."""
    class FloorIt:
        kind, steers = "floor-it", False

        def act(self, step):
            return {vid: Action(0.0, 1.0, 0.0) for _, vid in step.present}

    log = Episode(tiny_cfg, LoopConfig(duration=30, egos=3), 1, FloorIt(), "none").run()
    assert log.collisions and len(set(log.collisions)) == len(log.collisions)
    assert log.arrays()["t"].max() >= log.arrays()["t"].min() + 29


class _FloorItFactory:
    """A rollout whose policy floors the throttle (``build_dataset(control_factory=...)``)."""

    def __call__(self, job, cfg):
        from rlrn_data.drivers import MixtureControl

        def floor_it(inputs):
            a = np.zeros((len(inputs["route_command"]), 3), np.float32)
            a[:, 1] = 1.0
            return a

        return MixtureControl(floor_it, 0.0, job.seed, 4.0, 3)


def test_a_rollout_whose_policy_crashes_its_egos_names_the_policy_not_the_scenario(tiny_cfg, tmp_path):
    """Egos in a collision are left out of sampling, so a policy that crashes them cannot fill a round: the
    one-line error once blamed "too few egos with enough neighbours" in the scenario."""
    from dataclasses import replace

    from rlrn_data.build import build_dataset
    from rlrn_data.config import RolloutConfig
    from rlrn_data.errors import ScenarioError

    train = replace(next(s for s in tiny_cfg.splits if s.name == "train"), seeds=(1,), samples_per_partition=300)
    cfg = replace(tiny_cfg, splits=(train,), sim=replace(tiny_cfg.sim, max_sim_time=200.0),
                  rollout=RolloutConfig(run="/r", checkpoint="ab", round=1, beta=0.0))
    with pytest.raises(ScenarioError, match=r"quota not met .*: the policy drove [1-9]\d* of the \d+ egos into a "
                                            r"collision.* roll out a safer policy"):
        build_dataset(cfg, tmp_path / "out", workers=1, progress=False, control_factory=_FloorItFactory())
