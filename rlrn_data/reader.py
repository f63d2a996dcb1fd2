"""Reading a dataset for training: filter by split / N_v / N_g, batches of tensors.

In-process by default (worker processes were measured slower on 2 cores). ``load`` reads the
selected shards once into dense numpy arrays (agents padded to the largest N of the selection, with
``agent_mask``); ``batches`` gathers rows into torch tensors. Rasters stay uint8 until the model.

Batch keys and shapes (B rows, N agents, h history states, P route points)::

    agent_hist      float32 (B, N, h, 5)   x, y, vx, vy, theta in the ego frame; agent 0 = ego
    agent_mask      bool    (B, N)         True for ego, normal vehicles and ghosts; False = padding
    agent_is_ghost  bool    (B, N)
    bev             uint8   (B, N, H, W, 3)
    route           float32 (B, P, 2)
    route_command   int64   (B,)
    action          float32 (B, 3)         steer, throttle, brake
    action_if_ghosts_real float32 (B, 3)   the expert with the sample's ghosts taken for real
    hazard_agent    int64   (B,)           agent index of the expert's hazard, -1 if none in the sample
    expert_mode     int64   (B,)           0 cruise, 1 follow, 2 match, 3 slow, 4 emergency
    n_normal, n_ghost int64 (B,)
    sample_id, scene_id  list[str]
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Iterable, Iterator, Protocol, Sequence

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from rlrn_common.files import parse_json, read_json, regular_file
from rlrn_common.settings import settings_hash

from .config import DatasetConfig
from .errors import ConfigError, DatasetError
from .intervals import IntervalsUnknown, SceneIntervals, of_config, recorded
from .intervals import time_weights  # noqa: F401 (the model side reads rlrn_data through this module)
from .manifest import check_manifest
from .schema import COLUMN_NAMES, OLD_SCHEMAS, READABLE_SCHEMA_VERSIONS, SchemaInfo, check_schema, schema_info
from .storage import Location, ObjectPath, as_argument, is_uri, location, reopenable as _reopenable
from .writer import MANIFEST

reopenable = _reopenable  # for the model side's run records (it reads rlrn_data through this module only)

READ_COLUMNS = ["sample_id", "scene_id", "n_normal", "n_ghost", "n_agents", "agent_hist", "agent_is_ghost",
                "route", "route_command", "steer", "throttle", "brake", "action_if_ghosts_real", "hazard_agent",
                "expert_mode", "seed", "bev"]


def scene_bucket(scene_ids: Sequence[str]) -> np.ndarray:
    """A stable, uniform number in [0, 1) per scene id (blake2b), for hold-outs by scene."""
    out = np.empty(len(scene_ids), dtype=np.float64)
    for i, s in enumerate(scene_ids):
        d = hashlib.blake2b(s.encode(), digest_size=8).digest()
        out[i] = int.from_bytes(d, "little") / 2.0**64
    return out


def _as_set(x: int | Iterable[int] | None) -> set[int] | None:
    if x is None:
        return None
    if isinstance(x, (int, np.integer)):
        return {int(x)}
    return {int(v) for v in x}


def flat_values(arr: pa.Array) -> pa.Array:
    """Innermost values of a nested (fixed-size) list array, respecting offsets."""
    while pa.types.is_list(arr.type) or pa.types.is_fixed_size_list(arr.type) or pa.types.is_large_list(arr.type):
        arr = arr.flatten()
    return arr


def binary_block(arr: pa.Array, row_bytes: int, where: str = "") -> np.ndarray:
    """The bytes of a binary array whose values all have ``row_bytes`` bytes: (rows, row_bytes) uint8;
    a DatasetError naming ``where`` (the shard) and the row otherwise."""
    n = len(arr)
    offsets = np.frombuffer(arr.buffers()[1], dtype=np.int32)[arr.offset: arr.offset + n + 1]
    if n and not np.all(np.diff(offsets) == row_bytes):
        bad = int(np.flatnonzero(np.diff(offsets) != row_bytes)[0])
        raise DatasetError(f"{where + ': ' if where else ''}bev of row {bad} has "
                           f"{int(offsets[bad + 1] - offsets[bad])} bytes, expected {row_bytes}")
    data = np.frombuffer(arr.buffers()[2], dtype=np.uint8)
    return data[offsets[0]: offsets[0] + n * row_bytes].reshape(n, row_bytes)


class SampleSet:
    """Samples in memory, ready to batch.

    The heavy columns (``agent_hist``, ``bev``) stay zero-copy views of the decompressed Arrow
    buffers of each shard; a batch gathers its rows from them into padded arrays. The light columns
    are held as dense arrays over all rows. ``arrays`` materialises every key densely (padded),
    which costs the memory of a copy; batching does not need it.
    """

    HEAVY = ("agent_hist", "bev")

    def __init__(self, light: dict[str, np.ndarray], heavy: list[dict[str, np.ndarray]],
                 part_of_row: np.ndarray, local_row: np.ndarray, n_max: int, keep: list | None = None):
        self._light = light
        self._heavy = heavy  # per shard: agent_hist (n, N, h, 5), bev (n, N, H, W, 3)
        self._part = part_of_row
        self._local = local_row
        self.n_max = n_max
        self._keep = keep  # the tables whose buffers the views point into

    def __len__(self) -> int:
        return len(self._part)

    def subset(self, index: np.ndarray) -> "SampleSet":
        index = np.asarray(index)
        return SampleSet({k: v[index] for k, v in self._light.items()}, self._heavy, self._part[index],
                         self._local[index], self.n_max, self._keep)

    def in_scenes(self, lo: float, hi: float) -> "SampleSet":
        """The rows whose scene's bucket (:func:`scene_bucket`) lies in [lo, hi), in their order; they share
        this set's heavy buffers, so splitting one load by scene costs no second copy. May be empty."""
        b = scene_bucket(self._light["scene_id"])
        return self.subset(np.flatnonzero((b >= lo) & (b < hi)))

    def with_column(self, name: str, values: np.ndarray) -> "SampleSet":
        """This set with one more light column (one value per row, batched like the others)."""
        values = np.asarray(values)
        if len(values) != len(self):
            raise ValueError(f"column {name!r} has {len(values)} values for {len(self)} rows")
        return SampleSet({**self._light, name: values}, self._heavy, self._part, self._local, self.n_max, self._keep)

    def column(self, name: str) -> np.ndarray:
        """A light column of every row (no copy)."""
        return self._light[name]

    def has_column(self, name: str) -> bool:
        return name in self._light

    @property
    def arrays(self) -> dict[str, np.ndarray]:
        return self.gather(np.arange(len(self)))

    def gather(self, index: np.ndarray) -> dict[str, np.ndarray]:
        """Rows ``index`` (B,) as numpy arrays, agents padded to ``n_max`` (``agent_mask`` marks the real ones)."""
        out = {k: v[index] for k, v in self._light.items()}
        b = len(index)
        part, local = self._part[index], self._local[index]
        for key in self.HEAVY:
            proto = self._heavy[0][key]
            dst = np.zeros((b, self.n_max, *proto.shape[2:]), proto.dtype)
            for g in np.unique(part):
                rows = np.flatnonzero(part == g)
                src = self._heavy[g][key]
                if len(rows) == b and src.shape[1] == self.n_max:
                    dst = src[local]  # one shard fills the batch: a single gather
                else:
                    dst[rows, : src.shape[1]] = src[local[rows]]
            out[key] = dst
        return out

    def batch(self, index: np.ndarray) -> dict:
        """Rows ``index`` (B,) as a batch of torch tensors (string columns as lists)."""
        import torch

        out: dict = {}
        for k, v in self.gather(np.asarray(index)).items():
            out[k] = v.tolist() if v.dtype == object else torch.from_numpy(np.ascontiguousarray(v))
        return out

    def batches(self, batch_size: int = 256, shuffle: bool = True, seed: int = 0,
                drop_last: bool = False) -> Iterator[dict]:
        """Batches of ``batch_size`` rows; the order is a function of ``seed`` alone."""
        if batch_size < 1:
            raise ConfigError(f"batch_size = {batch_size} is out of range (allowed: >= 1)")
        n = len(self)
        order = np.random.default_rng(seed).permutation(n) if shuffle else np.arange(n)
        stop = n - n % batch_size if drop_last else n
        for i in range(0, stop, batch_size):
            yield self.batch(order[i: i + batch_size])


