"""Closed loop in SUMO (``rlrn-train drive``): trained policies, the expert and the fooled expert at the
wheel, on the same seeds and ghost tracks; phantom brakes, collisions, the follower's time to collision.

The loop itself (stepping, ghost tracks, the shared scene builder, the steer mapping) is
:mod:`rlrn_data.loop`; this module loads runs as policies, runs the episodes, scores them and
writes ``<out>/<dataset folder>/closed_loop.json``, ``closed_loop.md`` (also spliced into the
report's ``REPORT.md`` when there is one) and one short video per driver.

**Metrics** (:func:`episode_metrics`, constants in :class:`MetricsConfig`), per driver and ghost
setting, over the driven egos of every episode, with the episodes and km behind each:

* ``phantom_brakes_per_100km`` — events (a run of consecutive steps counts once) where the ego's
  realised deceleration exceeds ``phantom_decel`` while the shadow expert (the expert on the real
  state at the step before, with its own PID state) commands no brake (``brake <= no_brake``);
* ``hard_brakes_per_100km`` — the same events whatever the expert does (real hazards included), and
  the mean brake command, overall, beside the shadow expert's, and over the steps with a ghost in view;
* collisions involving an ego, each pair of vehicles once per episode: ``rear_end`` (the ego was
  SUMO's victim: hit by a follower) and ``at_fault`` (the ego was the collider);
* the follower's time to collision, ``gap / (v_follower - v_ego)`` when it closes in: the
  distribution (5 %, 25 %, 50 %) of each ego-episode's minimum, and the share of steps below ``ttc_low``;
* mean speed, km driven, and the share of steps below ``jam_ratio`` of the speed limit (a proxy for jams);
* ``action_error`` — the mean |throttle - expert throttle| and |brake - expert brake| at the steps
  where the driver chose a command (the shadow expert's are the reference), and for a policy
  ``steer_error``: |steer - the bicycle-model steer of the realised yaw rate|.

**Performance**: every episode records the closed-loop steps per second after the handover (SUMO,
the expert, ghosts, BEV and the policy's forward pass included) and the policy's share of it;
``make bench`` measures it with 1 ego and with 20.
"""

from __future__ import annotations

import json
import logging
import math
import pathlib
from dataclasses import asdict, dataclass, replace
from typing import Any, Sequence

import numpy as np
import torch

from rlrn_common.files import WriteError, check_writable_dir, json_text, write_atomic
from rlrn_data.config import DatasetConfig
from rlrn_data.errors import DatasetError
from rlrn_data.loop import DRIVERS, Episode, EpisodeLog, GhostTrackConfig, LoopConfig
from rlrn_data.reader import dataset_above, open_dataset, reopenable
from rlrn_data.schema import schema_info

from .errors import CheckpointError, ConfigError
from .report import REPORT_MARK, _jsonable, discover_runs, git_commit
from .runs import MODEL_KEYS, check_inputs, load_run_model, read_run_json, resolve_device

logger = logging.getLogger("rlrn_model")

RESULTS_VERSION = 1  # bump when closed_loop.json changes shape
VIDEO_TMP = ".tmp.mp4"  # a video is written to .<name>.tmp.mp4, moved into place when every episode is done
MAX_SEED = 2**31 - 1  # SUMO's --seed is a signed 32-bit integer
MAX_EPISODES = 10_000

@dataclass(frozen=True)
class MetricsConfig:
    """Thresholds of the closed-loop metrics (see the module docstring)."""

    phantom_decel: float = 3.0  # [m/s^2] a phantom brake decelerates harder than this ...
    no_brake: float = 0.01  # [-] ... while the shadow expert's brake is at most this
    ttc_low: float = 1.5  # [s] the follower's TTC below this counts as a near miss
    jam_ratio: float = 0.5  # [-] a step slower than this share of the speed limit counts as jammed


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


