"""Building: determinism, resume after a kill, the lock, disk full, bad OUT folders."""

from __future__ import annotations

import errno
import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import pyarrow.parquet as pq
import pytest

from rlrn_data import writer
from rlrn_data.build import build_dataset
from rlrn_data.errors import DatasetError
from rlrn_data.schema import SCHEMA_VERSION
from rlrn_data.writer import build_lock

QUIET = dict(progress=False, log=lambda m: None)


def _shards(root: Path) -> dict[str, str]:
    m = json.loads((root / "manifest.json").read_text())
    return {s["path"]: s["sha256"] for s in m["shards"]}


def _files(root: Path) -> list[str]:
    return sorted(p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file() and ".rlrn" not in p.parts)


def test_same_seed_same_content(tiny_dataset, tiny_cfg, tmp_path):
    out = tmp_path / "again"
    build_dataset(tiny_cfg, out, workers=1, **QUIET)
    assert _shards(out) == _shards(tiny_dataset)
    # the manifest holds no time stamps or output paths: it is identical too
    assert (out / "manifest.json").read_text() == (tiny_dataset / "manifest.json").read_text()


def test_content_does_not_depend_on_workers(tiny_dataset, tiny_cfg, tmp_path):
    out = tmp_path / "two"
    build_dataset(tiny_cfg, out, workers=2, **QUIET)
    assert _shards(out) == _shards(tiny_dataset)


def test_other_seed_other_content(tiny_dataset, tiny_cfg, tmp_path):
    cfg = tiny_cfg.with_overrides({"splits.train.seeds": [2], "splits.eval.seeds": [1002]})
    out = tmp_path / "other"
    build_dataset(cfg, out, workers=1, **QUIET)
    assert set(_shards(out).values()).isdisjoint(_shards(tiny_dataset).values())


def test_manifest_records_what_the_issue_asks(tiny_dataset, tiny_cfg):
    m = json.loads((tiny_dataset / "manifest.json").read_text())
    assert m["schema_version"] == SCHEMA_VERSION and m["fingerprint"] == tiny_cfg.fingerprint()
    assert m["config"] == tiny_cfg.to_dict()
    assert m["versions"]["libsumo"] not in ("", None)
    assert m["seeds"] == {"train": [1], "eval": [1001]}
    assert "collisions" in m and "teleports" in m
    for s in m["shards"]:
        assert {"path", "rows", "sha256", "bytes"} <= set(s)
        assert pq.ParquetFile(tiny_dataset / s["path"]).metadata.num_rows == s["rows"]
    card = (tiny_dataset / "README.md").read_text()
    assert card.startswith("---\npretty_name: ") and "\n---\n\n# rlrn dataset `tiny`" in card


def test_rerun_of_a_finished_dataset_keeps_it(tiny_copy, tiny_cfg):
    before = _shards(tiny_copy)
    logs = []
    build_dataset(tiny_cfg, tiny_copy, workers=1, progress=False, log=logs.append)
    assert _shards(tiny_copy) == before
    assert any("2 finished job(s) kept, 0 to run" in m for m in logs)


def _tree(root):
    """Every file under root (following no link) with its bytes."""
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file() and not p.is_symlink()}


def test_a_rerun_never_removes_a_file_it_did_not_write(tiny_copy, tiny_cfg):
    """A user's file where the shards go (a copy of a shard, say) once vanished, silently, on a rerun: now the
    build refuses in one line that names it, and changes nothing."""
    shard = next(tiny_copy.glob("data/train/*/*.parquet"))
    mine = shard.with_name("mine.parquet")
    mine.write_bytes(shard.read_bytes())
    before = _tree(tiny_copy)
    with pytest.raises(DatasetError, match=f"{mine}: a file that no build of these settings writes is where the "
                                           f"shards go; rlrn never removes a file it did not write"):
        build_dataset(tiny_cfg, tiny_copy, workers=1, **QUIET)
    assert _tree(tiny_copy) == before


