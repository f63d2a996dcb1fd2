"""rlrn-train report end to end on the tiny dataset: complete, reproducible byte for byte, and honest about
what it could not check."""

from __future__ import annotations

import json

import pytest

from rlrn_data.interaction import close_ahead
from rlrn_data.reader import open_dataset
from rlrn_model.cli import main
from rlrn_model.errors import CheckpointError
from rlrn_model.report import build_report
from rlrn_model.runs import discover_runs
from rlrn_model.train import fit


@pytest.fixture(scope="module")
def trained(tiny_dataset, tmp_path_factory):
    root = tmp_path_factory.mktemp("report")
    ds = open_dataset(tiny_dataset)
    for name in ("baseline", "rlrn-t", "rlrn-wo-c"):
        fit(name, ds, "tiny", out=root / "runs", cache=root / "cache", device="cpu")
    fit("rlrn-t", ds, "tiny", out=root / "runs", cache=root / "cache", device="cpu", run_id="d30",
        overrides={"model.confidence_range": 30.0, "model.relation_range": 30.0})
    fit("baseline", ds, "tiny", out=root / "runs", cache=root / "cache", device="cpu", seed=1)
    return ds, root


def test_report_is_complete_and_reproducible(trained, tmp_path):
    ds, root = trained
    md = build_report(ds, root / "runs", tmp_path / "a", device="cpu")
    folder = md.parent
    text = md.read_text()
    for section in ("## The paper's claims", "## Table I", "## Table II", "## Table III", "## Table IV",
                    "## Ablations", "**Paired ghost effect**", "**Phantom brakes**", "**Ghost detection",
                    "**Sensitivity to D**", "**Spread across seeds**"):
        assert section in text, section
    assert "not trained: cil-net, rlrn-s" in text  # the claims say what they could not compare
    r = json.loads((folder / "results.json").read_text())
    assert r["provenance"]["dataset"]["content"] == ds.content_id and r["provenance"]["git_commit"]
    assert set(r["provenance"]["runs"]) == {"baseline", "rlrn-t", "rlrn-wo-c"}
    assert set(r["distance"]) == {"10.0", "30.0"} and r["seeds"]["baseline"]["runs"] == 2
    # the close-ahead detection counts what the dataset's close_ahead figure counts on the eval split
    ca = close_ahead([ds.columns("eval", ["agent_hist", "agent_ghost_placement", "hazard_agent"])])
    close = r["ghost_detection"]["rlrn-t"]["close_ahead"]
    assert (close["ghosts"], close["real"]) == (ca["slow"]["ghost"] + ca["fast"]["ghost"],
                                                ca["slow"]["real"] + ca["fast"]["real"])
    assert "AUROC close ahead (ghosts / real)" in text and f"({close['ghosts']} / {close['real']})" in text
    for name in ("table1.csv", "table2.csv", "table3.csv", "table4.csv", "ablation.csv", "ablation.png",
                 "paired_effect.csv", "phantom_brakes.csv", "ghost_detection.csv", "ghost_scores.png"):
        assert (folder / name).is_file(), name
    # the same predictions (reused, not made again) give the same bytes
    before = {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file()}
    preds = {p.name: p.stat().st_mtime_ns for p in (folder / "preds").iterdir()}
    build_report(ds, root / "runs", tmp_path / "a", device="cpu")
    assert {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file()} == before
    assert {p.name: p.stat().st_mtime_ns for p in (folder / "preds").iterdir()} == preds


def test_no_runs_for_this_dataset(tiny_dataset, tmp_path, capsys):
    (tmp_path / "runs").mkdir()
    with pytest.raises(CheckpointError, match="no finished run under .* was trained on"):
        build_report(open_dataset(tiny_dataset), tmp_path / "runs", tmp_path / "r")
    assert main(["report", "--data", str(tiny_dataset), "--runs", str(tmp_path / "none")]) == 3  # a missing run: files
    assert "runs folder" in capsys.readouterr().err and not (tmp_path / "r").exists()


def test_runs_of_other_datasets_are_left_out(trained):
    ds, root = trained
    assert discover_runs(root / "runs", "another-fingerprint") == {}
    assert {m for m in discover_runs(root / "runs", ds.content_id)} == {"baseline", "rlrn-t", "rlrn-wo-c"}


