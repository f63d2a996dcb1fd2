"""rlrn_data/drivers.py: the loop drives any Driver; the mixture of DAgger is the expert at beta 1 and the
policy at beta 0."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from rlrn_data.drivers import Action, ExpertDriver, MixtureDriver, PolicyDriver, ghosts_in_path, policy_inputs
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
    t = log.arrays()["t"]
    assert t.max() >= t.min() + 29
    assert all(t.min() <= when <= t.max() for *_, when in log.collisions)  # each with its time


class _FloorItFactory:
    """A rollout whose policy floors the throttle (``build_dataset(control_factory=...)``)."""

    def __call__(self, job, cfg):
        from rlrn_data.drivers import MixtureControl

        def floor_it(inputs):
            a = np.zeros((len(inputs["route_command"]), 3), np.float32)
            a[:, 1] = 1.0
            return a

        return MixtureControl(floor_it, 0.0, job.seed, 4.0, 3)


def _floor_it_rollout(tiny_cfg, max_sim_time: float):
    from dataclasses import replace

    from rlrn_data.config import RolloutConfig

    train = replace(next(s for s in tiny_cfg.splits if s.name == "train"), seeds=(1,), samples_per_partition=300)
    return replace(tiny_cfg, splits=(train,), sim=replace(tiny_cfg.sim, max_sim_time=max_sim_time),
                   rollout=RolloutConfig(run="/r", checkpoint="ab", round=1, beta=0.0))


def test_a_rollout_whose_policy_crashes_its_egos_finishes_in_new_episodes(tiny_cfg, tmp_path):
    """Collisions are data, not errors: once half of an episode's egos have crashed, the job starts a new
    SUMO run (seed + e * EPISODE_SEED_STRIDE) and fills its quota there; the dataset validates, its later
    episodes' scenes are named by episode, and the manifest counts the episodes and the crashed egos."""
    import pyarrow.parquet as pq

    from rlrn_data.build import build_dataset
    from rlrn_data.validate import validate_dataset

    cfg = _floor_it_rollout(tiny_cfg, 200.0)
    build_dataset(cfg, tmp_path / "out", workers=1, progress=False, control_factory=_FloorItFactory())
    assert validate_dataset(tmp_path / "out")["rows"] == 900
    (job,) = json.loads((tmp_path / "out" / "manifest.json").read_text())["jobs"]
    assert job["episodes"] > 1 and job["ego_collisions"] >= job["episodes"] - 1
    scenes = {s for f in (tmp_path / "out").rglob("*.parquet") for s in pq.read_table(f, columns=["scene_id"])
              .column("scene_id").to_pylist()}
    assert any(s.startswith("train-s1-t") for s in scenes)
    assert any(s.startswith("train-s1-e1-t") for s in scenes)
    assert not any(s.startswith(f"train-s1-e{job['episodes']}-") for s in scenes)
    assert f"took {job['episodes']} episode(s)" in (tmp_path / "out" / "README.md").read_text()


class _ExpertFactory:
    """A rollout whose mixture always hands the ego to the expert (beta 1): no crash, the expert's states."""

    def __call__(self, job, cfg):
        from rlrn_data.drivers import MixtureControl

        return MixtureControl(lambda inputs: np.zeros((len(inputs["route_command"]), 3), np.float32), 1.0, job.seed,
                              4.0, 3)


def test_a_rollouts_own_sample_interval_spaces_its_regular_scenes(tiny_cfg, tmp_path):
    """rollout.sample_interval: the rollout's regular scenes come every that many seconds per ego (its
    critical scenes as always), so the same rows cover longer driving; the card says so."""
    import re
    from dataclasses import replace

    import pyarrow.parquet as pq

    from rlrn_data.build import build_dataset

    cfg = _floor_it_rollout(tiny_cfg, 600.0)
    cfg = replace(cfg, splits=(replace(cfg.splits[0], samples_per_partition=40),))
    every = 4 * tiny_cfg.sampling.sample_interval
    slow = replace(cfg, rollout=replace(cfg.rollout, beta=1.0, sample_interval=every))
    assert slow.sample_stride == 4 * cfg.sample_stride and slow.to_dict()["rollout"]["sample_interval"] == every
    build_dataset(slow, tmp_path / "slow", workers=1, progress=False, control_factory=_ExpertFactory())
    (job,) = json.loads((tmp_path / "slow" / "manifest.json").read_text())["jobs"]
    steps = [int(re.search(r"-t(\d+)-", s).group(1)) for f in (tmp_path / "slow").rglob("*.parquet")
             for s in set(pq.read_table(f, columns=["scene_id"]).column("scene_id").to_pylist())]
    off = sum(1 for t in set(steps) if t % slow.sample_stride)  # steps of critical scenes only
    assert len(set(steps)) >= 3 and off <= job["critical_scenes"]
    assert f"A regular scene every {every:g} s per ego (the rollouts' own interval" in (tmp_path / "slow" / "README.md").read_text()


