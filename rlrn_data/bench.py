"""``make bench`` (data side): performance figures of the collector, the expert, raster, shards and reader.

Prints a table and writes JSON (``--out``, default ``bench/results.json``). Figures, all on the
``highway`` scenario with 64 px BEVs unless said otherwise:

* ``sumo_steps_per_s`` — libsumo stepping alone, and stepping plus reading every vehicle's state;
* ``collector`` — whole builds (SUMO start, warm-up, expert, sampling, raster, Parquet writing) of
  the train mix (N_v = 3, N_g in {0, 1, 2}) with the ``default`` preset's ghosts and with the
  ``paper`` preset's, each with 1 worker and with all cores (samples/s, per core), the expert's
  share of the collector's wall time, and the 1 + 3 + 2 partition alone;
* ``what_moves_it`` — the same 1-worker build of the default mix with one thing changed, as a ratio
  of samples/s to the unchanged build of this run (the mean of one before and one after the
  variants; a warm-up build runs first, and every 1-worker figure is the best of two builds): 40 egos per SUMO run instead of 20 (same 320
  vehicles), no collision checks inside junctions, instant lane changes, a 0.2 s SUMO step; and
  the expert's decision for 20 egos batched in one call against one call per ego;
* ``raster_us_per_image`` — static crop + base + ghost boxes + agent images, per output image;
* ``bytes_per_sample`` — shard bytes on disk per row, overall and for 1 + 3 + 2 agents;
* ``reader_samples_per_s`` — ``open_dataset().load()`` (Parquet -> memory, shards checked against
  their sha256), the same unchecked (``verify=False``) and the check's share of the load time, one
  shuffled epoch of ``batches(256)`` into tensors, and load + epoch (best of 3, one process);
* ``s3_over_local`` — a 1-worker build of a quarter of the default mix, and its load, into a local
  folder and into an S3 store (moto's server on localhost): samples/s and ratios (requests only, no
  network latency), and whether the shards are the same bytes;
* ``collector_overhead`` — the collector's wall time over a bare ``sumo`` run of the same
  scenario, seed and number of steps (the bare run has no expert: SUMO drives the egos).

This is a benchmark, not a test: it asserts nothing. Figures on this shared machine vary by up to 2x
from run to run; compare the ratios of one run. Targets on a 2-core machine: collector >= 1,000
samples/s per core, reader >= 20,000 samples/s per core, <= 5 KB per sample.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from rlrn_common.files import write_json_atomic

from .build import build_dataset, default_workers
from .config import DatasetConfig, SplitConfig, get_preset
from .reader import open_dataset
from .scenario import resolve_scenario
from .sim import Simulation


def _bench_config(seeds: tuple[int, ...], n_ghost: tuple[int, ...], per_partition: int, preset: str = "default",
                  **sim) -> DatasetConfig:
    base = get_preset(preset)
    split = SplitConfig("train", seeds=seeds, n_normal=(3,), n_ghost=n_ghost, samples_per_partition=per_partition)
    cfg = dataclasses.replace(get_preset("default"), name="bench", ghosts=base.ghosts, splits=(split,))
    return dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, **sim)) if sim else cfg


def bench_sumo(cfg: DatasetConfig, steps: int) -> dict:
    """Steps/s of SUMO alone, and with our reading of every vehicle's state each step (the frame the
    expert needs; every history_stride-th step also into the history)."""
    scenario = resolve_scenario(cfg.sim.scenario)
    out = {}
    for label, read in (("bare_step", False), ("step_and_getters", True)):
        with Simulation(scenario, cfg, seed=1) as sim:
            for _ in range(200):
                sim.step(record=False)
            t = time.perf_counter()
            for i in range(steps):
                sim.step(record=i % cfg.history_stride == 0, read=read)
            out[label] = steps / (time.perf_counter() - t)
            out["vehicles"] = len(sim.frame.ids)
    return out


def bench_build(cfg: DatasetConfig, root: Path, workers: int, repeats: int = 1, executor: str = "local"
                ) -> tuple[float, dict, dict]:
    """(wall seconds, manifest, summed job timings) of the fastest of ``repeats`` fresh builds."""
    best = None
    for _ in range(repeats):
        if root.exists():
            shutil.rmtree(root)
        timing: dict = {}
        t = time.perf_counter()
        manifest = build_dataset(cfg, root, workers=workers, progress=False, log=lambda m: None, timing=timing,
                                 executor=executor)
        wall = time.perf_counter() - t
        if best is None or wall < best[0]:
            best = (wall, manifest, timing)
    return best


def bench_object_store(cfg: DatasetConfig, tmp: Path) -> dict | str:
    """The same 1-worker build, and its load, into a local folder and into an S3 store (moto's server on
    localhost, in this process): samples/s of each and their ratio. It measures the requests rlrn makes,
    not a real store's latency (add that for S3 across a network)."""
    if importlib.util.find_spec("moto") is None:
        return "moto not installed (pip install '.[dev]')"
    from .local_s3 import local_s3

    with local_s3(bucket_prefix="bench") as store:
        uri = store.uri("ds")
        local_wall, m_local, _ = bench_build(cfg, tmp / "local-for-s3", 1)
        t = time.perf_counter()
        m_s3 = build_dataset(cfg, uri, workers=1, progress=False, log=lambda m: None)
        s3_wall = time.perf_counter() - t
        loads = {}
        for name, where in (("local", tmp / "local-for-s3"), ("s3", uri)):
            t = time.perf_counter()
            rows = len(open_dataset(where).load("train"))
            loads[name] = rows / (time.perf_counter() - t)
    rows = m_local["total_rows"]
    return {
        "build_local_samples_per_s": rows / local_wall, "build_s3_samples_per_s": rows / s3_wall,
        "build_s3_over_local": local_wall / s3_wall, "shards": len(m_s3["shards"]),
        "load_local_samples_per_s": loads["local"], "load_s3_samples_per_s": loads["s3"],
        "load_s3_over_local": loads["s3"] / loads["local"],
        "same_shards": [x["sha256"] for x in m_s3["shards"]] == [x["sha256"] for x in m_local["shards"]],
    }