def test_the_report_carries_the_closed_loop_table_of_rlrn_train_drive(trained, tmp_path):
    from rlrn_data.loop import LoopConfig
    from rlrn_model.drive import drive

    ds, root = trained
    out = tmp_path / "r"
    path = drive([], data=str(ds.root), episodes=1, loop=LoopConfig(duration=4.0),
                 out_root=out, video_seconds=0, device="cpu", progress=False)
    md = build_report(ds, root / "runs", out, device="cpu")
    assert md.parent == path.parent
    text = md.read_text()
    assert text.count("## Closed loop") == 1 and "| fooled-expert | on |" in text
    doc = json.loads(path.read_text())
    doc["settings"]["dataset_fingerprint"] = "0123456789abcdef"  # driven on another dataset of this folder name
    path.write_text(json.dumps(doc))
    assert "## Closed loop" not in build_report(ds, root / "runs", out, device="cpu").read_text()
    path.write_text("{damaged")  # a damaged closed_loop.json leaves the section out, the rest is written
    assert "## Closed loop" not in build_report(ds, root / "runs", out, device="cpu").read_text()


def test_the_main_runs_are_those_of_the_presets_d_not_of_the_d_sweep(tmp_path):
    """quick trains every model at D = 40 m and rlrn-t also at the paper's 10 m (newest): the main rlrn-t run
    is the 40 m one, the 10 m one goes to the sensitivity to D; a paper-preset set of runs keeps 10 m."""
    from rlrn_model.report import group_runs, main_distance
    from rlrn_model.runs import Run

    def run(model, run_id, d, mtime):
        return Run(model, run_id, tmp_path / model / run_id, 0, d,
                   {"model": {"confidence_range": d, "relation_range": d}, "train": {"seed": 0}}, 8, mtime)

    found = {"baseline": [run("baseline", "q", 40.0, 1)], "cil-net": [run("cil-net", "q", 40.0, 2)],
             "rlrn-t": [run("rlrn-t", "quick-D10", 10.0, 4), run("rlrn-t", "q", 40.0, 3)]}
    assert main_distance(found) == 40.0
    groups = group_runs(found)
    assert groups["main"]["rlrn-t"].run_id == "q" and set(groups["distances"]) == {10.0, 40.0}
    paper = {"baseline": [run("baseline", "p", 10.0, 1)], "rlrn-t": [run("rlrn-t", "p", 10.0, 2)]}
    assert main_distance(paper) == 10.0 and group_runs(paper)["main"]["rlrn-t"].run_id == "p"


def test_a_damaged_cached_prediction_is_made_again(trained, tmp_path, caplog):
    """A prediction file whose footer is sound but whose pages are not was reused, and the report then
    stopped on it (exit 2), every time: it is predicted again now, with a warning naming it."""
    ds, root = trained
    md = build_report(ds, root / "runs", tmp_path / "a", device="cpu")
    pred = next((md.parent / "preds").glob("baseline__*.parquet"))
    good = pred.read_bytes()
    pred.write_bytes(good[:4] + bytes(64) + good[68:])  # the first data page zeroed, the footer intact
    with caplog.at_level("WARNING", logger="rlrn_model"):
        build_report(ds, root / "runs", tmp_path / "a", device="cpu")
    assert pred.read_bytes() == good and f"{pred} is damaged; predicting it again" in caplog.text


def test_a_failed_report_leaves_no_folder_it_made(trained, tmp_path, monkeypatch):
    """report --device cuda on a machine without one, or a Ctrl-C while predicting, left rep/DATA/preds/."""
    from rlrn_model import report as R

    ds, root = trained
    assert main(["-q", "report", "--data", str(ds.root), "--runs", str(root / "runs"), "--out", str(tmp_path / "r"),
                 "--device", "cuda:7"]) == 2
    assert not (tmp_path / "r").exists()
    monkeypatch.setattr(R, "ensure_predictions", lambda *a: (_ for _ in ()).throw(KeyboardInterrupt()))
    with pytest.raises(KeyboardInterrupt):
        build_report(ds, root / "runs", tmp_path / "r", device="cpu")
    assert not (tmp_path / "r").exists()


