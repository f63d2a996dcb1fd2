"""The report's numbers, as pure functions of joined predictions: the paper's Tables I-IV and ablation
figure, the checks of its claims, and what the paper does not report (ghost-relevant subsets, the paired
ghost effect, phantom brakes, ghost detection, sensitivity to D, spread across seeds).

Every mAcc cell carries its sample count and a 95 % bootstrap confidence interval resampled **by
scene** (the N_g variants of a scene and its consecutive frames are not independent samples): mAcc is
the mean over samples of a per-sample score (the share of the thresholds Gamma its summed error is
below), so a bootstrap replicate is the ratio of resampled per-scene sums. The resampling is seeded by
the cell's name: the same predictions give the same intervals, byte for byte.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field

import numpy as np

from .errors import ConfigError
from .evaluation import ACTIONS, Predictions
from .metrics import THRESHOLDS, auroc

BOOTSTRAP = 1000  # [replicates] of every confidence interval
HARD_BRAKE = 0.5  # [-] a brake of at least this is a hard brake (rlrn_data.agents.tracking.HARD_BRAKE)
PHANTOM_BRAKE = (HARD_BRAKE, 0.05)  # a phantom brake: the model brakes at least 0.5 while the expert brakes below 0.05
MB_RISE = 0.005  # [-] mB "rises" when it grows by more than this, with a 95 % interval above 0
MAIN_MODELS = ("baseline", "cil-net", "rlrn-s", "rlrn-t")  # the rows of the paper's tables
ABLATIONS = ("rlrn-wo-c", "rlrn-wo-r", "rlrn-f")
NULL_MODEL = "ego-history"

# the paper's numbers (Section VI), printed beside ours
PAPER_TABLE1 = {  # mAcc on H = {N_g | 1, 2} per N_v = 1..6
    "baseline": (0.3133, 0.4200, 0.3256, 0.3593, 0.3203, 0.5253),
    "cil-net": (0.3577, 0.4850, 0.4603, 0.4651, 0.4790, 0.3770),
    "rlrn-s": (0.3743, 0.4687, 0.5220, 0.5633, 0.5736, 0.6336),
    "rlrn-t": (0.4536, 0.5538, 0.6212, 0.6420, 0.6691, 0.6728),
}
PAPER_TABLE2_MCE = {  # mCE on H = {N_g | 1, 2} relative to Baseline, N_v = 1, 2, 4, 5, 6
    "baseline": (1.0, 1.0, 1.0, 1.0, 1.0),
    "cil-net": (0.9377, 0.8882, 0.8348, 0.7663, 1.3124),
    "rlrn-s": (0.9111, 0.9161, 0.6813, 0.6272, 0.7718),
    "rlrn-t": (0.7977, 0.7697, 0.5586, 0.4868, 0.6891),
}
PAPER_TABLE3 = {  # mAcc at N_v = 3 then 4, N_g = 0, 1, 2 each
    "baseline": (0.7167, 0.3279, 0.3233, 0.7563, 0.3581, 0.3604),
    "cil-net": (0.5040, 0.5081, 0.4127, 0.5227, 0.5227, 0.4075),
    "rlrn-s": (0.5163, 0.5133, 0.5307, 0.5714, 0.5693, 0.5573),
    "rlrn-t": (0.5720, 0.6696, 0.5727, 0.5953, 0.6798, 0.6041),
}
PAPER_TABLE4 = {  # N_v = 3: (mA, mB) at N_g = 0 then at N_g = 1
    "baseline": ((0.4481, 0.1278), (0.39, 0.1406)),
    "cil-net": ((0.5295, 0.1625), (0.4932, 0.2052)),
    "rlrn-s": ((0.4701, 0.1268), (0.4616, 0.1257)),
    "rlrn-t": ((0.4730, 0.1248), (0.4648, 0.1223)),
}


@dataclass(frozen=True)
class Scored:
    """Predictions of one run with what the tables need per sample.

    Shapes (n,): score the per-sample mAcc score; relevant the ghost-relevance of the sample;
    scene_relevant the relevance of the scene's N_g = 2 variant at the same N_v (False if none);
    placements, kinds: per sample, the placements and kinds of its ghosts; ghost_score, is_ghost, agent
    placements, agent kinds, close_ahead: per sample, one entry per agent (ego first), for the ghost detection
    (close_ahead: the agent sits just ahead of the ego in its lane, ``rlrn_data.reader.close_ahead_flags``;
    empty where unknown)."""

    p: Predictions
    score: np.ndarray
    relevant: np.ndarray
    scene_relevant: np.ndarray
    placements: list
    kinds: list
    ghost_score: list = field(default_factory=list)
    is_ghost: list = field(default_factory=list)
    agent_placement: list = field(default_factory=list)
    agent_kind: list = field(default_factory=list)
    close_ahead: list = field(default_factory=list)


def sample_scores(pred: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Per sample, the share of the thresholds Gamma its summed absolute error is below; their mean
    over samples is mAcc. Shapes: (n, 3), (n, 3) -> (n,)."""
    err = np.abs(pred - target).sum(1)
    return np.mean([err < t for t in THRESHOLDS], axis=0)


