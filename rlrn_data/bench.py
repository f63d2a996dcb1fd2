"""``make bench`` (data side): performance figures of the collector, raster, shards and reader.

Prints a table and writes JSON (``--out``, default ``bench/results.json``). Figures, all on the
``highway`` scenario with 64 px BEVs unless said otherwise:

* ``sumo_steps_per_s`` — libsumo stepping alone, and stepping plus our per-record-step getters;
* ``collector_samples_per_s`` — a whole build (SUMO start, warm-up, sampling, raster, Parquet
  writing) of the paper's train mix (N_v = 3, N_g in {0, 1, 2}) with 1 worker and with all cores,
  and of the 1 + 3 + 2 partition alone;
* ``raster_us_per_image`` — static crop + base + ghost boxes + agent images, per output image;
* ``bytes_per_sample`` — shard bytes on disk per row, overall and for 1 + 3 + 2 agents;
* ``reader_samples_per_s`` — ``open_dataset().load()`` (Parquet -> memory), one shuffled epoch of
  ``batches(256)`` into tensors, and both together (best of 3, one process);
* ``collector_overhead`` — the collector's wall time over a bare ``sumo`` run of the same
  scenario, seed and number of steps.

This is a benchmark, not a test: it asserts nothing. Targets on a 2-core machine: collector
>= 1,000 samples/s per core, reader >= 20,000 samples/s per core, <= 5 KB per sample.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from .build import build_dataset, default_workers
from .config import DatasetConfig, SplitConfig, get_preset
from .reader import open_dataset
from .scenario import resolve_scenario
from .sim import Simulation


def _bench_config(seeds: tuple[int, ...], n_ghost: tuple[int, ...], per_partition: int) -> DatasetConfig:
    base = get_preset("default")
    split = SplitConfig("train", seeds=seeds, n_normal=(3,), n_ghost=n_ghost, samples_per_partition=per_partition)
    return dataclasses.replace(base, name="bench", splits=(split,))


def bench_sumo(cfg: DatasetConfig, steps: int) -> dict:
    scenario = resolve_scenario(cfg.sim.scenario)
    out = {}
    for label, record in (("bare_step", False), ("step_and_getters", True)):
        with Simulation(scenario, cfg, seed=1) as sim:
            for _ in range(200):
                sim.step(record=False)
            t = time.perf_counter()
            for i in range(steps):
                sim.step(record=record and i % cfg.history_stride == 0)
            out[label] = steps / (time.perf_counter() - t)
            out["vehicles"] = len(sim.ls.vehicle.getIDList())
    return out


def bench_build(cfg: DatasetConfig, root: Path, workers: int) -> tuple[float, dict]:
    if root.exists():
        shutil.rmtree(root)
    t = time.perf_counter()
    manifest = build_dataset(cfg, root, workers=workers, progress=False, log=lambda m: None)
    return time.perf_counter() - t, manifest


def bench_raster(cfg: DatasetConfig, frames: int = 256, boxes: int = 10, agents: int = 6, ghosts: int = 2) -> float:
    from .network import RoadNetwork
    from .raster import BevRasterizer

    net = RoadNetwork.from_file(resolve_scenario(cfg.sim.scenario).net_file)
    raster = BevRasterizer(net, cfg.raster)
    rng = np.random.default_rng(0)
    idx = rng.integers(len(net.lane_points), size=frames)
    poses = np.column_stack([net.lane_points[idx], net.lane_point_heading[idx]])
    box = np.column_stack([rng.uniform(-30, 30, (boxes, 2)), rng.normal(0, 0.1, boxes),
                           np.full(boxes, 4.6), np.full(boxes, 1.9)])
    route = np.column_stack([np.zeros(8), 5.0 * np.arange(1, 9)])
    traj = np.cumsum(rng.normal(0, 1, (agents, 8, 2)), axis=1)
    ego = np.array([0, 0, 0, 4.6, 1.9])
    t = time.perf_counter()
    statics = raster.static(poses)
    for k in range(frames):
        base = raster.draw_base(statics[k], route, box, ego)
        with_ghosts = raster.draw_boxes(base, box[:ghosts])
        raster.agent_images(with_ghosts, traj)
    return (time.perf_counter() - t) / (frames * agents) * 1e6


def bench_reader(root: Path, repeats: int = 3) -> dict:
    """Best of ``repeats``: Parquet -> memory (``load``), one epoch of ``batches(256)``, and both."""
    best = {"load": 0.0, "batches": 0.0, "load_and_one_epoch": 0.0}
    for _ in range(repeats):
        t = time.perf_counter()
        s = open_dataset(root).load("train")
        t_load = time.perf_counter() - t
        t = time.perf_counter()
        n = sum(len(b["sample_id"]) for b in s.batches(256, shuffle=True, seed=0))
        t_batch = time.perf_counter() - t
        for key, dt in (("load", t_load), ("batches", t_batch), ("load_and_one_epoch", t_load + t_batch)):
            best[key] = max(best[key], n / dt)
    return best


def bench_bare_sumo(cfg: DatasetConfig, steps: int, seed: int) -> float | None:
    exe = shutil.which("sumo", path=os.pathsep.join([str(Path(sys.executable).parent), os.environ.get("PATH", "")]))
    if exe is None:
        return None
    scenario = resolve_scenario(cfg.sim.scenario)
    cmd = [exe, "-c", str(scenario.sumocfg), "--seed", str(seed), "--end", f"{steps * cfg.sim.step_length:.3f}",
           "--no-step-log", "true", "--no-warnings", "true", "--duration-log.disable", "true"]
    t = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True)
    return time.perf_counter() - t


def run(out: Path, per_partition: int = 1000) -> dict:
    cores = default_workers()
    results: dict = {"machine": {"cores": cores, "python": sys.version.split()[0]}}
    mix = _bench_config((1,), (0, 1, 2), per_partition)
    print("sumo steps/s ...", file=sys.stderr)
    results["sumo_steps_per_s"] = bench_sumo(mix, 1000)
    tmp = Path(tempfile.mkdtemp(prefix="rlrn-bench-"))
    try:
        print("collector, 1 worker ...", file=sys.stderr)
        wall1, m1 = bench_build(mix, tmp / "one", 1)
        steps = m1["jobs"][0]["steps"]
        multi = _bench_config(tuple(range(1, cores + 1)), (0, 1, 2), per_partition * cores)
        print(f"collector, {cores} workers ...", file=sys.stderr)
        wall_n, m_n = bench_build(multi, tmp / "all", cores)
        only = _bench_config((1,), (2,), per_partition)
        print("collector, 1 + 3 + 2 agents only ...", file=sys.stderr)
        wall_g2, m_g2 = bench_build(only, tmp / "g2", 1)
        results["collector_samples_per_s"] = {
            "train_mix_1_worker": m1["total_rows"] / wall1,
            f"train_mix_{cores}_workers": m_n["total_rows"] / wall_n,
            f"train_mix_{cores}_workers_per_core": m_n["total_rows"] / wall_n / cores,
            "agents_1_3_2_only_1_worker": m_g2["total_rows"] / wall_g2,
            "rows_per_run": m1["total_rows"],
        }
        shards = m1["shards"]
        g2 = [s for s in shards if s["n_ghost"] == 2]
        results["bytes_per_sample"] = {
            "train_mix": sum(s["bytes"] for s in shards) / sum(s["rows"] for s in shards),
            "agents_1_3_2": sum(s["bytes"] for s in g2) / sum(s["rows"] for s in g2),
        }
        print("reader ...", file=sys.stderr)
        results["reader_samples_per_s"] = bench_reader(tmp / "all")
        print("raster ...", file=sys.stderr)
        results["raster_us_per_image"] = bench_raster(mix)
        print("bare sumo ...", file=sys.stderr)
        bare = bench_bare_sumo(mix, steps, seed=1)
        results["collector_overhead"] = {
            "steps": steps, "collector_wall_s": wall1, "bare_sumo_wall_s": bare,
            "ratio": (wall1 / bare) if bare else None,
        }
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results, indent=2) + "\n")
    return results


def _print(results: dict) -> None:
    def walk(d, prefix=""):
        for k, v in d.items():
            if isinstance(v, dict):
                walk(v, f"{prefix}{k}.")
            else:
                print(f"{prefix + k:<55} {v:,.1f}" if isinstance(v, float) else f"{prefix + k:<55} {v}")

    walk(results)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m rlrn_data.bench", description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default="bench/results.json", help="JSON file to write (default: bench/results.json)")
    p.add_argument("--samples", type=int, default=1000, help="samples per partition and worker (default: 1000)")
    a = p.parse_args(argv)
    results = run(Path(a.out), a.samples)
    _print(results)
    print(f"wrote {a.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
