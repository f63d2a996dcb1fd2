"""``rlrn-train dagger``: on-policy training (DAgger, Ross, Gordon and Bagnell, 2011) in SUMO.

Offline imitation trains a policy on the expert's states only; in the loop it drives into states the
expert never visited and does not know what to do there (covariate shift). DAgger rounds fix that. Given a
finished run (its model, preset, settings and training dataset D_0), round k = 1..K:

1. **drives**: the collector's SUMO runs of D_0's settings, with every ego driven from the end of the
   warm-up by the mixture of the current policy and the expert (:class:`rlrn_data.drivers.MixtureControl`):
   per ego and segment of ``rollout.segment`` seconds the expert with probability beta_k = beta_0 / 2^(k-1)
   (beta_0 = 0.5), else the policy, on the clean rows it was trained on (its N_v real neighbours, no ghost);
   once half of an episode's egos have crashed, the job goes on in a new SUMO episode
   (``rlrn_data.collector.run_job``), so a policy that crashes is a round's data, not its error;
2. **records**: every scene of those runs (the collector's schedule, with the rollouts' own interval of
   regular scenes, ``--sample-interval``, 5 s by default against D_0's 1 s: ``rollout.sample_interval``,
   so the same rows cover longer driving by the policy; see :func:`check_sample_interval`; and the
   critical states, every ``--critical-interval`` while the expert brakes hard, D_0's by default:
   :func:`check_critical_interval`) as rows of D_0's schema and partitions: its train partitions, with ghosts
   drawn exactly as the dataset draws them, the expert's label and ``action_if_ghosts_real``. The
   round's dataset (``<out>/round-k/data``) has D_0's settings but its train seeds (``ROLLOUT_SEED`` +
   100 k + j: never a seed of the datasets, 1..999 and 1001..1999, nor of the loop's evaluation
   episodes, 2001..) and a ``rollout`` section naming the policy's run, its checkpoint's sha256, the
   round and beta; ``rlrn-data validate`` passes it. Before the round trains on them, the policy that
   drove them is run on them (:func:`rlrn_model.own_states.own_states_record`): its brake beside real
   cars and ghosts close ahead at speed, and its ghost AUROC there, on states it has never seen
   (``policy_on_these_states`` in ``dagger.json``, and the log; a resumed round keeps its record);
3. **aggregates**: ``rlrn-data merge`` of D_0 and the rounds 1..k (``<out>/round-k/aggregate``): D_0's eval
   split stays as it is, so offline tables stay comparable;
4. **trains** the same model with the same preset and settings on the aggregate
   (``<out>/runs/<model>/round-k``); ``--row-weight time`` trains it with ``train.row_weight = "time"``
   (each row weighed by the driving time it stands for, :mod:`rlrn_data.intervals`: a round's critical
   scenes come 25x as densely as its others at the defaults) where the run was trained with the paper's
   equal rows. Every stage runs again: the aggregate is another dataset (its content id keys the stage 1-2
   cache), and the frozen encoders of stages 1-2 should see the states the policy visits, not only the
   expert's.

Every step resumes: a round's build resumes as any build, a finished merge or run is kept (a damaged one is
redone: the build checks its shards, ``fit --resume`` its checkpoints), and the same run and seed give the
same bytes on CPU. ``make drive`` then compares the runs of every round in the loop.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import pathlib
import shutil
from typing import Any

from rlrn_common.files import json_text, write_atomic

from .errors import CheckpointError, ConfigError

logger = logging.getLogger("rlrn_model")

ROLLOUT_SEED = 100_000  # round k's rollouts use ROLLOUT_SEED + 100 k + j, j = 0, 1, ...
MAX_ROUNDS = 20
STATE_FILE = "dagger.json"


def make_control(job, cfg):
    """The control of a rollout job (``build_dataset(control_factory=...)``), made in the worker that runs
    it: the run of ``cfg.rollout`` loaded on the CPU, checked against its recorded checkpoint."""
    import torch

    from rlrn_data.drivers import MixtureControl
    from rlrn_data.loop import GhostTrackConfig

    from .checkpoint import read_meta
    from .drive import Policy

    torch.set_num_threads(1)  # one SUMO per process: more threads only fight each other for the cores
    ro = cfg.rollout
    run = pathlib.Path(ro.run)
    if str(read_meta(run / "best.json").get("sha256")) != ro.checkpoint:
        raise CheckpointError(f"{run}: its best checkpoint is not the one this round was planned with (sha256 "
                              f"{ro.checkpoint[:12]}…); it was retrained: remove the round's folder and run dagger again")
    ghosts = (GhostTrackConfig(rate=ro.ghost_rate, lifetime_median=ro.ghost_life, lifetime_sigma=ro.ghost_life_sigma,
                               max_alive=ro.ghost_max_alive) if ro.ghosts == "tracks" else None)
    return MixtureControl(Policy(run, cfg, torch.device("cpu")), ro.beta, job.seed, ro.segment, ro.neighbours, ghosts)


def round_config(base, k: int, beta: float, run: pathlib.Path, checkpoint: str, samples: int | None, neighbours: int,
                 sample_interval: float = 0.0, critical_interval: float = 0.0, ghosts: str = "none",
                 ghost_tracks: dict[str, Any] | None = None):
    """D_0's settings for round ``k``: its train split alone, with the round's seeds and ``samples`` rows per
    partition (default: D_0's), driven by the mixture of ``run`` with beta (without D_0's ``perturb``), a
    regular scene every ``sample_interval`` seconds per ego (0: D_0's ``sampling.sample_interval``), a
    critical one every ``critical_interval`` seconds while the expert brakes hard (0: D_0's), and the
    rollouts' ``ghosts`` (``rollout.ghosts``) with ``ghost_tracks``, the ``rollout.ghost_*`` settings that
    differ from their defaults (the loop's)."""
    from rlrn_data.config import PerturbConfig, RolloutConfig

    train = next((s for s in base.splits if s.name == "train"), None)
    if train is None:
        raise ConfigError(f"the run's dataset has no train split ({', '.join(s.name for s in base.splits)})")
    seeds = tuple(ROLLOUT_SEED + 100 * k + j for j in range(len(train.seeds)))
    split = dataclasses.replace(train, seeds=seeds, samples_per_partition=samples or train.samples_per_partition)
    rollout = RolloutConfig(run=str(run.resolve()), checkpoint=checkpoint, round=k, beta=beta, neighbours=neighbours,
                            sample_interval=float(sample_interval), critical_interval=float(critical_interval),
                            ghosts=ghosts, **(ghost_tracks or {}))
    # the mixture drives the rollouts: D_0's noise in the expert's driving (perturb, DART) is not theirs
    return dataclasses.replace(base, splits=(split,), rollout=rollout, perturb=PerturbConfig())


SAMPLE_INTERVAL = 5.0  # [s] the rollouts' regular scenes per ego by default (see check_sample_interval)


def _history_intervals(value: float, h: float) -> int:
    """``value`` [s] as a whole number of history intervals ``h`` [s]; 0 where it is none (not finite, below
    one, or off the grid by more than 1e-6 of one)."""
    n = round(value / h) if math.isfinite(value) else 0
    return n if n >= 1 and abs(value / h - n) <= 1e-6 else 0


def check_sample_interval(value: float | None, base) -> float:
    """``--sample-interval`` as ``rollout.sample_interval`` (0: the dataset's own), or a one-line error naming
    the allowed values: up to MAX_SAMPLE_INTERVAL s, a multiple of the dataset's history interval (a scene's
    time must be a recorded state).

    None is :data:`SAMPLE_INTERVAL` (5 s; the dataset's own where that is longer), rounded up to a whole
    number of history intervals. At the dataset's 1 s, a round of ``--samples 2000`` on ``default`` (4 jobs
    of about 20 egos) drove the policy for only about 25 s after the warm-up, while the loop's episodes
    that judge it run 120 s; at 5 s it drove 95-115 s, and its rows held 4x more scenes of a real car
    close ahead at speed (97 against 23 in round 1; the README's DAgger section has the measurement)."""
    from rlrn_data.config import MAX_SAMPLE_INTERVAL

    h = base.sampling.history_interval
    if value is None:
        value = max(math.ceil(SAMPLE_INTERVAL / h - 1e-6) * h, base.sampling.sample_interval)
    n = _history_intervals(value, h)
    if not (0.0 < value <= MAX_SAMPLE_INTERVAL and n):
        raise ConfigError(f"--sample-interval {value:.12g} is not allowed: a multiple of the dataset's history interval "
                          f"({h:g} s) from {h:g} to {MAX_SAMPLE_INTERVAL:g} s")
    interval = round(n * h, 9)  # 3 x 0.2 is 0.6, not 0.6000000000000001: the same schedule, the same fingerprint
    return 0.0 if interval == round(base.sampling.sample_interval, 9) else interval


def check_critical_interval(value: float | None, base, regular: float) -> float:
    """``--critical-interval`` as ``rollout.critical_interval`` (0: the dataset's own,
    ``sampling.critical_every`` history intervals; None is that), or a one-line error naming the allowed
    values: a multiple of the dataset's history interval, shorter than the rollouts' ``regular`` interval
    [s] (a critical scene at a regular scene's time is that scene: one as long would take none).

    The critical scenes are taken only while the expert brakes hard, on top of the regular ones, so the
    rows of a brake state come more often than the share of driving it is. D_0 (``default``) takes a
    regular scene every 1 s and a critical one every 0.2 s: 2.1 % of its train scenes are critical. A
    round at the default ``--sample-interval`` of 5 s with the dataset's 0.2 s took 17-22 % (the
    manifests' ``critical_scenes``; the README's "Critical scenes in proportion"). A longer interval here
    keeps a round's brake states nearer their share of its driving. At 1 s (D_0's ratio), ``rlrn-t``'s
    round 3 braked hard half as often in the loop as at 0.2 s, and collided at fault more often: the
    default stays the dataset's (the README has the measurement and the rule fixed before it)."""
    h = base.sampling.history_interval
    if value is None:
        return 0.0
    n = _history_intervals(value, h)
    if not (0.0 < value < regular - 1e-9 and n):
        raise ConfigError(f"--critical-interval {value:.12g} is not allowed: a multiple of the dataset's history "
                          f"interval ({h:g} s) from {h:g} s to below the rollouts' regular interval of {regular:g} s "
                          f"(--sample-interval)")
    interval = round(n * h, 9)  # no float noise, as for --sample-interval
    return 0.0 if interval == base.sampling.critical_interval else interval


def check_ghost_tracks(ghosts: str, rate: float | None, life: float | None) -> dict[str, float]:
    """``--ghost-rate`` and ``--ghost-life`` as the ``rollout.ghost_rate`` and ``rollout.ghost_life`` of the
    rounds (only those given; the others are the loop's defaults), or a one-line error: either needs
    ``--rollout-ghosts tracks``; the ranges are the config's."""
    given = {k: float(v) for k, v in (("ghost_rate", rate), ("ghost_life", life)) if v is not None}
    if given and ghosts != "tracks":
        flags = " and ".join(f"--{k.replace('_', '-')}" for k in given)
        raise ConfigError(f"{flags} set the ghost tracks of the rollouts: give --rollout-ghosts tracks, or leave them out")
    for key, allowed in (("ghost_rate", "> 0 per s, finite"), ("ghost_life", "> 0 s, finite")):
        if key in given and not (math.isfinite(given[key]) and 0 < given[key] < 1e6):
            raise ConfigError(f"--{key.replace('_', '-')} {given[key]:g} is out of range (allowed: {allowed})")
    return given


STARTED_WITH = {"beta0": "--beta0", "samples": "--samples", "sample_interval": "--sample-interval",
                "critical_interval": "--critical-interval", "rollout_ghosts": "--rollout-ghosts",
                "ghost_tracks": "--ghost-rate / --ghost-life", "row_weight": "--row-weight"}  # dagger.json's settings
STATE_DEFAULTS = {"rollout_ghosts": "none", "ghost_tracks": {}, "row_weight": "equal"}  # of a dagger.json of before


def check_started_with(path: pathlib.Path, state: dict[str, Any]) -> None:
    """A folder whose ``dagger.json`` (written before a round's first build, and after each round) holds
    other settings than this command's is refused in one line naming the option, so an interrupted round
    is not resumed with others; a setting that the file lacks is its default (``samples``: not compared)."""
    try:
        held = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return
    if not isinstance(held, dict) or held.get("format") != "rlrn-dagger":
        return
    for key, option in STARTED_WITH.items():
        if key not in held and key not in STATE_DEFAULTS:
            continue
        was, now = held.get(key, STATE_DEFAULTS.get(key)), state.get(key, STATE_DEFAULTS.get(key))
        if was != now:
            raise ConfigError(f"{path.parent} was started with {option} {_option_value(was)}, this command asks for "
                              f"{_option_value(now)}; rerun it with the options it was started with, remove "
                              f"{path.parent} to start again, or give another --out")


def _option_value(value: Any) -> str:
    if value is None:
        return "(the default)"
    if isinstance(value, dict):
        return ", ".join(f"{k} = {v:g}" for k, v in sorted(value.items())) or "(the defaults)"
    return f"{value:g}" if isinstance(value, float) else str(value)


def check_round_folder(data: pathlib.Path, cfg) -> None:
    """A round's data folder made earlier with other settings (another --sample-interval, --critical-interval,
    --samples or --beta0 into the same --out) is refused in one line naming the first setting that differs, before
    the build's own, vaguer refusal (its fingerprint); a folder that is not a dataset is the build's to judge."""
    from rlrn_common.settings import first_difference

    try:
        held = json.loads((data / "manifest.json").read_text(encoding="utf-8"))["config"]
    except (OSError, ValueError, KeyError, TypeError):
        return
    diff = first_difference(held, cfg.to_dict()) if isinstance(held, dict) else None
    if diff:
        name, was, now = diff
        raise ConfigError(f"{data} was made with {name} = {_shown(was, name)}, this command asks for "
                          f"{_shown(now, name)}; rerun it "
                          f"with the options it was started with, remove {data.parent} to make the round again, or "
                          f"give another --out")


def _shown(value, name: str = "") -> str:
    """A setting of a round's config as the refusal shows it: one left out of to_dict is its default there
    (``rollout.ghosts``: 'none'; the intervals: the dataset's)."""
    from rlrn_data.config import RolloutConfig

    if value is None and name.startswith("rollout.") and name != "rollout.sample_interval" \
            and name != "rollout.critical_interval" and hasattr(RolloutConfig, name[len("rollout."):]):
        return repr(getattr(RolloutConfig(), name[len("rollout."):]))
    return "(the dataset's)" if value is None else repr(value)


def _finished_merge(out: pathlib.Path, inputs: list) -> bool:
    """OUT holds an intact, finished merge of exactly ``inputs`` (by content). A merge of other inputs or
    with a damaged shard is removed (it is this command's own output: a manifest with ``merged_from``),
    to be made again; anything else there is left alone (and the merge refuses the folder)."""
    from rlrn_data.errors import DatasetError
    from rlrn_data.validate import validate_dataset

    try:
        m = json.loads((out / "manifest.json").read_text(encoding="utf-8"))
        ours = m.get("format") == "rlrn-dataset" and isinstance(m.get("merged_from"), list)
        same = ours and [x["content"] for x in m["merged_from"]] == [d.content_id for d in inputs]
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return False
    if same:
        try:
            validate_dataset(out)  # every shard against its sha256, and the values
            return True
        except DatasetError as e:
            logger.warning("dagger: %s is damaged (%s); merging again", out, e)
    if ours:
        shutil.rmtree(out)
    return False


def _finished_run(run_dir: pathlib.Path, content_id: str) -> bool:
    """The round's run is finished, trained on ``content_id``, with an intact best checkpoint; a run of
    ours that is not (a damaged checkpoint, or trained on an aggregate made again) is removed, to be
    trained again."""
    from rlrn_common.files import sha256_file

    from .checkpoint import read_meta

    try:
        rec = json.loads((run_dir / "run.json").read_text(encoding="utf-8"))
        if not isinstance(rec, dict) or rec.get("status") != "finished":
            return False
        if rec.get("dataset", {}).get("content") == content_id:
            meta = read_meta(run_dir / "best.json")
            if sha256_file(run_dir / str(meta["tensor_file"])) == meta.get("sha256"):
                return True
    except (OSError, ValueError, KeyError, TypeError, AttributeError, CheckpointError):
        pass
    logger.warning("dagger: %s is damaged or was trained on another aggregate; training it again", run_dir)
    shutil.rmtree(run_dir)
    return False


def _earlier_rounds(path: pathlib.Path) -> dict[int, dict]:
    """The rounds of an earlier ``dagger.json`` by number ({} where there is none or it is not ours), so a
    resumed round keeps the record of its policy on its rows instead of running the model again."""
    try:
        state = json.loads(path.read_text(encoding="utf-8"))
        if state.get("format") != "rlrn-dagger":
            return {}
        return {int(r["round"]): r for r in state.get("rounds", []) if isinstance(r, dict)}
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return {}


def dagger(run: str | pathlib.Path, rounds: int, beta0: float = 0.5, out: str | pathlib.Path = "dagger",
           samples: int | None = None, workers: int | None = None, device: str = "auto", cache: str = "cache",
           progress: bool = True, sample_interval: float | None = None,
           critical_interval: float | None = None, rollout_ghosts: str = "none", ghost_rate: float | None = None,
           ghost_life: float | None = None, row_weight: str | None = None) -> dict[str, Any]:
    """Run ``rounds`` DAgger rounds from ``run`` (see the module docstring); returns the state written to
    ``<out>/<model>-<run id>/dagger.json``: per round its beta, seeds, dataset, aggregate and run."""
    from rlrn_common.settings import flatten
    from rlrn_data.build import build_dataset
    from rlrn_data.merge import merge_datasets
    from rlrn_data.reader import open_dataset

    from .checkpoint import read_meta
    from .drive import check_run_fits, run_record
    from .own_states import describe, own_states_record
    from .train import fit

    if not 1 <= rounds <= MAX_ROUNDS:
        raise ConfigError(f"--rounds {rounds} is out of range (allowed: 1 to {MAX_ROUNDS})")
    if not 0.0 <= beta0 <= 1.0:
        raise ConfigError(f"--beta0 {beta0} is out of range (allowed: [0, 1])")
    from rlrn_data.config import ROLLOUT_GHOSTS

    if rollout_ghosts not in ROLLOUT_GHOSTS:
        raise ConfigError(f"--rollout-ghosts {rollout_ghosts!r} is not allowed (allowed: {', '.join(ROLLOUT_GHOSTS)})")
    tracks = check_ghost_tracks(rollout_ghosts, ghost_rate, ghost_life)
    from .config import ROW_WEIGHTS

    if row_weight is not None and row_weight not in ROW_WEIGHTS:
        raise ConfigError(f"--row-weight {row_weight!r} is not allowed (allowed: {', '.join(ROW_WEIGHTS)})")
    if samples is not None and not 1 <= samples <= 10_000_000:
        raise ConfigError(f"--samples {samples} is out of range (allowed: 1 to 10,000,000 per partition)")
    run = pathlib.Path(run)
    record = run_record(run)
    root = record.get("dataset", {}).get("root")
    if not root:
        raise CheckpointError(f"--run {run}: its run.json names no dataset")
    base = open_dataset(root)
    check_run_fits(run, record, base.config, f"the settings of {root}")  # its dataset rebuilt since with others?
    interval = check_sample_interval(sample_interval, base.config)
    critical = check_critical_interval(critical_interval, base.config,
                                       interval or base.config.sampling.sample_interval)
    model, preset, cfg = record["model_name"], record.get("preset", "quick"), record.get("config", {})
    from .models import get_spec

    neighbours = max(get_spec(model).n_normal)  # the N_v it was trained on
    overrides = {k: v for k, v in flatten({s: cfg[s] for s in ("model", "train") if s in cfg}).items()}
    overrides["train.progress"] = progress  # this command's, not the run's
    if row_weight is not None:  # else the run's (rlrn_data.intervals: a round takes its brake states 25x as densely)
        overrides["train.row_weight"] = row_weight
    folder = pathlib.Path(out) / f"{model}-{run.name}"
    state: dict[str, Any] = {"format": "rlrn-dagger", "run": str(run), "model": model, "preset": preset,
                             "dataset": str(base.root), "beta0": beta0,
                             "sample_interval": interval or base.config.sampling.sample_interval,
                             "critical_interval": critical or base.config.critical_interval,
                             "rollout_ghosts": rollout_ghosts, **({"ghost_tracks": tracks} if tracks else {}),
                             "samples": samples, "row_weight": overrides.get("train.row_weight", "equal"),
                             "rounds": []}
    datasets, current = [base], run
    earlier = _earlier_rounds(folder / STATE_FILE)
    check_started_with(folder / STATE_FILE, state)
    for k in range(1, rounds + 1):
        beta = beta0 / 2 ** (k - 1)
        rdir = folder / f"round-{k}"
        checkpoint = str(read_meta(current / "best.json").get("sha256"))
        rcfg = round_config(base.config, k, beta, current, checkpoint, samples, neighbours, interval, critical,
                            rollout_ghosts, tracks)
        logger.info("dagger round %d: beta %.3g, policy %s, seeds %s", k, beta, current, list(rcfg.splits[0].seeds))
        check_round_folder(rdir / "data", rcfg)
        if not (folder / STATE_FILE).is_file():  # the settings it is started with, before its first build
            folder.mkdir(parents=True, exist_ok=True)
            write_atomic(folder / STATE_FILE, (json_text(state, indent=1) + "\n").encode())
        build_dataset(rcfg, rdir / "data", workers=workers, progress=progress, log=logger.info,
                      control_factory=make_control)
        datasets.append(open_dataset(rdir / "data"))
        kept = earlier.get(k, {})
        if (kept.get("policy_checkpoint") == checkpoint and kept.get("data_content") == datasets[-1].content_id
                and isinstance(kept.get("policy_on_these_states"), dict)):
            own = kept["policy_on_these_states"]  # a resumed round: the same policy on the same rows
        else:
            own = own_states_record(current, datasets[-1], neighbours, device=device)
        logger.info("dagger round %d: the policy that drove it, on its rows: %s", k, describe(own))
        aggregate = rdir / "aggregate"
        if not _finished_merge(aggregate, datasets):
            merge_datasets(aggregate, [d.root for d in datasets], log=logger.info)
        run_dir = folder / "runs" / model / f"round-{k}"
        pooled = open_dataset(aggregate)
        if not (run_dir / "run.json").is_file() or not _finished_run(run_dir, pooled.content_id):
            fit(model, pooled, preset, out=folder / "runs", cache=cache, device=device,
                resume=(run_dir / "run.json").is_file(), run_id=f"round-{k}", overrides=overrides)
        state["rounds"].append({"round": k, "beta": beta, "policy": str(current), "policy_checkpoint": checkpoint,
                                "seeds": list(rcfg.splits[0].seeds), "data": str(rdir / "data"),
                                "data_content": datasets[-1].content_id, "aggregate": str(aggregate),
                                "run": str(run_dir), "policy_on_these_states": own})
        write_atomic(folder / STATE_FILE, (json_text(state, indent=1) + "\n").encode())
        current = run_dir
    return state
