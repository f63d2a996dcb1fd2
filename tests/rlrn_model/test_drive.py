"""rlrn-train drive (rlrn_model/drive.py): outputs, the report's table, and bad input (the metrics: test_closed_loop.py)."""

from __future__ import annotations

import json
import pathlib
import re
import shutil
from dataclasses import replace

import numpy as np
import pytest

from rlrn_data import reader
from rlrn_model import cli
from rlrn_model import drive as D
from rlrn_model.errors import CheckpointError

M = D.MetricsConfig()


def test_render_frame_marks_ghosts_and_shows_pedals():
    bev = np.zeros((32, 32, 3), np.uint8)
    info = {"driver": "rlrn-t", "ghost_mode": "on", "seed": 1, "t": 3.0, "speed": 20.0, "throttle": 0.2,
            "brake": 0.8, "expert_brake": 0.0, "meters_per_pixel": 2.5, "ghost_boxes": np.array([[0, 20, 0, 4.6, 1.9]])}
    img = D.render_frame(bev, info, scale=8)
    assert img.shape == (256, 256 + 150, 3) and img.dtype == np.uint8
    magenta = (img[..., 0] == 255) & (img[..., 1] == 0) & (img[..., 2] == 255)
    rows = np.flatnonzero(magenta.any(axis=1))
    assert magenta.sum() > 20 and rows.max() < 128  # ahead of the ego: the upper half of the BEV
    assert (img[:, 256:, 2] == 255).sum() > 100  # the red brake bar


def test_a_run_is_checked_against_the_loop_settings(tiny_run, tiny_cfg):
    rec = D.run_record(tiny_run)
    D.check_run_fits(tiny_run, rec, tiny_cfg, "the tiny preset")
    with pytest.raises(CheckpointError, match=r"raster.size = 32 \(BEV size \[px\]\) but the default preset has 64"):
        D.check_run_fits(tiny_run, rec, replace(tiny_cfg, raster=replace(tiny_cfg.raster, size=64)), "the default preset")
    with pytest.raises(CheckpointError, match=r"sampling.history_interval = 0.2 .* has 0.5"):
        D.check_run_fits(tiny_run, rec, replace(tiny_cfg, sampling=replace(tiny_cfg.sampling, history_interval=0.5)),
                         "x")
    with pytest.raises(CheckpointError, match=r"raster.vehicles = 'agents' \(vehicles the BEV draws\) but x has 'all'"):
        D.check_run_fits(tiny_run, rec, replace(tiny_cfg, raster=replace(tiny_cfg.raster, vehicles="all")), "x")


