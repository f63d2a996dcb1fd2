"""rlrn-data merge: pooling builds of the same settings and disjoint seeds."""

from __future__ import annotations

import json
import re

import pytest

from rlrn_data import reader
from rlrn_data.cli import main


@pytest.fixture(scope="module")
def other_seeds(tmp_path_factory, tiny_cfg):
    from rlrn_data.build import build_dataset

    out = tmp_path_factory.mktemp("other") / "tiny-b"
    cfg = tiny_cfg.with_overrides({"splits.train.seeds": [2], "splits.eval.seeds": [1002]})
    build_dataset(cfg, out, workers=1, progress=False, log=lambda m: None)
    return out


def test_merge_pools_the_shards_and_the_seeds(tiny_dataset, other_seeds, tmp_path, capsys):
    out = tmp_path / "merged"
    assert main(["-q", "merge", str(out), str(tiny_dataset), str(other_seeds)]) == 0
    assert main(["validate", str(out)]) == 0
    m = json.loads((out / "manifest.json").read_text())
    a, b = (json.loads((d / "manifest.json").read_text()) for d in (tiny_dataset, other_seeds))
    assert m["seeds"] == {"train": [1, 2], "eval": [1001, 1002]}
    assert m["total_rows"] == a["total_rows"] + b["total_rows"]
    assert sorted(s["sha256"] for s in m["shards"]) == sorted(s["sha256"] for s in a["shards"] + b["shards"])
    assert [x["fingerprint"] for x in m["merged_from"]] == [a["fingerprint"], b["fingerprint"]]
    assert m["fingerprint"] not in (a["fingerprint"], b["fingerprint"])
    ds = reader.open_dataset(out)
    assert len(ds.load("train")) == len(reader.open_dataset(tiny_dataset).load("train")) * 2
    assert m["config"]["splits"][0]["samples_per_partition"] == 2 * a["config"]["splits"][0]["samples_per_partition"]


def test_a_perturbed_build_merges_with_the_experts_own_and_the_merge_names_who_drove(tiny_dataset, tiny_cfg, tmp_path):
    """Who drove (``perturb``, like ``rollout``) need not agree between inputs: the merged settings have no
    perturbation (its rows are not all perturbed), ``merged_from`` keeps each input's, and the card names the
    perturbed input."""
    from rlrn_data.build import build_dataset

    noisy = tmp_path / "noisy"
    cfg = tiny_cfg.with_overrides({"splits.train.seeds": [3], "splits.eval.seeds": [1003], "perturb.share": 0.5})
    build_dataset(cfg, noisy, workers=1, progress=False, log=lambda m: None)
    out = tmp_path / "merged"
    assert main(["-q", "merge", str(out), str(tiny_dataset), str(noisy)]) == 0
    m = json.loads((out / "manifest.json").read_text())
    assert "perturb" not in m["config"]
    assert "perturb" not in m["merged_from"][0] and m["merged_from"][1]["perturb"]["share"] == 0.5
    assert re.search(r"Noise in the expert's driving\*\* \(DART\) in 1 of the 2 merged inputs: `[^`]*noisy` \(share 0.5",
                     (out / "README.md").read_text())


def match_line(capsys, match) -> bool:
    err = capsys.readouterr().err.strip()
    return len(err.splitlines()) == 1 and re.search(match, err) is not None


