"""What training, prediction, the benchmark and the report share: the batch keys a model reads, the
device, the paper's loss, and loading a trained run's model (checked against a dataset's sizes)."""

from __future__ import annotations

import logging
import pathlib
import re
import subprocess
from dataclasses import dataclass
from typing import Any, Iterable, Mapping

import torch

from rlrn_common.files import read_json

from . import checkpoint as ckpt
from .config import DATA_SIZES, Preset, from_dict
from .errors import CheckpointError, ConfigError
from .models import get_spec

logger = logging.getLogger("rlrn_model")
MODEL_KEYS = ("agent_hist", "agent_mask", "bev", "route", "route_command")  # what a model reads of a batch
INPUT_SETTINGS = (  # (config path, what it is): a model only works on the inputs it was trained on
    ("sampling.history_len", "history length h"), ("sampling.history_interval", "history interval [s]"),
    ("sampling.route_points", "route points"), ("sampling.route_spacing", "route spacing [m]"),
    ("sampling.obs_range", "observation range R [m]"), ("raster.size", "BEV size [px]"),
    ("raster.meters_per_pixel", "BEV resolution [m/px]"), ("raster.vehicles", "vehicles the BEV draws"),
    ("sim.step_length", "SUMO step [s]"))


MAX_RUN_JSON_BYTES = 16 * 2**20  # run.json and config.json: settings and a history of epochs, KiB in practice


def read_run_json(path: pathlib.Path) -> Any:
    """The JSON of a run's run.json or config.json (bounded: :func:`rlrn_common.files.read_json`); a one-line
    CheckpointError naming it otherwise."""
    return read_json(path, lambda m: CheckpointError(f"damaged run record: {m}; train the run again"),
                     MAX_RUN_JSON_BYTES)


def _get(cfg: Any, path: str) -> Any:
    for part in path.split("."):
        cfg = getattr(cfg, part)
    return cfg


def input_settings(cfg: Any) -> dict[str, Any]:
    """The settings of :data:`INPUT_SETTINGS` of a dataset config, as fit records them in run.json."""
    return {path: _get(cfg, path) for path, _ in INPUT_SETTINGS}


def check_inputs(run_dir: pathlib.Path, record: Mapping[str, Any], cfg: Any, where: str, use: str) -> None:
    """A run is used (``use``: "drive it", "predict with it") only on the inputs it was trained on: the
    settings of :data:`INPUT_SETTINGS` that fit recorded (or, for a run of before, those of its training
    dataset when it is still there) must be those of ``cfg`` (from ``where``); a one-line CheckpointError
    naming the first that differs otherwise."""
    trained = (record.get("dataset") or {}).get("inputs")
    if not isinstance(trained, dict):
        trained = None
        root = (record.get("dataset") or {}).get("root")
        if root:
            from rlrn_data.errors import DatasetError
            from rlrn_data.reader import open_dataset

            try:
                trained = input_settings(open_dataset(root, verify=False).config)
            except DatasetError:
                trained = None
    if trained is None:
        return
    for path, what in INPUT_SETTINGS:
        a, b = trained.get(path), _get(cfg, path)
        if path in trained and a != b:
            raise CheckpointError(f"--run {run_dir}: trained with {path} = {a!r} ({what}) but {where} has {b!r}; "
                              f"{use} on the settings it was trained on")


