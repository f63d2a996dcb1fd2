"""``rlrn-data build``: plan jobs, run them on worker processes, publish the dataset.

One SUMO per process (libsumo's rule): ``workers`` processes each run whole jobs. Jobs are
independent and seeded, so the content does not depend on the number of workers or their order.

Executors (``--executor``):

* ``local`` — a spawn pool of ``workers`` processes on this machine (one process: in-line).
* ``ray`` — each job is a Ray task (``num_cpus=1``) on the cluster at ``--ray-address`` (or a
  local Ray of ``workers`` CPUs when none is given). The workers write their shards straight into
  OUT, which must be a filesystem every node mounts at the same absolute path, or a ``pyarrow.fs`` URI
  (``s3://bucket/prefix``, ``gs://...``) that every node can reach (rlrn_data.storage); each job publishes
  its shards and its job record atomically (rename), as in the local pool, and the driver writes
  the card and the manifest last, from the job records. A task whose worker dies is retried by Ray
  (``RAY_RETRIES`` times): the retry rewrites the job's temporaries and publishes once. A driver
  killed mid-build leaves job records that the next build (local or Ray) resumes from, under the
  same lock; its Ray tasks may run on for a moment, but a task publishes only while
  ``.rlrn/build.json`` still names the build that planned it. The shards do not depend on the executor (tested byte for byte).
"""

from __future__ import annotations

import contextlib
import importlib.util
import multiprocessing as mp
import os
import queue
import signal
import sys
import time
import uuid
from dataclasses import asdict

import pyarrow.parquet as pq

from rlrn_common.files import sha256_file

from . import storage
from .card import write_card
from .collector import Job, plan_jobs, run_job
from .config import DatasetConfig
from .drivers import perturbed_control
from .errors import DatasetError, RlrnDataError
from .interaction import COLUMNS, interaction_figures
from .scenario import resolve_scenario

from .writer import (JobWriter, build_lock, check_disk_space, check_out_dir, discard_empty_build,
                     os_reason, owns, prepare_resume, remove_temporaries, superseded, versions, write_manifest)


TIMING = ("wall_time", "expert_time")  # [s] of a job, for the log and the benchmark
EXECUTORS = ("local", "ray")
RAY_RETRIES = 3  # a job whose Ray worker dies is run again this many times
ray_used = False  # set once this process has started or joined Ray (the CLI then skips the interpreter's teardown)
# fault injection for the tests: a Ray worker that finds this variable set to a path that does not exist
# creates it and dies, once per build (so the retry of a killed worker is tested end to end)
RAY_KILL_ONCE_ENV = "RLRN_TEST_RAY_KILL_ONCE"


def _job_main(job: Job, cfg: DatasetConfig, out: storage.Location, progress_q, build_pid: int | None = None,
              build_id: str | None = None, control_factory=None) -> dict:
    """Run one job and publish its shards; on any failure publish nothing of it.

    ``build_pid``: in a pool worker, the pid of the build that holds the lock. A worker whose
    build was killed (its parent changed) publishes nothing, so that it cannot race a new build.
    ``build_id``: the id of the build that planned the job (``.rlrn/build.json``). A job whose build
    was replaced by another one (a Ray task that outlived its killed driver) publishes nothing."""
    writer = JobWriter(out, cfg, job.name, job.split)
    last = [time.perf_counter(), 0]

    def progress(n: int) -> None:
        last[1] += n
        now = time.perf_counter()
        if progress_q is not None and (now - last[0] > 0.2):
            progress_q.put(last[1])
            last[0], last[1] = now, 0

    try:
        control = control_factory(job, cfg) if control_factory is not None else perturbed_control(job, cfg)
        stats = run_job(job, cfg, writer.write, progress, control)
    except BaseException:
        writer.discard()
        raise
    if build_pid is not None and os.getppid() != build_pid:
        writer.discard()
        raise SystemExit(f"rlrn-data: the build (pid {build_pid}) is gone; job {job.name} publishes nothing")
    if build_id is not None and not owns(out, build_id):
        writer.discard()
        raise superseded(out, f"job {job.name}")
    if progress_q is not None and last[1]:
        progress_q.put(last[1])
    d = asdict(stats)
    timing = {k: d.pop(k) for k in TIMING}  # not content: kept out of the records and the manifest
    d.update(split=job.split, seed=job.seed)
    return writer.publish(d) | timing


_Q = None
_BUILD_PID: int | None = None


