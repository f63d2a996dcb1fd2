"""The dataset card ``OUT/README.md``: how the data was made and how to read it.

It opens with Hugging Face Hub YAML front matter (``configs``/``data_files`` naming the splits ``train``
and ``eval``, licence, task, tags, size), so that ``datasets.load_dataset(OUT)`` and the Hub read the
folder as it is; it ends with the paper's citation and the data's licence.

Licence of the data: :data:`DATA_LICENSE`. The rows are simulation output of SUMO (EPL-2.0 covers SUMO,
the program) run on this project's scenario (MIT, as the code); we release generated data under
CC BY 4.0, the usual choice for research datasets, and a team that builds its own may relabel it.
"""

from __future__ import annotations

import hashlib
import json

from pathlib import Path

from .collector import EPISODE_SEED_STRIDE
from .config import DatasetConfig
from .interaction import format_figures

from .schema import DATA_DIR, SCHEMA_VERSION, columns
from .storage import write_atomic
from .writer import unrealised_share

DATA_LICENSE = "cc-by-4.0"
CITATION = """@misc{jin2022conquering,
  title         = {Conquering Ghosts: Relation Learning for Information Reliability Representation and
                   End-to-End Robust Navigation},
  author        = {Jin, Kefan and Han, Xingyao and Zhao, Jiangyuan and Wang, Hongye},
  year          = {2022},
  eprint        = {2203.09952},
  archivePrefix = {arXiv},
  primaryClass  = {cs.RO},
  url           = {https://arxiv.org/abs/2203.09952}
}"""


def size_category(rows: int) -> str:
    """The Hub's ``size_categories`` bucket of a row count."""
    for bound, name in ((1_000, "n<1K"), (10_000, "1K<n<10K"), (100_000, "10K<n<100K"), (1_000_000, "100K<n<1M"),
                        (10_000_000, "1M<n<10M")):
        if rows < bound:
            return name
    return "10M<n<100M"


def front_matter(cfg: DatasetConfig, total_rows: int) -> list[str]:
    """The Hub's YAML header: one config whose splits are the dataset's, read from data/<split>/. The one
    free text, the name, is written as a JSON string, which is a YAML double-quoted scalar (``"`` and ``\\``
    escaped); DatasetConfig refuses a name with a newline or another control character."""
    title = json.dumps(f"rlrn ghost-vehicle driving dataset ({cfg.name})", ensure_ascii=False)  # no \ud83d pairs
    lines = ["---", f"pretty_name: {title}", f"license: {DATA_LICENSE}",
             "task_categories:", "- robotics", "tags:", "- autonomous-driving", "- imitation-learning",
             "- end-to-end-driving", "- false-positive-detection", "- ghost-vehicles", "- sumo", "- bird-eye-view",
             "size_categories:", f"- {size_category(total_rows)}", "configs:", "- config_name: default",
             "  data_files:"]
    for sp in cfg.splits:
        lines += [f"  - split: {sp.name}", f"    path: {DATA_DIR}/{sp.name}/*/*.parquet"]
    return lines + ["---", ""]


def render_card(cfg: DatasetConfig, records: list[dict], extra: dict) -> str:
    """The dataset card (``OUT/README.md``): the Hub's YAML header, how the data was made, its labels,
    figures, ghosts, BEV, rows, columns, how to load it, licence and citation."""
    rows: dict[tuple[str, int, int], int] = {}
    for rec in records:
        for sh in rec["shards"]:
            key = (sh["split"], sh["n_normal"], sh["n_ghost"])
            rows[key] = rows.get(key, 0) + sh["rows"]
    jobs = [rec["stats"] for rec in records]
    lines = [*front_matter(cfg, sum(rows.values())), *_intro_lines(cfg, jobs), *_made_lines(cfg, jobs, extra),
             *_expert_lines(cfg), "", *_event_lines(cfg), "", *_label_lines(cfg),
             *_figure_section(extra), *_ghost_lines(cfg), *_bev_lines(cfg), *_row_lines(cfg, rows),
             *_column_lines(cfg), *_loading_lines(cfg), *_licence_lines()]
    return "\n".join(lines)


