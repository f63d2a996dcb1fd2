"""Does a dataset carry the phenomenon? How often the expert reacts to vehicles, and how often ghosts
would change its decision. ``rlrn-data info`` prints these figures and the dataset card records them.

Per split, over its rows:

* ``hazard`` — share of samples whose expert reacted to a real vehicle (``hazard_gap`` is a number);
  ``hazard_in_sample`` — ... and that vehicle is one of the sample's agents (``hazard_agent >= 0``);
* ``brake`` — share with ``brake > 0``; ``braking_with_hazard`` — share of those with a hazard;
* ``modes`` — share of each ``expert_mode`` (cruise, follow, match, slow, emergency);
* ``ghost_relevant`` — per ``n_ghost > 0``: share of samples whose fooled expert (ghosts taken for real,
  ``action_if_ghosts_real``) acts differently: ``|action_if_ghosts_real - label|`` summed over steer,
  throttle and brake above :data:`RELEVANT` (0.2, the smallest mAcc threshold of the paper); and the
  same share among the samples holding at least one ghost of each placement and of each kind.

:data:`TARGETS` are the ranges the generator is tuned to reach on the train split of the ``default``
and ``paper`` presets; the ghost-relevant targets hold for a placement mix with ``ahead`` ghosts, as in
``default`` (the paper's uniform phantoms seldom land where the expert looks), and are not applied to
data without them. A dataset outside them is not wrong, but its ghosts may change little.
"""

from __future__ import annotations

from typing import Iterable

import numpy as np
import pyarrow as pa

from .schema import EXPERT_MODES

RELEVANT = 0.2  # summed |action change| above which a ghost sample is ghost-relevant
COLUMNS = ["n_ghost", "steer", "throttle", "brake", "expert_mode", "hazard_gap", "hazard_agent",
           "action_if_ghosts_real", "agent_ghost_placement", "agent_ghost_kind"]
TARGETS = {  # figure -> (low, high, what), shares of the train split
    "hazard": (0.40, 1.0, "samples whose expert has a real hazard vehicle"),
    "brake": (0.15, 0.40, "samples with brake > 0"),
    "braking_with_hazard": (0.60, 1.0, "braking samples that have a hazard"),
    "emergency": (0.01, 1.0, "emergency stops"),
    "ghost_relevant_2": (0.25, 1.0, "ghost-relevant samples at N_g = 2"),
    "ghost_relevant_2_ahead": (0.60, 1.0, "ghost-relevant samples at N_g = 2 with an `ahead` ghost"),
}


def ghost_relevant(table: pa.Table) -> np.ndarray:
    """(rows,) bool: the fooled expert acts differently (see the module docstring)."""
    fooled = np.stack(table.column("action_if_ghosts_real").to_numpy(zero_copy_only=False)).astype(np.float64)
    label = np.stack([table.column(c).to_numpy() for c in ("steer", "throttle", "brake")], 1).astype(np.float64)
    return np.abs(fooled - label).sum(1) > RELEVANT


def interaction_figures(tables: Iterable[pa.Table]) -> dict:
    """The figures of the module docstring over the rows of ``tables`` (``COLUMNS`` at least)."""
    t = pa.concat_tables([tb.select(COLUMNS) for tb in tables])
    n = t.num_rows
    if n == 0:
        return {"samples": 0}
    gap = t.column("hazard_gap").to_numpy()
    hazard = np.isfinite(gap)
    brake = t.column("brake").to_numpy() > 0
    mode = t.column("expert_mode").to_numpy()
    out = {
        "samples": n,
        "hazard": float(hazard.mean()),
        "hazard_in_sample": float((t.column("hazard_agent").to_numpy() >= 0).mean()),
        "brake": float(brake.mean()),
        "braking_with_hazard": float(hazard[brake].mean()) if brake.any() else 0.0,
        "emergency": float((mode == EXPERT_MODES.index("emergency")).mean()),
        "modes": {m: float((mode == i).mean()) for i, m in enumerate(EXPERT_MODES)},
        "median_hazard_gap": float(np.median(gap[hazard])) if hazard.any() else None,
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


def figure_checks(fig: dict) -> list[tuple[str, float | None, tuple[float, float, str], bool]]:
    """Each target of :data:`TARGETS` against ``fig``: (key, value, target, met)."""
    rel = fig.get("ghost_relevant", {}).get("2", {})
    values = {"hazard": fig.get("hazard"), "brake": fig.get("brake"),
              "braking_with_hazard": fig.get("braking_with_hazard"), "emergency": fig.get("emergency"),
              "ghost_relevant_2": rel.get("share"),
              "ghost_relevant_2_ahead": rel.get("placement", {}).get("ahead", {}).get("share")}
    out = []
    ahead = "ahead" in rel.get("placement", {})
    for key, target in TARGETS.items():
        v = values[key]
        if key.startswith("ghost_relevant") and not ahead:
            target = (0.0, 1.0, target[2])  # the targets are for a placement mix with `ahead` ghosts
        out.append((key, v, target, v is not None and target[0] <= v <= target[1]))
    return out


def format_figures(fig: dict, indent: str = "  ", targets: bool = True) -> list[str]:
    """Lines for ``rlrn-data info`` and the card; ``targets``: show :data:`TARGETS` (for a train split)."""
    if not fig.get("samples"):
        return [f"{indent}(no samples)"]
    lines = [f"{indent}{'interaction':<62}{'value':>7}" + ("  target" if targets else "")]
    for key, v, (lo, hi, what), met in figure_checks(fig):
        if v is None:
            continue
        rng = ("-" if lo == 0.0 else f">= {lo:.0%}") if hi >= 1.0 else f"{lo:.0%}..{hi:.0%}"
        lines.append(f"{indent}{what:<62}{v:7.1%}" + (f"  {rng}{'' if met else '  (not met)'}" if targets else ""))
    lines.append(f"{indent}{'samples whose hazard vehicle is among the agents':<62}{fig['hazard_in_sample']:7.1%}")
    lines.append(f"{indent}expert modes: " + ", ".join(f"{m} {s:.1%}" for m, s in fig["modes"].items()))
    for g, e in fig.get("ghost_relevant", {}).items():
        parts = [f"{k} {v['share']:.1%} (n={v['samples']})" for k, v in {**e["placement"], **e["kind"]}.items()]
        lines.append(f"{indent}ghost-relevant at N_g = {g}: {e['share']:.1%} of {e['samples']}; with a ghost that is "
                     + ", ".join(parts))
    return lines