def score(p: Predictions, agent_placement: list, agent_kind: list, ghost_score: list | None = None,
          is_ghost: list | None = None, close_ahead: list | None = None) -> Scored:
    """Join ``p`` with the dataset's per-agent ghost placements and kinds (lists aligned with the rows), and
    which agents sit close ahead of the ego."""
    relevant = p.relevant
    key = {(s, k, g): i for i, (s, k, g) in enumerate(zip(p.scene_id, p.n_normal, p.n_ghost))}
    scene_rel = np.array([relevant[key[(s, k, 2)]] if (s, k, 2) in key else False
                          for s, k in zip(p.scene_id, p.n_normal)], bool)
    placements = [[x for x in row if x] for row in agent_placement]
    kinds = [[x for x in row if x] for row in agent_kind]
    return Scored(p, sample_scores(p.pred, p.target), relevant, scene_rel, placements, kinds,
                  ghost_score or [], is_ghost or [], agent_placement, agent_kind, close_ahead or [])


def _rng(name: str) -> np.random.Generator:
    return np.random.default_rng(int.from_bytes(hashlib.sha256(name.encode()).digest()[:8], "little"))


def bootstrap_mean(values: np.ndarray, groups: np.ndarray, name: str, replicates: int = BOOTSTRAP
                   ) -> tuple[float, float]:
    """95 % interval of the mean of ``values`` with whole groups (scenes) resampled. Shapes: (n,), (n,)."""
    _, inv = np.unique(groups, return_inverse=True)
    sums = np.bincount(inv, weights=values)
    counts = np.bincount(inv).astype(np.float64)
    if len(sums) < 2:
        m = float(sums.sum() / counts.sum())
        return m, m
    idx = _rng(name).integers(0, len(sums), (replicates, len(sums)))
    est = sums[idx].sum(1) / counts[idx].sum(1)
    lo, hi = np.quantile(est, [0.025, 0.975])
    return float(lo), float(hi)


def cell(s: Scored, mask: np.ndarray, name: str) -> dict:
    """mAcc of the samples ``mask`` with its count and bootstrap interval (None where empty)."""
    n = int(mask.sum())
    if n == 0:
        return {"mAcc": None, "n": 0, "ci": None}
    lo, hi = bootstrap_mean(s.score[mask], s.p.scene_id[mask], name)
    return {"mAcc": float(s.score[mask].mean()), "n": n, "ci": [lo, hi],
            "scenes": int(len(np.unique(s.p.scene_id[mask])))}


def rows_at(s: Scored, n_normal: int, n_ghost) -> np.ndarray:
    g = (n_ghost,) if isinstance(n_ghost, int) else tuple(n_ghost)
    return (s.p.n_normal == n_normal) & np.isin(s.p.n_ghost, g)


def mean_ce(err: list[float], err_base: list[float]) -> float | None:
    """mCE over test sets: mean of Err_A / Err_baseline (None where the baseline is perfect)."""
    if any(b <= 0 for b in err_base):
        return None
    return float(np.mean([a / b for a, b in zip(err, err_base)]))