@pytest.mark.parametrize("link", [".rlrn", "data", "data/train", "manifest.json"])
def test_a_symbolic_link_inside_out_is_refused_and_nothing_is_written_through_it(tiny_copy, tiny_cfg, tmp_path,
                                                                                link):
    """A symlinked OUT/.rlrn once made a build overwrite a user's build.json, truncate their lock and delete
    their jobs/config.json; a symlinked OUT/data let a rerun delete files outside OUT."""
    elsewhere = tmp_path / "users"
    target = tiny_copy / link
    shutil.move(str(target), str(elsewhere))
    target.symlink_to(elsewhere, target_is_directory=elsewhere.is_dir())
    if link == ".rlrn":
        (elsewhere / "build.json").write_text("the user's")
    (tmp_path / "users-extra.parquet").write_bytes(b"x")
    before, theirs = _tree(tiny_copy), (_tree(elsewhere) if elsewhere.is_dir() else elsewhere.read_bytes())
    with pytest.raises(DatasetError, match=f"{target} is a symbolic link; a build writes only into folders and files "
                                           f"of its own"):
        build_dataset(tiny_cfg, tiny_copy, workers=1, **QUIET)
    assert _tree(tiny_copy) == before
    assert (_tree(elsewhere) if elsewhere.is_dir() else elsewhere.read_bytes()) == theirs


def test_resume_after_a_killed_run(tiny_dataset, tiny_cfg, tmp_path):
    """SIGKILL the build right after its first job is published; the re-run keeps that job."""
    out = tmp_path / "killed"
    script = f"""
import os, signal
from rlrn_data import build
from rlrn_data.config import get_preset
real = build._job_main
def job_then_die(*a, **k):
    rec = real(*a, **k)
    os.kill(os.getpid(), signal.SIGKILL)
build._job_main = job_then_die
build.build_dataset(get_preset("tiny"), {str(out)!r}, workers=1, progress=False)
"""
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert proc.returncode == -signal.SIGKILL
    assert not (out / "manifest.json").exists()
    # a stray temporary as a killed writer leaves it
    folder = next(out.glob("data/*/*"))
    stray, ours = folder / ".eval-s001001-000.parquet.tmp", folder / ".eval-s001001-001.parquet.0123abcd.tmp"
    mine = folder / ".mine.tmp"  # a user's file of the same suffix: never ours to remove
    for f in (stray, ours, mine):
        f.write_bytes(b"half a shard")
    logs = []
    build_dataset(tiny_cfg, out, workers=1, progress=False, log=logs.append)
    assert any("1 finished job(s) kept, 1 to run" in m for m in logs)
    assert not stray.exists() and not ours.exists() and mine.read_bytes() == b"half a shard"
    mine.unlink()
    assert _shards(out) == _shards(tiny_dataset)


def test_damaged_job_record_is_redone(tiny_copy, tiny_cfg, tiny_dataset):
    (tiny_copy / "manifest.json").unlink()
    shard = next(tiny_copy.glob("data/train/*/*.parquet"))
    shard.write_bytes(shard.read_bytes()[:100])  # truncated by a crash
    logs = []
    build_dataset(tiny_cfg, tiny_copy, workers=1, progress=False, log=logs.append)
    assert any("does not match its shards" in m for m in logs)
    assert _shards(tiny_copy) == _shards(tiny_dataset)


def test_copied_dataset_without_build_records_is_adopted_not_rebuilt(tiny_dataset, tiny_cfg, tmp_path, monkeypatch):
    """A dataset handed over without its .rlrn/ (cp -r of the visible files): a rerun of `make dataset`
    keeps every shard and simulates nothing."""
    import rlrn_data.build as build_mod

    out = tmp_path / "copied"
    shutil.copytree(tiny_dataset, out, ignore=shutil.ignore_patterns(".rlrn"))
    before = _shards(out)
    manifest = (out / "manifest.json").read_bytes()

    def no_simulation(*a, **k):
        raise AssertionError("a job was simulated again")
    monkeypatch.setattr(build_mod, "_job_main", no_simulation)
    logs = []
    build_dataset(tiny_cfg, out, workers=1, progress=False, log=logs.append)
    assert any("adopting its 2 job(s)" in m for m in logs)
    assert any("2 finished job(s) kept, 0 to run" in m for m in logs)
    assert _shards(out) == before
    assert json.loads((out / "manifest.json").read_bytes())["shards"] == json.loads(manifest)["shards"]


