"""Does a dataset carry the phenomenon, and is its expert credible? The figures ``rlrn-data info`` prints,
the card and the manifest record, and the tests check: :func:`interaction_figures` is the one function.

Per split, over its rows (the columns of :data:`COLUMNS`):

* ``hazard`` — share of samples whose expert reacted to a real vehicle (``hazard_gap`` is a number);
  ``hazard_in_sample`` — ... and that vehicle is one of the sample's agents (``hazard_agent >= 0``);
  ``hazard_causes`` — the share of each ``hazard_cause`` among them;
* ``near_threshold`` — share of the samples with a hazard whose gap lies within :data:`NEAR` (1 m) of the
  expert's own emergency threshold (``|emergency_margin| < 1``): an expert that drives up to its
  emergency line has many, one that keeps a distance few;
* ``brake`` — share with ``brake > 0``; ``braking_with_hazard`` — share of those with a hazard;
* ``hard_brake`` — share with ``brake >= HARD_BRAKE`` (0.5), and ``hard_brake_causes``: the share of
  each cause among them (a braking leader, a cut-in, closing on a slower car, ...);
* ``modes`` — share of each ``expert_mode``;
* ``reach`` — how far the vehicles the models must weigh lie from the ego (centre distance, m): the
  95th percentile of the hazard agents and of the ``ahead`` ghosts, and the share of each within
  every D of :data:`REACH_DISTANCES` (and any D asked for): a relation graph of range D sees them;
* ``close_ahead`` — the agents just ahead of the ego in its lane, real and ghost, closing slowly or
  fast, and with the ego at speed (:func:`close_ahead`): where ghosts outnumber real cars there, or
  the ego's speed tells them apart, a learner may learn not to brake for a car close ahead;
* ``ghost_relevant`` — per ``n_ghost > 0``: share of samples whose fooled expert (ghosts taken for real,
  ``action_if_ghosts_real``) acts differently: ``|action_if_ghosts_real - label|`` summed over steer,
  throttle and brake above :data:`RELEVANT` (0.2, the smallest mAcc threshold of the paper); and the
  same share among the samples holding at least one ghost of each placement and of each kind.

And over the split's SUMO runs (its job records): ``ego_steps`` the ego steps the expert drove,
``flip_share`` the share of them whose command flipped between a hard brake and a firm throttle within
0.5 s (``rlrn_data.agents.tracking``), ``collisions`` / ``ego_collisions``, ``teleports`` /
``ego_teleports``, ``unrealised_share`` (commands SUMO did not realise), the ``events`` triggered and
dropped, and ``critical_scenes`` (scenes taken between the regular ones while the expert braked hard).

:data:`TARGETS` are the ranges the generator is built to reach on the train split of the ``default``
and ``paper`` presets; the ghost-relevant target holds for a placement mix with ``ahead`` ghosts, as in
``default`` (the paper's uniform phantoms seldom land where the expert looks), and is not applied to
data without them. A dataset outside them is not wrong, but its expert or its ghosts are not what the
report assumes.
"""

from __future__ import annotations

from typing import Iterable, Iterator, Sequence

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from .agents.tracking import HARD_BRAKE
from .reader import AT_SPEED, CLOSE_AHEAD, SLOW_CLOSING, agent_states_now, close_ahead_masks
from .schema import EXPERT_MODES, HAZARD_CAUSES

RELEVANT = 0.2  # summed |action change| above which a ghost sample is ghost-relevant
NEAR = 1.0  # [m] a hazard sample this close to the emergency threshold (either side) is "near" it
REACH_DISTANCES = (10.0, 20.0, 30.0, 40.0, 50.0)  # [m] D for which the share of hazards and ahead ghosts within D
COLUMNS = ["n_ghost", "steer", "throttle", "brake", "expert_mode", "hazard_gap", "hazard_agent", "hazard_cause",
           "emergency_margin", "action_if_ghosts_real", "agent_ghost_placement", "agent_ghost_kind", "agent_hist"]
# figure -> (low, high, what, kind): the hard figures of the expert issue (shares unless kind is "count")
TARGETS = {
    "near_threshold": (0.0, 0.05, "hazard samples within 1 m of the expert's emergency threshold", "share"),
    "flip_share": (0.0, 0.01, "ego steps flipping hard brake <-> throttle >= 0.3 within 0.5 s", "share"),
    "brake": (0.10, 0.40, "samples with brake > 0", "share"),
    "hard_brake": (0.02, 1.0, "samples with a hard brake (brake >= 0.5)", "share"),
    "collisions": (0, 0, "collisions (SUMO, physical contact)", "count"),
    "teleports": (0, 0, "teleports", "count"),
    "unrealised_share": (0.0, 0.01, "ego steps whose command SUMO did not realise", "share"),
    "ghost_relevant_2": (0.25, 1.0, "ghost-relevant samples at N_g = 2", "share"),
}