def table1(scored: dict[str, Scored], subset: str = "all") -> dict:
    """mAcc on H = {N_g | 1, 2} per N_v (paper Table I); ``subset`` 'relevant': ghost-relevant samples only."""
    out = {}
    for model, s in scored.items():
        row = {}
        for k in sorted(set(s.p.n_normal.tolist())):
            m = rows_at(s, k, (1, 2)) & (s.relevant if subset == "relevant" else True)
            row[k] = cell(s, m, f"t1/{subset}/{model}/{k}")
        out[model] = row
    return out


def table2(scored: dict[str, Scored], base: str = "baseline") -> dict:
    """mAcc at N_v = 3 on H = {N_g | 1, 2} and mCE per other N_v over h in {N_g = 1, N_g = 2}, relative to
    ``base`` (paper Table II). Empty when the baseline is missing."""
    if base not in scored:
        return {}
    b = scored[base]
    out = {}
    for model, s in scored.items():
        row = {"mAcc_nv3": cell(s, rows_at(s, 3, (1, 2)), f"t2/{model}/3")["mAcc"], "mCE": {}}
        for k in sorted(set(s.p.n_normal.tolist()) - {3}):
            errs, base_errs = [], []
            for g in (1, 2):
                m, mb = rows_at(s, k, g), rows_at(b, k, g)
                if m.any() and mb.any():
                    errs.append(1.0 - float(s.score[m].mean()))
                    base_errs.append(1.0 - float(b.score[mb].mean()))
            row["mCE"][k] = mean_ce(errs, base_errs) if errs else None
        out[model] = row
    return out


def table3(scored: dict[str, Scored], subset: str = "all") -> dict:
    """mAcc for N_v in {3, 4} x N_g in {0, 1, 2} (paper Table III); 'relevant': the ghost-relevant scenes
    (whose N_g = 2 variant the ghosts make relevant), with and without their ghosts."""
    out = {}
    for model, s in scored.items():
        row = {}
        for k in (3, 4):
            for g in (0, 1, 2):
                m = rows_at(s, k, g) & (s.scene_relevant if subset == "relevant" else True)
                row[f"{k}/{g}"] = cell(s, m, f"t3/{subset}/{model}/{k}/{g}")
        out[model] = row
    return out


def table4(scored: dict[str, Scored]) -> dict:
    """mA and mB at N_v = 3 for N_g in {0, 1} (paper Table IV), and the expert's."""
    out = {}
    for model, s in scored.items():
        row = {}
        for g in (0, 1):
            m = rows_at(s, 3, g)
            if m.any():
                row[g] = {"mA": float(s.p.pred[m, 1].mean()), "mB": float(s.p.pred[m, 2].mean()),
                          "expert_mA": float(s.p.target[m, 1].mean()), "expert_mB": float(s.p.target[m, 2].mean()),
                          "n": int(m.sum())}
        out[model] = row
    return out


def paired(s: Scored, n_normal: int, n_ghost: int, name: str) -> dict:
    """The same scenes with N_g = 0 and N_g = ``n_ghost``: the change of each predicted action, and of mB
    with its paired bootstrap interval; per ghost placement and kind of the N_g variant."""
    p = s.p
    key0 = {sc: i for i, sc in enumerate(p.scene_id) if p.n_normal[i] == n_normal and p.n_ghost[i] == 0}
    pairs = [(key0[sc], i) for i, sc in enumerate(p.scene_id)
             if p.n_normal[i] == n_normal and p.n_ghost[i] == n_ghost and sc in key0]
    if not pairs:
        return {"scenes": 0}
    i0, ig = (np.array(x, np.int64) for x in zip(*pairs))
    delta = p.pred[ig] - p.pred[i0]

    def summary(sel: np.ndarray, tag: str) -> dict:
        d = delta[sel]
        lo, hi = bootstrap_mean(d[:, 2], p.scene_id[ig][sel], f"paired/{name}/{tag}")
        return {"scenes": int(sel.sum()), **{f"abs_d_{a}": float(np.abs(d[:, j]).mean()) for j, a in enumerate(ACTIONS)},
                "d_brake": float(d[:, 2].mean()), "d_brake_ci": [lo, hi]}

    out = summary(np.ones(len(ig), bool), "all")
    for key, per in (("placement", s.placements), ("kind", s.kinds)):
        names = sorted({x for i in ig for x in per[i]})
        out[key] = {x: summary(np.array([x in per[i] for i in ig]), f"{key}/{x}") for x in names}
    return out


