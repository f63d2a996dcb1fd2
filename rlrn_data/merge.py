"""``rlrn-data merge OUT A B ...``: pool datasets built with the same settings but disjoint seeds.

Two builds are *mergeable* when their configs are equal in everything but each split's ``seeds``
and ``samples_per_partition`` (the same scenario, expert, labels, ghosts, BEV, partitions, schema and
generator version), and when no split has a seed in two of them (a seed is a SUMO run: the same
seed twice would hold the same scenes twice). The merged dataset's config has, per split, the union
of the seeds (sorted) and the sum of the samples per partition, and therefore its own fingerprint;
its manifest records where it came from (``merged_from``) and how often each input took its scenes
(``scene_intervals``, :mod:`rlrn_data.intervals`). Each of its jobs holds what its input
job held: a seed's rows follow the quota of the build that made them, which a direct build of the
merged config would spread differently over the seeds.

Every shard is copied into OUT under its own path (shard names carry the split and seed, so they
cannot collide), checked against its input's sha256 on the way; the card and the manifest are
written last. OUT must be missing or empty; a merge that fails leaves nothing there. A merge that
was killed (no cleanup: SIGKILL, a lost node) leaves ``.rlrn/merge.json``; the same command then
starts it over (the partial copies are removed first), and a merge of other datasets is refused.
"""

from __future__ import annotations

import contextlib
import json
from dataclasses import replace
from pathlib import Path
from typing import Any

from rlrn_common.settings import first_difference

from . import storage
from .build import split_figures
from .card import write_card
from .collector import plan_jobs
from .config import DatasetConfig, PerturbConfig, RolloutConfig
from .errors import ConfigError, DatasetError, RlrnDataError
from .intervals import IntervalsUnknown
from .manifest import shard_job
from .reader import check_out_not_inside_a_dataset, open_dataset
from .writer import MANIFEST, STATE_DIR, BuildLocked, build_lock, os_reason, versions, write_manifest


def _settings(cfg: DatasetConfig) -> tuple[dict[str, Any], dict[str, dict]]:
    """What must agree between inputs: the settings without the splits (and without who drove, ``rollout``
    and ``perturb``: each input's is in ``merged_from``), and each split's without its seeds and size, by name."""
    d = cfg.to_dict()
    d.pop("rollout", None)
    d.pop("perturb", None)
    splits = {sp["name"]: {k: v for k, v in sp.items() if k not in ("seeds", "samples_per_partition")}
              for sp in d.pop("splits")}
    return d, splits


def merged_config(configs: list[DatasetConfig], roots: list) -> DatasetConfig:
    """The config of the merge of ``configs`` (see the module docstring), or a one-line error naming
    the first setting that differs or the seed that two inputs share (a DatasetError, exit code 3: the
    inputs do not match). An input may lack a split of the
    first (a DAgger round records train rows only); the first must have every split of the others."""
    base, base_splits = _settings(configs[0])
    for cfg, root in zip(configs[1:], roots[1:]):
        other, splits = _settings(cfg)
        diff = first_difference(base, other)
        for name, sp in splits.items():
            if name not in base_splits:
                raise DatasetError(f"{root} has a split {name!r} that {roots[0]} has not; give first the dataset "
                                  f"that has every split")
            diff = diff or first_difference(base_splits[name], sp, f"splits.{name}")
        if diff:
            raise DatasetError(f"{roots[0]} and {root} were built with other settings: {diff[0]} ({diff[1]!r} against "
                              f"{diff[2]!r}); only datasets that differ in their seeds can be merged")
    splits = []
    for split in configs[0].splits:
        owner: dict[int, storage.Location] = {}
        total = 0
        for cfg, root in zip(configs, roots):
            s = next((x for x in cfg.splits if x.name == split.name), None)
            if s is None:
                continue
            for seed in s.seeds:
                if seed in owner:
                    raise DatasetError(f"seed {seed} of split {s.name!r} is in both {owner[seed]} and {root}: the same "
                                      f"SUMO run twice; merge datasets of disjoint seeds")
                owner[seed] = root
            total += s.samples_per_partition
        splits.append(replace(split, seeds=tuple(sorted(owner)), samples_per_partition=total))
    try:
        return replace(configs[0], splits=tuple(splits), rollout=RolloutConfig(), perturb=PerturbConfig())
    except ConfigError as e:
        raise ConfigError(f"the merged settings are not valid: {e}") from None


