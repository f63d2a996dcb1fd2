"""rlrn_model/cli.py: commands end to end on synthetic data; bad input is one line and an exit code by kind."""

from __future__ import annotations

import pytest

from rlrn_model import cli


@pytest.fixture()
def fake_reader(monkeypatch, synthetic_dataset):
    def open_dataset(path, verify=True):
        if path == "missing":
            from rlrn_data.errors import DatasetError
            raise DatasetError("missing: no such dataset folder")
        return synthetic_dataset
    monkeypatch.setattr(cli, "_open_dataset", open_dataset)


def _one_line_error(capsys, match):
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("rlrn-train: error: ") and match in err[-1], err


@pytest.mark.parametrize("argv, progress", [(["-q", "fit"], False), (["fit", "-q"], False), (["fit"], None),
                                             (["-q", "fit", "--set", "train.progress=true"], True)])
def test_a_quiet_fit_shows_no_progress_bars(monkeypatch, argv, progress):
    """The quick and paper presets show tqdm bars; -q (before or after the command) turns them off, unless
    --set says otherwise."""
    import rlrn_model.train as train

    seen = {}

    def fit(model, dataset, preset, **kw):
        seen.update(kw["overrides"])
        return {"run_dir": "r", "best": {"epoch": 1, "val_loss": 0.1, "val_mAcc": 0.5}, "stages": {}}

    monkeypatch.setattr(train, "fit", fit)
    monkeypatch.setattr(cli, "_open_dataset", lambda path, verify: None)
    assert cli.main([*argv, "--model", "cil-net", "--data", "d"]) == 0
    assert seen.get("train.progress") is progress


def test_fit_then_predict(fake_reader, tmp_path, capsys):
    args = ["fit", "--model", "cil-net", "--data", "d", "--preset", "tiny", "--out", str(tmp_path / "runs"),
            "--cache", str(tmp_path / "cache"), "--device", "cpu", "--set", "train.imitation.epochs=1", "-q"][:-1]
    assert cli.main(["-q", *args]) == 0
    run = next((tmp_path / "runs" / "cil-net").iterdir())
    assert "best epoch 1" in capsys.readouterr().out
    assert cli.main(["predict", "--run", str(run), "--data", "d", "--out", str(tmp_path / "p.parquet"),
                     "--device", "cpu"]) == 0
    assert (tmp_path / "p.parquet").is_file()
    assert cli.main(["-q", *args]) == 2  # the run exists and --resume was not given
    _one_line_error(capsys, "--resume")


