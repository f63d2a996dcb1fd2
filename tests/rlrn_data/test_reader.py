"""Reader: filters, shapes, padding, scene hold-out; other tools can read every column."""

import duckdb
import numpy as np
import polars as pl
import pyarrow.dataset as pads
import pytest
import torch

from rlrn_data.errors import DatasetError
from rlrn_data.reader import open_dataset, scene_bucket


def test_counts_and_filters(tiny_dataset, tiny_cfg):
    ds = open_dataset(tiny_dataset)
    assert ds.count("train") == 72 and ds.count("train", n_ghost=1) == 24
    assert ds.count("eval", n_normal=[1, 3], n_ghost=0) == 16
    assert ds.fingerprint == tiny_cfg.fingerprint()


def test_batches_have_the_contract_shapes(tiny_dataset):
    s = open_dataset(tiny_dataset).load("train")
    b = next(s.batches(batch_size=10, shuffle=True, seed=0))
    N, H = 6, 32  # 1 + 3 + 2 agents at most; tiny rasters are 32 px
    assert b["agent_hist"].shape == (10, N, 8, 5) and b["agent_hist"].dtype == torch.float32
    assert b["agent_mask"].shape == (10, N) and b["agent_mask"].dtype == torch.bool
    assert b["bev"].shape == (10, N, H, H, 3) and b["bev"].dtype == torch.uint8
    assert b["route"].shape == (10, 8, 2) and b["action"].shape == (10, 3)
    assert b["route_command"].dtype == torch.int64 and len(b["sample_id"]) == 10
    rows = b["agent_mask"].sum(1)
    assert torch.equal(rows, 1 + b["n_normal"] + b["n_ghost"])
    assert torch.equal(b["agent_is_ghost"].sum(1), b["n_ghost"])
    pad = ~b["agent_mask"]
    assert b["bev"][pad].sum() == 0 and b["agent_hist"][pad].abs().sum() == 0


def test_batch_order_depends_on_seed_only(tiny_dataset):
    s = open_dataset(tiny_dataset).load("train")
    a = [x for b in s.batches(16, seed=3) for x in b["sample_id"]]
    b = [x for b in s.batches(16, seed=3) for x in b["sample_id"]]
    c = [x for b in s.batches(16, seed=4) for x in b["sample_id"]]
    assert a == b != c and sorted(a) == sorted(c) and len(a) == 72
    assert sum(len(b["sample_id"]) for b in s.batches(16, drop_last=True)) == 64


def test_scene_holdout_is_by_scene(tiny_dataset):
    ds = open_dataset(tiny_dataset)
    tr = ds.load("train", scenes=(0.0, 0.7))
    va = ds.load("train", scenes=(0.7, 1.0))
    assert len(tr) + len(va) == 72
    assert set(tr.arrays["scene_id"]).isdisjoint(va.arrays["scene_id"])
    assert scene_bucket(["a"])[0] == scene_bucket(["a"])[0] and 0 <= scene_bucket(["b"])[0] < 1


def test_empty_selection_is_an_error(tiny_dataset):
    with pytest.raises(DatasetError, match=r"no rows for split=train n_normal=5 n_ghost=None \(has: "):
        open_dataset(tiny_dataset).load("train", n_normal=5)


def test_missing_dataset_is_an_error(tmp_path):
    with pytest.raises(DatasetError, match="does not exist"):
        open_dataset(tmp_path / "nope")
    with pytest.raises(DatasetError, match="manifest.json is missing"):
        open_dataset(tmp_path)


def test_pyarrow_reads_every_column_with_hive_partitions(tiny_dataset):
    d = pads.dataset(tiny_dataset, format="parquet", partitioning="hive",
                      ignore_prefixes=[".", "_", "manifest.json", "README.md"])
    t = d.to_table(filter=(pads.field("split") == "train") & (pads.field("n_ghost") == 2))
    assert t.num_rows == 24
    row = t.slice(0, 1).to_pylist()[0]
    bev = np.frombuffer(row["bev"], np.uint8).reshape(row["n_agents"], 32, 32, 3)
    assert bev.shape[0] == 6 and np.asarray(row["agent_hist"]).shape == (6, 8, 5)


def test_duckdb_reads_every_column(tiny_dataset):
    con = duckdb.connect()
    q = f"SELECT * FROM read_parquet('{tiny_dataset}/**/*.parquet', hive_partitioning = true)"
    rel = con.sql(q)
    assert "agent_hist" in rel.columns and "bev" in rel.columns
    rows = con.sql(f"SELECT split, n_normal, n_ghost, count(*) AS n, min(octet_length(bev)) AS b, "
                   f"min(len(agent_hist)) AS a FROM ({q}) GROUP BY ALL ORDER BY ALL").fetchall()
    assert ("train", 3, 2, 24, 6 * 32 * 32 * 3, 6) in rows
    assert sum(r[3] for r in rows) == 120
    assert con.sql(f"SELECT agent_hist[1][8][1] FROM ({q}) LIMIT 1").fetchall()[0][0] == 0.0  # ego at origin


def test_polars_reads_every_column(tiny_dataset):
    df = pl.scan_parquet(f"{tiny_dataset}/**/*.parquet", hive_partitioning=True).filter(
        pl.col("n_ghost") == 1).collect()
    assert df.height == 24 + 8 + 8 and {"bev", "agent_hist", "route", "split"} <= set(df.columns)
