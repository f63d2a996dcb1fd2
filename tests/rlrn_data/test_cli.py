"""The command line: bad input is one line on stderr and exit code 2, with nothing half-written."""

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
    (["validate", "{tmp}/o"], "does not exist"),
    (["info", "{tmp}"], "manifest.json is missing"),
])
def test_bad_input_is_one_line_and_exit_2(args, match, tmp_path, capsys):
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    code, err = _run(args, capsys)
    assert code == 2
    assert err.startswith("rlrn-data: error: ") and match in err and "\n" not in err
    assert not (tmp_path / "o").exists()  # nothing half-written


def test_out_is_a_file(tmp_path, capsys):
    f = tmp_path / "f"
    f.write_text("")
    code, err = _run(["build", "--preset", "tiny", "--out", str(f)], capsys)
    assert code == 2 and f"OUT {f} is a file" in err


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
    assert not list((tmp_path / "o").glob("split=*/**/*.parquet"))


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
    assert not list((tmp_path / "o").glob("split=*/**/*.parquet"))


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
    assert code == 2 and "no sample with sample_id 'nope'" in err


def test_console_script_exit_code(tmp_path):
    exe = Path(sys.executable).with_name("rlrn-data")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "rlrn_data.cli"]
    p = subprocess.run([*cmd, "validate", str(tmp_path / "none")], capture_output=True, text=True)
    assert p.returncode == 2 and p.stderr.startswith("rlrn-data: error: ")
    h = subprocess.run([*cmd, "build", "--help"], capture_output=True, text=True)
    assert h.returncode == 0 and "--workers" in h.stdout and "resumes" in h.stdout
