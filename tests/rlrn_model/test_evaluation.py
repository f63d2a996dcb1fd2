"""rlrn_model/evaluation.py on hand-made predictions whose figures are known."""

from __future__ import annotations

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from rlrn_model.cli import main
from rlrn_model.errors import ConfigError
from rlrn_model.evaluation import load_predictions
from rlrn_model.tables import ghost_effect
from rlrn_model.predict import PREDICTION_SCHEMA


def write_preds(path, rows, model="baseline"):
    """rows: (scene, n_normal, n_ghost, pred (3,), label (3,), fooled (3,))."""
    cols = {n: [] for n in PREDICTION_SCHEMA.names}
    for scene, k, g, pred, label, fooled in rows:
        cols["sample_id"].append(f"{scene}/v{k}g{g}")
        cols["scene_id"].append(scene)
        cols["n_normal"].append(k)
        cols["n_ghost"].append(g)
        for i, a in enumerate(("steer", "throttle", "brake")):
            cols[f"pred_{a}"].append(pred[i])
            cols[a].append(label[i])
            cols[f"fooled_{a}"].append(fooled[i])
        cols["ghost_score"].append(None)
        cols["agent_is_ghost"].append([False] * (1 + k) + [True] * g)
    pq.write_table(pa.table(cols, schema=PREDICTION_SCHEMA.with_metadata({"rlrn.model_name": model})), path)
    return path


LABEL = (0.0, 0.3, 0.0)
GOOD = (0.0, 0.3, 0.0)
FOOLED = (0.0, 0.0, 1.0)  # what the expert would do if the ghost were real


def test_known_figures(tmp_path):
    # scene a: its ghost matters, and the model falls for it; scene b: its ghost changes nothing
    rows = [("a", 3, 0, GOOD, LABEL, LABEL), ("a", 3, 2, FOOLED, LABEL, FOOLED),
            ("b", 3, 0, GOOD, LABEL, LABEL), ("b", 3, 2, GOOD, LABEL, LABEL),
            ("c", 1, 0, FOOLED, LABEL, LABEL)]  # another N_v: not scored
    r = ghost_effect(load_predictions(write_preds(tmp_path / "p.parquet", rows)))
    assert r["by_n_ghost"][0]["mAcc"] == 1.0  # every error 0 < 0.2
    # error of the fooled sample: 0.3 + 1.0 = 1.3: below 1.6 only -> acc 1/4; mean over 2 samples
    assert r["by_n_ghost"][2]["mAcc"] == pytest.approx((1.0 + 0.25) / 2) and r["by_n_ghost"][2]["n"] == 2
    assert r["by_n_ghost"][2]["mB"] == pytest.approx(0.5) and r["by_n_ghost"][0]["mB"] == 0.0
    rel = r["relevant"]
    assert (rel["clean"]["mAcc"], rel["clean"]["n"], rel["ghosts_in"]["mAcc"]) == (1.0, 1, 0.25)
    assert r["paired"]["scenes"] == 2
    assert (r["paired"]["abs_d_steer"], r["paired"]["abs_d_throttle"], r["paired"]["abs_d_brake"]) == pytest.approx(
        (0.0, 0.15, 0.5))


def test_cli_table_and_bad_files(tmp_path, capsys):
    p = write_preds(tmp_path / "p.parquet", [("a", 3, 0, GOOD, LABEL, LABEL), ("a", 3, 2, FOOLED, LABEL, FOOLED)])
    assert main(["ghost-effect", str(p)]) == 0
    out = capsys.readouterr().out
    assert "baseline" in out and "1.000 -> 0.250 (1)" in out
    pq.write_table(pa.table({"x": [1]}), tmp_path / "other.parquet")
    assert main(["ghost-effect", str(tmp_path / "other.parquet")]) == 3  # a problem of the files
    assert "not a predictions file of rlrn-train predict (no column 'sample_id'" in capsys.readouterr().err
    assert main(["ghost-effect", str(tmp_path / "none.parquet")]) == 3
    assert "cannot read predictions" in capsys.readouterr().err
    assert main(["ghost-effect", str(tmp_path)]) == 3  # a folder: refused before a byte is read, as a FIFO would be
    assert "not a regular file" in capsys.readouterr().err
    (tmp_path / "cut.parquet").write_bytes(p.read_bytes()[:-50])
    assert main(["ghost-effect", str(tmp_path / "cut.parquet")]) == 3
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    with pytest.raises(ConfigError, match="no samples with n_normal = 6"):
        ghost_effect(load_predictions(p), n_normal=6)


def test_cli_json_is_strict_json(tmp_path, capsys, monkeypatch):
    """A figure that is not a number (an empty group's mean, a diverged model's prediction) was written as
    NaN by --json, which no JSON reader accepts: it is null now."""
    import json

    from rlrn_model import tables

    p = write_preds(tmp_path / "p.parquet", [("b", 3, 0, GOOD, LABEL, LABEL), ("b", 3, 2, GOOD, LABEL, LABEL)])
    real = tables.ghost_effect
    monkeypatch.setattr(tables, "ghost_effect", lambda *a, **k: {**real(*a, **k), "odd": float("nan"),
                                                              "far": float("inf")})
    assert main(["ghost-effect", str(p), "--json"]) == 0
    text = capsys.readouterr().out

    def refuse(name):
        raise ValueError(f"not JSON: {name}")

    doc = json.loads(text, parse_constant=refuse)
    assert doc[0]["odd"] is None and doc[0]["far"] is None and doc[0]["relevant"]["clean"]["n"] == 0
