"""Configs: presets, JSON round trip, unknown keys and range errors."""

import json
import re

import pytest

from rlrn_data.config import PRESETS, DatasetConfig, get_preset, load_config
from rlrn_data.errors import ConfigError


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_presets_round_trip(name):
    cfg = get_preset(name)
    again = DatasetConfig.from_dict(json.loads(json.dumps(cfg.to_dict())))
    assert again == cfg and again.fingerprint() == cfg.fingerprint()


def test_paper_preset_is_the_paper():
    cfg = get_preset("paper")
    train, ev = cfg.split("train"), cfg.split("eval")
    assert train.partitions == [(3, 0), (3, 1), (3, 2)] and train.samples_per_partition == 8000
    assert ev.partitions == [(k, g) for k in range(1, 7) for g in range(3)] and ev.samples_per_partition == 1000
    assert dict(cfg.ghosts.placements) == {"uniform": 1.0}
    assert cfg.sampling.history_len == 8


def test_default_preset_mixes_placements_including_ahead():
    assert "ahead" in dict(get_preset("default").ghosts.placements)


def test_unknown_preset_lists_known():
    with pytest.raises(ConfigError, match="unknown preset 'huge' .*tiny, default, paper"):
        get_preset("huge")


def test_unknown_key_lists_valid():
    with pytest.raises(ConfigError, match=r"unknown setting 'sampling.range' .*obs_range"):
        get_preset("tiny").with_overrides({"sampling.range": 3})
    with pytest.raises(ConfigError, match=r"unknown setting config.sampling.foo \(valid: .*history_len"):
        DatasetConfig.from_dict({"sampling": {"foo": 1}})


@pytest.mark.parametrize("key,value,match", [
    ("sampling.obs_range", -5, r"sampling.obs_range = -5.0 is out of range \(allowed: 0 < R <= 500 m\)"),
    ("sampling.history_len", 1, r"sampling.history_len = 1 is out of range \(allowed: >= 2\)"),
    ("raster.size", 8, r"raster.size = 8 is out of range \(allowed: >= 16 px\)"),
    ("ghosts.max_ghosts", 1, r"splits.train.n_ghost = 2 is out of range \(allowed: 0..ghosts.max_ghosts = 1\)"),
    ("splits.train.n_ghost", [0, 5], r"n_ghost = 5 is out of range"),
    ("sampling.history_interval", 0.15, "multiple of sim.step_length"),
    ("sampling.obs_range", "far", "must be a finite number"),
    ("sampling.route_points", 1000, r"sampling.route_points = 1000 is out of range \(allowed: 1..64\)"),
    ("splits.train.n_ghost", [0, 1, 1], r"splits.train.n_ghost = \[0, 1, 1\] is out of range \(allowed: each value "
                                        r"once"),
    ("splits.eval.n_normal", [3, 3], r"splits.eval.n_normal = \[3, 3\] is out of range"),
    ("splits", [], r"splits = \[\] is out of range \(allowed: at least one split"),
])
def test_bad_settings_name_the_setting_and_range(key, value, match):
    with pytest.raises(ConfigError, match=match):
        get_preset("tiny").with_overrides({key: value})


def test_split_seeds_must_be_disjoint():
    with pytest.raises(ConfigError, match="disjoint"):
        get_preset("tiny").with_overrides({"splits.eval.seeds": [1]})


def test_config_file_layers_over_preset(tmp_path):
    f = tmp_path / "c.json"
    f.write_text(json.dumps({"sampling": {"obs_range": 30.0}, "ghosts": {"speed_sigma": 1.5}}))
    cfg = load_config("tiny", str(f), {"raster.size": 48})
    assert cfg.sampling.obs_range == 30.0 and cfg.ghosts.speed_sigma == 1.5 and cfg.raster.size == 48
    assert cfg.fingerprint() != get_preset("tiny").fingerprint()


def test_config_file_errors(tmp_path):
    with pytest.raises(ConfigError, match="cannot read config"):
        load_config("tiny", str(tmp_path / "missing.json"))
    bad = tmp_path / "bad.json"
    bad.write_text("{oops")
    with pytest.raises(ConfigError, match="not valid JSON"):
        load_config("tiny", str(bad))


def test_sample_time_must_be_a_recorded_state():
    with pytest.raises(ConfigError, match="a multiple of sampling.history_interval"):
        get_preset("tiny").with_overrides({"sampling.sample_interval": 0.5, "sampling.history_interval": 0.3})


