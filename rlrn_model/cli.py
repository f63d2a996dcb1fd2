"""``rlrn-train``: parse arguments, build objects, call :func:`rlrn_model.train.fit` and
:func:`rlrn_model.predict.predict`.

    rlrn-train fit --model NAME --data DIR [--preset quick] [--resume] [--out runs] [--cache cache]
                   [--seed N] [--device auto] [--run-id ID] [--set KEY=VALUE ...]
    rlrn-train predict --run RUN --data DIR [--split eval] --out preds.parquet [--device auto]
    rlrn-train ghost-effect PREDS.parquet [PREDS.parquet ...] [--n-normal 3] [--json]
    rlrn-train models

Bad input prints one line ``rlrn-train: error: ...`` and exits by kind (:mod:`rlrn_common.cli`): 2 for an
unknown model, preset or setting; 3 for a dataset, run or checkpoint that is missing, corrupt or does
not fit; 1 for a NaN/inf loss; 130 for an interruption (``fit --resume`` continues).
"""

from __future__ import annotations

import argparse
import logging
import os
import pathlib
import shlex
import sys
from typing import Sequence

import signal


def _interrupted_while_starting(signum, frame):  # pragma: no cover - timing-dependent; tried by hand
    """Ctrl-C or SIGTERM while torch is imported (about a second): nothing is started yet, so one line and
    exit 130 at once (a KeyboardInterrupt inside numpy's or torch's imports leaves them half-imported)."""
    os.write(2, b"rlrn-train: interrupted\n")
    os._exit(130)


_STARTING = {sig: signal.signal(sig, _interrupted_while_starting) for sig in (signal.SIGINT, signal.SIGTERM)}

from rlrn_common.cli import add_common_options, one_line_parser, run_cli  # noqa: E402
from rlrn_common.files import json_text  # noqa: E402
from rlrn_data.errors import RlrnDataError  # noqa: E402

from .config import PRESETS, parse_override  # noqa: E402
from .errors import ConfigError, RlrnModelError  # noqa: E402
from .models import MODELS  # noqa: E402

for _sig, _previous in _STARTING.items():  # from here on run_cli turns them into its one line and cleans up
    signal.signal(_sig, _previous)

PROG = "rlrn-train"
VERIFY_HELP = ("do not check the dataset's shards against their sha256 before reading them (for a dataset "
               "that `rlrn-data validate` just passed; the hash costs about 2 %% of the load time)")


def _open_dataset(path: str, verify: bool = True):
    from rlrn_data.reader import open_dataset

    return open_dataset(path, verify=verify)


def cmd_fit(args: argparse.Namespace) -> int:
    from .train import fit

    overrides = dict(parse_override(s) for s in args.set)
    if args.quiet:  # no progress bars (the quick and paper presets show them); an explicit --set wins
        overrides.setdefault("train.progress", False)
    rank = os.environ.get("RANK", "0")
    if args.ddp and rank.strip().isdigit() and int(rank) != 0:  # one rank speaks: the others warn only
        logging.getLogger().setLevel(logging.WARNING)
    record = fit(args.model, _open_dataset(args.data, not args.no_verify), args.preset, out=args.out, cache=args.cache,
                 seed=args.seed, device=args.device, resume=args.resume, run_id=args.run_id, overrides=overrides,
                 ddp=args.ddp)
    if args.ddp and rank.strip().isdigit() and int(rank) != 0:
        return 0
    best = record.get("best", {})
    conf = record.get("stages", {}).get("confidence", {})
    auc, close = conf.get("val_ghost_auroc"), conf.get("val_close_ahead_auroc")
    print(f"{record['run_dir']}: best epoch {best.get('epoch')}, val loss {best.get('val_loss'):.4g}, "
          f"val mAcc {best.get('val_mAcc'):.3f}" + ("" if auc is None else f", ghost AUROC {auc:.3f} (stage 3"
                                                    + ("" if close is None else f"; {close:.3f} close ahead") + ")"))
    return 0


def cmd_predict(args: argparse.Namespace) -> int:
    from .predict import check_predictions_out, predict

    check_predictions_out(args.out, args.force)  # before the dataset is read and checked
    summary = predict(args.run, _open_dataset(args.data, not args.no_verify), split=args.split, out=args.out,
                      batch_size=args.batch_size, device=args.device, force=args.force)
    print(f"{summary['out']}: {summary['rows']} rows from {summary['model_name']} (epoch {summary['epoch']})")
    return 0


