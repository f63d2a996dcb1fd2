"""rlrn_model/dagger.py: a DAgger round on tiny: its dataset validates, its labels are the expert's in the
states the mixture drove into, the aggregate trains a run, a rerun keeps every byte, bad input is one line."""

from __future__ import annotations

import hashlib
import json
import pathlib
import re
from collections import defaultdict

import pytest

from rlrn_data.reader import open_dataset
from rlrn_data.validate import validate_dataset
from rlrn_model import cli
from rlrn_model.dagger import ROLLOUT_SEED, dagger
from rlrn_model.errors import ConfigError


@pytest.fixture(scope="module")
def one_round(tiny_run, tmp_path_factory):
    out = tmp_path_factory.mktemp("dagger")
    state = dagger(tiny_run, 1, beta0=0.5, out=out, samples=4, workers=1, device="cpu",
                   cache=str(out / "cache"), progress=False)
    return out, state


def _shards(root):
    m = json.loads((root / "manifest.json").read_text())
    return sorted((s["path"], s["sha256"]) for s in m["shards"])


def _run_json(out, r):
    """The run.json of round ``r`` (its run folder as dagger.json names it)."""
    run = pathlib.Path(r["run"])
    return json.loads((run if run.is_absolute() else out / run).joinpath("run.json").read_text())


def test_a_round_records_a_valid_dataset_of_the_mixtures_states(one_round, tiny_run):
    out, state = one_round
    (r,) = state["rounds"]
    data = open_dataset(r["data"])
    assert validate_dataset(r["data"])["rows"] == 4 * len(data.config.splits[0].partitions)
    ro = data.config.rollout
    assert (ro.round, ro.beta, ro.run) == (1, 0.5, str(tiny_run.resolve())) and len(ro.checkpoint) == 64
    assert data.config.splits[0].seeds[0] == ROLLOUT_SEED + 100 and [s.name for s in data.config.splits] == ["train"]
    steps = defaultdict(int)
    for job in data.manifest["jobs"]:
        for k, v in job["rollout"].items():
            steps[k] += v
    assert steps["policy"] > 0 and steps["expert"] > 0  # beta 0.5: both drove
    assert "DAgger round 1" in (r["data"] and (open_dataset(r["data"]).root / "README.md").read_text())


def test_a_round_records_what_the_policy_that_drove_it_does_on_its_rows(one_round, tiny_run):
    from rlrn_model.models import get_spec
    from rlrn_model.own_states import own_states_record

    out, state = one_round
    (r,) = state["rounds"]
    data = open_dataset(r["data"])
    n_v = max(get_spec(state["model"]).n_normal)
    rec = r["policy_on_these_states"]
    assert rec["rows"] == 4 * sum(1 for k, _ in data.partitions("train") if k == n_v) > 0
    assert rec == own_states_record(tiny_run, data, n_v, device="cpu")  # the run that drove, on the round's rows
    assert json.loads((out / f"{state['model']}-{tiny_run.name}" / "dagger.json").read_text())["rounds"][0][
        "policy_on_these_states"] == rec


def test_a_resumed_round_keeps_its_record_unless_its_rows_or_policy_changed(tiny_run, tmp_path):
    kw = dict(out=tmp_path, samples=4, workers=1, device="cpu", cache=str(tmp_path / "cache"), progress=False)
    state = dagger(tiny_run, 1, **kw)
    path = tmp_path / f"{state['model']}-{tiny_run.name}" / "dagger.json"
    kept = json.loads(path.read_text())
    kept["rounds"][0]["policy_on_these_states"]["rows"] = -1  # a mark: computed again, it would be the rows
    path.write_text(json.dumps(kept))
    assert dagger(tiny_run, 1, **kw)["rounds"][0]["policy_on_these_states"]["rows"] == -1
    kept["rounds"][0]["data_content"] = "other"
    path.write_text(json.dumps(kept))
    again = dagger(tiny_run, 1, **kw)["rounds"][0]["policy_on_these_states"]
    assert again == state["rounds"][0]["policy_on_these_states"]


