"""The Arrow schema of a shard: one row per sample. The single source of truth for columns.

Field metadata carries ``unit``, ``shape`` (``N`` = ``n_agents`` = 1 + n_normal + n_ghost, agent 0
is the ego) and a one-line ``description``; the schema metadata carries ``rlrn.schema_version`` and
the fixed sizes (``rlrn.history_len``, ``rlrn.route_points``, ``rlrn.bev_height``,
``rlrn.bev_width``). Readers call :func:`check_schema`, which names the first column that does
not match.

``n_normal`` and ``n_ghost`` are int32 (and ``split`` a string) because that is what hive
partition discovery infers from the folder names in pyarrow, DuckDB and polars alike; the values in
the file and in the path agree.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import pyarrow as pa

from .errors import DatasetError

SCHEMA_VERSION = 4  # bump when changing the schema or the layout (2: the expert's columns; 3: shards under data/;
#                    4: expert_state replaces pid_errors, hazard_cause and emergency_margin)
READABLE_SCHEMA_VERSIONS = (4,)  # the reader opens these; 2 and 3 were made by the CARLA-rule expert (rebuild)

# Layout (version 3): OUT/README.md (the card, with Hugging Face YAML front matter), OUT/manifest.json, and the
# shards under OUT/data/<split>/n_normal<k>_n_ghost<g>/<job>-<chunk>.parquet. The folder names hold no
# ``key=value``: no reader infers partition columns from them, so `split`, `n_normal` and `n_ghost` come from
# the files alone, with one type (string, int32, int32), and `pd.read_parquet(OUT/data)` works as it is.
DATA_DIR = "data"
SHARD_GLOB = f"{DATA_DIR}/*/*/*.parquet"  # every shard of a version-3 dataset, relative to OUT
TMP_GLOB = f"{DATA_DIR}/*/*/.*.tmp"  # temporaries of writers that were killed


def partition_dir(split: str, n_normal: int, n_ghost: int) -> str:
    """The folder of one partition's shards, relative to OUT."""
    return f"{DATA_DIR}/{split}/n_normal{n_normal}_n_ghost{n_ghost}"

STATE_FIELDS = ("x", "y", "vx", "vy", "theta")  # o_i^t, ego frame at t (see rlrn_data.config)
ROUTE_COMMANDS = ("keep_lane", "change_left", "change_right")
EXPERT_MODES = ("cruise", "follow", "match", "slow", "emergency")  # rlrn_data.agents.expert.MODES
HAZARD_CAUSES = ("none", "following", "closing", "leader_braking", "cut_in")  # rlrn_data.agents.tracking
BEV_CHANNELS = 3


OLD_SCHEMAS = {v: "it was made by the CARLA-rule expert of rlrn 0.x (labels that chatter at the emergency line); "
                  "rebuild it with `rlrn-data build` (same --preset/--config) to compare against the IDM expert"
               for v in ("2", "3")}


@dataclass(frozen=True)
class Column:
    name: str
    type: pa.DataType
    unit: str
    shape: str
    description: str