def more_egos_scenario(folder: Path, egos_per_carriageway: int) -> Path:
    """A copy of the highway with more of its 320 vehicles as egos (same network), written into ``folder``."""
    from sumo_scenarios import SCENARIO_ROOT
    from sumo_scenarios.layout import HIGHWAY, write_sources

    fleet = HIGHWAY.fleet
    total = fleet.basic + fleet.behaviour
    layout = dataclasses.replace(HIGHWAY, fleet=dataclasses.replace(fleet, behaviour=egos_per_carriageway,
                                                                    basic=total - egos_per_carriageway))
    write_sources(layout, folder)
    for name in ("highway.net.xml", "highway.sumocfg"):
        shutil.copy(SCENARIO_ROOT / "highway" / name, folder / name)
    return folder


def bench_decide(egos: int = 20, vehicles: int = 25, repeats: int = 200) -> dict:
    """The expert's decision for ``egos`` egos seeing ``vehicles`` vehicles each: one batched call
    against one call per ego (us per SUMO step)."""
    from .agents.expert import ExpertState, decide
    from .agents.observation import make_observation

    cfg = get_preset("default")
    e, spacing = cfg.expert, cfg.sampling.route_spacing
    rng = np.random.default_rng(0)
    path = np.column_stack([np.zeros(e.path_points), spacing * np.arange(1, e.path_points + 1)])
    boxes = np.column_stack([rng.normal(0, 3, egos * vehicles), rng.uniform(-10, 120, egos * vehicles),
                             rng.normal(0, 0.05, egos * vehicles), np.full(egos * vehicles, 4.6),
                             np.full(egos * vehicles, 1.9)]).reshape(egos, vehicles, 5)
    vel = np.stack([np.zeros((egos, vehicles)), rng.uniform(15, 30, (egos, vehicles))], -1)
    obs = make_observation(rng.uniform(15, 30, egos), np.tile([4.6, 1.9], (egos, 1)), np.full(egos, 33.33),
                           np.repeat(path[None], egos, 0), boxes, vel, np.ones((egos, vehicles), bool), spacing, e)
    state = ExpertState.fresh(egos, e.state_size)
    singles = [make_observation(obs.ego_speed[i:i + 1], obs.ego_size[i:i + 1], obs.speed_limit[i:i + 1],
                                obs.path[i:i + 1], obs.boxes[i:i + 1], obs.velocity[i:i + 1], obs.mask[i:i + 1],
                                spacing, e) for i in range(egos)]
    one = ExpertState.fresh(1, e.state_size)
    t = time.perf_counter()
    for _ in range(repeats):
        decide(obs, state, e, 0.1, cfg.labels)
    batched = (time.perf_counter() - t) / repeats
    t = time.perf_counter()
    for _ in range(repeats):
        for o in singles:
            decide(o, one, e, 0.1, cfg.labels)
    looped = (time.perf_counter() - t) / repeats
    return {"egos": egos, "vehicles_each": vehicles, "batched_us_per_step": batched * 1e6,
            "per_ego_us_per_step": looped * 1e6, "speedup_batched": looped / batched}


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
    """Best of ``repeats``: Parquet -> memory (``load``, shards checked against their sha256 as ``fit``
    does), the same without the check, one epoch of ``batches(256)``, and load + epoch, in samples/s;
    ``verify_share``: the sha256 of the split's shards (timed alone, bytes in memory) over the checked
    load's time. (Verified and unverified loads differ by less than this machine's noise; the share is
    the robust figure.)"""
    import hashlib

    ds = open_dataset(root)
    blobs = [(root / sh["path"]).read_bytes() for sh in ds.select("train", None, None)]
    best = {"load": 0.0, "load_unverified": 0.0, "batches": 0.0, "load_and_one_epoch": 0.0}
    t_hash = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        for blob in blobs:
            hashlib.sha256(blob).hexdigest()
        t_hash = min(t_hash, time.perf_counter() - t)
        t = time.perf_counter()
        open_dataset(root, verify=False).load("train")
        t_plain = time.perf_counter() - t
        t = time.perf_counter()
        s = open_dataset(root).load("train")
        t_load = time.perf_counter() - t
        t = time.perf_counter()
        n = sum(len(b["sample_id"]) for b in s.batches(256, shuffle=True, seed=0))
        t_batch = time.perf_counter() - t
        for key, dt in (("load", t_load), ("load_unverified", t_plain), ("batches", t_batch),
                        ("load_and_one_epoch", t_load + t_batch)):
            best[key] = max(best[key], n / dt)
    best["verify_share"] = t_hash / (n / best["load"])
    best["hashed_mb"] = sum(map(len, blobs)) / 1e6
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
        print("warm-up build (imports, first SUMO start; not measured) ...", file=sys.stderr)
        bench_build(_bench_config((1,), (0,), 50), tmp / "warm-up", 1)
        collector: dict = {}
        for preset in ("default", "paper"):
            one = _bench_config((1,), (0, 1, 2), per_partition, preset)
            allc = _bench_config(tuple(range(1, cores + 1)), (0, 1, 2), per_partition * cores, preset)
            print(f"collector, {preset} mix, 1 worker and {cores} workers ...", file=sys.stderr)
            wall1, m1, t1 = bench_build(one, tmp / f"{preset}-one", 1, repeats=2)
            wall_n, m_n, _ = bench_build(allc, tmp / f"{preset}-all", cores)
            collector[f"{preset}_mix"] = {
                "1_worker": m1["total_rows"] / wall1,
                f"{cores}_workers": m_n["total_rows"] / wall_n,
                f"{cores}_workers_per_core": m_n["total_rows"] / wall_n / cores,
                "expert_share_of_collector_time": t1["expert_time"] / t1["wall_time"],
                "rows_per_1_worker_run": m1["total_rows"],
            }
            if preset == "default":
                ref_wall, ref_manifest = wall1, m1
        only = _bench_config((1,), (2,), per_partition)
        print("collector, 1 + 3 + 2 agents only ...", file=sys.stderr)
        wall_g2, m_g2, _ = bench_build(only, tmp / "g2", 1)
        collector["agents_1_3_2_only_1_worker"] = m_g2["total_rows"] / wall_g2
        results["collector_samples_per_s"] = collector
        if importlib.util.find_spec("ray") is None:
            results["ray_over_local_pool"] = "ray not installed (pip install '.[ray]')"
        else:  # the same all-cores build on a local Ray (its start included) and on the local pool
            print(f"collector, {cores} Ray tasks at a time against the local pool ...", file=sys.stderr)
            allc = _bench_config(tuple(range(1, cores + 1)), (0, 1, 2), per_partition * cores)
            wall_ray, m_ray, _ = bench_build(allc, tmp / "ray", cores, executor="ray")
            wall_pool, m_pool, _ = bench_build(allc, tmp / "pool", cores)
            results["ray_over_local_pool"] = {
                "ray_samples_per_s": m_ray["total_rows"] / wall_ray,
                "pool_samples_per_s": m_pool["total_rows"] / wall_pool,
                "ratio": (m_ray["total_rows"] / wall_ray) / (m_pool["total_rows"] / wall_pool),
                "same_shards": sorted(x["sha256"] for x in m_ray["shards"]) == sorted(x["sha256"] for x in m_pool["shards"]),
            }
        print("collector and reader, a local folder against an S3 store on localhost (moto) ...", file=sys.stderr)
        results["s3_over_local"] = bench_object_store(_bench_config((1,), (0, 1, 2), per_partition // 4), tmp)
        ref = ref_manifest["total_rows"] / ref_wall
        moves: dict = {"reference_samples_per_s": ref}
        variants = {
            "40_egos_per_run": {"scenario": str(more_egos_scenario(tmp / "egos40", 20))},
            "no_junction_collision_check": {"check_junction_collisions": False},
            "instant_lane_changes": {"lanechange_duration": 0.0},
            "step_length_0.2_s": {"step_length": 0.2},
        }
        for name, change in variants.items():
            print(f"collector, {name} ...", file=sys.stderr)
            wall, m, _ = bench_build(_bench_config((1,), (0, 1, 2), per_partition, **change), tmp / name, 1,
                                     repeats=2)
            moves[name] = {"samples_per_s": m["total_rows"] / wall, "collisions": m["collisions"]}
        print("collector, the unchanged build again ...", file=sys.stderr)
        again, m_again, _ = bench_build(_bench_config((1,), (0, 1, 2), per_partition), tmp / "again", 1, repeats=2)
        ref = 0.5 * (ref + m_again["total_rows"] / again)  # before and after the variants: drift cancels
        moves["reference_samples_per_s"] = ref
        for name in variants:
            moves[name]["ratio"] = moves[name]["samples_per_s"] / ref
        moves["expert_batched_over_per_ego"] = bench_decide()
        results["what_moves_it"] = moves
        shards = ref_manifest["shards"]
        g2 = [s for s in shards if s["n_ghost"] == 2]
        results["bytes_per_sample"] = {
            "train_mix": sum(s["bytes"] for s in shards) / sum(s["rows"] for s in shards),
            "agents_1_3_2": sum(s["bytes"] for s in g2) / sum(s["rows"] for s in g2),
        }
        print("reader ...", file=sys.stderr)
        results["reader_samples_per_s"] = bench_reader(tmp / "default-all")
        print("raster ...", file=sys.stderr)
        results["raster_us_per_image"] = bench_raster(mix)
        print("bare sumo ...", file=sys.stderr)
        steps = ref_manifest["jobs"][0]["steps"]
        bare = bench_bare_sumo(mix, steps, seed=1)
        results["collector_overhead"] = {
            "steps": steps, "collector_wall_s": ref_wall, "bare_sumo_wall_s": bare,
            "ratio": (ref_wall / bare) if bare else None,
        }
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out, results)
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
