"""The report's and the runs' figures, drawn with matplotlib (headless, Agg), written as PNG without
metadata so that the same numbers give the same bytes."""

from __future__ import annotations

import io
import pathlib
from typing import Mapping, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402
import numpy as np  # noqa: E402

from rlrn_common.files import write_atomic  # noqa: E402

from .closed_loop import dagger_of, interval  # noqa: E402

_PNG = {"Software": None}  # no version string: byte-identical output


def _save(fig, path: pathlib.Path) -> None:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100, metadata=_PNG)
    plt.close(fig)
    write_atomic(pathlib.Path(path), buf.getvalue())


def ablation_figure(rows: Mapping[str, Mapping[int, dict]], path: pathlib.Path) -> None:
    """mAcc (with its 95 % interval) against N_v, one line per model (the paper's ablation figure)."""
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for model, row in rows.items():
        ks = sorted(k for k, c in row.items() if c.get("mAcc") is not None)
        if not ks:
            continue
        y = np.array([row[k]["mAcc"] for k in ks])
        lo = np.array([row[k]["ci"][0] for k in ks])
        hi = np.array([row[k]["ci"][1] for k in ks])
        ax.errorbar(ks, y, yerr=[y - lo, hi - y], marker="o", capsize=3, label=model)
    ax.set_xlabel("N_v (normal vehicles)")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_ylabel("mAcc on N_g in {1, 2}")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    _save(fig, path)


def ghost_score_figure(scores: Mapping[str, tuple[np.ndarray, np.ndarray]], path: pathlib.Path) -> None:
    """Histograms of the ghost score of real agents and of ghosts, one panel per model.
    ``scores``: model -> (scores (M,), is_ghost (M,) bool)."""
    n = max(len(scores), 1)
    fig, axes = plt.subplots(1, n, figsize=(3.2 * n, 3.0), squeeze=False)
    bins = np.linspace(0.0, 1.0, 26)
    for ax, (model, (s, g)) in zip(axes[0], scores.items()):
        ax.hist(s[~g], bins=bins, density=True, alpha=0.6, label="real")
        ax.hist(s[g], bins=bins, density=True, alpha=0.6, label="ghost")
        ax.set_title(model)
        ax.set_xlabel("ghost score")
    axes[0][0].set_ylabel("density")
    axes[0][0].legend()
    fig.tight_layout()
    _save(fig, path)


def training_curves(history: Sequence[dict], stages: Mapping[str, Sequence[float]], path: pathlib.Path,
                    title: str = "") -> None:
    """Every stage of a run: the pre-training losses per epoch (stages 1-3), then the imitation loss
    (train, validation) and the validation mAcc per epoch (stage 4), best epoch marked."""
    fig, (pre, imi, acc) = plt.subplots(1, 3, figsize=(12.0, 3.6))
    for name, losses in stages.items():
        if losses:
            pre.plot(np.arange(1, len(losses) + 1), losses, marker="o", label=name)
    pre.set_title("stages 1-3: pre-training loss")
    pre.set_xlabel("epoch")
    if stages:
        pre.legend()
    epochs = [r["epoch"] for r in history]
    for key, label in (("train_loss", "train"), ("val_loss", "validation")):
        vals = [r.get(key) for r in history]
        if any(v is not None for v in vals):
            imi.plot(epochs, vals, marker="o", label=label)
    imi.set_title("stage 4: imitation loss L")
    imi.set_xlabel("epoch")
    if history:
        imi.legend()
        best = min(history, key=lambda r: r.get("val_loss", float("inf")))
        imi.axvline(best["epoch"], color="grey", ls=":", lw=1)
    if any(r.get("val_mAcc") is not None for r in history):
        acc.plot(epochs, [r.get("val_mAcc") for r in history], marker="o", color="tab:green")
    acc.set_title("stage 4: validation mAcc")
    acc.set_xlabel("epoch")
    for ax in (pre, imi, acc):
        ax.grid(alpha=0.3)
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    _save(fig, path)


def _dagger_paths(ax, drivers: Mapping[str, dict]) -> None:
    """Join the rounds of each model and ghost setting (``drivers[name]["dagger"]["round"]``) in order."""
    paths: dict[tuple[str, str], list[tuple[int, float, float]]] = {}
    for d in drivers.values():
        got = dagger_of(d)  # None also for an entry of the wrong kind in a kept, hand-edited file
        if got is None:
            continue
        for mode, r in d["by_ghosts"].items():
            x, y = (r.get("at_fault_per_100km"), r.get("phantom_brakes_per_100km")) if isinstance(r, dict) else (None,) * 2
            if isinstance(x, (int, float)) and isinstance(y, (int, float)):
                paths.setdefault((got[0], mode), []).append((got[1], float(x), float(y)))
    for points in paths.values():
        if len({k for k, _, _ in points}) < 2:
            continue
        points.sort()
        ax.plot([x for _, x, _ in points], [y for _, _, y in points], color="0.6", linestyle=":", linewidth=1)
        for k, x, y in points:
            ax.annotate(f"r{k}", (x, y), textcoords="offset points", xytext=(4, 4), fontsize=6)


def closed_loop_figure(drivers: Mapping[str, dict], path: pathlib.Path) -> bool:
    """Phantom brakes against at-fault collisions per 100 km, one point (with its 95 % intervals by
    episode bootstrap) per driver and ghost setting of a closed-loop document's ``drivers``; a DAgger run
    (``<model> (round-k)``) is one point per round, and the rounds of one model and ghost setting are joined
    in their order (a dotted path, each point marked ``rK``). False (nothing drawn) without a rate to show."""
    points = [(f"{name}, ghosts {mode}", r) for name, d in drivers.items() for mode, r in d["by_ghosts"].items()
              if r.get("phantom_brakes_per_100km") is not None and r.get("at_fault_per_100km") is not None]
    if not points:
        return False
    fig, ax = plt.subplots(figsize=(7.0, 4.6))
    colours = plt.get_cmap("tab20")  # 20 distinct colours: the default cycle repeats after 10 points
    for i, (label, r) in enumerate(points):
        x, y = r["at_fault_per_100km"], r["phantom_brakes_per_100km"]
        xe, ye = interval(r, "at_fault_per_100km"), interval(r, "phantom_brakes_per_100km")
        ax.errorbar([x], [y], xerr=[[x - xe[0]], [xe[1] - x]] if xe else None,
                    yerr=[[y - ye[0]], [ye[1] - y]] if ye else None, marker="o", capsize=3, label=label,
                    linestyle="none", color=colours(i % 20))
    _dagger_paths(ax, drivers)
    ax.set_xlabel("at-fault collisions per 100 km")
    ax.set_ylabel("phantom brakes per 100 km")
    ax.set_title("Closed loop: braking for ghosts against running into real cars")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    _save(fig, path)
    return True
