"""rlrn_data/manifest.py: a manifest handed over with a dataset is checked field by field before any reader
trusts it; each damage is one line naming the field (no traceback, no partial result)."""

from __future__ import annotations

import json

import pytest

from rlrn_data import reader
from rlrn_data.cli import main
from rlrn_data.errors import DatasetError


def _set(*path_value):
    *path, value = path_value

    def edit(m):
        o = m
        for k in path[:-1]:
            o = o[k]
        o[path[-1]] = value
    return edit


CASES = [  # (edit of the manifest, what the one-line error says)
    (_set("shards", 0, "path", "data/eval/n_normal1_n_ghost0/a\u0000b.parquet"), "is not a shard path of its entry"),
    (_set("shards", 0, "path", "data/train/n_normal3_n_ghost0/eval-s001001-000.parquet"),
     "is not a shard path of its entry"),
    (_set("shards", 0, "path", "data/eval/n_normal1_n_ghost0/nojob-000.parquet"), "belongs to no job"),
    (_set("shards", 0, "rows", -1), "shards[0].rows = -1 must be >= 0"),
    (_set("jobs", "x"), "'jobs' must be a list, got str"),
    (_set("jobs", [1, 2]), "jobs[0] must be an object, got int"),
    (_set("jobs", 0, "job", 3), "jobs[0].job = 3 must be a job name"),
    (_set("jobs", 0, "steps", "x"), "jobs[0].steps = 'x' must be a number"),
    (_set("jobs", 0, "events", {"brake": -1}), "jobs[0].events"),
    (_set("jobs", 0, "seed", 99), "are not a split and seed of the config"),
    (_set("jobs", 0, "collisions", 1), "collisions = 0, its jobs sum to 1"),
    (lambda m: m["jobs"].append(dict(m["jobs"][0])), "listed twice"),
    (_set("seeds", "x"), "seeds = 'x' are not the seeds of its config"),
    (_set("rows", [1]), "disagrees with the rows of its shards"),
    (_set("total_rows", "x"), "total_rows = 'x', its shards hold"),
    (_set("format", "hf"), "format = 'hf'"),
    (_set("schema_version", "2"), "schema_version = '2' must be an int"),
    (_set("scenario", "x"), "'scenario' must be an object, got str"),
    (_set("interaction", []), "'interaction' must be an object, got list"),
    (_set("unrealised_share", 2), "unrealised_share = 2 must be a share in [0, 1]"),
    (lambda m: m.pop("jobs"), "the manifest has no 'jobs'"),
]


@pytest.mark.parametrize("edit, message", CASES)
def test_a_damaged_manifest_is_refused_naming_the_field(tiny_copy, capsys, edit, message):
    path = tiny_copy / "manifest.json"
    m = json.loads(path.read_text())
    edit(m)
    path.write_text(json.dumps(m))
    with pytest.raises(DatasetError, match="manifest.json: ") as e:
        reader.open_dataset(tiny_copy)
    assert message in str(e.value)
    for command in ("validate", "info"):
        assert main([command, str(tiny_copy)]) == 3
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and message in err


def test_merge_refuses_a_shard_of_no_job_instead_of_dropping_it(tiny_dataset, tiny_copy, tmp_path, capsys):
    """Before, merge grouped shards by job and silently left out a shard whose name named no job."""
    path = tiny_copy / "manifest.json"
    m = json.loads(path.read_text())
    m["shards"][0]["path"] = m["shards"][0]["path"].replace("eval-s001001", "eval-s001009")
    path.write_text(json.dumps(m))
    other = tmp_path / "other"
    assert main(["-q", "build", "--preset", "tiny", "--out", str(other), "--workers", "1",
                 "--set", "splits.train.seeds=[2]", "--set", "splits.eval.seeds=[1002]"]) == 0
    capsys.readouterr()
    assert main(["-q", "merge", str(tmp_path / "m"), str(tiny_copy), str(other)]) == 3
    assert "belongs to no job" in capsys.readouterr().err
    assert not (tmp_path / "m").exists()


def test_the_manifest_of_a_build_passes(tiny_dataset):
    ds = reader.open_dataset(tiny_dataset)
    assert ds.shards == json.loads((tiny_dataset / "manifest.json").read_text())["shards"]
