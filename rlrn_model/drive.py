"""Closed loop in SUMO (``rlrn-train drive``): trained policies, the expert and the fooled expert at the
wheel, on the same seeds and ghost tracks; phantom brakes, collisions, the follower's time to collision.

The loop itself (stepping, ghost tracks, the shared scene builder, the steer mapping) is
:mod:`rlrn_data.loop`; this module loads runs as policies, runs the episodes, scores them and
writes ``<out>/<dataset folder>/closed_loop.json``, ``closed_loop.md`` (also spliced into the
report's ``REPORT.md`` when there is one) and one short video per driver.

**Metrics**: :mod:`rlrn_model.closed_loop` (their definitions, aggregation and the markdown).

**Performance**: every episode records the closed-loop steps per second after the handover (SUMO,
the expert, ghosts, BEV and the policy's forward pass included) and the policy's share of it;
``make bench`` measures it with 1 ego and with 20.
"""

from __future__ import annotations

import json
import logging
import os
import pathlib
from dataclasses import asdict, replace
from typing import Any, Sequence

import numpy as np
import torch

from rlrn_common.files import (WriteError, check_writable_dir, json_default, json_text, missing_ancestor,
                               remove_empty_dirs, write_atomic)
from rlrn_data.config import MAX_ROUNDS, MAX_SEED, DatasetConfig
from rlrn_data.errors import DatasetError
from rlrn_data.loop import DRIVERS, Episode, GhostTrackConfig, LoopConfig
from rlrn_data.reader import dataset_above, open_dataset, reopenable
from rlrn_data.schema import schema_info

from .errors import CheckpointError, ConfigError
from .closed_loop import (CLOSED_LOOP_HEADING, DESCRIPTIVE_METRICS, MetricsConfig, aggregate, closed_loop_markdown,
                          episode_metrics, ordered_drivers, summary)
from .report import REPORT_MARK
from .runs import (MODEL_KEYS, check_inputs, discover_runs, git_commit, load_run_model, read_run_json,
                   resolve_device)

logger = logging.getLogger("rlrn_model")

RESULTS_VERSION = 1  # bump when closed_loop.json changes shape
FIGURE = "closed_loop.png"  # phantom brakes against at-fault collisions, one point per driver and ghost setting
VIDEO_TMP = ".tmp.mp4"  # a video is written to .<name>.tmp.mp4, moved into place when every episode is done
MAX_EPISODES = 10_000

# -- policies ---------------------------------------------------------------------------------------


def run_record(run_dir: pathlib.Path) -> dict:
    """The run's run.json, checked for the fields drive reads; a one-line CheckpointError otherwise."""
    path = run_dir / "run.json"
    if not run_dir.is_dir():
        raise CheckpointError(f"--run {run_dir}: no such run folder (rlrn-train fit writes runs/MODEL/RUN-ID)")
    if not path.exists():
        raise CheckpointError(f"--run {run_dir}: no run.json (is this a run folder of rlrn-train fit?)")
    rec = read_run_json(path)
    bad = None
    if not isinstance(rec, dict):
        bad = f"a JSON {type(rec).__name__}, not an object"
    elif not isinstance(rec.get("dataset", {}), dict) or not isinstance(rec.get("dataset", {}).get("root", ""), str):
        bad = "'dataset' is not {root: ..., ...}"
    elif not isinstance(rec.get("config", {}), dict) or not isinstance(rec.get("config", {}).get("model", {}), dict):
        bad = "'config' or 'config.model' is not an object"
    else:
        for key in ("history_len", "route_points", "bev_height", "bev_width"):
            v = rec.get("config", {}).get("model", {}).get(key, 0)
            if isinstance(v, bool) or not isinstance(v, int):
                bad = f"config.model.{key} = {v!r} is not an integer"
                break
    if bad:
        raise CheckpointError(f"{path}: damaged run record ({bad}); train the run again")
    return rec