def ghost_relevant(table: pa.Table) -> np.ndarray:
    """(rows,) bool: the fooled expert acts differently (see the module docstring)."""
    fooled = np.stack(table.column("action_if_ghosts_real").to_numpy(zero_copy_only=False)).astype(np.float64)
    label = np.stack([table.column(c).to_numpy() for c in ("steer", "throttle", "brake")], 1).astype(np.float64)
    return np.abs(fooled - label).sum(1) > RELEVANT


def _agents_now(tables: Sequence[pa.Table]) -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Per batch of rows of one n_agents (a shard has one): each agent's state at t in the ego frame
    (rows, N, 5), the hazard_agent (rows,) and each agent's ghost placement (rows, N; "" for a real one)."""
    for table in tables:
        for rows, t, now in agent_states_now(table):
            places = pc.list_flatten(t.column("agent_ghost_placement").combine_chunks()).to_numpy(zero_copy_only=False)
            yield now, t.column("hazard_agent").to_numpy().astype(np.int64), places.reshape(now.shape[:2])


def _distances(tables: Sequence[pa.Table]) -> tuple[np.ndarray, np.ndarray]:
    """[m] the centre distance at t of each sample's hazard agent (where it is one), and of every `ahead`
    ghost. Batched per table (a shard: one n_agents)."""
    hazard, ahead = [], []
    for now, h, places in _agents_now(tables):
        dist = np.hypot(now[..., 0], now[..., 1])  # (rows, N)
        hazard.append(dist[np.arange(len(h)), np.maximum(h, 0)][h >= 0])
        ahead.append(dist[places == "ahead"])
    cat = lambda parts: np.concatenate(parts) if parts else np.zeros(0)  # noqa: E731
    return cat(hazard), cat(ahead)


def close_ahead(tables: Sequence[pa.Table]) -> dict:
    """The agents of the samples that sit just ahead of the ego in its lane (centre at most
    :data:`CLOSE_AHEAD` ahead, within :data:`LANE_HALF` sideways), real or ghost, closing on slowly
    (ego speed less theirs along the ego's heading below :data:`SLOW_CLOSING`) or fast. An expert that
    keeps its distance rarely has a real car there; ghosts drawn around the ego often do. Where ghosts
    outnumber real cars there and the label ignores them, a learner that cannot tell them apart learns
    not to brake for a car close ahead (``rlrn-train drive`` tells whether a policy then rear-ends one).

    ``at_speed``: the same agents (any closing speed) with the ego at :data:`AT_SPEED` or more, and the
    median ego speed beside every agent close ahead, at any ego speed, per kind (``ego_speed_p50``, m/s).
    An expert that keeps a time gap has a real car close ahead only in slow traffic; ``ahead`` ghosts sit there at any speed. Where the two medians lie
    far apart, the ego's speed alone tells a ghost close ahead from a real car in these rows: a learner
    may learn that a car close ahead at speed is a ghost, and not brake for the real one that a policy
    closes in on in the loop (rows of ``rlrn-train dagger`` rounds hold such cars)."""
    counts = {speed: {"real": 0, "ghost": 0} for speed in ("slow", "fast", "at_speed")}
    ego_speed: dict[str, list[np.ndarray]] = {"real": [], "ghost": []}
    for now, _, places in _agents_now(tables):
        near, slow = close_ahead_masks(now)
        v_ego = np.broadcast_to(now[:, :1, 3], near.shape)
        for speed, sel in (("slow", near & slow), ("fast", near & ~slow), ("at_speed", near & (v_ego >= AT_SPEED))):
            counts[speed]["ghost"] += int((sel & (places != "")).sum())
            counts[speed]["real"] += int((sel & (places == "")).sum())
        ego_speed["ghost"].append(v_ego[near & (places != "")])
        ego_speed["real"].append(v_ego[near & (places == "")])
    for c in counts.values():
        total = c["real"] + c["ghost"]
        c["ghost_share"] = c["ghost"] / total if total else None
    p50 = {k: (float(np.median(np.concatenate(v))) if sum(len(x) for x in v) else None) for k, v in ego_speed.items()}
    counts["at_speed"].update(min_ego_speed=AT_SPEED, ego_speed_p50=p50)
    return {"centre_within": CLOSE_AHEAD, "slow_closing": SLOW_CLOSING, **counts}


def _reach(tables: Sequence[pa.Table], distances: Sequence[float]) -> dict:
    hazard, ahead = _distances(tables)
    out = {}
    for name, d in (("hazard", hazard), ("ahead_ghost", ahead)):
        out[name] = {"samples": int(len(d)), "p50": float(np.percentile(d, 50)) if len(d) else None,
                     "p95": float(np.percentile(d, 95)) if len(d) else None,
                     "within": {f"{D:g}": float((d <= D).mean()) if len(d) else None for D in distances}}
    return out