def _intro_lines(cfg: DatasetConfig, jobs: list[dict]) -> list[str]:
    """The title, what the data is for, and any warning about its incidents."""
    coll, tele = sum(j["collisions"] for j in jobs), sum(j["teleports"] for j in jobs)
    ego_coll, ego_tele = sum(j["ego_collisions"] for j in jobs), sum(j["ego_teleports"] for j in jobs)
    unrealised = unrealised_share(jobs)
    return [
        f"# rlrn dataset `{cfg.name}` (fingerprint `{cfg.fingerprint()}`, schema version {SCHEMA_VERSION})",
        "",
        "Samples for learning end-to-end driving that is robust to *ghosts* (false-positive detections),",
        "after *Conquering Ghosts: Relation Learning for Information Reliability Representation and End-to-End",
        "Robust Navigation* (RLRN), with SUMO in place of CARLA. Made by `rlrn-data build`; the exact",
        "settings are in `manifest.json` (`config`), with versions, seeds, incidents and every shard's sha256.",
        "",
        *_warnings(coll, tele, ego_coll, ego_tele, unrealised),
    ]


def _rollout_lines(cfg: DatasetConfig, jobs: list[dict]) -> list[str]:
    """For a dataset of DAgger's rollouts, who drove (the states are the mixture's, the labels the expert's)
    and how many SUMO runs its jobs took."""
    ro = cfg.rollout
    if not ro.run:
        return []
    return [f"- **DAgger round {ro.round}**: from the end of the warm-up on, each ego was driven for each "
            f"{ro.segment:g} s segment by the expert with probability beta = {ro.beta:g}, else by the policy of the run "
            f"`{ro.run}` (checkpoint sha256 `{ro.checkpoint[:16]}…`, on "
            + (f"rows of {ro.neighbours} real neighbours and the ego's ghost tracks in view" if ro.ghosts == "tracks"
               else f"clean rows of {ro.neighbours} real neighbours")
            + "); every row's label is still the expert's decision in that state (Ross et al., 2011)."
            + (f" **Ghost tracks** (`rollout.ghosts = tracks`): every ego met persistent ghosts as the closed loop's "
               f"({ro.ghost_rate:g} births per s, median life {ro.ghost_life:g} s, at most {ro.ghost_max_alive} at "
               f"once; {_born(jobs)} born), the policy drove with them in view, and a row with N_g ghosts holds up "
               "to N_g of the tracks its ego had in view, oldest first, the rest drawn as the dataset draws them "
               "(no column tells them apart): the ghost states the policy drives into, on-policy."
               if ro.ghosts == "tracks" else "")
            + (f" A regular scene every {ro.sample_interval:g} s per ego (the rollouts' own interval; "
               f"`sampling.sample_interval` is {cfg.sampling.sample_interval:g} s), so its rows cover "
               + ("more" if ro.sample_interval > cfg.sampling.sample_interval else "less")
               + " of the policy's driving." if ro.sample_interval else "")
            + _critical_line(cfg),
            _episodes_line(jobs)]


def _critical_line(cfg: DatasetConfig) -> str:
    """The rollouts' own interval of critical scenes against the dataset's ('' where they have none)."""
    ro, s = cfg.rollout, cfg.sampling
    if not ro.critical_interval:
        return ""
    own = s.critical_interval
    if not own:
        than = ("the dataset takes no critical scenes (`sampling.critical_every` is 0), so its rows hold more of "
                "the brake states")
    elif ro.critical_interval == own:
        than = f"the same as the dataset's {own:g} s"
    else:
        than = (f"the dataset's is {own:g} s, so its rows hold "
                + ("fewer" if ro.critical_interval > own else "more") + " of the brake states")
    return (f" A critical scene every {ro.critical_interval:g} s per ego while its expert brakes hard (the rollouts' "
            f"own interval; {than}).")