def _training_roots(record: dict, run_dir: pathlib.Path | None) -> list[pathlib.Path]:
    """Where the run's training dataset may be: its recorded root as it stands (from here), and, for a
    relative root, from the folder fit ran in (the run folder less its recorded relative ``run_dir``)."""
    root = pathlib.Path(record["dataset"]["root"])
    found = [root]
    recorded = record.get("run_dir")
    if not root.is_absolute() and run_dir is not None and isinstance(recorded, str) and recorded:
        rel, here = pathlib.Path(recorded), pathlib.Path(os.path.abspath(run_dir))
        if not rel.is_absolute() and ".." not in rel.parts and here.parts[-len(rel.parts):] == rel.parts:
            found.append(here.parents[len(rel.parts) - 1] / root)
    return found


def dagger_round(record: dict, run_dir: pathlib.Path | None = None) -> dict[str, Any] | None:
    """``{"round": k, "beta": β}``: the last DAgger round in the run's training data (the largest
    ``rollout.round`` of its dataset's config and of the inputs its manifest was merged from; round 0 and
    β = 1 for the expert's states only). The dataset is looked for where fit ran (``run_dir``: the run
    folder, for a relative root: a drive started elsewhere finds it) and must still be what the run was
    trained on: the same content id, or the same settings (fingerprint: a run of an earlier content-id
    formula). None when it is gone, unreadable, rebuilt with other settings, or names a rollout whose
    round or β is not one ``rlrn-train dagger`` writes: the round is then unknown, not guessed. (A merge
    of a merge names only its direct inputs' rollouts.)"""
    dataset = record.get("dataset", {})
    if not isinstance(dataset.get("root"), str) or not dataset["root"]:
        return None
    for root in _training_roots(record, run_dir):
        try:
            ds = open_dataset(root, verify=False)
        except (DatasetError, OSError, ValueError):
            continue
        if ds.content_id == dataset.get("content") or ds.fingerprint == dataset.get("fingerprint"):
            break
    else:
        return None
    rollouts = [asdict(ds.config.rollout)]
    merged = ds.manifest.get("merged_from")
    if isinstance(merged, list):
        rollouts += [m["rollout"] for m in merged if isinstance(m, dict) and isinstance(m.get("rollout"), dict)]
    rounds = []
    for r in (r for r in rollouts if r.get("run")):
        k, beta = r.get("round"), r.get("beta")
        if (isinstance(k, bool) or not isinstance(k, int) or not 1 <= k <= MAX_ROUNDS or isinstance(beta, bool)
                or not isinstance(beta, (int, float)) or not 0.0 <= beta <= 1.0):
            return None  # a rollout of a round this rlrn never writes (NaN fails the range too)
        rounds.append((k, float(beta)))
    if not rounds:
        return {"round": 0, "beta": 1.0}
    k, beta = max(rounds)
    return {"round": k, "beta": beta}


def check_run_fits(run_dir: pathlib.Path, record: dict, cfg: DatasetConfig, where: str) -> None:
    """A run drives only with the inputs it was trained on: its dataset's history, route and BEV
    settings must be those of the loop's ``cfg`` (from ``where``)."""
    check_inputs(run_dir, record, cfg, where, "drive it")
    model_cfg = record.get("config", {}).get("model", {})
    info = schema_info(cfg)
    for key in ("history_len", "route_points", "bev_height", "bev_width"):
        if key in model_cfg and int(model_cfg[key]) != int(getattr(info, key)):
            raise CheckpointError(f"--run {run_dir}: the model was built for {key} = {model_cfg[key]} but {where} "
                                  f"gives {getattr(info, key)}")


class Policy:
    """A trained run as a closed-loop policy: numpy inputs (``rlrn_data.loop.policy_inputs``) -> actions
    (B, 3) steer, throttle, brake, one forward pass for all egos of a step."""

    def __init__(self, run_dir: pathlib.Path, cfg: DatasetConfig, device: torch.device):
        self.model, self.meta = load_run_model(run_dir, schema_info(cfg), device)
        self.device = device
        self.name = str(self.meta.get("model_name"))

    @torch.no_grad()
    def __call__(self, inputs: dict[str, np.ndarray]) -> np.ndarray:
        batch = {k: torch.from_numpy(np.ascontiguousarray(inputs[k])).to(self.device) for k in MODEL_KEYS}
        return self.model(batch)["action"].float().cpu().numpy()


