"""``rlrn-train report``: one page that says whether RLRN's robustness to ghosts holds on a dataset.

Inputs: the runs under ``RUNS`` (``runs/<model>/<run-id>/``) that finished training on this dataset
(their ``run.json`` names its content id: the hash of its shards), evaluated on its eval split. Per model the *main* run is the
latest finished one with the preset's D; runs that differ from it only in ``train.seed`` are its
*seeds*, and ``rlrn-t`` runs that differ only in D (``model.confidence_range`` = ``relation_range``)
make the sensitivity to D. Predictions are made with ``rlrn-train predict``'s code, or reused when
their run, checkpoint epoch and dataset content match.

Outputs, in ``OUT/<dataset folder name>/`` (default ``reports/``):

* ``results.json``: every number, with the run ids, the dataset fingerprint and the git commit;
* one CSV per table, the predictions used (``preds/``), ``REPORT.md`` with its PNG figures.

The numbers are computed by :mod:`rlrn_model.tables`; nothing in the report is written by hand. The
same predictions give the same report, byte for byte (no time stamps; seeded bootstrap; PNGs without
metadata).
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import logging
import os
import pathlib
import shutil
import signal
import tempfile
from typing import TYPE_CHECKING, Any

import numpy as np

from rlrn_data.reader import CLOSE_AHEAD, LANE_HALF, DatasetLike, close_ahead_flags, reopenable

from . import tables as T
from rlrn_common.files import (WriteError, check_writable_dir, json_default, json_text, missing_ancestor,
                               remove_empty_dirs)
from rlrn_common.files import write_atomic as _write_atomic
from .errors import CheckpointError, PredictionsError
from .evaluation import load_predictions

if TYPE_CHECKING:
    from .runs import Run

logger = logging.getLogger("rlrn_model")
D_KEYS = ("confidence_range", "relation_range")


def _without(cfg: dict, *paths: tuple[str, str]) -> str:
    c = json.loads(json.dumps(cfg))
    for section, key in paths:
        c.get(section, {}).pop(key, None)
    c.get("train", {}).pop("progress", None)
    return json.dumps(c, sort_keys=True)


def main_distance(found: dict[str, list[Run]]) -> float:
    """[m] the D of the main runs: the most common D among the newest run of each model (ties: the larger),
    so a preset's D (10 m in ``paper``, 40 m in ``quick``) wins over an rlrn-t run of the D sweep."""
    newest = [runs[0].distance for runs in found.values() if runs]
    return max(set(newest), key=lambda d: (newest.count(d), d)) if newest else 10.0


def group_runs(found: dict[str, list[Run]], default_distance: float | None = None) -> dict[str, Any]:
    """main run per model, its seeds, and rlrn-t's D variants (see the module docstring)."""
    main, seeds, distances = {}, {}, {}
    if default_distance is None:
        default_distance = main_distance(found)
    for model, runs in found.items():
        at_d = [r for r in runs if r.distance == default_distance] or runs
        m = at_d[0]
        main[model] = m
        same = _without(m.config, ("train", "seed"))
        seeds[model] = sorted((r for r in runs if _without(r.config, ("train", "seed")) == same),
                              key=lambda r: r.seed)
        if model == "rlrn-t":
            base = _without(m.config, *(("model", k) for k in D_KEYS))
            by_d: dict[float, Run] = {}
            for r in runs:  # newest first: keep the newest of each D
                if _without(r.config, *(("model", k) for k in D_KEYS)) == base and r.distance not in by_d:
                    by_d[r.distance] = r
            distances = dict(sorted(by_d.items()))
    return {"main": main, "seeds": seeds, "distances": distances}


def ensure_predictions(run: Run, dataset: DatasetLike, folder: pathlib.Path, device: str) -> pathlib.Path:
    """``folder/<model>__<run-id>.parquet``: reused when it came from the very checkpoint the run has now
    (its sha256: a run deleted and trained again under the same id and epoch has other weights) and from
    the same dataset content."""
    import pyarrow.parquet as pq

    from .checkpoint import read_meta
    from .predict import predict

    out = folder / f"{run.model}__{run.run_id}.parquet"
    if out.is_file():
        try:
            md = pq.read_schema(out).metadata or {}
            weights = str(read_meta(run.path / "best.json").get("sha256"))
            if (md.get(b"rlrn.run", b"").decode() == str(run.path)
                    and md.get(b"rlrn.dataset_content", b"").decode() == dataset.content_id
                    and md.get(b"rlrn.checkpoint_sha256", b"").decode() == weights
                    and "fooled_brake" in pq.read_schema(out).names):
                pq.read_table(out)  # every page decoded: a damaged body behind a sound footer is made again
                return out
        except Exception:  # a damaged file of this report's cache (its folder is ours) is simply made again
            logger.warning("report: %s is damaged; predicting it again", out)
            out.unlink(missing_ok=True)
    logger.info("report: predicting %s on %s", run.key, dataset.root)
    predict(run.path, dataset, "eval", out, device=device)
    return out