def _phantom(s: Scored, m: np.ndarray) -> dict:
    model_th, expert_th = PHANTOM_BRAKE
    ph = (s.p.pred[m, 2] >= model_th) & (s.p.target[m, 2] < expert_th)
    return {"rate": float(ph.mean()) if m.any() else None, "n": int(m.sum())}


def phantom_brakes(s: Scored, n_normal: int | None = 3) -> dict:
    """Share of samples where the model brakes (>= 0.5) while the expert does not (< 0.05), per N_g, at one
    N_v (None: every N_v)."""
    out = {}
    for g in sorted(set(s.p.n_ghost.tolist())):
        m = (s.p.n_ghost == g) if n_normal is None else rows_at(s, n_normal, g)
        if m.any():
            out[g] = _phantom(s, m)
    return out


def hard_brakes(s: Scored, n_ghost: int = 0) -> dict:
    """Over the samples with ``n_ghost`` ghosts (every N_v): how many hard brakes (brake >= 0.5) the expert made
    and the model predicted, the recall (the expert's that the model also made) and the precision (the model's
    that the expert also made); None where there is none to divide by."""
    m = s.p.n_ghost == n_ghost
    expert, model = s.p.target[m, 2] >= HARD_BRAKE, s.p.pred[m, 2] >= HARD_BRAKE
    both = int((expert & model).sum())
    return {"expert": int(expert.sum()), "model": int(model.sum()), "both": both, "n": int(m.sum()),
            "recall": both / int(expert.sum()) if expert.any() else None,
            "precision": both / int(model.sum()) if model.any() else None}


def _mask_g(s: Scored, g: int, relevant: bool = False) -> np.ndarray:
    m = s.p.n_ghost == g
    return m & s.scene_relevant if relevant else m


def robustness_checks(main: dict[str, Scored]) -> list[dict]:
    """Does the baseline learn the expert's hard brakes, do ghosts fool it, and does RLRN-T resist them? Each
    check {"check", "required", "value", "holds"} on every N_v of the eval split (the paired change at N_v = 3),
    N_g 0 -> 2; holds None where a model was not trained or a figure has no samples."""
    out = []

    def add(check: str, required: str, value: float | None, ok) -> None:
        out.append({"check": check, "required": required, "value": value,
                    "holds": None if value is None else bool(ok(value))})

    base, rlrn = main.get("baseline"), main.get("rlrn-t")
    if base is not None:
        hb = hard_brakes(base, 0)
        add("baseline, clean: hard-brake recall (brake >= 0.5 where the expert's is)", ">= 0.6", hb["recall"],
            lambda v: v >= 0.6)
        add("baseline, clean: hard-brake precision (the expert's brake >= 0.5 where the model's is)", ">= 0.6",
            hb["precision"], lambda v: v >= 0.6)
        for relevant, need in ((False, 0.10), (True, 0.25)):
            c0 = cell(base, _mask_g(base, 0, relevant), f"check/base/0/{relevant}")["mAcc"]
            c2 = cell(base, _mask_g(base, 2, relevant), f"check/base/2/{relevant}")["mAcc"]
            add(f"baseline: mAcc falls from N_g = 0 to 2{' on ghost-relevant scenes' if relevant else ''}",
                f">= {need:.2f}", None if c0 is None or c2 is None else c0 - c2, lambda v, n=need: v >= n)
        pe = paired(base, 3, 2, "check/base/paired")
        add("baseline: paired mean |d brake|, N_v = 3, N_g 0 -> 2", ">= 0.05",
            pe.get("abs_d_brake") if pe.get("scenes") else None, lambda v: v >= 0.05)
        ph_base = _phantom(base, _mask_g(base, 2))["rate"]
        add("baseline: phantom-brake rate at N_g = 2 (brake >= 0.5 where the expert's < 0.05)", ">= 0.05", ph_base,
            lambda v: v >= 0.05)
    if rlrn is not None:
        c0 = cell(rlrn, _mask_g(rlrn, 0), "check/rlrn/0")["mAcc"]
        c2 = cell(rlrn, _mask_g(rlrn, 2), "check/rlrn/2")["mAcc"]
        add("rlrn-t: mAcc at N_g = 2 over its clean mAcc", ">= 0.90", None if c0 is None or c2 is None else c2 / c0,
            lambda v: v >= 0.9)
        if base is not None:
            b2 = cell(base, _mask_g(base, 2), "check/base/2/False")["mAcc"]
            add("rlrn-t minus baseline: mAcc at N_g = 2", ">= 0.05", None if c2 is None or b2 is None else c2 - b2,
                lambda v: v >= 0.05)
            ph = _phantom(rlrn, _mask_g(rlrn, 2))["rate"]
            add("rlrn-t: phantom-brake rate at N_g = 2 over the baseline's", "<= 1/3",
                None if ph is None or not ph_base else ph / ph_base, lambda v: v <= 1 / 3)
    return out