# -- video ----------------------------------------------------------------------------------------


def render_frame(bev: np.ndarray, info: dict, scale: int = 8) -> np.ndarray:
    """One video frame (BGR uint8): the ego's BEV c_0 enlarged, its ghosts outlined in magenta, the
    driver's pedals and the shadow expert's brake as bars, time and speed as text."""
    import cv2

    from rlrn_data.geometry import box_corners

    h, w = bev.shape[:2]
    img = cv2.resize(np.ascontiguousarray(bev[..., ::-1]), (w * scale, h * scale), interpolation=cv2.INTER_NEAREST)
    mpp = info.get("meters_per_pixel", 1.25)
    boxes = np.asarray(info.get("ghost_boxes", np.zeros((0, 5))), np.float64).reshape(-1, 5)
    if len(boxes):
        corners = box_corners(boxes)  # (G, 4, 2) ego frame [m]
        px = np.stack([w / 2 + corners[..., 0] / mpp, h / 2 - corners[..., 1] / mpp], -1) * scale
        cv2.polylines(img, list(px.astype(np.int32)), True, (255, 0, 255), 2)
    panel = np.zeros((img.shape[0], 150, 3), np.uint8)
    for k, (name, value, colour) in enumerate((("throttle", info["throttle"], (0, 200, 0)),
                                                ("brake", info["brake"], (0, 0, 255)),
                                                ("expert brake", info["expert_brake"], (0, 160, 255)))):
        y0 = 40 + k * 70
        cv2.putText(panel, name, (8, y0), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (230, 230, 230), 1)
        cv2.rectangle(panel, (8, y0 + 8), (8 + int(130 * float(np.clip(value, 0, 1))), y0 + 28), colour, -1)
        cv2.rectangle(panel, (8, y0 + 8), (138, y0 + 28), (120, 120, 120), 1)
    text = [info["driver"], f"ghosts {info['ghost_mode']}", f"seed {info['seed']}", f"t {info['t']:.1f} s",
            f"{info['speed'] * 3.6:.0f} km/h"]
    for k, line in enumerate(text):
        cv2.putText(panel, line, (8, 260 + 20 * k), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (230, 230, 230), 1)
    return np.concatenate([img, panel], axis=1)


def write_video(path: pathlib.Path, frames: list[np.ndarray], fps: float) -> pathlib.Path:
    """MP4 (mp4v) through OpenCV at ``path`` (drive passes a temporary name and moves it into place
    when everything else is written)."""
    import cv2

    h, w = frames[0].shape[:2]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
    if not writer.isOpened():
        raise WriteError(f"{path}: OpenCV cannot write MP4 here")
    try:
        for f in frames:
            writer.write(f)
    finally:
        writer.release()
    return path


# -- the command ------------------------------------------------------------------------------------


def find_run(runs_root: pathlib.Path, model: str, dataset) -> pathlib.Path:
    """The latest finished run of ``model`` trained on ``dataset`` (what ``make drive MODEL=...`` uses)."""
    found = discover_runs(runs_root, dataset.content_id).get(model)
    if not found:
        raise CheckpointError(f"no finished {model} run under {runs_root} was trained on {dataset.root}; train one first, "
                              f"e.g. make train MODEL={model} DATA={dataset.root}")
    return found[0].path  # newest first


def loop_settings(loop: LoopConfig, m: MetricsConfig, seeds: list[int], modes: list[str], cfg: DatasetConfig,
                  fingerprint: str) -> dict:
    """What makes two drives comparable: a later drive with the same settings adds to the table."""
    return {"loop": asdict(loop), "metrics": asdict(m), "seeds": seeds, "ghosts": modes, "scenario": cfg.sim.scenario,
            "dataset_fingerprint": fingerprint}


