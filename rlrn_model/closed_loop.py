"""The closed loop's metrics, their aggregation and its markdown (``rlrn-train drive``, the report).

**Metrics** (:func:`episode_metrics`, constants in :class:`MetricsConfig`), per driver and ghost
setting, over the driven egos of every episode, with the episodes and km behind each:

* ``phantom_brakes_per_100km`` — events (a run of consecutive steps counts once) where the ego's
  realised deceleration exceeds ``phantom_decel`` while the shadow expert (the expert on the real
  state at the step before, with its own PID state) commands no brake (``brake <= no_brake``).
  Each is put down to the ghost it came with (``phantom_brakes_by_ghost``, :func:`ghost_cause`): the
  ``kind/placement`` of the ghost in the ego's path at the command that started it (the one the expert
  would follow were it real: :func:`rlrn_data.drivers.ghosts_in_path`), else :data:`GHOST_ELSEWHERE`
  (ghosts in view, none in the path) or :data:`NO_GHOST`; with ``ghost_in_path_share``, the share of the
  row's steps with each kind of ghost in the path (nearly, not exactly, the same for every driver: it
  depends on where its egos went). A policy's count in a class over the fooled expert's says which
  ghosts it still takes for real cars; its count by chance (:func:`phantom_cause_markdown`) says how
  many its over-braking alone would have put there. ``phantom_ghost_age`` (:func:`ghost_age_summary`):
  how long after the birth of the ghost in the path each such brake was commanded, its quartiles and
  the share within ``new_ghost`` seconds (the fooled expert brakes as a ghost appears; a policy that
  learned to discount a new ghost but brakes once it has closed on it shows later ages);
* ``hard_brakes_per_100km`` — the same events whatever the expert does (real hazards included), and
  the mean brake command, overall, beside the shadow expert's, and over the steps with a ghost in view.
  Two figures say what those events are (neither changes the rate): ``hard_brake_manoeuvres_per_100km``
  counts the events again with those less than ``event_merge`` apart joined into one manoeuvre (a
  command that crosses the line again and again), and ``hard_brakes_expert_hard_share`` is the share of
  events whose shadow expert brakes hard (``brake >= hard_brake``) at the event's onset (the command
  step whose deceleration crosses the line): the state called for it;
* collisions involving an ego, each pair of vehicles once per episode: ``rear_end`` (the ego was
  SUMO's victim: hit by a follower) and ``at_fault`` (the ego was the collider). Each at-fault
  collision is looked at over the ``anatomy_window`` seconds before the contact (:func:`at_fault_anatomy`):
  did the shadow expert brake hard (and how long before the contact it first did), did the driver, was
  the expert's corridor leader among the agents of the driver's last model row, was the victim that
  leader when the window opened, the closing speed on the victim when it first led, and whether a ghost
  was in view, and in the ego's path, in the window; beside them ``ghost_before_share`` and
  ``ghost_in_path_before_share``, the share of all the row's steps with a ghost in view (in the path) in
  the window before them: the rate by chance;
* the follower's time to collision, ``gap / (v_follower - v_ego)`` when it closes in: the
  distribution (5 %, 25 %, 50 %) of each ego-episode's minimum, and the share of steps below ``ttc_low``;
* mean speed, km driven, and the share of steps below ``jam_ratio`` of the speed limit (a proxy for jams);
* ``action_error`` — the mean |throttle - expert throttle| and |brake - expert brake| at the steps
  where the driver chose a command (the shadow expert's are the reference), and for a policy
  ``steer_error``: |steer - the bicycle-model steer of the realised yaw rate|.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Sequence

import numpy as np

if TYPE_CHECKING:  # the report reads these metrics without starting the loop (libsumo)
    from rlrn_data.loop import EpisodeLog

CLOSED_LOOP_HEADING = "## Closed loop (`rlrn-train drive`)"


DESCRIPTIVE_METRICS = ("event_merge", "hard_brake", "anatomy_window", "new_ghost")  # only the braking and cause
#   tables' figures use these, no rate


@dataclass(frozen=True)
class MetricsConfig:
    """Thresholds of the closed-loop metrics (see the module docstring)."""

    phantom_decel: float = 3.0  # [m/s^2] a phantom brake decelerates harder than this ...
    no_brake: float = 0.01  # [-] ... while the shadow expert's brake is at most this
    ttc_low: float = 1.5  # [s] the follower's TTC below this counts as a near miss
    jam_ratio: float = 0.5  # [-] a step slower than this share of the speed limit counts as jammed
    event_merge: float = 1.0  # [s] hard-brake events closer than this are one manoeuvre
    hard_brake: float = 0.5  # [-] a brake command at least this is a hard one (the dataset's, rlrn_data.agents.tracking)
    anatomy_window: float = 3.0  # [s] an at-fault collision is looked at over this long before it
    new_ghost: float = 0.2  # [s] a phantom brake commanded at most this long after its ghost's birth meets a new one


GHOST_ELSEWHERE = "in view, not in the path"  # a phantom brake with ghosts in view, none in the ego's path
NO_GHOST = "none in view"  # ... with no ghost in view: over-braking


def ghost_cause(ahead: str, in_view: int) -> str:
    """The class a phantom brake is put down to: the ``kind/placement`` of the ghost in the ego's path
    (``ahead``, "" if none), else :data:`GHOST_ELSEWHERE` or :data:`NO_GHOST` by the ghosts in view."""
    return ahead if ahead else GHOST_ELSEWHERE if in_view > 0 else NO_GHOST


def _count_into(counts: dict[str, float], keys: Sequence[str], weight: float = 1.0) -> None:
    for k in keys:
        counts[str(k)] = counts.get(str(k), 0.0) + weight


def rising_edges(flag: np.ndarray) -> int:
    """Rising edges of a boolean sequence (a run of True counts once)."""
    f = np.asarray(flag, bool)
    return int(f[0]) + int((f[1:] & ~f[:-1]).sum()) if len(f) else 0


def episode_metrics(log: EpisodeLog, m: MetricsConfig) -> dict[str, Any]:
    """Sums and samples of one episode (aggregated by :func:`aggregate`)."""
    a = log.arrays()
    out: dict[str, Any] = {"steps": 0, "km": 0.0, "speed_sum": 0.0, "jam_steps": 0, "phantom_brakes": 0,
                           "ttc_low_steps": 0, "ttc_min": [], "action_abs": 0.0, "action_n": 0,
                           "steer_abs": 0.0, "steer_n": 0, "hard_brakes": 0, "brake_sum": 0.0,
                           "ghost_steps": 0, "brake_ghost_sum": 0.0, "expert_brake_sum": 0.0,
                           "rear_end": sum(1 for _, role, *_ in log.collisions if role == "victim"),
                           "at_fault": sum(1 for _, role, *_ in log.collisions if role == "collider"),
                           "ghosts_born": log.ghosts_born, "teleports": log.teleports,
                           "lane_change_requests": log.lane_change_requests,
                           "loop_steps": 0, "loop_time": log.loop_time, "policy_time": log.policy_time,
                           "hard_brake_manoeuvres": 0, "hard_brakes_expert_hard": 0,
                           "phantom_by_ghost": {}, "ghost_in_path_steps": {}, "ghost_window_steps": 0,
                           "ghost_in_path_window_steps": 0, "phantom_ghost_ages": [],
                           "at_fault_anatomy": [at_fault_anatomy(a, r, t, other, log.dt, m)
                                                for r, role, other, t in log.collisions if role == "collider"]}
    if not len(a["t"]):
        return out
    dt = log.dt
    for r in np.unique(a["ego"]):
        sel = np.flatnonzero(a["ego"] == r)
        speed, accel = a["speed"][sel], a["accel"][sel]
        out["steps"] += len(sel)
        out["km"] += float(speed.sum() * dt / 1000.0)
        out["speed_sum"] += float(speed.sum())
        out["jam_steps"] += int((speed < m.jam_ratio * a["limit"][sel]).sum())
        # the acceleration realised in step t+1 answers the command of step t
        phantom = (accel[1:] < -m.phantom_decel) & (a["expert_brake"][sel][:-1] <= m.no_brake)
        out["phantom_brakes"] += rising_edges(phantom)
        if "ghost_in_path" in a:  # a log of before these fields has none
            ahead, seen_n = a["ghost_in_path"][sel], a["ghosts"][sel]
            starts = np.flatnonzero(phantom & ~np.r_[False, phantom[:-1]])  # the command steps that began one
            _count_into(out["phantom_by_ghost"], [ghost_cause(str(ahead[j]), int(seen_n[j])) for j in starts])
            if "ghost_in_path_age" in a:  # how old the ghost in the path was at the command that began each
                age = a["ghost_in_path_age"][sel][starts]
                out["phantom_ghost_ages"] += [float(x) for x in age[(ahead[starts] != "") & np.isfinite(age)]]
            for c, n in zip(*np.unique(ahead[ahead != ""], return_counts=True)):  # the steps of each kind in the path
                _count_into(out["ghost_in_path_steps"], [c], int(n))
            out["ghost_in_path_window_steps"] += int(seen_before(ahead != "", int(round(m.anatomy_window / dt))).sum())
        hard = accel[1:] < -m.phantom_decel
        out["hard_brakes"] += rising_edges(hard)
        onsets = np.flatnonzero(hard & ~np.r_[False, hard[:-1]])
        out["hard_brakes_expert_hard"] += int((a["expert_brake"][sel][onsets] >= m.hard_brake).sum())
        out["hard_brake_manoeuvres"] += manoeuvres(a["t"][sel][1:][hard], m.event_merge)
        brake = a["brake"][sel]
        seen = a["ghosts"][sel] > 0
        out["brake_sum"] += float(brake.sum())
        out["expert_brake_sum"] += float(a["expert_brake"][sel].sum())
        out["ghost_steps"] += int(seen.sum())
        out["ghost_window_steps"] += int(seen_before(seen, int(round(m.anatomy_window / dt))).sum())
        out["brake_ghost_sum"] += float(brake[seen].sum())
        ttc = a["ttc"][sel]
        out["ttc_low_steps"] += int((ttc < m.ttc_low).sum())
        finite = ttc[np.isfinite(ttc)]
        out["ttc_min"].append(float(finite.min()) if len(finite) else math.inf)
        dec = a["decided"][sel]
        err = (np.abs(a["throttle"][sel] - a["expert_throttle"][sel])
               + np.abs(a["brake"][sel] - a["expert_brake"][sel])) / 2.0
        out["action_abs"] += float(err[dec].sum())
        out["action_n"] += int(dec.sum())
        if log.driver == "policy":
            out["steer_abs"] += float(np.abs(a["steer"][sel] - a["realised_steer"][sel])[dec].sum())
            out["steer_n"] += int(dec.sum())
    out["loop_steps"] = len(np.unique(a["t"]))
    return out


def seen_before(flag: np.ndarray, window: int) -> np.ndarray:
    """Per step of one ego, whether ``flag`` holds at one of the ``window`` steps before it (the window of
    :func:`at_fault_anatomy`, the step itself left out). Shapes: flag (T,) bool -> (T,) bool."""
    c = np.r_[0, np.cumsum(np.asarray(flag, bool))]
    k = np.arange(len(flag))
    return c[k] - c[np.maximum(k - window, 0)] > 0


def manoeuvres(times: np.ndarray, merge: float) -> int:
    """Runs of event times (sorted, [s]) whose neighbours are less than ``merge`` apart, each counting once."""
    t = np.asarray(times, float)
    return int(len(t) > 0) + int((np.diff(t) >= merge - 1e-9).sum())


def at_fault_anatomy(a: dict[str, np.ndarray], rank: int, t: float, other: str, dt: float,
                     m: MetricsConfig) -> dict[str, Any]:
    """What the log holds of ego ``rank`` over the ``m.anatomy_window`` seconds before its at-fault
    collision with ``other`` at ``t``: the steps from t - window to the step before the contact (the
    contact's own step is logged after it: its commands answer the contact, and its row no longer holds
    the victim, an agent in an incident).

    ``expert_hard``: the shadow expert braked hard at one of them, and ``warning`` [s]: the contact's time
    less the first such step (None if none; at most the window, so a median of the window means "at
    least"); ``driver_hard``: the command did; ``lead_seen``: the corridor leader was in the driver's
    newest model row at the last of them (None where the driver makes none); ``victim_ahead``: the
    victim was the corridor leader when the window opened (False: it became the leader later, as in a
    cut-in or a lane change); ``closing`` [m/s]: the ego's speed less the victim's at the first step
    it led (None if it never did); ``ghost_seen``: a ghost was in view at one of them, and ``ghost_in_path``:
    one was in the ego's path (None for a log of before that field; both None when the log has no
    step of the ego in the window)."""
    before = np.flatnonzero((a["ego"] == rank) & (a["t"] > t - m.anatomy_window - dt / 2) & (a["t"] < t - dt / 2))
    if not len(before):
        return {"expert_hard": False, "warning": None, "driver_hard": False, "lead_seen": None,
                "victim_ahead": None, "closing": None, "ghost_seen": None, "ghost_in_path": None}
    hard = np.flatnonzero(a["expert_brake"][before] >= m.hard_brake)
    seen = int(a["lead_seen"][before[-1]]) if "lead_seen" in a else -1
    led = before[a["lead"][before] == other] if "lead" in a else before[:0]
    return {"expert_hard": bool(len(hard)), "warning": float(t - a["t"][before][hard[0]]) if len(hard) else None,
            "driver_hard": bool((a["brake"][before] >= m.hard_brake).any()),
            "lead_seen": None if seen < 0 else bool(seen),
            "victim_ahead": bool(a["lead"][before[0]] == other) if "lead" in a else None,
            "closing": float(a["lead_closing"][led[0]]) if len(led) else None,
            "ghost_seen": bool((a["ghosts"][before] > 0).any()),
            "ghost_in_path": bool((a["ghost_in_path"][before] != "").any()) if "ghost_in_path" in a else None}


def anatomy_summary(cases: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The at-fault collisions of a table row in counts, and the median warning and closing speed."""
    def median(key):
        v = [c[key] for c in cases if c[key] is not None]
        return float(np.median(v)) if v else None
    return {"n": len(cases), "expert_hard": sum(c["expert_hard"] for c in cases),
            "driver_hard": sum(c["driver_hard"] for c in cases),
            "lead_seen": sum(1 for c in cases if c["lead_seen"]),
            "lead_known": sum(1 for c in cases if c["lead_seen"] is not None),
            "victim_ahead": sum(1 for c in cases if c["victim_ahead"]),
            "ghost_seen": sum(1 for c in cases if c.get("ghost_seen")),
            "ghost_in_path": sum(1 for c in cases if c.get("ghost_in_path")),
            "ghost_known": sum(1 for c in cases if c.get("ghost_in_path") is not None),
            "median_warning_s": median("warning"), "median_closing": median("closing")}


