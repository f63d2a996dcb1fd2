"""Writing a dataset folder: shards, job records, the manifest, the lock, resume.

Layout of ``OUT``::

    OUT/manifest.json                       written last: the dataset exists once it does
    OUT/README.md                           the dataset card (with Hugging Face YAML front matter)
    OUT/data/train/n_normal3_n_ghost1/train-s000001-000.parquet   (rlrn_data.schema.partition_dir)
    OUT/.rlrn/lock                          flock of a running build
    OUT/.rlrn/build.json                    fingerprint and id of the build in progress
    OUT/.rlrn/jobs/<split>-s<seed>.json     a finished job: its shards with rows and sha256

Reliability rules: every file is written to a hidden temporary name in its final folder and
``os.replace``-d into place; a job publishes its shards only after all of them are written and then
records them; the manifest is written after every job is recorded. A re-run resumes: job records
whose shards still match their sha256 are kept, everything else (temporaries, shards of killed
jobs) is removed and made again. A second build on the same OUT while one runs is refused.

OUT may also be a ``pyarrow.fs`` URI (``s3://bucket/prefix``): the same layout and the same rules,
through :mod:`rlrn_data.storage` (which says what differs on an object store: a lease for a lock, a
server-side move for a rename, no free-space check).
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import re
import shutil
import sys
import uuid
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from rlrn_common.files import Locked

from . import storage
from .storage import Location
from .config import CONTENT_VERSION, DatasetConfig
from .errors import DatasetError
from .manifest import shard_job
from .schema import DATA_DIR, OLD_SCHEMAS, READABLE_SCHEMA_VERSIONS, SCHEMA_VERSION, SHARD_GLOB, TMP_GLOB, partition_dir, schema_info, schema_of

MANIFEST = "manifest.json"
STATE_DIR = ".rlrn"
PARQUET_OPTIONS = dict(compression="zstd", compression_level=3, use_dictionary=["split", "ego_id", "ego_lane_id"],
                       data_page_size=8 << 20, write_statistics=["seed", "step", "sim_time", "n_normal", "n_ghost"])




# -- rows -> Arrow -----------------------------------------------------------------------------

ARRAY_COLUMNS = ("agent_hist", "agent_size", "route", "bev", "expert_path", "expert_state", "action_if_ghosts_real")


def rows_to_table(rows: dict[str, list], schema: pa.Schema) -> pa.Table:
    """Column lists of one partition (constant n_agents) -> an Arrow table of ``schema``."""
    n = len(rows["sample_id"])
    arrays = []
    for f in schema:
        vals = rows[f.name]
        if f.name in ARRAY_COLUMNS:
            arr = np.ascontiguousarray(np.stack(vals))
            if f.name == "bev":
                arr = arr.astype(np.uint8, copy=False)
                per = arr[0].nbytes
                offsets = np.arange(n + 1, dtype=np.int32) * per
                a = pa.Array.from_buffers(pa.binary(), n, [None, pa.py_buffer(offsets), pa.py_buffer(arr)])
            else:
                a = _nested_fixed(arr.astype(np.float32, copy=False), f.type)
        else:
            a = pa.array(vals, type=f.type)
        arrays.append(a)
    return pa.Table.from_arrays(arrays, schema=schema)


def _nested_fixed(arr: np.ndarray, typ: pa.DataType) -> pa.Array:
    """Build a (possibly variable-outer) nested list array of ``typ`` from a dense float32 array."""
    flat = pa.array(arr.reshape(-1), type=pa.float32())
    dims = arr.shape[1:]
    out = flat
    t = typ
    types = []
    while pa.types.is_list(t) or pa.types.is_fixed_size_list(t):
        types.append(t)
        t = t.value_type
    # build innermost first
    for depth, t in reversed(list(enumerate(types))):
        size = dims[depth]
        if pa.types.is_fixed_size_list(t):
            out = pa.FixedSizeListArray.from_arrays(out, type=t)
        else:
            count = len(out) // size
            offsets = pa.array(np.arange(count + 1, dtype=np.int32) * size, type=pa.int32())
            out = pa.ListArray.from_arrays(offsets, out, type=t)
    return out


# -- the build folder --------------------------------------------------------------------------

def check_out_dir(out: Location) -> bool:
    """OUT must be a folder we can write: missing (then created; returns True), empty, our finished dataset
    (an rlrn ``manifest.json``) or our build, running or interrupted (``.rlrn/``). A folder holding anything
    else is refused with the names of what is in it: a build writes ``README.md`` and ``data/`` there, and
    must never overwrite a user's file."""
    try:
        if out.exists() and not out.is_dir():
            raise DatasetError(f"OUT {out} is a file, not a folder")
        created = not out.exists()
        entries = [] if created else sorted(p.name for p in out.iterdir())
    except OSError as e:
        raise DatasetError(f"OUT {out} cannot be read ({os_reason(e)})") from None
    if not created:
        _refuse_links(out)
        ours = (out / MANIFEST).is_file() and _is_rlrn_manifest(out / MANIFEST) or (out / STATE_DIR).is_dir()
        if entries and not ours:
            shown = ", ".join(entries[:5]) + (f" and {len(entries) - 5} more" if len(entries) > 5 else "")
            raise DatasetError(f"OUT {out} is not empty and holds no rlrn dataset or build ({shown}); a build writes "
                               f"README.md, manifest.json and data/ there: choose an empty or a new folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise DatasetError(f"OUT {out} cannot be created ({os_reason(e)})") from None
    probe = out / f".rlrn-probe-{os.getpid()}"
    try:
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as e:
        raise DatasetError(f"OUT {out} is not writable ({os_reason(e)})") from None
    return created


def _refuse_links(out: Location) -> None:
    """OUT's own folders (``.rlrn/``, ``data/`` and the folders under it) and files (the card, the manifest)
    must be real: a symbolic link would make a build write, or delete, through it, outside OUT."""
    if isinstance(out, storage.ObjectPath):
        return
    inside = [out / STATE_DIR, out / MANIFEST, out / "README.md", out / DATA_DIR]
    data = out / DATA_DIR
    if data.is_dir() and not data.is_symlink():
        for split in data.iterdir():
            inside.append(split)
            if split.is_dir() and not split.is_symlink():
                inside += list(split.iterdir())
    for p in inside:
        if p.is_symlink():
            raise DatasetError(f"{p} is a symbolic link; a build writes only into folders and files of its own, so "
                               f"it would write through it, outside OUT: replace it by a real folder or file, or "
                               f"choose another OUT (nothing was changed)")


def os_reason(e: OSError) -> str:
    """The reason of an OSError in a few words: its strerror locally, its first line from an object store."""
    if isinstance(e, storage.StoreError):
        return str(e)
    return e.strerror or storage.redact_text(" ".join(str(e).split())[:240])


def _is_rlrn_manifest(path: Location) -> bool:
    try:
        m = json.loads(path.read_bytes().decode("utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return False
    return isinstance(m, dict) and m.get("format") == "rlrn-dataset"


# a shard writer's temporary: .<job>-<chunk>.parquet.<8 hex>.tmp (JobWriter.write; without the hex part:
# rlrn before 0.4); nothing else is ours
OUR_TMP = re.compile(r"\.[A-Za-z0-9_.]+(?:-[A-Za-z0-9_.]+)*-[0-9]+\.parquet(?:\.[0-9a-f]{8})?\.tmp")


def remove_temporaries(out: Location) -> None:
    """Remove the hidden temporaries of shard writers that were stopped (they are never published): only
    names that our writer gives them; a user's ``.mine.tmp`` in a shard folder is left alone."""
    for tmp in out.glob(TMP_GLOB):
        if OUR_TMP.fullmatch(tmp.name):
            tmp.unlink(missing_ok=True)


def discard_empty_build(out: Location, created: bool) -> None:
    """After a build that failed before publishing any shard: remove its ``.rlrn/`` (and OUT itself when the
    build created it and nothing else is in it), so that a corrected rerun starts clean."""
    state = out / STATE_DIR
    if any(out.glob(SHARD_GLOB)) or any((state / "jobs").glob("*.json")):
        return
    if isinstance(out, storage.ObjectPath):
        with contextlib.suppress(OSError):
            storage.remove_tree(state)
            storage.remove_tree(out / DATA_DIR)
            if created and not any(True for _ in out.iterdir()):
                out.rmdir()
        return
    shutil.rmtree(state, ignore_errors=True)
    for folder in sorted(out.glob(f"{DATA_DIR}/**/"), key=lambda p: -len(p.parts)):
        with contextlib.suppress(OSError):
            folder.rmdir()  # empty partition folders only
    if created:
        with contextlib.suppress(OSError):
            out.rmdir()


class BuildLocked(DatasetError):
    """OUT is being written by another build or merge: nothing of it may be touched."""


@contextmanager
def build_lock(out: Location) -> Iterator[None]:
    """Hold the lock OUT/.rlrn/lock (an flock, or a lease on an object store: rlrn_data.storage); refuse if
    another build holds it."""
    state = out / STATE_DIR
    state.mkdir(exist_ok=True)
    path = state / "lock"
    try:
        with storage.lock(path):
            yield
    except Locked as e:
        holder = e.holder if isinstance(out, storage.ObjectPath) else f"pid {e.holder}"
        raise BuildLocked(f"OUT {out} is being written by another build ({holder}, lock {path}); "
                           f"wait for it to finish or use another OUT") from None


def estimate_bytes_per_sample(cfg: DatasetConfig, n_agents: int) -> float:
    """A conservative size estimate: raw BEVs compress > 10x with zstd; 2x safety margin."""
    raw_bev = n_agents * cfg.raster.size ** 2 * 3
    return 2.0 * (raw_bev / 10.0 + n_agents * cfg.sampling.history_len * 5 * 4 + 1024)


def check_disk_space(out: Location, cfg: DatasetConfig, jobs) -> None:
    need = 0.0
    for job in jobs:
        for (k, g), q in job.quotas:
            need += q * estimate_bytes_per_sample(cfg, 1 + k + g)
    free = storage.free_bytes(out)
    if free is not None and need > free:
        raise DatasetError(f"not enough free disk space in {out}: the dataset needs about {need / 1e6:.0f} MB, "
                           f"{free / 1e6:.0f} MB are free")


class JobWriter:
    """Collects one job's shards under temporary names; publishes them all at once."""

    def __init__(self, out: Location, cfg: DatasetConfig, job_name: str, split: str):
        self.out, self.cfg, self.job_name, self.split = out, cfg, job_name, split
        self.schema = schema_of(schema_info(cfg))
        self.pending: list[tuple] = []  # (temporary, final, partition, rows, (bytes, sha256) or None)
        self._chunks: dict[tuple[int, int], int] = {}
        self._folders: set = set()  # made already (on an object store each mkdir is a request)

    def write(self, part: tuple[int, int], rows: dict[str, list]) -> None:
        table = rows_to_table(rows, self.schema)
        folder = self.out / partition_dir(self.split, *part)
        chunk = self._chunks.get(part, 0)
        self._chunks[part] = chunk + 1
        final = folder / f"{self.job_name}-{chunk:03d}.parquet"
        tmp = folder / f".{final.name}.{uuid.uuid4().hex[:8]}.tmp"  # one per writer: two never share one
        options = dict(row_group_size=max(len(table), 1), **PARQUET_OPTIONS)
        digest = None
        try:
            if folder not in self._folders:
                folder.mkdir(parents=True, exist_ok=True)
                self._folders.add(folder)
            if isinstance(tmp, storage.ObjectPath):
                # in memory first: one upload, and the size and sha256 without downloading the shard again
                sink = pa.BufferOutputStream()
                pq.write_table(table, sink, **options)
                blob = sink.getvalue()
                tmp.write_bytes(blob)
                digest = (blob.size, hashlib.sha256(blob).hexdigest())
            else:
                where, fs = storage.parquet_target(tmp)
                pq.write_table(table, where, filesystem=fs, **options)
        except OSError as e:
            with contextlib.suppress(OSError):
                tmp.unlink(missing_ok=True)
            if e.errno == errno.ENOSPC or "No space" in str(e):
                raise DatasetError(f"disk full while writing {final}; nothing of job {self.job_name} was published") from None
            raise DatasetError(f"cannot write {final}: {os_reason(e)}") from None
        self.pending.append((tmp, final, part, len(table), digest))

    def discard(self) -> None:
        for tmp, *_ in self.pending:
            with contextlib.suppress(OSError):  # best effort: a resume removes what is left
                tmp.unlink(missing_ok=True)
        self.pending.clear()

    def publish(self, stats: dict) -> dict:
        """Rename every shard into place, then write the job record (returned)."""
        shards = []
        try:
            for tmp, final, part, rows, digest in self.pending:
                storage.replace(tmp, final)
                size, sha = digest or (final.stat().st_size, storage.sha256(final))
                shards.append({"path": final.relative_to(self.out).as_posix(), "split": self.split,
                               "n_normal": part[0], "n_ghost": part[1], "rows": rows, "bytes": size, "sha256": sha})
            self.pending.clear()
            record = {"job": self.job_name, "fingerprint": self.cfg.fingerprint(), "shards": shards, "stats": stats}
            jobs_dir = self.out / STATE_DIR / "jobs"
            jobs_dir.mkdir(parents=True, exist_ok=True)
            storage.write_json(jobs_dir / f"{self.job_name}.json", record)
        except OSError as e:  # a disk or a store that failed (StoreError too); the next build removes the shards
            raise DatasetError(f"cannot publish job {self.job_name} in {self.out} ({os_reason(e)}); run the build again "
                               f"to resume") from None
        return record


def prepare_resume(out: Location, cfg: DatasetConfig, log=print, build_id: str | None = None,
                   force: bool = False) -> dict[str, dict]:
    """Check OUT against ``cfg``; clean what an interrupted build left; return valid job records.
    ``build_id`` names this build in ``.rlrn/build.json`` (see :func:`owns`).

    A shard that a valid manifest of these settings lists, and that passes its sha256, is never deleted:
    when OUT holds such a dataset without its ``.rlrn/`` (copied, say), its job records are rebuilt from
    the manifest (the dataset is *adopted*) and its jobs count as done."""
    fp = cfg.fingerprint()
    manifest = out / MANIFEST
    state = out / STATE_DIR
    protected: dict[str, dict] = {}
    m: dict | None = None
    if manifest.exists():
        try:
            m = json.loads(manifest.read_bytes().decode("utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError):
            raise DatasetError(f"{manifest}: unreadable manifest; remove OUT or choose another") from None
        if not isinstance(m, dict) or m.get("format") != "rlrn-dataset":
            raise DatasetError(f"{manifest}: not an rlrn manifest; choose another OUT")
        if m.get("schema_version") != SCHEMA_VERSION:
            readable = m.get("schema_version") in READABLE_SCHEMA_VERSIONS
            old = str(m.get("schema_version")) in OLD_SCHEMAS
            raise DatasetError(f"{manifest}: dataset of schema version {m.get('schema_version')}, this rlrn writes "
                               f"version {SCHEMA_VERSION}; choose another OUT"
                               + (f", or remove {out} to rebuild it (rlrn still reads it as it is)" if readable else "")
                               + (f", or remove {out} to rebuild it (made by the CARLA-rule expert, which this rlrn "
                                  f"no longer reads)" if old else ""))
        if m.get("fingerprint") != fp:
            raise DatasetError(f"OUT {out} holds a dataset made with other settings (fingerprint "
                               f"{m.get('fingerprint')}, these settings {fp}); choose another OUT or remove it")
        card = out / "README.md"
        if not force and m.get("card_sha256") and card.is_file() and storage.sha256(card) != m["card_sha256"]:
            raise DatasetError(f"{card} was edited after the build (it is not the card the manifest records); move "
                               f"your edits away, or pass --force to have the build write its card again (nothing "
                               f"was changed)")
        for sh in m.get("shards") or []:
            if isinstance(sh, dict) and _shard_ok(out, sh):
                protected[sh["path"]] = sh
    build = state / "build.json"
    if build.exists():
        try:
            old = json.loads(build.read_text()).get("fingerprint")
        except (OSError, UnicodeDecodeError, json.JSONDecodeError, AttributeError):
            old = None
        if old not in (None, fp):
            raise DatasetError(f"OUT {out} holds an interrupted build with other settings (fingerprint {old}, "
                               f"these settings {fp}): rerun it with the settings it was started with, or start "
                               f"over by removing {state} and {out / DATA_DIR} (its partial shards), or choose another OUT")
    elif (out / DATA_DIR).exists() and m is None:
        raise DatasetError(f"OUT {out} holds shards that no rlrn build recorded; choose another OUT or remove it")
    ours_to_remove = _shards_of_ours(out, cfg)  # refuses a file this build did not write, before changing anything
    state.mkdir(exist_ok=True)
    storage.write_json(build, {"fingerprint": fp, "schema_version": SCHEMA_VERSION, "build_id": build_id})
    remove_temporaries(out)  # of killed writers
    jobs_dir = state / "jobs"
    if m is not None and protected and not any(jobs_dir.glob("*.json")):
        adopted = _records_from_manifest(m, protected, fp)
        if adopted:
            log(f"rlrn-data: OUT {out} holds a finished dataset of these settings without its build records; "
                f"adopting its {len(adopted)} job(s), checked against the manifest")
            jobs_dir.mkdir(parents=True, exist_ok=True)
            for rec in adopted:
                storage.write_json(jobs_dir / f"{rec['job']}.json", rec)
    valid: dict[str, dict] = {}
    for rec_path in sorted(jobs_dir.glob("*.json")) if jobs_dir.exists() else []:
        try:
            rec = json.loads(rec_path.read_text())
            ok = rec.get("fingerprint") == fp and all(_shard_ok(out, s) for s in rec["shards"])
        except (OSError, UnicodeDecodeError, json.JSONDecodeError, KeyError, TypeError, AttributeError):
            ok = False
        if ok:
            valid[rec["job"]] = rec
        else:
            log(f"rlrn-data: job record {rec_path.name} does not match its shards; that job is made again")
            rec_path.unlink()
    keep = {s["path"] for rec in valid.values() for s in rec["shards"]} | set(protected)
    for shard in ours_to_remove:  # a killed job's published shards, which its rerun writes again
        if shard.relative_to(out).as_posix() not in keep:
            shard.unlink()
    return valid


def shard_names(cfg: DatasetConfig) -> set[str]:
    """The folders and name prefixes a build of ``cfg`` writes shards under: ``(partition folder, job name)``
    for every job of its plan (shards are ``<partition folder>/<job>-<k>.parquet``)."""
    out = set()
    for sp in cfg.splits:
        for seed in sp.seeds:
            for k, g in sp.partitions:
                out.add((partition_dir(sp.name, k, g), f"{sp.name}-s{seed:06d}"))
    return out


def _shards_of_ours(out: Location, cfg: DatasetConfig) -> list:
    """The shard files under OUT that a build of ``cfg`` writes (by folder and name), to keep or remove on a
    resume; any other file where shards go is a user's: refused, named, and left alone."""
    names = shard_names(cfg)
    mine, foreign = [], []
    for shard in out.glob(SHARD_GLOB):
        folder = shard.parent.relative_to(out).as_posix()
        job, _, chunk = shard.name.removesuffix(".parquet").rpartition("-")  # an ObjectPath has no .stem
        (mine if (folder, job) in names and chunk.isdigit() and len(chunk) == 3 else foreign).append(shard)
    if foreign:
        extra = f" (and {len(foreign) - 1} more)" if len(foreign) > 1 else ""
        raise DatasetError(f"{sorted(foreign)[0]}{extra}: a file that no build of these settings writes is where the "
                           f"shards go; rlrn never removes a file it did not write: move it out of OUT, or choose "
                           f"another OUT (nothing was changed)")
    return mine


class Superseded(DatasetError):
    """Another build took OUT while this one ran (this one was stopped for longer than the lease's TTL,
    or its Ray tasks outlived it): this build publishes nothing more."""


def owns(out: Location, build_id: str) -> bool:
    """Whether OUT is still this build's: ``.rlrn/build.json`` names it (or names no build, or is not
    there yet). A build that no longer owns OUT must not clean it up or publish into it."""
    try:
        data = json.loads((out / STATE_DIR / "build.json").read_bytes().decode("utf-8"))
    except FileNotFoundError:
        return True
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return False
    return not isinstance(data, dict) or data.get("build_id") in (None, build_id)


def superseded(out: Location, what: str) -> Superseded:
    return Superseded(f"OUT {out} was taken over by another build while this one ran (was it stopped for longer "
                      f"than its lease?); {what} publishes nothing, the other build finishes the dataset")


def _shard_ok(out: Location, sh: dict) -> bool:
    """A shard entry whose file exists inside OUT with the recorded size and sha256."""
    try:
        rel = Path(sh["path"])
        if rel.is_absolute() or ".." in rel.parts:
            return False
        path = out / rel
        return path.is_file() and path.stat().st_size == sh["bytes"] and storage.sha256(path) == sh["sha256"]
    except (KeyError, TypeError, OSError):
        return False


def _records_from_manifest(m: dict, protected: dict[str, dict], fp: str) -> list[dict]:
    """Job records of a manifest's jobs whose every shard is intact (shards are named ``<job>-<k>.parquet``)."""
    out = []
    for job in m.get("jobs") or []:
        if not isinstance(job, dict) or "job" not in job:
            continue
        name = job["job"]
        shards = [sh for path, sh in sorted(protected.items()) if shard_job(path) == name]
        listed = [sh for sh in m.get("shards") or [] if isinstance(sh, dict)
                  and shard_job(str(sh.get("path", ""))) == name]
        if shards and len(shards) == len(listed):
            out.append({"job": name, "fingerprint": fp, "shards": shards,
                        "stats": {k: v for k, v in job.items() if k != "job"}})
    return out


def write_manifest(out: Location, cfg: DatasetConfig, records: list[dict], extra: dict) -> dict:
    """The manifest: schema version, resolved config, versions, seeds, incidents, every shard."""
    shards = sorted((s for r in records for s in r["shards"]), key=lambda s: s["path"])
    counts: dict[str, dict[str, int]] = {}
    for s in shards:
        key = f"n_normal={s['n_normal']}/n_ghost={s['n_ghost']}"
        counts.setdefault(s["split"], {}).setdefault(key, 0)
        counts[s["split"]][key] += s["rows"]
    jobs = sorted(({"job": r["job"], **r["stats"]} for r in records), key=lambda j: j["job"])
    manifest = {
        "format": "rlrn-dataset",
        "schema_version": SCHEMA_VERSION,
        "content_version": CONTENT_VERSION,
        "fingerprint": cfg.fingerprint(),
        "config": cfg.to_dict(),
        **extra,
        "seeds": {s.name: list(s.seeds) for s in cfg.splits},
        "collisions": sum(j["collisions"] for j in jobs),
        "teleports": sum(j["teleports"] for j in jobs),
        "ego_collisions": sum(j["ego_collisions"] for j in jobs),
        "ego_teleports": sum(j["ego_teleports"] for j in jobs),
        "unrealised_share": unrealised_share(jobs),
        "rows": counts,
        "total_rows": sum(s["rows"] for s in shards),
        "jobs": jobs,
        "shards": shards,
    }
    storage.write_json(out / MANIFEST, manifest)
    return manifest


def unrealised_share(jobs: list[dict]) -> float:
    """Share of the ego steps whose realised acceleration missed the expert's command."""
    steps = sum(j["control_steps"] for j in jobs)
    return sum(j["unrealised_steps"] for j in jobs) / steps if steps else 0.0


def versions() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": sys.version.split()[0], "pyarrow": pa.__version__, "numpy": np.__version__}
    for pkg in ("libsumo", "opencv-python-headless", "rlrn"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = "unknown"
    return out