def resolve_device(name: str = "auto") -> torch.device:
    """``auto`` = CUDA when present, else CPU; otherwise ``cpu``, ``cuda`` or ``cuda:N`` (one line otherwise)."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if not re.fullmatch(r"cpu|cuda(:[0-9]{1,3})?", str(name)):  # mps, meta, cpu:5: torch takes them, we cannot run there
        raise ConfigError(f"unknown device {name!r} (use auto, cpu, cuda or cuda:N)")
    try:
        dev = torch.device(name)
    except (RuntimeError, ValueError):
        raise ConfigError(f"unknown device {name!r} (use auto, cpu, cuda or cuda:N)") from None
    if dev.type == "cuda" and dev.index is not None and torch.cuda.is_available() \
            and dev.index >= torch.cuda.device_count():
        raise ConfigError(f"device {name!r}: this machine has {torch.cuda.device_count()} CUDA device(s)")
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise ConfigError(f"device {name!r} asked for but CUDA is not available (use --device auto or cpu)")
    return dev


def to_device(batch: Mapping[str, Any], device: torch.device, keys: Iterable[str] | None = None) -> dict:
    """Tensors of ``batch`` (only ``keys`` if given) moved to ``device``; lists pass through."""
    keys = batch.keys() if keys is None else keys
    return {k: batch[k].to(device, non_blocking=True) if isinstance(batch[k], torch.Tensor) else batch[k]
            for k in keys}


BRAKE = 2  # the brake's index in an action row (steer, throttle, brake)


def imitation_loss(pred: torch.Tensor, target: torch.Tensor, missed_brake_weight: float = 1.0,
                   row_weight: torch.Tensor | None = None) -> torch.Tensor:
    """The paper's L, averaged over the batch, with the brake's squared error weighted by
    ``missed_brake_weight`` where the prediction brakes less than the expert (``train.missed_brake_weight``;
    1, the default, is the paper's L), and each row's error by ``row_weight`` where given (``train.row_weight``
    "time": weights of mean 1 per input over the rows trained on, so the batch mean estimates the weighted
    mean over them). Shapes: pred (B, 3), target (B, 3), row_weight (B,) -> scalar.

    Where the inputs cannot tell a real car from a ghost, the squared error's minimiser is the mean brake of the
    two; a weight w moves it to their w / (1 + w) expectile, towards the real car's brake: a missed brake beside
    a real car is a collision, one beside a ghost a phantom brake (the trade-off ``make drive`` measures)."""
    err = (pred - target) ** 2
    if missed_brake_weight != 1.0:
        missed = pred[:, BRAKE] < target[:, BRAKE]
        brake = torch.where(missed, err[:, BRAKE] * missed_brake_weight, err[:, BRAKE])
        err = torch.cat([err[:, :BRAKE], brake[:, None], err[:, BRAKE + 1:]], dim=1)
    per_row = err.sum(dim=1).div(3.0)
    return per_row.mul(row_weight.to(per_row.dtype)).mean() if row_weight is not None else per_row.mean()


def has_ghost_scores(model: torch.nn.Module, meta: dict[str, Any]) -> bool:
    """Whether a loaded run's model gives ghost scores: it has a confidence module and stage 3 trained it
    (``meta``: its checkpoint meta, as :func:`load_run_model` returns it)."""
    stage3 = meta.get("stages", {}).get("confidence", {})
    return bool(getattr(model, "has_confidence", False)) and "skipped" not in stage3


def load_run_model(run_dir: str | pathlib.Path, info: Any, device: torch.device
                   ) -> tuple[torch.nn.Module, dict[str, Any]]:
    """The run's best model, checked against the dataset sizes ``info``; (model, checkpoint meta)."""
    run_dir = pathlib.Path(run_dir)
    if not run_dir.is_dir():
        raise CheckpointError(f"{run_dir}: no such run folder")
    if (run_dir / "best.json").is_file():
        state, meta = ckpt.load_checkpoint(run_dir / "best.json", device)
    else:
        found = ckpt.latest_good(run_dir / "checkpoints", map_location=str(device))
        if found is None:
            raise CheckpointError(f"{run_dir}: no checkpoint (is this a run folder of rlrn-train fit?)")
        state, meta, path = found
        logger.warning("%s has no best checkpoint yet; using %s", run_dir, path.name)
    name = meta.get("model_name")
    try:
        spec = get_spec(str(name))
    except ConfigError as e:  # a checkpoint of another rlrn, or forged: the file's problem, not the command's
        raise CheckpointError(f"{run_dir}: its checkpoint's model_name is not one this rlrn builds ({e})") from None
    try:  # bounded widths: a forged config is refused before a byte is allocated
        cfg = from_dict(Preset, meta.get("config", {}), "checkpoint config").model
    except ConfigError as e:
        raise CheckpointError(f"{run_dir}: its checkpoint's config is not one this rlrn builds ({e})") from None
    for key in DATA_SIZES:
        want, have = getattr(cfg, key), int(getattr(info, key))
        if want != have:
            raise CheckpointError(f"{run_dir}: the model was built for {key} = {want} but the dataset has {have}")
    _check_state(run_dir, spec, cfg, state, name)
    model = spec.build(cfg).to(device)
    try:
        model.load_state_dict(state["model"])
    except (RuntimeError, KeyError, TypeError) as e:
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise CheckpointError(f"{run_dir}: checkpoint does not fit model {name!r} ({first})") from None
    model.eval()
    return model, meta


def _check_state(run_dir: pathlib.Path, spec: Any, cfg: Any, state: Any, name: Any) -> None:
    """The checkpoint's tensors are exactly the model's (names, shapes, dtypes) and finite, checked on a
    model built on the meta device (no memory): a forged config of large widths is refused before its
    model is allocated, a tensor of another dtype is not cast silently, and NaN weights are refused."""
    tensors = state.get("model") if isinstance(state, dict) else None
    if not isinstance(tensors, dict):
        raise CheckpointError(f"{run_dir}: the checkpoint holds no model state (damaged?); train the run again")
    with torch.device("meta"):
        probe = spec.build(cfg).state_dict()
    for key, want in probe.items():
        got = tensors.get(key)
        if not isinstance(got, torch.Tensor):
            raise CheckpointError(f"{run_dir}: checkpoint does not fit model {name!r} (no tensor {key})")
        if got.shape != want.shape or got.dtype != want.dtype:
            raise CheckpointError(f"{run_dir}: checkpoint does not fit model {name!r} ({key} is {got.dtype} "
                                  f"{tuple(got.shape)}, the model's is {want.dtype} {tuple(want.shape)})")
        if got.is_floating_point() and not bool(torch.isfinite(got).all()):
            raise CheckpointError(f"{run_dir}: {key} holds NaN or inf weights; train the run again")
    extra = sorted(set(tensors) - set(probe))
    if extra:
        raise CheckpointError(f"{run_dir}: checkpoint does not fit model {name!r} (unexpected tensor {extra[0]})")


# -- the runs under a folder -------------------------------------------------------------------------

@dataclass(frozen=True)
class Run:
    """A finished run: ``runs/<model>/<run_id>/`` and what its record says."""

    model: str
    run_id: str
    path: pathlib.Path
    seed: int
    distance: float  # D [m] of the confidence graph
    config: dict
    epoch: int | None
    mtime: float

    @property
    def key(self) -> str:
        return f"{self.model}/{self.run_id}"


def discover_runs(runs_root: str | pathlib.Path, content_id: str) -> dict[str, list[Run]]:
    """Finished runs trained on the dataset of ``content_id`` (its shards' hashes), per model, newest first."""
    root = pathlib.Path(runs_root)
    if root.exists() and not root.is_dir():
        raise CheckpointError(f"runs folder {root} is a file, not a folder of runs")
    if not root.is_dir():
        raise CheckpointError(f"runs folder {root} does not exist (train with `make train` or `rlrn-train fit`)")
    found: dict[str, list[Run]] = {}
    for record in sorted(root.glob("*/*/run.json")):
        run = _run_of(record, content_id)
        if run is not None:
            found.setdefault(run.model, []).append(run)
    for runs in found.values():
        runs.sort(key=lambda r: (-r.mtime, r.run_id))
    return found


def _run_of(record: pathlib.Path, content_id: str) -> Run | None:
    """The finished run of ``record`` (a run.json) if trained on ``content_id``; None otherwise, with a
    warning naming it when it is damaged (one bad run.json must not stop the report of every other run)."""
    try:
        rec = read_run_json(record)
        if not isinstance(rec, dict):
            raise CheckpointError(f"{record}: a JSON {type(rec).__name__}, not a run record")
        dataset = rec.get("dataset", {})
        if not isinstance(dataset, dict):
            raise CheckpointError(f"{record}: dataset is a JSON {type(dataset).__name__}, not an object")
        if rec.get("status") != "finished" or dataset.get("content") != content_id:
            return None
        cfg, best = rec.get("config", {}), rec.get("best", {})
        seed, distance = cfg.get("train", {}).get("seed", 0), cfg.get("model", {}).get("confidence_range", 10.0)
        if (not isinstance(seed, int) or isinstance(seed, bool) or not isinstance(distance, (int, float))
                or not isinstance(best, dict) or not isinstance(rec.get("model_name"), str)):
            raise CheckpointError(f"{record}: model_name, config.train.seed, config.model.confidence_range or best "
                                  f"of the wrong kind")
        return Run(rec["model_name"], record.parent.name, record.parent, seed, float(distance), cfg,
                   best.get("epoch"), record.stat().st_mtime)
    except CheckpointError as e:
        logger.warning("skipping a run: %s", e)
    except (AttributeError, OSError) as e:  # AttributeError: a list where an object belongs
        logger.warning("skipping a run: %s: damaged run record (%s)", record, type(e).__name__)
    return None


def git_commit() -> str:
    """The commit of this code ("-dirty" when it has uncommitted changes), or "unknown" outside git."""
    try:
        out = subprocess.run(["git", "describe", "--always", "--dirty", "--abbrev=40"], capture_output=True,
                             text=True, timeout=10, cwd=pathlib.Path(__file__).resolve().parent)
        return out.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"