def test_a_rollouts_own_critical_interval_spaces_its_critical_scenes(tiny_cfg, tmp_path):
    """rollout.critical_interval: while the expert brakes hard, the rollout's critical scenes come every that
    many seconds per ego, not every history interval; the card says so."""
    import re
    from dataclasses import replace

    import pyarrow.parquet as pq

    from rlrn_data.build import build_dataset

    cfg = _floor_it_rollout(tiny_cfg, 600.0)
    cfg = replace(cfg, splits=(replace(cfg.splits[0], samples_per_partition=40),))
    every = 5 * tiny_cfg.sampling.history_interval
    sparse = replace(cfg, rollout=replace(cfg.rollout, beta=1.0, sample_interval=4 * tiny_cfg.sampling.sample_interval,
                                          critical_interval=every))
    assert sparse.critical_stride == 5 * cfg.critical_stride and sparse.critical_interval == every
    assert sparse.to_dict()["rollout"]["critical_interval"] == every
    build_dataset(sparse, tmp_path / "sparse", workers=1, progress=False, control_factory=_ExpertFactory())
    (job,) = json.loads((tmp_path / "sparse" / "manifest.json").read_text())["jobs"]
    steps = {int(re.search(r"-t(\d+)-", s).group(1)) for f in (tmp_path / "sparse").rglob("*.parquet")
             for s in pq.read_table(f, columns=["scene_id"]).column("scene_id").to_pylist()}
    critical = {t for t in steps if t % sparse.sample_stride}
    assert job["critical_scenes"] > 0 and critical  # the expert braked hard: the test sees critical scenes
    assert all(t % sparse.critical_stride == 0 for t in critical), sorted(critical)
    card = (tmp_path / "sparse" / "README.md").read_text()
    assert f"A critical scene every {every:g} s per ego while its expert brakes hard (the rollouts' own" in card
    assert "so its rows hold fewer of the brake states" in card
    assert f"and every {every:g} s while its expert brakes hard" in card


@pytest.mark.parametrize("dataset, rollout, says", [
    ({}, 0.6, "the dataset's is 0.2 s, so its rows hold fewer of the brake states)."),
    ({"sampling.critical_every": 5}, 0.4, "the dataset's is 1 s, so its rows hold more of the brake states)."),
    ({"sampling.critical_every": 0}, 0.4, "the dataset takes no critical scenes (`sampling.critical_every` is 0), so "
                                          "its rows hold more of the brake states)."),
    ({}, 0.2, "the same as the dataset's 0.2 s)."),
])
def test_a_rounds_card_compares_its_critical_interval_with_the_datasets(tiny_cfg, dataset, rollout, says):
    from rlrn_data.card import _rollout_lines

    cfg = tiny_cfg.with_overrides({**dataset, "sampling.sample_interval": 2.0, "rollout.run": "/r",
                                   "rollout.checkpoint": "ab", "rollout.round": 1,
                                   "rollout.critical_interval": rollout})
    line = _rollout_lines(cfg, [])[0]
    assert f"A critical scene every {rollout:g} s per ego while its expert brakes hard (the rollouts' own interval; " \
           f"{says}" in line, line


def test_episode_seeds_stay_clear_of_every_other_seed():
    from rlrn_data.collector import EPISODE_SEED_STRIDE, episode_seed
    from rlrn_data.errors import ScenarioError
    from rlrn_model.dagger import MAX_ROUNDS, ROLLOUT_SEED

    assert episode_seed(100_100, 0) == 100_100 and episode_seed(100_100, 2) == 2_100_100
    assert ROLLOUT_SEED + 100 * MAX_ROUNDS + 99 < EPISODE_SEED_STRIDE
    with pytest.raises(ScenarioError, match=r"seed 100100: episode 3000 would need SUMO seed \d+, above 2147483647"):
        episode_seed(100_100, 3000)


