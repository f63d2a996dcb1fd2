"""``rlrn-data validate OUT``: is this dataset what its manifest says, and are its values sane?

Checks, stopping at the first problem with a message naming the shard (and row/column):
manifest and schema version; every listed shard present, of the recorded size and sha256, readable,
of the expected schema (every column required: no nullable field) and row count; no extra shards;
partition counts as configured; every sample_id once in the dataset; the values: no null (inside lists
too), no NaN/inf, route_command one of its commands, labels in range and never throttle and brake at once, list lengths equal ``n_agents``,
the expert's columns (modes and indices in range; ``action_if_ghosts_real`` equal to the label without
ghosts, with the label's steer; a ``hazard_gap`` exactly when the expert reacted to a real vehicle,
and that vehicle neither the ego nor a ghost; ``route`` the first waypoints of ``expert_path``),
``is_ghost`` counts equal ``n_ghost``, agent 0 the ego at the origin, BEV byte sizes, partition
columns equal to the folder names; the pairing of the N_g variants of a scene (same normal
agents); and a merge's ``scene_intervals`` (:func:`rlrn_data.intervals.recorded`: each entry, every job's seed
in exactly one).
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from .config import GHOST_KINDS, PLACEMENTS
from .errors import DatasetError
from .intervals import recorded
from .manifest import shard_job
from .reader import flat_values, binary_block, check_shard_file, open_dataset
from .schema import EXPERT_MODES, HAZARD_CAUSES, ROUTE_COMMANDS, check_schema, schema_info

FLOAT_COLUMNS = ("agent_hist", "agent_size", "route", "steer", "throttle", "brake", "ego_speed",
                 "ego_accel", "ego_yaw_rate", "sim_time", "speed_limit", "expert_path", "expert_state",
                 "action_if_ghosts_real")  # hazard_gap is NaN when there is no hazard


def validate_dataset(root: str | Path, check_hashes: bool = True) -> dict:
    """Raise DatasetError at the first problem; return a short summary when all is well."""
    ds = open_dataset(root)
    root = ds.root
    cfg = ds.config
    recorded(ds.manifest, f"{root}/manifest.json")  # a merge's scene intervals, each entry and its seeds
    listed = {s["path"] for s in ds.shards}
    on_disk = {p.relative_to(root).as_posix() for pattern in ("data/**/*.parquet", "split=*/**/*.parquet")
               for p in root.glob(pattern)}  # version 3 and version 2 layouts
    for extra in sorted(on_disk - listed):
        raise DatasetError(f"{root / extra}: extra shard not in the manifest")
    pairing: dict[tuple[str, str, int], tuple[int, frozenset]] = {}
    sample_ids: dict[str, str] = {}  # sample_id -> the shard that holds it
    totals: dict[tuple[str, int, int], int] = {}
    rows_checked = 0
    for s in ds.shards:
        path = root / s["path"]
        if isinstance(root, Path):
            check_shard_file(root, s)  # there, a regular file inside the dataset, of the recorded size
        elif not path.is_file():
            raise DatasetError(f"{path}: shard listed in the manifest is missing")
        data = path.read_bytes()  # one read serves the hash and the Parquet decoding
        if len(data) != s["bytes"]:
            raise DatasetError(f"{path}: shard is {len(data)} bytes, the manifest says {s['bytes']} "
                               f"(truncated or altered)")
        if check_hashes and hashlib.sha256(data).hexdigest() != s["sha256"]:
            raise DatasetError(f"{path}: sha256 does not match the manifest (altered)")
        try:
            # ParquetFile.read, not read_table: read_table's dataset scanner let a pool thread drop the last
            # reference to these Python-owned bytes after it returned, which aborted the interpreter at exit
            # ("terminate called without an active exception", about 1 run of validate in 20)
            table = pq.ParquetFile(pa.BufferReader(data)).read()
        except (OSError, pa.ArrowInvalid) as e:
            raise DatasetError(f"{path}: not a readable Parquet file ({str(e).splitlines()[0]})") from None
        info = check_schema(table.schema, str(path))
        if info != schema_info(cfg):
            raise DatasetError(f"{path}: sizes {info} differ from the manifest's config")
        if table.num_rows != s["rows"]:
            raise DatasetError(f"{path}: {table.num_rows} rows, the manifest says {s['rows']}")
        _check_values(path, table, s, info, pairing)
        _check_unique(path, table, sample_ids)
        key = (s["split"], s["n_normal"], s["n_ghost"])
        totals[key] = totals.get(key, 0) + table.num_rows
        rows_checked += table.num_rows
    if rows_checked == 0:
        raise DatasetError(f"{root}: the dataset holds no samples (its config has no split or no partition)")
    for split in cfg.splits:
        for k, g in split.partitions:
            got = totals.get((split.name, k, g), 0)
            if got != split.samples_per_partition:
                raise DatasetError(f"{root}: split={split.name} n_normal={k} n_ghost={g} has {got} rows, "
                                   f"the config asks for {split.samples_per_partition}")
    return {"root": str(root), "shards": len(ds.shards), "rows": rows_checked, "fingerprint": ds.fingerprint}


def _null_rows(arr: pa.Array) -> np.ndarray:
    """The rows of ``arr`` with a null anywhere: the value itself, or inside its (nested) lists."""
    rows = np.arange(len(arr))
    bad = np.zeros(len(arr), bool)
    while True:
        nulls = arr.is_null().to_numpy(zero_copy_only=False)
        bad[rows[nulls]] = True
        if not (pa.types.is_list(arr.type) or pa.types.is_fixed_size_list(arr.type)):
            return np.flatnonzero(bad)
        rows = rows[pc.list_parent_indices(arr).to_numpy()]
        arr = pc.list_flatten(arr)


def _check_unique(path: Path, t: pa.Table, seen: dict[str, str]) -> None:
    """Every sample_id once in the whole dataset (a reader keys predictions and pairings by it)."""
    for row, sid in enumerate(t.column("sample_id").to_pylist()):
        if sid in seen:
            where = "this shard" if seen[sid] == str(path) else seen[sid]
            _fail(path, t, row, f"sample_id {sid!r} is also in {where} (sample ids are unique)")
        seen[sid] = str(path)


def _fail(path: Path, table: pa.Table, row: int, msg: str) -> None:
    sid = table.column("sample_id")[row].as_py() if table.num_rows > row else "?"
    raise DatasetError(f"{path}: row {row} ({sid}): {msg}")


def _check_expert(path: Path, t: pa.Table, s: dict, n_agents: int, info) -> None:
    """The expert's columns: modes and indices in range, the counterfactual equal to the label without
    ghosts, a hazard gap exactly when the expert reacted to a vehicle, the route inside the path."""
    n = t.num_rows
    label = np.stack([t.column(c).to_numpy() for c in ("steer", "throttle", "brake")], 1)
    fooled = flat_values(t.column("action_if_ghosts_real").combine_chunks()).to_numpy().reshape(n, 3)
    for name, hi in (("expert_mode", len(EXPERT_MODES) - 1), ("mode_if_ghosts_real", len(EXPERT_MODES) - 1),
                     ("expert_state_count", info.state_size), ("hazard_agent", n_agents - 1),
                     ("hazard_cause", len(HAZARD_CAUSES) - 1), ("route_command", len(ROUTE_COMMANDS) - 1)):
        v = t.column(name).to_numpy()
        lo = -1 if name == "hazard_agent" else 0
        bad = np.flatnonzero((v < lo) | (v > hi))
        if len(bad):
            _fail(path, t, int(bad[0]), f"column {name} = {v[bad[0]]} is out of range [{lo}, {hi}]")
    if s["n_ghost"] == 0:
        bad = np.flatnonzero((fooled != label).any(1) | t.column("ghost_hazard").to_numpy(zero_copy_only=False)
                             | (t.column("mode_if_ghosts_real").to_numpy() != t.column("expert_mode").to_numpy()))
        if len(bad):
            _fail(path, t, int(bad[0]), "action_if_ghosts_real differs from the label, or a ghost hazard, in a "
                                        "sample without ghosts")
    bad = np.flatnonzero(fooled[:, 0] != label[:, 0])
    if len(bad):
        _fail(path, t, int(bad[0]), "action_if_ghosts_real has another steer than the label (the expert does "
                                    "not steer)")
    for name, (lo, hi) in (("action_if_ghosts_real", (0.0, 1.0)),):
        v = fooled[:, 1:]
        bad = np.flatnonzero(((v < lo) | (v > hi)).any(1) | ((v[:, 0] > 0) & (v[:, 1] > 0)))
        if len(bad):
            _fail(path, t, int(bad[0]), f"column {name}: throttle, brake out of [0, 1] or both positive")
    gap = t.column("hazard_gap").to_numpy()
    mode = t.column("expert_mode").to_numpy()
    bad = np.flatnonzero(np.isfinite(gap) != (mode != EXPERT_MODES.index("cruise")))
    if len(bad):
        _fail(path, t, int(bad[0]), f"hazard_gap = {gap[bad[0]]} does not fit expert_mode = {mode[bad[0]]} (a gap "
                                    f"exactly when the expert reacted to a vehicle)")
    bad = np.flatnonzero(np.isfinite(gap) & (gap < 0))
    if len(bad):
        _fail(path, t, int(bad[0]), f"hazard_gap = {gap[bad[0]]} is negative")
    margin = t.column("emergency_margin").to_numpy()
    cause = t.column("hazard_cause").to_numpy()
    bad = np.flatnonzero((np.isfinite(margin) != np.isfinite(gap)) | (np.isfinite(gap) != (cause != 0)))
    if len(bad):
        k = int(bad[0])
        _fail(path, t, k, f"emergency_margin = {margin[k]}, hazard_cause = {cause[k]} do not fit hazard_gap = {gap[k]} "
                          f"(a margin and a cause exactly when the expert reacted to a vehicle)")
    route = flat_values(t.column("route").combine_chunks()).to_numpy().reshape(n, info.route_points, 2)
    path_ = flat_values(t.column("expert_path").combine_chunks()).to_numpy().reshape(n, info.path_points, 2)
    bad = np.flatnonzero((route != path_[:, : info.route_points]).any((1, 2)))
    if len(bad):
        _fail(path, t, int(bad[0]), "route is not the first waypoints of expert_path")
    ghost_at = flat_values(t.column("agent_is_ghost").combine_chunks()).to_numpy(zero_copy_only=False).reshape(n, n_agents)
    h = t.column("hazard_agent").to_numpy().astype(np.int64)
    bad = np.flatnonzero((h >= 0) & ghost_at[np.arange(n), np.maximum(h, 0)] | (h == 0))
    if len(bad):
        _fail(path, t, int(bad[0]), f"hazard_agent = {h[bad[0]]} points at the ego or at a ghost")


def _check_provenance(path: Path, t: pa.Table, s: dict, ghost_kinds: tuple, placements: tuple) -> None:
    """Each row of the shard's job: its seed (from the shard's name, ``<split>-s<seed>-<chunk>``), a
    ``scene_id`` of its split and seed, a ``sim_time`` >= 0, and ghost kinds and placements of their enums
    (empty for a real agent)."""
    job = shard_job(s["path"])
    seed = int(job.rsplit("-s", 1)[1]) if "-s" in job and job.rsplit("-s", 1)[1].isdigit() else None
    seeds = t.column("seed").to_numpy()
    if seed is not None and (seeds != seed).any():
        r = int(np.flatnonzero(seeds != seed)[0])
        _fail(path, t, r, f"column seed = {seeds[r]}, the shard is of job {job} (seed {seed})")
    prefix = f"{s['split']}-s{seed}-" if seed is not None else f"{s['split']}-s"
    scenes = t.column("scene_id")
    ok = pc.starts_with(scenes, prefix).to_numpy(zero_copy_only=False)
    if not ok.all():
        r = int(np.flatnonzero(~ok)[0])
        _fail(path, t, r, f"scene_id {scenes[r].as_py()!r} is not a scene of this shard's split and seed ({prefix}...)")
    times = t.column("sim_time").to_numpy()
    if (times < 0).any():
        _fail(path, t, int(np.flatnonzero(times < 0)[0]), "column sim_time is negative")
    for name, allowed in (("agent_ghost_kind", ghost_kinds), ("agent_ghost_placement", placements)):
        col = t.column(name).combine_chunks()
        ok = pc.is_in(pc.list_flatten(col), value_set=pa.array(allowed)).to_numpy(zero_copy_only=False)
        if not ok.all():
            k = int(np.flatnonzero(~ok)[0])
            r = int(pc.list_parent_indices(col).to_numpy()[k])
            _fail(path, t, r, f"column {name} holds {pc.list_flatten(col)[k].as_py()!r} (allowed: "
                              f"{', '.join(repr(a) for a in allowed)})")


def _check_values(path: Path, t: pa.Table, s: dict, info, pairing) -> None:
    n = t.num_rows
    N = 1 + s["n_normal"] + s["n_ghost"]
    h = info.history_len
    for name in t.column_names:
        rows = _null_rows(t.column(name).combine_chunks())
        if len(rows):
            _fail(path, t, int(rows[0]), f"column {name} holds a null (every rlrn value is required)")
    for name, want in (("split", s["split"]), ("n_normal", s["n_normal"]), ("n_ghost", s["n_ghost"]),
                       ("n_agents", N)):
        col = t.column(name).to_numpy(zero_copy_only=False)
        bad = np.flatnonzero(col != want)
        if len(bad):
            _fail(path, t, int(bad[0]), f"column {name} = {col[bad[0]]!r}, the partition says {want!r}")
    for name in ("agent_ids", "agent_hist", "agent_is_ghost", "agent_ghost_kind", "agent_ghost_placement",
                 "agent_size"):
        lens = pc.list_value_length(t.column(name)).to_numpy(zero_copy_only=False)
        bad = np.flatnonzero(lens != N)
        if len(bad):
            _fail(path, t, int(bad[0]), f"column {name} has {lens[bad[0]]} agents, n_agents = {N}")
    for name in FLOAT_COLUMNS:
        vals = flat_values(t.column(name).combine_chunks()).to_numpy(zero_copy_only=False)
        if not np.isfinite(vals).all():
            idx = int(np.flatnonzero(~np.isfinite(vals))[0])
            per = max(len(vals) // max(n, 1), 1)
            _fail(path, t, idx // per, f"column {name} holds NaN or inf")
    ranges = {"steer": (-1.0, 1.0), "throttle": (0.0, 1.0), "brake": (0.0, 1.0)}
    for name, (lo, hi) in ranges.items():
        v = t.column(name).to_numpy()
        bad = np.flatnonzero((v < lo) | (v > hi))
        if len(bad):
            _fail(path, t, int(bad[0]), f"column {name} = {v[bad[0]]:.4g} is out of range [{lo:g}, {hi:g}]")
    both = np.flatnonzero((t.column("throttle").to_numpy() > 0) & (t.column("brake").to_numpy() > 0))
    if len(both):
        _fail(path, t, int(both[0]), "throttle and brake are both positive")
    _check_expert(path, t, s, N, info)
    _check_provenance(path, t, s, ghost_kinds=("", *GHOST_KINDS), placements=("", *PLACEMENTS))
    speed = t.column("ego_speed").to_numpy()
    if (speed < 0).any():
        _fail(path, t, int(np.flatnonzero(speed < 0)[0]), "column ego_speed is negative")
    ghost = flat_values(t.column("agent_is_ghost").combine_chunks()).to_numpy(zero_copy_only=False).reshape(n, N)
    counts = ghost.sum(1)
    bad = np.flatnonzero(counts != s["n_ghost"])
    if len(bad):
        _fail(path, t, int(bad[0]), f"agent_is_ghost marks {counts[bad[0]]} ghosts, n_ghost = {s['n_ghost']}")
    if ghost[:, 0].any():
        _fail(path, t, int(np.flatnonzero(ghost[:, 0])[0]), "agent 0 (the ego) is marked as a ghost")
    hist = flat_values(t.column("agent_hist").combine_chunks()).to_numpy().reshape(n, N, h, 5)
    ego_now = hist[:, 0, -1]
    off = np.flatnonzero(np.abs(ego_now[:, [0, 1, 4]]).max(1) > 1e-3)
    if len(off):
        _fail(path, t, int(off[0]), "agent 0 is not at the ego-frame origin at t (x, y, theta must be 0)")
    binary_block(t.column("bev").combine_chunks(), N * info.bev_height * info.bev_width * 3, str(path))
    ids = t.column("agent_ids").to_pylist()
    scenes = t.column("scene_id").to_pylist()
    for r in range(n):
        normal = frozenset(a for a, gh in zip(ids[r][1:], ghost[r, 1:]) if not gh)
        key = (s["split"], scenes[r], s["n_normal"])
        seen = pairing.get(key)
        if seen is None:
            pairing[key] = (s["n_ghost"], normal)
        elif seen[1] != normal:
            _fail(path, t, r, f"scene {scenes[r]}: normal agents differ from its n_ghost={seen[0]} variant")