def cmd_ghost_effect(args: argparse.Namespace) -> int:
    from .evaluation import load_predictions
    from .tables import format_ghost_effect, ghost_effect

    rows = [ghost_effect(load_predictions(p), n_normal=args.n_normal) for p in args.preds]
    print(json_text(rows) if args.json else format_ghost_effect(rows))
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    from .report import build_report

    path = build_report(_open_dataset(args.data, not args.no_verify), runs_root=args.runs, out_root=args.out,
                        device=args.device, force=args.force)
    print(f"wrote {path}")
    return 0


def cmd_drive(args: argparse.Namespace) -> int:
    from rlrn_data.loop import GhostTrackConfig, LoopConfig

    from .drive import drive, find_run

    runs = list(args.run)
    for m in args.model:
        if m not in MODELS:
            raise ConfigError(f"--model {m!r} is not a registered model (known: {', '.join(MODELS)})")
    if args.model:
        if not args.data:
            raise ConfigError("drive --model needs --data (the dataset the run was trained on)")
        dataset = _open_dataset(args.data, verify=False)
        runs += [find_run(pathlib.Path(args.runs), m, dataset) for m in args.model]
    if not runs and not args.data:
        raise ConfigError("drive needs --run RUN or --model NAME --data DATA (or --data alone: the experts only)")
    loop = LoopConfig(duration=args.duration, egos=args.egos, neighbours=args.neighbours, steer=args.steer,
                      ghosts=GhostTrackConfig(rate=args.ghost_rate, lifetime_median=args.ghost_life))
    path = drive(runs, data=args.data, scenario=args.scenario, ghosts=args.ghosts, episodes=args.episodes,
                 seed=args.seed, loop=loop, out_root=args.out, video_seconds=args.video, device=args.device,
                 progress=not args.quiet, force=args.force)
    table = [line for line in (path.parent / "closed_loop.md").read_text(encoding="utf-8").splitlines()
             if line.startswith("|")]
    print("\n".join([f"wrote {path}", *table]))
    return 0


def cmd_dagger(args: argparse.Namespace) -> int:
    from .dagger import dagger
    from .drive import find_run
    from .own_states import describe

    run = args.run
    if run is None:
        if not args.model or not args.data:
            raise ConfigError("dagger needs --run RUN, or --model NAME --data DATA (its latest run on DATA)")
        if args.model not in MODELS:
            raise ConfigError(f"--model {args.model!r} is not a registered model (known: {', '.join(MODELS)})")
        run = find_run(pathlib.Path(args.runs), args.model, _open_dataset(args.data, verify=False))
    state = dagger(run, args.rounds, beta0=args.beta0, out=args.out, samples=args.samples, workers=args.workers,
                   device=args.device, cache=args.cache, progress=not args.quiet, sample_interval=args.sample_interval,
                   critical_interval=args.critical_interval, rollout_ghosts=args.rollout_ghosts,
                   ghost_rate=args.ghost_rate, ghost_life=args.ghost_life, row_weight=args.row_weight)
    for r in state["rounds"]:
        print(f"round {r['round']}: beta {r['beta']:.3g}, data {r['data']}, run {r['run']}")
        print(f"  the policy that drove it ({r['policy']}), on its rows: {describe(r['policy_on_these_states'])}")
    runs = " ".join(f"--run {shlex.quote(str(p))}" for p in [state["run"], *(r["run"] for r in state["rounds"])])
    print(f"compare the rounds in the loop: rlrn-train drive {runs} --data {shlex.quote(str(state['dataset']))}")
    return 0


