"""rlrn_model/predict.py: the predictions table and refusals of checkpoints that do not fit."""

from __future__ import annotations

import json

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from rlrn_common.files import WriteError
from rlrn_model.errors import CheckpointError, ConfigError
from rlrn_model.predict import PREDICTION_SCHEMA, predict
from rlrn_model.synthetic import SyntheticDataset
from rlrn_model.train import fit


@pytest.fixture(scope="module")
def trained(synthetic_dataset, tmp_path_factory):
    root = tmp_path_factory.mktemp("predict")
    runs = {}
    for name in ("rlrn-t", "cil-net"):
        rec = fit(name, synthetic_dataset, "tiny", out=root / "runs", cache=root / "cache", device="cpu")
        runs[name] = rec["run_dir"]
    return runs


def test_predictions_have_one_row_per_sample(trained, synthetic_dataset, tmp_path):
    out = tmp_path / "preds.parquet"
    summary = predict(trained["rlrn-t"], synthetic_dataset, "eval", out, device="cpu")
    table = pq.read_table(out)
    assert table.schema.names == PREDICTION_SCHEMA.names
    assert table.num_rows == summary["rows"] == synthetic_dataset.count("eval")
    df = table.to_pydict()
    assert len(set(df["sample_id"])) == table.num_rows
    assert all(-1 <= s <= 1 for s in df["pred_steer"]) and all(0 <= t <= 1 for t in df["pred_throttle"])
    for n_n, n_g, scores, labels in zip(df["n_normal"], df["n_ghost"], df["ghost_score"], df["agent_is_ghost"]):
        assert len(scores) == len(labels) == 1 + n_n + n_g and sum(labels) == n_g
    assert table.schema.metadata[b"rlrn.model_name"] == b"rlrn-t"
    clean = [i for i, g in enumerate(df["n_ghost"]) if g == 0]  # the fooled expert is the expert without ghosts
    assert clean and all(df[f"fooled_{a}"][i] == df[a][i] for i in clean for a in ("steer", "throttle", "brake"))


def test_models_without_confidence_write_null_scores(trained, synthetic_dataset, tmp_path):
    predict(trained["cil-net"], synthetic_dataset, "eval", tmp_path / "p.parquet", device="cpu")
    assert all(s is None for s in pq.read_table(tmp_path / "p.parquet").column("ghost_score").to_pylist())


def test_bev_size_mismatch_is_refused(trained, tmp_path):
    other = SyntheticDataset(samples_per_partition=4, bev_size=64)
    with pytest.raises(CheckpointError, match="built for bev_height = 32 but the dataset has 64"):
        predict(trained["rlrn-t"], other, "eval", tmp_path / "p.parquet", device="cpu")


def test_checkpoint_of_another_model_is_refused(trained, synthetic_dataset, tmp_path):
    import shutil
    run = tmp_path / "run"
    shutil.copytree(trained["cil-net"], run)
    meta = json.loads((run / "best.json").read_text())
    meta["model_name"] = "rlrn-t"
    (run / "best.json").write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match="checkpoint does not fit model 'rlrn-t'"):
        predict(run, synthetic_dataset, "eval", tmp_path / "p.parquet", device="cpu")
    meta["model_name"] = "rlrn-zzz"
    (run / "best.json").write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match="model_name is not one this rlrn builds .*unknown model 'rlrn-zzz'"):
        predict(run, synthetic_dataset, "eval", tmp_path / "p.parquet", device="cpu")
    with pytest.raises(CheckpointError, match="no such run folder"):
        predict(tmp_path / "nothing", synthetic_dataset, "eval", tmp_path / "p.parquet")


def test_mean_abs_error_is_reported(trained, synthetic_dataset, tmp_path):
    s = predict(trained["rlrn-t"], synthetic_dataset, "eval", tmp_path / "p.parquet", device="cpu")
    assert np.isfinite(s["mean_abs_error"])