def _init_worker(q, build_pid: int) -> None:
    global _Q, _BUILD_PID
    _Q, _BUILD_PID = q, build_pid
    # Ctrl-C reaches the whole process group: the build process answers it (it stops the pool and
    # cleans up); a worker printing its own KeyboardInterrupt traceback would only be noise
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _pool_job(args):
    job, cfg, out, build_id, control_factory = args
    try:
        return "ok", _job_main(job, cfg, out, _Q, _BUILD_PID, build_id, control_factory)
    except RlrnDataError as e:
        return "error", (str(e), e.exit_code)


def _worker_error(payload: tuple[str, int]) -> RlrnDataError:
    """A worker's user-facing error, raised again here with its message and its exit code."""
    message, code = payload
    return DatasetError(message) if code == DatasetError.exit_code else RlrnDataError(message)


def _ray_job(job: Job, cfg: DatasetConfig, out, build_id: str | None = None):
    """One job as a Ray task (see the module docstring)."""
    marker = os.environ.get(RAY_KILL_ONCE_ENV)
    if marker and not os.path.exists(marker):
        with open(marker, "w") as fh:
            fh.write(job.name)
        os._exit(1)  # a worker killed mid-job, as the OOM killer or a lost node would
    try:
        return "ok", _job_main(job, cfg, storage.location(out), None, build_id=build_id)
    except RlrnDataError as e:
        return "error", (str(e), e.exit_code)


def _stop_local_ray(ray) -> None:
    """Shut down the local Ray this build started. Its agents (``ray::DashboardAgent``,
    ``ray::RuntimeEnvAgent``) can outlive their raylet when Ctrl-C comes while Ray starts; they are in
    this process's group and carry ``RAY_RAYLET_PID`` (or the title ``ray::...``), and go too."""
    try:
        ray.shutdown()
    except Exception:  # noqa: BLE001 - best effort while stopping
        pass
    if not os.path.isdir("/proc"):
        return
    me, group = os.getpid(), os.getpgrp()
    for _ in range(8):  # the raylet may still be starting one as it stops: look again for a moment
        found = 0
        for entry in os.listdir("/proc"):
            if not entry.isdigit() or int(entry) == me:
                continue
            pid = int(entry)
            try:
                if os.getpgid(pid) != group:
                    continue
                with open(f"/proc/{pid}/cmdline", "rb") as fh:
                    title = fh.read()
                with open(f"/proc/{pid}/environ", "rb") as fh:
                    if b"RAY_RAYLET_PID=" not in fh.read() and not title.startswith(b"ray::"):
                        continue
                os.kill(pid, signal.SIGKILL)
                found += 1
            except OSError:
                continue
        time.sleep(0.25)


def _check_reachable(address: str, timeout: float = 10.0) -> None:
    """A one-line error, in seconds, for an address nobody answers at (Ray itself retries for ever)."""
    import socket

    if address == "auto":
        return
    hostport = address.split("://", 1)[-1]
    host, _, port = hostport.rpartition(":")
    if not host or not port.isdigit():
        raise RlrnDataError(f"--ray-address {address}: expected HOST:PORT, ray://HOST:PORT or auto")
    try:
        socket.create_connection((host, int(port)), timeout=timeout).close()
    except OSError as e:
        raise RlrnDataError(f"--ray-address {address}: cannot join the Ray cluster (nothing answers at {hostport}: "
                            f"{e.strerror or e})") from None


def _run_ray(jobs: list[Job], cfg: DatasetConfig, out: storage.Location, workers: int, address: str | None, bar,
             build_id: str | None = None) -> list:
    """Every job as a Ray task; returns their (status, payload) as the pool does."""
    try:
        import ray
    except ImportError:
        raise RlrnDataError("--executor ray needs Ray: pip install '.[ray]' (or: pip install 'ray>=2.40,<3')") from None
    global ray_used
    ray_used = True
    started = False
    if not ray.is_initialized():
        address = address or os.environ.get("RAY_ADDRESS") or None  # what `ray job submit` sets
        if address:
            _check_reachable(address)
        kwargs = {"address": address} if address else {"num_cpus": workers}
        try:
            ray.init(include_dashboard=False, log_to_driver=False, configure_logging=False, **kwargs)
        except (ConnectionError, ValueError, RuntimeError) as e:
            first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
            raise RlrnDataError(f"--ray-address {address}: cannot join the Ray cluster ({first})") from None
        except BaseException:  # Ctrl-C while Ray starts: stop what it started, leave no process behind
            _stop_local_ray(ray)
            raise
        started = True
    refs: dict = {}
    try:
        task = ray.remote(num_cpus=1, max_retries=RAY_RETRIES)(_ray_job)
        # a local OUT: every node mounts it at the same absolute path; an object store: the same URI
        where = out if isinstance(out, storage.ObjectPath) else str(out.resolve())
        refs = {task.remote(j, cfg, where, build_id): j for j in jobs}
        results = []
        while refs:
            done, _ = ray.wait(list(refs), num_returns=1, timeout=0.5)
            for ref in done:
                job = refs.pop(ref)
                try:
                    results.append(ray.get(ref))
                except ray.exceptions.RayError as e:
                    first = " ".join(str(e).split())[:200]
                    raise RlrnDataError(f"job {job.name} failed on Ray after {RAY_RETRIES} retries: {first}") from None
                if bar is not None:
                    bar.update(job.total)
        return results
    finally:
        for ref in refs:  # stopped early (an error, Ctrl-C): the other jobs go too
            ray.cancel(ref, force=True)
        if started:
            _stop_local_ray(ray)