def cmd_models(args: argparse.Namespace) -> int:
    for spec in MODELS.values():
        print(f"{spec.name:10s} N_v={list(spec.n_normal)} N_g={list(spec.n_ghost)}  {spec.summary}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = one_line_parser(prog=PROG, description="Train and run the RLRN models on rlrn datasets.")
    sub = p.add_subparsers(dest="command", required=True)

    f = sub.add_parser("fit", help="train a model (stages 1-4) into OUT/MODEL/RUN-ID")
    f.add_argument("--model", required=True, help=f"one of: {', '.join(MODELS)}")
    f.add_argument("--data", required=True, help="dataset written by rlrn-data build: a folder or a URI (s3://bucket/prefix)")
    f.add_argument("--preset", default="quick", help=f"one of: {', '.join(PRESETS)} (default: quick)")
    f.add_argument("--resume", action="store_true", help="continue the run from its last good checkpoint")
    f.add_argument("--out", default="runs", help="folder of the runs (default: runs)")
    f.add_argument("--cache", default="cache", help="folder of the stage 1-2 cache (default: cache)")
    f.add_argument("--seed", type=int, default=None, help="override the preset's seed (default: the preset's, 0)")
    f.add_argument("--device", default="auto", help="auto (CUDA if present, else CPU), cpu, cuda, cuda:N")
    f.add_argument("--run-id", default=None, help="run folder name (default: PRESET-seedN-<dataset hash>)")
    f.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a setting, e.g. train.imitation.epochs=3 (repeatable)")
    f.add_argument("--no-verify", action="store_true", help=VERIFY_HELP)
    f.add_argument("--ddp", action="store_true",
                   help="data-parallel over the processes of torchrun (gloo on CPUs, NCCL on GPUs): e.g. torchrun "
                        "--nproc_per_node 2 $(which rlrn-train) fit --model rlrn-t --data DATA --ddp; the batch size "
                        "is per process (see rlrn_model/distributed.py)")
    f.set_defaults(func=cmd_fit)

    r = sub.add_parser("predict", help="write one row of predictions per sample of a split")
    r.add_argument("--run", required=True, help="run folder (OUT/MODEL/RUN-ID)")
    r.add_argument("--data", required=True, help="dataset folder or URI (s3://bucket/prefix)")
    r.add_argument("--split", default="eval", help="train or eval (default: eval)")
    r.add_argument("--out", required=True, help="Parquet file to write (.parquet; outside dataset folders)")
    r.add_argument("--force", action="store_true", help="replace --out even if it is not an earlier predictions file")
    r.add_argument("--batch-size", type=int, default=256)
    r.add_argument("--device", default="auto")
    r.add_argument("--no-verify", action="store_true", help=VERIFY_HELP)
    r.set_defaults(func=cmd_predict)

    e = sub.add_parser("ghost-effect", help="how much ghosts move each model: mAcc and mB per N_g, on "
                                            "ghost-relevant scenes, and the paired change of its actions",
                       description="Read prediction files of `rlrn-train predict` and print, per model at one "
                                   "N_v, mAcc and mB per N_g, mAcc on the ghost-relevant scenes with and without "
                                   "their ghosts, and the mean change of each action between the N_g = 0 and "
                                   "N_g = 2 variants of the same scenes (see rlrn_model/evaluation.py).")
    e.add_argument("preds", nargs="+", help="prediction files (Parquet) of rlrn-train predict")
    e.add_argument("--n-normal", type=int, default=3, help="N_v of the samples to score (default: 3, the paper's)")
    e.add_argument("--json", action="store_true", help="print JSON instead of a table")
    e.set_defaults(func=cmd_ghost_effect)

    rp = sub.add_parser("report", help="the paper's tables, its claims checked, and the ghost diagnostics, "
                                       "for every model trained on a dataset",
                        description="Evaluate every finished run under RUNS that was trained on DATA (the latest per "
                                    "model; other seeds and rlrn-t's other D as spread and sensitivity) on its eval "
                                    "split, and write OUT/<data folder>/REPORT.md with results.json, CSVs, figures "
                                    "and the predictions used (reused when the run and data are unchanged).")
    rp.add_argument("--data", required=True, help="dataset folder or URI (s3://bucket/prefix)")
    rp.add_argument("--runs", default="runs", help="folder of the runs (default: runs)")
    rp.add_argument("--out", default="reports", help="folder of the reports (default: reports)")
    rp.add_argument("--device", default="auto")
    rp.add_argument("--no-verify", action="store_true", help=VERIFY_HELP)
    rp.add_argument("--force", action="store_true",
                    help="replace what is in OUT/<data folder> even if no earlier report of this dataset wrote it "
                         "(a REPORT.md of yours, the report of another dataset with the same folder name)")
    rp.set_defaults(func=cmd_report)

    d = sub.add_parser("drive", help="closed loop in SUMO: trained policies, the expert and the fooled expert drive "
                                     "on the same seeds and ghost tracks; phantom brakes, collisions, follower TTC",
                       description="Drive each run (and the rule-based expert, and the expert fooled by the ghosts) "
                                   "through the dataset's scenario for --episodes seeds, with and without persistent "
                                   "ghosts, and write OUT/<data folder>/closed_loop.json, closed_loop.md (also put "
                                   "into REPORT.md when there is one) and one MP4 per driver. The loop takes its "
                                   "scenario, expert, ghost and BEV settings from the dataset (default: the run's "
                                   "training dataset). See rlrn_data/loop.py and rlrn_model/drive.py.")
    d.add_argument("--run", action="append", default=[], help="run folder (OUT/MODEL/RUN-ID); repeatable")
    d.add_argument("--model", action="append", default=[],
                   help="the latest finished run of this model trained on --data (repeatable)")
    d.add_argument("--runs", default="runs", help="folder of the runs, for --model (default: runs)")
    d.add_argument("--data", default=None, help="dataset whose settings the loop uses (default: the run's)")
    d.add_argument("--scenario", default=None, help="scenario name or folder instead of the dataset's")
    d.add_argument("--ghosts", default="both", help="none (the clean control), on, or both (default)")
    d.add_argument("--episodes", type=int, default=3, help="seeds per driver and ghost setting (default: 3)")
    d.add_argument("--seed", type=int, default=2001, help="first episode seed (default: 2001)")
    d.add_argument("--egos", type=int, default=1, help="egos the driver drives per episode (default: 1)")
    d.add_argument("--duration", type=float, default=120.0, help="[s] driven per episode (default: 120)")
    d.add_argument("--neighbours", type=int, default=3, help="real neighbours a policy sees (default: 3)")
    d.add_argument("--steer", default="sumo", help="how a policy's steer acts: sumo (lane keeping and SUMO's lane "
                                                   "changes, as for the expert; default) or lanes (the steer asks for "
                                                   "lane changes); see rlrn_data/loop.py")
    d.add_argument("--ghost-rate", type=float, default=0.2, help="[1/s] ghost births per ego (default: 0.2)")
    d.add_argument("--ghost-life", type=float, default=2.0, help="[s] median ghost lifetime (default: 2)")
    d.add_argument("--video", type=float, default=20.0, help="[s] of video per driver (0: none; default: 20)")
    d.add_argument("--out", default="reports", help="folder of the reports (default: reports)")
    d.add_argument("--force", action="store_true",
                   help="replace closed_loop.json, closed_loop.md and drive-*.mp4 in the report folder even if no "
                        "earlier drive wrote them")
    d.add_argument("--device", default="auto")
    d.set_defaults(func=cmd_drive)

    g = sub.add_parser("dagger", help="DAgger rounds: drive the policy mixed with the expert, record the states "
                                      "with the expert's labels, aggregate, retrain (rlrn_model/dagger.py)",
                       description="Round k drives SUMO runs of the run's dataset settings with each ego driven by the "
                                   "expert with probability beta0 / 2^(k-1) per segment, else by the policy; records "
                                   "every scene as rows with the expert's labels (OUT/<model>-<run>/round-k/data); "
                                   "runs the policy that drove them on those rows (its brake beside real cars and "
                                   "ghosts close ahead at speed, its ghost AUROC there: dagger.json and the summary); "
                                   "merges them with the run's dataset and the earlier rounds (round-k/aggregate); "
                                   "and trains the same model on it (runs/<model>/round-k). Rerunning resumes. "
                                   "See the README's DAgger section and rlrn_model/dagger.py.")
    g.add_argument("--run", default=None, help="the finished run to start from")
    g.add_argument("--model", default=None, help="instead of --run: the latest run of this model on --data")
    g.add_argument("--data", default=None, help="with --model: the dataset it was trained on")
    g.add_argument("--runs", default="runs", help="with --model: the folder of the runs (default: runs)")
    g.add_argument("--rounds", type=int, default=3, help="DAgger rounds, 1 to 20 (default: 3)")
    g.add_argument("--beta0", type=float, default=0.5,
                   help="the expert's share in round 1, in [0, 1], halved each round (default: 0.5)")
    g.add_argument("--samples", type=int, default=None,
                   help="rows per train partition per round (default: the run's dataset's)")
    g.add_argument("--sample-interval", type=float, default=None, metavar="SECONDS",
                   help="a regular scene every SECONDS per ego in the rollouts, a multiple of the dataset's history "
                        "interval (default: 5 s, or the run's dataset's sampling.sample_interval where that is "
                        "longer; give that to sample as the dataset does); the critical states (taken while the expert "
                        "brakes hard) come as --critical-interval says. A longer one drives the policy "
                        "longer for the same --samples, so a round holds more of the states it drives into")
    g.add_argument("--critical-interval", type=float, default=None, metavar="SECONDS",
                   help="a critical scene every SECONDS per ego while the expert brakes hard, in the rollouts, a "
                        "multiple of the dataset's history interval (default: the run's dataset's, "
                        "sampling.critical_every history intervals), shorter than the rollouts' regular interval. The "
                        "critical scenes come on top of the regular ones, so a shorter one gives the brake states "
                        "more rows than their share of the driving")
    g.add_argument("--rollout-ghosts", default="none", metavar="{none,tracks}",
                   help="none (default): the policy drives the rollouts on clean rows and every row's ghosts are drawn "
                        "as the dataset draws them. tracks: every ego meets ghost tracks as `drive` does (born as "
                        "dataset ghosts, kept for about --ghost-life seconds, moving by their own kinematics), "
                        "the policy drives with them in view, and the rows hold those in view first, labelled by "
                        "the expert that ignores them: the ghost states the policy drives into, on-policy. A row "
                        "with N_g ghosts holds up to N_g of the tracks in view (oldest first), the rest drawn; a "
                        "row with none holds none; no column tells a track from a draw")
    g.add_argument("--ghost-rate", type=float, default=None, metavar="PER_S",
                   help="with --rollout-ghosts tracks: [1/s] ghost births per ego (default: 0.2, as drive's)")
    g.add_argument("--ghost-life", type=float, default=None, metavar="SECONDS",
                   help="with --rollout-ghosts tracks: [s] median ghost lifetime (default: 2, as drive's)")
    g.add_argument("--row-weight", default=None, metavar="{equal,time}",
                   help="how each row counts in the rounds' fits (train.row_weight; default: the run's). equal: every "
                        "row the same (the paper). time: by the driving time it stands for within its own dataset, "
                        "so the critical scenes, taken --critical-interval apart against the others' "
                        "--sample-interval, do not count as if the expert braked hard that often")
    g.add_argument("--workers", type=int, default=None, help="SUMO processes (default: all cores)")
    g.add_argument("--out", default="dagger", help="folder of the rounds (default: dagger)")
    g.add_argument("--cache", default="cache", help="folder of the stage 1-2 cache (default: cache)")
    g.add_argument("--device", default="auto", help="auto, cpu, cuda or cuda:N for the fits and for the check of "
                                                    "each round's policy on its rows (default: auto)")
    g.set_defaults(func=cmd_dagger)

    m = sub.add_parser("models", help="list the registered models and their training data")
    m.set_defaults(func=cmd_models)
    add_common_options(p, (f, r, e, rp, d, g, m))
    return p


def _outputs_are_local(args) -> int:
    """Runs, caches, predictions and reports are local folders (or files) of their own, checked before any
    work: a URI, an empty name or a place inside a dataset folder is refused in one line."""
    from rlrn_common.files import WriteError, refuse_non_utf8, refuse_uri
    from rlrn_data.reader import dataset_above

    for name in ("out", "cache", "runs"):
        value = getattr(args, name, None)
        if value is not None and not str(value).strip():
            raise ConfigError(f"{args.command} --{name} '': give a folder name (or leave the option out for its "
                              f"default)")
        refuse_uri(value, f"{args.command} --{name}")
        if name != "runs":
            refuse_non_utf8(value, f"{args.command} --{name}")
        if name != "runs" and value is not None:  # --runs of report and drive is read, not written
            above = dataset_above(pathlib.Path(value) if name != "out" or args.command != "predict"
                                  else pathlib.Path(value).parent)
            if above is not None:
                raise WriteError(f"{args.command} --{name} {value} lies inside the dataset folder {above}; write it "
                                 f"outside (a dataset holds only what rlrn-data build wrote, and its readers "
                                 f"would break on anything else)")
    return args.func(args)


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.WARNING if args.quiet else logging.INFO,
                        format=f"{PROG}: %(message)s", stream=sys.stderr, force=True)
    return run_cli(PROG, lambda: _outputs_are_local(args), (RlrnModelError, RlrnDataError),
                   interrupted="interrupted; what was finished is kept (`fit --resume` continues a run; `drive` "
                               "and `report` write their outputs only when they finish)")

if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