def ghost_detection(s: Scored) -> dict | None:
    """Per-agent AUROC of the ghost score: ghosts against real non-ego agents, overall and per placement
    and kind (ghosts of that placement against every real agent), and ``close_ahead``: the ghosts against
    the real agents among those just ahead of the ego in its lane, where a policy must brake for a real car
    and not for a ghost (None where the agents' positions were not given). None without scores."""
    if not s.ghost_score or all(g is None for g in s.ghost_score):
        return None
    scores, ghost, place, kind, close = [], [], [], [], []
    for i, (sc, gh, pl, kd) in enumerate(zip(s.ghost_score, s.is_ghost, s.agent_placement, s.agent_kind)):
        if sc is None:
            continue
        scores += list(sc[1:])
        ghost += list(gh[1:])
        place += list(pl[1:])
        kind += list(kd[1:])
        close += list(s.close_ahead[i][1:]) if s.close_ahead else [False] * (len(sc) - 1)
    scores, ghost = np.asarray(scores, np.float64), np.asarray(ghost, bool)
    place, kind, close = np.asarray(place), np.asarray(kind), np.asarray(close, bool)
    out = {"auroc": auroc(scores, ghost), "ghosts": int(ghost.sum()), "real": int((~ghost).sum()),
           "placement": {}, "kind": {}, "close_ahead": None}
    for key, arr in (("placement", place), ("kind", kind)):
        for name in sorted(set(arr[ghost].tolist())):
            sel = ~ghost | (arr == name)
            out[key][name] = {"auroc": auroc(scores[sel], ghost[sel]), "ghosts": int((arr == name).sum())}
    if s.close_ahead:
        out["close_ahead"] = {"auroc": auroc(scores[close], ghost[close]), "ghosts": int((close & ghost).sum()),
                              "real": int((close & ~ghost).sum())}
    return out


# -- rlrn-train ghost-effect: the quick look of one N_v --------------------------------------------------


