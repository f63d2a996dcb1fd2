"""``make demo`` and ``make reproduce``: dataset, models and report in one command, with the time it takes.

Runs the two command lines one stage after the other, as subprocesses (``rlrn-data`` for the dataset,
``rlrn-train`` for the models and the report; nothing of ``rlrn_data`` is imported here), and prints
one line per stage with the time elapsed and an estimate of the time left (from the stages' typical
shares of the whole, rescaled by how fast the finished ones went). Every stage resumes: a dataset
that exists is kept, a finished run is not trained again, predictions are reused by the report.

    python -m rlrn_model.demo                          # make demo: default data, 5 models, quick, rlrn-t at D = 10 m
    python -m rlrn_model.demo --data-preset paper --train-preset paper --models all --seeds 3   # make reproduce
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import time
from pathlib import Path

DEMO_MODELS = ("ego-history", "baseline", "cil-net", "rlrn-s", "rlrn-t")
ALL_MODELS = ("ego-history", "baseline", "rlrn-s", "rlrn-t", "cil-net", "rlrn-wo-c", "rlrn-wo-r", "rlrn-f")
# typical cost of each stage relative to the others (measured on the reference 2-core machine, quick preset)
WEIGHT = {"build": 1.0, "validate": 0.1, "report": 0.6, "ego-history": 0.7, "baseline": 1.0, "rlrn-s": 1.4,
          "rlrn-t": 3.0, "cil-net": 2.4, "rlrn-wo-c": 2.6, "rlrn-wo-r": 2.6, "rlrn-f": 2.4}


def _clock(seconds: float) -> str:
    m, s = divmod(int(round(seconds)), 60)
    h, m = divmod(m, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


def _exe(name: str) -> str:
    beside = Path(sys.executable).with_name(name)
    return str(beside) if beside.exists() else (shutil.which(name) or name)


def stages(args: argparse.Namespace) -> list[tuple[str, str, list[str]]]:
    """(weight key, what, command) of every stage."""
    data = args.data or f"data/{args.data_preset}"
    out = [("build", f"build the {args.data_preset} dataset into {data}",
            [_exe("rlrn-data"), "build", "--preset", args.data_preset, "--out", data]),
           ("validate", f"validate {data}", [_exe("rlrn-data"), "validate", data])]
    models = ALL_MODELS if args.models == ["all"] else args.models
    for seed in range(args.seeds):
        for m in models:
            out.append((m, f"train {m} ({args.train_preset} preset, seed {seed})",
                        [_exe("rlrn-train"), "fit", "--model", m, "--data", data, "--preset", args.train_preset,
                         "--seed", str(seed), "--resume", "--out", args.runs]))
    for d in args.distances:  # rlrn-t at other D: the report's sensitivity to D
        out.append(("rlrn-t", f"train rlrn-t with D = {d:g} m ({args.train_preset} preset)",
                    [_exe("rlrn-train"), "fit", "--model", "rlrn-t", "--data", data, "--preset", args.train_preset,
                     "--resume", "--out", args.runs, "--run-id", f"{args.train_preset}-D{d:g}",
                     "--set", f"model.confidence_range={d:g}", "--set", f"model.relation_range={d:g}"]))
    out.append(("report", "write the report", [_exe("rlrn-train"), "report", "--data", data, "--runs", args.runs,
                                               "--out", args.reports]))
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m rlrn_model.demo", description=__doc__.split("\n\n")[0])
    p.add_argument("--data-preset", default="default", help="dataset preset (default: default)")
    p.add_argument("--data", default=None, help="dataset folder (default: data/<data preset>)")
    p.add_argument("--train-preset", default="quick", help="training preset (default: quick)")
    p.add_argument("--models", nargs="+", default=list(DEMO_MODELS),
                   help=f"models to train, or 'all' (default: {' '.join(DEMO_MODELS)})")
    p.add_argument("--seeds", type=int, default=1, help="seeds per model, 0..N-1 (default: 1)")
    p.add_argument("--distances", type=float, nargs="*", default=None, metavar="D",
                   help="also train rlrn-t with these D [m] for the report's sensitivity to D (default: the paper's "
                        "10 m when the training preset's D is another, else none)")
    p.add_argument("--runs", default="runs", help="folder of the runs (default: runs)")
    p.add_argument("--reports", default="reports", help="folder of the reports (default: reports)")
    args = p.parse_args(argv)
    if args.seeds < 1:
        p.error(f"--seeds {args.seeds}: must be >= 1")
    if args.distances is None:
        from .config import PRESETS

        preset = PRESETS.get(args.train_preset)
        args.distances = [10.0] if preset is not None and preset.model.relation_range != 10.0 else []
    for d in args.distances:
        if not 0 < d < 1e4:
            p.error(f"--distances {d:g}: must be > 0 and < 10000 m")
    plan = stages(args)
    total = sum(WEIGHT.get(k, 1.0) for k, _, _ in plan)
    done_w, t0 = 0.0, time.perf_counter()
    for i, (key, what, cmd) in enumerate(plan, 1):
        elapsed = time.perf_counter() - t0
        left = f", about {_clock(elapsed / done_w * (total - done_w))} left" if done_w else ""
        print(f"[{i}/{len(plan)}] {what} (elapsed {_clock(elapsed)}{left})", file=sys.stderr, flush=True)
        t = time.perf_counter()
        code = subprocess.run(cmd).returncode
        if code != 0:
            print(f"demo: stage {i} ({what}) failed with exit code {code}; run the same command again to resume",
                  file=sys.stderr)
            return code
        done_w += WEIGHT.get(key, 1.0)
        print(f"[{i}/{len(plan)}] done in {_clock(time.perf_counter() - t)}", file=sys.stderr, flush=True)
    print(f"demo: finished in {_clock(time.perf_counter() - t0)}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