def test_copied_dataset_with_an_altered_shard_redoes_only_that_job(tiny_dataset, tiny_cfg, tmp_path):
    out = tmp_path / "copied"
    shutil.copytree(tiny_dataset, out, ignore=shutil.ignore_patterns(".rlrn"))
    shard = next(out.glob("data/eval/*/*.parquet"))
    shard.write_bytes(shard.read_bytes()[:-10])
    logs = []
    build_dataset(tiny_cfg, out, workers=1, progress=False, log=logs.append)
    assert any("adopting its 1 job(s)" in m for m in logs)
    assert any("1 finished job(s) kept, 1 to run" in m for m in logs)
    assert _shards(out) == _shards(tiny_dataset)


def test_other_settings_on_the_same_out_are_refused(tiny_copy, tiny_cfg):
    cfg = tiny_cfg.with_overrides({"ghosts.speed_sigma": 1.0})
    with pytest.raises(DatasetError, match="holds a dataset made with other settings"):
        build_dataset(cfg, tiny_copy, workers=1, **QUIET)


def test_lock_refuses_a_second_build(tmp_path, tiny_cfg):
    out = tmp_path / "locked"
    out.mkdir()
    with build_lock(out):
        with pytest.raises(DatasetError, match=r"being written by another build \(pid \d+"):
            build_dataset(tiny_cfg, out, workers=1, **QUIET)
    assert not list(out.glob("data"))


def test_disk_full_publishes_nothing(tmp_path, tiny_cfg, monkeypatch):
    calls = {"n": 0}
    real = writer.pq.write_table

    def full(table, where, **kw):
        calls["n"] += 1
        if calls["n"] == 3:
            Path(where).write_bytes(b"partial")
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(table, where, **kw)

    monkeypatch.setattr(writer.pq, "write_table", full)
    out = tmp_path / "full"
    with pytest.raises(DatasetError, match="disk full while writing .*nothing of job train-s000001 was published"):
        build_dataset(tiny_cfg, out, workers=1, **QUIET)
    assert not (out / "manifest.json").exists()
    assert _files(out) == []


@pytest.mark.parametrize("name", ["train-s000001.json", "README.md", "manifest.json"])
def test_disk_full_outside_the_shards_is_one_line_and_resumable(tmp_path, tiny_dataset, disk_full_at, capsys, name):
    """ENOSPC at the job record, the card or the manifest: one line saying "disk full", exit 3, no
    temporary left; the same command afterwards finishes the same dataset."""
    from rlrn_data.cli import main

    out = tmp_path / "full"
    disk_full_at(name)
    assert main(["build", "--preset", "tiny", "--out", str(out), "--workers", "1", "-q"]) == 3
    err = capsys.readouterr().err.strip()
    assert err.startswith("rlrn-data: error: disk full while writing ") and name in err and "\n" not in err
    assert not [p for p in out.rglob("*.tmp")]
    assert not (out / "manifest.json").exists()
    disk_full_at.names.clear()
    assert main(["build", "--preset", "tiny", "--out", str(out), "--workers", "1", "-q"]) == 0
    assert _shards(out) == _shards(tiny_dataset)


def test_free_space_is_checked_before_writing(tmp_path, tiny_cfg, monkeypatch):
    monkeypatch.setattr(writer.shutil, "disk_usage", lambda p: SimpleNamespace(total=10**9, used=0, free=1000))
    with pytest.raises(DatasetError, match=r"not enough free disk space .* needs about \d+ MB, 0 MB are free"):
        build_dataset(tiny_cfg, tmp_path / "small", workers=1, **QUIET)
    assert not list((tmp_path / "small").glob("data"))


