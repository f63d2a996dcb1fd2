"""Training throughput, inference latency and closed-loop speed of a model (the training section of ``make bench``).

    python -m rlrn_model.bench [--data DIR] [--model rlrn-t] [--preset quick] [--out bench/results.json]  (adds a "training" section)

* ``train``: stage-4 steps (forward, backward, Adam; stages 1-2 frozen as in training) over the
  ``n_ghost = 2`` partition (N = 6 agents, all real) and over the model's full train mix; samples/s
  with the loader included and the loader's share of the step time.
* ``inference``: the latency of one sample (B = 1, N = 6) in eval mode, median and p95 over repeated
  calls, with the process's threads and with one thread.

Without ``--data`` a synthetic dataset with the reader's layout (64 x 64 BEVs) is used.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import os
import platform
import sys
import time
from typing import Any

import numpy as np
import torch

from rlrn_data.reader import SampleSet

from rlrn_common.files import write_json_atomic

from .config import for_dataset, get_preset
from .models import get_spec
from .runs import MODEL_KEYS, imitation_loss, to_device


def _model(name: str, preset: str, info: Any, seed: int = 0) -> torch.nn.Module:
    torch.manual_seed(seed)
    model = get_spec(name).build(for_dataset(get_preset(preset).model, info))
    for part in model.frozen_in_imitation():
        part.requires_grad_(False)
        part.eval()
    return model


def bench_training(sample_set: SampleSet, model: torch.nn.Module, batch_size: int = 256, max_batches: int = 12,
                   warmup: int = 2) -> dict[str, float]:
    """Samples/s (loader included) and loader share over up to ``max_batches`` steps after ``warmup``."""
    params = [p for p in model.parameters() if p.requires_grad]
    optimiser = torch.optim.Adam(params, lr=1e-3)
    model.train()
    it = iter(sample_set.batches(batch_size, shuffle=True, seed=0, drop_last=True))
    samples, waited, start, done = 0, 0.0, None, 0
    while done < warmup + max_batches:
        t0 = time.perf_counter()
        batch = next(it, None)
        if batch is None:
            break
        t1 = time.perf_counter()
        batch = to_device(batch, torch.device("cpu"), (*MODEL_KEYS, "action"))
        loss = imitation_loss(model(batch)["action"], batch["action"])
        optimiser.zero_grad(set_to_none=True)
        loss.backward()
        optimiser.step()
        done += 1
        if done == warmup:
            start = time.perf_counter()
        elif done > warmup:
            samples += len(batch["action"])
            waited += t1 - t0
    if start is None or samples == 0:
        raise ValueError(f"need more than {warmup} batches of {batch_size} samples to measure")
    seconds = time.perf_counter() - start
    return {"samples_per_s": samples / seconds, "loader_share": waited / seconds, "batches": done - warmup,
            "batch_size": batch_size}


@torch.no_grad()
def bench_inference(sample_set: SampleSet, model: torch.nn.Module, repeats: int = 200) -> dict[str, float]:
    """Latency of one sample: median and p95 [ms]."""
    model.eval()
    batch = next(sample_set.batches(1, shuffle=False))
    batch = to_device(batch, torch.device("cpu"), MODEL_KEYS)
    for _ in range(10):
        model(batch)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        model(batch)
        times.append(time.perf_counter() - t0)
    ms = np.array(times) * 1e3
    return {"median_ms": float(np.median(ms)), "p95_ms": float(np.percentile(ms, 95)),
            "n_agents": int(batch["agent_mask"].sum())}


def bench_closed_loop(model_name: str, preset: str, egos: int, duration: float = 30.0, seed: int = 2001) -> dict[str, Any]:
    """Closed-loop steps per second on the ``default`` dataset preset's highway (``rlrn-train drive``'s
    loop: SUMO, the expert at every ego, ghosts, BEVs and one batched forward pass per history step),
    with ``egos`` egos driven by an untrained model of the preset (the same cost as a trained one),
    and the expert driving the same egos as the reference. Ratios hold across runs; absolutes do not."""
    from rlrn_data.config import get_preset as data_preset
    from rlrn_data.loop import Episode, LoopConfig
    from rlrn_data.schema import schema_info

    cfg = data_preset("default")
    model = get_spec(model_name).build(for_dataset(get_preset(preset).model, schema_info(cfg))).eval()

    @torch.no_grad()
    def policy(inputs: dict) -> Any:
        return model({k: torch.from_numpy(inputs[k]) for k in MODEL_KEYS})["action"].numpy()

    loop = LoopConfig(duration=duration, egos=egos)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # as rlrn-train drive does on a CPU
    try:
        out = {}
        for name, driver in (("policy", "policy"), ("expert", "expert")):
            log = Episode(cfg, loop, seed, driver, "on", policy=policy if driver == "policy" else None).run()
            steps = len(set(log.steps["t"]))
            out[name] = {"steps_per_s": steps / log.loop_time, "real_time_factor": steps * cfg.sim.step_length / log.loop_time,
                         "policy_share": log.policy_time / log.loop_time}
    finally:
        torch.set_num_threads(threads)
    out["egos"] = egos
    out["policy_over_expert_time"] = out["expert"]["steps_per_s"] / out["policy"]["steps_per_s"]
    return out


def run(data: str | None, model_name: str, preset: str, batch_size: int, max_batches: int) -> dict[str, Any]:
    torch.set_flush_denormal(True)
    spec = get_spec(model_name)
    if data:
        from rlrn_data.reader import open_dataset
        ds = open_dataset(data)
    else:
        from .synthetic import SyntheticDataset
        ds = SyntheticDataset(partitions={"train": [(3, 0), (3, 1), (3, 2)]}, samples_per_partition=2048,
                              bev_size=64)
    six = ds.load("train", n_normal=3, n_ghost=2)
    mix = ds.load("train", n_normal=spec.n_normal, n_ghost=spec.n_ghost)
    threads = torch.get_num_threads()
    out: dict[str, Any] = {
        "model": model_name, "preset": preset, "data": data or "synthetic",
        "bev": [ds.info.bev_height, ds.info.bev_width],
        "torch": torch.__version__, "threads": threads, "cpu": platform.processor() or platform.machine(),
        "load_average_1min": os.getloadavg()[0],
        "train_n6": bench_training(six, _model(model_name, preset, ds.info), batch_size, max_batches),
        "train_mix": bench_training(mix, _model(model_name, preset, ds.info), batch_size, max_batches),
        "inference": bench_inference(six, _model(model_name, preset, ds.info)),
    }
    torch.set_num_threads(1)
    out["inference_1_thread"] = bench_inference(six, _model(model_name, preset, ds.info))
    torch.set_num_threads(threads)
    out["closed_loop"] = {f"{n}_egos": bench_closed_loop(model_name, preset, n) for n in (1, 20)}
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m rlrn_model.bench", description=__doc__.splitlines()[0])
    p.add_argument("--data", default=None, help="dataset folder (default: synthetic 64x64 data)")
    p.add_argument("--model", default="rlrn-t")
    p.add_argument("--preset", default="quick")
    p.add_argument("--batch-size", type=int, default=256)
    p.add_argument("--batches", type=int, default=12, help="measured batches per figure (after 2 warm-up)")
    p.add_argument("--out", default=None, help="JSON file to write (default: print only)")
    args = p.parse_args(argv)
    result = run(args.data, args.model, args.preset, args.batch_size, args.batches)
    print(json.dumps(result, indent=1))
    if args.out:
        # the training section of a results file that the data benchmark may already have written
        path = pathlib.Path(args.out)
        path.parent.mkdir(parents=True, exist_ok=True)
        try:
            merged = json.loads(path.read_text()) if path.exists() else {}
        except json.JSONDecodeError:
            merged = {}
        merged = merged if isinstance(merged, dict) else {}
        merged["training"] = result
        write_json_atomic(path, merged)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