def drive(runs: Sequence[str | pathlib.Path], data: str | None = None, scenario: str | None = None,
          ghosts: str = "both", episodes: int = 3, seed: int = 2001, loop: LoopConfig = LoopConfig(),
          out_root: str | pathlib.Path = "reports", video_seconds: float = 20.0, device: str = "auto",
          metrics: MetricsConfig = MetricsConfig(), progress: bool = True, force: bool = False) -> pathlib.Path:
    """Drive every run (and the expert and fooled expert) for ``episodes`` seeds from ``seed``, with
    and/or without ghosts; write the outputs (see the module docstring); returns closed_loop.json.

    The loop's settings are those of ``data`` (default: the first run's training dataset), with
    ``scenario`` (a registered name or a folder) in place of its scenario when given."""
    from tqdm import tqdm

    modes = _check_drive_args(episodes, seed, video_seconds, ghosts, loop)
    run_dirs, records, dataset, cfg = _loop_setting(runs, data, scenario)
    dev = resolve_device(device)
    torch.set_flush_denormal(True)
    threads = torch.get_num_threads()
    if dev.type == "cpu":  # one step's batch is small: more threads only fight SUMO and each other for the cores
        torch.set_num_threads(1)
    policies = [Policy(r, cfg, dev) for r in run_dirs]
    rounds = [dagger_round(rec, r) for rec, r in zip(records, run_dirs)]
    folder, created = _report_folder(out_root, dataset, force)
    seeds = list(range(seed, seed + episodes))
    settings = loop_settings(loop, metrics, seeds, modes, cfg, dataset.fingerprint)
    previous = _previous(folder / "closed_loop.json", settings)
    names = _driver_names(policies, run_dirs, previous)
    drivers = [("expert", None), ("fooled-expert", None)] + list(zip(names, policies))
    todo = [(n, p) for n, p in drivers if not (p is None and _has_every_figure(previous.get(n)))]  # the experts do not
    #   change, but one of an earlier drive without the phantom brakes' causes is driven again for them
    steps_per_episode = int(round(loop.duration / cfg.sim.step_length))
    bar = tqdm(total=len(todo) * len(modes) * len(seeds) * steps_per_episode, unit="step", disable=not progress,
               desc="drive", leave=False)
    results = {k: v for k, v in previous.items()}
    videos: dict[str, tuple[pathlib.Path, pathlib.Path]] = {}  # name -> (temporary, final): moved at the end
    done = False
    try:
        for name, policy in todo:
            per_mode = {mode: _drive_setting(cfg, loop, name, policy, mode, seeds, metrics, folder, videos,
                                             video_seconds if mode == modes[-1] else 0.0, bar.update)
                        for mode in modes}
            results[name] = {"kind": "policy" if policy is not None else name, "by_ghosts": per_mode,
                             "run": str(run_dirs[names.index(name)]) if policy is not None else None,
                             **({"model": policy.name, "dagger": rounds[names.index(name)]} if policy is not None
                                else {}),
                             "video": videos[name][1].name if name in videos else
                             previous.get(name, {}).get("video")}
        doc = {"format": "rlrn-closed-loop", "version": RESULTS_VERSION, "settings": settings,
               "dataset": reopenable(dataset.root), "git_commit": git_commit(), "drivers": ordered_drivers(results)}
        path = _write_drive(folder, doc, videos)
        done = True
    finally:
        bar.close()
        torch.set_num_threads(threads)
        if not done:  # nothing half-written: no stray video, no folder this call made and left empty
            for tmp, _ in videos.values():
                tmp.unlink(missing_ok=True)
            remove_empty_dirs(folder, created)
    return path