@pytest.mark.parametrize("case, code, match", [
    ("same-seeds", 3, r"seed 1 of split 'train' is in both .* merge datasets of disjoint seeds"),
    ("other-settings", 3, r"were built with other settings: sampling.obs_range \(40.0 against 35.0\)"),
    ("one", 2, r"merge needs at least two datasets"),
    ("blank-out", 2, r"merge OUT '': name a folder"),
    ("not-empty", 3, r"OUT .* is not empty; a merge writes a new dataset"),
    ("damaged", 3, r"does not match its manifest"),
])
def test_what_cannot_be_merged_is_one_line_and_leaves_nothing(tiny_dataset, tiny_copy, other_seeds, tmp_path, capsys,
                                                               case, code, match):
    out = tmp_path / "merged"
    inputs = [str(tiny_dataset), str(other_seeds)]
    if case == "same-seeds":
        inputs = [str(tiny_dataset), str(tiny_copy)]
    elif case == "other-settings":
        path = tiny_copy / "manifest.json"
        m = json.loads(path.read_text())
        m["config"]["sampling"]["obs_range"] = 35.0
        from rlrn_data.config import DatasetConfig
        m["fingerprint"] = DatasetConfig.from_dict(m["config"]).fingerprint(m["content_version"])  # as if built so
        path.write_text(json.dumps(m))
        inputs = [str(other_seeds), str(tiny_copy)]
    elif case == "one":
        inputs = [str(tiny_dataset)]
    elif case == "blank-out":
        out = tmp_path / "unused"
        assert main(["-q", "merge", "", *inputs]) == code
        assert match_line(capsys, match) and not out.exists()
        return
    elif case == "not-empty":
        out.mkdir()
        (out / "notes.txt").write_text("mine")
    elif case == "damaged":
        shard = sorted((tiny_copy / "data").rglob("*.parquet"))[-1]
        blob = bytearray(shard.read_bytes())
        blob[len(blob) // 2] ^= 0xFF
        shard.write_bytes(bytes(blob))
        inputs = [str(other_seeds), str(tiny_copy)]
    assert main(["-q", "merge", str(out), *inputs]) == code
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and re.search(match, err), err
    if case == "not-empty":
        assert [p.name for p in out.iterdir()] == ["notes.txt"]
    else:
        assert not out.exists()


def _killed_merge(tiny_dataset, other_seeds, tmp_path):
    """A finished merge (``clean``) and a copy of it that holds the merge's state, as a killed merge leaves
    it; (clean, copy, fingerprint)."""
    import shutil

    clean = tmp_path / "clean"
    assert main(["-q", "merge", str(clean), str(tiny_dataset), str(other_seeds)]) == 0
    out = tmp_path / "merged"
    shutil.copytree(clean, out)
    fp = json.loads((clean / "manifest.json").read_text())["fingerprint"]
    (out / ".rlrn").mkdir(exist_ok=True)
    (out / ".rlrn" / "merge.json").write_text(json.dumps({"fingerprint": fp}))
    return clean, out, fp


def test_a_killed_merge_is_started_over_by_the_same_command(tiny_dataset, other_seeds, tmp_path, capsys):
    # as a merge SIGKILLed mid-copy leaves it: its state, some shards, a half copy, no card or manifest
    clean, out, fp = _killed_merge(tiny_dataset, other_seeds, tmp_path)
    (out / "manifest.json").unlink()
    (out / "README.md").unlink()
    shard = next(out.glob("data/train/*/*.parquet"))
    shard.write_bytes(shard.read_bytes()[:100])
    assert main(["merge", str(out), str(tiny_dataset), str(other_seeds)]) == 0
    assert "holds an interrupted merge of these datasets; starting it over" in capsys.readouterr().err
    assert main(["validate", str(out)]) == 0
    assert json.loads((out / "manifest.json").read_text()) == json.loads((clean / "manifest.json").read_text())
    assert not (out / ".rlrn" / "merge.json").exists()
    # an interrupted merge of other datasets is refused, and left alone
    (out / "manifest.json").unlink()
    (out / ".rlrn" / "merge.json").write_text(json.dumps({"fingerprint": "0123456789abcdef"}))
    assert main(["merge", str(out), str(tiny_dataset), str(other_seeds)]) == 3
    err = capsys.readouterr().err.strip()
    assert re.search(r"holds an interrupted merge of other datasets \(fingerprint 0123456789abcdef, this merge "
                     rf"{fp}\); remove it or choose another OUT$", err), err
    assert shard.is_file()


def test_a_merge_killed_after_its_manifest_is_started_over(tiny_dataset, other_seeds, tmp_path, capsys):
    """Killed between its manifest and the removal of its state, a merge could not be rerun ("not empty")."""
    clean, out, _ = _killed_merge(tiny_dataset, other_seeds, tmp_path)
    capsys.readouterr()
    assert main(["merge", str(out), str(tiny_dataset), str(other_seeds)]) == 0
    assert "starting it over" in capsys.readouterr().err
    assert json.loads((out / "manifest.json").read_text()) == json.loads((clean / "manifest.json").read_text())
    assert not (out / ".rlrn" / "merge.json").exists()


def test_a_merges_card_names_the_rounds_with_ghost_tracks():
    from rlrn_data.card import _merged_rollout_lines

    rounds = [{"root": "r1", "rollout": {"round": 1, "beta": 0.5}},
              {"root": "r2", "rollout": {"round": 2, "beta": 0.25, "ghosts": "tracks"}}, {"root": "d0"}]
    (line,) = _merged_rollout_lines({"merged_from": rounds})
    assert "in 2 of the 3 merged inputs" in line
    assert "`r1` (round 1, beta 0.5)" in line and "`r2` (round 2, beta 0.25, ghost tracks)" in line