def test_out_is_a_file(tmp_path, tiny_cfg):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(DatasetError, match=f"OUT {f} is a file, not a folder"):
        build_dataset(tiny_cfg, f, workers=1, **QUIET)


def test_out_not_writable(tmp_path, tiny_cfg, monkeypatch):
    target = tmp_path / "ro"
    target.mkdir()
    target.chmod(0o500)
    if os.geteuid() == 0:  # root writes through mode bits: make the probe fail as it would for a user
        real = Path.write_bytes

        def refuse(self, data):
            if self.name.startswith(".rlrn-probe-"):
                raise PermissionError(13, "Permission denied")
            return real(self, data)
        monkeypatch.setattr(Path, "write_bytes", refuse)
    with pytest.raises(DatasetError, match=f"OUT {target} is not writable"):
        build_dataset(tiny_cfg, target, workers=1, **QUIET)


def test_out_that_cannot_be_created(tiny_cfg):
    target = Path("/sys/rlrn-out")  # sysfs refuses new folders, even to root
    with pytest.raises(DatasetError, match=f"OUT {target} cannot be created"):
        build_dataset(tiny_cfg, target, workers=1, **QUIET)


def test_out_holding_other_files_is_refused_and_left_alone(tmp_path, tiny_cfg):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "README.md").write_text("my notes")
    with pytest.raises(DatasetError, match=r"is not empty and holds no rlrn dataset or build \(README.md\)"):
        build_dataset(tiny_cfg, out, workers=1, **QUIET)
    assert sorted(p.name for p in out.iterdir()) == ["README.md"]
    assert (out / "README.md").read_text() == "my notes"


def test_failed_first_build_leaves_nothing_behind(tmp_path, tiny_cfg, monkeypatch):
    import rlrn_data.build as build_mod

    def boom(*a, **k):
        raise RuntimeError("simulated failure")
    monkeypatch.setattr(build_mod, "check_disk_space", boom)
    out = tmp_path / "new"
    with pytest.raises(RuntimeError, match="simulated failure"):
        build_dataset(tiny_cfg, out, workers=1, **QUIET)
    assert not out.exists()
    existing = tmp_path / "empty"
    existing.mkdir()
    with pytest.raises(RuntimeError):
        build_dataset(tiny_cfg, existing, workers=1, **QUIET)
    assert existing.is_dir() and not any(existing.iterdir())


