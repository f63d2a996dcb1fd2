"""rlrn_model/config.py: presets, unknown keys, ranges, JSON round trip."""

from __future__ import annotations

import json

import pytest

from rlrn_model.config import (PRESETS, ModelConfig, Preset, StageConfig, TrainConfig, for_dataset, from_dict,
                               get_preset, parse_override, to_dict, with_overrides)
from rlrn_model.errors import ConfigError


def test_presets_and_the_paper_settings():
    assert set(PRESETS) == {"tiny", "quick", "paper"}
    paper = get_preset("paper")
    assert paper.train.batch_size == 256
    assert paper.train.imitation == StageConfig(epochs=50, lr=1e-3)
    assert paper.model.confidence_range == 10.0 and paper.model.relation_range == 10.0


def test_unknown_preset_and_keys_list_the_valid_ones():
    with pytest.raises(ConfigError, match=r"unknown preset 'huge' \(known: tiny, quick, paper\)"):
        get_preset("huge")
    with pytest.raises(ConfigError, match=r"unknown setting config.batchsize \(valid: seed, batch_size,"):
        from_dict(TrainConfig, {"batchsize": 3})
    with pytest.raises(ConfigError, match=r"unknown setting 'train.imitation.epoch' \(valid at this level: epochs, lr"):
        with_overrides(get_preset("tiny"), {"train.imitation.epoch": 3})


def test_values_are_checked():
    with pytest.raises(ConfigError, match="must be an integer"):
        from_dict(TrainConfig, {"batch_size": "big"})
    with pytest.raises(ConfigError, match=r"train.val_fraction = 1.5 is out of range"):
        TrainConfig(val_fraction=1.5)
    with pytest.raises(ConfigError, match="a multiple of 16"):
        ModelConfig(bev_height=40)
    for bad in (0.5, 101.0, True):
        with pytest.raises(ConfigError, match=r"train.missed_brake_weight = .* is out of range \(allowed: 1..100\)"):
            TrainConfig(missed_brake_weight=bad)
    for bad in (-0.1, 101.0, False):
        with pytest.raises(ConfigError, match=r"train.ghost_loss_weight = .* is out of range \(allowed: 0..100\)"):
            TrainConfig(ghost_loss_weight=bad)


def test_json_round_trip_and_overrides():
    for preset in PRESETS.values():
        assert from_dict(Preset, json.loads(json.dumps(to_dict(preset)))) == preset
    p = with_overrides(get_preset("quick"), {"train.imitation.epochs": 3, "model.bev_scene_channels": [8, 16]})
    assert p.train.imitation.epochs == 3 and p.model.bev_scene_channels == (8, 16)
    assert parse_override("train.imitation.lr=3e-4") == ("train.imitation.lr", 3e-4)
    with pytest.raises(ConfigError, match="KEY=VALUE"):
        parse_override("epochs")


def test_for_dataset_copies_the_sizes(synthetic_dataset):
    cfg = for_dataset(ModelConfig(), synthetic_dataset.info)
    assert (cfg.history_len, cfg.route_points, cfg.bev_height, cfg.bev_width) == (8, 8, 32, 32)