@pytest.fixture(scope="module")
def drove(tiny_run, tiny_dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("drive")
    folder = out / reader.open_dataset(tiny_dataset).root.resolve().name
    folder.mkdir()
    (folder / "REPORT.md").write_text(f"# Ghost robustness\n\n{D.REPORT_MARK}.\n\n## Runs\n\nsome table\n")
    assert cli.main(["-q", "drive", "--data", str(tiny_dataset), "--episodes", "1", "--duration", "8",
                     "--egos", "2", "--video", "2", "--out", str(out), "--device", "cpu"]) == 0  # the experts alone
    first = json.loads((folder / "closed_loop.json").read_text())
    (folder / ".drive-expert.tmp.mp4").write_bytes(b"left by a SIGKILLed drive")  # the next drive removes it
    assert cli.main(["-q", "drive", "--run", str(tiny_run), "--data", str(tiny_dataset), "--episodes", "1",
                     "--duration", "8", "--egos", "2", "--video", "2", "--out", str(out), "--device", "cpu"]) == 0
    return folder, first


def test_drive_writes_the_json_the_table_and_a_video_per_driver(drove):
    import cv2

    folder, _ = drove
    doc = json.loads((folder / "closed_loop.json").read_text())
    assert list(doc["drivers"]) == ["expert", "fooled-expert", "cil-net"]
    for d in doc["drivers"].values():
        assert set(d["by_ghosts"]) == {"none", "on"}
        row = d["by_ghosts"]["on"]
        assert row["episodes"] == 1 and row["km"] > 0 and row["ego_steps"] == 2 * 80
        video = cv2.VideoCapture(str(folder / d["video"]))
        assert video.isOpened() and int(video.get(cv2.CAP_PROP_FRAME_COUNT)) == 10  # 2 s at 5 frames/s
    assert doc["drivers"]["cil-net"]["by_ghosts"]["on"]["steer_error"] is not None
    assert (doc["drivers"]["cil-net"]["model"], doc["drivers"]["cil-net"]["dagger"]) == ("cil-net", {"round": 0, "beta": 1.0})
    assert doc["drivers"]["expert"]["by_ghosts"]["on"]["collisions_at_fault"] == 0
    md = (folder / "closed_loop.md").read_text()
    assert md.count("| cil-net |") == 6 and "phantom brakes /100 km" in md  # the main, braking and cause tables
    assert "**What the hard brakes and at-fault collisions are.**" in md
    assert "**Which ghosts the phantom brakes come with.**" in md
    tables = [block.splitlines() for block in md.split("\n\n") if block.startswith("|")]
    assert len(tables) == 3
    for table in tables:  # every row has the header's cells: the table renders
        assert len({line.count("|") for line in table}) == 1
    assert not list(folder.glob(".*.tmp*"))
    assert doc["figure"] == "closed_loop.png" and (folder / "closed_loop.png").read_bytes()[:4] == b"\x89PNG"
    assert "](closed_loop.png)" in md  # phantom brakes against at-fault collisions, one point per driver
    row = doc["drivers"]["cil-net"]["by_ghosts"]["on"]
    assert row["at_fault_per_100km"] == 100.0 * row["collisions_at_fault"] / row["km"] and "ci" in row


def test_a_second_drive_keeps_the_experts_of_the_same_settings(drove):
    folder, first = drove
    doc = json.loads((folder / "closed_loop.json").read_text())
    assert doc["drivers"]["expert"] == first["drivers"]["expert"]  # not driven again
    assert doc["settings"] == first["settings"]


def test_an_expert_kept_from_a_drive_without_the_causes_of_its_phantom_brakes_is_driven_again(drove, tiny_dataset,
                                                                                               tmp_path):
    import shutil

    folder, _ = drove
    out = tmp_path / "out"
    shutil.copytree(folder, out / folder.name)
    path = out / folder.name / "closed_loop.json"
    doc = json.loads(path.read_text())
    for figure in ("phantom_brakes_by_ghost", "phantom_ghost_age"):
        for name in ("expert", "fooled-expert"):  # as an earlier version wrote them
            for row in doc["drivers"][name]["by_ghosts"].values():
                del row[figure]
        doc["drivers"]["expert"]["by_ghosts"]["on"]["km"] = -1.0  # a mark: a kept row would keep it
        path.write_text(json.dumps(doc))
        assert cli.main(["-q", "drive", "--data", str(tiny_dataset), "--episodes", "1", "--duration", "8", "--egos", "2",
                         "--video", "0", "--out", str(out), "--device", "cpu"]) == 0
        again = json.loads(path.read_text())
        assert again["drivers"]["expert"]["by_ghosts"]["on"]["km"] > 0  # driven again
        assert figure in again["drivers"]["fooled-expert"]["by_ghosts"]["on"]
        assert set(again["drivers"]) == set(doc["drivers"])  # the policy's row is kept
        doc = again


def test_the_closed_loop_table_goes_into_the_report_once(drove):
    folder, _ = drove
    text = (folder / "REPORT.md").read_text()
    assert text.startswith(f"# Ghost robustness\n\n{D.REPORT_MARK}.\n\n## Runs\n\nsome table\n")
    assert text.count("## Closed loop") == 1 and "| cil-net | on |" in text


def _scenario_copy(tmp_path, edit):
    from rlrn_data.scenario import resolve_scenario

    src = resolve_scenario("tiny").sumocfg.parent
    dst = tmp_path / "scenario"
    shutil.copytree(src, dst)
    edit(dst)
    return dst


def _one_edge_ego_routes(rou):
    lines = []
    for line in rou.read_text().splitlines():
        if 'id="ego.' in line:
            line = re.sub(r' departEdge="\d+"', "", re.sub(r'route="\w+"', 'route="short"', line))
        elif '<route id="B_main"' in line:
            lines.append('    <route id="short" edges="A0"/>')
        lines.append(line)
    rou.write_text("\n".join(lines) + "\n")


@pytest.mark.parametrize("edit, code, match", [
    (lambda d: _one_edge_ego_routes(d / "tiny.rou.xml"),
     2, r"ego 'ego\.\d' of vType 'behaviour' has a route of 1 edge\(s\) \(A0\)"),
    (lambda d: (d / "tiny.rou.xml").write_text((d / "tiny.rou.xml").read_text().replace('type="basic"', 'type="nope"', 1)),
     2, r"SUMO could not load .*tiny.sumocfg: .*nope"),
], ids=["ego-route-of-one-edge", "sumo-error"])
def test_bad_scenarios_are_one_line(tiny_run, tiny_dataset, tmp_path, capsys, edit, code, match):
    scenario = _scenario_copy(tmp_path, edit)
    assert cli.main(["-q", "drive", "--run", str(tiny_run), "--data", str(tiny_dataset), "--scenario", str(scenario),
                     "--episodes", "1", "--duration", "2", "--video", "0", "--out", str(tmp_path / "r")]) == code
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and re.search(match, err), err
    assert not (tmp_path / "r").exists()  # the report folder this call made is gone again


@pytest.mark.parametrize("argv, code, match", [
    (["--run", "runs/nope/nothing"], 3, r"--run runs/nope/nothing: no such run folder"),
    (["--model", "rlrn-t"], 2, r"drive --model needs --data"),
    ([], 2, r"drive needs --run RUN or --model NAME --data DATA"),
    (["--run", "{run}", "--episodes", "0"], 2, r"--episodes 0 is out of range"),
    (["--run", "{run}", "--ghosts", "many"], 2, r"--ghosts 'many' is not a ghost mode"),
    (["--run", "{run}", "--duration", "-1"], 2, r"loop.duration = -1.0 is out of range"),
    (["--run", "{run}", "--duration", "inf"], 2, r"loop.duration = inf is out of range"),
    (["--run", "{run}", "--ghost-rate", "nan"], 2, r"loop.ghosts.rate = nan is out of range"),
    (["--run", "{run}", "--video", "-1"], 2, r"--video -1.0 is out of range"),
    (["--run", "{run}", "--seed", "-5"], 2, r"--seed -5 is out of range \(allowed: 0 to 2147483645 with --episodes 3"),
    (["--run", "{run}", "--episodes", "1000000000000"], 2, r"--episodes 1000000000000 is out of range"),
    (["--model", "bogus", "--data", "x"], 2, r"--model 'bogus' is not a registered model \(known: "),
    (["--run", "{run}", "--run", "{bad_run}"], 3, r"run.json: damaged run record \(a JSON list, not an object\)"),
    (["--model", "rlrn-s", "--data", "{data}", "--runs", "{runs}"], 3, r"no finished rlrn-s run under .* was trained on"),
])
def test_bad_arguments_are_one_line(tiny_run, tiny_dataset, tmp_path_factory, tmp_path, capsys, argv, code, match):
    bad = tmp_path_factory.mktemp("bad-run")
    (bad / "run.json").write_text("[]")
    argv = [a.replace("{run}", str(tiny_run)).replace("{bad_run}", str(bad)).replace("{data}", str(tiny_dataset))
            .replace("{runs}", str(tiny_run.parent.parent)) for a in argv]
    assert cli.main(["-q", "drive", *argv, "--out", str(tmp_path)]) == code
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and re.search(match, err), err
    assert not any(tmp_path.iterdir())  # nothing half-written


def test_ghosts_fool_the_fooled_expert_and_not_the_expert(tiny_cfg):
    """On the test seeds: the expert never collides and never brakes for nothing; the fooled expert
    brakes for ghosts that persist over many steps, and only when there are ghosts."""
    from rlrn_data.loop import Episode, GhostTrackConfig, LoopConfig

    loop = LoopConfig(duration=60.0, egos=6, ghosts=GhostTrackConfig(rate=0.5))
    rows, logs = {}, {}
    for d in ("expert", "fooled-expert"):
        for g in ("none", "on"):
            logs[(d, g)] = [Episode(tiny_cfg, loop, s, d, g).run() for s in (11, 12)]
            rows[(d, g)] = D.aggregate([D.episode_metrics(x, M) for x in logs[(d, g)]], M)
    for g in ("none", "on"):
        assert all(x.collisions == [] and x.teleports == 0 for x in logs[("expert", g)])
        assert rows[("expert", g)]["phantom_brakes"] == 0
    assert rows[("expert", "on")]["ghosts_born"] == rows[("fooled-expert", "on")]["ghosts_born"] > 20
    assert rows[("expert", "none")]["ghosts_born"] == 0
    assert rows[("fooled-expert", "none")]["phantom_brakes"] == 0 < rows[("fooled-expert", "on")]["phantom_brakes"]
    seen = np.asarray(logs[("fooled-expert", "on")][0].steps["ghosts"])
    assert seen.sum() > 5 * rows[("fooled-expert", "on")]["ghosts_born"] / 2  # a ghost is seen for many steps
    # each phantom brake is put down to a ghost; nearly all of the fooled expert's to the ghost in its path,
    # the one it follows (a brake held on after that ghost left it is the rest)
    fooled = rows[("fooled-expert", "on")]
    causes = fooled["phantom_brakes_by_ghost"]
    assert sum(causes.values()) == fooled["phantom_brakes"]
    assert sum(n for c, n in causes.items() if "/" in c) >= 0.9 * fooled["phantom_brakes"], causes
    # and it mostly brakes as the ghost appears: within 0.2 s of its birth (measured here: 28 of 38)
    age = fooled["phantom_ghost_age"]
    assert age["n"] == sum(n for c, n in causes.items() if "/" in c) and age["new_share"] >= 0.6, age
    a = logs[("fooled-expert", "on")][0].arrays()
    in_path = a["ghost_in_path"] != ""
    assert in_path.any() and (a["ghosts"][in_path] >= 1).all() and np.isinf(a["ghost_in_path_gap"][~in_path]).all()
    assert (a["ghost_in_path_gap"][in_path] <= tiny_cfg.sampling.obs_range).all()
    assert {c.split("/")[1] for c in fooled["ghost_in_path_share"]} <= {"uniform", "lane", "ahead"}
    assert rows[("expert", "none")]["ghost_in_path_share"] == {} == rows[("expert", "none")]["phantom_brakes_by_ghost"]


def _drive(tmp_out, data, *extra):
    return cli.main(["-q", "drive", "--data", str(data), "--episodes", "1", "--duration", "3", "--video", "1",
                     "--out", str(tmp_out), "--device", "cpu", *extra])


def test_another_ghost_setting_replaces_the_table_rather_than_mixing_it(tiny_run, tiny_dataset, tmp_path):
    assert _drive(tmp_path, tiny_dataset, "--ghosts", "none") == 0
    assert _drive(tmp_path, tiny_dataset, "--ghosts", "on", "--run", str(tiny_run)) == 0
    doc = json.loads((tmp_path / "tiny" / "closed_loop.json").read_text())
    assert {name: list(d["by_ghosts"]) for name, d in doc["drivers"].items()} == {
        "expert": ["on"], "fooled-expert": ["on"], "cil-net": ["on"]}


def test_a_sweep_driven_one_run_at_a_time_keeps_every_run(tiny_run, tiny_dataset, tmp_path):
    """A second run of the same model, driven into the same report folder later, is added under its run id;
    the first run driven again replaces its own entry."""
    other = tmp_path / "sweep" / "w4"
    shutil.copytree(tiny_run, other)
    out = tmp_path / "out"
    for runs in ([tiny_run], [other], [tiny_run]):
        assert _drive(out, tiny_dataset, "--ghosts", "none", *[a for r in runs for a in ("--run", str(r))]) == 0
    doc = json.loads((out / "tiny" / "closed_loop.json").read_text())
    assert list(doc["drivers"]) == ["expert", "fooled-expert", "cil-net", "cil-net (w4)"]
    assert doc["drivers"]["cil-net"]["run"] == str(tiny_run) and doc["drivers"]["cil-net (w4)"]["run"] == str(other)
    assert (doc["drivers"]["cil-net"]["by_ghosts"]["none"]["km"]
            == doc["drivers"]["cil-net (w4)"]["by_ghosts"]["none"]["km"])  # the same weights drive the same km


def test_driver_names_never_collide():
    class P:
        def __init__(self, name):
            self.name = name

    a, b = pathlib.Path("/x/dagger-1/runs/rlrn-t/round-3"), pathlib.Path("/x/dagger-2/runs/rlrn-t/round-3")
    assert D._driver_names([P("rlrn-t"), P("rlrn-t")], [a, b]) == ["rlrn-t (round-3)", f"rlrn-t ({b})"]
    previous = {"rlrn-t": {"kind": "policy", "run": str(a)}, "rlrn-t (round-3)": {"kind": "policy", "run": "/y"}}
    assert D._driver_names([P("rlrn-t")], [b], previous) == [f"rlrn-t ({b})"]
    assert D._driver_names([P("rlrn-t"), P("baseline")], [a, b], previous) == ["rlrn-t", "baseline"]


def test_a_users_files_are_never_replaced(tiny_dataset, tmp_path, capsys):
    folder = tmp_path / "tiny"
    folder.mkdir()
    (folder / "closed_loop.json").write_text('{"mine": true}')
    assert _drive(tmp_path, tiny_dataset) == 3
    assert "closed_loop.json exists and is not a closed-loop file of rlrn-train drive" in capsys.readouterr().err
    assert (folder / "closed_loop.json").read_text() == '{"mine": true}' and len(list(folder.iterdir())) == 1
    (folder / "closed_loop.json").unlink()
    notes = "# Notes\n\n## Closed loops in my controller\n\nIMPORTANT PARAGRAPH\n"
    (folder / "REPORT.md").write_text(notes)
    assert _drive(tmp_path, tiny_dataset) == 0
    assert (folder / "REPORT.md").read_text() == notes  # not a report of rlrn-train report: left alone
    # inside a dataset folder: refused
    assert cli.main(["-q", "drive", "--data", str(tiny_dataset), "--out", str(tiny_dataset)]) == 3
    assert "lies inside the dataset folder" in capsys.readouterr().err


@pytest.mark.parametrize("name", ["closed_loop.md", "drive-expert.mp4", "closed_loop.png"])
def test_a_users_table_or_video_is_never_replaced_without_force(tiny_dataset, tmp_path, capsys, name):
    """drive once overwrote a closed_loop.md or a drive-*.mp4 that no drive had written."""
    folder = tmp_path / "tiny"
    folder.mkdir()
    (folder / name).write_text("mine")
    capsys.readouterr()
    assert _drive(tmp_path, tiny_dataset) == 3
    assert f"{folder / name} exists and was not written by an earlier rlrn-train drive here" in capsys.readouterr().err
    assert (folder / name).read_text() == "mine" and len(list(folder.iterdir())) == 1
    assert _drive(tmp_path, tiny_dataset, "--force") == 0
    assert (folder / "closed_loop.json").is_file()
    assert _drive(tmp_path, tiny_dataset) == 0  # now they are the earlier drive's own


def test_a_damaged_closed_loop_file_of_ours_is_replaced(tiny_dataset, tmp_path):
    assert _drive(tmp_path, tiny_dataset) == 0
    path = tmp_path / "tiny" / "closed_loop.json"
    doc = json.loads(path.read_text())
    del doc["drivers"]["expert"]["by_ghosts"]["on"]["km"]
    path.write_text(json.dumps(doc))
    assert _drive(tmp_path, tiny_dataset) == 0
    assert "km" in json.loads(path.read_text())["drivers"]["expert"]["by_ghosts"]["on"]


def test_an_interrupted_drive_leaves_nothing_behind(tiny_dataset, tmp_path, monkeypatch):
    calls = []
    real = D.Episode

    class Stops(real):
        def run(self):
            calls.append(1)
            if len(calls) == 3:  # after the expert's video was written
                raise KeyboardInterrupt
            return super().run()
    monkeypatch.setattr(D, "Episode", Stops)
    with pytest.raises(KeyboardInterrupt):
        D.drive([], data=str(tiny_dataset), episodes=1, loop=replace(D.LoopConfig(), duration=3.0),
                out_root=tmp_path / "out", video_seconds=1, device="cpu", progress=False)
    assert not (tmp_path / "out").exists()


def test_a_drive_keeps_the_drivers_of_a_file_from_before_the_braking_figures(tmp_path, tiny_cfg, caplog):
    """A closed_loop.json written before event_merge, hard_brake and anatomy_window existed: no rate depends
    on them, so a later drive with the same settings keeps its drivers (their braking rows are left out of
    that table). A file with another value of one of them is replaced, and the warning names the metrics."""
    from dataclasses import asdict

    from rlrn_data.loop import LoopConfig

    settings = D.loop_settings(LoopConfig(), M, [2001], ["none"], tiny_cfg, "abc")
    row = {k: 0 for k in D.ROW_KEYS}
    doc = {"format": "rlrn-closed-loop", "version": D.RESULTS_VERSION, "drivers": {"expert": {"by_ghosts": {"none": row}}}}
    before = {k: v for k, v in asdict(M).items() if k not in ("event_merge", "hard_brake", "anatomy_window")}
    path = tmp_path / "closed_loop.json"
    path.write_text(json.dumps({**doc, "settings": {**settings, "metrics": before}}))
    assert list(D._previous(path, settings)) == ["expert"]
    path.write_text(json.dumps({**doc, "settings": {**settings, "metrics": {**asdict(M), "event_merge": 2.0}}}))
    assert D._previous(path, settings) == {}
    assert "other settings (loop, metrics," in caplog.text