def _born(jobs: list[dict]) -> str:
    n = sum(int((j.get("rollout") or {}).get("ghosts_born", 0)) for j in jobs)
    return f"{n:,}"


def _merged_rollout_lines(extra: dict) -> list[str]:
    """For a merge, which of its inputs are DAgger rounds, and the intervals of their regular and critical
    scenes where they are the rollouts' own (the merged config's ``sampling`` is the expert's datasets')."""
    merged = extra.get("merged_from") or []
    rounds = [m for m in merged if isinstance(m, dict) and isinstance(m.get("rollout"), dict)]
    if not rounds:
        return []
    return [f"- **DAgger rounds** in {len(rounds)} of the {len(merged)} merged inputs (the policy's and the expert's "
            "states, the expert's labels): " + "; ".join(
                f"`{m.get('root')}` (round {m['rollout'].get('round')}, beta {m['rollout'].get('beta')}"
                + (f", a regular scene every {m['rollout']['sample_interval']:g} s per ego"
                   if isinstance(m["rollout"].get("sample_interval"), (int, float)) else "")
                + (f", a critical scene every {m['rollout']['critical_interval']:g} s"
                   if isinstance(m["rollout"].get("critical_interval"), (int, float)) else "")
                + (", ghost tracks" if m["rollout"].get("ghosts") == "tracks" else "") + ")"
                for m in rounds) + "; see their cards."]


def _episodes_line(jobs: list[dict]) -> str:
    """How many SUMO runs the jobs of a rollout or a perturbed build took, and why more than one."""
    episodes = sum(int(j.get("episodes", 1)) for j in jobs)
    return (f"  The {len(jobs)} job(s) took {episodes} episode(s): a job starts a new SUMO run (seed + e x "
            f"{EPISODE_SEED_STRIDE:,}, scene ids `-e<e>-`) once half of an episode's egos have crashed, as egos in a "
            f"collision are not sampled again.")


def _perturb_lines(cfg: DatasetConfig, jobs: list[dict], extra: dict) -> list[str]:
    """For a dataset recorded with DART's noise in the expert's driving, what the noise was and how many
    ego steps it touched; for a merge, which of its inputs were recorded so."""
    noisy = [m for m in extra.get("merged_from") or [] if isinstance(m, dict) and isinstance(m.get("perturb"), dict)]
    if noisy:
        return [f"- **Noise in the expert's driving** (DART) in {len(noisy)} of the {len(extra['merged_from'])} merged "
                "inputs: " + "; ".join(f"`{m.get('root')}` (share {m['perturb'].get('share')}, brake_scale "
                                       f"{m['perturb'].get('brake_scale')}, splits {m['perturb'].get('splits')})"
                                       for m in noisy)
                + ". Their rows' labels are the expert's own command; see their cards."]
    pt = cfg.perturb
    if not pt.share:
        return []
    jobs = [j for j in jobs if j.get("split") in pt.splits]
    done = sum(int((j.get("rollout") or {}).get("perturbed", 0)) for j in jobs)
    total = done + sum(int((j.get("rollout") or {}).get("expert", 0)) for j in jobs)
    others = [s.name for s in cfg.splits if s.name not in pt.splits]
    lines = [f"- **Noise in the expert's driving** (DART, Laskey et al. 2017) in the {', '.join(pt.splits)} split(s)"
            + (f" ({', '.join(others)}: the expert's own states)" if others else "") + ": from the end of the warm-up "
            f"on, each ego applied for each {pt.segment:g} s segment, with probability {pt.share:g}, only "
            f"{pt.brake_scale:g} of the expert's brake (a driver who reacts late); {done:,} of {total:,} ego steps"
            + (f" ({done / total:.1%})" if total else "") + " lay in such segments (where the expert did not brake, "
            "nothing changed). Every row's label is still the expert's own command, so the rows show what the "
            "expert does in the states a late braker drives into: close behind cars at speed."]
    if sum(int(j.get("episodes", 1)) for j in jobs) > len(jobs):
        lines.append(_episodes_line(jobs))
    return lines