def _scored(path: pathlib.Path, agents: dict) -> T.Scored:
    import pyarrow.parquet as pq

    p = load_predictions(path)
    t = pq.read_table(path, columns=["ghost_score", "agent_is_ghost"])
    missing = [s for s in p.sample_id[:1] if s not in agents]
    if missing:
        raise PredictionsError(f"{path}: sample {missing[0]!r} is not in the dataset's eval split (predictions of "
                          f"another dataset?)")
    place = [agents[s][0] for s in p.sample_id]
    kind = [agents[s][1] for s in p.sample_id]
    close = [agents[s][2] for s in p.sample_id]
    return T.score(p, place, kind, t.column("ghost_score").to_pylist(), t.column("agent_is_ghost").to_pylist(), close)


REPORT_MARK = "Every number below is computed by `rlrn-train report`"  # what marks a REPORT.md as ours
RESULTS_FORMAT = "rlrn-report"  # results.json says so, and lists the files the report wrote ("outputs")


def check_report_folder(folder: pathlib.Path, dataset: DatasetLike, force: bool = False) -> list[str]:
    """The report folder must hold nothing but an earlier report of this same dataset (same folder): a
    REPORT.md that ``rlrn-train report`` did not write, a results.json of another tool or of another dataset
    with the same folder name are refused (one line, before any work) unless ``force``. Returns the files
    the earlier report wrote, so that those it does not write again can be removed."""
    results, md = folder / "results.json", folder / "REPORT.md"
    try:
        if md.is_file() and REPORT_MARK not in md.read_text(encoding="utf-8", errors="replace") and not force:
            raise WriteError(f"report --out: {md} was not written by rlrn-train report; pass --force to replace it, "
                             f"or choose another --out")
        if not results.exists():
            return []
        old = json.loads(results.read_bytes().decode("utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        old = None
    if not isinstance(old, dict) or old.get("format") != RESULTS_FORMAT:
        if force:
            return []
        raise WriteError(f"report --out: {results} was not written by rlrn-train report; pass --force to replace it, "
                         f"or choose another --out")
    root = (old.get("provenance") or {}).get("dataset", {}).get("root")
    if root != reopenable(dataset.root) and not force:
        raise WriteError(f"report --out: {folder} holds the report of another dataset with the same folder name "
                         f"({root}); pass --force to replace it, or choose another --out")
    return [str(f) for f in old.get("outputs") or [] if isinstance(f, str) and "/" not in f and f != ".."]


def build_report(dataset: DatasetLike, runs_root: str | pathlib.Path = "runs", out_root: str | pathlib.Path = "reports",
                 device: str = "auto", force: bool = False) -> pathlib.Path:
    """Write the report of ``dataset`` (an ``open_dataset`` result); returns its REPORT.md. ``force``: replace
    what is in the report folder even when an earlier report did not write it (see
    :func:`check_report_folder`)."""
    from .runs import discover_runs, resolve_device  # torch: imported where runs are read

    resolve_device(device)  # a device this machine lacks is refused before anything is read or made
    found = discover_runs(runs_root, dataset.content_id)
    if not found:
        raise CheckpointError(f"no finished run under {runs_root} was trained on {dataset.root} (content "
                              f"{dataset.content_id}); train some first, e.g. make train MODEL=rlrn-t DATA={dataset.root}")
    groups = group_runs(found)
    folder = pathlib.Path(out_root) / dataset.root.resolve().name
    earlier = check_report_folder(folder, dataset, force)
    made = missing_ancestor(folder / "preds")
    preds_dir = check_writable_dir(folder / "preds", "report --out: the report folder")  # a file in the way
    try:
        return _build(dataset, folder, preds_dir, groups, earlier, device)
    except BaseException:  # a failed or interrupted report leaves no folder it made and left empty
        remove_empty_dirs(preds_dir, made)
        raise


def _build(dataset: DatasetLike, folder: pathlib.Path, preds_dir: pathlib.Path, groups: dict, earlier: list[str],
           device: str) -> pathlib.Path:
    """:func:`build_report` once its folders are checked: the predictions, the tables, the outputs."""
    from .runs import git_commit

    t = dataset.columns("eval", ["sample_id", "agent_ghost_placement", "agent_ghost_kind", "agent_hist"])
    agents = dict(zip(t.column("sample_id").to_pylist(),
                      zip(t.column("agent_ghost_placement").to_pylist(), t.column("agent_ghost_kind").to_pylist(),
                          close_ahead_flags(t))))
    del t
    needed = {r.key: r for r in groups["main"].values()}
    needed.update({r.key: r for runs in groups["seeds"].values() for r in runs})
    needed.update({r.key: r for r in groups["distances"].values()})
    scored = {key: _scored(ensure_predictions(r, dataset, preds_dir, device), agents)
              for key, r in sorted(needed.items())}
    main = {m: scored[r.key] for m, r in _ordered(groups["main"]).items()}
    results = compute(main, {m: [scored[r.key] for r in rs] for m, rs in groups["seeds"].items()},
                      {d: scored[r.key] for d, r in groups["distances"].items()})
    results["provenance"] = {
        "dataset": {"root": reopenable(dataset.root), "fingerprint": dataset.fingerprint, "content": dataset.content_id},
        "git_commit": git_commit(),
        "runs": {m: {"run_id": r.run_id, "epoch": r.epoch, "seed": r.seed, "D": r.distance,
                     "predictions": str((preds_dir / f"{r.model}__{r.run_id}.parquet").relative_to(folder))}
                 for m, r in _ordered(groups["main"]).items()},
        "seeds": {m: [r.run_id for r in rs] for m, rs in groups["seeds"].items() if len(rs) > 1},
        "distances": {str(d): r.run_id for d, r in groups["distances"].items()},
    }
    written = write_outputs(folder, results, score_distributions(main))
    for name in set(earlier) - set(written):  # what an earlier report of this dataset wrote and this one did not
        (folder / name).unlink(missing_ok=True)
    return folder / "REPORT.md"


def score_distributions(main: dict[str, T.Scored]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """model -> (ghost scores, is_ghost) of every real non-ego agent and ghost, for the figure."""
    out = {}
    for m, s in main.items():
        if not s.ghost_score or all(x is None for x in s.ghost_score):
            continue
        sc = [v for row in s.ghost_score if row is not None for v in row[1:]]
        gh = [v for row, sr in zip(s.is_ghost, s.ghost_score) if sr is not None for v in row[1:]]
        out[m] = (np.asarray(sc, np.float64), np.asarray(gh, bool))
    return out


_ORDER = (T.NULL_MODEL, *T.MAIN_MODELS, *T.ABLATIONS)


def _ordered(d: dict) -> dict:
    return {k: d[k] for k in sorted(d, key=lambda m: (_ORDER.index(m) if m in _ORDER else len(_ORDER), m))}


def compute(main: dict[str, T.Scored], seeds: dict[str, list[T.Scored]], distances: dict[float, T.Scored]) -> dict:
    """Every number of the report from scored predictions (pure: used by the tests on synthetic data)."""
    t1 = T.table1(main)
    t3 = T.table3(main)
    paired1 = {m: T.paired(s, 3, 1, f"{m}/3/1") for m, s in main.items()}
    abl_models = {m: main[m] for m in ("rlrn-t", *T.ABLATIONS) if m in main}
    out = {
        "table1": t1, "table1_relevant": T.table1(main, "relevant"),
        "table2": T.table2(main), "table3": t3, "table3_relevant": T.table3(main, "relevant"),
        "table4": T.table4(main), "ablation": {m: t1[m] for m in abl_models},
        "paired_effect": {m: {g: T.paired(s, 3, g, f"{m}/3/{g}") for g in (1, 2)} for m, s in main.items()},
        "phantom_brakes": {m: T.phantom_brakes(s) for m, s in main.items()},
        "ghost_detection": {m: d for m, s in main.items() if (d := T.ghost_detection(s)) is not None},
        "claims": T.claims(t1, t3, paired1, {m: t1[m] for m in abl_models}),
        "checks": T.robustness_checks(main),
        "hard_brakes": {m: {g: T.hard_brakes(s, g) for g in (0, 1, 2)} for m, s in main.items()},
    }
    out["seeds"] = {}
    for m, runs in seeds.items():
        if len(runs) > 1:
            clean = [float(s.score[T.rows_at(s, 3, 0)].mean()) for s in runs if T.rows_at(s, 3, 0).any()]
            ghost = [float(s.score[T.rows_at(s, 3, (1, 2))].mean()) for s in runs if T.rows_at(s, 3, (1, 2)).any()]
            out["seeds"][m] = {"runs": len(runs), "mAcc_clean_nv3": _spread(clean), "mAcc_ghosts_nv3": _spread(ghost)}
    out["distance"] = {str(d): {"mAcc_clean_nv3": T.cell(s, T.rows_at(s, 3, 0), f"D/{d}/0")["mAcc"],
                                "mAcc_ghosts_nv3": T.cell(s, T.rows_at(s, 3, (1, 2)), f"D/{d}/12")["mAcc"],
                                "ghost_auroc": (T.ghost_detection(s) or {}).get("auroc")}
                       for d, s in distances.items()}
    return out


def _spread(values: list[float]) -> dict:
    return {"mean": float(np.mean(values)), "std": float(np.std(values)), "min": float(np.min(values)),
            "max": float(np.max(values))} if values else {}


# -- output -----------------------------------------------------------------------------------------------


def _fmt(c: dict | None, paper: float | None = None) -> str:
    if not c or c.get("mAcc") is None:
        return "-"
    lo, hi = c["ci"]
    text = f"{c['mAcc']:.3f} [{lo:.3f}, {hi:.3f}] n={c['n']}"
    return text + (f" ({paper:.3f})" if paper is not None else "")


def _csv(rows: list[list]) -> bytes:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerows(rows)
    return buf.getvalue().encode()


def _md_table(head: list[str], rows: list[list[str]]) -> list[str]:
    return ["| " + " | ".join(head) + " |", "|" + "---|" * len(head),
            *["| " + " | ".join(r) + " |" for r in rows], ""]


STAGE_PREFIX = ".report-staging-"  # + "<pid>-<random>": a report's files are written there, then moved into place


@contextlib.contextmanager
def _signals_deferred():
    """SIGINT and SIGTERM that arrive inside are acted on when it ends (their handlers then run as usual);
    outside the main thread, where no handler can be set, nothing is deferred."""
    pending: list[int] = []
    try:
        previous = {sig: signal.signal(sig, lambda signum, frame: pending.append(signum))
                    for sig in (signal.SIGINT, signal.SIGTERM)}
    except ValueError:  # not the main thread
        yield
        return
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if pending:
            signal.raise_signal(pending[0])


def _dead_stage(path: pathlib.Path) -> bool:
    """A staging folder of a report that no longer runs: named ``.report-staging-<pid>-<random>`` with no
    process of that pid; a folder of any other name, or of a live report, is not ours to remove."""
    pid, sep, _ = path.name[len(STAGE_PREFIX):].partition("-")
    if not sep:
        return False
    if not path.is_dir() or path.is_symlink() or not pid.isdigit() or int(pid) == os.getpid():
        return False
    try:
        os.kill(int(pid), 0)
    except ProcessLookupError:
        return True
    except (PermissionError, OverflowError, OSError):
        return False
    return False


class _Writer:
    """Writes the report's files into a staging folder inside its folder, each atomically, and records
    their names; :meth:`commit` moves them all into place. A report stopped before (Ctrl-C, a failure)
    leaves the files of before untouched and none of its own (:meth:`discard`; a SIGKILLed one's
    staging folder is removed by the next report)."""

    def __init__(self, folder: pathlib.Path):
        self.folder, self.written = folder, []
        for stale in folder.glob(f"{STAGE_PREFIX}*"):  # of a report that was killed (SIGKILL)
            if _dead_stage(stale):
                shutil.rmtree(stale, ignore_errors=True)
        self.stage = pathlib.Path(tempfile.mkdtemp(prefix=f"{STAGE_PREFIX}{os.getpid()}-", dir=folder))

    def __call__(self, name: str, data: bytes) -> None:
        _write_atomic(self.stage / name, data)
        self.written.append(name)

    def path(self, name: str) -> pathlib.Path:
        return self.stage / name

    def add(self, name: str) -> None:
        self.written.append(name)

    def commit(self) -> None:
        """Every file into the report folder, results.json (the marker that lists them) last: all or, with
        a folder in the way of one, none (a one-line WriteError); Ctrl-C and SIGTERM wait for the moves."""
        names = sorted(set(self.written), key=lambda n: n == "results.json")
        for name in names:
            target = self.folder / name
            if target.exists() and not target.is_file():
                raise WriteError(f"report --out: {target} is in the way of the report's {name} (a folder, not a "
                                 f"file); move it away")
        with _signals_deferred():  # renames only: a stop now would leave old and new files mixed
            for name in names:
                os.replace(self.stage / name, self.folder / name)
        self.stage.rmdir()

    def discard(self) -> None:
        shutil.rmtree(self.stage, ignore_errors=True)


def _header_md(r: dict) -> list[str]:
    """The title, the provenance and the runs."""
    md = [f"# Ghost robustness on `{r['provenance']['dataset']['root']}`", "",
                     f"Dataset fingerprint `{r['provenance']['dataset']['fingerprint']}` (settings), content "
                     f"`{r['provenance']['dataset']['content']}` (shards), git commit "
                     f"`{r['provenance']['git_commit']}`. Every number below is computed by `rlrn-train report` "
                     f"(`rlrn_model/tables.py`) from the predictions in `preds/`; all of them are in `results.json`.",
                     "mAcc cells read `value [95 % bootstrap interval by scene] n=samples (the paper's value)`.", "",
                     "## Runs", *_md_table(["model", "run", "epoch", "seed", "D [m]"], [
                         [m, v["run_id"], str(v["epoch"]), str(v["seed"]), f"{v['D']:g}"]
                         for m, v in r["provenance"]["runs"].items()])]
    return md


def _claims_md(r: dict) -> list[str]:
    """The paper's claims, and the checks of the credible expert with its hard brakes."""
    md: list[str] = []
    md += ["## The paper's claims", *_md_table(["claim", "on this data", "numbers"], [
        [c["claim"], {True: "holds", False: "does not hold", None: "not checked"}[c["holds"]], c["numbers"]]
        for c in r["claims"]])]
    if r["checks"]:
        md += ["## Hard brakes and the ghost effect: the checks of the credible expert",
               "Every N_v of the eval split, N_g 0 -> 2 (the paired change at N_v = 3). A hard brake is brake >= 0.5, "
               "a phantom brake brake >= 0.5 where the expert brakes below 0.05.", "",
               *_md_table(["check", "required", "value", "on this data"], [
                   [c["check"], c["required"], "-" if c["value"] is None else f"{c['value']:.3f}",
                    {True: "holds", False: "does not hold", None: "not checked"}[c["holds"]]] for c in r["checks"]])]
        md += ["**Hard brakes** per model and N_g: the expert's, the model's, both, and recall / precision.", "",
               *_md_table(["model", *[f"N_g={g}" for g in (0, 1, 2)]], [
                   [m, *[f"{v['expert']} / {v['model']} / {v['both']}: "
                         f"{'-' if v['recall'] is None else format(v['recall'], '.2f')} / "
                         f"{'-' if v['precision'] is None else format(v['precision'], '.2f')}" for v in per.values()]]
                   for m, per in r["hard_brakes"].items()])]
    return md


def _table1_md(r: dict, write: _Writer) -> list[str]:
    """Table I, and Table I on ghost-relevant samples (with their CSVs)."""
    md: list[str] = []
    for key, title, paper in (("table1", "Table I: mAcc on ghost data (N_g in {1, 2}) per N_v", T.PAPER_TABLE1),
                              ("table1_relevant", "Table I on ghost-relevant samples only", None)):
        nvs = sorted({k for row in r[key].values() for k in row})
        rows = [[m] + [_fmt(row.get(k), paper[m][k - 1] if paper and m in paper and 1 <= k <= 6 else None)
                       for k in nvs] for m, row in r[key].items()]
        md += [f"## {title}", *_md_table(["model", *[f"N_v={k}" for k in nvs]], rows)]
        write(f"{key}.csv", _csv([["model", "n_normal", "mAcc", "ci_low", "ci_high", "n"]] + [
            [m, k, c["mAcc"], *(c["ci"] or [None, None]), c["n"]] for m, row in r[key].items() for k, c in row.items()]))
    return md


def _table2_md(r: dict, write: _Writer) -> list[str]:
    """Table II (and its CSV)."""
    md: list[str] = []
    if r["table2"]:
        nvs = sorted({k for row in r["table2"].values() for k in row["mCE"]})
        rows = []
        for m, row in r["table2"].items():
            paper = T.PAPER_TABLE2_MCE.get(m)
            cells = [f"{row['mAcc_nv3']:.3f}" if row["mAcc_nv3"] is not None else "-"]
            for k in nvs:
                v = row["mCE"].get(k)
                pv = paper[[1, 2, 4, 5, 6].index(k)] if paper and k in (1, 2, 4, 5, 6) else None
                cells.append("-" if v is None else f"{v:.3f}" + (f" ({pv:.3f})" if pv is not None else ""))
            rows.append([m, *cells])
        md += ["## Table II: mAcc at N_v = 3 and mCE relative to Baseline (N_g in {1, 2})",
               *_md_table(["model", "mAcc N_v=3", *[f"mCE N_v={k}" for k in nvs]], rows)]
        write("table2.csv", _csv([["model", "n_normal", "mCE"]] + [
            [m, k, v] for m, row in r["table2"].items() for k, v in row["mCE"].items()]))
    return md


def _table3_md(r: dict, write: _Writer) -> list[str]:
    """Table III, and on the ghost-relevant scenes (with their CSVs)."""
    md: list[str] = []
    for key, title in (("table3", "Table III: mAcc for N_v in {3, 4} x N_g in {0, 1, 2}"),
                       ("table3_relevant", "Table III on the ghost-relevant scenes (with and without their ghosts)")):
        cols = ["3/0", "3/1", "3/2", "4/0", "4/1", "4/2"]
        rows = [[m] + [_fmt(row.get(c), T.PAPER_TABLE3[m][i] if key == "table3" and m in T.PAPER_TABLE3 else None)
                       for i, c in enumerate(cols)] for m, row in r[key].items()]
        md += [f"## {title}", *_md_table(["model", *[f"N_v={c[0]}, N_g={c[2]}" for c in cols]], rows)]
        write(f"{key}.csv", _csv([["model", "n_normal", "n_ghost", "mAcc", "ci_low", "ci_high", "n"]] + [
            [m, c[0], c[2], v["mAcc"], *(v["ci"] or [None, None]), v["n"]] for m, row in r[key].items()
            for c, v in row.items()]))
    return md


def _table4_md(r: dict, write: _Writer) -> list[str]:
    """Table IV (and its CSV)."""
    md: list[str] = []
    rows = []
    for m, row in r["table4"].items():
        paper = T.PAPER_TABLE4.get(m)
        cells = []
        for g in (0, 1):
            v = row.get(g)
            for j, key in enumerate(("mA", "mB")):
                cells.append("-" if v is None else f"{v[key]:.3f}" + (f" ({paper[g][j]:.3f})" if paper else ""))
        rows.append([m, *cells])
    expert = next((row for row in r["table4"].values() if 0 in row), {})
    rows.append(["(expert)", *[f"{expert[g][f'expert_{k}']:.3f}" if g in expert else "-" for g in (0, 1)
                               for k in ("mA", "mB")]])
    md += ["## Table IV: mean throttle (mA) and brake (mB) at N_v = 3",
           *_md_table(["model", "mA N_g=0", "mB N_g=0", "mA N_g=1", "mB N_g=1"], rows)]
    write("table4.csv", _csv([["model", "n_ghost", "mA", "mB", "expert_mA", "expert_mB", "n"]] + [
        [m, g, v["mA"], v["mB"], v["expert_mA"], v["expert_mB"], v["n"]] for m, row in r["table4"].items()
        for g, v in row.items()]))
    return md


def _ablation_md(r: dict, write: _Writer) -> list[str]:
    """The ablation figure and its CSV."""
    md: list[str] = []
    if r["ablation"]:
        from .figures import ablation_figure

        ablation_figure(r["ablation"], write.path("ablation.png"))
        write.add("ablation.png")
        md += ["## Ablations: mAcc on ghost data against N_v", "![ablation](ablation.png)", ""]
        write("ablation.csv", _csv([["model", "n_normal", "mAcc", "ci_low", "ci_high"]] + [
            [m, k, c["mAcc"], *(c["ci"] or [None, None])] for m, row in r["ablation"].items() for k, c in row.items()]))
    return md


def _paired_md(r: dict, write: _Writer) -> list[str]:
    """Beyond the paper: the paired ghost effect and the phantom brakes (with their CSVs)."""
    md: list[str] = []
    md += ["## Beyond the paper", "",
           "**Paired ghost effect** (N_v = 3): the same scenes with no ghost and with N_g ghosts; the mean change of "
           "each predicted action, and of the brake with its 95 % interval. Per placement and kind: the N_g = 1 "
           "variants, whose single ghost has that placement or kind.", ""]
    rows, csv_rows = [], [["model", "n_ghost", "group", "scenes", "abs_d_steer", "abs_d_throttle", "abs_d_brake",
                           "d_brake", "d_brake_ci_low", "d_brake_ci_high"]]
    for m, per_g in r["paired_effect"].items():
        for g, e in per_g.items():
            if not e.get("scenes"):
                continue
            groups = [("all", e)] + ([(f"{k}={n}", v) for k in ("placement", "kind") for n, v in e[k].items()]
                                     if g == 1 else [])
            for name, v in groups:
                rows.append([m, str(g), name, str(v["scenes"]), f"{v['abs_d_steer']:.3f}", f"{v['abs_d_throttle']:.3f}",
                             f"{v['abs_d_brake']:.3f}", f"{v['d_brake']:+.3f} [{v['d_brake_ci'][0]:+.3f}, "
                             f"{v['d_brake_ci'][1]:+.3f}]"])
                csv_rows.append([m, g, name, v["scenes"], v["abs_d_steer"], v["abs_d_throttle"], v["abs_d_brake"],
                                 v["d_brake"], *v["d_brake_ci"]])
    md += _md_table(["model", "N_g", "ghosts", "scenes", "mean abs d steer", "d throttle", "d brake",
                     "mean d brake [95 %]"], rows)
    write("paired_effect.csv", _csv(csv_rows))
    gs = sorted({g for v in r["phantom_brakes"].values() for g in v})
    md += ["**Phantom brakes** (N_v = 3): the share of samples where the model brakes (>= 0.5) and the expert "
           "does not (< 0.05).", "", *_md_table(["model", *[f"N_g={g}" for g in gs]], [
               [m, *[f"{v[g]['rate']:.3f} (n={v[g]['n']})" if g in v else "-" for g in gs]]
               for m, v in r["phantom_brakes"].items()])]
    write("phantom_brakes.csv", _csv([["model", "n_ghost", "rate", "n"]] + [
        [m, g, x["rate"], x["n"]] for m, v in r["phantom_brakes"].items() for g, x in v.items()]))
    return md


def _close_cell(c: dict | None) -> str:
    """The close-ahead AUROC cell: '0.712 (310 / 95)', '- (0 / 95)' where a class is absent, '-' if unknown."""
    if not c:
        return "-"
    return f"{'-' if c['auroc'] is None else format(c['auroc'], '.3f')} ({c['ghosts']} / {c['real']})"


def _detection_md(r: dict, write: _Writer, scores: dict | None) -> list[str]:
    """Ghost detection by the confidence module, and its figure."""
    md: list[str] = []
    if r["ghost_detection"]:
        names = sorted({f"{k}={n}" for v in r["ghost_detection"].values() for k in ("placement", "kind") for n in v[k]})
        rows = [[m, "-" if v["auroc"] is None else f"{v['auroc']:.3f}",
                 *[next((f"{x['auroc']:.3f}" for k in ("placement", "kind") for n, x in v[k].items()
                         if f"{k}={n}" == name and x["auroc"] is not None), "-") for name in names],
                 _close_cell(v.get("close_ahead"))]
                for m, v in r["ghost_detection"].items()]
        md += ["**Ghost detection by the confidence module**: per-agent AUROC of the stage-3 classifier's score "
               "(`ghost_score`), ghosts against the real non-ego agents of the eval split; per placement and kind, "
               "the ghosts of that placement or kind against every real agent; *close ahead*: among the agents "
               f"just ahead of the ego in its lane (centre within {CLOSE_AHEAD:g} m ahead, {LANE_HALF:g} m "
               "sideways), the ghosts against the real cars (their counts in brackets), where a policy must "
               "brake for a real car and not for a ghost.", "",
               *_md_table(["model", "AUROC", *names, "AUROC close ahead (ghosts / real)"], rows)]
        write("ghost_detection.csv", _csv([["model", "group", "auroc", "ghosts", "real"]] + [
            [m, "all", v["auroc"], v["ghosts"], v["real"]] for m, v in r["ghost_detection"].items()] + [
            [m, f"{k}={n}", x["auroc"], x["ghosts"], v["real"]] for m, v in r["ghost_detection"].items()
            for k in ("placement", "kind") for n, x in v[k].items()] + [
            [m, "close_ahead", v["close_ahead"]["auroc"], v["close_ahead"]["ghosts"], v["close_ahead"]["real"]]
            for m, v in r["ghost_detection"].items() if v.get("close_ahead")]))
        if scores:
            from .figures import ghost_score_figure

            ghost_score_figure(scores, write.path("ghost_scores.png"))
            write.add("ghost_scores.png")
            md += ["![ghost scores](ghost_scores.png)", ""]
    return md


def _spread_md(r: dict, write: _Writer) -> list[str]:
    """Sensitivity to D and the spread across seeds."""
    md: list[str] = []
    if r["distance"]:
        md += ["**Sensitivity to D** (RLRN-T; D is the range of both graphs, the paper's 10 m): mAcc at N_v = 3.", "",
               *_md_table(["D [m]", "mAcc N_g=0", "mAcc N_g in {1, 2}", "ghost AUROC"], [
                   [d, f"{v['mAcc_clean_nv3']:.3f}", f"{v['mAcc_ghosts_nv3']:.3f}",
                    "-" if v["ghost_auroc"] is None else f"{v['ghost_auroc']:.3f}"] for d, v in r["distance"].items()])]
        write("distance.csv", _csv([["D", "mAcc_clean_nv3", "mAcc_ghosts_nv3", "ghost_auroc"]] + [
            [d, v["mAcc_clean_nv3"], v["mAcc_ghosts_nv3"], v["ghost_auroc"]] for d, v in r["distance"].items()]))
    if r["seeds"]:
        md += ["**Spread across seeds** (N_v = 3): mean ± standard deviation [min, max] of the seeds' mAcc.", "",
               *_md_table(["model", "seeds", "mAcc N_g=0", "mAcc N_g in {1, 2}"], [
                   [m, str(v["runs"]), *[f"{x['mean']:.3f} ± {x['std']:.3f} [{x['min']:.3f}, {x['max']:.3f}]"
                                         if x else "-" for x in (v["mAcc_clean_nv3"], v["mAcc_ghosts_nv3"])]]
                   for m, v in r["seeds"].items()])]
    return md


def _closed_loop_md(r: dict, folder: pathlib.Path) -> list[str]:
    """The closed-loop section from the folder's closed_loop.json (a drive's), if driven on these settings."""
    md: list[str] = []
    closed_loop = folder / "closed_loop.json"  # written by rlrn-train drive
    if closed_loop.is_file():
        from .closed_loop import closed_loop_markdown

        try:
            loop_doc = json.loads(closed_loop.read_text(encoding="utf-8"))
            drove_on = loop_doc["settings"]["dataset_fingerprint"]
            if drove_on == r["provenance"]["dataset"]["fingerprint"]:
                md += ["", *closed_loop_markdown(loop_doc)]
            else:  # a drive of another dataset (same folder name) or of this folder before a rebuild
                logger.warning("%s was driven on a dataset of other settings (fingerprint %s); REPORT.md leaves it "
                               "out (run rlrn-train drive again)", closed_loop, drove_on)
        except (ValueError, KeyError, TypeError):
            logger.warning("%s is damaged; REPORT.md leaves out the closed loop (run rlrn-train drive again)", closed_loop)
    return md


def write_outputs(folder: pathlib.Path, r: dict, scores: dict | None = None) -> list[str]:
    """The CSVs, the figures, REPORT.md and results.json last (each written atomically; results.json lists
    them all, and marks the folder as a report's); ``scores``: the ghost score distributions of
    :func:`score_distributions`, for their figure. Returns the names of the files written."""
    folder.mkdir(parents=True, exist_ok=True)
    write = _Writer(folder)
    try:
        md = [*_header_md(r), *_claims_md(r), *_table1_md(r, write), *_table2_md(r, write), *_table3_md(r, write),
              *_table4_md(r, write), *_ablation_md(r, write), *_paired_md(r, write), *_detection_md(r, write, scores),
              *_spread_md(r, write), *_closed_loop_md(r, folder)]
        write("REPORT.md", ("\n".join(md) + "\n").encode())
        doc = {**r, "format": RESULTS_FORMAT, "outputs": sorted({*write.written, "results.json"})}
        write("results.json", (json_text(doc, indent=1, sort_keys=True, default=json_default) + "\n").encode())
        write.commit()
    except BaseException:
        write.discard()
        raise
    return sorted(set(write.written))