def ghost_effect(p: Predictions, n_normal: int = 3, relevant_ghosts: int = 2) -> dict:
    """For one model at one N_v: mAcc (with its interval) and mB per N_g; mAcc on the ghost-relevant
    scenes (whose N_g = ``relevant_ghosts`` variant is relevant) with and without their ghosts; and the
    paired change of each predicted action between N_g = 0 and N_g = ``relevant_ghosts``. The N_g variants
    of a scene share its normal agents and its label, so the paired difference is what the ghosts alone did."""
    s = score(p, [[] for _ in p.sample_id], [[] for _ in p.sample_id])
    at = p.n_normal == n_normal
    if not at.any():
        raise ConfigError(f"{p.path}: no samples with n_normal = {n_normal} (has: "
                          f"{sorted(set(p.n_normal.tolist()))})")
    out: dict = {"model": p.model, "n_normal": n_normal, "by_n_ghost": {}}
    for g in sorted(set(p.n_ghost[at].tolist())):
        m = rows_at(s, n_normal, g)
        out["by_n_ghost"][g] = {**cell(s, m, f"ge/{p.model}/{g}"), "mB": float(p.pred[m, 2].mean()),
                                "expert_mB": float(p.target[m, 2].mean())}
    out["relevant"] = {"ghosts": relevant_ghosts,
                       "clean": cell(s, rows_at(s, n_normal, 0) & s.scene_relevant, f"ge/{p.model}/rel0"),
                       "ghosts_in": cell(s, rows_at(s, n_normal, relevant_ghosts) & s.scene_relevant, f"ge/{p.model}/rel")}
    out["paired"] = paired(s, n_normal, relevant_ghosts, f"ge/{p.model}")
    return out


def format_ghost_effect(rows: list[dict]) -> str:
    """A plain-text table of :func:`ghost_effect` results, one line per model."""
    if not rows:
        return "(no predictions)"
    gs = sorted({g for r in rows for g in r["by_n_ghost"]})
    head = ["model".ljust(12)] + [f"mAcc g={g}" for g in gs] + [f"mB g={g}" for g in gs]
    head += ["relevant g=0 -> g=2 (scenes)", "paired |d steer| |d throttle| |d brake|"]
    lines = ["  ".join(head)]
    for r in rows:
        cells = [r["model"].ljust(12)]
        cells += [f"{r['by_n_ghost'][g]['mAcc']:8.3f}" if g in r["by_n_ghost"] else " " * 8 for g in gs]
        cells += [f"{r['by_n_ghost'][g]['mB']:6.3f}" if g in r["by_n_ghost"] else " " * 6 for g in gs]
        rel = r["relevant"]
        cells.append(f"{rel['clean']['mAcc']:.3f} -> {rel['ghosts_in']['mAcc']:.3f} ({rel['clean']['n']})"
                     if rel["clean"]["n"] else "-")
        d = r["paired"]
        cells.append(f"{d['abs_d_steer']:.3f} {d['abs_d_throttle']:.3f} {d['abs_d_brake']:.3f} "
                     f"({d['scenes']} scenes)" if d.get("scenes") else "-")
        lines.append("  ".join(cells))
    expert = rows[0]["by_n_ghost"]
    lines.append("expert mB: " + ", ".join(f"g={g} {expert[g]['expert_mB']:.3f}" for g in gs if g in expert))
    return "\n".join(lines)


# -- the paper's claims ---------------------------------------------------------------------------------


def _val(c: dict | None) -> float | None:
    return None if c is None else c.get("mAcc")