def test_an_interrupted_report_leaves_the_earlier_report_as_it_was(trained, tmp_path, monkeypatch):
    """Ctrl-C while the outputs were being written left the new tables beside the old REPORT.md and
    results.json (rlrn-train says a report writes its outputs only when it finishes)."""
    from rlrn_model import report as R

    ds, root = trained
    folder = build_report(ds, root / "runs", tmp_path / "a", device="cpu").parent
    before = {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file()}
    (root / "runs" / "rlrn-wo-c").rename(root / "hidden")  # the next report's tables differ
    try:
        monkeypatch.setattr(R, "_spread_md", lambda *a: (_ for _ in ()).throw(KeyboardInterrupt()))
        with pytest.raises(KeyboardInterrupt):
            build_report(ds, root / "runs", tmp_path / "a", device="cpu")
    finally:
        (root / "hidden").rename(root / "runs" / "rlrn-wo-c")
    assert {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file()} == before
    assert not list(folder.glob(".report-staging-*"))
    import subprocess
    import sys

    gone = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    (folder / f".report-staging-{gone.stdout.strip()}-x").mkdir()  # a SIGKILLed report's: the next one removes it
    (folder / ".report-staging-mine").mkdir()  # a user's, of a name no report makes: kept
    (folder / ".report-staging-mine" / "notes.txt").write_text("precious")
    monkeypatch.undo()
    build_report(ds, root / "runs", tmp_path / "a", device="cpu")
    assert [p.name for p in folder.glob(".report-staging-*")] == [".report-staging-mine"]


def test_a_report_moves_all_its_files_or_none(trained, tmp_path, monkeypatch, capsys):
    """A folder in the way of one file once stopped the moves half-way with a traceback; a Ctrl-C during
    the moves left old and new files mixed."""
    import os
    import pathlib
    import signal

    from rlrn_model import report as R

    ds, root = trained
    folder = build_report(ds, root / "runs", tmp_path / "a", device="cpu").parent
    before = {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file()}
    (folder / "table4.csv").unlink()
    (folder / "table4.csv").mkdir()
    (folder / "table4.csv" / "mine").write_text("mine")
    assert main(["-q", "report", "--data", str(ds.root), "--runs", str(root / "runs"), "--out", str(tmp_path / "a"),
                 "--device", "cpu"]) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "table4.csv is in the way of the report's table4.csv" in err[0], err
    assert {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file()} == {
        k: v for k, v in before.items() if k != "table4.csv"}  # nothing moved
    assert (folder / "table4.csv" / "mine").read_text() == "mine" and not list(folder.glob(".report-staging-*"))
    (folder / "table4.csv" / "mine").unlink()
    (folder / "table4.csv").rmdir()
    real, moved = os.replace, []

    def replace(a, b):  # Ctrl-C after the first move into the report folder (not a write into the staging one)
        real(a, b)
        if pathlib.Path(b).parent == folder:
            moved.append(b)
            if len(moved) == 1:
                os.kill(os.getpid(), signal.SIGINT)

    monkeypatch.setattr(R.os, "replace", replace)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)  # Ctrl-C as a fresh process has it,
    try:  # whatever an earlier test of this session left in place
        with pytest.raises(KeyboardInterrupt):
            build_report(ds, root / "runs", tmp_path / "a", device="cpu")
    finally:
        signal.signal(signal.SIGINT, previous)
    assert len(moved) > 1 and not list(folder.glob(".report-staging-*"))  # every move done, then the stop
    assert {p.name for p in folder.iterdir() if p.is_file()} == set(before)


def test_a_retrained_run_is_predicted_again_even_with_the_same_id_and_epoch(tiny_dataset, tmp_path):
    """fit, report, rm -rf the run, fit again with other settings (same run id, same best epoch), report: the
    report once reused the first run's predictions. Predictions carry the sha256 of the checkpoint now."""
    import shutil

    import pyarrow.parquet as pq

    ds = open_dataset(tiny_dataset)
    runs, cache = tmp_path / "runs", tmp_path / "cache"
    fit("baseline", ds, "tiny", out=runs, cache=cache, device="cpu", run_id="same")
    md = build_report(ds, runs, tmp_path / "r", device="cpu")
    pred = md.parent / "preds" / "baseline__same.parquet"
    first = pq.read_table(pred).column("pred_brake").to_pylist()
    shutil.rmtree(runs / "baseline" / "same")
    fit("baseline", ds, "tiny", out=runs, cache=cache, device="cpu", run_id="same",
        overrides={"model.policy_hidden": 24})
    build_report(ds, runs, tmp_path / "r", device="cpu")
    second = pq.read_table(pred)
    weights = json.loads((runs / "baseline" / "same" / "best.json").read_text())["sha256"]
    assert second.schema.metadata[b"rlrn.checkpoint_sha256"].decode() == weights
    assert second.column("pred_brake").to_pylist() != first