class DatasetLike(Protocol):
    """What the model side reads of a dataset: :class:`Dataset`, or any stand-in (the tests' synthetic data).

    ``info`` carries ``history_len``, ``route_points``, ``bev_height`` and ``bev_width``."""

    root: Location  # a local folder, or an ObjectPath (rlrn_data.storage)
    fingerprint: str  # of the settings
    content_id: str  # of the content (what a model was trained on)
    info: SchemaInfo

    def count(self, split: str, n_normal=None, n_ghost=None) -> int: ...

    def partitions(self, split: str) -> list[tuple[int, int]]: ...

    def load(self, split: str, n_normal=None, n_ghost=None,
             scenes: tuple[float, float] | None = None) -> "SampleSet": ...

    def columns(self, split: str, names: Sequence[str], n_normal=None, n_ghost=None) -> pa.Table: ...


def check_shard_file(root: Location, shard: dict, hint: str = "") -> None:
    """A local shard is read only if it is a regular file inside the dataset (a link may point within it)
    of the size the manifest records: a link to /dev/zero, a FIFO, or a file elsewhere is refused before
    a byte is read (a reader would read until memory runs out, or hang). Objects in a store are files."""
    if not isinstance(root, Path):
        return
    path = root / shard["path"]
    tail = f"; {hint}" if hint else ""
    try:
        real, inside = path.resolve(), root.resolve()
    except (OSError, RuntimeError, ValueError) as e:  # a loop of links, a NUL in the path
        raise DatasetError(f"{path}: cannot resolve the shard ({e}){tail}") from None
    if real != inside and inside not in real.parents:
        raise DatasetError(f"{path}: the shard is a link to {real}, outside the dataset{tail}")
    if not path.exists():
        raise DatasetError(f"{path}: shard listed in the manifest is missing{tail}")
    size = regular_file(path, 2**62, lambda m: DatasetError(f"{m}{tail}"))
    if size != shard["bytes"]:
        raise DatasetError(f"{path}: shard is {size} bytes, the manifest says {shard['bytes']} (truncated or "
                           f"altered){tail}")