def _check_drive_args(episodes: int, seed: int, video_seconds: float, ghosts: str, loop: LoopConfig) -> list[str]:
    """The ghost settings to drive, after a one-line ConfigError for any argument out of range."""
    if not 1 <= episodes <= MAX_EPISODES:
        raise ConfigError(f"--episodes {episodes} is out of range (allowed: 1 to {MAX_EPISODES})")
    if not 0 <= seed <= MAX_SEED - episodes + 1:
        raise ConfigError(f"--seed {seed} is out of range (allowed: 0 to {MAX_SEED - episodes + 1} with --episodes "
                          f"{episodes}: SUMO takes seeds up to {MAX_SEED})")
    if not 0 <= video_seconds < 1e6:
        raise ConfigError(f"--video {video_seconds} is out of range (allowed: >= 0 s, finite)")
    modes = {"both": ["none", "on"], "none": ["none"], "on": ["on"]}.get(ghosts)
    if modes is None:
        raise ConfigError(f"--ghosts {ghosts!r} is not a ghost mode (known: none, on, both)")
    loop.check()
    return modes


def _loop_setting(runs: Sequence[str | pathlib.Path], data: str | None, scenario: str | None):
    """(the run folders, each once; their run.json; the dataset whose settings the loop takes; those settings, with
    ``scenario`` in place of its own), every run checked against them."""
    run_dirs: list[pathlib.Path] = []
    for r in map(pathlib.Path, runs):  # the same run given twice is driven once
        if r.resolve() not in {q.resolve() for q in run_dirs}:
            run_dirs.append(r)
    records = [run_record(r) for r in run_dirs]
    if data is None:
        if not records:
            raise ConfigError("drive needs --data when no --run is given")
        data = records[0].get("dataset", {}).get("root")
        if not data:
            raise CheckpointError(f"--run {run_dirs[0]}: its run.json names no dataset; pass --data")
    try:
        dataset = open_dataset(data, verify=False)
    except DatasetError as e:
        raise DatasetError(f"{e} (the loop takes its scenario, expert, ghosts and BEV settings from it)") from None
    cfg = dataset.config
    where = f"the settings of {data}"
    if scenario is not None:
        cfg = replace(cfg, sim=replace(cfg.sim, scenario=scenario))
        where += f" with scenario {scenario!r}"
    for r, rec in zip(run_dirs, records):
        check_run_fits(r, rec, cfg, where)
    return run_dirs, records, dataset, cfg


def _driver_names(policies: list[Policy], run_dirs: list[pathlib.Path], previous: dict | None = None) -> list[str]:
    """Each policy's model name, with its run id where two runs of one model are driven, or where the report
    folder's kept drivers (``previous``) hold another run of that model: a sweep driven one run at a time
    keeps every run. A run driven again keeps its name (its entry is replaced)."""
    previous = previous or {}
    kept = {_same_path(d.get("run")): name for name, d in previous.items()
            if isinstance(d, dict) and d.get("kind") == "policy" and d.get("run")}
    names: list[str] = []
    for p, r in zip(policies, run_dirs):
        if _same_path(r) in kept:
            names.append(kept[_same_path(r)])
            continue
        alone = [q.name for q in policies].count(p.name) == 1
        candidates = [p.name] * alone + [f"{p.name} ({r.name})", f"{p.name} ({r})", f"{p.name} ({r.resolve()})"]
        names.append(next((c for c in candidates if c not in set(names) | set(previous)), candidates[-1]))
    return names


def _same_path(path: str | pathlib.Path | None) -> str:
    return str(pathlib.Path(path).resolve()) if path else ""


def _report_folder(out_root: str | pathlib.Path, dataset, force: bool) -> tuple[pathlib.Path, pathlib.Path | None]:
    """The dataset's report folder under ``out_root``, checked to be ours and writable, and cleared of the
    video temporaries of a killed drive; with the outermost folder this call created (or None)."""
    folder = pathlib.Path(out_root) / dataset.root.resolve().name
    above = dataset_above(folder)
    if above is not None:
        raise WriteError(f"drive --out {out_root}: {folder} lies inside the dataset folder {above}; write reports "
                         f"outside it (a dataset holds only what rlrn-data build wrote)")
    check_closed_loop_out(folder / "closed_loop.json", force)
    created = missing_ancestor(folder)
    check_writable_dir(folder, "drive --out: the report folder")
    for stale in folder.glob(f".drive-*{VIDEO_TMP}"):  # the video temporaries of a drive that was killed (SIGKILL)
        stale.unlink(missing_ok=True)
    return folder, created