def _made_lines(cfg: DatasetConfig, jobs: list[dict], extra: dict) -> list[str]:
    """How it was made: scenario, egos, neighbours, route, incidents."""
    s, e = cfg.sampling, cfg.expert
    coll, tele = sum(j["collisions"] for j in jobs), sum(j["teleports"] for j in jobs)
    ego_coll, ego_tele = sum(j["ego_collisions"] for j in jobs), sum(j["ego_teleports"] for j in jobs)
    unrealised = unrealised_share(jobs)
    return [
        "## How it was made",
        *_rollout_lines(cfg, jobs),
        *_merged_rollout_lines(extra),
        *_perturb_lines(cfg, jobs, extra),
        f"- Scenario `{extra['scenario']['name']}` (`{Path(extra['scenario']['sumocfg']).name}`), SUMO step "
        f"{cfg.sim.step_length} s, warm-up {cfg.sim.warmup:g} s, libsumo {extra['versions'].get('libsumo')}.",
        f"- Egos: vehicles of vType {list(cfg.sim.ego_vtypes)}, driven by the rule-based expert below from "
        f"t = {cfg.sim.expert_from:g} s (SUMO's own model before, while every vehicle is inserted); SUMO keeps",
        f"  lane keeping and lane changes. A scene every {cfg.scene_interval:g} s per ego"
        + (f", and every {cfg.critical_interval:g} s while its expert brakes hard (brake >= 0.5)"
           " or is in an emergency (critical-state sampling, so a learner sees enough hard brakes; the figures"
           " below count those scenes too)." if cfg.critical_interval else "."),
        f"- Neighbours: real vehicles within R = {s.obs_range:g} m with a full history; **the vehicle the expert",
        "  reacted to (its hazard) first, when it is one of them, then the nearest**, so every sample holds the",
        "  hazard when it is in range (`hazard_agent` gives its index in the shuffled agent order).",
        f"  h = {s.history_len} states every {s.history_interval:g} s (oldest first), ego frame at t: x lateral",
        "  (+right), y longitudinal (+ahead), vx, vy the ground velocity in that frame, theta relative heading",
        "  (+counter-clockwise). Egos or neighbours in a collision or teleport are not used.",
        f"- Route: {s.route_points} waypoints every {s.route_spacing:g} m along the ego's best lanes (the first of",
        f"  the expert's {e.path_points}-point planned path `expert_path`); `route_command` 0 keep lane, 1 change",
        "  left, 2 change right.",
        f"- Collisions seen: {coll} (physical contact, SUMO `--collision.mingap-factor "
        f"{cfg.sim.collision_mingap_factor:g}` `--collision.action warn`, counted once per step while they last; "
        f"egos involved: {ego_coll}); teleports: {tele} (egos: {ego_tele}).",
        f"- Ego steps whose acceleration SUMO did not realise within {e.accel_tolerance:g} m/s^2 of the command: "
        f"{unrealised:.3%}.",
        "",
    ]