def default_workers() -> int:
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1)


def build_dataset(cfg: DatasetConfig, out: storage.Location | str, workers: int | None = None, progress: bool = True,
                  log=None, timing: dict | None = None, executor: str = "local", ray_address: str | None = None,
                  force: bool = False, control_factory=None) -> dict:
    """Make (or resume) the dataset of ``cfg`` in ``out``; return the manifest.

    ``control_factory(job, cfg)``: for a dataset whose egos a policy drives with the expert
    (``cfg.rollout.run``, DAgger), the job's control (``rlrn_data.drivers.MixtureControl``); a picklable
    callable, made again in each worker process (``rlrn-train dagger`` passes one that loads the run).

    ``executor``: ``local`` or ``ray`` (see the module docstring). ``force``: write the card again even where
    it was edited after the build (otherwise refused).

    ``timing``, if given, receives the summed wall and expert seconds of the jobs run now (the
    benchmark's expert share)."""
    out = storage.location(out, "OUT")
    log = log or (lambda msg: print(msg, file=sys.stderr))
    if executor not in EXECUTORS:
        raise RlrnDataError(f"--executor {executor!r} is not an executor (known: {', '.join(EXECUTORS)})")
    if ray_address and executor != "ray":
        raise RlrnDataError("--ray-address needs --executor ray")
    if executor == "ray":  # before OUT is touched: Ray there, and somebody at the address
        if importlib.util.find_spec("ray") is None:
            raise RlrnDataError("--executor ray needs Ray: pip install '.[ray]' (or: pip install 'ray>=2.40,<3')")
        address = ray_address or os.environ.get("RAY_ADDRESS")
        if address:
            _check_reachable(address)
    if cfg.rollout.run and control_factory is None:
        raise RlrnDataError(f"rollout.run = {cfg.rollout.run!r}: a dataset of a policy's rollouts is made by "
                            f"`rlrn-train dagger`, which loads the policy (rlrn-data builds the expert's datasets)")
    if control_factory is not None and executor == "ray":
        raise RlrnDataError("--executor ray does not run policy rollouts (rlrn-train dagger): use the local executor")
    scenario = resolve_scenario(cfg.sim.scenario)  # fail before touching OUT
    from .reader import check_out_not_inside_a_dataset

    check_out_not_inside_a_dataset(out)
    build_id = uuid.uuid4().hex
    try:
        created = check_out_dir(out)
        with build_lock(out):
            try:
                return _build(cfg, out, scenario, workers, progress, log, timing, executor, ray_address, build_id, force,
                              control_factory)
            except BaseException:
                if owns(out, build_id):  # never clean up what another build now owns
                    with contextlib.suppress(OSError):  # best effort: the error that got us here is what counts
                        remove_temporaries(out)  # of workers stopped mid-write (the pool is terminated by now)
                        discard_empty_build(out, created)  # a corrected rerun must not find a half-made .rlrn/
                raise
    except storage.StoreError as e:  # a store that failed mid-build: one line; the next build resumes
        raise DatasetError(f"{e}; run the same command again to resume") from None
    except RlrnDataError:
        raise
    except OSError as e:  # a disk that failed mid-build
        raise DatasetError(f"OUT {out}: {os_reason(e)}; run the same command again to resume") from None