def ghost_age_summary(ages: Sequence[float], m: MetricsConfig) -> dict[str, Any] | None:
    """How old the ghost in the path was [s] at the commands that began the phantom brakes put down to one:
    their count, quartiles, and the share at most ``new_ghost`` seconds after its birth (a reaction to a
    ghost that has just appeared, as most of the fooled expert's are: 84 % on ``default``). None where
    there are none."""
    if not len(ages):
        return None
    q = np.percentile(np.asarray(ages, np.float64), [25, 50, 75])
    return {"n": len(ages), "p25": float(q[0]), "p50": float(q[1]), "p75": float(q[2]),
            "new_share": float(np.mean(np.asarray(ages) <= m.new_ghost + 1e-9))}


BOOTSTRAP = 2000  # resamples of the episodes for the 95 % intervals of the per-100-km rates
RATES = {"phantom_brakes": "phantom_brakes_per_100km", "hard_brakes": "hard_brakes_per_100km",
         "at_fault": "at_fault_per_100km", "rear_end": "rear_end_per_100km"}


def rate_intervals(parts: Sequence[dict[str, Any]], seed: int = 0) -> dict[str, list[float] | None]:
    """95 % intervals of the per-100-km rates by episode bootstrap: the episodes (each with its own km)
    are resampled with replacement, and the rate of a resample is its events over its km (None with a
    single episode: nothing to resample)."""
    if len(parts) < 2:
        return {name: None for name in RATES.values()}
    rng = np.random.default_rng(seed)
    pick = rng.integers(0, len(parts), (BOOTSTRAP, len(parts)))
    km = np.array([p["km"] for p in parts])[pick].sum(1)
    out = {}
    for key, name in RATES.items():
        rate = 100.0 * np.array([p[key] for p in parts], float)[pick].sum(1) / np.maximum(km, 1e-9)
        out[name] = [float(np.percentile(rate, 2.5)), float(np.percentile(rate, 97.5))]
    return out