class Dataset:
    """An rlrn dataset folder, checked against its manifest and schema version (a :class:`DatasetLike`).

    Every shard is checked against the manifest before it is used: its size and row count always,
    and with ``verify`` (the default) its sha256, so that a damaged or edited shard is refused, not
    trained on. The bytes are read once for the hash and the decoding; the hash costs about 2 % of the
    load time (``make bench``, ``verify_share``). ``verify=False`` (``--no-verify``) is for a dataset
    that ``rlrn-data validate`` just passed."""

    def __init__(self, root: Location, verify: bool = True):
        self.root = root
        self.verify = verify
        path = root / MANIFEST
        try:
            found, finished = root.is_dir(), path.is_file() or (isinstance(path, Path) and path.is_symlink())
        except OSError as e:  # an object store that cannot be reached, or refuses our credentials
            raise DatasetError(f"dataset {root} cannot be read ({' '.join(str(e).split())[:200]})") from None
        if not found:
            raise DatasetError(f"dataset {root} does not exist (make it with `rlrn-data build --out {as_argument(root)}`)")
        if not finished:
            raise DatasetError(f"{root} is not a finished rlrn dataset: {MANIFEST} is missing "
                               f"(an interrupted build resumes with the same `rlrn-data build` command)")
        def error(message: str) -> DatasetError:
            return DatasetError(f"{message}; run `rlrn-data validate {as_argument(root)}`")

        if isinstance(path, Path):  # a regular file of bounded size: never /dev/zero or a FIFO
            self.manifest = read_json(path, error)
        else:
            try:
                self.manifest = parse_json(path.read_bytes(), str(path), error)
            except OSError as e:
                raise DatasetError(f"{path}: unreadable manifest ({e})") from None
        if not isinstance(self.manifest, dict):
            raise DatasetError(f"{path}: the manifest must be a JSON object, got {type(self.manifest).__name__}")
        version = self.manifest.get("schema_version")
        if not isinstance(version, int) or isinstance(version, bool):
            raise DatasetError(f"{path}: schema_version = {version!r} must be an int")
        if version not in READABLE_SCHEMA_VERSIONS:
            raise DatasetError(f"{path}: dataset of schema version {version}, this rlrn reads version "
                               f"{', '.join(map(str, READABLE_SCHEMA_VERSIONS))}: "
                               + OLD_SCHEMAS.get(str(version), "regenerate it or use a matching rlrn release"))
        try:
            self.config = DatasetConfig.from_dict(self.manifest["config"])
        except (KeyError, ConfigError) as e:
            raise DatasetError(f"{path}: invalid config in the manifest ({e})") from None
        self.fingerprint: str = str(self.manifest.get("fingerprint", ""))
        version = self.manifest.get("content_version")
        if not isinstance(version, int) or self.config.fingerprint(version) != self.fingerprint:
            raise DatasetError(f"{path}: its config does not give its fingerprint {self.fingerprint} (edited by hand?); "
                               f"a dataset's settings cannot be changed after the build: rebuild it with the settings "
                               f"you want")
        self.shards: list[dict] = check_manifest(self.manifest, self.config, path)
        self.info = schema_info(self.config)

    @property
    def content_id(self) -> str:
        """A hash (16 hex digits) of the settings' fingerprint and of every shard: its sha256 and what the
        manifest says it is (split, partition, rows). It names what was trained on by its content, where
        the fingerprint names only the settings: moving a shard from eval to train in the manifest alone
        changes it."""
        return settings_hash({"fingerprint": self.fingerprint, "shards": sorted(
            (s["path"], s["sha256"], s["split"], s["n_normal"], s["n_ghost"], s["rows"]) for s in self.shards)})

    def scene_intervals(self) -> list[SceneIntervals]:
        """How often each of its inputs took a scene (:mod:`rlrn_data.intervals`): what ``train.row_weight =
        "time"`` weighs the rows by. A build's come from its config; a merge records its inputs'. A merge made
        before they were recorded is read through its inputs' manifests; where one is gone or changed since,
        IntervalsUnknown (a DatasetError) says so and asks for the merge again."""
        got = recorded(self.manifest, f"{self.root}/{MANIFEST}")
        if got is not None:
            return got
        if "merged_from" not in self.manifest:
            return [of_config(self.config, str(self.root))]
        out: list[SceneIntervals] = []
        for entry in self.manifest["merged_from"]:
            root = entry.get("root") if isinstance(entry, dict) else None
            try:
                if not isinstance(root, str):
                    raise DatasetError(f"merged_from names no root ({entry!r})")
                inp = open_dataset(root, verify=False)
            except DatasetError as e:
                raise IntervalsUnknown(f"{self.root}: this merge does not record its inputs' scene intervals (made "
                                       f"before they were recorded), and its input {root} cannot be read ({e}); "
                                       f"merge its inputs again with `rlrn-data merge`") from None
            if inp.fingerprint != entry.get("fingerprint"):
                raise IntervalsUnknown(f"{self.root}: this merge does not record its inputs' scene intervals, and "
                                       f"its input {root} has changed since (fingerprint {inp.fingerprint}, merged "
                                       f"{entry.get('fingerprint')}); merge its inputs again with `rlrn-data merge`")
            out += inp.scene_intervals()
        return out

    def select(self, split: str, n_normal=None, n_ghost=None) -> list[dict]:
        ks, gs = _as_set(n_normal), _as_set(n_ghost)
        return [s for s in self.shards if s["split"] == split and (ks is None or s["n_normal"] in ks)
                and (gs is None or s["n_ghost"] in gs)]

    def count(self, split: str, n_normal=None, n_ghost=None) -> int:
        return sum(s["rows"] for s in self.select(split, n_normal, n_ghost))

    def partitions(self, split: str) -> list[tuple[int, int]]:
        return sorted({(s["n_normal"], s["n_ghost"]) for s in self.shards if s["split"] == split})

    def columns(self, split: str, names: Sequence[str], n_normal=None, n_ghost=None) -> pa.Table:
        """Some columns of the selected rows as one Arrow table (no BEVs unless asked for), e.g. the
        ghosts' placements for an evaluation. Raises DatasetError if no rows or a column is unknown."""
        shards = self.select(split, n_normal, n_ghost)
        if not shards:
            raise DatasetError(f"{self.root}: no rows for split={split} n_normal={n_normal} n_ghost={n_ghost}")
        unknown = [n for n in names if n not in COLUMN_NAMES]
        if unknown:
            raise DatasetError(f"{self.root}: no column {unknown[0]!r}")
        return pa.concat_tables([self._read(s, list(names)) for s in shards])

    def _shard(self, shard: dict) -> pq.ParquetFile:
        """A listed shard, opened and checked against the manifest (size, sha256, rows; see ``verify``) and
        the schema: DatasetError naming it, what was expected and what was found, otherwise."""
        path = self.root / shard["path"]
        hint = f"run `rlrn-data validate {as_argument(self.root)}`"
        check_shard_file(self.root, shard, hint)
        try:
            data = path.read_bytes()  # one read serves the checks and the decoding
            if len(data) != shard["bytes"]:
                raise DatasetError(f"{path}: {len(data)} bytes, the manifest says {shard['bytes']} (truncated or "
                                   f"altered); {hint}")
            if self.verify:
                found = hashlib.sha256(data).hexdigest()
                if found != shard["sha256"]:
                    raise DatasetError(f"{path}: sha256 {found[:16]}..., the manifest says {shard['sha256'][:16]}... "
                                       f"(altered); {hint}")
            pf = pq.ParquetFile(pa.BufferReader(data))
        except FileNotFoundError:
            raise DatasetError(f"{path}: shard listed in the manifest is missing; {hint}") from None
        except (OSError, pa.ArrowInvalid) as e:
            raise DatasetError(f"{path}: cannot read shard ({str(e).splitlines()[0]}); {hint}") from None
        check_schema(pf.schema_arrow, str(path))
        if pf.metadata.num_rows != shard["rows"]:
            raise DatasetError(f"{path}: {pf.metadata.num_rows} rows, the manifest says {shard['rows']}; {hint}")
        try:
            keys = pf.read(columns=["split", "n_normal", "n_ghost"])
        except (OSError, pa.ArrowInvalid) as e:
            raise DatasetError(f"{path}: cannot decode shard ({str(e).splitlines()[0]}); {hint}") from None
        for name in ("split", "n_normal", "n_ghost"):
            found = set(keys.column(name).to_pylist())
            if found - {shard[name]}:
                raise DatasetError(f"{path}: rows of {name} = {sorted(found - {shard[name]})[0]!r}, the manifest says "
                                   f"{shard[name]!r}; {hint}")
        return pf

    def _read(self, shard: dict, columns: list[str]) -> pa.Table:
        """Columns of a checked shard; a decoding error (damaged pages) is a DatasetError."""
        pf = self._shard(shard)
        try:
            return pf.read(columns=columns, use_threads=True)
        except (OSError, pa.ArrowInvalid) as e:
            raise DatasetError(f"{self.root / shard['path']}: cannot decode shard ({str(e).splitlines()[0]}); "
                               f"run `rlrn-data validate {as_argument(self.root)}`") from None

    def load(self, split: str, n_normal=None, n_ghost=None, scenes: tuple[float, float] | None = None) -> SampleSet:
        """Read the selected rows into a :class:`SampleSet` (raises DatasetError if none)."""
        shards = self.select(split, n_normal, n_ghost)
        if not shards or sum(s["rows"] for s in shards) == 0:
            have = ", ".join(f"{sp}/n_normal={k}/n_ghost={g}" for sp in ("train", "eval")
                             for k, g in self.partitions(sp)) or "nothing"
            raise DatasetError(f"{self.root}: no rows for split={split} n_normal={n_normal} n_ghost={n_ghost} "
                               f"(has: {have})")
        tables = [(s, self._read(s, READ_COLUMNS)) for s in shards]
        sample_set = _to_sample_set(tables, self.info, self.root)
        if scenes is not None:
            sample_set = sample_set.in_scenes(*scenes)
            if len(sample_set) == 0:
                raise DatasetError(f"{self.root}: no rows of split={split} fall in scene range "
                                   f"[{scenes[0]}, {scenes[1]})")
        return sample_set