def _drive_setting(cfg: DatasetConfig, loop: LoopConfig, name: str, policy, mode: str, seeds: list[int],
                   metrics: MetricsConfig, folder: pathlib.Path, videos: dict, video_seconds: float,
                   progress) -> dict[str, Any]:
    """One driver in one ghost setting over every seed: its aggregated metrics; the video of its first
    episode (when ``video_seconds``) into ``videos`` as (temporary, final)."""
    parts = []
    for k, s in enumerate(seeds):
        want_video = video_seconds > 0 and k == 0
        ep = Episode(cfg, loop, s, "policy" if policy is not None else name, mode, policy=policy,
                     frame_fn=_frame_fn(cfg) if want_video else None, video_seconds=video_seconds,
                     progress=progress, name=name)
        log = ep.run()
        parts.append(episode_metrics(log, metrics))
        if want_video and log.frames:
            final = folder / f"drive-{_slug(name)}.mp4"
            tmp = final.with_name(f".{final.stem}{VIDEO_TMP}")
            videos[name] = (write_video(tmp, log.frames, 1.0 / cfg.sampling.history_interval), final)
    row = aggregate(parts, metrics)
    logger.info("%s, ghosts %s: %s", name, mode, summary(row))
    return row


def _write_drive(folder: pathlib.Path, doc: dict, videos: dict) -> pathlib.Path:
    """The videos moved into place, the figure, closed_loop.json and .md, and the section spliced into
    REPORT.md."""
    from .figures import closed_loop_figure

    if closed_loop_figure(doc["drivers"], folder / FIGURE):
        doc["figure"] = FIGURE
    md = closed_loop_markdown(doc)
    for tmp, final in videos.values():
        tmp.replace(final)
    path = folder / "closed_loop.json"
    write_atomic(path, (json_text(doc, indent=1, default=json_default) + "\n").encode())
    write_atomic(folder / "closed_loop.md", ("\n".join(md) + "\n").encode())
    splice_report(folder / "REPORT.md", md)
    return path


def _slug(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "-" for c in name).strip("-")


