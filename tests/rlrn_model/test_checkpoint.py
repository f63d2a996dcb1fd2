"""rlrn_model/checkpoint.py: round trip, atomic files, torn-checkpoint fallback, loading never unpickles."""

from __future__ import annotations

import json
import pickle

import numpy as np
import pytest
import torch

from rlrn_common.files import sha256_file
from rlrn_model import checkpoint as ckpt
from rlrn_model.errors import CheckpointError


def _state(x: float = 1.0) -> dict:
    return {"epoch": 3, "model": {"w": torch.full((2, 3), x), "b": torch.arange(4)},
            "optimiser": {"state": {0: {"step": torch.tensor(5.0)}},
                          "param_groups": [{"lr": 1e-3, "betas": (0.9, 0.999)}]},
            "rng": {"numpy": [np.arange(4, dtype=np.int64), 2]}, "best": {"epoch": None}, "history": [{"loss": 0.5}]}


def test_round_trip_keeps_types(tmp_path):
    path = ckpt.save_checkpoint(tmp_path, "ckpt-e0003", _state(), {"model_name": "rlrn-t"})
    state, meta = ckpt.load_checkpoint(path)
    assert meta["model_name"] == "rlrn-t" and meta["tensor_file"] == "ckpt-e0003.safetensors"
    assert torch.equal(state["model"]["w"], torch.ones(2, 3)) and state["model"]["b"].dtype == torch.int64
    assert list(state["optimiser"]["state"]) == [0]  # int keys survive JSON
    assert state["optimiser"]["param_groups"][0]["betas"] == (0.9, 0.999)
    assert isinstance(state["rng"]["numpy"][0], np.ndarray) and state["best"] == {"epoch": None}
    assert not list(tmp_path.glob(".*tmp"))  # no temporary files left behind