def _job_figures(jobs: Sequence[dict]) -> dict:
    if not jobs:
        return {}
    steps = sum(j.get("control_steps", 0) for j in jobs)
    events: dict[str, int] = {}
    dropped: dict[str, int] = {}
    for j in jobs:
        for k, v in (j.get("events") or {}).items():
            events[k] = events.get(k, 0) + v
        for k, v in (j.get("events_dropped") or {}).items():
            dropped[k] = dropped.get(k, 0) + v
    return {"ego_steps": steps,
            "flip_share": sum(j.get("flip_steps", 0) for j in jobs) / steps if steps else 0.0,
            "collisions": sum(j["collisions"] for j in jobs), "ego_collisions": sum(j["ego_collisions"] for j in jobs),
            "teleports": sum(j["teleports"] for j in jobs), "ego_teleports": sum(j["ego_teleports"] for j in jobs),
            "unrealised_share": sum(j["unrealised_steps"] for j in jobs) / steps if steps else 0.0,
            "events": events, "events_dropped": dropped,
            "critical_scenes": sum(j.get("critical_scenes", 0) for j in jobs)}


def interaction_figures(tables: Iterable[pa.Table], jobs: Sequence[dict] = (),
                        distances: Sequence[float] = REACH_DISTANCES) -> dict:
    """The figures of the module docstring over the rows of ``tables`` (``COLUMNS`` at least) and the job
    records ``jobs`` of the same split (their ``stats``); ``distances`` [m] the D of ``reach``."""
    tables = [tb.select(COLUMNS) for tb in tables]
    t = pa.concat_tables(tables)
    n = t.num_rows
    if n == 0:
        return {"samples": 0, **_job_figures(jobs)}
    gap = t.column("hazard_gap").to_numpy()
    hazard = np.isfinite(gap)
    brake_v = t.column("brake").to_numpy()
    brake, hard = brake_v > 0, brake_v >= HARD_BRAKE
    mode = t.column("expert_mode").to_numpy()
    cause = t.column("hazard_cause").to_numpy()
    margin = t.column("emergency_margin").to_numpy()
    shares = lambda sel: {c: float((cause[sel] == i).mean()) if sel.any() else 0.0  # noqa: E731
                          for i, c in enumerate(HAZARD_CAUSES)}
    out = {
        "samples": n,
        "hazard": float(hazard.mean()),
        "hazard_in_sample": float((t.column("hazard_agent").to_numpy() >= 0).mean()),
        "hazard_causes": shares(hazard),
        "near_threshold": float((np.abs(margin[hazard]) < NEAR).mean()) if hazard.any() else 0.0,
        "brake": float(brake.mean()),
        "braking_with_hazard": float(hazard[brake].mean()) if brake.any() else 0.0,
        "hard_brake": float(hard.mean()),
        "hard_brakes": int(hard.sum()),
        "hard_brake_causes": shares(hard),
        "emergency": float((mode == EXPERT_MODES.index("emergency")).mean()),
        "modes": {m: float((mode == i).mean()) for i, m in enumerate(EXPERT_MODES)},
        "median_hazard_gap": float(np.median(gap[hazard])) if hazard.any() else None,
        "reach": _reach(tables, distances),
        "close_ahead": close_ahead(tables),
        **_job_figures(jobs),
    }
    n_ghost = t.column("n_ghost").to_numpy()
    relevant = ghost_relevant(t)
    by_g: dict[str, dict] = {}
    for g in sorted(set(n_ghost.tolist()) - {0}):
        sel = np.flatnonzero(n_ghost == g)
        sub = t.take(pa.array(sel))
        entry = {"samples": int(len(sel)), "share": float(relevant[sel].mean())}
        for col, key in (("agent_ghost_placement", "placement"), ("agent_ghost_kind", "kind")):
            groups = {}
            rows = [set(r) for r in sub.column(col).to_pylist()]
            for name in sorted(set().union(*rows) - {""}):
                has = np.array([name in r for r in rows])
                groups[name] = {"samples": int(has.sum()), "share": float(relevant[sel][has].mean())}
            entry[key] = groups
        by_g[str(g)] = entry
    out["ghost_relevant"] = by_g
    return out