def _frame_fn(cfg: DatasetConfig):
    mpp = cfg.raster.meters_per_pixel

    def fn(bev: np.ndarray, info: dict) -> np.ndarray:
        return render_frame(bev, {**info, "meters_per_pixel": mpp}, scale=max(1, 512 // bev.shape[0]))
    return fn


ROW_KEYS = ("episodes", "km", "phantom_brakes", "phantom_brakes_per_100km", "collisions_rear_end",
            "collisions_at_fault", "mean_speed", "jam_share", "ttc_below_share")  # what the table needs of a row


def _is_ours(doc: Any) -> bool:
    return isinstance(doc, dict) and doc.get("format") == "rlrn-closed-loop"


def _well_formed(doc: dict) -> bool:
    drivers = doc.get("drivers")
    if not isinstance(drivers, dict) or not isinstance(doc.get("settings"), dict):
        return False
    for d in drivers.values():
        if not isinstance(d, dict) or not isinstance(d.get("by_ghosts"), dict) or not d["by_ghosts"]:
            return False
        if not all(isinstance(r, dict) and all(k in r for k in ROW_KEYS) for r in d["by_ghosts"].values()):
            return False
    return True


def check_closed_loop_out(path: pathlib.Path, force: bool = False) -> None:
    """What drive writes beside ``path`` (closed_loop.json, closed_loop.md, drive-*.mp4) must be its own when it
    is in the way: written by an earlier drive, as that drive's closed_loop.json says (its table and the
    videos it names). A user's file is never replaced, unless ``force``."""
    if force:
        return
    doc = None
    if path.exists():
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError, OSError):
            doc = None
        if not _is_ours(doc):
            raise WriteError(f"{path} exists and is not a closed-loop file of rlrn-train drive; move it away, "
                             f"choose another --out, or pass --force to replace it")
    ours = set()
    if doc is not None:
        ours = {"closed_loop.md", doc.get("figure")} | {d.get("video") for d in (doc.get("drivers") or {}).values()
                                                        if isinstance(d, dict)}
    for other in [path.with_name("closed_loop.md"), path.with_name(FIGURE), *sorted(path.parent.glob("drive-*.mp4"))]:
        if other.exists() and other.name not in ours:
            raise WriteError(f"{other} exists and was not written by an earlier rlrn-train drive here; move it away, "
                             f"choose another --out, or pass --force to replace it")


FIGURES = ("phantom_brakes_by_ghost", "phantom_ghost_age")  # of every row; a kept expert without one is driven again


def _has_every_figure(entry: Any) -> bool:
    """Whether a kept driver entry has every figure this version writes (an expert of an earlier drive
    without ``phantom_brakes_by_ghost`` or ``phantom_ghost_age`` is driven again: the cause table needs
    the fooled expert's)."""
    rows = entry.get("by_ghosts") if isinstance(entry, dict) else None
    return isinstance(rows, dict) and all(isinstance(r, dict) and all(k in r for k in FIGURES) for r in rows.values())


def _previous(path: pathlib.Path, settings: dict) -> dict:
    """The drivers of an earlier closed_loop.json made with the same settings (they are kept, and the
    experts are not driven again); {} otherwise (the file is then replaced)."""
    if not path.is_file():
        return {}
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError, OSError):
        return {}  # a user's file that --force replaces
    if not _is_ours(doc) or doc.get("version") != RESULTS_VERSION or not _well_formed(doc):
        logger.warning("%s is of another version or damaged; it is replaced", path)
        return {}
    want = json.loads(json.dumps(settings))
    if _of_before(doc.get("settings"), want) != want:
        logger.warning("%s was made with other settings (loop, metrics, seeds, ghost settings, scenario or dataset); "
                       "it is replaced", path)
        return {}
    return dict(doc["drivers"])


def _of_before(old: Any, want: dict) -> Any:
    """The settings of a file written before the metrics of :data:`DESCRIPTIVE_METRICS` existed, with them
    filled in as ``want`` has them: no rate depends on them, and its drivers, which lack the figures they
    set, are left out of the table they shape. A file that has them keeps them."""
    if not isinstance(old, dict) or not isinstance(old.get("metrics"), dict):
        return old
    metrics = {k: want["metrics"][k] for k in DESCRIPTIVE_METRICS if k not in old["metrics"]}
    return {**old, "metrics": {**old["metrics"], **metrics}}


def splice_report(report: pathlib.Path, md: list[str]) -> bool:
    """Put the closed-loop section into a REPORT.md that ``rlrn-train report`` wrote (replacing an
    earlier section: from its exact heading line to the next ``## `` line). A REPORT.md of anybody
    else is left alone. Returns whether it was changed."""
    if not report.is_file():
        return False
    try:
        text = report.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return False
    if REPORT_MARK not in text:
        logger.warning("%s was not written by rlrn-train report; the closed-loop table is in closed_loop.md only", report)
        return False
    lines = text.rstrip("\n").split("\n")
    if CLOSED_LOOP_HEADING in lines:
        start = lines.index(CLOSED_LOOP_HEADING)
        end = next((i for i in range(start + 1, len(lines)) if lines[i].startswith("## ")), len(lines))
        lines = lines[:start] + lines[end:]
    while lines and not lines[-1].strip():
        lines.pop()
    write_atomic(report, ("\n".join(lines) + "\n\n" + "\n".join(md) + "\n").encode())
    return True


__all__ = ["DRIVERS", "GhostTrackConfig", "LoopConfig", "MetricsConfig", "Policy", "aggregate", "drive",
           "episode_metrics", "closed_loop_markdown", "render_frame"]