@pytest.mark.parametrize("max_sim_time, episodes", [
    (45.0, r""),  # after the first episode too little is left for a second one's 20 s warm-up: none is started
    (90.0, r" in [2-9] episodes"),
])
def test_a_rollout_short_of_time_names_the_policy_not_the_scenario(tiny_cfg, tmp_path, max_sim_time, episodes):
    """A policy that crashes its egos faster than the job's sim.max_sim_time allows: the one-line error
    once blamed "too few egos with enough neighbours" in the scenario."""
    from rlrn_data.build import build_dataset
    from rlrn_data.errors import ScenarioError

    with pytest.raises(ScenarioError, match=rf"quota not met after sim.max_sim_time = {max_sim_time:g} s .*: the "
                                            rf"policy drove [1-9]\d* of the \d+ egos into a collision{episodes}, "
                                            r"and an ego .* raise sim.max_sim_time, roll out a safer policy"):
        build_dataset(_floor_it_rollout(tiny_cfg, max_sim_time), tmp_path / "out", workers=1, progress=False,
                      control_factory=_FloorItFactory())
    assert not (tmp_path / "out" / "manifest.json").exists()


class _Sim:
    """The parts of a Simulation a control uses: ids, their indices, the time, and what was applied."""

    def __init__(self, ids, time):
        self.frame = type("Frame", (), {"ids": ids})()
        self.index = {vid: 10 + i for i, vid in enumerate(ids)}
        self.time = time
        self.applied = []

    def apply_control(self, idx, throttle, brake):
        self.applied.append((idx.tolist(), throttle.tolist(), brake.tolist()))


def _scene(sim, egos, throttle, brake):
    from types import SimpleNamespace

    decision = SimpleNamespace(throttle=np.array(throttle), brake=np.array(brake))
    return SimpleNamespace(sim=sim, drive=SimpleNamespace(egos=np.array(egos), decision=decision))


def test_the_perturbed_control_applies_a_share_of_the_experts_brake_on_the_segments_it_draws():
    from rlrn_data.config import PerturbConfig
    from rlrn_data.drivers import PerturbedControl, ego_rank

    sim = _Sim(["a", "ego.1", "ego.2"], 31.0)
    always = PerturbedControl(PerturbConfig(share=1.0, brake_scale=0.25), seed=7)
    always(_scene(sim, [1, 2], [0.0, 0.4], [0.8, 0.0]), True)
    assert sim.applied == [([11, 12], [0.0, 0.4], [0.2, 0.0])]  # egos at frame rows 1, 2: sim indices 11, 12
    assert always.steps == {"expert": 0, "perturbed": 2}
    half = PerturbedControl(PerturbConfig(share=0.5, segment=3.0), seed=7)
    draws = [half.perturbed_at(ego_rank("ego.1"), t) for t in np.arange(0.0, 300.0, 3.0)]
    assert 30 < sum(draws) < 70  # about half of the segments
    assert draws == [half.perturbed_at(ego_rank("ego.1"), t + 2.9) for t in np.arange(0.0, 300.0, 3.0)]  # per segment
    half.new_episode(8)
    assert draws != [half.perturbed_at(ego_rank("ego.1"), t) for t in np.arange(0.0, 300.0, 3.0)]


def test_no_perturbation_gives_no_control():
    from rlrn_data.config import get_preset
    from rlrn_data.drivers import PerturbedControl, perturbed_control

    cfg = get_preset("tiny")
    assert perturbed_control(None, cfg) is None
    job = type("Job", (), {"seed": 3, "split": "train"})()
    control = perturbed_control(job, cfg.with_overrides({"perturb.share": 0.2}))
    assert isinstance(control, PerturbedControl) and control.seed == 3
    assert perturbed_control(type("Job", (), {"seed": 1003, "split": "eval"})(), cfg.with_overrides({"perturb.share": 0.2})) is None
    assert perturbed_control(type("Job", (), {"seed": 1003, "split": "eval"})(),
                             cfg.with_overrides({"perturb.share": 0.2, "perturb.splits": ["train", "eval"]})) is not None