def aggregate(parts: Sequence[dict[str, Any]], m: MetricsConfig) -> dict[str, Any]:
    """One table row from the episodes of one driver and ghost setting (with ``ci``: the 95 % intervals
    of its per-100-km rates by episode bootstrap, :func:`rate_intervals`)."""
    per_class = ("phantom_by_ghost", "ghost_in_path_steps")
    s = {k: sum(p.get(k, 0) for p in parts) for k in parts[0]
         if k not in ("ttc_min", "at_fault_anatomy", "phantom_ghost_ages", *per_class)}
    classes = {k: {} for k in per_class}
    for p in parts:
        for k in per_class:
            for c, n in p.get(k, {}).items():
                _count_into(classes[k], [c], n)
    ttc_min = np.array([t for p in parts for t in p["ttc_min"]])
    finite = ttc_min[np.isfinite(ttc_min)]
    steps, km = max(s["steps"], 1), s["km"]
    q = (lambda p: float(np.percentile(finite, p)) if len(finite) else None)  # noqa: E731
    return {
        "episodes": len(parts), "km": km, "ego_steps": s["steps"],
        "phantom_brakes": s["phantom_brakes"],
        "phantom_brakes_per_100km": 100.0 * s["phantom_brakes"] / km if km > 0 else None,
        "phantom_brakes_by_ghost": {c: int(n) for c, n in sorted(classes["phantom_by_ghost"].items())},
        "ghost_in_path_share": {c: n / steps for c, n in sorted(classes["ghost_in_path_steps"].items())},
        "phantom_ghost_age": ghost_age_summary([x for p in parts for x in p.get("phantom_ghost_ages", [])], m),
        "hard_brakes": s["hard_brakes"], "hard_brakes_per_100km": 100.0 * s["hard_brakes"] / km if km > 0 else None,
        "hard_brake_manoeuvres_per_100km": 100.0 * s["hard_brake_manoeuvres"] / km if km > 0 else None,
        "hard_brakes_expert_hard_share": s["hard_brakes_expert_hard"] / s["hard_brakes"] if s["hard_brakes"] else None,
        "mean_brake": s["brake_sum"] / steps, "mean_expert_brake": s["expert_brake_sum"] / steps,
        "ghost_in_view_share": s["ghost_steps"] / steps,
        "ghost_before_share": s.get("ghost_window_steps", 0) / steps,
        "ghost_in_path_before_share": s.get("ghost_in_path_window_steps", 0) / steps,
        "mean_brake_ghost_in_view": s["brake_ghost_sum"] / s["ghost_steps"] if s["ghost_steps"] else None,
        "collisions_rear_end": s["rear_end"], "collisions_at_fault": s["at_fault"],
        "at_fault_per_100km": 100.0 * s["at_fault"] / km if km > 0 else None,
        "at_fault_anatomy": anatomy_summary([c for p in parts for c in p["at_fault_anatomy"]]),
        "rear_end_per_100km": 100.0 * s["rear_end"] / km if km > 0 else None,
        "ci": rate_intervals(parts),
        "follower_min_ttc_p5": q(5), "follower_min_ttc_p25": q(25), "follower_min_ttc_p50": q(50),
        "follower_min_ttc_egos": len(ttc_min), "ttc_below_share": s["ttc_low_steps"] / steps,
        "mean_speed": s["speed_sum"] / steps, "jam_share": s["jam_steps"] / steps,
        "action_error": s["action_abs"] / s["action_n"] if s["action_n"] else None,
        "steer_error": s["steer_abs"] / s["steer_n"] if s["steer_n"] else None,
        "ghosts_born": s["ghosts_born"], "teleports": s["teleports"],
        "lane_change_requests": s["lane_change_requests"],
        "steps_per_s": s["loop_steps"] / s["loop_time"] if s["loop_time"] > 0 else None,
        "policy_share": s["policy_time"] / s["loop_time"] if s["loop_time"] > 0 else None,
    }