def columns(history_len: int, route_points: int, path_points: int = 30, state_size: int = 3) -> list[Column]:
    """The columns of a shard, in order."""
    f32 = pa.float32()
    state = pa.list_(f32, len(STATE_FIELDS))
    modes = ", ".join(f"{i} {m}" for i, m in enumerate(EXPERT_MODES))
    causes = ", ".join(f"{i} {m}" for i, m in enumerate(HAZARD_CAUSES))
    return [
        Column("sample_id", pa.string(), "", "[]", "unique id: <scene_id>/v<n_normal>g<n_ghost>"),
        Column("scene_id", pa.string(), "", "[]",
               "<split>-s<seed>-t<step>-<ego_id>; the N_g variants of a scene share it and their normal agents"),
        Column("split", pa.string(), "", "[]", "train | eval (also the hive partition)"),
        Column("seed", pa.int64(), "", "[]", "SUMO --seed and numpy seed of the job that made the row"),
        Column("step", pa.int64(), "steps", "[]", "SUMO step index of the sample time t"),
        Column("sim_time", pa.float64(), "s", "[]", "SUMO time t of the sample"),
        Column("ego_id", pa.string(), "", "[]", "SUMO id of the ego vehicle"),
        Column("n_normal", pa.int32(), "vehicles", "[]", "N_v, real neighbours (also a hive partition)"),
        Column("n_ghost", pa.int32(), "vehicles", "[]", "N_g, injected ghosts (also a hive partition)"),
        Column("n_agents", pa.int32(), "vehicles", "[]", "N = 1 + n_normal + n_ghost"),
        Column("agent_ids", pa.list_(pa.string()), "", "[N]", "SUMO ids; ghosts are 'ghost<k>'; ego first"),
        Column("agent_hist", pa.list_(pa.list_(state, history_len)), "m, m, m/s, m/s, rad",
               f"[N, {history_len}, {len(STATE_FIELDS)}]",
               "b_i: states (x lateral right, y ahead, vx, vy, theta) oldest first, in the ego frame at t"),
        Column("agent_is_ghost", pa.list_(pa.bool_()), "", "[N]", "true for injected ghosts; ego is false"),
        Column("agent_ghost_kind", pa.list_(pa.string()), "", "[N]", "'' for real, else phantom | displaced"),
        Column("agent_ghost_placement", pa.list_(pa.string()), "", "[N]",
               "'' for real, else uniform | lane | ahead"),
        Column("agent_size", pa.list_(pa.list_(f32, 2)), "m", "[N, 2]", "footprint length, width"),
        Column("route", pa.list_(pa.list_(f32, 2), route_points), "m", f"[{route_points}, 2]",
               "N: waypoints (x, y) of the ego's planned path ahead, ego frame"),
        Column("route_command", pa.int8(), "", "[]",
               "0 keep_lane, 1 change_left, 2 change_right (from the ego's best lanes)"),
        Column("ego_lane_id", pa.string(), "", "[]", "SUMO lane the ego is on at t"),
        Column("steer", f32, "-", "[]", "steer in [-1, 1] of the realised yaw rate, positive turns right (CARLA)"),
        Column("throttle", f32, "-", "[]", "the expert's throttle command at t, in [0, 1]"),
        Column("brake", f32, "-", "[]", "the expert's brake command at t, in [0, 1] (never with throttle)"),
        Column("ego_speed", f32, "m/s", "[]", "ego speed over ground at t"),
        Column("ego_accel", f32, "m/s^2", "[]", "ego longitudinal acceleration from t to t + dt (the action's)"),
        Column("ego_yaw_rate", f32, "rad/s", "[]",
               "ego yaw rate from t to t + dt (the action's), positive counter-clockwise"),
        Column("speed_limit", f32, "m/s", "[]", "the expert's speed limit ahead (lowest lane limit in its look-ahead)"),
        Column("expert_path", pa.list_(pa.list_(f32, 2), path_points), "m", f"[{path_points}, 2]",
               "the expert's planned path, ego frame; route is its first route_points waypoints"),
        Column("expert_state", pa.list_(f32, state_size), "", f"[{state_size}]",
               "the expert's controller state before t (idm: last commanded acceleration [m/s^2], the speed "
               "it planned [m/s], emergency flag; carla-normal: the PID's last speed errors [m/s], newest last)"),
        Column("expert_state_count", pa.int8(), "", "[]",
               "how much of expert_state is valid (idm: 0 fresh, 1; carla-normal: the last that many errors)"),
        Column("expert_mode", pa.int8(), "", "[]", f"what the expert did at t: {modes}"),
        Column("hazard_agent", pa.int8(), "", "[]",
               "index in this sample's agent order of the real vehicle the expert reacted to; -1 if none "
               "or not among the agents"),
        Column("hazard_gap", f32, "m", "[]", "bumper gap along the path to that vehicle; NaN if none"),
        Column("hazard_cause", pa.int8(), "", "[]", f"why that vehicle is a hazard: {causes}"),
        Column("emergency_margin", f32, "m", "[]",
               "hazard_gap minus the gap below which the expert is in an emergency (its own rule); NaN if none"),
        Column("action_if_ghosts_real", pa.list_(f32, 3), "-", "[3]",
               "steer, throttle, brake of the expert re-evaluated at t with this sample's ghosts treated as "
               "real (same state, same path); equals the label when n_ghost = 0"),
        Column("mode_if_ghosts_real", pa.int8(), "", "[]", "expert_mode of that re-evaluation"),
        Column("ghost_hazard", pa.bool_(), "", "[]", "the re-evaluated (fooled) expert's hazard is a ghost"),
        Column("bev", pa.binary(), "uint8 RGB", "[N, H, W, 3]",
               "c_i: raw C-order uint8 bytes of N ego-centred BEV images, agent i's trajectory in red"),
    ]