def _to_sample_set(tables: list[tuple[dict, pa.Table]], info: SchemaInfo, root: Location) -> SampleSet:
    p = info.route_points
    tables = [(s, t) for s, t in tables if t.num_rows]
    total = sum(t.num_rows for _, t in tables)
    n_max = max(1 + s["n_normal"] + s["n_ghost"] for s, _ in tables)
    light = {
        "agent_mask": np.zeros((total, n_max), bool),
        "agent_is_ghost": np.zeros((total, n_max), bool),
        "route": np.empty((total, p, 2), np.float32),
        "route_command": np.empty(total, np.int64),
        "action": np.empty((total, 3), np.float32),
        "action_if_ghosts_real": np.empty((total, 3), np.float32),
        "hazard_agent": np.empty(total, np.int64),
        "expert_mode": np.empty(total, np.int64),
        "n_normal": np.empty(total, np.int64),
        "n_ghost": np.empty(total, np.int64),
        "seed": np.empty(total, np.int64),
        "sample_id": np.empty(total, object),
        "scene_id": np.empty(total, object),
    }
    heavy, parts, locals_ = [], [], []
    i = 0
    for g, (s, t) in enumerate(tables):
        n = t.num_rows
        try:
            heavy.append(_fill(light, slice(i, i + n), s, t, info))
        except (ValueError, KeyError, pa.ArrowException, DatasetError) as e:
            raise DatasetError(f"{root / s['path']}: its content does not fit its partition n_normal="
                               f"{s['n_normal']} n_ghost={s['n_ghost']} ({' '.join(str(e).split())[:160]}); "
                               f"run `rlrn-data validate`") from None
        parts.append(np.full(n, g, np.int32))
        locals_.append(np.arange(n, dtype=np.int64))
        i += n
    return SampleSet(light, heavy, np.concatenate(parts), np.concatenate(locals_), n_max, [t for _, t in tables])