def _label_lines(cfg: DatasetConfig) -> list[str]:
    """The labels and the counterfactual."""
    lab = cfg.labels
    return [
        "## Labels",
        "- `throttle`, `brake`: the expert's command at t. SUMO realises it (speed mode 0, `setSpeed`) through",
        f"  the longitudinal model F = m a + 0.5 rho cdA v^2 + c_rr m g (m = {lab.mass:g} kg, cdA = {lab.drag_area} "
        f"m^2, c_rr = {lab.rolling_resistance}); throttle 1 = {lab.max_drive_accel} m/s^2, brake 1 = "
        f"{lab.max_brake_decel} m/s^2 of force per mass.",
        f"- `steer` = -atan(yaw_rate * L / v) / delta_max of the yaw rate realised over the next SUMO step "
        f"(t to t + {cfg.sim.step_length} s; kinematic bicycle, L = {lab.wheelbase} m, delta_max = "
        f"{lab.max_steer_angle:g} deg), in [-1, 1], **positive turns right** (CARLA's sign); 0 below "
        f"{lab.min_steer_speed:g} m/s.",
        "- `ego_speed`, `ego_accel` (realised over the next step) and `ego_yaw_rate` are kept.",
        "- **Counterfactual**: `action_if_ghosts_real` is the expert re-evaluated at t with the sample's ghosts",
        "  treated as real vehicles (same state, same path; steer unchanged); it equals the label when",
        "  `n_ghost` = 0. A ghost sample is *ghost-relevant* when the two differ by more than 0.2 (summed over",
        "  steer, throttle, brake), the smallest mAcc threshold of the paper.",
        "",
    ]


def _figure_section(extra: dict) -> list[str]:
    """The data figures (rlrn_data/interaction.py)."""
    return [
        "## Does it carry the phenomenon?",
        *_figures(extra.get("interaction", {})),
        "",
    ]


def _ghost_lines(cfg: DatasetConfig) -> list[str]:
    """How the ghosts are drawn."""
    g = cfg.ghosts
    return [
        "## Ghosts",
        f"- Up to {g.max_ghosts} per scene; speed ~ N(local mean, {g.speed_sigma} m/s), heading ~ N(local circular "
        f"mean, {g.heading_sigma} deg), averages over real vehicles within {g.context_range:g} m of the ego.",
        f"- Placements {dict(g.placements)}: uniform = annulus {g.min_distance:g}..R m; lane = on lane centre lines "
        "heading along the lane; ahead = on the ego's path within its braking distance.",
        f"- Kinds {dict(g.kinds)}: phantom = own constant-acceleration (sigma {g.accel_sigma} m/s^2) and "
        f"constant-yaw-rate (sigma {g.yaw_rate_sigma} rad/s) history, blind to road and traffic, integrated with "
        "SUMO's Euler step (the position moves by the new speed), so its positions relate to its speeds as a real "
        "car's; displaced = a real neighbour's history moved to a wrong position.",
        "- Ghosts are shuffled among the neighbours (`agent_is_ghost` marks them). The N_g variants of one scene",
        "  share `scene_id`, the normal neighbours and the label; variant g+1 adds one ghost to variant g.",
        "",
    ]


def _bev_lines(cfg: DatasetConfig) -> list[str]:
    """What the BEV images hold."""
    r = cfg.raster
    return [
        "## BEV",
        f"- `bev`: N images of {r.size}x{r.size} RGB uint8 at {r.meters_per_pixel} m/px, ego at the centre heading",
        "  up; drivable area (70,70,70), lane markings (200,200,200), route (0,200,0), vehicles (0,128,255) —",
        "  real and ghost alike —, ego (255,255,0); image i draws agent i's trajectory in red (255,0,0).",
        ("  The vehicles drawn are the sample's agents and ghosts (`raster.vehicles = agents`): the perceived"
         " object list, as in the paper's Fig. 1, so N_v is what the BEV shows too." if r.vehicles == "agents" else
         "  The vehicles drawn are every real vehicle in view, whether an agent of the sample or not, and its"
         " ghosts (`raster.vehicles = all`)."),
        "  Stored as raw C-order bytes of shape [N, H, W, 3] (`n_agents` = N) in a zstd-compressed binary column.",
        "",
    ]


