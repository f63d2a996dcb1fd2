"""``rlrn-data info`` (counts, label statistics, interaction figures) and ``rlrn-data show`` (one sample as a
PNG: its c_i images, the histories, the expert's decision with its hazard, and what it would do if the
ghosts were real)."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import cv2
import numpy as np
import pyarrow.compute as pc

from rlrn_common.files import write_atomic

from .errors import DatasetError
from .interaction import COLUMNS, REACH_DISTANCES, format_figures, interaction_figures
from .reader import flat_values, open_dataset
from .schema import COLUMN_NAMES, EXPERT_MODES, ROUTE_COMMANDS

LABELS = ("steer", "throttle", "brake", "ego_speed", "ego_accel", "ego_yaw_rate")


def dataset_info(root: str | Path, distances: Sequence[float] = REACH_DISTANCES) -> dict:
    """Counts per split x N_v x N_g, label statistics per split, ghost mixes, incidents and the figures of
    ``rlrn_data.interaction`` (``distances`` [m]: the D whose coverage of hazards and `ahead` ghosts to give)."""
    ds = open_dataset(root)
    counts: dict[str, dict[str, int]] = {}
    for s in ds.shards:
        counts.setdefault(s["split"], {})
        key = f"n_normal={s['n_normal']} n_ghost={s['n_ghost']}"
        counts[s["split"]][key] = counts[s["split"]].get(key, 0) + s["rows"]
    stats: dict[str, dict[str, dict[str, float]]] = {}
    ghosts: dict[str, dict[str, int]] = {}
    commands: dict[str, dict[str, int]] = {}
    interaction: dict[str, dict] = {}
    for split in counts:
        cols = {c: [] for c in LABELS}
        kinds: dict[str, dict[str, int]] = {"kind": {}, "placement": {}}
        cmd: dict[str, int] = {}
        tables = []
        for s in ds.select(split):
            t = ds._read(s, sorted({*LABELS, *COLUMNS, "route_command"}))  # checked against the manifest
            tables.append(t)
            for c in LABELS:
                cols[c].append(t.column(c).to_numpy())
            for c, key in (("agent_ghost_kind", "kind"), ("agent_ghost_placement", "placement")):
                for item in pc.value_counts(flat_values(t.column(c).combine_chunks())).to_pylist():
                    if item["values"]:
                        d = kinds[key]
                        d[item["values"]] = d.get(item["values"], 0) + item["counts"]
            for item in pc.value_counts(t.column("route_command").combine_chunks()).to_pylist():
                name = _command_name(item["values"])
                cmd[name] = cmd.get(name, 0) + item["counts"]
        stats[split] = {}
        for c, parts in cols.items():
            v = np.concatenate(parts).astype(np.float64)
            stats[split][c] = {"mean": float(v.mean()), "std": float(v.std()), "min": float(v.min()),
                               "max": float(v.max()), "nonzero": float((v != 0).mean())}
        ghosts[split] = {k: dict(sorted(v.items())) for k, v in kinds.items()}
        commands[split] = dict(sorted(cmd.items()))
        jobs = [j for j in ds.manifest.get("jobs") or [] if isinstance(j, dict) and j.get("split") == split]
        interaction[split] = interaction_figures(tables, jobs, distances)
    m = ds.manifest
    return {"root": str(ds.root), "fingerprint": ds.fingerprint, "name": ds.config.name,
            "rows": counts, "labels": stats, "ghosts": ghosts,
            "route_commands": commands, "interaction": interaction, "collisions": m.get("collisions"),
            "teleports": m.get("teleports"), "ego_collisions": m.get("ego_collisions"),
            "ego_teleports": m.get("ego_teleports"), "unrealised_share": m.get("unrealised_share")}


def _command_name(value) -> str:
    """The name of a route_command value; an invalid one (out of range, null) is counted as such, not
    crashed on nor taken for a valid one (``rlrn-data validate`` names its row)."""
    if isinstance(value, int) and 0 <= value < len(ROUTE_COMMANDS):
        return ROUTE_COMMANDS[value]
    return f"invalid ({value})"


def format_info(info: dict) -> str:
    lines = [f"dataset {info['name']} at {info['root']} (fingerprint {info['fingerprint']})",
             f"collisions {info['collisions']} (egos involved: {info['ego_collisions']}), teleports "
             f"{info['teleports']} (egos: {info['ego_teleports']}), commands not realised by SUMO "
             f"{info['unrealised_share']:.3%}"]
    for split, parts in info["rows"].items():
        lines.append(f"{split}: {sum(parts.values())} rows")
        for key, n in sorted(parts.items()):
            lines.append(f"  {key}: {n}")
        lines.append(f"  {'label':<13}{'mean':>9}{'std':>9}{'min':>9}{'max':>9}{'nonzero':>9}")
        for c, st in info["labels"][split].items():
            lines.append(f"  {c:<13}{st['mean']:9.4f}{st['std']:9.4f}{st['min']:9.4f}{st['max']:9.4f}"
                         f"{st['nonzero']:9.3f}")
        g = info["ghosts"][split]
        lines.append(f"  ghost kinds: {g['kind']}; placements: {g['placement']}")
        lines.append(f"  route commands: {info['route_commands'][split]}")
        lines += format_figures(info["interaction"][split], targets=split == "train")
    return "\n".join(lines)


def _find_sample(ds, sample_id: str | None) -> dict:
    """The row of ``sample_id``; by default the first row of the shard with the most ghosts. Shards are
    read through the dataset, so they are checked against the manifest."""
    if sample_id is None:
        shard = sorted(ds.shards, key=lambda s: (-s["n_ghost"], s["split"], s["path"]))[0]
        return _checked_row(ds, shard, ds._read(shard, list(COLUMN_NAMES)).slice(0, 1).to_pylist()[0])
    for s in ds.shards:
        idx = pc.index(ds._read(s, ["sample_id"]).column("sample_id"), sample_id).as_py()
        if idx >= 0:
            return _checked_row(ds, s, ds._read(s, list(COLUMN_NAMES)).slice(idx, 1).to_pylist()[0])
    raise DatasetError(f"{ds.root}: no sample with sample_id {sample_id!r}")


def _checked_row(ds, shard: dict, row: dict) -> dict:
    """``row`` if show can draw it: its lists as long as its agents, its BEVs of the dataset's size, its
    modes in range, no nulls where drawn; a DatasetError naming the shard and the sample otherwise."""
    n, size = row.get("n_agents"), ds.config.raster.size
    problem = None
    if not isinstance(n, int) or n < 1:
        problem = f"n_agents = {n!r}"
    elif any(not isinstance(row.get(c), list) or len(row[c]) != n for c in ("agent_hist", "agent_is_ghost", "agent_ids")):
        problem = "its agent lists are not n_agents long"
    elif not isinstance(row.get("bev"), bytes) or len(row["bev"]) != n * size * size * 3:
        got = len(row["bev"]) if isinstance(row.get("bev"), bytes) else None
        problem = f"bev has {got} bytes, expected {n * size * size * 3} ({n} images of {size}x{size}x3)"
    else:
        for c in ("expert_mode", "mode_if_ghosts_real"):
            if not isinstance(row.get(c), int) or not 0 <= row[c] < len(EXPERT_MODES):
                problem = f"{c} = {row.get(c)!r} is out of range [0, {len(EXPERT_MODES) - 1}]"
                break
        for c in ("steer", "throttle", "brake", "ego_speed", "hazard_gap", "route", "action_if_ghosts_real",
                  "hazard_agent", "n_ghost"):
            if problem is None and (row.get(c) is None or (isinstance(row[c], list) and None in _leaves(row[c]))):
                problem = f"{c} holds a null"
        if problem is None and None in _leaves(row["agent_hist"]):
            problem = "agent_hist holds a null"
    if problem:
        raise DatasetError(f"{ds.root / shard['path']}: sample {row.get('sample_id')!r}: {problem}; run "
                           f"`rlrn-data validate`")
    return row


def _leaves(values: list) -> list:
    out = []
    for v in values:
        out += _leaves(v) if isinstance(v, list) else [v]
    return out


def render_sample(row: dict, size: int, scale: int | None = None) -> np.ndarray:
    """A grid of the c_i images (ghosts framed in red) beside a top-down plot of the histories (RGB)."""
    n = row["n_agents"]
    scale = scale or max(1, 192 // size)
    bev = np.frombuffer(row["bev"], np.uint8).reshape(n, size, size, 3)
    is_ghost = row["agent_is_ghost"]
    tile = size * scale
    cols = min(n, 4)
    rows = (n + cols - 1) // cols
    pad, caption = 6, 18
    grid = np.full((rows * (tile + caption + pad) + pad, cols * (tile + pad) + pad, 3), 255, np.uint8)
    for i in range(n):
        r, c = divmod(i, cols)
        y0 = pad + r * (tile + caption + pad) + caption
        x0 = pad + c * (tile + pad)
        img = cv2.resize(bev[i], (tile, tile), interpolation=cv2.INTER_NEAREST)
        grid[y0:y0 + tile, x0:x0 + tile] = img
        label = "0: ego " + row["agent_ids"][0] if i == 0 else (
            f"{i}: GHOST {row['agent_ghost_kind'][i]}/{row['agent_ghost_placement'][i]}"
            if is_ghost[i] else f"{i}: {row['agent_ids'][i]}" + (" HAZARD" if i == row["hazard_agent"] else ""))
        color = (220, 0, 0) if is_ghost[i] else (0, 0, 0)
        cv2.putText(grid, label[:28], (x0, y0 - 5), cv2.FONT_HERSHEY_SIMPLEX, 0.38, color, 1, cv2.LINE_AA)
        if is_ghost[i]:
            cv2.rectangle(grid, (x0 - 3, y0 - 3), (x0 + tile + 2, y0 + tile + 2), (220, 0, 0), 2)
    plot = _history_plot(row, grid.shape[0])
    return np.concatenate([grid, plot], axis=1)


def _history_plot(row: dict, height: int) -> np.ndarray:
    """Top-down plot of every agent's history in the ego frame, +y up, ghosts in red."""
    hist = np.asarray(row["agent_hist"], dtype=np.float64)  # (N, h, 5)
    route = np.asarray(row["route"], dtype=np.float64)
    w = max(height, 470)
    img = np.full((height, w, 3), 255, np.uint8)
    pts = np.concatenate([hist[:, :, :2].reshape(-1, 2), route, [[0.0, 0.0]]])
    extent = max(float(np.abs(pts).max()) * 1.1, 10.0)
    scale = (min(w, height) - 40) / (2 * extent)

    def px(xy):
        xy = np.atleast_2d(xy)
        return np.stack([w / 2 + xy[:, 0] * scale, height / 2 - xy[:, 1] * scale], 1).round().astype(np.int32)

    cv2.line(img, tuple(px([-extent, 0])[0]), tuple(px([extent, 0])[0]), (230, 230, 230), 1)
    cv2.line(img, tuple(px([0, -extent])[0]), tuple(px([0, extent])[0]), (230, 230, 230), 1)
    cv2.polylines(img, [px(route)], False, (0, 170, 0), 2, cv2.LINE_AA)
    for i in range(len(hist)):
        ghost = row["agent_is_ghost"][i]
        color = (255, 190, 0) if i == 0 else ((220, 0, 0) if ghost else (0, 90, 220))
        p = px(hist[i, :, :2])
        cv2.polylines(img, [p], False, color, 2, cv2.LINE_AA)
        cv2.circle(img, tuple(p[-1]), 4, color, -1, cv2.LINE_AA)
        cv2.putText(img, str(i), tuple(p[-1] + 6), cv2.FONT_HERSHEY_SIMPLEX, 0.4, color, 1, cv2.LINE_AA)
    cv2.putText(img, f"histories, ego frame ({extent:.0f} m); red = ghost", (8, 16), cv2.FONT_HERSHEY_SIMPLEX,
                0.4, (0, 0, 0), 1, cv2.LINE_AA)
    fooled = row["action_if_ghosts_real"]
    gap = row["hazard_gap"]
    cv2.putText(img, f"expert {EXPERT_MODES[row['expert_mode']]}" + ("" if gap != gap else f", gap {gap:.1f} m")
                + f": steer {row['steer']:+.3f} throttle {row['throttle']:.3f} brake {row['brake']:.3f}, "
                f"v {row['ego_speed']:.1f} m/s", (8, height - 24), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1,
                cv2.LINE_AA)
    cv2.putText(img, f"if the ghosts were real: {EXPERT_MODES[row['mode_if_ghosts_real']]}, throttle "
                f"{fooled[1]:.3f} brake {fooled[2]:.3f}", (8, height - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.4,
                (220, 0, 0) if row["n_ghost"] else (0, 0, 0), 1, cv2.LINE_AA)
    return img


def show_sample(root: str | Path, out: str | Path, sample_id: str | None = None) -> str:
    """Write the PNG of one sample (default: the first sample with the most ghosts); return its id."""
    ds = open_dataset(root)
    out = Path(out)
    if out.suffix.lower() != ".png":
        raise DatasetError(f"--out {out}: must be a .png file")
    if not out.parent.exists():
        raise DatasetError(f"--out {out}: folder {out.parent} does not exist")
    row = _find_sample(ds, sample_id)
    img = render_sample(row, ds.config.raster.size)
    ok, png = cv2.imencode(".png", cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
    if not ok:
        raise DatasetError(f"--out {out}: cannot encode the image")
    try:
        write_atomic(out, png.tobytes())
    except OSError as e:
        raise DatasetError(f"--out {out}: cannot write the image ({e.strerror})") from None
    return row["sample_id"]
