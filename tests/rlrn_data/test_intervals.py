"""How often a dataset took its scenes, and the time each row stands for (rlrn_data/intervals.py)."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from rlrn_data.agents.expert import CRUISE, EMERGENCY, FOLLOW
from rlrn_data.errors import DatasetError
from rlrn_data.intervals import IntervalsUnknown, SceneIntervals, is_critical, of_config, recorded, time_weights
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
    assert of_config(tiny_cfg.with_overrides({"sampling.critical_every": 10}), "x").critical_seconds() == 1.0  # 2 s


@pytest.mark.parametrize("critical, regular, seconds", [
    (0.2, 1.0, 0.2), (0.2, 5.0, 0.2), (1.0, 1.0, 1.0), (2.0, 1.0, 1.0),  # one grid holds the other
    (0.6, 1.0, 3.0 / 7.0),  # scenes at 0, 0.6, 1, 1.2, 1.8, 2, 2.4, 3: 7 in 3 s
    (2.0, 5.0, 10.0 / 6.0),  # at 0, 2, 4, 5, 6, 8: 6 in 10 s
])
def test_a_critical_row_stands_for_the_time_between_the_scenes_of_both_grids(critical, regular, seconds):
    assert SceneIntervals("d", (1,), regular, critical).critical_seconds() == pytest.approx(seconds)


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
    fit = np.array([True, False, True, True, True, False, True])  # the mean of 1 over the rows trained on
    w = time_weights(seeds, brake, mode, ivs, norm=fit)
    assert w[[0, 2]].mean() == pytest.approx(1.0) and w[[3, 4, 6]].mean() == pytest.approx(1.0)
    assert w[0] / w[1] == pytest.approx(5.0) and w[5] == w[3]


def test_a_row_of_no_recorded_run_is_refused_by_its_seed():
    with pytest.raises(DatasetError, match=r"^data: rows of seed 9 belong to no recorded scene intervals"):
        time_weights(np.array([1, 9]), np.zeros(2), np.zeros(2), [SceneIntervals("d", (1,), 1.0, 0.2)], "data")


GOOD = {"source": "a", "seeds": [1, 1001], "regular": 1.0, "critical": 0.2}


@pytest.mark.parametrize("entries, match", [
    ([], r"scene_intervals must be a non-empty list"),
    ({"a": 1}, r"scene_intervals must be a non-empty list"),
    ([{**GOOD, "critical": None}], r"scene_intervals critical of a = None is out of range \(allowed: a number of "
                                    r"seconds, 0.001 to 1e6\)"),
    ([{k: v for k, v in GOOD.items() if k != "critical"}], r"scene_intervals entry .* is not valid \(it needs exactly "
                                                           r"the keys source, seeds, regular, critical\)"),
    ([{**GOOD, "regular": "1.0"}], r"scene_intervals regular of a = '1.0' is out of range"),
    ([{**GOOD, "regular": True}], r"scene_intervals regular of a = True is out of range"),
    ([{**GOOD, "regular": float("inf")}], r"scene_intervals regular of a = inf is out of range"),
    ([{**GOOD, "critical": -0.2}], r"scene_intervals critical of a = -0.2 is out of range"),
    ([{**GOOD, "seeds": "11001"}], r"scene_intervals seeds of a = 11001 is not valid \(a non-empty list of seeds"),
    ([{**GOOD, "seeds": [1, 2.7]}], r"scene_intervals seeds of a = \[1, 2.7\] is not valid"),
    ([{**GOOD, "seeds": [True, 1001]}], r"scene_intervals seeds of a = \[True, 1001\] is not valid"),
    ([{**GOOD, "seeds": [-1, 1, 1001]}], r"scene_intervals seeds of a = \[-1, 1, 1001\] is not valid"),
    ([{**GOOD, "seeds": [1, 10**30]}], r"scene_intervals seeds of a = \[1, 10+\] is not valid"),
    ([{**GOOD, "source": 3}], r"scene_intervals source = 3 is not valid"),
    ([GOOD, {**GOOD, "source": "b", "seeds": [1]}], r"scene_intervals hold seed 1 twice \(a and b\)"),
    ([{**GOOD, "seeds": [1]}], r"scene_intervals hold no entry for the jobs of seed 1001"),
])
def test_a_damaged_record_is_one_line_naming_it(entries, match):
    manifest = {"scene_intervals": entries, "jobs": [{"job": "train-s000001", "seed": 1}, {"job": "eval-s001001",
                                                                                          "seed": 1001}]}
    with pytest.raises(DatasetError, match=r"^m.json: " + match + r".*; run `rlrn-data validate`, or merge the inputs "
                                                                  r"again with `rlrn-data merge`$"):
        recorded(manifest, "m.json")
    assert recorded({}, "m.json") is None
    assert recorded({**manifest, "scene_intervals": [GOOD]}, "m.json") == [SceneIntervals("a", (1, 1001), 1.0, 0.2)]


def test_validate_refuses_a_damaged_record_and_fit_says_the_same(tiny_dataset, other_build, tmp_path, capsys):
    from rlrn_data.cli import main
    from rlrn_data.merge import merge_datasets

    out = tmp_path / "merged"
    merge_datasets(out, [tiny_dataset, other_build], log=lambda m: None)
    assert main(["-q", "validate", str(out)]) == 0
    m = json.loads((out / "manifest.json").read_text())
    m["scene_intervals"][1]["seeds"] = [2]  # the eval job 1002 in no entry
    (out / "manifest.json").write_text(json.dumps(m))
    capsys.readouterr()
    assert main(["-q", "validate", str(out)]) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "scene_intervals hold no entry for the jobs of seed 1002" in err[0]


@pytest.fixture(scope="module")
def other_build(tmp_path_factory, tiny_cfg):
    from rlrn_data.build import build_dataset

    out = tmp_path_factory.mktemp("other") / "b"
    build_dataset(tiny_cfg.with_overrides({"splits.train.seeds": [2], "splits.eval.seeds": [1002]}), out, workers=1,
                  progress=False, log=lambda m: None)
    return out


def test_a_dataset_reads_its_intervals_and_a_merge_of_before_them_through_its_inputs(tiny_dataset, other_build,
                                                                                      tmp_path):
    from rlrn_data.merge import merge_datasets

    base = open_dataset(tiny_dataset)
    assert base.scene_intervals() == [of_config(base.config, str(tiny_dataset))]
    other = tmp_path / "b"
    shutil.copytree(other_build, other)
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
    again = tmp_path / "again"  # a merge of that merge records its inputs' intervals, flattened
    third = tmp_path / "c"
    from rlrn_data.build import build_dataset

    build_dataset(base.config.with_overrides({"splits.train.seeds": [3], "splits.eval.seeds": [1003]}), third / "c",
                  workers=1, progress=False, log=lambda m: None)
    merge_datasets(again, [out, third / "c"], log=lambda m: None)
    assert [iv.seeds for iv in open_dataset(again).scene_intervals()] == [(1, 1001), (2, 1002), (3, 1003)]
    shutil.rmtree(other)
    with pytest.raises(IntervalsUnknown, match=r"does not record its inputs' scene intervals .* its input .*b cannot "
                                               r"be read .*; merge its inputs again with `rlrn-data merge`"):
        open_dataset(out).scene_intervals()
    # only train.row_weight=time needs them: a merge of it goes on, records none, and says so
    logs: list[str] = []
    merge_datasets(tmp_path / "later", [out, third / "c"], log=logs.append)
    assert "scene_intervals" not in json.loads((tmp_path / "later" / "manifest.json").read_text())
    assert any("records no scene intervals, so train.row_weight=time cannot weigh its rows" in x for x in logs)
    with pytest.raises(IntervalsUnknown, match=r"merged: this merge does not record its inputs' scene intervals .* "
                                               r"its input .*b cannot be read"):  # the merge whose input is gone
        open_dataset(tmp_path / "later").scene_intervals()