def _row_lines(cfg: DatasetConfig, rows: dict[tuple[str, int, int], int]) -> list[str]:
    """Rows per split and partition, and the seeds."""
    return [
        "## Rows",
        "| split | n_normal | n_ghost | rows |",
        "|---|---|---|---|",
        *[f"| {k[0]} | {k[1]} | {k[2]} | {v} |" for k, v in sorted(rows.items())],
        "",
        "Train and eval come from disjoint SUMO seeds: " + "; ".join(
            f"{sp.name} {list(sp.seeds)}" for sp in cfg.splits) + ".",
        "",
    ]


def _column_lines(cfg: DatasetConfig) -> list[str]:
    """Every column, with type, unit and shape."""
    s = cfg.sampling
    return [
        "## Columns",
        "| column | type | unit | shape | description |",
        "|---|---|---|---|---|",
        *[f"| `{c.name}` | {c.type} | {c.unit} | {c.shape} | {c.description} |"
          for c in columns(s.history_len, s.route_points, cfg.expert.path_points, cfg.expert.state_size)],
        "",
    ]


def _loading_lines(cfg: DatasetConfig) -> list[str]:
    """How common readers open the data."""
    r = cfg.raster
    n_agents_max = max(1 + k + g for sp in cfg.splits for k, g in sp.partitions)
    return [
        "## Loading",
        f"The shards lie under `{DATA_DIR}/<split>/n_normal<k>_n_ghost<g>/`; every shard holds its own `split`,",
        "`n_normal` and `n_ghost` columns (the folder names hold no `key=value`, so no reader adds them twice).",
        "Each of these reads the whole dataset as written (`OUT` is this folder; add a split for one split,",
        f"e.g. `OUT/{DATA_DIR}/train`):",
        "```python",
        "import pandas as pd, pyarrow.parquet as pq, polars as pl, duckdb",
        f"df = pd.read_parquet('OUT/{DATA_DIR}')",
        f"t = pq.read_table('OUT/{DATA_DIR}', filters=[('split', '=', 'train'), ('n_ghost', '=', 1)])",
        f"lf = pl.scan_parquet('OUT/{DATA_DIR}').filter(pl.col('n_ghost') == 2)",
        "duckdb.sql(\"SELECT split, n_normal, n_ghost, count(*), avg(brake) \"",
        f"           \"FROM read_parquet('OUT/{DATA_DIR}/**/*.parquet', hive_partitioning = true) GROUP BY ALL\")",
        "```",
        "Hugging Face `datasets` (splits `train` and `eval`, from the YAML header of this card):",
        "```python",
        "from datasets import load_dataset",
        "ds = load_dataset('OUT')  # or the Hub repository this folder was pushed to",
        "```",
        f"**`bev` is raw bytes**: {r.size}x{r.size}x3 uint8 per agent, `n_agents` agents, C order. Decode it with",
        "`np.frombuffer(row['bev'], np.uint8).reshape(row['n_agents'], H, W, 3)`. Under",
        "`ds.with_format('numpy')` or `'torch'` the `datasets` library turns it into a numpy byte string,",
        "which **drops trailing zero bytes** (black pixels): pad it back to its known length, or use the helper:",
        "```python",
        "from rlrn_data.hub import decode_bev",
        "rows = ds['train'].with_format('numpy')[0:8]",
        f"bevs = [decode_bev(b, n, {r.size}, {r.size}) for b, n in zip(rows['bev'], rows['n_agents'])]  # [n, H, W, 3] each",
        "# rows of one N at once: decode_bev(rows['bev'], n_agents=rows['n_agents'], ...) -> [B, N, H, W, 3]",
        "```",
        f"(Up to {n_agents_max} agents per sample in this dataset; `n_agents` = 1 + `n_normal` + `n_ghost`.)",
        "The trainer's reader: `rlrn_data.reader.open_dataset('OUT').load('train', n_normal=3).batches(256)`;",
        "a torch `Dataset` with a collate function: `rlrn_data.torch_dataset.ShardDataset('OUT', 'train')`.",
        "",
    ]