def claims(t1: dict, t3: dict, t4_paired: dict, ablation: dict) -> list[dict]:
    """The four claims of the paper's Section VI, each judged on our numbers: holds / does not hold.

    ``t4_paired``: model -> paired(N_v = 3, N_g = 1) (its mB change with a paired interval);
    ``ablation``: table1 rows of rlrn-t and its ablations. A model that was not trained makes its claim
    "not checked"."""
    out = []
    rivals = [m for m in ("baseline", "cil-net", "rlrn-s") if m in t1]
    if "rlrn-t" in t1 and rivals:
        worse = []
        for k, c in t1["rlrn-t"].items():
            best_other = max(rivals, key=lambda m: _val(t1[m].get(k)) or -1)
            if (_val(c) or -1) < (_val(t1[best_other].get(k)) or -1):
                worse.append(f"N_v={k}: {best_other} {_val(t1[best_other][k]):.3f} > rlrn-t {_val(c):.3f}")
        absent = [m for m in ("baseline", "cil-net", "rlrn-s") if m not in t1]
        out.append({"claim": "RLRN-T is best on ghost data (N_g in {1, 2}) at every N_v", "holds": not worse,
                    "numbers": ("; ".join(worse) or ", ".join(f"N_v={k}: {_val(c):.3f}" for k, c in t1["rlrn-t"].items()))
                    + (f"; not trained: {', '.join(absent)}" if absent else "")})
    else:
        out.append({"claim": "RLRN-T is best on ghost data (N_g in {1, 2}) at every N_v", "holds": None,
                    "numbers": "not checked: rlrn-t or its rivals were not trained"})
    if "baseline" in t3 and len(t3) > 1:
        best_clean, notes = True, []
        for k in (3, 4):
            vals = {m: _val(t3[m].get(f"{k}/0")) for m in t3 if m != NULL_MODEL}
            vals = {m: v for m, v in vals.items() if v is not None}
            if vals and max(vals, key=vals.get) != "baseline":
                best_clean = False
                top = max(vals, key=vals.get)
                notes.append(f"N_v={k}, N_g=0: {top} {vals[top]:.3f} > baseline {vals.get('baseline', float('nan')):.3f}")
        clean, ghost = _val(t3["baseline"].get("3/0")), _val(t3["baseline"].get("3/2"))
        collapse = clean is not None and ghost is not None and ghost <= 0.8 * clean
        notes.append(f"baseline at N_v=3: {clean:.3f} clean -> {ghost:.3f} with 2 ghosts "
                     f"({(ghost - clean) / clean:+.0%}; 'collapses' = loses >= 20 %)" if clean and ghost is not None else "")
        out.append({"claim": "Baseline is best on clean data, and collapses under ghosts",
                    "holds": best_clean and collapse, "numbers": "; ".join(n for n in notes if n)})
    else:
        out.append({"claim": "Baseline is best on clean data, and collapses under ghosts", "holds": None,
                    "numbers": "not checked: baseline or the others were not trained"})
    rises = {m: t4_paired[m] for m in ("baseline", "cil-net") if m in t4_paired and t4_paired[m].get("scenes")}
    flat = {m: t4_paired[m] for m in ("rlrn-s", "rlrn-t") if m in t4_paired and t4_paired[m].get("scenes")}
    claim = (f"The mB of Baseline and CIL-Net rises with ghosts, RLRN's does not (N_v=3, N_g 0 -> 1, paired by "
             f"scene; rises = more than {MB_RISE} with its 95 % interval above 0)")
    if rises and flat:
        rose = {m: v["d_brake"] > MB_RISE and v["d_brake_ci"][0] > 0 for m, v in {**rises, **flat}.items()}
        nums = "; ".join(f"{m}: mB {v['d_brake']:+.4f} [{v['d_brake_ci'][0]:+.4f}, {v['d_brake_ci'][1]:+.4f}]"
                         f" {'rises' if rose[m] else 'does not rise'}" for m, v in {**rises, **flat}.items())
        absent = [m for m in ("baseline", "cil-net", "rlrn-s", "rlrn-t") if m not in rises and m not in flat]
        out.append({"claim": claim, "holds": all(rose[m] for m in rises) and not any(rose[m] for m in flat),
                    "numbers": nums + (f"; not trained: {', '.join(absent)}" if absent else "")})
    else:
        out.append({"claim": claim, "holds": None, "numbers": "not checked: a model was not trained"})
    abl = [m for m in ABLATIONS if m in ablation]
    if "rlrn-t" in ablation and abl:
        above = [f"{m} N_v={k}: {_val(c):.3f} >= rlrn-t {_val(ablation['rlrn-t'][k]):.3f}"
                 for m in abl for k, c in ablation[m].items()
                 if _val(c) is not None and _val(ablation["rlrn-t"].get(k)) is not None
                 and _val(c) >= _val(ablation["rlrn-t"][k])]
        out.append({"claim": "Every ablation scores below the full model (N_g in {1, 2}, every N_v)",
                    "holds": not above, "numbers": "; ".join(above) or "every ablation below rlrn-t at every N_v"})
    else:
        out.append({"claim": "Every ablation scores below the full model", "holds": None,
                    "numbers": "not checked: rlrn-t or its ablations were not trained"})
    return out