def ordered_drivers(results: dict) -> dict:
    order = ["expert", "fooled-expert"] + sorted(k for k in results if k not in ("expert", "fooled-expert"))
    return {k: results[k] for k in order if k in results}


def summary(row: dict) -> str:
    pb = row["phantom_brakes_per_100km"]
    return (f"{row['km']:.1f} km, phantom brakes {row['phantom_brakes']} ({pb:.1f}/100 km), collisions "
            f"{row['collisions_rear_end']} rear-end + {row['collisions_at_fault']} at fault, mean speed "
            f"{row['mean_speed'] * 3.6:.0f} km/h" if pb is not None else f"{row['km']:.1f} km")


def _f(x: Any, fmt: str) -> str:
    return "–" if x is None else format(x, fmt)


def _ci(x: float | None, ci: list[float] | None) -> str:
    """``x [lo, hi]`` with the 95 % interval by episode bootstrap, or ``x`` alone."""
    return _f(x, ".1f") + (f" [{ci[0]:.1f}, {ci[1]:.1f}]" if ci else "")


def closed_loop_markdown(doc: dict) -> list[str]:
    """The closed-loop section of REPORT.md (also ``closed_loop.md``)."""
    st = doc["settings"]
    loop = st["loop"]
    head = ["driver", "ghosts", "episodes", "km", "phantom brakes /100 km (n)", "hard brakes /100 km",
            "mean brake (expert) [ghost in view]", "rear-end", "at fault",
            "follower min TTC p5 / p50 [s]", f"TTC < {st['metrics']['ttc_low']:g} s", "mean speed [km/h]",
            "jam share", "mean abs(action − expert)", "steps/s"]
    rows = []
    for name, d in doc["drivers"].items():
        for mode, r in d["by_ghosts"].items():
            rows.append([name, mode, str(r["episodes"]), f"{r['km']:.1f}",
                         f"{_ci(r['phantom_brakes_per_100km'], interval(r, 'phantom_brakes_per_100km'))} "
                         f"({r['phantom_brakes']})",
                         _ci(r["hard_brakes_per_100km"], interval(r, "hard_brakes_per_100km")),
                         f"{r['mean_brake']:.3f} ({r['mean_expert_brake']:.3f}) [{_f(r['mean_brake_ghost_in_view'], '.3f')}]",
                         str(r["collisions_rear_end"]),
                         f"{r['collisions_at_fault']}" + (f": {_ci(r['at_fault_per_100km'], interval(r, 'at_fault_per_100km'))}"
                                                          f"/100 km" if "at_fault_per_100km" in r else ""),
                         f"{_f(r['follower_min_ttc_p5'], '.2f')} / {_f(r['follower_min_ttc_p50'], '.2f')}",
                         f"{r['ttc_below_share']:.2%}", f"{r['mean_speed'] * 3.6:.1f}", f"{r['jam_share']:.2%}",
                         _f(r["action_error"], ".3f"), _f(r["steps_per_s"], ".0f")])
    videos = [f"`{d['video']}`" for d in doc["drivers"].values() if d.get("video")]
    md = [CLOSED_LOOP_HEADING, "",
          f"Scenario `{st['scenario']}`, seeds {st['seeds'][0]}–{st['seeds'][-1]}, {loop['egos']} driven ego(s) per "
          f"episode for {loop['duration']:g} s after the warm-up; ghosts born at {loop['ghosts']['rate']:g}/s per ego, "
          f"median life {loop['ghosts']['lifetime_median']:g} s, at most {loop['ghosts']['max_alive']} at once; a "
          f"policy's steer: `{loop.get('steer', 'sumo')}`. "
          f"A phantom brake decelerates harder than {st['metrics']['phantom_decel']:g} m/s² while the expert, on the "
          f"real state, does not brake; a rate's [interval] is 95 % by episode bootstrap. `expert` sees only real vehicles (the reference), `fooled-expert` takes its "
          f"ghosts for real. Every number is in `closed_loop.json`"
          + (f"; videos: {', '.join(videos)}." if videos else "."), ""]
    md += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)] + ["| " + " | ".join(r) + " |" for r in rows]
    md += braking_markdown(doc)
    md += phantom_cause_markdown(doc)
    md += dagger_markdown(doc)
    if doc.get("figure"):
        md += ["", f"![phantom brakes against at-fault collisions per 100 km]({doc['figure']})"]
    return md + [""]