def build_schema(history_len: int, route_points: int, bev_height: int, bev_width: int, path_points: int,
                 state_size: int) -> pa.Schema:
    """The Arrow schema with units/shapes in field metadata and sizes in schema metadata."""
    fields = []
    for c in columns(history_len, route_points, path_points, state_size):
        shape = c.shape.replace("H", str(bev_height)).replace("W", str(bev_width))
        md = {"unit": c.unit, "shape": shape, "description": c.description}
        fields.append(pa.field(c.name, c.type, nullable=False, metadata=md))
    meta = {
        "rlrn.schema_version": str(SCHEMA_VERSION),
        "rlrn.history_len": str(history_len),
        "rlrn.route_points": str(route_points),
        "rlrn.bev_height": str(bev_height),
        "rlrn.bev_width": str(bev_width),
        "rlrn.path_points": str(path_points),
        "rlrn.state_size": str(state_size),
        "rlrn.expert_modes": json.dumps(list(EXPERT_MODES)),
        "rlrn.hazard_causes": json.dumps(list(HAZARD_CAUSES)),
        "rlrn.bev_channels": str(BEV_CHANNELS),
        "rlrn.state_fields": json.dumps(list(STATE_FIELDS)),
        "rlrn.route_commands": json.dumps(list(ROUTE_COMMANDS)),
    }
    return pa.schema(fields, metadata=meta)


@dataclass(frozen=True)
class SchemaInfo:
    """The fixed sizes read back from a shard's schema metadata."""

    history_len: int
    route_points: int
    bev_height: int
    bev_width: int
    path_points: int = 30
    state_size: int = 3


COLUMN_NAMES = tuple(c.name for c in columns(2, 1))  # in order; the names do not depend on the sizes


def schema_info(cfg) -> SchemaInfo:
    """The sizes a :class:`~rlrn_data.config.DatasetConfig` gives its shards."""
    s = cfg.sampling
    return SchemaInfo(s.history_len, s.route_points, cfg.raster.size, cfg.raster.size, cfg.expert.path_points,
                      cfg.expert.state_size)


def schema_of(info: SchemaInfo) -> pa.Schema:
    """The Arrow schema of shards of these sizes."""
    return build_schema(info.history_len, info.route_points, info.bev_height, info.bev_width, info.path_points,
                        info.state_size)


def check_schema(schema: pa.Schema, where: str) -> SchemaInfo:
    """Raise DatasetError naming ``where`` and the first mismatch; return the sizes."""
    md = schema.metadata or {}
    version = md.get(b"rlrn.schema_version")
    if version is None:
        raise DatasetError(f"{where}: not an rlrn shard (no rlrn.schema_version in the schema metadata)")
    if version.decode() not in {str(v) for v in READABLE_SCHEMA_VERSIONS}:
        raise DatasetError(f"{where}: schema version {version.decode()} but this rlrn reads version "
                           f"{', '.join(map(str, READABLE_SCHEMA_VERSIONS))}: "
                           f"{OLD_SCHEMAS.get(version.decode(), 'regenerate the dataset or use a matching rlrn release')}")
    try:
        info = SchemaInfo(*(int(md[k]) for k in (b"rlrn.history_len", b"rlrn.route_points", b"rlrn.bev_height",
                                                 b"rlrn.bev_width", b"rlrn.path_points", b"rlrn.state_size")))
    except (KeyError, ValueError):
        raise DatasetError(f"{where}: schema metadata lacks the rlrn sizes (history_len, route_points, bev, "
                           f"path_points, state_size)") from None
    expected = schema_of(info)
    for f in expected:
        idx = schema.get_field_index(f.name)
        if idx < 0:
            raise DatasetError(f"{where}: column {f.name!r} is missing")
        if not schema.field(idx).type.equals(f.type):
            raise DatasetError(f"{where}: column {f.name!r} has type {schema.field(idx).type}, expected {f.type}")
        if schema.field(idx).nullable != f.nullable:  # shards of one dataset must concatenate (info, readers)
            raise DatasetError(f"{where}: column {f.name!r} is nullable, expected not null (written by another "
                               f"tool?); every rlrn column is required")
    return info
