"""rlrn_model/own_states.py: what a policy does beside real cars and ghosts close ahead at speed, counted on
hand-made rows, and on a tiny DAgger round's rows by the command itself."""

from __future__ import annotations

import numpy as np
import pytest

from rlrn_data.reader import AT_SPEED
from rlrn_model.own_states import describe, summarise, tally


def _rows():
    """Four rows of an ego and two agents (states x lateral, y ahead, vx, vy, yaw in the ego frame):
    0: clean (N_g = 0), at speed, a real car 10 m ahead in the lane; the expert brakes hard;
    1: N_g = 1, at speed, a ghost 8 m ahead, a real car in the next lane;
    2: N_g = 1, slow, a real car 10 m ahead, and a padded agent ahead (flagged ghost, masked);
    3: N_g = 1, at speed, the scene of row 0 with a ghost in the next lane: the real car counts once, clean."""
    now = np.zeros((4, 3, 5))
    now[:, 0, 3] = [20.0, 20.0, AT_SPEED - 5.0, 20.0]
    now[0, 1, :2], now[0, 2, :2] = (0.0, 10.0), (3.5, 6.0)
    now[1, 1, :2], now[1, 2, :2] = (0.2, 8.0), (-3.5, 5.0)
    now[2, 1, :2], now[2, 2, :2] = (0.0, 10.0), (0.0, 5.0)
    now[3, 1, :2], now[3, 2, :2] = (0.0, 10.0), (3.5, 6.0)
    mask = np.array([[1, 1, 0], [1, 1, 1], [1, 1, 0], [1, 1, 1]], bool)
    ghost = np.array([[0, 0, 0], [0, 1, 0], [0, 0, 1], [0, 0, 1]], bool)
    n_ghost = np.array([0, 1, 1, 1])
    pred, expert = np.array([0.2, 0.1, 0.0, 0.3]), np.array([0.8, 0.0, 0.0, 0.8])
    fooled = np.array([0.8, 0.9, 0.0, 0.8])
    scores = np.array([[0.0, 0.2, 0.0], [0.0, 0.9, 0.1], [0.0, 0.95, 0.99], [0.0, 0.3, 0.4]])
    return now, mask, ghost, n_ghost, pred, expert, fooled, scores


def test_the_brakes_beside_real_cars_and_ghosts_close_ahead_at_speed():
    rec = summarise([tally(*_rows())])
    assert rec["rows"] == 4
    assert rec["real_close_ahead"] == {"scenes": 1, "policy_brake": pytest.approx(0.2),
                                       "expert_brake": pytest.approx(0.8), "expert_hard": 1, "policy_hard_of_those": 0}
    assert rec["ghosts_close_ahead"] == {"rows": 1, "policy_brake": pytest.approx(0.1), "expert_brake": 0.0,
                                         "fooled_brake": pytest.approx(0.9)}


def test_the_ghost_auroc_counts_the_agents_close_ahead_and_those_at_speed_apart():
    rec = summarise([tally(*_rows())])
    # close ahead: real 0.2 (row 0), ghost 0.9 (1), real 0.95 (2, slow), real 0.3 (3); the masked agent is none
    assert rec["ghost_scores"] and (rec["close_ahead_ghosts"], rec["close_ahead_real"]) == (1, 3)
    assert rec["close_ahead_auroc"] == pytest.approx(2 / 3)
    assert (rec["close_ahead_at_speed_ghosts"], rec["close_ahead_at_speed_real"]) == (1, 2)
    assert rec["close_ahead_at_speed_auroc"] == pytest.approx(1.0)


def test_a_row_with_a_real_car_and_a_ghost_close_ahead_is_no_row_of_ghosts_alone():
    now, mask, ghost, n_ghost, *rest = _rows()
    now[3, 2, :2] = (0.5, 6.0)  # row 3's ghost moves into the lane, close ahead, beside the real car
    rec = summarise([tally(now, mask, ghost, n_ghost, *rest)])
    assert rec["real_close_ahead"]["scenes"] == 1 and rec["ghosts_close_ahead"]["rows"] == 1
    assert rec["close_ahead_ghosts"] == 2


def test_tallies_of_batches_add_up_to_the_tally_of_all_rows():
    rows = _rows()
    parts = [tally(*(a[:2] for a in rows)), tally(*(a[2:] for a in rows))]
    assert summarise(parts) == summarise([tally(*rows)])