def check_run_fits(run_dir: pathlib.Path, record: dict, cfg: DatasetConfig, where: str) -> None:
    """A run drives only with the inputs it was trained on: its dataset's history, route and BEV
    settings must be those of the loop's ``cfg`` (from ``where``)."""
    check_inputs(run_dir, record, cfg, where, "drive it")
    model_cfg = record.get("config", {}).get("model", {})
    info = schema_info(cfg)
    for key in ("history_len", "route_points", "bev_height", "bev_width"):
        if key in model_cfg and int(model_cfg[key]) != int(getattr(info, key)):
            raise ConfigError(f"--run {run_dir}: the model was built for {key} = {model_cfg[key]} but {where} gives "
                              f"{getattr(info, key)}")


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


# -- metrics ----------------------------------------------------------------------------------------


def _runs_of(flag: np.ndarray) -> int:
    """Rising edges of a boolean sequence (a run of True counts once)."""
    f = np.asarray(flag, bool)
    return int(f[0]) + int((f[1:] & ~f[:-1]).sum()) if len(f) else 0


def episode_metrics(log: EpisodeLog, m: MetricsConfig) -> dict[str, Any]:
    """Sums and samples of one episode (aggregated by :func:`aggregate`)."""
    a = log.arrays()
    out: dict[str, Any] = {"steps": 0, "km": 0.0, "speed_sum": 0.0, "jam_steps": 0, "phantom_brakes": 0,
                           "ttc_low_steps": 0, "ttc_min": [], "action_abs": 0.0, "action_n": 0,
                           "steer_abs": 0.0, "steer_n": 0, "hard_brakes": 0, "brake_sum": 0.0,
                           "ghost_steps": 0, "brake_ghost_sum": 0.0, "expert_brake_sum": 0.0,
                           "rear_end": sum(1 for _, role, _ in log.collisions if role == "victim"),
                           "at_fault": sum(1 for _, role, _ in log.collisions if role == "collider"),
                           "ghosts_born": log.ghosts_born, "teleports": log.teleports,
                           "lane_change_requests": log.lane_change_requests,
                           "loop_steps": 0, "loop_time": log.loop_time, "policy_time": log.policy_time}
    if not len(a["t"]):
        return out
    dt = log.dt
    for r in np.unique(a["ego"]):
        sel = np.flatnonzero(a["ego"] == r)
        speed, accel = a["speed"][sel], a["accel"][sel]
        out["steps"] += len(sel)
        out["km"] += float(speed.sum() * dt / 1000.0)
        out["speed_sum"] += float(speed.sum())
        out["jam_steps"] += int((speed < m.jam_ratio * a["limit"][sel]).sum())
        # the acceleration realised in step t+1 answers the command of step t
        phantom = (accel[1:] < -m.phantom_decel) & (a["expert_brake"][sel][:-1] <= m.no_brake)
        out["phantom_brakes"] += _runs_of(phantom)
        out["hard_brakes"] += _runs_of(accel[1:] < -m.phantom_decel)
        brake = a["brake"][sel]
        seen = a["ghosts"][sel] > 0
        out["brake_sum"] += float(brake.sum())
        out["expert_brake_sum"] += float(a["expert_brake"][sel].sum())
        out["ghost_steps"] += int(seen.sum())
        out["brake_ghost_sum"] += float(brake[seen].sum())
        ttc = a["ttc"][sel]
        out["ttc_low_steps"] += int((ttc < m.ttc_low).sum())
        finite = ttc[np.isfinite(ttc)]
        out["ttc_min"].append(float(finite.min()) if len(finite) else math.inf)
        dec = a["decided"][sel]
        err = (np.abs(a["throttle"][sel] - a["expert_throttle"][sel])
               + np.abs(a["brake"][sel] - a["expert_brake"][sel])) / 2.0
        out["action_abs"] += float(err[dec].sum())
        out["action_n"] += int(dec.sum())
        if log.driver == "policy":
            out["steer_abs"] += float(np.abs(a["steer"][sel] - a["realised_steer"][sel])[dec].sum())
            out["steer_n"] += int(dec.sum())
    out["loop_steps"] = len(np.unique(a["t"]))
    return out