def _fill(light: dict[str, np.ndarray], sl: slice, s: dict, t: pa.Table, info: SchemaInfo) -> dict[str, np.ndarray]:
    """Write one shard's light columns into rows ``sl`` of ``light``; return its heavy columns as views."""
    h, p, H, W = info.history_len, info.route_points, info.bev_height, info.bev_width
    n, N = t.num_rows, 1 + s["n_normal"] + s["n_ghost"]
    col = {name: t.column(name).combine_chunks() for name in t.column_names}
    heavy = {
        "agent_hist": flat_values(col["agent_hist"]).to_numpy().reshape(n, N, h, 5),
        "bev": binary_block(col["bev"], N * H * W * 3).reshape(n, N, H, W, 3),
    }
    light["agent_mask"][sl, :N] = True
    light["agent_is_ghost"][sl, :N] = flat_values(col["agent_is_ghost"]).to_numpy(zero_copy_only=False).reshape(n, N)
    light["route"][sl] = flat_values(col["route"]).to_numpy().reshape(n, p, 2)
    light["route_command"][sl] = col["route_command"].to_numpy()
    light["action"][sl] = np.stack([col[c].to_numpy() for c in ("steer", "throttle", "brake")], 1)
    light["action_if_ghosts_real"][sl] = flat_values(col["action_if_ghosts_real"]).to_numpy().reshape(n, 3)
    light["hazard_agent"][sl] = col["hazard_agent"].to_numpy()
    light["expert_mode"][sl] = col["expert_mode"].to_numpy()
    light["n_normal"][sl] = col["n_normal"].to_numpy()
    light["n_ghost"][sl] = col["n_ghost"].to_numpy()
    light["seed"][sl] = col["seed"].to_numpy()
    light["sample_id"][sl] = col["sample_id"].to_pylist()
    light["scene_id"][sl] = col["scene_id"].to_pylist()
    return heavy