def braking_markdown(doc: dict) -> list[str]:
    """The table "What the hard brakes and at-fault collisions are" (see the module docstring); a row of a
    file of before these figures, or an odd one, is left out."""
    m = doc["settings"]["metrics"]
    rows = []
    for name, d in doc["drivers"].items():
        for mode, r in d["by_ghosts"].items():
            try:
                rows.append(_braking_row(name, mode, r))
            except (KeyError, TypeError, ValueError):
                continue
    if not rows:
        return []
    win = m.get("anatomy_window", 3.0)
    head = ["driver", "ghosts", "hard brakes /100 km", f"as manoeuvres (< {m.get('event_merge', 1.0):g} s apart: one)",
            "expert brakes hard too", "at fault", f"expert braked hard in the {win:g} s before",
            "its first hard brake [s before]", "driver braked hard", "leader in its input",
            "victim ahead when they began", "closing speed on it [m/s]", "a ghost in view, in the path"]
    return ["", "**What the hard brakes and at-fault collisions are.** A hard brake whose shadow expert brakes "
            f"hard (brake ≥ {m.get('hard_brake', 0.5):g}) at its onset is one the state called for. For each "
            f"at-fault collision, over the {win:g} s before the contact: did the shadow expert and the driver "
            f"brake hard (and how long before the contact the expert first did; {win:g} means at least "
            f"that), was the expert's corridor leader among the agents of the driver's last model row (the "
            "experts make none), was the victim that leader when they began (if not, it came in later: a "
            "cut-in or a lane change), the median closing speed on the victim when it first led, and whether a "
            "ghost was in view, and in the ego's path, at any step of those seconds (in brackets: the share of "
            "all the row's steps of which that holds, the rate by chance).", "",
            "| " + " | ".join(head) + " |", "|" + "---|" * len(head)] + ["| " + " | ".join(r) + " |" for r in rows]