@pytest.mark.parametrize("overrides, match", [
    ({"events.brake_rate": 1.5}, r"events.brake_rate = 1.5 is out of range \(allowed: 0..0.2 per s and ego \(an event "
                                 r"lasts seconds: more would keep every ego braking\)\)"),
    ({"events.brake_rate": 0.15, "events.cut_in_rate": 0.1},
     r"events.brake_rate \+ events.cut_in_rate = 0.25 is out of range \(allowed: <= 0.2 per s and ego"),
    ({"events.cut_in_rate": -0.1}, r"events.cut_in_rate = -0.1 is out of range"),
    ({"events.brake_decel": [8, 4]}, r"events.brake_decel = \[8.0, 4.0\] is out of range \(allowed: \[low, high\] with "
                                     r"0.5 <= low <= high <= 9\)"),
    ({"events.brake_to": [0.5, 1.5]}, r"events.brake_to = \[0.5, 1.5\] is out of range"),
    ({"events.rate": 1}, r"unknown setting 'events.rate'"),
    ({"sampling.critical_every": -1}, r"sampling.critical_every = -1 is out of range \(allowed: 0 \(off\) .. 100"),
    ({"raster.vehicles": "some"}, r"raster.vehicles = 'some' is out of range \(allowed: agents, all\)"),
    ({"sim.collision_mingap_factor": 2}, r"sim.collision_mingap_factor = 2.0 is out of range \(allowed: 0..1\)"),
])
def test_bad_event_sampling_and_raster_settings_name_the_key_and_limit(overrides, match):
    with pytest.raises(ConfigError, match=match):
        load_config("default", overrides=overrides)


def test_events_can_be_turned_off():
    cfg = load_config("default", overrides={"events.brake_rate": 0, "events.cut_in_rate": 0})
    assert cfg.events.brake_rate == 0 and cfg.fingerprint() != load_config("default").fingerprint()


def test_a_config_file_is_read_with_bounds(tmp_path):
    for text, match in (("{\"seed\": " + "9" * 5000 + "}", "a number too long to read"),
                        ("[" * 200 + "]" * 200, "JSON nested more than 64 deep")):
        f = tmp_path / "c.json"
        f.write_text(text)
        with pytest.raises(ConfigError, match=f"cannot read config {f}: {match}"):
            load_config("tiny", str(f))
    with pytest.raises(ConfigError, match="cannot read config /dev/zero: not a regular file"):
        load_config("tiny", "/dev/zero")


def test_a_partial_config_cannot_drop_a_split_silently(tmp_path):
    f = tmp_path / "c.json"
    f.write_text(json.dumps({"splits": [{"name": "train", "seeds": [5], "samples_per_partition": 3}]}))
    with pytest.raises(ConfigError, match=r"its 'splits' list leaves out the preset's eval split, which would drop "
                                          r"it; to change a split give only what changes, by name"):
        load_config("tiny", str(f))
    f.write_text(json.dumps({"splits": {"train": {"samples_per_partition": 3}}}))  # by name: eval is kept
    cfg = load_config("tiny", str(f))
    assert [s.name for s in cfg.splits] == ["train", "eval"] and cfg.splits[0].samples_per_partition == 3
    assert cfg.splits[1] == get_preset("tiny").splits[1]
    both = [{"name": "train", "seeds": [5], "samples_per_partition": 3}, {"name": "eval", "seeds": [6]}]
    f.write_text(json.dumps({"splits": both}))  # every split listed: the list replaces them
    assert [s.seeds for s in load_config("tiny", str(f)).splits] == [(5,), (6,)]


@pytest.mark.parametrize("key, value, allowed", [
    ("labels.mass", 1e308, "> 0 and <= 100000"), ("ghosts.speed_sigma", 1e308, "0..100"),
    ("ghosts.accel_sigma", 1e300, "0..100"), ("ghosts.yaw_rate_sigma", 1e308, "0..10"),
    ("raster.vehicle_length", 1e308, "> 0 and <= 30 m"), ("raster.meters_per_pixel", 1e-300, "0.01..10 m/px"),
])
def test_values_that_would_make_labels_inf_or_nan_are_refused(key, value, allowed):
    """A build once exited 0 with such a setting and wrote NaN labels that its own validate then refused."""
    with pytest.raises(ConfigError, match=rf"^{re.escape(key)} = .* is out of range \(allowed: {re.escape(allowed)}\)"):
        get_preset("tiny").with_overrides({key: value})
