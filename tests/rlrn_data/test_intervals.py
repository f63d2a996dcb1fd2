"""How often a dataset took its scenes, and the time each row stands for (rlrn_data/intervals.py)."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from rlrn_data.agents.expert import CRUISE, EMERGENCY, FOLLOW
from rlrn_data.errors import DatasetError
from rlrn_data.intervals import SceneIntervals, is_critical, of_config, recorded, time_weights
from rlrn_data.reader import open_dataset


def test_a_critical_state_is_a_hard_brake_or_an_emergency():
    got = is_critical(np.array([0.0, 0.49, 0.5, 0.9, 0.1]), np.array([CRUISE, FOLLOW, FOLLOW, CRUISE, EMERGENCY]))
    assert got.tolist() == [False, False, True, True, True]


def test_the_collector_samples_the_critical_states_by_the_same_rule():
    from types import SimpleNamespace

    from rlrn_data.collector import critical

    brake, mode = np.array([0.2, 0.6, 0.0]), np.array([FOLLOW, FOLLOW, EMERGENCY])
    assert critical(SimpleNamespace(brake=brake, mode=mode)).tolist() == is_critical(brake, mode).tolist() == [False, True, True]


def test_a_builds_intervals_come_from_its_config(tiny_cfg):
    iv = of_config(tiny_cfg, "here")
    assert (iv.regular, iv.critical) == (tiny_cfg.scene_interval, tiny_cfg.critical_interval) == (1.0, 0.2)
    assert iv.seeds == (1, 1001)
    assert of_config(tiny_cfg.with_overrides({"sampling.critical_every": 0}), "x").critical == 1.0  # none: as regular
    assert of_config(tiny_cfg.with_overrides({"sampling.critical_every": 10}), "x").critical == 1.0  # 2 s: no denser


def test_each_row_weighs_the_time_it_stands_for_with_a_mean_of_one_per_input():
    ivs = [SceneIntervals("d0", (1, 2), 1.0, 0.2), SceneIntervals("round", (7,), 5.0, 0.2)]
    seeds = np.array([1, 1, 2, 7, 7, 7, 7])
    brake = np.array([0.0, 0.8, 0.0, 0.0, 0.0, 0.0, 0.9])
    mode = np.full(7, FOLLOW)
    w = time_weights(seeds, brake, mode, ivs)
    assert w[:3].mean() == pytest.approx(1.0) and w[3:].mean() == pytest.approx(1.0)
    assert w[0] / w[1] == pytest.approx(5.0) and w[3] / w[6] == pytest.approx(25.0)
    assert w[0] == w[2]
    flat = time_weights(seeds, brake, mode, [SceneIntervals("d", (1, 2, 7), 1.0, 1.0)])  # no critical sampling
    assert flat.tolist() == [1.0] * 7


def test_a_row_of_no_recorded_run_is_refused_by_its_seed():
    with pytest.raises(DatasetError, match=r"^data: rows of seed 9 belong to no recorded scene intervals"):
        time_weights(np.array([1, 9]), np.zeros(2), np.zeros(2), [SceneIntervals("d", (1,), 1.0, 0.2)], "data")


@pytest.mark.parametrize("entries, match", [
    ([], r"scene_intervals must be a non-empty list"),
    ({"a": 1}, r"scene_intervals must be a non-empty list"),
    ([{"source": "a", "seeds": [1], "regular": 1.0}], r"scene_intervals entry .* is not valid \('critical'\)"),
    ([{"source": "a", "seeds": [1], "regular": 1.0, "critical": 2.0}],
     r"scene_intervals entry of a: critical = 2 s, regular = 1 s; allowed: 0 < critical <= regular"),
])
def test_a_damaged_record_is_one_line_naming_it(entries, match):
    with pytest.raises(DatasetError, match=match):
        recorded({"scene_intervals": entries}, "m.json")
    assert recorded({}, "m.json") is None


def test_a_dataset_reads_its_intervals_and_a_merge_of_before_them_through_its_inputs(tiny_dataset, tmp_path):
    from rlrn_data.build import build_dataset
    from rlrn_data.merge import merge_datasets

    base = open_dataset(tiny_dataset)
    assert base.scene_intervals() == [of_config(base.config, str(tiny_dataset))]
    other = tmp_path / "b"
    cfg = base.config.with_overrides({"splits.train.seeds": [2], "splits.eval.seeds": [1002]})
    build_dataset(cfg, other, workers=1, progress=False, log=lambda m: None)
    out = tmp_path / "merged"
    merge_datasets(out, [tiny_dataset, other], log=lambda m: None)
    merged = open_dataset(out)
    got = merged.scene_intervals()
    assert [(iv.seeds, iv.regular, iv.critical) for iv in got] == [((1, 1001), 1.0, 0.2), ((2, 1002), 1.0, 0.2)]
    assert json.loads((out / "manifest.json").read_text())["scene_intervals"] == [iv.to_dict() for iv in got]
    # a merge made before scene_intervals were recorded: read through its inputs, while they are there
    m = json.loads((out / "manifest.json").read_text())
    del m["scene_intervals"]
    (out / "manifest.json").write_text(json.dumps(m))
    assert open_dataset(out).scene_intervals() == got
    shutil.rmtree(other)
    with pytest.raises(DatasetError, match=r"does not record its inputs' scene intervals .* its input .*b cannot be "
                                           r"read .*; merge its inputs again with `rlrn-data merge`"):
        open_dataset(out).scene_intervals()