def _licence_lines() -> list[str]:
    """The licence and the citation."""
    return [
        "## Licence and citation",
        f"The data: [CC BY 4.0](https://creativecommons.org/licenses/by/4.0/) (`{DATA_LICENSE}`). It is SUMO",
        "simulation output of this project's scenario; the rlrn code that made it is MIT-licensed. If you use it,",
        "cite the paper whose method it serves:",
        "```bibtex",
        *CITATION.splitlines(),
        "```",
        "",
    ]


def _expert_lines(cfg: DatasetConfig) -> list[str]:
    """The card's section on the expert of ``cfg.expert.behaviour`` (rlrn_data/agents/expert.py)."""
    e = cfg.expert
    hazard = (f"- **Hazard**: the nearest vehicle whose box overlaps the ego's corridor (its planned path, ego width / 2 "
              f"+ {e.corridor_margin:g} m each side) ahead, within the hazard zone max({e.min_proximity:g} m, "
              f"{e.proximity_time:g} s x speed limit) or, if longer, the stopping distance; its speed along the path and "
              f"its acceleration (its speed change over the last {e.accel_window} history states).")
    cruise = (f"- **Cruise**: v0 = min({e.max_speed:g} m/s, speed limit - {e.speed_lim_dist:g} m/s, curve speed "
              f"sqrt({e.max_lateral_accel:g} m/s^2 / curvature), reachable at {e.curve_decel:g} m/s^2).")
    if e.behaviour == "carla-normal":
        return [
            "## The expert (labels): `carla-normal`",
            "CARLA's BehaviorAgent with its *normal* behaviour, in SI units (`rlrn_data/agents/expert.py`; every",
            "constant is `expert.*` in `manifest.json`). Kept to compare against: it drives up to its emergency line",
            "and brakes fully there, so its labels chatter.",
            hazard,
            f"- **Emergency stop** (brake {e.max_brake:g}) when the bumper gap < {e.braking_distance:g} m + "
            f"{e.braking_time:g} s x v + max(v - v_hazard, 0)^2 / (2 x {e.emergency_decel:g} m/s^2).",
            f"- **Car following** inside the zone: TTC = gap / max({e.min_closing_speed:g} m/s, v - v_hazard); TTC < "
            f"{e.safety_time:g} s: target v_hazard - {e.speed_decrease:g} m/s; TTC < {2 * e.safety_time:g} s: target "
            f"max({e.min_speed:g} m/s, v_hazard); else cruise.",
            cruise,
            f"- **PID** to the pedals: u = {e.kp:g} e + {e.kd:g} de/dt + {e.ki:g} sum(e) dt over the last "
            f"{e.pid_window} speed errors; throttle min(u, {e.max_throttle:g}), brake min(-u, {e.max_brake:g}), never",
            "  both. Its state before t is in `expert_state` / `expert_state_count`, so the expert can be re-run on a row.",
        ]
    return [
        "## The expert (labels): `idm`",
        "A car follower that keeps a distance, as the strongest rule-based experts do (PDM-Lite, the CARLA",
        "Leaderboard 2.0 expert, and nuPlan's PDM-Closed use the Intelligent Driver Model); `rlrn_data/agents/",
        "expert.py`, every constant `expert.*` in `manifest.json`:",
        hazard,
        cruise,
        f"- **Desired acceleration**: the ACC model (Kesting, Treiber and Helbing 2010): the improved IDM with a = "
        f"{e.idm_accel:g} m/s^2, b = {e.idm_decel:g} m/s^2, T = {e.idm_headway:g} s, s0 = {e.idm_min_gap:g} m, delta = "
        f"{e.idm_delta:g} (a follower settles at s0 + v T), mixed with coolness c = {e.idm_coolness:g} with the "
        "constant-acceleration heuristic where the IDM would brake harder than the kinematics (the leader keeping",
        "  its acceleration) need. Graded and continuous: no line the ego drives up to.",
        f"- **Emergency** (`expert_mode` 4) only when the needed deceleration max(v - v_hazard, 0)^2 / (2 (gap - "
        f"{e.emergency_gap:g} m)) exceeds b: then it brakes at {e.emergency_gain:g} x that need (at least b), at once.",
        "  `emergency_margin` is the gap minus the gap where that happens.",
        f"- **Control**: the acceleration rises at most {e.max_jerk:g} m/s^3 (brake released, throttle pressed "
        f"gradually; braking may begin at once), plus {e.speed_feedback:g} 1/s x the speed error; throttle and brake",
        f"  from the inverse of the longitudinal model below, throttle <= {e.max_throttle:g}, brake <= {e.max_brake:g},"
        " never both. Its state",
        "  before t (last acceleration, planned speed, emergency flag) is in `expert_state`, so a row replays exactly.",
        "- `hazard_cause`: why the hazard is one: cut_in (it became the leader less than "
        f"{e.cut_in_window:g} s ago, inside the gap s0 + v T, the ego keeping its lane), leader_braking (it decelerates",
        f"  harder than {e.braking_accel:g} m/s^2), closing (the ego is faster by more than {e.closing_speed:g} m/s),"
        " following.",
    ]