@pytest.mark.parametrize("override, message", [
    ({"perturb.share": 1.5}, r"perturb.share = 1.5 is out of range \(allowed: \[0, 1\]\)"),
    ({"perturb.brake_scale": 1.0}, r"perturb.brake_scale = 1.0 is out of range \(allowed: \[0, 1\): 1 would be"),
    ({"perturb.segment": 0}, r"perturb.segment = 0.0 is out of range \(allowed: \(0, 1e6\) s\)"),
    ({"perturb.share": 0.2, "perturb.splits": []}, r"perturb.splits = \[\] is out of range \(allowed: a list of split "
                                                   r"names, each once, at least one\)"),
    ({"perturb.share": 0.2, "perturb.splits": ["train", "train"]}, r"perturb.splits = \['train', 'train'\] is out"),
    ({"perturb.share": 0.2, "perturb.splits": ["test"]}, r"perturb.splits = \['test'\] is out of range \(allowed: names "
                                                           r"of this dataset's splits \['train', 'eval'\]\)"),
    ({"perturb.share": 0.2, "rollout.run": "/r", "rollout.checkpoint": "ab"},
     r"perturb.share = 0.2 is out of range \(allowed: 0 in a dataset of a policy's rollouts"),
    ({"rollout.sample_interval": 5.0}, r"rollout.sample_interval = 5.0 is out of range \(allowed: 0 in a dataset of "
                                       r"the expert's own states"),
    ({"rollout.run": "/r", "rollout.checkpoint": "ab", "rollout.sample_interval": -1.0},
     r"rollout.sample_interval = -1.0 is out of range \(allowed: 0 \(the dataset's\) or up to 600 s\)"),
    ({"rollout.run": "/r", "rollout.checkpoint": "ab", "rollout.sample_interval": 0.3},
     r"rollout.sample_interval = 0.3 is out of range \(allowed: a multiple of sampling.history_interval = 0.2"),
    ({"rollout.critical_interval": 1.0}, r"rollout.critical_interval = 1.0 is out of range \(allowed: 0 in a dataset "
                                         r"of the expert's own states"),
    ({"rollout.run": "/r", "rollout.checkpoint": "ab", "rollout.critical_interval": 601.0},
     r"rollout.critical_interval = 601.0 is out of range \(allowed: 0 \(the dataset's\) or up to 600 s\)"),
    ({"rollout.run": "/r", "rollout.checkpoint": "ab", "rollout.critical_interval": 0.5},
     r"rollout.critical_interval = 0.5 is out of range \(allowed: a multiple of sampling.history_interval = 0.2"),
    ({"rollout.run": "/r", "rollout.checkpoint": "ab", "rollout.critical_interval": 1.0},
     r"rollout.critical_interval = 1.0 is out of range \(allowed: shorter than the rollouts' regular interval of 1 s"),
    ({"rollout.run": "/r", "rollout.checkpoint": "ab", "rollout.sample_interval": 4.0, "rollout.critical_interval": 8.0},
     r"rollout.critical_interval = 8.0 is out of range \(allowed: shorter than the rollouts' regular interval of 4 s"),
])
def test_bad_perturbation_settings_name_the_range(override, message):
    from rlrn_data.config import get_preset
    from rlrn_data.errors import ConfigError

    with pytest.raises(ConfigError, match=message):
        get_preset("tiny").with_overrides(override)


def test_a_default_config_has_no_perturb_section_so_its_fingerprint_is_as_before():
    from rlrn_data.config import get_preset

    cfg = get_preset("default")
    assert cfg.with_overrides({"splits": [{"name": "eval", "seeds": [1001]}]}).perturb.share == 0  # no train split: fine
    assert "perturb" not in cfg.to_dict()
    assert cfg.with_overrides({"perturb.share": 0.25}).fingerprint() != cfg.fingerprint()


def test_a_rollout_at_the_datasets_sample_interval_keeps_the_fingerprint_it_had_before_the_setting():
    """rollout.sample_interval and rollout.critical_interval are left out of to_dict while they are 0, so the
    rounds built before they existed keep their fingerprints (and resume)."""
    from rlrn_data.config import get_preset

    cfg = get_preset("tiny").with_overrides({"rollout.run": "/r", "rollout.checkpoint": "ab", "rollout.round": 1})
    assert cfg.to_dict()["rollout"] == {"run": "/r", "checkpoint": "ab", "round": 1, "beta": 1.0, "segment": 4.0,
                                        "neighbours": 3}
    assert cfg.scene_interval == cfg.sampling.sample_interval
    assert cfg.critical_interval == cfg.sampling.critical_every * cfg.sampling.history_interval
    assert cfg.with_overrides({"rollout.sample_interval": 5.0}).fingerprint() != cfg.fingerprint()
    assert cfg.with_overrides({"rollout.critical_interval": 0.4}).fingerprint() != cfg.fingerprint()
    assert cfg.with_overrides({"perturb.brake_scale": 0.3}).fingerprint() == cfg.fingerprint()  # off: the same data


