"""The command line: bad input is one line on stderr and an exit code by kind (2 usage and settings, 3 data
and files, 130 interruption), with nothing half-written."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from rlrn_data.cli import main


def _run(args, capsys):
    code = main(args)
    err = capsys.readouterr().err.strip()
    return code, err


@pytest.mark.parametrize("args,match", [
    (["build", "--preset", "huge", "--out", "{tmp}/o"], "unknown preset 'huge' (known: tiny, default, paper)"),
    (["build", "--preset", "tiny", "--scenario", "nowhere", "--out", "{tmp}/o"], "unknown scenario 'nowhere'"),
    (["build", "--preset", "tiny", "--set", "sampling.obs_range=-1", "--out", "{tmp}/o"],
     "sampling.obs_range = -1.0 is out of range"),
    (["build", "--preset", "tiny", "--set", "sampling.history_len=1", "--out", "{tmp}/o"],
     "sampling.history_len = 1 is out of range (allowed: >= 2)"),
    (["build", "--preset", "tiny", "--set", "splits.train.n_ghost=[0,3]", "--out", "{tmp}/o"],
     "splits.train.n_ghost = 3 is out of range (allowed: 0..ghosts.max_ghosts = 2)"),
    (["build", "--preset", "tiny", "--set", "raster.size=8", "--out", "{tmp}/o"],
     "raster.size = 8 is out of range (allowed: >= 16 px)"),
    (["build", "--preset", "tiny", "--set", "sampling.radius=3", "--out", "{tmp}/o"], "unknown setting 'sampling.radius'"),
    (["build", "--preset", "tiny", "--set", "oops", "--out", "{tmp}/o"], "expected KEY=VALUE"),
    (["build", "--preset", "tiny", "--workers", "0", "--out", "{tmp}/o"], "--workers 0: must be >= 1"),
    (["build", "--preset", "tiny", "--out", ""], "--out '': name a folder"),
])
def test_bad_input_is_one_line_and_exit_2(args, match, tmp_path, capsys):
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    code, err = _run(args, capsys)
    assert code == 2
    assert err.startswith("rlrn-data: error: ") and match in err and "\n" not in err
    assert not (tmp_path / "o").exists()  # nothing half-written


@pytest.mark.parametrize("args,match", [
    (["validate", "{tmp}/o"], "does not exist"),
    (["info", "{tmp}"], "manifest.json is missing"),
])
def test_missing_data_is_one_line_and_exit_3(args, match, tmp_path, capsys):
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    code, err = _run(args, capsys)
    assert code == 3
    assert err.startswith("rlrn-data: error: ") and match in err and "\n" not in err
    assert not (tmp_path / "o").exists()


def test_out_is_a_file(tmp_path, capsys):
    f = tmp_path / "f"
    f.write_text("")
    code, err = _run(["build", "--preset", "tiny", "--out", str(f)], capsys)
    assert code == 3 and f"OUT {f} is a file" in err


def _tiny_variant(tmp_path, name, edit):
    """A copy of the tiny scenario whose route file went through ``edit`` (text -> text)."""
    import sumo_scenarios

    src = sumo_scenarios.sumocfg("tiny").parent
    dst = tmp_path / name
    dst.mkdir()
    for p in src.iterdir():
        text = p.read_text()
        (dst / p.name).write_text(edit(text) if p.name.endswith(".rou.xml") else text)
    return dst


def test_scenario_without_egos(tmp_path, capsys):
    dst = _tiny_variant(tmp_path, "noegos", lambda t: t.replace('type="behaviour"', 'type="basic"'))
    code, err = _run(["build", "--preset", "tiny", "--scenario", str(dst), "--out", str(tmp_path / "o"),
                      "--no-progress"], capsys)
    assert code == 2 and "no vehicle of vType ['behaviour'] (the egos)" in err
    assert not (tmp_path / "o").exists()  # the build made OUT, wrote no shard: it leaves nothing
    # the advised rerun (egos of another vType) is not refused as "an interrupted build with other settings"
    code, err = _run(["build", "--preset", "tiny", "--scenario", str(dst), "--out", str(tmp_path / "o"),
                      "--no-progress", "--set", 'sim.ego_vtypes=["basic"]'], capsys)
    assert "interrupted build" not in err


@pytest.mark.parametrize("edit, match", [
    (lambda t: t.replace('<vType id="behaviour" vClass="passenger"', '<vType id="behaviour" vClass="truck"'),
     "the egos of vType 'behaviour' have vClass 'truck', which the expert cannot drive"),
    (lambda t: t.replace('<route id="B_main"', '<route id="B_one" edges="B1"/>\n    <route id="B_main"').replace(
        '<vehicle id="ego.5" type="behaviour" route="B_main" depart="0.00" departEdge="1"',
        '<vehicle id="ego.5" type="behaviour" route="B_one" depart="0.00" departEdge="0"'),
     "ego 'ego.5' of vType 'behaviour' has a route of 1 edge(s) (B1)"),
])
def test_egos_the_expert_cannot_drive(tmp_path, capsys, edit, match):
    dst = _tiny_variant(tmp_path, "bad", edit)
    code, err = _run(["build", "--preset", "tiny", "--scenario", str(dst), "--out", str(tmp_path / "o"),
                      "--no-progress"], capsys)
    assert code == 2 and match in err and "\n" not in err


def test_egos_that_never_meet_a_hazard(tmp_path, capsys):
    """A hazard zone of a millimetre: no ego ever reacts to anything, and the build says so."""
    code, err = _run(["build", "--preset", "tiny", "--out", str(tmp_path / "o"), "--no-progress",
                      "--set", "expert.min_proximity=0.001", "--set", "expert.proximity_time=0",
                      "--set", "expert.braking_distance=0", "--set", "expert.braking_time=0",
                      "--set", "expert.emergency_decel=1e9"], capsys)
    assert code == 2 and "the egos never met a hazard" in err
    assert "scenes whose expert has a real hazard vehicle: 0 of" in err
    assert not list((tmp_path / "o").glob("data/*/*/*.parquet"))


def test_scenario_folder_without_sumocfg(tmp_path, capsys):
    code, err = _run(["build", "--preset", "tiny", "--scenario", str(tmp_path), "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and "expected exactly one .sumocfg, found 0" in err


def test_show_info_validate(tiny_dataset, tmp_path, capsys):
    assert main(["validate", str(tiny_dataset)]) == 0
    assert "valid (" in capsys.readouterr().out
    assert main(["info", str(tiny_dataset)]) == 0
    out = capsys.readouterr().out
    assert "train: 72 rows" in out and "n_normal=3 n_ghost=2: 24" in out and "throttle" in out
    png = tmp_path / "s.png"
    assert main(["show", str(tiny_dataset), "--out", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    code, err = _run(["show", str(tiny_dataset), "--sample", "nope", "--out", str(png)], capsys)
    assert code == 3 and "no sample with sample_id 'nope'" in err


def test_console_script_exit_code(tmp_path):
    exe = Path(sys.executable).with_name("rlrn-data")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "rlrn_data.cli"]
    p = subprocess.run([*cmd, "validate", str(tmp_path / "none")], capture_output=True, text=True)
    assert p.returncode == 3 and p.stderr.startswith("rlrn-data: error: ")
    h = subprocess.run([*cmd, "build", "--help"], capture_output=True, text=True)
    assert h.returncode == 0 and "--workers" in h.stdout and "resumes" in h.stdout


def _cmd():
    exe = Path(sys.executable).with_name("rlrn-data")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "rlrn_data.cli"]


@pytest.mark.parametrize("damage, match", [
    (lambda p: p.write_bytes(p.read_bytes()[:200]), "bytes, the manifest says"),
    (lambda p: p.unlink(), "shard listed in the manifest is missing"),
])
def test_info_on_a_truncated_or_missing_shard_is_one_line(tiny_copy, capsys, damage, match):
    damage(next(tiny_copy.glob("data/train/*/*.parquet")))
    code, err = _run(["info", str(tiny_copy)], capsys)
    assert code == 3 and err.startswith("rlrn-data: error: ") and match in err and "\n" not in err


@pytest.mark.parametrize("edit, match", [
    (lambda m: [], "the manifest must be a JSON object"),
    (lambda m: m | {"shards": None}, "shards"),
    (lambda m: m | {"shards": [{k: v for k, v in m["shards"][0].items() if k != "path"}]}, "path"),
    (lambda m: m | {"shards": [m["shards"][0] | {"rows": "16"}]}, "rows"),
    (lambda m: m | {"shards": [m["shards"][0] | {"path": "../../etc/passwd"}]}, "leaves the dataset folder"),
])
@pytest.mark.parametrize("command", ["validate", "info"])
def test_manifest_edge_cases_are_one_line_exit_3(tiny_copy, capsys, edit, match, command):
    path = tiny_copy / "manifest.json"
    path.write_text(json.dumps(edit(json.loads(path.read_text()))))
    code, err = _run([command, str(tiny_copy)], capsys)
    assert code == 3 and err.startswith("rlrn-data: error: ") and match in err and "\n" not in err


def test_a_manifest_that_is_not_utf8(tiny_copy, capsys):
    (tiny_copy / "manifest.json").write_bytes(b"\xff\xfe{]")
    code, err = _run(["validate", str(tiny_copy)], capsys)
    assert code == 3 and "not a UTF-8 text file" in err


def test_a_config_file_that_is_not_utf8(tmp_path, capsys):
    cfg = tmp_path / "c.json"
    cfg.write_bytes(b"\x89PNG\r\n\x1a\n\x00\xff")
    code, err = _run(["build", "--preset", "tiny", "--config", str(cfg), "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and f"{cfg}: not a UTF-8 text file" in err and not (tmp_path / "o").exists()


def test_show_that_cannot_write_is_one_line_without_opencv_noise(tiny_dataset, tmp_path):
    p = subprocess.run([*_cmd(), "show", str(tiny_dataset), "--out", "/sys/rlrn.png"], capture_output=True, text=True)
    assert p.returncode == 3 and p.stderr.count("\n") == 1 and "WARN" not in p.stderr
    assert p.stderr.startswith("rlrn-data: error: ")


@pytest.mark.parametrize("args", [["presets", "--dump", "paper"], ["info", "{data}"]])
def test_output_piped_to_head_is_not_an_error(tiny_dataset, args):
    args = [a.replace("{data}", str(tiny_dataset)) for a in args]
    p = subprocess.Popen([*_cmd(), *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    p.stdout.readline()
    p.stdout.close()  # as `| head -1` does
    err = p.stderr.read().decode()
    assert p.wait(timeout=60) == 0 and "Traceback" not in err and "BrokenPipe" not in err


def test_quiet_and_version_on_both_sides_of_the_subcommand(tiny_dataset, capsys):
    assert main(["-q", "validate", str(tiny_dataset)]) == 0
    assert main(["validate", "-q", str(tiny_dataset)]) == 0
    capsys.readouterr()
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0 and capsys.readouterr().out.startswith("rlrn-data 0.")


def test_sigterm_during_a_build_stops_workers_and_leaves_no_temporaries(tmp_path):
    """SIGTERM (a scheduler's kill) while two workers simulate: exit 130 with one line, every worker gone,
    no temporary; the same command then resumes to the finished dataset."""
    import os
    import signal
    import time

    out = tmp_path / "term"
    # a longer train split than tiny's, so that the build is still running when the signal comes
    cmd = [*_cmd(), "build", "--preset", "tiny", "--out", str(out), "--workers", "2", "--no-progress",
           "--set", "splits.train.samples_per_partition=400"]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    children: set[int] = set()
    deadline = time.time() + 60
    while len(children) < 2 and time.time() < deadline:  # wait for the pool to start
        time.sleep(0.1)
        for task in Path(f"/proc/{p.pid}/task").glob("*/children"):
            children |= {int(c) for c in task.read_text().split()}
    assert len(children) >= 2, "the pool did not start"
    time.sleep(1.0)
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    assert err.strip().splitlines()[-1].startswith("rlrn-data: interrupted") and "Traceback" not in err
    time.sleep(0.5)
    alive = []
    for pid in children:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().split()[2]
        except FileNotFoundError:
            continue
        if state != "Z":
            alive.append(pid)
            os.kill(pid, signal.SIGKILL)
    assert alive == []
    assert not list(out.rglob("*.tmp"))
    assert subprocess.run(cmd, capture_output=True, text=True).returncode == 0


@pytest.mark.parametrize("edit, code, match", [
    (lambda m: [], 3, "not empty and holds no rlrn dataset or build"),
    (lambda m: m | {"shards": None}, 0, ""),
    (lambda m: m | {"shards": [{k: v for k, v in s.items() if k != "path"} for s in m["shards"]]}, 0, ""),
    (lambda m: m | {"shards": [s | {"rows": "16"} for s in m["shards"]]}, 0, ""),
    (lambda m: m | {"shards": [s | {"path": "../../" + s["path"]} for s in m["shards"]]}, 0, ""),
])
def test_build_on_manifest_edge_cases_repairs_or_refuses_in_one_line(tiny_copy, tiny_dataset, capsys, edit, code,
                                                                   match):
    """A finished dataset whose manifest was damaged: the build refuses it in one line, or rebuilds the
    manifest from its job records (no shard is simulated again or read outside OUT)."""
    import shutil
    path = tiny_copy / "manifest.json"
    path.write_text(json.dumps(edit(json.loads(path.read_text()))))
    if code == 3:
        shutil.rmtree(tiny_copy / ".rlrn")  # as a dataset handed over
    got, err = _run(["build", "--preset", "tiny", "--out", str(tiny_copy), "--no-progress"], capsys)
    assert got == code and match in err and "Traceback" not in err
    if code == 0:
        assert json.loads(path.read_text())["shards"] == json.loads((tiny_dataset / "manifest.json").read_text())["shards"]


def test_show_refuses_to_write_inside_a_dataset_or_to_no_file(tiny_copy, capsys):
    """A PNG inside OUT/data once broke pd.read_parquet(OUT/data) while validate still said valid."""
    png = tiny_copy / "data" / "look.png"
    code, err = _run(["show", str(tiny_copy), "--out", str(png)], capsys)
    assert code == 3 and f"show --out {png} lies inside the dataset folder {tiny_copy}" in err
    assert not png.exists()
    code, err = _run(["show", str(tiny_copy), "--out", ""], capsys)
    assert code == 2 and "show --out '': give the PNG file to write" in err


def test_build_and_merge_refuse_an_out_path_that_is_not_utf8(tiny_dataset, tmp_path, monkeypatch, capsys):
    """pyarrow and SUMO take UTF-8 names: before, the build's workers failed with a UnicodeEncodeError."""
    import os

    monkeypatch.chdir(tmp_path)
    out = os.fsdecode(b"\xff\xfe")
    assert main(["-q", "build", "--preset", "tiny", "--out", out]) == 3
    assert main(["-q", "merge", out, str(tiny_dataset), str(tiny_dataset)]) == 3
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 2 and all("OUT" in line and "is not valid UTF-8" in line for line in err), err
    assert list(tmp_path.iterdir()) == []


def test_build_and_merge_refuse_an_out_inside_another_dataset(tiny_dataset, tmp_path, capsys):
    """Both once wrote a dataset into t1/data/x, after which t1's readers and validate broke."""
    import shutil

    d = tmp_path / "t1"
    shutil.copytree(tiny_dataset, d)
    assert main(["-q", "build", "--preset", "tiny", "--out", str(d / "data" / "x")]) == 3
    assert main(["-q", "merge", str(d / "data" / "m"), str(tiny_dataset), str(d)]) == 3
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 2 and all(f"lies inside the dataset folder {d}" in line for line in err), err
    assert sorted(p.name for p in (d / "data").iterdir()) == ["eval", "train"]
    assert main(["validate", str(d)]) == 0


@pytest.mark.parametrize("argv", [["build", "--workers", "abc"], ["nosuch"], []])
def test_usage_errors_are_one_line(argv, capsys):
    with pytest.raises(SystemExit) as e:
        main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert e.value.code == 2 and len(err) == 1 and err[0].startswith("rlrn-data") and "--help" in err[0], err


def test_a_message_in_an_ascii_terminal_is_not_a_traceback(tmp_path):
    import os
    import subprocess
    import sys

    p = subprocess.run([sys.executable, "-m", "rlrn_data.cli", "info", str(tmp_path / "données")], capture_output=True,
                       text=True, env={**os.environ, "PYTHONIOENCODING": "ascii"}, timeout=120)
    lines = [x for x in p.stderr.splitlines() if "pyarrow" not in x]
    assert p.returncode == 3 and len(lines) == 1 and "donn\\xe9es" in lines[0], p.stderr