def _cause_counts(r: Any, key: str) -> dict[str, float] | None:
    """A row's per-class figures of ``key`` (a file of before these figures, or an odd one: None)."""
    got = r.get(key) if isinstance(r, dict) else None
    if not isinstance(got, dict) or not all(isinstance(c, str) and isinstance(n, (int, float)) and not isinstance(n, bool)
                                            and math.isfinite(n) and n >= 0 for c, n in got.items()):
        return None
    return got


def _number(r: Any, key: str) -> float | None:
    x = r.get(key) if isinstance(r, dict) else None
    return float(x) if isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) else None


def chance_counts(none: Any, on: Any) -> dict[str, float] | None:
    """How many of a driver's phantom brakes with ghosts its over-braking alone would put in each class:
    its phantom brakes per step without ghosts (row ``none``, where no ghost can make one) times its steps
    with ghosts (row ``on``) in which that class is what a brake would be put down to (a ghost of that
    kind in the path, ghosts in view and none in the path, no ghost in view). None where a figure is missing.
    It assumes that over-braking does not depend on the ghosts."""
    shares = _cause_counts(on, "ghost_in_path_share")
    pb, steps, steps_on, seen = (_number(none, "phantom_brakes"), _number(none, "ego_steps"), _number(on, "ego_steps"),
                                 _number(on, "ghost_in_view_share"))
    if shares is None or None in (pb, steps, steps_on, seen) or not steps:
        return None
    rate = pb / steps * steps_on
    out = {c: rate * x for c, x in shares.items()}
    out[GHOST_ELSEWHERE] = rate * max(seen - sum(shares.values()), 0.0)
    out[NO_GHOST] = rate * max(1.0 - seen, 0.0)
    return out


