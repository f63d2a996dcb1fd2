"""The dataset card ``OUT/README.md``: how the data was made and how to read it."""

from __future__ import annotations

from pathlib import Path

from .config import DatasetConfig
from .schema import SCHEMA_VERSION, columns
from .writer import write_text_atomic


def render_card(cfg: DatasetConfig, records: list[dict], extra: dict) -> str:
    s, g, lab, r = cfg.sampling, cfg.ghosts, cfg.labels, cfg.raster
    rows: dict[tuple[str, int, int], int] = {}
    for rec in records:
        for sh in rec["shards"]:
            key = (sh["split"], sh["n_normal"], sh["n_ghost"])
            rows[key] = rows.get(key, 0) + sh["rows"]
    coll = sum(rec["stats"]["collisions"] for rec in records)
    tele = sum(rec["stats"]["teleports"] for rec in records)
    lines = [
        f"# rlrn dataset `{cfg.name}` (fingerprint `{cfg.fingerprint()}`, schema version {SCHEMA_VERSION})",
        "",
        "Samples for learning end-to-end driving that is robust to *ghosts* (false-positive detections),",
        "after *Conquering Ghosts: Relation Learning for Information Reliability Representation and End-to-End",
        "Robust Navigation* (RLRN), with SUMO in place of CARLA. Made by `rlrn-data build`; the exact",
        "settings are in `manifest.json` (`config`), with versions, seeds, incidents and every shard's sha256.",
        "",
        "## How it was made",
        f"- Scenario `{extra['scenario']['name']}` (`{Path(extra['scenario']['sumocfg']).name}`), SUMO step "
        f"{cfg.sim.step_length} s, warm-up {cfg.sim.warmup:g} s, libsumo {extra['versions'].get('libsumo')}.",
        f"- Egos: vehicles of vType {list(cfg.sim.ego_vtypes)}; a scene every {s.sample_interval:g} s per ego.",
        f"- Neighbours: the N_v nearest real vehicles within R = {s.obs_range:g} m with a full history;",
        f"  h = {s.history_len} states every {s.history_interval:g} s (oldest first), ego frame at t: x lateral",
        "  (+right), y longitudinal (+ahead), vx, vy the ground velocity in that frame, theta relative heading",
        "  (+counter-clockwise). Egos or neighbours in a collision or teleport are not used.",
        f"- Route: {s.route_points} waypoints every {s.route_spacing:g} m along the ego's best lanes;",
        "  `route_command` 0 keep lane, 1 change left, 2 change right.",
        f"- Collisions seen: {coll}; teleports: {tele} (SUMO `--collision.action warn`).",
        "",
        "## Labels",
        f"- The action at t is the ego's motion over the next SUMO step (t to t + {cfg.sim.step_length} s): its",
        "  yaw rate and the acceleration SUMO applied; `ego_speed` is the over-ground speed at t.",
        f"- steer = -atan(yaw_rate * L / v) / delta_max (kinematic bicycle, L = {lab.wheelbase} m, delta_max = "
        f"{lab.max_steer_angle:g} deg), in [-1, 1], **positive turns right** (CARLA's sign); 0 below "
        f"{lab.min_steer_speed:g} m/s.",
        f"- F = m a + 0.5 rho cdA v^2 + c_rr m g (m = {lab.mass:g} kg, cdA = {lab.drag_area} m^2, c_rr = "
        f"{lab.rolling_resistance}); throttle = F / (m * {lab.max_drive_accel}) if F >= 0, brake = -F / "
        f"(m * {lab.max_brake_decel}) otherwise, both clipped to [0, 1].",
        "- `ego_speed`, `ego_accel` and `ego_yaw_rate` are kept so the labels can be re-derived.",
        "",
        "## Ghosts",
        f"- Up to {g.max_ghosts} per scene; speed ~ N(local mean, {g.speed_sigma} m/s), heading ~ N(local circular "
        f"mean, {g.heading_sigma} deg), averages over real vehicles within {g.context_range:g} m of the ego.",
        f"- Placements {dict(g.placements)}: uniform = annulus {g.min_distance:g}..R m; lane = on lane centre lines "
        "heading along the lane; ahead = on the ego's path within its braking distance.",
        f"- Kinds {dict(g.kinds)}: phantom = own constant-acceleration (sigma {g.accel_sigma} m/s^2) and "
        f"constant-yaw-rate (sigma {g.yaw_rate_sigma} rad/s) history, blind to road and traffic; displaced = a "
        "real neighbour's history moved to a wrong position.",
        "- Ghosts are shuffled among the neighbours (`agent_is_ghost` marks them). The N_g variants of one scene",
        "  share `scene_id`, the normal neighbours and the label; variant g+1 adds one ghost to variant g.",
        "",
        "## BEV",
        f"- `bev`: N images of {r.size}x{r.size} RGB uint8 at {r.meters_per_pixel} m/px, ego at the centre heading",
        "  up; drivable area (70,70,70), lane markings (200,200,200), route (0,200,0), vehicles (0,128,255) —",
        "  real and ghost alike —, ego (255,255,0); image i draws agent i's trajectory in red (255,0,0).",
        "  Stored as raw C-order bytes of shape [N, H, W, 3] (`n_agents` = N) in a zstd-compressed binary column.",
        "",
        "## Rows",
        "| split | n_normal | n_ghost | rows |",
        "|---|---|---|---|",
        *[f"| {k[0]} | {k[1]} | {k[2]} | {v} |" for k, v in sorted(rows.items())],
        "",
        "Train and eval come from disjoint SUMO seeds: " + "; ".join(
            f"{sp.name} {list(sp.seeds)}" for sp in cfg.splits) + ".",
        "",
        "## Columns",
        "| column | type | unit | shape | description |",
        "|---|---|---|---|---|",
        *[f"| `{c.name}` | {c.type} | {c.unit} | {c.shape} | {c.description} |"
          for c in columns(s.history_len, s.route_points, cfg.expert.path_points, cfg.expert.pid_window)],
        "",
        "## Loading",
        "pyarrow:",
        "```python",
        "import numpy as np, pyarrow.dataset as ds",
        "d = ds.dataset('OUT', format='parquet', partitioning='hive',",
        "               ignore_prefixes=['.', '_', 'manifest.json', 'README.md'])  # skip the non-shard files",
        "t = d.to_table(filter=(ds.field('split') == 'train') & (ds.field('n_ghost') == 1))",
        "row = t.slice(0, 1).to_pylist()[0]",
        f"bev = np.frombuffer(row['bev'], np.uint8).reshape(row['n_agents'], {r.size}, {r.size}, 3)",
        "```",
        "DuckDB:",
        "```sql",
        "SELECT split, n_normal, n_ghost, count(*), avg(throttle), avg(brake)",
        "FROM read_parquet('OUT/**/*.parquet', hive_partitioning = true) GROUP BY ALL;",
        "```",
        "polars:",
        "```python",
        "import polars as pl",
        "df = pl.scan_parquet('OUT/**/*.parquet', hive_partitioning=True).filter(pl.col('n_ghost') == 2).collect()",
        "```",
        "Hugging Face `datasets`:",
        "```python",
        "from datasets import load_dataset",
        "ds = load_dataset('parquet', data_files={'train': 'OUT/split=train/**/*.parquet',",
        "                                          'eval': 'OUT/split=eval/**/*.parquet'})",
        "```",
        "The trainer's reader: `rlrn_data.reader.open_dataset('OUT').load('train', n_normal=3).batches(256)`.",
        "",
    ]
    return "\n".join(lines)


def write_card(out: Path, cfg: DatasetConfig, records: list[dict], extra: dict) -> None:
    write_text_atomic(out / "README.md", render_card(cfg, records, extra))