def test_a_perturbed_build_keeps_the_experts_labels_in_the_states_a_late_braker_drives_into(tiny_cfg, tiny_dataset,
                                                                                             tmp_path, replay_expert):
    """Every segment of the train split perturbed, no brake applied: the dataset validates, its rows' labels
    are the expert's own decision in the recorded state, the train job counts its perturbed steps and the
    eval job none (the eval split is the expert's own states, byte for byte), the card says what the noise
    was, and the same settings give the same bytes."""
    import hashlib

    from rlrn_data.build import build_dataset
    from rlrn_data.validate import validate_dataset

    cfg = tiny_cfg.with_overrides({"perturb.share": 1.0, "perturb.brake_scale": 0.0})
    digests = []
    for name in ("a", "b"):
        build_dataset(cfg, tmp_path / name, workers=1, progress=False, log=lambda m: None)
        digests.append(sorted(hashlib.sha256(f.read_bytes()).hexdigest() for f in (tmp_path / name).rglob("*.parquet")))
    assert digests[0] == digests[1]
    assert validate_dataset(tmp_path / "a")["rows"] > 0
    jobs = {j["split"]: j for j in json.loads((tmp_path / "a" / "manifest.json").read_text())["jobs"]}
    assert jobs["train"]["rollout"]["perturbed"] > 0 and jobs["train"]["rollout"]["expert"] == 0
    assert not jobs["eval"]["rollout"]
    shards = lambda root, split: sorted(hashlib.sha256(f.read_bytes()).hexdigest()  # noqa: E731
                                        for f in (root / "data" / split).rglob("*.parquet"))
    assert shards(tmp_path / "a", "eval") == shards(tiny_dataset, "eval")
    assert set(shards(tmp_path / "a", "train")).isdisjoint(shards(tiny_dataset, "train"))  # the noise was applied
    assert json.loads((tmp_path / "a" / "manifest.json").read_text())["config"]["perturb"]["share"] == 1.0
    assert "Noise in the expert's driving" in (tmp_path / "a" / "README.md").read_text()
    assert replay_expert(tmp_path / "a", cfg) >= 2


def test_a_perturbed_build_short_of_time_names_the_perturbation_not_a_policy(tiny_cfg, tmp_path):
    """Egos that never brake crash; a job that runs out of sim.max_sim_time says how to perturb less."""
    from dataclasses import replace

    from rlrn_data.build import build_dataset
    from rlrn_data.errors import ScenarioError

    train = replace(next(s for s in tiny_cfg.splits if s.name == "train"), samples_per_partition=300)
    cfg = replace(tiny_cfg.with_overrides({"perturb.share": 1.0, "perturb.brake_scale": 0.0, "sim.max_sim_time": 60.0}),
                  splits=(train,))
    with pytest.raises(ScenarioError, match=r"the perturbed expert drove \d+ of the \d+ egos into a collision.*perturb "
                                            r"less \(a lower perturb.share, a higher perturb.brake_scale\) or ask for "
                                            r"fewer samples \(splits.train.samples_per_partition\)"):
        build_dataset(cfg, tmp_path / "out", workers=1, progress=False, log=lambda m: None)
    assert not (tmp_path / "out" / "manifest.json").exists()