def dataset_above(path: str | Path) -> Path | None:
    """The dataset folder (one holding an rlrn manifest) that ``path`` is or lies inside, or None:
    what writers of other outputs (predictions, reports) must stay out of."""
    if isinstance(path, ObjectPath) or is_uri(str(path)) and not str(path).lower().startswith("file://"):
        return None  # a location on an object store holds no local output
    p = Path(location(str(path))).resolve()
    for folder in [p, *p.parents]:
        manifest = folder / MANIFEST
        try:
            if manifest.is_file() and b'"rlrn-dataset"' in manifest.read_bytes()[:4096]:
                return folder
        except OSError:
            continue
    return None


def check_out_not_inside_a_dataset(out: Location, what: str = "OUT") -> None:
    """A new dataset (build, merge) is never written inside another one (``t1/data/x``): that dataset's
    readers and ``validate`` would break on it. OUT itself may be a dataset (a rebuild, a resume)."""
    if not isinstance(out, Path):
        return
    above = dataset_above(out.resolve().parent)
    if above is not None:
        raise DatasetError(f"{what} {out} lies inside the dataset folder {above}; write the new dataset "
                           f"outside it (a dataset holds only what rlrn-data build wrote)")


def open_dataset(root: str | Path, verify: bool = True) -> Dataset:
    """Open a finished dataset folder or ``pyarrow.fs`` URI (``s3://bucket/prefix``; raises DatasetError with a one-line message); ``verify``: check
    every shard against the manifest before using it (see :class:`Dataset`)."""
    return Dataset(location(root), verify)