def _build(cfg: DatasetConfig, out: storage.Location, scenario, workers: int | None, progress: bool, log, timing,
           executor: str = "local", ray_address: str | None = None, build_id: str = "", force: bool = False,
           control_factory=None) -> dict:
    """The build itself, under the lock of OUT."""
    done = prepare_resume(out, cfg, log, build_id=build_id, force=force)
    jobs = [j for j in plan_jobs(cfg) if j.name not in done]
    if done:
        log(f"rlrn-data: resuming: {len(done)} finished job(s) kept, {len(jobs)} to run")
    check_disk_space(out, cfg, jobs)
    workers = max(1, min(workers or default_workers(), max(len(jobs), 1)))
    records = dict(done)
    t0 = time.perf_counter()
    total = sum(j.total for j in jobs)
    bar = _progress_bar(total, progress)
    try:
        if executor == "ray" and jobs:
            for status, payload in _run_ray(jobs, cfg, out, workers, ray_address, bar, build_id):
                if status == "error":
                    raise _worker_error(payload)
                records[payload["job"]] = payload
        elif workers == 1:
            q = _ListQueue(bar)
            for job in jobs:
                rec = _job_main(job, cfg, out, q, build_id=build_id, control_factory=control_factory)
                records[job.name] = rec
        else:
            ctx = mp.get_context("spawn")
            progress_q = ctx.Queue()
            with ctx.Pool(workers, initializer=_init_worker, initargs=(progress_q, os.getpid())) as pool:
                pending = pool.imap_unordered(_pool_job, [(j, cfg, out, build_id, control_factory) for j in jobs])
                results = _drain(pending, progress_q, bar, len(jobs))
            for status, payload in results:
                if status == "error":
                    raise _worker_error(payload)
                records[payload["job"]] = payload
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - t0
    for rec in records.values():
        for k in TIMING:
            spent = rec.pop(k, None)
            if timing is not None and spent is not None:
                timing[k] = timing.get(k, 0.0) + spent
    ordered = [records[j.name] for j in plan_jobs(cfg)]
    extra = {
        "scenario": scenario.describe() | {"net_sha256": sha256_file(scenario.net_file)},
        "versions": versions(),
        "interaction": {sp.name: split_figures(out, [r for r in ordered if r["stats"]["split"] == sp.name])
                        for sp in cfg.splits},
    }
    if not owns(out, build_id):
        raise superseded(out, "this build")
    extra["card_sha256"] = write_card(out, cfg, ordered, extra)
    manifest = write_manifest(out, cfg, ordered, extra)
    if total:
        where = f"Ray at {ray_address}" if ray_address else (f"local Ray, {workers} CPU(s)" if executor == "ray"
                                                             else f"{workers} worker(s)")
        log(f"rlrn-data: {total} samples in {wall:.1f} s ({total / max(wall, 1e-9):.0f} samples/s, {where}) -> {out}")
    for warning in incident_warnings(manifest):
        log(f"rlrn-data: WARNING: {warning}")
    return manifest


def split_figures(out: storage.Location, records: list[dict]) -> dict:
    """The interaction figures (rlrn_data.interaction) of one split's shards."""
    tables = []
    for r in records:
        for s in r["shards"]:
            where, fs = storage.parquet_target(out / s["path"])
            tables.append(pq.read_table(where, filesystem=fs, columns=COLUMNS))
    return interaction_figures(tables, [r["stats"] for r in records])


def incident_warnings(manifest: dict) -> list[str]:
    """What a user must hear about a build: collisions, teleports, commands SUMO did not realise."""
    out = []
    if manifest["collisions"] or manifest["teleports"]:
        out.append(f"SUMO reported {manifest['collisions']} collision(s) (egos involved: {manifest['ego_collisions']}) "
                   f"and {manifest['teleports']} teleport(s) (egos: {manifest['ego_teleports']}); the vehicles involved "
                   f"are left out of every sample after the incident, but the traffic around them was disturbed "
                   f"(see manifest.json, jobs)")
    share = manifest["unrealised_share"]
    if share > 0.01:
        out.append(f"SUMO did not realise the expert's acceleration in {share:.2%} of the ego steps (more than 1 %): "
                   f"those labels do not match the motion that followed")
    return out


class _ListQueue:
    """In-process stand-in for the progress queue."""

    def __init__(self, bar):
        self.bar = bar

    def put(self, n: int) -> None:
        if self.bar is not None:
            self.bar.update(n)


def _drain(pending, progress_q, bar, n: int) -> list:
    """The pool's ``n`` results, feeding the progress bar from the workers' queue meanwhile."""
    results = []
    while len(results) < n:
        try:
            results.append(pending.next(timeout=0.1))
        except mp.TimeoutError:
            pass
        while True:
            try:
                k = progress_q.get_nowait()
            except queue.Empty:
                break
            if bar is not None:
                bar.update(k)
    return results


def _progress_bar(total: int, enabled: bool):
    if not enabled or total == 0:
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit="samples", desc="collect", smoothing=0.1, file=sys.stderr)