def test_the_ghost_in_the_path_is_the_one_the_expert_would_follow_were_it_real(tiny_cfg):
    """Two egos on a straight road (a path along +y in the ego frame). The corridor is the ego's width plus
    corridor_margin (0.8 m) to each side: a ghost 2.4 m to the side still touches it, one 3 m aside does not;
    nor one behind, nor one beyond the look-ahead. The nearest inside gives its kind/placement and bumper gap."""
    import math

    from rlrn_data.agents.observation import make_observation
    from rlrn_data.ghost_tracks import track_from_sample
    from rlrn_data.ghosts import phantom_history

    cfg = tiny_cfg
    spacing = cfg.sampling.route_spacing
    path = np.stack([np.zeros(40), spacing * np.arange(1, 41)], 1)
    obs = make_observation([20.0, 20.0], [[4.6, 1.9]] * 2, [30.0, 30.0], [path, path], np.zeros((2, 0, 5)),
                           np.zeros((2, 0, 2)), np.zeros((2, 0), bool), spacing, cfg.expert)
    pose = np.array([100.0, 50.0, 0.4])

    def at(x, y, kind="phantom", placement="ahead"):
        hist = phantom_history(np.array([x, y]), 0.0, 20.0, 0.0, 0.0, 8, 0.2, 2)
        return track_from_sample(hist, np.array([4.6, 1.9]), kind, placement, pose, 0.0, 2.0, 0.2)

    near, touching = at(0.3, 12.0), at(2.4, 9.0, "displaced", "lane")
    aside, behind, far = at(3.0, 6.0), at(0.0, -10.0), at(0.0, 300.0)
    got = ghosts_in_path(obs, [1, 0, 1], [[aside, near, far], [behind, aside], [near, touching]], [pose] * 3,
                         spacing, cfg.expert)
    touching.born = 3.5
    assert got[0] == ("phantom/ahead", pytest.approx(12.0 - 2.3 - 2.3, abs=1e-3), 0.0)
    assert got[1] == ("", math.inf, math.inf)
    assert got[2] == ("displaced/lane", pytest.approx(9.0 - 4.6, abs=1e-3), 0.0)
    assert ghosts_in_path(obs, [1], [[touching]], [pose], spacing, cfg.expert)[0][2] == 3.5  # its birth time
    assert ghosts_in_path(obs, [0, 1], [[], []], [pose] * 2, spacing, cfg.expert) == [("", math.inf, math.inf)] * 2


class _TracksFactory:
    """A rollout with ghost tracks (rollout.ghosts = "tracks"): the expert drives (beta 1, no crash), the
    policy is asked every history step and keeps the agent counts it was shown, and the control keeps the
    tracks it handed each recorded scene (``ghosts_of``)."""

    def __init__(self, ghosts: bool):
        self.ghosts, self.controls = ghosts, []

    def __call__(self, job, cfg):
        from rlrn_data.drivers import MixtureControl
        from rlrn_data.loop import LoopConfig

        seen: list[int] = []

        def policy(inputs):
            seen.extend(inputs["agent_mask"].sum(1).tolist())
            return np.zeros((len(inputs["route_command"]), 3), np.float32)

        class Recording(MixtureControl):
            handed: list = []

            def ghosts_of(self, vid, pose, h):
                got = super().ghosts_of(vid, pose, h)
                self.handed.append((vid, got))
                return got

        c = Recording(policy, 1.0, job.seed, 4.0, 3, LoopConfig().ghosts if self.ghosts else None)
        c.seen = seen
        self.controls.append(c)
        return c


def _tracks_rollout(tiny_cfg, ghosts: str):
    from dataclasses import replace

    cfg = _floor_it_rollout(tiny_cfg, 600.0)
    return replace(cfg, splits=(replace(cfg.splits[0], samples_per_partition=60),),
                   rollout=replace(cfg.rollout, beta=1.0, ghosts=ghosts))


def test_a_rollout_with_ghost_tracks_shows_them_to_the_policy_and_its_rows_hold_them(tiny_cfg, tmp_path):
    """rollout.ghosts = "tracks": the egos meet the loop's ghost tracks; the policy's rows have them (more
    agents than the N_v = 3 real neighbours and the ego); a recorded scene's first ghosts are the tracks
    its ego had in view, not fresh draws; the dataset validates and its manifest counts the births."""
    import pyarrow.parquet as pq

    from rlrn_data.build import build_dataset
    from rlrn_data.reader import open_dataset
    from rlrn_data.validate import validate_dataset

    factory = _TracksFactory(True)
    build_dataset(_tracks_rollout(tiny_cfg, "tracks"), tmp_path / "trk", workers=1, progress=False,
                  control_factory=factory)
    validate_dataset(tmp_path / "trk")
    (control,) = factory.controls
    assert max(control.seen) > 4  # a ghost was in the policy's row
    (job,) = json.loads((tmp_path / "trk" / "manifest.json").read_text())["jobs"]
    assert job["rollout"]["ghosts_born"] > 0
    card = (tmp_path / "trk" / "README.md").read_text()
    assert "the ego's ghost tracks in view" in card
    assert (f"every ego met persistent ghosts as the closed loop's (0.2 births per s, median life 2 s, at most 2 at "
            f"once; {job['rollout']['ghosts_born']:,} born)") in card
    handed = [(vid, g.hist[0].astype(np.float32)) for vid, g in control.handed if len(g.kind)]
    assert len(handed) >= 3
    rows = [r for f in (tmp_path / "trk").rglob("*.parquet")
            for r in pq.read_table(f, columns=["ego_id", "n_ghost", "agent_hist", "agent_is_ghost"]).to_pylist()]
    held = {}
    for r in rows:
        if r["n_ghost"]:
            hist = np.array(r["agent_hist"], np.float32).reshape(len(r["agent_is_ghost"]), -1, 5)
            for k in np.flatnonzero(r["agent_is_ghost"]):
                held.setdefault(r["ego_id"], []).append(hist[k])
    found = sum(any(np.array_equal(h, x) for x in held.get(vid, [])) for vid, h in handed)
    assert found >= 0.9 * len(handed), (found, len(handed))  # those of a dropped scene (a collision) may be missing
    build_dataset(_tracks_rollout(tiny_cfg, "tracks"), tmp_path / "again", workers=1, progress=False,
                  control_factory=_TracksFactory(True))
    assert open_dataset(tmp_path / "again").content_id == open_dataset(tmp_path / "trk").content_id  # same seed


