"""rlrn_model/cli.py: commands end to end on synthetic data; bad input is one line and exit code 2."""

from __future__ import annotations

import pytest

from rlrn_model import cli


@pytest.fixture()
def fake_reader(monkeypatch, synthetic_dataset):
    def open_dataset(path):
        if path == "missing":
            from rlrn_data.errors import DatasetError
            raise DatasetError("missing: no such dataset folder")
        return synthetic_dataset
    monkeypatch.setattr(cli, "_open_dataset", open_dataset)


def _one_line_error(capsys, match):
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("rlrn-train: error: ") and match in err[-1], err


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


@pytest.mark.parametrize("argv, match", [
    (["fit", "--model", "nope", "--data", "d"], "unknown model 'nope' (known: baseline"),
    (["fit", "--model", "rlrn-t", "--data", "missing"], "no such dataset folder"),
    (["fit", "--model", "rlrn-t", "--data", "d", "--preset", "huge"], "unknown preset 'huge'"),
    (["fit", "--model", "rlrn-t", "--data", "d", "--set", "train.epochs=3"], "unknown setting 'train.epochs'"),
    (["predict", "--run", "no/such/run", "--data", "d", "--out", "p.parquet"], "no such run folder"),
])
def test_bad_input_is_one_line_and_exit_2(fake_reader, tmp_path, capsys, argv, match):
    assert cli.main(["-q", *argv]) == 2
    _one_line_error(capsys, match)


def test_models_lists_the_registry(capsys):
    assert cli.main(["models"]) == 0
    out = capsys.readouterr().out
    assert "rlrn-t" in out and "cil-net" in out and "N_g=[0, 1, 2]" in out