def phantom_cause_markdown(doc: dict) -> list[str]:
    """The table "Which ghosts the phantom brakes come with" (``phantom_brakes_by_ghost``, see the module
    docstring): per driver and ghost setting, the phantom brakes put down to each kind of ghost in the
    ego's path, to ghosts elsewhere and to none; with ghosts, for a driver other than the fooled expert,
    the share of the fooled expert's count in that class of ghost in the path (its ghosts fool it as much as
    they fool the expert at 100 %; none for :data:`GHOST_ELSEWHERE` and :data:`NO_GHOST`, where the
    fooled expert, which reacts to the ghost in its path, hardly brakes) and the count its over-braking
    alone would give (:func:`chance_counts`). Empty unless a row with ghosts has the figure."""
    drivers = doc["drivers"]
    rows = [(name, mode, got) for name, d in drivers.items() for mode, r in d["by_ghosts"].items()
            if (got := _cause_counts(r, "phantom_brakes_by_ghost")) is not None]
    if not any(mode == "on" for _, mode, _ in rows):
        return []
    fooled_on = drivers.get("fooled-expert", {}).get("by_ghosts", {}).get("on")
    fooled, exposure = _cause_counts(fooled_on, "phantom_brakes_by_ghost"), _cause_counts(fooled_on, "ghost_in_path_share")
    named = sorted({c for _, _, got in rows for c in got} | set(exposure or {}), key=lambda c: (c.split("/")[-1], c))
    named = [c for c in named if c not in (GHOST_ELSEWHERE, NO_GHOST)]
    classes = named + [GHOST_ELSEWHERE, NO_GHOST]
    out = []
    for name, mode, got in rows:
        by_ghosts = drivers[name]["by_ghosts"]
        policy = mode == "on" and name != "fooled-expert"  # the fooled expert's own row is the reference
        chance = chance_counts(by_ghosts.get("none"), by_ghosts.get("on")) if policy else None
        cells = []
        for c in classes:
            n = int(got.get(c, 0))
            ref = (fooled or {}).get(c) if policy and c in named else None  # what the fooled expert reacts to
            extra = ([f"{n / ref:.0%}"] if ref else []) + ([f"{chance.get(c, 0.0):.1f} by chance"] if chance else [])
            cells.append(f"{n} ({'; '.join(extra)})" if extra else str(n))
        out.append([name, mode, str(int(sum(got.values()))), _age_cell(drivers[name]["by_ghosts"][mode])] + cells)
    seen = ("; the fooled expert's egos had each kind of ghost in their path for "
            + ", ".join(f"`{c}` {exposure[c]:.1%}" for c in named if c in exposure) + " of their steps") if exposure else ""
    head = (["driver", "ghosts", "phantom brakes", "ghost's age at the brake [s]"]
            + [f"`{c}`" if "/" in c else c for c in classes])
    return ["", "**Which ghosts the phantom brakes come with.** Each phantom brake is put down to the ghost in the "
            "ego's path at the command that began it (the one the expert would follow were it real: the nearest "
            "in its corridor within its look-ahead), by the ghost's `kind/placement`; else to ghosts in view "
            "elsewhere, or to none (over-braking). In brackets, with ghosts: the count over the fooled expert's "
            "in that class of ghost in the path, which the same ghosts fool as a real car would, and the "
            "count by chance: the driver's phantom brakes per step without ghosts times its steps with ghosts in "
            f"which that class is what a brake would be put down to (as if its over-braking ignored the ghosts){seen}. "
            "The ghost's age at the brake: the time from the birth of the ghost in the path to the command that "
            "began the brake, median [25 %, 75 %] over the brakes put down to one, and the share within "
            f"{doc.get('settings', {}).get('metrics', {}).get('new_ghost', MetricsConfig.new_ghost):g} s of its birth "
            "(\"new\": the ghost had just appeared).",
            "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)] + ["| " + " | ".join(r) + " |" for r in out]


def _age_cell(r: Any) -> str:
    """A row's ``phantom_ghost_age`` as "median [p25, p75], x % new (n)"; "–" where it has none (a file
    of before the figure, no brake put down to a ghost in the path, or an odd one)."""
    a = r.get("phantom_ghost_age") if isinstance(r, dict) else None
    keys = ("n", "p25", "p50", "p75", "new_share")
    if not isinstance(a, dict) or not all(_number(a, k) is not None for k in keys):
        return "–"
    return f"{a['p50']:.1f} [{a['p25']:.1f}, {a['p75']:.1f}], {a['new_share']:.0%} new ({int(a['n'])})"


def _braking_row(name: str, mode: str, r: dict) -> list[str]:
    an = r["at_fault_anatomy"]
    n = int(an["n"])

    def part(key):
        return f"{int(an[key])}/{n}" if n else "–"
    return [name, mode, _f(r["hard_brakes_per_100km"], ".1f"), _f(r["hard_brake_manoeuvres_per_100km"], ".1f"),
            _f(r["hard_brakes_expert_hard_share"], ".0%"), str(n), part("expert_hard"),
            _f(an["median_warning_s"], ".1f"), part("driver_hard"),
            f"{int(an['lead_seen'])}/{int(an['lead_known'])}" if an["lead_known"] else "–",
            part("victim_ahead") if "victim_ahead" in an else "–", _f(an["median_closing"], ".1f"),
            f"{int(an['ghost_seen'])}, {int(an['ghost_in_path'])} of {int(an['ghost_known'])}"
            + (f" (all steps: {r['ghost_before_share']:.0%}, {r['ghost_in_path_before_share']:.0%})"
               if isinstance(r.get("ghost_before_share"), float) and isinstance(r.get("ghost_in_path_before_share"), float)
               else "") if n and an.get("ghost_known") else "–"]


def _ratio(x: float | None, ref: float | None, fmt: str) -> str:
    return format(x / ref, fmt) if x is not None and ref else "–"


def dagger_of(d: Any) -> tuple[str, int, float] | None:
    """(model, round, β) of a closed-loop driver entry that is a policy with a known DAgger round; None
    otherwise, also for an entry of a hand-edited or older file whose fields are of the wrong kind."""
    if not isinstance(d, dict) or d.get("kind") != "policy" or not isinstance(d.get("model"), str):
        return None
    rnd = d.get("dagger")
    if not isinstance(rnd, dict):
        return None
    k, beta = rnd.get("round"), rnd.get("beta")
    if (isinstance(k, bool) or not isinstance(k, int) or isinstance(beta, bool) or not isinstance(beta, (int, float))
            or not isinstance(d.get("by_ghosts"), dict)):
        return None
    return d["model"], k, float(beta)


def _rate(r: dict, key: str) -> float | None:
    x = r.get(key)
    return float(x) if isinstance(x, (int, float)) and not isinstance(x, bool) else None


def interval(r: dict, key: str) -> list[float] | None:
    """The row's 95 % interval of ``key`` ([lo, hi]), or None (none recorded, or not two numbers)."""
    ci = r.get("ci")
    ci = ci.get(key) if isinstance(ci, dict) else None
    return ci if isinstance(ci, list) and len(ci) == 2 and all(isinstance(c, (int, float)) for c in ci) else None


def dagger_markdown(doc: dict) -> list[str]:
    """"Before and after DAgger": per model and ghost setting, one row per driven run (named as the driver, so
    two runs of one round, e.g. a sweep of a setting, stay apart) by the DAgger round it was trained through
    (``drivers[name]["dagger"]``, 0 = offline); empty unless a run of round >= 1
    was driven. The hard brakes are also given as a multiple of the expert's, the phantom brakes as a
    share of the fooled expert's with ghosts (the references of the DAgger issue's targets)."""
    drivers = doc["drivers"]
    policies = [(*got, name, d) for name, d in drivers.items() if (got := dagger_of(d)) is not None]
    if not any(k >= 1 for _, k, _, _, _ in policies):
        return []
    expert = drivers.get("expert", {}).get("by_ghosts", {})
    hard_ref = {mode: _rate(r, "hard_brakes_per_100km") for mode, r in expert.items() if isinstance(r, dict)}
    fooled_on = drivers.get("fooled-expert", {}).get("by_ghosts", {}).get("on", {})
    fooled = _rate(fooled_on, "phantom_brakes_per_100km") if isinstance(fooled_on, dict) else None
    head = ["driver", "ghosts", "DAgger round (β)", "at-fault collisions /100 km", "hard brakes /100 km",
            "× the expert's", "phantom brakes /100 km", "share of the fooled expert's", "mean abs(action − expert)"]
    rows = []
    for model in sorted({m for m, _, _, _, _ in policies}):
        mine = sorted((p for p in policies if p[0] == model), key=lambda p: (p[1], p[3]))
        for mode in ("none", "on"):
            for _, k, beta, name, d in mine:
                r = d["by_ghosts"].get(mode)
                if not isinstance(r, dict):
                    continue
                hard, phantom = _rate(r, "hard_brakes_per_100km"), _rate(r, "phantom_brakes_per_100km")
                rows.append([name, mode, f"{k} ({beta:g})" if k else "0 (offline)",
                             _ci(_rate(r, "at_fault_per_100km"), interval(r, "at_fault_per_100km")),
                             _ci(hard, interval(r, "hard_brakes_per_100km")), _ratio(hard, hard_ref.get(mode), ".2f"),
                             _ci(phantom, interval(r, "phantom_brakes_per_100km")), _ratio(phantom, fooled, ".0%"),
                             _f(_rate(r, "action_error"), ".3f")])
    ref = (f"the expert's hard brakes: {_f(hard_ref.get('none'), '.1f')} /100 km without ghosts and "
           f"{_f(hard_ref.get('on'), '.1f')} with them; the fooled expert's phantom brakes with ghosts: "
           f"{_f(fooled, '.1f')} /100 km")
    return ["", "### Before and after DAgger", "",
            "Each driven run at the DAgger round its training data went through (the last `rollout.round` in "
            "its dataset's manifest; 0: trained offline on the expert's states only; β: the expert's share of that "
            f"round's rollouts). References: {ref}.", "",
            "| " + " | ".join(head) + " |", "|" + "---|" * len(head)] + ["| " + " | ".join(r) + " |" for r in rows]