def figure_checks(fig: dict) -> list[tuple[str, float | None, tuple, bool]]:
    """Each target of :data:`TARGETS` against ``fig``: (key, value, target, met); a figure the split does not
    have (no job records, no ghosts) has value None and counts as met."""
    rel = fig.get("ghost_relevant", {}).get("2", {})
    values = {k: fig.get(k) for k in TARGETS}
    values["ghost_relevant_2"] = rel.get("share")
    out = []
    ahead = "ahead" in rel.get("placement", {})
    for key, target in TARGETS.items():
        v = values[key]
        if key.startswith("ghost_relevant") and not ahead:
            target = (0.0, 1.0, target[2], target[3])  # the targets are for a placement mix with `ahead` ghosts
        out.append((key, v, target, v is None or target[0] <= v <= target[1]))
    return out


def _range(lo, hi, kind) -> str:
    if kind == "count":
        return f"{lo:g}" if lo == hi else f"{lo:g}..{hi:g}"
    if hi >= 1.0:
        return "-" if lo == 0.0 else f">= {lo:.0%}"
    return f"<= {hi:.0%}" if lo == 0.0 else f"{lo:.0%}..{hi:.0%}"


def format_figures(fig: dict, indent: str = "  ", targets: bool = True) -> list[str]:
    """Lines for ``rlrn-data info`` and the card; ``targets``: show :data:`TARGETS` (for a train split)."""
    if not fig.get("samples"):
        return [f"{indent}(no samples)"]
    lines = [f"{indent}{'figure':<66}{'value':>7}" + ("  target" if targets else "")]
    for key, v, (lo, hi, what, kind), met in figure_checks(fig):
        if v is None:
            continue
        shown = f"{v:7d}" if kind == "count" else f"{v:7.1%}"
        lines.append(f"{indent}{what:<66}{shown}" + (f"  {_range(lo, hi, kind)}{'' if met else '  (not met)'}"
                                                    if targets else ""))
    lines.append(f"{indent}{'samples whose expert reacts to a real vehicle':<66}{fig['hazard']:7.1%}")
    lines.append(f"{indent}{'... and that vehicle is among the agents':<66}{fig['hazard_in_sample']:7.1%}")
    lines.append(f"{indent}hazard causes: " + ", ".join(f"{c} {s:.1%}" for c, s in fig["hazard_causes"].items()
                                                       if c != "none"))
    lines.append(f"{indent}hard brakes ({fig['hard_brakes']}) by cause: "
                 + ", ".join(f"{c} {s:.1%}" for c, s in fig["hard_brake_causes"].items()))
    lines.append(f"{indent}expert modes: " + ", ".join(f"{m} {s:.1%}" for m, s in fig["modes"].items()))
    if "events" in fig:
        ev = ", ".join(f"{k} {v} (dropped {fig['events_dropped'].get(k, 0)})" for k, v in sorted(fig["events"].items()))
        lines.append(f"{indent}events: {ev or 'none'}; scenes taken while braking hard: {fig['critical_scenes']}; "
                     f"egos in collisions {fig['ego_collisions']}, teleported {fig['ego_teleports']}")
    for name, what in (("hazard", "hazard agents"), ("ahead_ghost", "`ahead` ghosts")):
        r = fig.get("reach", {}).get(name)
        if r and r["samples"]:
            within = ", ".join(f"D={d} m {s:.0%}" for d, s in r["within"].items())
            lines.append(f"{indent}{what} ({r['samples']}): centre distance p50 {r['p50']:.1f} m, p95 {r['p95']:.1f} m;"
                         f" within {within}")
    ca = fig.get("close_ahead")
    if ca:
        parts = [f"closing {'<' if k == 'slow' else '>='} {ca['slow_closing']:g} m/s: {ca[k]['real']} real, "
                 f"{ca[k]['ghost']} ghosts" + (f" ({ca[k]['ghost_share']:.0%} ghosts)" if ca[k]["ghost_share"] is not None
                                                 else "") for k in ("slow", "fast")]
        lines.append(f"{indent}agents close ahead in the ego's lane (centre <= {ca['centre_within']:g} m): " + "; ".join(parts))
        fast = ca.get("at_speed")
        if fast:
            p50 = "; ".join(f"{k} {v:.1f} m/s" if v is not None else f"{k} -" for k, v in fast["ego_speed_p50"].items())
            lines.append(f"{indent}  with the ego at >= {fast['min_ego_speed']:g} m/s: {fast['real']} real, {fast['ghost']} ghosts"
                         + (f" ({fast['ghost_share']:.0%} ghosts)" if fast["ghost_share"] is not None else "")
                         + f"; the ego's median speed beside every car close ahead (any speed): {p50}")
    for g, e in fig.get("ghost_relevant", {}).items():
        parts = [f"{k} {v['share']:.1%} (n={v['samples']})" for k, v in {**e["placement"], **e["kind"]}.items()]
        lines.append(f"{indent}ghost-relevant at N_g = {g}: {e['share']:.1%} of {e['samples']}; with a ghost that is "
                     + ", ".join(parts))
    return lines