# -- where the agents of a sample sit ---------------------------------------------------------------------
# One definition of "close ahead" for the dataset's figure (rlrn_data.interaction), stage 3's record and
# the report's ghost detection (rlrn_model), which read the dataset only through this module.

CLOSE_AHEAD = 15.0  # [m] centre distance ahead within which an agent in the ego's lane is "close ahead"
LANE_HALF = 1.5  # [m] ... and sideways
SLOW_CLOSING = 4.0  # [m/s] ... closing on more slowly than this: "slow"
AT_SPEED = 10.0  # [m/s] ego speed from which a car close ahead is "at speed" (36 km/h: off congestion)


def agent_states_now(table: pa.Table) -> Iterator[tuple[np.ndarray, pa.Table, np.ndarray]]:
    """Per n_agents of ``table``'s rows (it needs ``agent_hist``): their row numbers (rows,), those rows, and
    each agent's state at t (the newest of its history) in the ego frame (rows, N, 5)."""
    agents = pc.list_value_length(table.column("agent_hist")).to_numpy()
    for n_agents in np.unique(agents):
        rows = np.flatnonzero(agents == n_agents)
        t = table.take(pa.array(rows))
        flat = t.column("agent_hist").combine_chunks()
        for _ in range(3):
            flat = pc.list_flatten(flat)
        hist = flat.to_numpy().reshape(t.num_rows, int(n_agents), -1, 5)
        yield rows, t, hist[:, :, -1].astype(np.float64)


def close_ahead_masks(now: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Which agents are close ahead (centre at most :data:`CLOSE_AHEAD` ahead of the ego, within
    :data:`LANE_HALF` sideways; never the ego, agent 0) and which of all are closed on slowly (ego speed
    less theirs below :data:`SLOW_CLOSING`). Shapes: now (rows, N, 5), states at t in the ego frame ->
    two (rows, N) bool."""
    near = (np.abs(now[..., 0]) <= LANE_HALF) & (now[..., 1] > 0) & (now[..., 1] <= CLOSE_AHEAD)
    near[:, 0] = False
    return near, (now[:, :1, 3] - now[..., 3]) < SLOW_CLOSING


def close_ahead_flags(table: pa.Table) -> list[list[bool]]:
    """Per row of ``table`` (it needs ``agent_hist``), per agent: close ahead (:func:`close_ahead_masks`), for
    the report's ghost detection where telling a ghost from a real car matters most."""
    out: list[list[bool]] = [[] for _ in range(table.num_rows)]
    for rows, _, now in agent_states_now(table):
        near, _ = close_ahead_masks(now)
        for i, flags in zip(rows.tolist(), near.tolist()):
            out[i] = flags
    return out