def test_out_must_be_a_parquet_file_outside_datasets(trained, synthetic_dataset, tmp_path, tiny_copy):
    """`predict --out data/x/manifest.json` once destroyed the dataset: each wrong --out is refused untouched."""
    manifest = tiny_copy / "manifest.json"
    before = manifest.read_bytes()
    with pytest.raises(ConfigError, match="predictions are written to a .parquet file"):
        predict(trained["cil-net"], synthetic_dataset, "eval", manifest, device="cpu")
    with pytest.raises(WriteError, match=f"lies inside the dataset folder {tiny_copy}"):
        predict(trained["cil-net"], synthetic_dataset, "eval", tiny_copy / "data" / "eval" / "p.parquet", device="cpu")
    shard = next(tiny_copy.glob("data/eval/*/*.parquet"))
    shard_bytes = shard.read_bytes()
    with pytest.raises(WriteError, match="lies inside the dataset folder"):
        predict(trained["cil-net"], synthetic_dataset, "eval", shard, device="cpu", force=True)
    assert manifest.read_bytes() == before and shard.read_bytes() == shard_bytes
    with pytest.raises(WriteError, match=f"predict --out {tmp_path} is a folder"):
        predict(trained["cil-net"], synthetic_dataset, "eval", tmp_path, device="cpu")


def test_out_replaces_only_earlier_predictions_unless_forced(trained, synthetic_dataset, tmp_path):
    mine = tmp_path / "mine.parquet"
    pq.write_table(pa.table({"x": [1, 2]}), mine)
    before = mine.read_bytes()
    with pytest.raises(WriteError, match="exists and is not an earlier predictions file; pass --force"):
        predict(trained["cil-net"], synthetic_dataset, "eval", mine, device="cpu")
    assert mine.read_bytes() == before
    predict(trained["cil-net"], synthetic_dataset, "eval", mine, device="cpu", force=True)
    assert pq.read_schema(mine).metadata[b"rlrn.model_name"] == b"cil-net"
    predict(trained["rlrn-t"], synthetic_dataset, "eval", mine, device="cpu")  # an earlier predictions file
    assert pq.read_schema(mine).metadata[b"rlrn.model_name"] == b"rlrn-t"


def test_disk_full_while_writing_predictions(trained, synthetic_dataset, tmp_path, disk_full_at):
    disk_full_at("p.parquet")
    with pytest.raises(WriteError, match="disk full while writing .*p.parquet"):
        predict(trained["cil-net"], synthetic_dataset, "eval", tmp_path / "p.parquet", device="cpu")
    assert list(tmp_path.iterdir()) == []


class _OtherSettings:
    """The tiny dataset as if it had been built with another BEV resolution (same shapes)."""

    def __init__(self, ds, **raster):
        from dataclasses import replace

        self._ds = ds
        self.config = replace(ds.config, raster=replace(ds.config.raster, **raster))

    def __getattr__(self, name):
        return getattr(self._ds, name)


def test_a_run_predicts_only_on_the_inputs_it_was_trained_on(tiny_run, tiny_dataset, tmp_path):
    from rlrn_data.reader import open_dataset
    from rlrn_model.runs import INPUT_SETTINGS

    record = json.loads((tiny_run / "run.json").read_text())
    assert set(record["dataset"]["inputs"]) == {p for p, _ in INPUT_SETTINGS}
    ds = open_dataset(tiny_dataset)
    assert predict(tiny_run, ds, out=tmp_path / "p.parquet", device="cpu")["rows"] > 0
    mpp = ds.config.raster.meters_per_pixel
    other = _OtherSettings(ds, meters_per_pixel=mpp * 2)
    with pytest.raises(CheckpointError, match=rf"trained with raster.meters_per_pixel = {mpp!r} \(BEV resolution "
                                          rf"\[m/px\]\) but .* has {mpp * 2!r}; predict with it on the settings"):
        predict(tiny_run, other, out=tmp_path / "q.parquet", device="cpu")
    assert not (tmp_path / "q.parquet").exists()


def test_a_run_of_before_is_checked_against_its_training_dataset(tiny_run, tiny_dataset, tmp_path):
    import shutil

    from rlrn_data.reader import open_dataset
    from rlrn_model.runs import check_inputs

    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    record = json.loads((run / "run.json").read_text())
    del record["dataset"]["inputs"]
    ds = open_dataset(tiny_dataset)
    check_inputs(run, record, ds.config, "x", "predict with it")
    with pytest.raises(CheckpointError, match=r"raster.vehicles = 'agents' .* but x has 'all'"):
        check_inputs(run, record, _OtherSettings(ds, vehicles="all").config, "x", "predict with it")
    record["dataset"]["root"] = str(tmp_path / "gone")  # nothing to check against: allowed, as before
    check_inputs(run, record, _OtherSettings(ds, vehicles="all").config, "x", "predict with it")