def test_a_rounds_labels_are_the_experts_decision_in_the_recorded_state(one_round, tiny_cfg, replay_expert):
    out, state = one_round
    assert replay_expert(state["rounds"][0]["data"], tiny_cfg) >= 2


def test_the_aggregate_pools_the_runs_dataset_and_the_round_and_trains_a_run(one_round, tiny_dataset):
    out, state = one_round
    (r,) = state["rounds"]
    agg = open_dataset(r["aggregate"])
    base, data = open_dataset(tiny_dataset), open_dataset(r["data"])
    assert agg.count("train") == base.count("train") + data.count("train") and agg.count("eval") == base.count("eval")
    assert [x["content"] for x in agg.manifest["merged_from"]] == [base.content_id, data.content_id]
    run = _run_json(out, r)
    assert run["status"] == "finished" and run["dataset"]["content"] == agg.content_id


def test_drive_knows_each_runs_dagger_round_from_its_training_data(one_round, tiny_run, tmp_path):
    from rlrn_model.drive import dagger_round

    out, state = one_round
    (r,) = state["rounds"]
    run = _run_json(out, r)
    assert dagger_round(run) == {"round": 1, "beta": 0.5}
    assert dagger_round(json.loads((tiny_run / "run.json").read_text())) == {"round": 0, "beta": 1.0}
    gone = {**run, "dataset": {**run["dataset"], "root": str(tmp_path / "gone")}}
    assert dagger_round(gone) is None  # the training data is not there: unknown, not guessed
    other = {**run, "dataset": {**run["dataset"], "content": "0" * 16, "fingerprint": "0" * 16}}
    assert dagger_round(other) is None  # the folder now holds other data


def test_a_runs_round_is_found_from_any_folder_and_an_odd_rollout_is_unknown(one_round, tmp_path, monkeypatch):
    """fit records a relative dataset root: a drive started in another folder once lost every round."""
    import shutil

    from rlrn_model.drive import dagger_round

    out, state = one_round
    (r,) = state["rounds"]
    run = _run_json(out, r)
    agg = pathlib.Path(r["aggregate"])
    (tmp_path / "here").mkdir()
    shutil.copytree(agg, tmp_path / "here" / "data" / "agg")
    rel = {**run, "run_dir": "runs/m/round-1", "dataset": {**run["dataset"], "root": "data/agg"}}
    monkeypatch.chdir(tmp_path)  # neither where fit ran nor the dataset's folder
    assert dagger_round(rel, tmp_path / "here" / "runs" / "m" / "round-1") == {"round": 1, "beta": 0.5}
    assert dagger_round(rel, None) is None  # without the run folder: not found, not guessed
    manifest = tmp_path / "here" / "data" / "agg" / "manifest.json"
    m = json.loads(manifest.read_text())
    for odd in (True, None, "1", 0, 99):
        m["merged_from"][1]["rollout"]["round"] = odd
        manifest.write_text(json.dumps(m))
        assert dagger_round(rel, tmp_path / "here" / "runs" / "m" / "round-1") is None, odd


def test_the_cli_resumes_a_finished_round_and_prints_the_drive_that_compares_the_rounds(one_round, tiny_run,
                                                                                         tiny_dataset, capsys):
    import shlex

    out, state = one_round
    argv = ["-q", "dagger", "--run", str(tiny_run), "--rounds", "1", "--samples", "4", "--workers", "1", "--out",
            str(out), "--cache", str(out / "cache"), "--device", "cpu"]
    assert cli.main(argv) == 0
    printed = capsys.readouterr().out.splitlines()
    assert printed[1].startswith(f"  the policy that drove it ({tiny_run}), on its rows: mean brake beside a real car "
                                 "close ahead at >= 10 m/s")
    line = printed[-1]
    words = shlex.split(line.split(": ", 1)[1])
    assert words[:2] == ["rlrn-train", "drive"] and words[-2] == "--data"
    assert [w for i, w in enumerate(words) if i and words[i - 1] == "--run"] == [str(tiny_run), state["rounds"][0]["run"]]
    assert pathlib.Path(words[-1]).resolve() == pathlib.Path(tiny_dataset).resolve()