def _event_lines(cfg: DatasetConfig) -> list[str]:
    """The card's section on the events (rlrn_data/events.py)."""
    ev = cfg.events
    return [
        "## Events: real emergencies",
        f"- Braking leaders: at {ev.brake_rate * 3600:.1f} per hour and ego, its leader (a background vehicle within "
        f"{ev.brake_reach:g} m) brakes at {ev.brake_decel[0]:g}-{ev.brake_decel[1]:g} m/s^2 to "
        f"{ev.brake_to[0]:.0%}-{ev.brake_to[1]:.0%} of its speed, holds it {ev.brake_hold[0]:g}-{ev.brake_hold[1]:g} s,"
        " then drives on.",
        f"- Cut-ins: at {ev.cut_in_rate * 3600:.1f} per hour and ego, a background vehicle beside it, its rear "
        f"{ev.cut_in_gap[0]:g}-{ev.cut_in_gap[1]:g} m ahead of the ego, changes into the ego's lane at once, shedding "
        f"{ev.cut_in_slower[0]:g}-{ev.cut_in_slower[1]:g} m/s (only where it fits: the ego cannot reach it during the",
        "  change, and it has room in front).",
        f"- An event that finds no vehicle to act on is tried {ev.retry:g} s, then dropped; each ego has its own",
        "  schedule per kind (seeded by the job's seed and the ego's id). Counts are in the figures below.",
    ]


def _warnings(coll: int, tele: int, ego_coll: int, ego_tele: int, unrealised: float) -> list[str]:
    out = []
    if coll or tele:
        out += [f"> **Warning:** SUMO reported {coll} collision(s) (egos involved: {ego_coll}) and {tele} "
                f"teleport(s) (egos: {ego_tele}) while making this dataset; see `manifest.json`, `jobs`.", ""]
    if unrealised > 0.01:
        out += [f"> **Warning:** SUMO did not realise the expert's acceleration in {unrealised:.2%} of the ego steps.",
                ""]
    return out


def _figures(figures: dict) -> list[str]:
    if not figures:
        return ["(not computed)"]
    out = []
    for split, fig in figures.items():
        out += [f"{split} split{' (targets: see rlrn_data/interaction.py)' if split == 'train' else ''}:", "```",
                *format_figures(fig, indent="", targets=split == "train"), "```"]
    return out


def write_card(out, cfg: DatasetConfig, records: list[dict], extra: dict) -> str:
    """Write OUT/README.md; returns its sha256 (the manifest records it, so that a later build knows whether
    the card is still the one it wrote)."""
    text = render_card(cfg, records, extra)
    write_atomic(out / "README.md", text)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()