def aggregate(parts: Sequence[dict[str, Any]], m: MetricsConfig) -> dict[str, Any]:
    """One table row from the episodes of one driver and ghost setting."""
    s = {k: sum(p[k] for p in parts) for k in parts[0] if k != "ttc_min"}
    ttc_min = np.array([t for p in parts for t in p["ttc_min"]])
    finite = ttc_min[np.isfinite(ttc_min)]
    steps, km = max(s["steps"], 1), s["km"]
    q = (lambda p: float(np.percentile(finite, p)) if len(finite) else None)  # noqa: E731
    return {
        "episodes": len(parts), "km": km, "ego_steps": s["steps"],
        "phantom_brakes": s["phantom_brakes"],
        "phantom_brakes_per_100km": 100.0 * s["phantom_brakes"] / km if km > 0 else None,
        "hard_brakes": s["hard_brakes"], "hard_brakes_per_100km": 100.0 * s["hard_brakes"] / km if km > 0 else None,
        "mean_brake": s["brake_sum"] / steps, "mean_expert_brake": s["expert_brake_sum"] / steps,
        "ghost_in_view_share": s["ghost_steps"] / steps,
        "mean_brake_ghost_in_view": s["brake_ghost_sum"] / s["ghost_steps"] if s["ghost_steps"] else None,
        "collisions_rear_end": s["rear_end"], "collisions_at_fault": s["at_fault"],
        "follower_min_ttc_p5": q(5), "follower_min_ttc_p25": q(25), "follower_min_ttc_p50": q(50),
        "follower_min_ttc_egos": len(ttc_min), "ttc_below_share": s["ttc_low_steps"] / steps,
        "mean_speed": s["speed_sum"] / steps, "jam_share": s["jam_steps"] / steps,
        "action_error": s["action_abs"] / s["action_n"] if s["action_n"] else None,
        "steer_error": s["steer_abs"] / s["steer_n"] if s["steer_n"] else None,
        "ghosts_born": s["ghosts_born"], "teleports": s["teleports"],
        "lane_change_requests": s["lane_change_requests"],
        "steps_per_s": s["loop_steps"] / s["loop_time"] if s["loop_time"] > 0 else None,
        "policy_share": s["policy_time"] / s["loop_time"] if s["loop_time"] > 0 else None,
    }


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
        raise ConfigError(f"no finished {model} run under {runs_root} was trained on {dataset.root}; train one first, "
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
    dev = resolve_device(device)
    torch.set_flush_denormal(True)
    threads = torch.get_num_threads()
    if dev.type == "cpu":  # one step's batch is small: more threads only fight SUMO and each other for the cores
        torch.set_num_threads(1)
    policies = [Policy(r, cfg, dev) for r in run_dirs]
    names: list[str] = []
    for p, r in zip(policies, run_dirs):
        names.append(p.name if p.name not in names and [q.name for q in policies].count(p.name) == 1
                     else f"{p.name} ({r.name})")
    folder = pathlib.Path(out_root) / dataset.root.resolve().name
    above = dataset_above(folder)
    if above is not None:
        raise WriteError(f"drive --out {out_root}: {folder} lies inside the dataset folder {above}; write reports "
                         f"outside it (a dataset holds only what rlrn-data build wrote)")
    check_closed_loop_out(folder / "closed_loop.json", force)
    created = _missing_ancestor(folder)
    check_writable_dir(folder, "drive --out: the report folder")
    for stale in folder.glob(f".drive-*{VIDEO_TMP}"):  # the video temporaries of a drive that was killed (SIGKILL)
        stale.unlink(missing_ok=True)
    seeds = list(range(seed, seed + episodes))
    settings = loop_settings(loop, metrics, seeds, modes, cfg, dataset.fingerprint)
    previous = _previous(folder / "closed_loop.json", settings)
    drivers = [("expert", None), ("fooled-expert", None)] + list(zip(names, policies))
    todo = [(n, p) for n, p in drivers if not (p is None and n in previous)]  # the experts do not change
    steps_per_episode = int(round(loop.duration / cfg.sim.step_length))
    bar = tqdm(total=len(todo) * len(modes) * len(seeds) * steps_per_episode, unit="step", disable=not progress,
               desc="drive", leave=False)
    results = {k: v for k, v in previous.items()}
    videos: dict[str, tuple[pathlib.Path, pathlib.Path]] = {}  # name -> (temporary, final): moved at the end
    done = False
    try:
        for name, policy in todo:
            per_mode = {}
            for mode in modes:
                parts = []
                for k, s in enumerate(seeds):
                    want_video = video_seconds > 0 and mode == modes[-1] and k == 0
                    ep = Episode(cfg, loop, s, "policy" if policy is not None else name, mode, policy=policy,
                                 frame_fn=_frame_fn(cfg) if want_video else None, video_seconds=video_seconds,
                                 progress=bar.update, name=name)
                    log = ep.run()
                    parts.append(episode_metrics(log, metrics))
                    if want_video and log.frames:
                        final = folder / f"drive-{_slug(name)}.mp4"
                        tmp = final.with_name(f".{final.stem}{VIDEO_TMP}")
                        videos[name] = (write_video(tmp, log.frames, 1.0 / cfg.sampling.history_interval), final)
                per_mode[mode] = aggregate(parts, metrics)
                logger.info("%s, ghosts %s: %s", name, mode, _summary(per_mode[mode]))
            results[name] = {"kind": "policy" if policy is not None else name, "by_ghosts": per_mode,
                             "run": str(run_dirs[names.index(name)]) if policy is not None else None,
                             "video": videos[name][1].name if name in videos else
                             previous.get(name, {}).get("video")}
        doc = {"format": "rlrn-closed-loop", "version": RESULTS_VERSION, "settings": settings,
               "dataset": reopenable(dataset.root), "git_commit": git_commit(), "drivers": _ordered_drivers(results)}
        md = closed_loop_markdown(doc)
        for tmp, final in videos.values():
            tmp.replace(final)
        path = folder / "closed_loop.json"
        write_atomic(path, (json_text(doc, indent=1, default=_jsonable) + "\n").encode())
        write_atomic(folder / "closed_loop.md", ("\n".join(md) + "\n").encode())
        splice_report(folder / "REPORT.md", md)
        done = True
    finally:
        bar.close()
        torch.set_num_threads(threads)
        if not done:  # nothing half-written: no stray video, no folder this call made and left empty
            for tmp, _ in videos.values():
                tmp.unlink(missing_ok=True)
            _remove_if_empty(folder, created)
    return path


def _missing_ancestor(folder: pathlib.Path) -> pathlib.Path | None:
    """The outermost folder of ``folder``'s path that does not exist yet (what mkdir -p will make)."""
    missing = None
    for f in [folder, *folder.parents]:
        if f.exists():
            break
        missing = f
    return missing


def _remove_if_empty(folder: pathlib.Path, created: pathlib.Path | None) -> None:
    if created is None:
        return
    f = folder
    while True:
        try:
            f.rmdir()  # only an empty folder goes
        except OSError:
            return
        if f == created:
            return
        f = f.parent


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
        ours = {"closed_loop.md"} | {d.get("video") for d in (doc.get("drivers") or {}).values() if isinstance(d, dict)}
    for other in [path.with_name("closed_loop.md"), *sorted(path.parent.glob("drive-*.mp4"))]:
        if other.exists() and other.name not in ours:
            raise WriteError(f"{other} exists and was not written by an earlier rlrn-train drive here; move it away, "
                             f"choose another --out, or pass --force to replace it")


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
    if doc.get("settings") != json.loads(json.dumps(settings)):
        logger.warning("%s was made with other settings (loop, seeds, ghost settings, scenario or dataset); it is "
                       "replaced", path)
        return {}
    return dict(doc["drivers"])


def _ordered_drivers(results: dict) -> dict:
    order = ["expert", "fooled-expert"] + sorted(k for k in results if k not in ("expert", "fooled-expert"))
    return {k: results[k] for k in order if k in results}


def _summary(row: dict) -> str:
    pb = row["phantom_brakes_per_100km"]
    return (f"{row['km']:.1f} km, phantom brakes {row['phantom_brakes']} ({pb:.1f}/100 km), collisions "
            f"{row['collisions_rear_end']} rear-end + {row['collisions_at_fault']} at fault, mean speed "
            f"{row['mean_speed'] * 3.6:.0f} km/h" if pb is not None else f"{row['km']:.1f} km")


def _f(x: Any, fmt: str) -> str:
    return "–" if x is None else format(x, fmt)


def closed_loop_markdown(doc: dict) -> list[str]:
    """The closed-loop section of REPORT.md (also ``closed_loop.md``)."""
    st = doc["settings"]
    loop = st["loop"]
    head = ["driver", "ghosts", "episodes", "km", "phantom brakes /100 km (n)", "hard brakes /100 km",
            "mean brake (expert) [ghost in view]", "rear-end", "at fault",
            "follower min TTC p5 / p50 [s]", f"TTC < {st['metrics']['ttc_low']:g} s", "mean speed [km/h]",
            "jam share", "mean abs(action − expert)", "steps/s"]
    rows = []
    for name, d in doc["drivers"].items():
        for mode, r in d["by_ghosts"].items():
            rows.append([name, mode, str(r["episodes"]), f"{r['km']:.1f}",
                         f"{_f(r['phantom_brakes_per_100km'], '.1f')} ({r['phantom_brakes']})",
                         _f(r["hard_brakes_per_100km"], ".1f"),
                         f"{r['mean_brake']:.3f} ({r['mean_expert_brake']:.3f}) [{_f(r['mean_brake_ghost_in_view'], '.3f')}]",
                         str(r["collisions_rear_end"]), str(r["collisions_at_fault"]),
                         f"{_f(r['follower_min_ttc_p5'], '.2f')} / {_f(r['follower_min_ttc_p50'], '.2f')}",
                         f"{r['ttc_below_share']:.2%}", f"{r['mean_speed'] * 3.6:.1f}", f"{r['jam_share']:.2%}",
                         _f(r["action_error"], ".3f"), _f(r["steps_per_s"], ".0f")])
    videos = [f"`{d['video']}`" for d in doc["drivers"].values() if d.get("video")]
    md = [CLOSED_LOOP_HEADING, "",
          f"Scenario `{st['scenario']}`, seeds {st['seeds'][0]}–{st['seeds'][-1]}, {loop['egos']} driven ego(s) per "
          f"episode for {loop['duration']:g} s after the warm-up; ghosts born at {loop['ghosts']['rate']:g}/s per ego, "
          f"median life {loop['ghosts']['lifetime_median']:g} s, at most {loop['ghosts']['max_alive']} at once; a "
          f"policy's steer: `{loop.get('steer', 'sumo')}`. "
          f"A phantom brake decelerates harder than {st['metrics']['phantom_decel']:g} m/s² while the expert, on the "
          f"real state, does not brake. `expert` sees only real vehicles (the reference), `fooled-expert` takes its "
          f"ghosts for real. Every number is in `closed_loop.json`"
          + (f"; videos: {', '.join(videos)}." if videos else "."), ""]
    md += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)] + ["| " + " | ".join(r) + " |" for r in rows]
    return md + [""]


CLOSED_LOOP_HEADING = "## Closed loop (`rlrn-train drive`)"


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
