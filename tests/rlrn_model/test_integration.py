"""The trainer on the real tiny dataset (``tiny_dataset`` is provided by tests/conftest.py)."""

from __future__ import annotations

import pytest
import torch

from rlrn_data import reader
from rlrn_model.config import PRESETS, for_dataset
from rlrn_model.models import MODELS, get_model
from rlrn_model.predict import predict
from rlrn_model.train import fit, imitation_loss


@pytest.fixture(scope="module")
def tiny(tiny_dataset):
    """The dataset object of the tiny dataset folder."""
    return reader.open_dataset(tiny_dataset)


@pytest.fixture(scope="module")
def real_batch(tiny):
    return next(tiny.load("train").batches(batch_size=8, shuffle=True, seed=0))


def test_reader_batches_follow_the_contract(real_batch, check_contract):
    check_contract(real_batch)


@pytest.mark.parametrize("name", list(MODELS))
def test_every_model_trains_one_step_on_the_tiny_dataset(name, tiny, real_batch):
    torch.manual_seed(0)
    model = get_model(name, for_dataset(PRESETS["tiny"].model, tiny.info))
    for part in model.frozen_in_imitation():
        part.requires_grad_(False)
    opt = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=1e-3)
    loss = imitation_loss(model(real_batch)["action"], real_batch["action"])
    opt.zero_grad()
    loss.backward()
    opt.step()
    assert torch.isfinite(loss)


def test_fit_and_predict_rlrn_t(tiny, tmp_path):
    rec = fit("rlrn-t", tiny, "tiny", out=tmp_path / "runs", cache=tmp_path / "cache", device="cpu")
    assert rec["status"] == "finished"
    summary = predict(rec["run_dir"], tiny, "eval", tmp_path / "preds.parquet", device="cpu")
    assert summary["rows"] == tiny.count("eval")
    assert summary["partitions"] == [(1, 0), (1, 1), (1, 2), (3, 0), (3, 1), (3, 2)]


def test_fit_and_predict_read_a_dataset_on_s3(tiny, tiny_dataset, s3, tmp_path):
    import json
    import pathlib

    import pyarrow.parquet as pq

    from rlrn_data import storage

    uri = s3("tiny")
    for p in sorted(tiny_dataset.rglob("*")):
        if p.is_file():
            storage.copy_file(p, storage.location(uri) / p.relative_to(tiny_dataset).as_posix())
    remote = reader.open_dataset(uri)
    rec = fit("baseline", remote, "tiny", out=tmp_path / "runs", cache=tmp_path / "cache", device="cpu", seed=0)
    local = fit("baseline", tiny, "tiny", out=tmp_path / "runs-local", cache=tmp_path / "cache-local", device="cpu", seed=0)
    assert rec["best"] == local["best"]  # the same samples, the same model
    run = json.loads((pathlib.Path(rec["run_dir"]) / "run.json").read_text())
    assert run["dataset"]["root"] == uri  # reopenable: the query (endpoint) is kept
    predict(rec["run_dir"], remote, "eval", tmp_path / "a.parquet", device="cpu")
    predict(rec["run_dir"], tiny, "eval", tmp_path / "b.parquet", device="cpu")
    assert pq.read_table(tmp_path / "a.parquet").equals(pq.read_table(tmp_path / "b.parquet"))