def test_out_of_another_schema_version_is_refused(tiny_copy, tiny_cfg):
    m = json.loads((tiny_copy / "manifest.json").read_text())
    m["schema_version"] = 99
    (tiny_copy / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(DatasetError, match="schema version 99"):
        build_dataset(tiny_cfg, tiny_copy, workers=1, **QUIET)


def test_orphaned_worker_publishes_nothing(tmp_path, tiny_cfg):
    """A worker whose build process died (its parent changed) must not race a new build."""
    from rlrn_data.build import _job_main
    from rlrn_data.collector import plan_jobs

    out = tmp_path / "orphan"
    out.mkdir()
    job = plan_jobs(tiny_cfg)[1]
    not_my_parent = os.getpid()  # os.getppid() differs from it, as after the build was killed
    with pytest.raises(SystemExit, match="is gone; job eval-s001001 publishes nothing"):
        _job_main(job, tiny_cfg, out, None, build_pid=not_my_parent)
    assert _files(out) == [] and not (out / ".rlrn").exists()


def test_a_job_of_a_replaced_build_publishes_nothing(tmp_path, tiny_cfg):
    """A Ray task can outlive its killed driver; once a new build has taken OUT, it must not publish."""
    from rlrn_data.build import _job_main
    from rlrn_data.collector import plan_jobs

    out = tmp_path / "replaced"
    (out / ".rlrn").mkdir(parents=True)
    (out / ".rlrn" / "build.json").write_text(json.dumps({"build_id": "the-new-build"}))
    job = plan_jobs(tiny_cfg)[1]
    with pytest.raises(DatasetError, match=r"was taken over by another build while this one ran .*; job eval-s001001 "
                                           r"publishes nothing, the other build finishes the dataset"):
        _job_main(job, tiny_cfg, out, None, build_id="the-killed-build")
    assert _files(out) == [] and not list(out.rglob("*.tmp")) and not (out / ".rlrn" / "jobs").exists()
    rec = _job_main(job, tiny_cfg, out, None, build_id="the-new-build")  # its own build's job publishes
    assert rec["shards"] and (out / ".rlrn" / "jobs" / "eval-s001001.json").is_file()


def test_incidents_and_unrealised_commands_end_the_build_with_a_warning(tiny_dataset, tiny_cfg):
    from rlrn_data.build import incident_warnings
    from rlrn_data.card import render_card

    m = json.loads((tiny_dataset / "manifest.json").read_text())
    assert incident_warnings(m) == []
    bad = dict(m, collisions=3, ego_collisions=1, unrealised_share=0.02)
    warnings = incident_warnings(bad)
    assert len(warnings) == 2 and "3 collision(s) (egos involved: 1)" in warnings[0] and "2.00% of the ego steps" in warnings[1]
    records = [{"shards": [], "stats": dict(j, collisions=j["collisions"] + 2, ego_collisions=1)} for j in m["jobs"]]
    card = render_card(tiny_cfg, records, {k: m[k] for k in ("scenario", "versions", "interaction")})
    assert "> **Warning:** SUMO reported 4 collision(s) (egos involved: 2)" in card
    assert "**Warning**" not in (tiny_dataset / "README.md").read_text()


def test_out_of_the_previous_schema_version_says_how_to_rebuild(tiny_copy, tiny_cfg):
    m = json.loads((tiny_copy / "manifest.json").read_text())
    m["schema_version"] = 2
    (tiny_copy / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(DatasetError, match=f"schema version 2, this rlrn writes version 4; choose another OUT, or "
                                           f"remove {tiny_copy} to rebuild it \\(made by the CARLA-rule expert"):
        build_dataset(tiny_cfg, tiny_copy, workers=1, **QUIET)


def test_a_pool_worker_s_error_keeps_its_exit_code(tmp_path, tiny_cfg):
    """What a worker raises comes back with its message and its kind (a dataset problem exits 3)."""
    from rlrn_data import build as B
    from rlrn_data.collector import plan_jobs
    from rlrn_data.errors import RlrnDataError

    out = tmp_path / "taken"
    (out / ".rlrn").mkdir(parents=True)
    (out / ".rlrn" / "build.json").write_text(json.dumps({"build_id": "another-build"}))
    status, payload = B._pool_job((plan_jobs(tiny_cfg)[1], tiny_cfg, out, "this-build", None))
    assert status == "error" and payload[1] == 3 and "was taken over by another build" in payload[0]
    assert type(B._worker_error(payload)) is DatasetError
    assert type(B._worker_error(("no vehicle of vType", 2))) is RlrnDataError


def test_a_rerun_never_replaces_an_edited_card_without_force(tiny_copy, tiny_cfg):
    """A no-op rebuild once overwrote a card the user had edited: the manifest records the card's sha256."""
    card = tiny_copy / "README.md"
    assert json.loads((tiny_copy / "manifest.json").read_text())["card_sha256"] == hashlib.sha256(card.read_bytes()).hexdigest()
    card.write_text(card.read_text() + "\nOur team's notes.\n")
    edited = card.read_bytes()
    with pytest.raises(DatasetError, match=f"{card} was edited after the build .* pass --force"):
        build_dataset(tiny_cfg, tiny_copy, workers=1, **QUIET)
    assert card.read_bytes() == edited
    build_dataset(tiny_cfg, tiny_copy, workers=1, force=True, **QUIET)
    assert b"Our team's notes." not in card.read_bytes()
