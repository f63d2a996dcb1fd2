"""The loss-curve PNG of a run, drawn with OpenCV (no matplotlib)."""

from __future__ import annotations

import math
import pathlib
from typing import Sequence

import cv2
import numpy as np

from .checkpoint import write_atomic

_COLOURS = {"train": (200, 90, 30), "val": (30, 120, 230)}  # BGR: blue, orange


def draw_loss_curve(history: Sequence[dict], path: pathlib.Path, title: str = "",
                    size: tuple[int, int] = (640, 400)) -> None:
    """Train and validation loss per imitation epoch (log scale when they span a decade), best epoch
    marked. ``history`` rows need ``epoch``, ``train_loss`` and ``val_loss``."""
    w, h = size
    left, right, top, bottom = 70, 20, 36, 44
    img = np.full((h, w, 3), 255, np.uint8)
    series = {k: [(r["epoch"], r[f"{k}_loss"]) for r in history if _finite(r.get(f"{k}_loss"))]
              for k in ("train", "val")}
    values = [v for pts in series.values() for _, v in pts]
    heading = f"{title}: imitation loss L per epoch" if title else "imitation loss L per epoch"
    cv2.putText(img, heading, (left, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.rectangle(img, (left, top), (w - right, h - bottom), (0, 0, 0), 1)
    if values:
        lo, hi = min(values), max(values)
        log = lo > 0 and hi / lo > 10
        f = (lambda v: math.log10(v)) if log else (lambda v: v)
        flo, fhi = f(lo), f(hi)
        if fhi - flo < 1e-12:
            flo, fhi = flo - 0.5, fhi + 0.5
        epochs = [e for pts in series.values() for e, _ in pts]
        e0, e1 = min(epochs), max(max(epochs), min(epochs) + 1)

        def xy(e: float, v: float) -> tuple[int, int]:
            x = left + (e - e0) / (e1 - e0) * (w - right - left)
            y = (h - bottom) - (f(v) - flo) / (fhi - flo) * (h - bottom - top)
            return int(round(x)), int(round(y))

        for i in range(5):  # y ticks
            fv = flo + (fhi - flo) * i / 4
            v = 10 ** fv if log else fv
            _, y = xy(e0, v)
            cv2.putText(img, f"{v:.3g}", (4, y + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.38, (60, 60, 60), 1, cv2.LINE_AA)
            cv2.line(img, (left, y), (w - right, y), (225, 225, 225), 1)
        for e in sorted(set(epochs)):  # x ticks
            x, _ = xy(e, lo)
            cv2.putText(img, str(e), (x - 4, h - bottom + 16), cv2.FONT_HERSHEY_SIMPLEX, 0.38, (60, 60, 60), 1,
                        cv2.LINE_AA)
        for k, pts in series.items():
            if not pts:
                continue
            poly = np.array([xy(e, v) for e, v in pts], np.int32)
            cv2.polylines(img, [poly], False, _COLOURS[k], 2, cv2.LINE_AA)
            for p in poly:
                cv2.circle(img, tuple(int(c) for c in p), 3, _COLOURS[k], -1, cv2.LINE_AA)
        if series["val"]:
            be, bv = min(series["val"], key=lambda p: p[1])
            cv2.circle(img, xy(be, bv), 7, (0, 160, 0), 2, cv2.LINE_AA)
        cv2.putText(img, "epoch", (w // 2 - 20, h - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
        for i, (k, label) in enumerate((("train", "train"), ("val", "validation (o = best)"))):
            y = top + 16 + 16 * i
            cv2.line(img, (w - right - 190, y - 4), (w - right - 170, y - 4), _COLOURS[k], 2)
            cv2.putText(img, label, (w - right - 165, y), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    ok, png = cv2.imencode(".png", img)
    if not ok:  # pragma: no cover - OpenCV always encodes a uint8 image
        raise RuntimeError("OpenCV could not encode the loss curve")
    write_atomic(pathlib.Path(path), png.tobytes())


def _finite(v: object) -> bool:
    return isinstance(v, (int, float)) and math.isfinite(v)