def test_a_rerun_keeps_every_byte_and_another_folder_gets_the_same_bytes(one_round, tiny_run, tmp_path):
    out, state = one_round
    (r,) = state["rounds"]
    def content():  # every file but a build's own bookkeeping (.rlrn/build.json names the latest build)
        return {p: hashlib.sha256(p.read_bytes()).hexdigest() for p in out.rglob("*")
                if p.is_file() and ".rlrn" not in p.parts}

    before = content()
    again = dagger(tiny_run, 1, beta0=0.5, out=out, samples=4, workers=1, device="cpu", cache=str(out / "cache"),
                   progress=False)
    assert again == state
    assert content() == before
    other = dagger(tiny_run, 1, beta0=0.5, out=tmp_path, samples=4, workers=1, device="cpu",
                   cache=str(tmp_path / "cache"), progress=False)
    import pathlib

    assert _shards(pathlib.Path(other["rounds"][0]["data"])) == _shards(pathlib.Path(r["data"]))


@pytest.mark.parametrize("argv, message", [
    (["--rounds", "0"], "--rounds 0 is out of range (allowed: 1 to 20)"),
    (["--rounds", "21"], "--rounds 21 is out of range (allowed: 1 to 20)"),
    (["--beta0", "1.5"], "--beta0 1.5 is out of range (allowed: [0, 1])"),
    (["--samples", "0"], "--samples 0 is out of range"),
    (["--sample-interval", "0.3"], "--sample-interval 0.3 is not allowed: a multiple of the dataset's history "
                                   "interval (0.2 s) from 0.2 to 600 s"),
    (["--sample-interval", "0"], "--sample-interval 0 is not allowed"),
    (["--sample-interval", "nan"], "--sample-interval nan is not allowed"),
    (["--critical-interval", "0.5"], "--critical-interval 0.5 is not allowed: a multiple of the dataset's history "
                                     "interval (0.2 s) from 0.2 s to below the rollouts' regular interval of 5 s "
                                     "(--sample-interval)"),
    (["--critical-interval", "2", "--sample-interval", "2"], "--critical-interval 2 is not allowed: a multiple of the "
                                                             "dataset's history interval (0.2 s) from 0.2 s to below "
                                                             "the rollouts' regular interval of 2 s"),
    (["--rollout-ghosts", "on"], "--rollout-ghosts 'on' is not allowed (allowed: none, tracks)"),
    (["--ghost-rate", "0.5"], "--ghost-rate set the ghost tracks of the rollouts: give --rollout-ghosts tracks"),
    (["--ghost-life", "3", "--ghost-rate", "1"], "--ghost-rate and --ghost-life set the ghost tracks of the rollouts"),
    (["--rollout-ghosts", "tracks", "--ghost-rate", "0"], "--ghost-rate 0 is out of range (allowed: > 0 per s, finite)"),
    (["--rollout-ghosts", "tracks", "--ghost-life", "inf"], "--ghost-life inf is out of range (allowed: > 0 s, finite)"),
    (["--row-weight", "rows"], "--row-weight 'rows' is not allowed (allowed: equal, time)"),
])
def test_bad_dagger_settings_are_one_line_naming_the_range(tiny_run, tmp_path, capsys, argv, message):
    assert cli.main(["-q", "dagger", "--run", str(tiny_run), "--out", str(tmp_path / "d"), *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"rlrn-train: error: {message}"] or (len(err) == 1 and message in err[0]), err
    assert not (tmp_path / "d").exists()


def test_a_round_with_its_own_intervals_records_them_and_merges_with_the_runs_dataset(tiny_run, tmp_path):
    """--sample-interval and --critical-interval: the round's dataset holds them (rollout.sample_interval and
    rollout.critical_interval, its card), dagger.json names them, and the round still merges with D_0 (the
    intervals are the rollouts', not the dataset's settings)."""
    state = dagger(tiny_run, 1, out=tmp_path, samples=4, workers=1, device="cpu", cache=str(tmp_path / "c"),
                   progress=False, sample_interval=2.0, critical_interval=1.0)
    (r,) = state["rounds"]
    data = open_dataset(r["data"])
    assert state["sample_interval"] == 2.0 and data.config.rollout.sample_interval == 2.0
    assert state["critical_interval"] == 1.0 and data.config.rollout.critical_interval == 1.0
    assert data.config.scene_interval == 2.0 != data.config.sampling.sample_interval
    assert data.config.critical_interval == 1.0 != data.config.sampling.critical_every * 0.2
    card = (data.root / "README.md").read_text()
    assert "A regular scene every 2 s per ego" in card and "A critical scene every 1 s per ego" in card
    pooled = open_dataset(r["aggregate"])
    assert validate_dataset(r["aggregate"]) and pooled.config.rollout.sample_interval == 0.0
    assert pooled.config.rollout.critical_interval == 0.0
    # each input's own intervals, for train.row_weight "time": D_0's (1 s, 0.2 s), the round's (2 s, 1 s)
    assert [(iv.regular, iv.critical) for iv in pooled.scene_intervals()] == [(1.0, 0.2), (2.0, 1.0)]
    assert pooled.scene_intervals()[1].seeds == tuple(r["seeds"])
    assert "(round 1, beta 0.5, a regular scene every 2 s per ego, a critical scene every 1 s)" in (
        pooled.root / "README.md").read_text()
    # another interval into the same --out: dagger.json's settings refuse it naming the option; without that
    # file (a folder of before it was written early), the round's data refuses it naming the setting
    for regular, critical, option, named in (
            (None, 1.0, "--sample-interval 2, this command asks for 5", "rollout.sample_interval = 2.0, this command "
                                                                         "asks for 5.0"),
            (2.0, None, "--critical-interval 1, this command asks for 0.2", "rollout.critical_interval = 1.0, this "
                                                                             "command asks for (the dataset's)"),
            (2.0, 0.6, "--critical-interval 1, this command asks for 0.6", "rollout.critical_interval = 1.0, this "
                                                                            "command asks for 0.6")):
        with pytest.raises(ConfigError, match=rf"was started with {re.escape(option)}; rerun it with the"):
            dagger(tiny_run, 1, out=tmp_path, samples=4, workers=1, device="cpu", cache=str(tmp_path / "c"),
                   progress=False, sample_interval=regular, critical_interval=critical)
        (state_file,) = tmp_path.glob("*/dagger.json")
        held = state_file.read_text()
        state_file.unlink()
        with pytest.raises(ConfigError, match=rf"round-1/data was made with {re.escape(named)}; rerun it with the"):
            dagger(tiny_run, 1, out=tmp_path, samples=4, workers=1, device="cpu", cache=str(tmp_path / "c"),
                   progress=False, sample_interval=regular, critical_interval=critical)
        state_file.write_text(held)
    assert open_dataset(r["data"]).content_id == data.content_id


def test_a_critical_interval_is_read_as_a_whole_number_of_history_intervals(tiny_cfg):
    """--critical-interval: none given or the dataset's own is 0 (the dataset's sampling.critical_every), a
    multiple carries no float noise, and one off the history grid or out of range is refused."""
    from rlrn_model.dagger import check_critical_interval

    assert check_critical_interval(None, tiny_cfg, 5.0) == 0.0 == check_critical_interval(0.2000000001, tiny_cfg, 5.0)
    assert check_critical_interval(0.6, tiny_cfg, 5.0) == 0.6 and check_critical_interval(1, tiny_cfg, 5.0) == 1.0
    assert check_critical_interval(4.8, tiny_cfg, 5.0) == 4.8
    off = tiny_cfg.with_overrides({"sampling.critical_every": 0})
    assert check_critical_interval(0.2, off, 5.0) == 0.2  # turns critical sampling on in rollouts of a dataset without
    for bad in (1e-7, 0.1, 5.0, 8.0, 600.2, float("nan"), float("inf"), -0.2, 0, 0.2000005):
        with pytest.raises(ConfigError, match=r"--critical-interval .* is not allowed: a multiple of the dataset's "
                                              r"history interval \(0.2 s\) from 0.2 s to below the rollouts' regular "
                                              r"interval of 5 s \(--sample-interval\)"):
            check_critical_interval(bad, tiny_cfg, 5.0)
    with pytest.raises(ConfigError, match=r"^--critical-interval 0.2000005 is not allowed"):  # shown as given
        check_critical_interval(0.2000005, tiny_cfg, 5.0)


def test_a_sample_interval_is_read_as_a_whole_number_of_history_intervals(tiny_cfg):
    """The same schedule written differently is the same setting (and fingerprint): the dataset's own is 0, a
    multiple carries no float noise, and one below a history interval is refused, not taken for the dataset's."""
    from rlrn_model.dagger import check_sample_interval

    assert check_sample_interval(None, tiny_cfg) == 5.0  # the default
    assert check_sample_interval(1.0000000001, tiny_cfg) == 0.0 == check_sample_interval(1, tiny_cfg)
    longer = tiny_cfg.with_overrides({"sampling.sample_interval": 8.0})
    assert check_sample_interval(None, longer) == 0.0  # a dataset that samples less often keeps its own
    assert check_sample_interval(0.6, tiny_cfg) == 0.6 and check_sample_interval(599.8, tiny_cfg) == 599.8
    assert check_sample_interval(2, tiny_cfg) == 2.0
    for bad in (1e-7, 0.1, 600.2, float("inf"), -0.2):
        with pytest.raises(ConfigError, match=r"--sample-interval .* is not allowed: a multiple of the dataset's "
                                              r"history interval \(0.2 s\) from 0.2 to 600 s"):
            check_sample_interval(bad, tiny_cfg)


def test_a_round_whose_rollouts_sample_less_often_says_so_and_one_that_samples_more_often_too(tiny_cfg, tmp_path):
    from rlrn_data.card import render_card
    from rlrn_model.dagger import round_config

    for interval, word in ((2.0, "more"), (0.6, "less")):
        cfg = round_config(tiny_cfg, 1, 0.5, tmp_path / "run", "ab" * 32, None, 3, interval)
        line = next(x for x in render_card(cfg, [], {"scenario": {"name": "tiny", "sumocfg": "t.sumocfg"},
                                                     "versions": {}}).splitlines() if "DAgger round 1" in x)
        assert f"A regular scene every {interval:g} s per ego" in line and f"rows cover {word} of the policy's" in line


def test_rlrn_data_build_refuses_a_rollout_config(tmp_path, capsys):
    from rlrn_data.cli import main

    assert main(["-q", "build", "--preset", "tiny", "--out", str(tmp_path / "o"), "--set", "rollout.run=r",
                 "--set", "rollout.checkpoint=abc"]) == 2
    assert "is made by `rlrn-train dagger`" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_a_quiet_dagger_trains_quietly_whatever_the_run_was_trained_with(tiny_run, tmp_path):
    """The round's fit takes the run's settings, but not its progress bars (a run fitted with bars once
    filled a quiet dagger's log with them)."""
    import shutil

    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    rec = json.loads((run / "run.json").read_text())
    rec["config"]["train"]["progress"] = True
    rec["config"]["train"]["missed_brake_weight"] = 3.0  # and its other settings, such as this one, are kept
    (run / "run.json").write_text(json.dumps(rec))
    state = dagger(run, 1, out=tmp_path / "d", samples=2, workers=1, device="cpu", cache=str(tmp_path / "c"),
                   progress=False)
    import pathlib

    got = json.loads((pathlib.Path(state["rounds"][0]["run"]) / "run.json").read_text())
    assert got["config"]["train"]["progress"] is False and got["config"]["train"]["missed_brake_weight"] == 3.0


def test_row_weight_time_reaches_every_rounds_fit_and_a_resume_with_another_is_refused(tiny_run, tmp_path, capsys):
    """--row-weight time: each round's fit weighs its rows by the time they stand for (train.row_weight), the
    aggregate holds each input's intervals for it, and dagger.json names the setting; without the option the
    run's own (equal) is kept, and a rerun into the folder with another is refused naming the option."""
    import pathlib

    out = tmp_path / "d"
    state = dagger(tiny_run, 1, out=out, samples=2, workers=1, device="cpu", cache=str(tmp_path / "c"),
                   progress=False, row_weight="time")
    got = json.loads((pathlib.Path(state["rounds"][0]["run"]) / "run.json").read_text())
    assert got["config"]["train"]["row_weight"] == "time" and state["row_weight"] == "time"
    assert [(iv.regular, iv.critical) for iv in open_dataset(state["rounds"][0]["aggregate"]).scene_intervals()] == [
        (1.0, 0.2), (5.0, 0.2)]
    argv = ["-q", "dagger", "--run", str(tiny_run), "--out", str(out), "--samples", "2", "--workers", "1",
            "--device", "cpu", "--cache", str(tmp_path / "c")]
    assert cli.main(argv) == 2
    assert "was started with --row-weight time, this command asks for equal" in capsys.readouterr().err
    assert cli.main([*argv, "--row-weight", "time"]) == 0  # the finished round, kept
    plain = dagger(tiny_run, 1, out=tmp_path / "e", samples=2, workers=1, device="cpu", cache=str(tmp_path / "c"),
                   progress=False)
    assert plain["row_weight"] == "equal"
    got = json.loads((pathlib.Path(plain["rounds"][0]["run"]) / "run.json").read_text())
    assert got["config"]["train"]["row_weight"] == "equal"


def test_a_damaged_round_is_redone_and_a_users_file_is_left_alone(tiny_run, tmp_path):
    """A round whose shard, aggregate or checkpoint was damaged is made again on the rerun, to the same bytes;
    a file of the user's beside the rounds is never touched."""
    import pathlib

    kw = dict(beta0=0.5, out=tmp_path, samples=4, workers=1, device="cpu", cache=str(tmp_path / "c"), progress=False)
    (r,) = dagger(tiny_run, 1, **kw)["rounds"]
    data, agg, run = (pathlib.Path(r[k]) for k in ("data", "aggregate", "run"))
    want = (_shards(data), (run / "best.safetensors").read_bytes())
    mine = run.parent.parent.parent / "notes.txt"
    mine.write_text("mine")
    for victim in (next((data / "data").rglob("*.parquet")), next((agg / "data").rglob("*.parquet")),
                   run / "best.safetensors"):
        blob = bytearray(victim.read_bytes())
        blob[len(blob) // 2] ^= 0xFF
        victim.write_bytes(bytes(blob))
        assert dagger(tiny_run, 1, **kw)["rounds"] == [r]
        assert validate_dataset(data) and validate_dataset(agg)
        assert (_shards(data), (run / "best.safetensors").read_bytes()) == want, victim
    assert mine.read_text() == "mine"


def test_a_run_whose_dataset_settings_changed_is_refused_naming_the_setting(tiny_run, tmp_path, capsys):
    import shutil

    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    rec = json.loads((run / "run.json").read_text())
    rec["dataset"]["inputs"]["raster.meters_per_pixel"] = 0.25
    (run / "run.json").write_text(json.dumps(rec))
    assert cli.main(["-q", "dagger", "--run", str(run), "--out", str(tmp_path / "d"), "--device", "cpu"]) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "trained with raster.meters_per_pixel = 0.25" in err[0], err
    assert not (tmp_path / "d").exists()


def test_a_rounds_rollouts_are_the_mixtures_without_the_datasets_perturbation(tiny_cfg, tmp_path):
    """D_0 recorded with DART's noise (perturb): a round's rollouts are driven by the mixture alone."""
    from rlrn_model.dagger import round_config

    base = tiny_cfg.with_overrides({"perturb.share": 0.25})
    cfg = round_config(base, 1, 0.5, tmp_path / "run", "ab" * 32, None, 3)
    assert cfg.perturb.share == 0.0 and "perturb" not in cfg.to_dict()
    assert cfg.rollout.round == 1 and cfg.rollout.beta == 0.5


def test_rollout_ghosts_reach_the_rounds_config_and_its_control(tiny_cfg, tmp_path):
    """--rollout-ghosts tracks: the round's dataset settings say so (rollout.ghosts, so its fingerprint differs)
    and its control gives the egos the ghost tracks `drive` judges the policy with (the loop's defaults)."""
    import dataclasses
    from types import SimpleNamespace

    from rlrn_data.loop import LoopConfig
    from rlrn_model import dagger as dg

    clean = dg.round_config(tiny_cfg, 1, 0.5, tmp_path / "run", "ab" * 32, None, 3)
    tracks = dg.round_config(tiny_cfg, 1, 0.5, tmp_path / "run", "ab" * 32, None, 3, ghosts="tracks")
    assert clean.rollout.ghosts == "none" and tracks.rollout.ghosts == "tracks"
    assert tracks.fingerprint() != clean.fingerprint()
    made = {}

    class FakeControl:
        def __init__(self, policy, beta, seed, segment, neighbours, ghosts=None):
            made["ghosts"] = ghosts

    import rlrn_data.drivers as drivers
    import rlrn_model.checkpoint as checkpoint
    import rlrn_model.drive as drive

    mp = pytest.MonkeyPatch()
    try:
        mp.setattr(drivers, "MixtureControl", FakeControl)
        mp.setattr(checkpoint, "read_meta", lambda path: {"sha256": "ab" * 32})
        mp.setattr(drive, "Policy", lambda run, cfg, device: None)
        dg.make_control(SimpleNamespace(seed=1), tracks)
        assert made["ghosts"] == LoopConfig().ghosts  # the defaults are the loop's
        faster = dg.round_config(tiny_cfg, 1, 0.5, tmp_path / "run", "ab" * 32, None, 3, ghosts="tracks",
                                 ghost_tracks={"ghost_rate": 0.5})
        assert faster.to_dict()["rollout"]["ghost_rate"] == 0.5 and faster.fingerprint() != tracks.fingerprint()
        dg.make_control(SimpleNamespace(seed=1), faster)
        assert made["ghosts"] == dataclasses.replace(LoopConfig().ghosts, rate=0.5)
        dg.make_control(SimpleNamespace(seed=1), clean)
        assert made["ghosts"] is None
    finally:
        mp.undo()


def test_a_folder_started_with_other_settings_is_refused_naming_the_option(tiny_run, tmp_path, capsys, monkeypatch):
    """dagger.json is written with the command's settings before the first round's build, so a round
    interrupted during its build (hours on `default`) is not resumed with others; a dagger.json of before
    the setting is read with its default (none)."""
    import rlrn_data.build as build

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(build, "build_dataset", interrupted)
    out = tmp_path / "d"
    with pytest.raises(KeyboardInterrupt):
        dagger(tiny_run, 1, out=out, samples=4, workers=1, device="cpu", progress=False, rollout_ghosts="tracks")
    (state,) = out.glob("*/dagger.json")
    held = json.loads(state.read_text())
    assert held["rollout_ghosts"] == "tracks" and held["samples"] == 4 and held["rounds"] == []
    before = sorted(p.relative_to(out) for p in out.rglob("*"))
    argv = ["-q", "dagger", "--run", str(tiny_run), "--out", str(out), "--samples", "4", "--workers", "1"]
    assert cli.main(argv) == 2
    assert capsys.readouterr().err.strip() == (
        f"rlrn-train: error: {state.parent} was started with --rollout-ghosts tracks, this command asks for none; "
        f"rerun it with the options it was started with, remove {state.parent} to start again, or give another --out")
    assert cli.main([*argv[:-4], "--samples", "5", "--rollout-ghosts", "tracks"]) == 2
    assert "was started with --samples 4, this command asks for 5" in capsys.readouterr().err
    assert sorted(p.relative_to(out) for p in out.rglob("*")) == before  # nothing touched
    del held["rollout_ghosts"], held["samples"]  # as an earlier version wrote it
    state.write_text(json.dumps(held))
    assert cli.main([*argv, "--rollout-ghosts", "tracks"]) == 2
    assert "was started with --rollout-ghosts none, this command asks for tracks" in capsys.readouterr().err


def test_a_round_made_with_other_ghosts_is_refused_showing_the_value_to_give():
    from rlrn_model.dagger import _shown

    assert _shown(None, "rollout.ghosts") == "'none'"  # left out of the config while it is the default
    assert _shown(None, "rollout.ghost_rate") == "0.2"
    assert _shown(None, "rollout.sample_interval") == "(the dataset's)"
    assert _shown("tracks", "rollout.ghosts") == "'tracks'"