MERGE_STATE = "merge.json"  # in OUT/.rlrn while a merge runs: what it merges (its fingerprint)


def _interrupted_merge(out: storage.Location) -> str | None:
    """The fingerprint of the merge that a killed ``rlrn-data merge`` left in OUT (its ``.rlrn/merge.json``,
    which a merge removes last: also after its manifest, when it was killed in between), or None."""
    try:
        held = json.loads((out / STATE_DIR / MERGE_STATE).read_bytes().decode("utf-8"))
    except (FileNotFoundError, UnicodeDecodeError, json.JSONDecodeError):
        return None
    return str(held.get("fingerprint")) if isinstance(held, dict) else None


def _check_out(out: storage.Location, fingerprint: str) -> tuple[bool, bool]:
    """(created, restart): OUT is missing (then created), empty, or holds an interrupted merge of the same
    inputs (started over, under the lock); anything else is refused."""
    restart = False
    try:
        if out.exists() and not out.is_dir():
            raise DatasetError(f"OUT {out} is a file, not a folder")
        if out.exists() and any(out.iterdir()):
            left = _interrupted_merge(out)
            if left is None:
                raise DatasetError(f"OUT {out} is not empty; a merge writes a new dataset: choose a new or an empty "
                                   f"folder")
            if left != fingerprint:
                raise DatasetError(f"OUT {out} holds an interrupted merge of other datasets (fingerprint {left}, "
                                   f"this merge {fingerprint}); remove it or choose another OUT")
            restart = True
        created = not out.exists()
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise DatasetError(f"OUT {out} cannot be created ({os_reason(e)})") from None
    return created, restart


def _clear(out: storage.Location) -> None:
    """Remove everything in OUT but its ``.rlrn/`` (the lock a merge holds while it runs)."""
    for child in list(out.iterdir()):
        if child.name != STATE_DIR:
            storage.remove_tree(child)


def merge_datasets(out: Path | str, inputs: list[Path | str], log=print) -> dict:
    """Merge ``inputs`` into ``out``; returns the new manifest."""
    out = storage.location(out, "OUT")
    check_out_not_inside_a_dataset(out)
    roots = [storage.location(p) for p in inputs]
    if len(roots) < 2:
        raise ConfigError("merge needs at least two datasets: rlrn-data merge OUT A B ...")
    if len({r.resolve() for r in roots}) < len(roots):
        raise ConfigError("merge: a dataset is given twice")
    datasets = [open_dataset(r, verify=False) for r in roots]  # the shards are hashed while they are copied
    cfg = merged_config([d.config for d in datasets], roots)
    for r in roots:
        if out.resolve() == r.resolve() or r.resolve() in out.resolve().parents:
            raise DatasetError(f"OUT {out} lies inside the input {r}; merge into a new folder")
    created, restart = _check_out(out, cfg.fingerprint())
    try:
        with build_lock(out):  # refused (another merge or build holds OUT): nothing below runs, nothing is removed
            try:
                if restart:  # a killed merge of these same datasets: what it copied is checked by nobody; redo it
                    log(f"rlrn-data: OUT {out} holds an interrupted merge of these datasets; starting it over")
                    _clear(out)
                storage.write_json(out / STATE_DIR / MERGE_STATE, {"fingerprint": cfg.fingerprint()})
                manifest = _merge(out, cfg, datasets, log)
                (out / STATE_DIR / MERGE_STATE).unlink(missing_ok=True)
                return manifest
            except BaseException:
                with contextlib.suppress(OSError):  # best effort: the error that got us here is what counts
                    _clear(out)
                raise
    except BuildLocked:
        raise
    except BaseException as e:
        with contextlib.suppress(OSError):  # the lock's folder, once the lock is let go
            storage.remove_tree(out / STATE_DIR)
            if created and out.exists() and not any(True for _ in out.iterdir()):
                out.rmdir()
        if isinstance(e, OSError) and not isinstance(e, RlrnDataError):  # a store or a disk that failed
            raise DatasetError(f"merge into {out} failed ({os_reason(e)}); nothing of it was kept") from None
        raise