def test_torn_checkpoint_falls_back_to_the_previous_good_one(tmp_path):
    ckpt.save_checkpoint(tmp_path, "ckpt-e0001", _state(1.0), {})
    ckpt.save_checkpoint(tmp_path, "ckpt-e0002", _state(2.0), {})
    data = (tmp_path / "ckpt-e0002.safetensors").read_bytes()
    (tmp_path / "ckpt-e0002.safetensors").write_bytes(data[: len(data) // 2])  # killed mid-write
    warnings = []
    state, _, path = ckpt.latest_good(tmp_path, warn=warnings.append)
    assert path.name == "ckpt-e0001.json" and torch.equal(state["model"]["w"], torch.ones(2, 3))
    assert "does not match the hash" in warnings[0]
    (tmp_path / "ckpt-e0001.json").write_text("{not json")
    assert ckpt.latest_good(tmp_path, warn=warnings.append) is None


def test_loading_never_unpickles(tmp_path, monkeypatch):
    """A pickle disguised as a checkpoint is refused; torch.load is never called."""
    def boom(*a, **k):
        raise AssertionError("torch.load must not be used")
    monkeypatch.setattr(torch, "load", boom)
    (tmp_path / "evil.safetensors").write_bytes(pickle.dumps({"w": torch.ones(1)}))
    digest = sha256_file(tmp_path / "evil.safetensors")
    (tmp_path / "evil.json").write_text(json.dumps({"format_version": ckpt.FORMAT_VERSION, "tensor_file":
                                                    "evil.safetensors", "sha256": digest, "state": {}}))
    with pytest.raises(CheckpointError, match="not a readable safetensors file"):
        ckpt.load_checkpoint(tmp_path / "evil.json")
    good = ckpt.save_checkpoint(tmp_path, "good", _state(), {})
    ckpt.load_checkpoint(good)  # the normal path works without torch.load


def test_prune_keeps_the_newest(tmp_path):
    for e in range(4):
        ckpt.save_checkpoint(tmp_path, f"ckpt-e{e:04d}", _state(), {})
    ckpt.prune(tmp_path, keep=2)
    assert [p.name for p in ckpt.checkpoint_names(tmp_path)] == ["ckpt-e0002.json", "ckpt-e0003.json"]
    assert not (tmp_path / "ckpt-e0000.safetensors").exists()


def test_other_files_are_refused(tmp_path):
    (tmp_path / "x.json").write_text(json.dumps({"format_version": 99}))
    with pytest.raises(CheckpointError, match="not an rlrn checkpoint"):
        ckpt.load_checkpoint(tmp_path / "x.json")
    with pytest.raises(CheckpointError, match="no such checkpoint"):
        ckpt.load_checkpoint(tmp_path / "missing.json")


@pytest.mark.parametrize("tensor_file", ["../..", "..", "/etc/passwd", "sub/x.safetensors", 7, None, ""])
def test_a_tensor_file_that_is_no_name_beside_the_checkpoint_is_refused(tmp_path, tensor_file):
    path = ckpt.save_checkpoint(tmp_path, "ckpt-e0001", _state(), {"model_name": "rlrn-t"})
    doc = json.loads(path.read_text())
    doc["tensor_file"] = tensor_file
    path.write_text(json.dumps(doc))
    with pytest.raises(CheckpointError, match=f"tensor_file = {tensor_file!r} is not a file name beside it"):
        ckpt.load_checkpoint(path)


def test_a_missing_tensor_file_is_named(tmp_path):
    path = ckpt.save_checkpoint(tmp_path, "ckpt-e0001", _state(), {"model_name": "rlrn-t"})
    (tmp_path / "ckpt-e0001.safetensors").unlink()
    with pytest.raises(CheckpointError, match="its tensor file ckpt-e0001.safetensors is missing"):
        ckpt.load_checkpoint(path)


@pytest.mark.parametrize("text, match", [('{"format_version": ' + "1" * 5000 + "}", "a number too long to read"),
                                         ("[" * 500 + "]" * 500, "JSON nested more than 64 deep")])
def test_checkpoint_metadata_is_read_with_bounds(tmp_path, text, match):
    path = tmp_path / "ckpt-e0001.json"
    path.write_text(text)
    with pytest.raises(CheckpointError, match=f"damaged checkpoint metadata: {path}: {match}"):
        ckpt.read_meta(path)


def test_a_run_whose_config_asks_for_huge_widths_is_refused_before_building(tiny_run, tiny_dataset, tmp_path,
                                                                          monkeypatch):
    import shutil

    from rlrn_data.reader import open_dataset
    from rlrn_model import runs

    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    best = json.loads((run / "best.json").read_text())
    best["config"]["model"]["policy_hidden"] = 2**31 - 1  # 275 GB of weights
    (run / "best.json").write_text(json.dumps(best))
    from types import SimpleNamespace

    monkeypatch.setattr(runs, "get_spec", lambda name: SimpleNamespace(build=lambda cfg: pytest.fail("built it")))
    with pytest.raises(CheckpointError, match=r"its checkpoint's config is not one this rlrn builds \(model."
                                              r"policy_hidden = 2147483647 is out of range \(allowed: an integer in "
                                              r"1..4096\)\)"):
        runs.load_run_model(run, open_dataset(tiny_dataset).info, torch.device("cpu"))


def _forge(run, edit_tensors=None, edit_config=None):
    """Rewrite a run's best checkpoint (its tensors and/or config), with a correct sha256: a forgery that
    the hash cannot catch."""
    from safetensors.torch import load_file, save_file

    from rlrn_common.files import sha256_file

    best = json.loads((run / "best.json").read_text())
    path = run / best["tensor_file"]
    if edit_tensors is not None:
        tensors = load_file(str(path))
        edit_tensors(tensors)
        save_file(tensors, str(path))
        best["sha256"] = sha256_file(path)
    if edit_config is not None:
        edit_config(best["config"]["model"])
    (run / "best.json").write_text(json.dumps(best))


def _first_weight(tensors):
    return next(k for k, v in tensors.items() if v.is_floating_point() and v.ndim == 2)


@pytest.mark.parametrize("forge, match", [
    (lambda t: t.__setitem__(_first_weight(t), t[_first_weight(t)].to(torch.int32)), r"is torch.int32 .*, the model's is "
                                                                                       r"torch.float32"),
    (lambda t: t[_first_weight(t)].fill_(float("nan")), "holds NaN or inf weights; train the run again"),
])
def test_a_forged_tensor_is_refused_not_cast_or_used(tiny_run, tiny_dataset, tmp_path, forge, match):
    import shutil

    from rlrn_data.reader import open_dataset
    from rlrn_model import runs

    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    _forge(run, edit_tensors=forge)
    with pytest.raises(CheckpointError, match=match):
        runs.load_run_model(run, open_dataset(tiny_dataset).info, torch.device("cpu"))


def test_widths_within_the_bounds_that_the_tensors_do_not_have_are_refused_before_allocation(
        tiny_run, tiny_dataset, tmp_path, monkeypatch):
    """Every width at 4,096 (within MAX_WIDTH) once built a model of GBs before its shapes were checked."""
    import shutil

    from rlrn_data.reader import open_dataset
    from rlrn_model import runs

    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    _forge(run, edit_config=lambda m: m.update(policy_hidden=4096))
    real = runs.get_spec

    def spec(name):  # only the meta-device probe may build it
        s = real(name)
        return type("Spec", (), {"build": staticmethod(lambda cfg: s.build(cfg) if torch.empty(0).is_meta
                                                       else pytest.fail("allocated it"))})()

    monkeypatch.setattr(runs, "get_spec", spec)
    with pytest.raises(CheckpointError, match=r"checkpoint does not fit model 'cil-net' \(.* is torch.float32 "
                                              r"\(.*\), the model's is torch.float32 \(.*4096"):
        runs.load_run_model(run, open_dataset(tiny_dataset).info, torch.device("cpu"))


def test_every_model_builds_on_the_meta_device_with_its_real_tensors():
    from rlrn_model.config import get_preset
    from rlrn_model.models import MODELS

    cfg = get_preset("tiny").model
    for name, spec in MODELS.items():
        with torch.device("meta"):
            probe = spec.build(cfg).state_dict()
        real = spec.build(cfg).state_dict()
        assert {k: (v.shape, v.dtype) for k, v in probe.items()} == {k: (v.shape, v.dtype) for k, v in real.items()}
