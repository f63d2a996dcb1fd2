"""rlrn_model/train.py: run outputs, the stage cache, determinism, resume, NaN stop, bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from rlrn_common.files import WriteError
from rlrn_model import checkpoint as ckpt
from rlrn_model import train as train_mod
from rlrn_model.errors import CheckpointError, ConfigError, NonFiniteLossError
from rlrn_model.synthetic import SyntheticDataset
from rlrn_model.runs import load_run_model
from rlrn_model.train import fit, imitation_loss


def _fit(ds, tmp_path, name="rlrn-t", **kw):
    kw.setdefault("out", tmp_path / "runs")
    kw.setdefault("cache", tmp_path / "cache")
    return fit(name, ds, "tiny", device="cpu", **kw)


def _weights(run_dir):
    state, _ = ckpt.load_checkpoint(ckpt.checkpoint_names(run_dir / "checkpoints")[-1])
    return state["model"]


def test_imitation_loss_is_the_papers():
    pred = torch.tensor([[0.1, 0.5, 0.0], [0.0, 0.0, 1.0]])
    true = torch.tensor([[0.0, 0.2, 0.0], [0.0, 0.0, 0.4]])
    want = ((0.01 + 0.09) / 3 + 0.36 / 3) / 2
    assert imitation_loss(pred, true).item() == pytest.approx(want)
    assert imitation_loss(pred, true, 1.0).item() == imitation_loss(pred, true).item()


def test_missed_brake_weight_costs_only_a_brake_below_the_experts():
    true = torch.tensor([[0.0, 0.0, 0.6], [0.0, 0.0, 0.0], [0.0, 0.5, 0.0]])
    pred = torch.tensor([[0.0, 0.0, 0.2], [0.0, 0.0, 0.3], [0.0, 0.1, 0.0]])  # misses, phantom, throttle
    want = (4 * 0.16 / 3 + 0.09 / 3 + 0.16 / 3) / 3  # only the first row's brake error counts 4 times
    assert imitation_loss(pred, true, 4.0).item() == pytest.approx(want)
    # between a real car's brake (0.6) and a ghost's (0), the minimiser moves from the mean to the w/(1+w) expectile
    grid = torch.linspace(0, 0.6, 601)[:, None]

    def best(w):
        losses = [imitation_loss(torch.cat([torch.zeros(2, 2), b.expand(2, 1)], 1),
                                 torch.tensor([[0.0, 0.0, 0.6], [0.0, 0.0, 0.0]]), w) for b in grid]
        return grid[int(torch.stack(losses).argmin())].item()
    assert best(1.0) == pytest.approx(0.3, abs=1e-3) and best(4.0) == pytest.approx(0.48, abs=1e-3)


def test_ghost_cross_entropy_counts_the_real_non_ego_agents_only():
    logits = torch.tensor([[5.0, 2.0, -1.0, 9.0], [3.0, 0.0, 0.0, 0.0]])
    batch = {"agent_mask": torch.tensor([[True, True, True, False], [True, False, False, False]]),
             "agent_is_ghost": torch.tensor([[False, True, False, True], [False, False, False, False]])}
    want = torch.nn.functional.binary_cross_entropy_with_logits(torch.tensor([2.0, -1.0]), torch.tensor([1.0, 0.0]))
    assert train_mod.ghost_cross_entropy(logits, batch).item() == pytest.approx(want.item())  # ego and padding out
    only_egos = {k: v[1:] for k, v in batch.items()}
    assert train_mod.ghost_cross_entropy(logits[1:], only_egos).item() == 0.0


def _classifier(run_dir, name):
    state, _ = ckpt.load_checkpoint(run_dir / "checkpoints" / f"{name}.json")
    return {k: v for k, v in state["model"].items() if k.startswith("ghost_classifier.")}


def test_the_ghost_loss_keeps_training_the_classifier_in_stage_4(synthetic_dataset, tmp_path):
    """At weight 0 (the paper) nothing of the action reaches the stage-3 classifier, so stage 4 leaves it as
    stage 3 made it; with a weight it goes on learning, from the same stage 3."""
    runs = {}
    for w in (0.0, 1.0):
        _fit(synthetic_dataset, tmp_path, run_id=f"g{w:g}",
             overrides={"train.ghost_loss_weight": w, "train.keep_checkpoints": 10})
        run = tmp_path / "runs" / "rlrn-t" / f"g{w:g}"
        runs[w] = (_classifier(run, "ckpt-e0000"), _classifier(run, "ckpt-e0002"))
    for k in runs[0.0][0]:
        assert torch.equal(runs[0.0][0][k], runs[1.0][0][k])  # one stage 3
        assert torch.equal(runs[0.0][0][k], runs[0.0][1][k])  # weight 0: untouched by stage 4
    assert any(not torch.equal(runs[1.0][0][k], runs[1.0][1][k]) for k in runs[1.0][0])


@pytest.mark.parametrize("model", ["rlrn-f", "rlrn-wo-c"])
def test_models_without_a_trainable_classifier_ignore_the_ghost_loss(synthetic_dataset, tmp_path, model):
    """rlrn-f (confidence path frozen in stage 4) and rlrn-wo-c (no classifier): a weight changes nothing,
    not even the reported training loss."""
    losses = []
    for w in (0.0, 1.0):
        _fit(synthetic_dataset, tmp_path, name=model, run_id=f"g{w:g}", overrides={"train.ghost_loss_weight": w})
        rows = (tmp_path / "runs" / model / f"g{w:g}" / "metrics.jsonl").read_text().splitlines()
        losses.append([json.loads(r)["train_loss"] for r in rows])
    assert losses[0] == losses[1]


def test_the_validation_loss_is_the_weighted_training_loss(synthetic_dataset, tmp_path, monkeypatch):
    weights = []

    def spy(pred, target, *weight, row_weight=None):
        weights.extend(weight)
        assert row_weight is None  # train.row_weight "equal"
        return imitation_loss(pred, target, *weight)

    monkeypatch.setattr(train_mod, "imitation_loss", spy)
    rec = _fit(synthetic_dataset, tmp_path, run_id="w", overrides={"train.missed_brake_weight": 5.0})
    run = tmp_path / "runs" / "rlrn-t" / "w"
    assert json.loads((run / "config.json").read_text())["config"]["train"]["missed_brake_weight"] == 5.0
    assert weights and set(weights) == {5.0}  # every training step's loss is the weighted one
    model, _ = load_run_model(run, synthetic_dataset.info, torch.device("cpu"))
    _, val_set = train_mod.load_train_val(synthetic_dataset, train_mod.get_spec("rlrn-t"),
                                          train_mod.resolve_config("tiny", synthetic_dataset).train)
    pred, true = train_mod.predict_actions(model, val_set, 16, torch.device("cpu"))
    plain = imitation_loss(torch.from_numpy(pred), torch.from_numpy(true)).item()
    assert imitation_loss(torch.from_numpy(pred), torch.from_numpy(true), 5.0).item() > plain  # some brakes missed
    for w in (1.0, 5.0):
        got = train_mod.evaluate(model, val_set, 16, torch.device("cpu"), w)["loss"]
        assert got == pytest.approx(imitation_loss(torch.from_numpy(pred), torch.from_numpy(true), w).item(), rel=1e-5)
    assert rec["best"]["val_loss"] == pytest.approx(train_mod.evaluate(model, val_set, 16, torch.device("cpu"), 5.0)
                                                    ["loss"], rel=1e-6)


def test_a_row_weight_scales_each_rows_error():
    pred = torch.tensor([[0.1, 0.5, 0.0], [0.0, 0.0, 1.0]])
    true = torch.tensor([[0.0, 0.2, 0.0], [0.0, 0.0, 0.4]])
    assert imitation_loss(pred, true, row_weight=torch.ones(2)).item() == pytest.approx(imitation_loss(pred, true).item())
    first = imitation_loss(pred[:1], true[:1]).item()
    assert imitation_loss(pred, true, row_weight=torch.tensor([2.0, 0.0])).item() == pytest.approx(first)
    assert imitation_loss(pred, true, 4.0, row_weight=torch.tensor([0.5, 1.5])).item() == pytest.approx(
        (0.5 * imitation_loss(pred[:1], true[:1], 4.0) + 1.5 * imitation_loss(pred[1:], true[1:], 4.0)).item() / 2)


@pytest.fixture(scope="module")
def braking_dataset(tmp_path_factory, tiny_cfg):
    """tiny with its seeds swapped: seed 1001's train rows hold hard brakes (seed 1's hold none)."""
    from rlrn_data.build import build_dataset
    from rlrn_data.reader import open_dataset

    out = tmp_path_factory.mktemp("braking") / "tiny"
    build_dataset(tiny_cfg.with_overrides({"splits.train.seeds": [1001], "splits.eval.seeds": [1]}), out,
                  workers=1, progress=False, log=lambda m: None)
    return open_dataset(out)


def test_row_weight_time_weighs_the_rows_by_the_time_they_stand_for(braking_dataset, tmp_path):
    """train.row_weight "time": the training and validation rows carry their time weights (a hard brake of
    tiny's critical sampling, 0.2 s against 1 s, weighs a fifth); the validation loss that picks the best
    epoch is their weighted mean; "equal" carries none. Same seed, same run."""
    import dataclasses

    from rlrn_model.config import get_preset
    from rlrn_model.models import get_spec

    ds, spec, train = braking_dataset, get_spec("rlrn-t"), get_preset("tiny").train
    plain_fit, _ = train_mod.load_train_val(ds, spec, train)
    assert not plain_fit.has_column(train_mod.ROW_WEIGHT)
    fit_part, val_part = train_mod.load_train_val(ds, spec, dataclasses.replace(train, row_weight="time"))
    w = np.concatenate([p.column(train_mod.ROW_WEIGHT) for p in (fit_part, val_part)])
    brake = np.concatenate([p.column("action")[:, 2] for p in (fit_part, val_part)])
    crit = np.concatenate([(p.column("action")[:, 2] >= 0.5) | (p.column("expert_mode") == 4) for p in (fit_part, val_part)])
    assert crit.sum() >= 10 and (~crit).sum() >= 10 and (brake[crit] >= 0.5).any()
    assert np.allclose(w[crit] * 5, w[~crit][0]) and np.allclose(w[~crit], w[~crit][0])
    assert fit_part.column(train_mod.ROW_WEIGHT).mean() == pytest.approx(1.0, rel=1e-5)  # over the rows trained on
    recs = [_fit(ds, tmp_path, run_id=f"t{i}", overrides={"train.row_weight": "time"}) for i in range(2)]
    run = tmp_path / "runs" / "rlrn-t" / "t0"
    assert json.loads((run / "config.json").read_text())["config"]["train"]["row_weight"] == "time"
    assert _weights(run).keys() and all(torch.equal(a, b) for a, b in zip(
        _weights(run).values(), _weights(tmp_path / "runs" / "rlrn-t" / "t1").values()))
    model, _ = load_run_model(run, ds.info, torch.device("cpu"))
    pred, true = train_mod.predict_actions(model, val_part, 16, torch.device("cpu"))
    w = val_part.column(train_mod.ROW_WEIGHT)
    want = imitation_loss(torch.from_numpy(pred), torch.from_numpy(true), row_weight=torch.from_numpy(w)).item() \
        * len(w) / w.sum()
    assert recs[0]["best"]["val_loss"] == pytest.approx(want, rel=1e-5)
    plain = _fit(ds, tmp_path, run_id="e")
    assert plain["best"]["val_loss"] != pytest.approx(recs[0]["best"]["val_loss"], rel=1e-3)


def test_row_weight_time_needs_a_dataset_that_records_its_scene_intervals(synthetic_dataset, tmp_path):
    with pytest.raises(ConfigError, match=r"train.row_weight = 'time' needs a dataset that records how often it took "
                                          r"its scenes; .* does not \(use train.row_weight=equal\)"):
        _fit(synthetic_dataset, tmp_path, overrides={"train.row_weight": "time"})
    with pytest.raises(ConfigError, match=r"train.row_weight = 'days' is out of range \(allowed: 'equal' or 'time'\)"):
        _fit(synthetic_dataset, tmp_path, overrides={"train.row_weight": "days"})


def test_fit_writes_a_complete_run(synthetic_dataset, tmp_path):
    rec = _fit(synthetic_dataset, tmp_path)
    run = tmp_path / "runs" / "rlrn-t" / f"tiny-seed0-{synthetic_dataset.content_id[:8]}"
    assert rec["run_dir"] == str(run) and rec["status"] == "finished" and rec["epochs_done"] == 2
    for name in ("config.json", "run.json", "metrics.jsonl", "metrics.csv", "loss_curve.png", "best.json",
                 "best.safetensors"):
        assert (run / name).is_file(), name
    csv_rows = (run / "metrics.csv").read_text().splitlines()
    assert csv_rows[0].startswith("epoch,train_loss,val_loss,val_mAcc") and len(csv_rows) == 1 + rec["epochs_done"]
    lines = (run / "metrics.jsonl").read_text().splitlines()
    assert [json.loads(x)["epoch"] for x in lines] == [1, 2]
    assert {"train_loss", "val_loss", "val_mAcc", "samples_per_s", "loader_share"} <= set(json.loads(lines[0]))
    assert (run / "loss_curve.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    meta = ckpt.read_meta(run / "best.json")
    assert meta["model_name"] == "rlrn-t" and meta["dataset"]["fingerprint"] == synthetic_dataset.fingerprint
    stages = json.loads((run / "run.json").read_text())["stages"]
    assert stages["trajectory_ae"]["cached"] is False and stages["scene_vae"]["cached"] is False
    assert 0.0 <= stages["confidence"]["val_ghost_auroc"] <= 1.0
    c = stages["confidence"]
    assert c["val_close_ahead_ghosts"] + c["val_close_ahead_real"] <= c["val_agents"]
    assert c["val_close_ahead_auroc"] is None or 0.0 <= c["val_close_ahead_auroc"] <= 1.0


class _ByForward(torch.nn.Module):
    """A stand-in scorer: an agent's ghost logit is its forward position y at t."""

    def agent_features(self, b):
        return {"p": b["agent_hist"][:, :, -1, 1:2]}

    def ghost_logits(self, p, mask):
        return p[..., 0] * mask


class _OneBatch:
    def __init__(self, batch):
        self.batch = batch

    def batches(self, batch_size, shuffle):
        yield self.batch


def test_stage3_scores_flag_the_agents_close_ahead_so_their_auroc_is_its_own():
    """Two samples of ego + 3 agents (the second's last one padding): a real car 10 m ahead, a ghost 12 m ahead
    and one 25 m ahead a lane over; a real car 30 m ahead and a ghost 12 m ahead. The flags follow the real
    non-ego agents in the order of the scores and labels, so stage 3 can score the close-ahead ones apart."""
    # the newest state decides: each agent was 40 m further back and 3 m further left 0.6 s before
    state = lambda x, y: [[x - 3.0, y - 40.0, 0.0, 20.0, 0.0]] * 3 + [[x, y, 0.0, 20.0, 0.0]]  # noqa: E731
    hist = torch.tensor([[state(0, 0), state(0, 10), state(0.5, 12), state(3.5, 25)],
                         [state(0, 0), state(0, 30), state(0, 12), state(0, 0)]], dtype=torch.float32)
    batch = {"agent_hist": hist, "agent_mask": torch.tensor([[1, 1, 1, 1], [1, 1, 1, 0]], dtype=torch.bool),
             "bev": torch.zeros(2, 4, 1, 1, 3, dtype=torch.uint8), "route": torch.zeros(2, 8, 2),
             "route_command": torch.zeros(2, dtype=torch.int64),
             "agent_is_ghost": torch.tensor([[False, False, True, True], [False, False, True, False]])}
    scores, labels, close = train_mod.ghost_scores(_ByForward(), _OneBatch(batch), 8, torch.device("cpu"))
    assert labels.tolist() == [False, True, True, False, True] and close.tolist() == [True, True, False, False, True]
    assert scores.shape == (5,) and (scores > 0.5).all()


def test_stage3_record_scores_the_close_ahead_agents_on_their_own():
    """Overall the ghosts (0.9) beat the real cars (0.1) except one real car close ahead at 0.95: close ahead
    (that car and one ghost) the AUROC is 0, overall nearly 1; counts are of the close-ahead agents."""
    scores = np.array([0.1, 0.1, 0.1, 0.95, 0.9, 0.9])
    labels = np.array([False, False, False, False, True, True])
    close = np.array([False, False, False, True, True, False])
    rec = train_mod.detection_record(scores, labels, close)
    assert rec["val_ghost_auroc"] == pytest.approx(6 / 8) and rec["val_close_ahead_auroc"] == 0.0
    assert (rec["val_agents"], rec["val_ghosts"], rec["val_close_ahead_ghosts"], rec["val_close_ahead_real"]) == (6, 2, 1, 1)
    none_close = train_mod.detection_record(scores, labels, np.zeros(6, bool))
    assert none_close["val_close_ahead_auroc"] is None and none_close["val_close_ahead_real"] == 0


def test_stage_cache_is_shared_and_changes_nothing(synthetic_dataset, tmp_path):
    first = _fit(synthetic_dataset, tmp_path, name="rlrn-wo-r")
    second = _fit(synthetic_dataset, tmp_path, name="rlrn-wo-r", run_id="again")
    assert second["stages"]["trajectory_ae"]["cached"] and second["stages"]["scene_vae"]["cached"]
    a, b = _weights(tmp_path / first["run_dir"]), _weights(tmp_path / "runs/rlrn-wo-r/again")
    assert all(torch.equal(a[k], b[k]) for k in a)  # deterministic for a fixed seed, cached or not
    base = _fit(synthetic_dataset, tmp_path, name="baseline")  # other data: its own cache entry
    assert not base["stages"]["trajectory_ae"]["cached"]
    assert "no ghosts" in base["stages"]["confidence"]["skipped"]


def test_resume_equals_an_uninterrupted_run(synthetic_dataset, tmp_path):
    over = {"train.imitation.epochs": 3}
    _fit(synthetic_dataset, tmp_path, run_id="straight", overrides=over)

    def killed(epoch, state):
        if epoch == 1:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        _fit(synthetic_dataset, tmp_path, run_id="resumed", overrides=over, on_epoch_end=killed)
    with pytest.raises(ConfigError, match="already holds a run; pass --resume"):
        _fit(synthetic_dataset, tmp_path, run_id="resumed", overrides=over)
    rec = _fit(synthetic_dataset, tmp_path, run_id="resumed", overrides=over, resume=True)
    assert rec["epochs_done"] == 3
    a, b = _weights(tmp_path / "runs/rlrn-t/straight"), _weights(tmp_path / "runs/rlrn-t/resumed")
    assert all(torch.equal(a[k], b[k]) for k in a)
    hist = [json.loads(x) for x in (tmp_path / "runs/rlrn-t/resumed/metrics.jsonl").read_text().splitlines()]
    straight = [json.loads(x) for x in (tmp_path / "runs/rlrn-t/straight/metrics.jsonl").read_text().splitlines()]
    assert [h["val_loss"] for h in hist] == [h["val_loss"] for h in straight]
    with pytest.raises(CheckpointError, match="other settings"):
        _fit(synthetic_dataset, tmp_path, run_id="resumed", resume=True, overrides={**over, "train.batch_size": 8})


def test_a_run_of_before_a_setting_resumes_with_its_default_and_not_with_another(synthetic_dataset, tmp_path):
    """A run made before train.row_weight (and the other added settings) existed ran with their defaults:
    its config.json lacks them, and it resumes; asked for another value, it is refused naming the setting."""
    def killed(epoch, state):
        if epoch == 1:
            raise KeyboardInterrupt

    over = {"train.imitation.epochs": 2}
    with pytest.raises(KeyboardInterrupt):
        _fit(synthetic_dataset, tmp_path, run_id="old", overrides=over, on_epoch_end=killed)
    path = tmp_path / "runs/rlrn-t/old/config.json"
    cfg = json.loads(path.read_text())
    for key in train_mod.ADDED_SETTINGS:
        del cfg["config"]["train"][key]
    path.write_text(json.dumps(cfg))
    with pytest.raises(CheckpointError, match=r"other settings \(config.train.missed_brake_weight: 1.0 then, 2.0 now\)"):
        _fit(synthetic_dataset, tmp_path, run_id="old", resume=True, overrides={**over, "train.missed_brake_weight": 2.0})
    assert _fit(synthetic_dataset, tmp_path, run_id="old", resume=True, overrides=over)["epochs_done"] == 2


def test_nan_loss_stops_and_keeps_the_last_good_checkpoint(synthetic_dataset, tmp_path, monkeypatch):
    calls = {"n": 0}
    real = train_mod.imitation_loss
    steps_per_epoch = -(-len(synthetic_dataset.load("train", scenes=(0.0, 0.75))) // 16)

    def poisoned(pred, target, *weight, **row_weight):
        calls["n"] += 1
        loss = real(pred, target, *weight, **row_weight)
        return loss * float("nan") if calls["n"] > steps_per_epoch else loss  # NaN in epoch 2

    monkeypatch.setattr(train_mod, "imitation_loss", poisoned)
    with pytest.raises(NonFiniteLossError, match=r"loss is nan in imitation epoch 2, step 1; stopped. "
                                                 r"The last good checkpoint is .*ckpt-e0001.json"):
        _fit(synthetic_dataset, tmp_path, run_id="nan")
    run = tmp_path / "runs/rlrn-t/nan"
    names = [p.name for p in ckpt.checkpoint_names(run / "checkpoints")]
    assert names[-1] == "ckpt-e0001.json"
    state, _ = ckpt.load_checkpoint(run / "checkpoints" / names[-1])
    assert all(torch.isfinite(v).all() for v in state["model"].values() if v.is_floating_point())
    assert json.loads((run / "run.json").read_text())["status"].startswith("stopped: loss is nan")


def test_empty_validation_part_is_a_clear_error(tmp_path):
    ds = SyntheticDataset(partitions={"train": [(3, 0)]}, samples_per_partition=1, bev_size=32)
    with pytest.raises(Exception, match="no rows|validation part"):
        _fit(ds, tmp_path, name="baseline")


def test_unknown_model_and_device(synthetic_dataset, tmp_path):
    with pytest.raises(ConfigError, match="unknown model 'nope'"):
        _fit(synthetic_dataset, tmp_path, name="nope")
    with pytest.raises(ConfigError, match="unknown device"):
        fit("rlrn-t", synthetic_dataset, "tiny", out=tmp_path, device="tpu")


def test_a_failed_fit_leaves_no_run_folder(tmp_path):
    ds = SyntheticDataset(partitions={"train": [(3, 0)]}, samples_per_partition=1, bev_size=32)
    with pytest.raises(Exception, match="no rows|validation part"):
        _fit(ds, tmp_path, name="baseline", run_id="failed")
    assert not (tmp_path / "runs").exists() and not (tmp_path / "cache").exists()  # nor runs/MODEL it made
    (tmp_path / "runs" / "baseline").mkdir(parents=True)  # folders of before stay, empty or not
    (tmp_path / "cache").mkdir()
    with pytest.raises(Exception, match="no rows|validation part"):
        _fit(ds, tmp_path, name="baseline", run_id="failed")
    assert (tmp_path / "runs" / "baseline").is_dir() and (tmp_path / "cache").is_dir()
    assert not (tmp_path / "runs" / "baseline" / "failed").exists()


@pytest.mark.parametrize("what", ["out", "cache"])
def test_out_and_cache_must_be_writable_folders(synthetic_dataset, tmp_path, what, monkeypatch):
    f = tmp_path / "a-file"
    f.write_text("mine")
    with pytest.raises(WriteError, match=f"fit --{what} {f} is a file, not a folder"):
        _fit(synthetic_dataset, tmp_path, **{what: f})
    assert f.read_text() == "mine"
    with pytest.raises(WriteError, match=f"fit --{what} /sys/rlrn is not a writable folder"):
        _fit(synthetic_dataset, tmp_path, **{what: "/sys/rlrn"})  # sysfs refuses new folders, even to root


@pytest.mark.parametrize("content", [b"\x89PNG\x00\xff", b"[1, 2]"])
def test_resume_with_a_damaged_config_is_one_error(synthetic_dataset, tmp_path, content):
    over = {"train.imitation.epochs": 1}
    _fit(synthetic_dataset, tmp_path, run_id="r", overrides=over)
    (tmp_path / "runs/rlrn-t/r/config.json").write_bytes(content)
    with pytest.raises(CheckpointError, match="its config.json is not a run config"):
        _fit(synthetic_dataset, tmp_path, run_id="r", resume=True, overrides=over)


def test_a_second_fit_on_the_same_run_is_refused(synthetic_dataset, tmp_path):
    from rlrn_common.files import exclusive_lock

    run = tmp_path / "runs" / "rlrn-t" / "busy"
    run.mkdir(parents=True)
    with exclusive_lock(run / ".lock"):  # as a running fit holds it
        with pytest.raises(CheckpointError, match=r"is being trained by another fit \(pid \d+\)"):
            _fit(synthetic_dataset, tmp_path, run_id="busy")


def test_disk_full_at_a_checkpoint_is_one_error_and_leaves_no_temporary(synthetic_dataset, tmp_path, monkeypatch):
    import errno

    real = ckpt.save_file

    def full(tensors, path, metadata=None):
        if "ckpt-e0001" in path:  # the checkpoint of imitation epoch 1
            open(path, "wb").write(b"half")
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(tensors, path, metadata=metadata)
    monkeypatch.setattr(ckpt, "save_file", full)
    with pytest.raises(WriteError, match=r"disk full while writing .*ckpt-e0001.safetensors"):
        _fit(synthetic_dataset, tmp_path, run_id="full")
    run = tmp_path / "runs/rlrn-t/full"
    assert not list(run.rglob("*.tmp"))
    assert [p.name for p in ckpt.checkpoint_names(run / "checkpoints")] == ["ckpt-e0000.json"]


def test_disk_full_at_the_run_record(synthetic_dataset, tmp_path, disk_full_at):
    disk_full_at("run.json")
    with pytest.raises(WriteError, match=r"disk full while writing .*run.json"):
        _fit(synthetic_dataset, tmp_path, run_id="full")
    assert not list((tmp_path / "runs").rglob("*.tmp"))


def test_ctrl_c_in_fit_is_one_line_exit_130_and_resumes(synthetic_dataset, tmp_path, monkeypatch, capsys):
    """Ctrl-C after imitation epoch 1: one line, exit 130, and `fit --resume` finishes the run."""
    from rlrn_model import cli

    monkeypatch.setattr(cli, "_open_dataset", lambda path, verify=True: synthetic_dataset)
    real = train_mod.train_epoch

    def interrupted(model, optimiser, train_set, train, epoch, *a, **k):
        if epoch == 1:
            raise KeyboardInterrupt
        return real(model, optimiser, train_set, train, epoch, *a, **k)
    monkeypatch.setattr(train_mod, "train_epoch", interrupted)
    args = ["-q", "fit", "--model", "rlrn-t", "--data", "d", "--preset", "tiny", "--out", str(tmp_path / "runs"),
            "--cache", str(tmp_path / "cache"), "--device", "cpu", "--run-id", "c"]
    assert cli.main(args) == 130
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("rlrn-train: interrupted; what was finished is kept (`fit --resume` continues a run;")
    assert "Traceback" not in "\n".join(err)
    monkeypatch.setattr(train_mod, "train_epoch", real)
    assert cli.main([*args, "--resume"]) == 0
    assert json.loads((tmp_path / "runs/rlrn-t/c/run.json").read_text())["status"] == "finished"


def test_parallel_fits_that_share_a_cache_both_finish_with_one_entry(tiny_dataset, tmp_path):
    """Two fits started together on one --cache both train stages 1-2 and save them at once (issue 16: with
    one fixed temporary name, such writers failed each other). Each writer has a temporary of its own: both
    finish, the cache holds one entry per stage and no temporaries, and a third fit loads that entry."""
    import os
    import subprocess
    import sys

    def fit_cmd(out):
        return [sys.executable, "-m", "rlrn_model.cli", "-q", "fit", "--model", "rlrn-t", "--data", str(tiny_dataset),
                "--preset", "tiny", "--out", str(tmp_path / out), "--cache", str(tmp_path / "cache"), "--device",
                "cpu", "--set", "train.imitation.epochs=1"]

    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    procs = [subprocess.Popen(fit_cmd(out), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env)
             for out in ("a", "b")]
    for p in procs:
        _, err = p.communicate(timeout=600)
        assert p.returncode == 0, err
    files = sorted(f.name for f in (tmp_path / "cache" / "pretrain").iterdir())
    stems = sorted({f.rsplit(".", 1)[0] for f in files})
    assert len(stems) == 2 and files == sorted(f"{s}.{ext}" for s in stems for ext in ("json", "safetensors")), files
    (a,), (b,) = ((tmp_path / out / "rlrn-t").iterdir() for out in ("a", "b"))
    assert (a / "best.safetensors").read_bytes() == (b / "best.safetensors").read_bytes()  # same seed, same model
    assert subprocess.run(fit_cmd("c"), capture_output=True, env=env, timeout=600).returncode == 0
    (c,) = (tmp_path / "c" / "rlrn-t").iterdir()
    stages = json.loads((c / "run.json").read_text())["stages"]
    assert stages["scene_vae"]["cached"] and stages["trajectory_ae"]["cached"]


def test_the_train_and_validation_parts_come_from_one_load_and_equal_two(tiny_dataset):
    """load_train_val reads the shards once and splits the rows by scene in memory (two loads held the
    decompressed shards twice: 24 GB for a third DAgger round on `default`); the parts are those that a load
    per scene range gives, row for row."""
    from rlrn_data.reader import open_dataset
    from rlrn_model.config import get_preset
    from rlrn_model.models import get_spec
    from rlrn_model.train import load_train_val, scene_ranges

    ds, spec, train = open_dataset(tiny_dataset), get_spec("rlrn-t"), get_preset("tiny").train
    calls = []

    class Counting:
        root, info = ds.root, ds.info

        def load(self, *args, **kwargs):
            calls.append(kwargs.get("scenes"))
            return ds.load(*args, **kwargs)

    fit_part, val_part = load_train_val(Counting(), spec, train)
    assert calls == [None]
    for got, scenes in zip((fit_part, val_part), scene_ranges(train)):
        want = ds.load("train", n_normal=spec.n_normal, n_ghost=spec.n_ghost, scenes=scenes)
        a, b = got.arrays, want.arrays
        assert len(got) == len(want) > 0 and a.keys() == b.keys()
        assert all(np.array_equal(a[k], b[k]) for k in a)
