"""The manifest's structure, as code: what ``writer.write_manifest`` writes, checked on every read.

A manifest is handed over with its dataset, so every reader (``open_dataset``: ``validate``, ``info``,
``merge``, ``fit``) checks it before it trusts a field of it; a damaged one is refused in one line naming
the field, never a traceback and never a silent partial result (a shard that belongs to no job would be
dropped by ``merge``). What is derived is checked against what it is derived from, as
``write_manifest`` derives it: ``seeds`` from the config, ``rows`` and ``total_rows`` from the shards, the
incident counts from the jobs. A shard's path is the one the writer gives it,
``data/<split>/n_normal<k>_n_ghost<g>/<job>-<chunk>.parquet`` (``schema.partition_dir``), of the split
and partition its entry names, and of a job the manifest lists.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

from .config import DatasetConfig
from .errors import DatasetError
from .schema import partition_dir

FORMAT = "rlrn-dataset"
SHARD_FIELDS = {"path": str, "split": str, "n_normal": int, "n_ghost": int, "rows": int, "bytes": int, "sha256": str}
SUMMED = ("collisions", "teleports", "ego_collisions", "ego_teleports")  # manifest total = sum over its jobs
JOB_COUNTS = (*SUMMED, "control_steps", "unrealised_steps")  # required in every job, ints >= 0
OBJECT_FIELDS = ("config", "seeds", "rows", "jobs", "shards")  # besides those read by the reader itself
SHARD_NAME = re.compile(r"(?P<job>[A-Za-z0-9_.]+(?:-[A-Za-z0-9_.]+)*)-(?P<chunk>[0-9]+)\.parquet")


def shard_job(path: str) -> str:
    """The job whose shard ``path`` is (shards are named ``<job>-<chunk>.parquet``)."""
    return Path(path).name.rsplit("-", 1)[0]


def _is_int(x: Any) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def _is_count(x: Any) -> bool:
    return _is_int(x) and x >= 0


def check_manifest_shards(shards: Any, where: Path) -> list[dict]:
    """The manifest's shard list, each entry with its fields of the right type and a path that stays
    inside the dataset (relative, no ``..``); DatasetError naming the entry and the field otherwise."""
    if not isinstance(shards, list):
        raise DatasetError(f"{where}: 'shards' must be a list, got {type(shards).__name__}")
    for i, sh in enumerate(shards):
        if not isinstance(sh, dict):
            raise DatasetError(f"{where}: shards[{i}] must be an object, got {type(sh).__name__}")
        for key, typ in SHARD_FIELDS.items():
            if key not in sh:
                raise DatasetError(f"{where}: shards[{i}] has no {key!r}")
            if not isinstance(sh[key], typ) or isinstance(sh[key], bool):
                raise DatasetError(f"{where}: shards[{i}].{key} = {sh[key]!r} must be {typ.__name__}")
        for key in ("rows", "bytes", "n_normal", "n_ghost"):
            if sh[key] < 0:
                raise DatasetError(f"{where}: shards[{i}].{key} = {sh[key]} must be >= 0")
        rel = Path(sh["path"])
        if rel.is_absolute() or ".." in rel.parts or not sh["path"]:
            raise DatasetError(f"{where}: shards[{i}].path = {sh['path']!r} leaves the dataset folder")
        folder = partition_dir(sh["split"], sh["n_normal"], sh["n_ghost"])
        if rel.parent.as_posix() != folder or not SHARD_NAME.fullmatch(rel.name) or "\\" in sh["path"]:
            raise DatasetError(f"{where}: shards[{i}].path = {sh['path']!r} is not a shard path of its entry "
                               f"({folder}/<job>-<chunk>.parquet)")
    return shards


def _check_jobs(jobs: Any, cfg: DatasetConfig, where: Path) -> list[dict]:
    if not isinstance(jobs, list):
        raise DatasetError(f"{where}: 'jobs' must be a list, got {type(jobs).__name__}")
    seeds = {s.name: set(s.seeds) for s in cfg.splits}
    names: set[str] = set()
    for i, job in enumerate(jobs):
        if not isinstance(job, dict):
            raise DatasetError(f"{where}: jobs[{i}] must be an object, got {type(job).__name__}")
        name = job.get("job")
        if not isinstance(name, str) or not name:
            raise DatasetError(f"{where}: jobs[{i}].job = {name!r} must be a job name")
        if name in names:
            raise DatasetError(f"{where}: jobs[{i}]: job {name!r} is listed twice")
        names.add(name)
        if job.get("split") not in seeds or job.get("seed") not in seeds[job["split"]]:
            raise DatasetError(f"{where}: jobs[{i}] ({name}): split {job.get('split')!r} and seed "
                               f"{job.get('seed')!r} are not a split and seed of the config")
        for key, value in job.items():
            if key in ("job", "split"):
                continue
            bad = (not all(isinstance(k, str) and _is_count(v) for k, v in value.items())
                   if isinstance(value, dict) else
                   not (isinstance(value, (int, float)) and not isinstance(value, bool)
                        and math.isfinite(value) and value >= 0))
            if bad:
                raise DatasetError(f"{where}: jobs[{i}].{key} = {value!r} must be a number >= 0 "
                                   f"(or an object of counts)")
        for key in JOB_COUNTS:
            if not _is_count(job.get(key)):
                raise DatasetError(f"{where}: jobs[{i}].{key} = {job.get(key)!r} must be a count (an int >= 0)")
    return jobs


def check_manifest(m: dict, cfg: DatasetConfig, where: Path) -> list[dict]:
    """Check ``m`` (a manifest whose schema version and config the reader already took) against what
    ``write_manifest`` writes; return its shards. DatasetError naming the field at the first problem."""
    if m.get("format") != FORMAT:
        raise DatasetError(f"{where}: format = {m.get('format')!r}, an rlrn manifest says {FORMAT!r}")
    for key in OBJECT_FIELDS:
        if key not in m:
            raise DatasetError(f"{where}: the manifest has no {key!r}")
    for key in ("scenario", "versions", "interaction"):
        if key in m and not isinstance(m[key], dict):
            raise DatasetError(f"{where}: {key!r} must be an object, got {type(m[key]).__name__}")
    shards = check_manifest_shards(m["shards"], where)
    jobs = _check_jobs(m["jobs"], cfg, where)
    if m["seeds"] != {s.name: list(s.seeds) for s in cfg.splits}:
        raise DatasetError(f"{where}: seeds = {m['seeds']!r} are not the seeds of its config")
    by_name = {j["job"]: j for j in jobs}
    counts: dict[str, dict[str, int]] = {}
    for i, sh in enumerate(shards):
        job = by_name.get(shard_job(sh["path"]))
        if job is None or job["split"] != sh["split"]:
            raise DatasetError(f"{where}: shards[{i}] ({sh['path']}) belongs to no job of its split in 'jobs'")
        key = f"n_normal={sh['n_normal']}/n_ghost={sh['n_ghost']}"
        counts.setdefault(sh["split"], {}).setdefault(key, 0)
        counts[sh["split"]][key] += sh["rows"]
    if m["rows"] != counts:
        raise DatasetError(f"{where}: rows = {m['rows']!r} disagrees with the rows of its shards")
    if m.get("total_rows") != sum(sh["rows"] for sh in shards):
        raise DatasetError(f"{where}: total_rows = {m.get('total_rows')!r}, its shards hold "
                           f"{sum(sh['rows'] for sh in shards)}")
    for key in SUMMED:
        if m.get(key) != sum(j[key] for j in jobs):
            raise DatasetError(f"{where}: {key} = {m.get(key)!r}, its jobs sum to {sum(j[key] for j in jobs)}")
    share = m.get("unrealised_share")
    if not isinstance(share, (int, float)) or isinstance(share, bool) or not 0 <= share <= 1:
        raise DatasetError(f"{where}: unrealised_share = {share!r} must be a share in [0, 1]")
    return shards
