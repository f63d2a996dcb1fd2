"""``rlrn-data``: build, validate, inspect and show rlrn ghost-vehicle datasets.

The CLI only parses arguments, builds objects and calls library functions. Every user error is one
line on stderr (``rlrn-data: error: ...``) and an exit code by kind (:mod:`rlrn_common.cli`): 2 for
usage and settings, 3 for data and files, 130 for an interruption. This command never imports torch.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

from rlrn_common import settings
from rlrn_common.cli import add_common_options, one_line_parser, run_cli

from .errors import ConfigError, RlrnDataError

EPILOG = """examples:
  rlrn-data build --preset tiny --out data/tiny
  rlrn-data build --preset default --out data/default --workers 2 --set sampling.obs_range=50
  rlrn-data validate data/tiny
  rlrn-data info data/tiny
  rlrn-data show data/tiny --out sample.png [--sample SAMPLE_ID]
  rlrn-data presets                       # list presets; --dump NAME prints one as JSON
"""


def _parse_sets(items: list[str]) -> dict:
    with settings.catching(RlrnDataError):
        return dict(settings.parse_override(item) for item in items)


def make_parser() -> argparse.ArgumentParser:
    p = one_line_parser(prog="rlrn-data", description=__doc__.split("\n\n")[0],
                                epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    b = sub.add_parser("build", help="simulate SUMO and write a dataset (resumes an interrupted build)",
                       description="Simulate SUMO, inject ghosts, rasterise BEVs and write Parquet shards "
                                   "with a manifest. Re-running the same command resumes an interrupted build.")
    b.add_argument("--preset", default="default", help="tiny | default | paper (default: default)")
    b.add_argument("--out", required=True, help="dataset folder to write (created if missing), or a pyarrow.fs URI "
                                              "such as s3://bucket/prefix (see the README: on a cluster)")
    b.add_argument("--config", help="JSON file of settings layered over the preset (a partial config)")
    b.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override one setting, e.g. --set ghosts.speed_sigma=2 (repeatable; JSON values)")
    b.add_argument("--scenario", help="registered scenario name or a SUMO scenario folder (sets sim.scenario)")
    b.add_argument("--workers", type=int, default=None, help="worker processes, one SUMO each (default: all cores)")
    b.add_argument("--executor", default="local", help="local (a process pool here; default) or ray (each job a Ray "
                                                        "task; OUT on a filesystem every node mounts, or a URI)")
    b.add_argument("--ray-address", default=None, help="Ray cluster to join: HEAD:6379 or auto on a node of it "
                                                       "(ray://HEAD:10001 needs ray[client]); default: RAY_ADDRESS if "
                                                       "set, else a local Ray of --workers CPUs")
    b.add_argument("--no-progress", action="store_true", help="no progress bar")
    b.add_argument("--force", action="store_true", help="write the card (OUT/README.md) again even if it was edited "
                                                        "after the build (otherwise the build refuses)")

    v = sub.add_parser("validate", help="check shards against the manifest and value ranges",
                       description="Check schema, sha256, counts, value ranges, NaN/inf and ghost labels. "
                                   "Exit 0 if valid; otherwise one line naming the shard and the problem, exit 3.")
    v.add_argument("root", help="dataset folder or URI (s3://bucket/prefix)")
    v.add_argument("--no-hash", action="store_true", help="skip the sha256 check (faster)")

    i = sub.add_parser("info", help="counts, label statistics and the expert's figures (rlrn_data/interaction.py)",
                       description="Rows per split x N_v x N_g, label statistics, and the figures of "
                                   "rlrn_data/interaction.py against their targets: how close the expert drives to "
                                   "its emergency line, pedal flips, brakes and hard brakes by cause, incidents, "
                                   "ghost-relevant shares, and how far hazards and `ahead` ghosts lie (the share "
                                   "within a relation range D).")
    i.add_argument("root", help="dataset folder or URI (s3://bucket/prefix)")
    i.add_argument("--json", action="store_true", help="print JSON instead of a table")
    i.add_argument("--distance", type=float, action="append", metavar="D", default=None,
                   help="also give the share of hazard agents and `ahead` ghosts within D metres (repeatable; "
                        "always: 10, 20, 30, 40, 50)")

    s = sub.add_parser("show", help="draw one sample's c_i images and histories into a PNG")
    s.add_argument("root", help="dataset folder or URI (s3://bucket/prefix)")
    s.add_argument("--sample", default=None, help="sample_id (default: the first sample with the most ghosts)")
    s.add_argument("--out", required=True, help="PNG file to write")

    mg = sub.add_parser("merge", help="pool datasets of the same settings and disjoint seeds into a new one",
                        description="Copy the shards of datasets that were built with the same settings except their "
                                    "seeds (and samples per partition) into OUT, checking each shard's sha256, and "
                                    "write a manifest of the union of the seeds. Overlapping seeds or other settings "
                                    "are refused. See rlrn_data/merge.py.")
    mg.add_argument("out", help="new dataset folder or URI (missing or empty)")
    mg.add_argument("inputs", nargs="+", metavar="DATASET", help="datasets to merge (two or more; folders or URIs)")

    pr = sub.add_parser("presets", help="list the presets, or dump one as JSON")
    pr.add_argument("--dump", metavar="NAME", help="print this preset's full config as JSON")
    add_common_options(p, (b, v, i, s, mg, pr))
    return p


def run(args: argparse.Namespace) -> int:
    from .storage import redact

    if args.command == "build":
        from .build import build_dataset
        from .config import load_config

        overrides = _parse_sets(args.set)
        if args.scenario:
            overrides["sim.scenario"] = args.scenario
        if args.workers is not None and args.workers < 1:
            raise RlrnDataError(f"--workers {args.workers}: must be >= 1")
        if not args.out.strip():
            raise RlrnDataError("--out '': name a folder (the current one is `--out .`)")
        cfg = load_config(args.preset, args.config, overrides)

        def log(msg: str) -> None:
            if not args.quiet or "WARNING" in msg:
                print(msg, file=sys.stderr)
        m = build_dataset(cfg, args.out, workers=args.workers, progress=not (args.no_progress or args.quiet),
                          log=log, executor=args.executor, ray_address=args.ray_address, force=args.force)
        print(f"dataset {cfg.name} ({m['total_rows']} rows, fingerprint {m['fingerprint']}) in {redact(args.out)}; "
              f"collisions {m['collisions']}, teleports {m['teleports']}")
    elif args.command == "validate":
        from .validate import validate_dataset

        r = validate_dataset(args.root, check_hashes=not args.no_hash)
        print(f"{r['root']}: valid ({r['shards']} shards, {r['rows']} rows)")
    elif args.command == "info":
        from .inspect import dataset_info, format_info
        from .interaction import REACH_DISTANCES

        for d in args.distance or ():
            if not (0 < d < 1e4):
                raise ConfigError(f"--distance {d:g} is out of range (allowed: 0 < D < 10000 m)")
        distances = sorted({*REACH_DISTANCES, *(args.distance or ())})
        info = dataset_info(args.root, distances)
        from rlrn_common.files import json_text

        print(json_text(info) if args.json else format_info(info))
    elif args.command == "show":
        from rlrn_common.files import refuse_uri

        from .inspect import show_sample

        from pathlib import Path

        from rlrn_common.files import WriteError

        from .reader import dataset_above

        if not args.out.strip():
            raise ConfigError("show --out '': give the PNG file to write")
        refuse_uri(args.out, "show --out")
        above = dataset_above(Path(args.out).parent)
        if above is not None:
            raise WriteError(f"show --out {args.out} lies inside the dataset folder {above}; write it outside (a "
                             f"dataset holds only what rlrn-data build wrote, and its readers would break on "
                             f"anything else)")
        sid = show_sample(args.root, args.out, args.sample)
        print(f"wrote {args.out} (sample {sid})")
    elif args.command == "merge":
        from .merge import merge_datasets

        if not args.out.strip():
            raise RlrnDataError("merge OUT '': name a folder (the current one is .)")
        m = merge_datasets(args.out, list(args.inputs),
                           log=(lambda msg: None) if args.quiet else (lambda msg: print(msg, file=sys.stderr)))
        print(f"merged {len(args.inputs)} datasets ({m['total_rows']} rows, fingerprint {m['fingerprint']}) in {redact(args.out)}")
    elif args.command == "presets":
        from .config import PRESETS, get_preset

        if args.dump:
            print(json.dumps(get_preset(args.dump).to_dict(), indent=2))
        else:
            for name, cfg in PRESETS.items():
                total = sum(len(s.partitions) * s.samples_per_partition for s in cfg.splits)
                print(f"{name:<8} scenario {cfg.sim.scenario:<8} {total:>7} samples  "
                      + "; ".join(f"{s.name}: N_v {list(s.n_normal)} x N_g {list(s.n_ghost)} x "
                                  f"{s.samples_per_partition}" for s in cfg.splits))
    return 0


def main(argv: list[str] | None = None) -> int:
    args = make_parser().parse_args(argv)
    code = run_cli("rlrn-data", lambda: run(args), (RlrnDataError,),
                   interrupted="interrupted; run the same command again to resume")
    if argv is None and sys.modules.get("rlrn_data.build") is not None and sys.modules["rlrn_data.build"].ray_used:
        # Ray was stopped and the outputs are in place; Ray's C++ threads can crash the interpreter's
        # teardown after a Ctrl-C (exit 139 instead of 130), so the command ends here
        if sys.stdout is not None:
            sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    return code

if __name__ == "__main__":
    sys.exit(main())