def test_a_report_never_replaces_what_no_report_of_this_dataset_wrote(trained, tmp_path, capsys):
    """report once overwrote a REPORT.md it did not write, with results.json and the CSVs; and two datasets of
    one folder name mixed their tables. Both are refused now (exit 3, nothing changed) unless --force."""
    ds, root = trained
    folder = tmp_path / "r" / ds.root.resolve().name
    folder.mkdir(parents=True)
    (folder / "REPORT.md").write_text("my notes\n")
    capsys.readouterr()
    args = ["-q", "report", "--data", str(ds.root), "--runs", str(root / "runs"), "--out", str(tmp_path / "r"),
            "--device", "cpu"]
    assert main(args) == 3
    assert f"{folder / 'REPORT.md'} was not written by rlrn-train report; pass --force" in capsys.readouterr().err
    assert (folder / "REPORT.md").read_text() == "my notes\n" and sorted(p.name for p in folder.iterdir()) == ["REPORT.md"]
    assert main([*args, "--force"]) == 0
    results = json.loads((folder / "results.json").read_text())
    assert results["format"] == "rlrn-report" and "REPORT.md" in results["outputs"]
    # another dataset with the same folder name: refused
    results["provenance"]["dataset"]["root"] = "/elsewhere/tiny"
    (folder / "results.json").write_text(json.dumps(results))
    assert main(args) == 3
    assert "holds the report of another dataset with the same folder name (/elsewhere/tiny)" in capsys.readouterr().err


def test_a_report_removes_what_its_earlier_report_wrote_and_it_does_not(trained, tmp_path):
    """A stale ablation.csv/.png of an earlier report stayed beside tables that no longer had ablations."""
    import shutil

    ds, root = trained
    md = build_report(ds, root / "runs", tmp_path / "r", device="cpu")
    folder = md.parent
    assert (folder / "ablation.csv").is_file() and (folder / "ablation.png").is_file()
    runs = tmp_path / "runs"
    shutil.copytree(root / "runs", runs)
    shutil.rmtree(runs / "rlrn-wo-c")  # no ablation, no sensitivity to D this time
    shutil.rmtree(runs / "rlrn-t")
    (folder / "mine.txt").write_text("kept")
    build_report(ds, runs, tmp_path / "r", device="cpu")
    for stale in ("ablation.csv", "ablation.png", "distance.csv", "ghost_detection.csv", "ghost_scores.png"):
        assert not (folder / stale).exists(), stale
    assert (folder / "mine.txt").read_text() == "kept"  # not ours: never touched


@pytest.mark.parametrize("text", ["[1, 2]", "{oops", '{"status": "finished", "best": ' + "9" * 5000 + "}",
                                  "[" * 300 + "]" * 300, '{"status": "finished", "dataset": [], "config": 3}',
                                  '{"status": "finished", "dataset": {"content": "C"}, "config": []}',
                                  '{"status": "finished", "dataset": {"content": "C"}, "model_name": "baseline", '
                                  '"config": {"train": {"seed": "x"}}}'])
def test_a_damaged_run_record_is_skipped_with_a_warning_naming_it(trained, tmp_path, caplog, text):
    import shutil

    ds, root = trained
    runs = tmp_path / "runs"
    shutil.copytree(root / "runs", runs)
    bad = runs / "baseline" / "broken" / "run.json"
    bad.parent.mkdir()
    bad.write_text(text.replace('"C"', json.dumps(ds.content_id)))
    with caplog.at_level("WARNING", logger="rlrn_model"):
        found = discover_runs(runs, ds.content_id)
    assert set(found) == {"baseline", "rlrn-t", "rlrn-wo-c"} and len(found["baseline"]) == 2
    assert "skipping a run: " in caplog.text and str(bad) in caplog.text