@pytest.mark.parametrize("argv, code, match", [
    (["fit", "--model", "nope", "--data", "d"], 2, "unknown model 'nope' (known: baseline"),
    (["fit", "--model", "rlrn-t", "--data", "missing"], 3, "no such dataset folder"),
    (["fit", "--model", "rlrn-t", "--data", "d", "--preset", "huge"], 2, "unknown preset 'huge'"),
    (["fit", "--model", "rlrn-t", "--data", "d", "--set", "train.epochs=3"], 2, "unknown setting 'train.epochs'"),
    (["predict", "--run", "no/such/run", "--data", "d", "--out", "p.parquet"], 3, "no such run folder"),
    (["fit", "--model", "rlrn-t", "--data", "d", "--run-id", "../../x"], 2, "--run-id '../../x': a run id is one folder"),
    (["fit", "--model", "rlrn-t", "--data", "d", "--run-id", "/tmp/x"], 2, "--run-id '/tmp/x': a run id is one folder"),
    (["fit", "--model", "rlrn-t", "--data", "d", "--run-id", ".."], 2, "it names no folder"),
    (["predict", "--run", "r", "--data", "d", "--out", "p.csv"], 2, "predictions are written to a .parquet file"),
])
def test_bad_input_is_one_line_with_its_exit_code(fake_reader, tmp_path, capsys, argv, code, match, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert cli.main(["-q", *argv]) == code
    assert not (tmp_path / "runs").exists() and not any(tmp_path.parent.glob("x"))
    _one_line_error(capsys, match)


def test_models_lists_the_registry(capsys):
    assert cli.main(["models"]) == 0
    out = capsys.readouterr().out
    assert "rlrn-t" in out and "cil-net" in out and "N_g=[0, 1, 2]" in out


def test_quiet_after_the_subcommand_and_version(capsys):
    assert cli.main(["models", "-q"]) == 0 and cli.main(["-q", "models"]) == 0
    capsys.readouterr()
    with pytest.raises(SystemExit) as e:
        cli.main(["--version"])
    assert e.value.code == 0 and capsys.readouterr().out.startswith("rlrn-train 0.")
    import rlrn

    assert rlrn.__version__.startswith("0.")


def _flip(shard):
    """Flip a byte of the Parquet footer's metadata: the size stays, the sha256 and the structure break."""
    data = bytearray(shard.read_bytes())
    footer = int.from_bytes(data[-8:-4], "little")
    data[len(data) - 8 - footer // 2] ^= 0xFF
    shard.write_bytes(bytes(data))


def test_fit_and_predict_refuse_a_corrupted_shard(tiny_run, tiny_copy, tmp_path, capsys):
    """A flipped byte once trained to exit 0: fit and predict now stop with exit 3 and one line naming the
    shard, and write nothing."""
    _flip(next(tiny_copy.glob("data/train/*/*.parquet")))
    _flip(next(tiny_copy.glob("data/eval/*/*.parquet")))
    capsys.readouterr()
    assert cli.main(["-q", "fit", "--model", "cil-net", "--data", str(tiny_copy), "--preset", "tiny", "--out",
                     str(tmp_path / "runs"), "--cache", str(tmp_path / "cache"), "--device", "cpu"]) == 3
    _one_line_error(capsys, "the manifest says")
    assert not list((tmp_path / "runs").rglob("*.json"))
    assert cli.main(["predict", "--run", str(tiny_run), "--data", str(tiny_copy), "--out",
                     str(tmp_path / "p.parquet"), "--device", "cpu"]) == 3
    _one_line_error(capsys, "(altered); run `rlrn-data validate")
    assert not (tmp_path / "p.parquet").exists()
    # unchecked, this flip breaks the shard's Parquet structure: still one line, never a traceback
    assert cli.main(["-q", "predict", "--run", str(tiny_run), "--data", str(tiny_copy), "--out",
                     str(tmp_path / "p.parquet"), "--device", "cpu", "--no-verify"]) == 3
    _one_line_error(capsys, "cannot read shard")


URI = "outputs are written to a local folder; a URI is for datasets only"
NOT_UTF8 = "is not valid UTF-8"


@pytest.mark.parametrize("argv, what, why", [
    (["fit", "--model", "baseline", "--data", "d", "--out", "s3://AKID:Sekrit@b/runs?region=x"], "fit --out", URI),
    (["fit", "--model", "baseline", "--data", "d", "--cache", "gs://b/cache"], "fit --cache", URI),
    (["predict", "--run", "r", "--data", "d", "--out", "s3:/b/p.parquet"], "predict --out", URI),
    (["report", "--data", "d", "--out", "s3://b/reports"], "report --out", URI),
    (["drive", "--model", "rlrn-t", "--runs", "s3://b/runs"], "drive --runs", URI),
    # safetensors and pyarrow take UTF-8 names: a name of bytes such as \xff would fail half-way through
    (["fit", "--model", "baseline", "--data", "d", "--out", "\udcff"], "fit --out", NOT_UTF8),
    (["fit", "--model", "baseline", "--data", "d", "--cache", "c\udcfe"], "fit --cache", NOT_UTF8),
    (["report", "--data", "d", "--out", "\udcff"], "report --out", NOT_UTF8),
    (["drive", "--model", "rlrn-t", "--out", "\udcff"], "drive --out", NOT_UTF8),
])
def test_outputs_that_cannot_be_written_here_are_refused_before_any_work(argv, what, why, tmp_path, monkeypatch,
                                                                          capsys):
    monkeypatch.chdir(tmp_path)
    assert cli.main(argv) == 3
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"rlrn-train: error: {what} " in err and why in err, err
    assert "Sekrit" not in err
    assert list(tmp_path.iterdir()) == []  # no folder named s3: or \xff here


def test_fit_and_report_refuse_a_dataset_of_the_carla_rule_expert(tiny_copy, tmp_path, capsys):
    """Schema 3 was the CARLA-rule expert's: fit and report say so in one line (exit 3) and write nothing."""
    import json

    m = json.loads((tiny_copy / "manifest.json").read_text())
    m["schema_version"] = 3
    (tiny_copy / "manifest.json").write_text(json.dumps(m))
    capsys.readouterr()
    assert cli.main(["-q", "fit", "--model", "baseline", "--data", str(tiny_copy), "--preset", "tiny", "--out",
                     str(tmp_path / "runs"), "--cache", str(tmp_path / "cache"), "--device", "cpu"]) == 3
    _one_line_error(capsys, "schema version 3, this rlrn reads version 4: it was made by the CARLA-rule expert")
    assert cli.main(["-q", "report", "--data", str(tiny_copy), "--runs", str(tmp_path / "runs"), "--out",
                     str(tmp_path / "reports")]) == 3
    _one_line_error(capsys, "rebuild it with `rlrn-data build`")
    assert not (tmp_path / "runs").exists() or not list((tmp_path / "runs").rglob("*.json"))
    assert not (tmp_path / "reports").exists()


@pytest.mark.parametrize("argv, code, match", [
    (["fit", "--model", "baseline", "--data", "DATA", "--out", ""], 2, "fit --out '': give a folder name"),
    (["fit", "--model", "baseline", "--data", "DATA", "--cache", ""], 2, "fit --cache '': give a folder name"),
    (["report", "--data", "DATA", "--runs", ""], 2, "report --runs '': give a folder name"),
    (["drive", "--data", "DATA", "--runs", "", "--model", "baseline"], 2, "drive --runs '': give a folder name"),
    (["fit", "--model", "baseline", "--data", "DATA", "--out", "DATA/data/runs"], 3,
     "fit --out DATA/data/runs lies inside the dataset folder DATA"),
    (["fit", "--model", "baseline", "--data", "DATA", "--cache", "DATA/cache"], 3,
     "fit --cache DATA/cache lies inside the dataset folder DATA"),
    (["report", "--data", "DATA", "--out", "DATA/reports"], 3, "report --out DATA/reports lies inside the dataset"),
])
def test_outputs_must_be_named_and_outside_every_dataset(tiny_copy, capsys, argv, code, match):
    """Runs, caches and reports inside a dataset once broke its readers; an empty --out was a traceback."""
    argv = [a.replace("DATA", str(tiny_copy)) for a in argv]
    before = sorted(p.relative_to(tiny_copy) for p in tiny_copy.rglob("*"))
    capsys.readouterr()
    assert cli.main(["-q", *argv]) == code
    _one_line_error(capsys, match.replace("DATA", str(tiny_copy)))
    assert sorted(p.relative_to(tiny_copy) for p in tiny_copy.rglob("*")) == before


@pytest.mark.parametrize("command", ["report", "drive"])
def test_an_out_that_is_a_file_is_one_line_and_exit_3(tiny_run, tiny_dataset, tmp_path, capsys, command):
    """report --out FILE used to end in NotADirectoryError; the file is left as it was."""
    blocker = tmp_path / "afile"
    blocker.write_text("mine")
    argv = ["-q", command, "--data", str(tiny_dataset), "--runs", str(tiny_run.parent.parent), "--out", str(blocker)]
    if command == "drive":
        argv += ["--model", "cil-net", "--episodes", "1", "--duration", "1", "--video", "0", "--device", "cpu"]
    capsys.readouterr()
    assert cli.main(argv) == 3
    _one_line_error(capsys, f"{command} --out: the report folder {blocker}/")
    assert blocker.read_text() == "mine"


@pytest.mark.parametrize("argv, match", [
    (["--device", "mps"], "unknown device 'mps' (use auto, cpu, cuda or cuda:N)"),
    (["--device", "meta"], "unknown device 'meta'"),
    (["--device", "cpu:5"], "unknown device 'cpu:5'"),
    (["--run-id", "x" * 300], "it has 300 characters, at most 100"),
])
def test_odd_devices_and_run_ids_are_one_line(tiny_dataset, tmp_path, capsys, argv, match):
    assert cli.main(["-q", "fit", "--model", "baseline", "--data", str(tiny_dataset), "--preset", "tiny", "--out",
                     str(tmp_path / "runs"), "--cache", str(tmp_path / "c"), *argv]) == 2
    _one_line_error(capsys, match)


def test_a_file_where_the_run_folder_goes_is_one_line(tiny_dataset, tmp_path, capsys):
    (tmp_path / "runs" / "baseline").mkdir(parents=True)
    (tmp_path / "runs" / "baseline" / "x").write_text("mine")
    assert cli.main(["-q", "fit", "--model", "baseline", "--data", str(tiny_dataset), "--preset", "tiny", "--out",
                     str(tmp_path / "runs"), "--cache", str(tmp_path / "c"), "--run-id", "x", "--device", "cpu"]) == 3
    _one_line_error(capsys, "cannot be a run folder")
    assert (tmp_path / "runs" / "baseline" / "x").read_text() == "mine"


def test_predict_refuses_a_split_the_dataset_has_not(tiny_run, tiny_dataset, tmp_path, capsys):
    """It once wrote an empty file and exited 0."""
    for split in ("test", "", "EVAL"):
        assert cli.main(["-q", "predict", "--run", str(tiny_run), "--data", str(tiny_dataset), "--out",
                         str(tmp_path / "p.parquet"), "--split", split, "--device", "cpu"]) == 2
        _one_line_error(capsys, f"--split {split!r} is not a split of")
        assert not (tmp_path / "p.parquet").exists()


def test_a_torchrun_variable_that_is_no_integer_is_one_line(tiny_dataset, tmp_path, capsys, monkeypatch):
    for key, value in {"RANK": "abc", "WORLD_SIZE": "2", "LOCAL_RANK": "0", "MASTER_ADDR": "127.0.0.1",
                       "MASTER_PORT": "29500"}.items():
        monkeypatch.setenv(key, value)
    assert cli.main(["-q", "fit", "--model", "baseline", "--data", str(tiny_dataset), "--preset", "tiny", "--out",
                     str(tmp_path / "runs"), "--ddp", "--device", "cpu"]) == 2
    _one_line_error(capsys, "--ddp: RANK = 'abc' is not a non-negative integer")


@pytest.mark.parametrize("argv", [["models", "--json"], ["predict", "--batch-size", "1e3"], []])
def test_usage_errors_are_one_line(argv, capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert e.value.code == 2 and len(err) == 1 and err[0].startswith("rlrn-train") and "--help" in err[0], err