def test_a_clean_rollout_shows_the_policy_no_ghost_and_keeps_its_fingerprint(tiny_cfg, tmp_path):
    """rollout.ghosts = "none" (the default): no ghost in the policy's rows, none born, and the setting is left
    out of to_dict, so a round built before it existed keeps its fingerprint."""
    from rlrn_data.build import build_dataset

    cfg = _tracks_rollout(tiny_cfg, "none")
    assert not {"ghosts", "ghost_rate", "ghost_life", "ghost_life_sigma", "ghost_max_alive"} & set(cfg.to_dict()["rollout"])
    held = _tracks_rollout(tiny_cfg, "tracks").to_dict()["rollout"]
    assert held["ghosts"] == "tracks" and (held["ghost_rate"], held["ghost_life"], held["ghost_life_sigma"],
                                           held["ghost_max_alive"]) == (0.2, 2.0, 0.5, 2)  # the tracks' settings
    assert _tracks_rollout(tiny_cfg, "tracks").fingerprint() != cfg.fingerprint()
    factory = _TracksFactory(False)
    build_dataset(cfg, tmp_path / "clean", workers=1, progress=False, control_factory=factory)
    (control,) = factory.controls
    assert control.seen and max(control.seen) <= 4
    (job,) = json.loads((tmp_path / "clean" / "manifest.json").read_text())["jobs"]
    assert "ghosts_born" not in job["rollout"]
    card = (tmp_path / "clean" / "README.md").read_text()
    assert "on clean rows of 3 real neighbours" in card and "Ghost tracks" not in card


@pytest.mark.parametrize("override, message", [
    ({"rollout.ghosts": "on"}, "rollout.ghosts = 'on' is out of range (allowed: none or tracks)"),
    ({"rollout.ghosts": "tracks"}, "rollout.ghosts = 'tracks' is out of range (allowed: \"none\" in a dataset of "
                                   "the expert's own states"),
    ({"rollout.ghost_rate": 0.0}, "rollout.ghost_rate = 0.0 is out of range (allowed: > 0 per s, finite)"),
    ({"rollout.ghost_life": float("nan")}, "rollout.ghost_life = nan must be a finite number"),
    ({"rollout.ghost_life": 0.0}, "rollout.ghost_life = 0.0 is out of range (allowed: > 0 s, finite)"),
    ({"rollout.ghost_life_sigma": 10}, "rollout.ghost_life_sigma = 10.0 is out of range (allowed: [0, 10))"),
    ({"rollout.ghost_max_alive": 0}, "rollout.ghost_max_alive = 0 is out of range (allowed: an integer >= 1)"),
])
def test_bad_rollout_ghosts_name_the_allowed_values(tiny_cfg, override, message):
    from rlrn_data.errors import ConfigError

    with pytest.raises(ConfigError, match=re.escape(message)):
        tiny_cfg.with_overrides(override)


def test_the_rollouts_ghost_tracks_default_to_the_loops():
    from rlrn_data.config import RolloutConfig
    from rlrn_data.ghost_tracks import GhostTrackConfig

    r, g = RolloutConfig(), GhostTrackConfig()
    assert (r.ghost_rate, r.ghost_life, r.ghost_life_sigma, r.ghost_max_alive) == (
        g.rate, g.lifetime_median, g.lifetime_sigma, g.max_alive)