def test_a_model_without_ghost_scores_counts_the_agents_and_says_it_has_no_scores():
    rows = _rows()
    rec = summarise([tally(*rows[:-1], None)])
    assert not rec["ghost_scores"] and rec["close_ahead_auroc"] is None and rec["close_ahead_at_speed_auroc"] is None
    assert (rec["close_ahead_ghosts"], rec["close_ahead_real"]) == (1, 3)  # the data's, whatever the model
    line = describe(rec)
    assert line.endswith("; no ghost scores") and "AUROC" not in line
    assert "close ahead at >= 10 m/s 0.200, the expert's 0.800 (1 clean scenes; hard in 0 of the expert's 1" in line
    assert "n/a" in describe(summarise([]))


def test_the_line_gives_each_auroc_with_its_own_counts():
    line = describe(summarise([tally(*_rows())]))
    assert "ghost AUROC close ahead 0.667 (1 ghosts, 3 real), at speed 1.000 (1 ghosts, 2 real)" in line


def test_the_record_of_a_run_counts_its_predictions(tiny_dataset, tmp_path, monkeypatch):
    """own_states_record on a tiny rlrn-t run equals its `rlrn-train predict` rows counted by tally (tiny has no
    real car within 15 m ahead: "close ahead" reaches 40 m here, so both classes are there)."""
    import pyarrow.parquet as pq

    from rlrn_data import reader
    from rlrn_data.reader import open_dataset
    from rlrn_model import cli
    from rlrn_model.own_states import own_states_record
    from rlrn_model.predict import predict

    assert cli.main(["-q", "fit", "--model", "rlrn-t", "--data", str(tiny_dataset), "--preset", "tiny", "--out",
                     str(tmp_path / "runs"), "--cache", str(tmp_path / "cache"), "--device", "cpu"]) == 0
    run = next((tmp_path / "runs" / "rlrn-t").iterdir())
    monkeypatch.setattr(reader, "CLOSE_AHEAD", 40.0)
    ds = open_dataset(tiny_dataset)
    rec = own_states_record(run, ds, 3, split="train", device="cpu")
    predict(run, ds, "train", out=tmp_path / "p.parquet", device="cpu")
    p = pq.read_table(tmp_path / "p.parquet").to_pydict()
    at = {s: i for i, s in enumerate(p["sample_id"])}
    parts = []
    for k, g in ds.partitions("train"):
        if k != 3:
            continue
        b = ds.load("train", n_normal=k, n_ghost=g).batch(np.arange(len(ds.load("train", n_normal=k, n_ghost=g))))
        rows = [at[s] for s in b["sample_id"]]
        mask = b["agent_mask"].numpy()
        scores = np.zeros(mask.shape)
        for j, i in enumerate(rows):
            scores[j, mask[j]] = p["ghost_score"][i]
        parts.append(tally(b["agent_hist"][:, :, -1].double().numpy(), mask, b["agent_is_ghost"].numpy().astype(bool),
                           b["n_ghost"].numpy(), np.array([p["pred_brake"][i] for i in rows]),
                           np.array([p["brake"][i] for i in rows]),
                           np.array([p["fooled_brake"][i] for i in rows]), scores))
    again = summarise(parts)
    assert rec["rows"] == again["rows"] > 0 and rec["real_close_ahead"]["scenes"] > 0
    assert rec["close_ahead_at_speed_auroc"] is not None
    for key in ("real_close_ahead", "ghosts_close_ahead"):
        assert rec[key] == pytest.approx(again[key], abs=1e-6)
    for key in ("close_ahead_auroc", "close_ahead_at_speed_auroc"):
        assert rec[key] == pytest.approx(again[key], abs=1e-6)


def test_a_run_is_checked_only_on_rows_of_its_input_settings(tiny_run, tiny_dataset):
    from dataclasses import replace

    from rlrn_data.reader import open_dataset
    from rlrn_model.errors import CheckpointError
    from rlrn_model.own_states import own_states_record

    ds = open_dataset(tiny_dataset)
    mpp = ds.config.raster.meters_per_pixel

    class Other:  # the tiny dataset as if built with another BEV resolution (same shapes)
        config = replace(ds.config, raster=replace(ds.config.raster, meters_per_pixel=mpp * 2))

        def __getattr__(self, name):
            return getattr(ds, name)

    with pytest.raises(CheckpointError, match=rf"raster.meters_per_pixel = {mpp!r} .* check it on these rows"):
        own_states_record(tiny_run, Other(), 3, device="cpu")