def _merge(out: storage.Location, cfg: DatasetConfig, datasets: list, log) -> dict:
    fp = cfg.fingerprint()
    try:  # before a byte is copied: a damaged record refuses the merge
        intervals: list | None = [iv.to_dict() for ds in datasets for iv in ds.scene_intervals()]
    except IntervalsUnknown as e:  # an old merge whose inputs are gone: only train.row_weight=time needs them
        log(f"rlrn-data: the merge records no scene intervals, so train.row_weight=time cannot weigh its rows: {e}")
        intervals = None
    records: dict[str, dict] = {}
    for ds in datasets:
        by_job: dict[str, list[dict]] = {}
        for sh in ds.shards:
            by_job.setdefault(shard_job(sh["path"]), []).append(sh)
        for job in ds.manifest["jobs"]:  # checked by the reader: each shard belongs to one of them
            name = job["job"]
            shards = []
            for sh in by_job.get(name, []):
                src, dst = ds.root / sh["path"], out / sh["path"]
                dst.parent.mkdir(parents=True, exist_ok=True)
                tmp = dst.with_name(f".{dst.name}.tmp")
                try:
                    storage.copy_file(src, tmp)
                    digest = storage.sha256(tmp)
                except OSError as e:
                    raise DatasetError(f"cannot copy {src} to {out}: {os_reason(e)}") from None
                if digest != sh["sha256"] or tmp.stat().st_size != sh["bytes"]:
                    raise DatasetError(f"{src}: does not match its manifest (sha256 {digest[:12]}… against "
                                       f"{str(sh['sha256'])[:12]}…); run `rlrn-data validate {storage.as_argument(ds.root)}`")
                storage.replace(tmp, dst)
                shards.append(dict(sh))
            records[name] = {"job": name, "fingerprint": fp, "shards": shards,
                             "stats": {k: v for k, v in job.items() if k != "job"}}
    missing = [j.name for j in plan_jobs(cfg) if j.name not in records]
    if missing:
        raise DatasetError(f"the inputs lack the jobs {', '.join(missing[:5])} of their own manifests' seeds; "
                           f"run `rlrn-data validate` on each")
    ordered = [records[j.name] for j in plan_jobs(cfg)]
    first = datasets[0].manifest
    extra = {
        "scenario": first.get("scenario", {}),
        "versions": versions(),
        "interaction": {sp.name: split_figures(out, [r for r in ordered if r["stats"]["split"] == sp.name])
                        for sp in cfg.splits},
        "merged_from": [{"root": str(ds.root), "fingerprint": ds.fingerprint, "content": ds.content_id,
                         **({"rollout": ds.config.to_dict()["rollout"]} if ds.config.rollout.run else {}),
                         **({"perturb": ds.config.to_dict()["perturb"]} if ds.config.perturb.share else {})}
                        for ds in datasets],
        **({"scene_intervals": intervals} if intervals is not None else {}),  # for train.row_weight "time"
    }
    extra["card_sha256"] = write_card(out, cfg, ordered, extra)
    manifest = write_manifest(out, cfg, ordered, extra)
    log(f"rlrn-data: merged {len(datasets)} datasets ({manifest['total_rows']} rows, fingerprint {manifest['fingerprint']}) "
        f"-> {out / MANIFEST}")
    return manifest
