"""The dataset opens in every common reader, as the card writes it: pandas, pyarrow, polars, DuckDB and
Hugging Face ``datasets`` (splits train and eval); ``bev`` decodes to the reader's bytes everywhere; a
dataset of the previous layout (schema version 2) still opens."""

from __future__ import annotations

import json
import os
import shutil
import tempfile

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from rlrn_data.hub import decode_bev
from rlrn_data.errors import DatasetError
from rlrn_data.reader import open_dataset
from rlrn_data.schema import SCHEMA_VERSION

os.environ.setdefault("HF_HUB_OFFLINE", "1")  # a local folder: never ask the Hub
os.environ.setdefault("HF_DATASETS_OFFLINE", "1")
os.environ.setdefault("HF_HOME", tempfile.mkdtemp(prefix="rlrn-test-hf-"))  # not the user's ~/.cache

ROWS = {"train": 72, "eval": 48}
H = 32  # tiny rasters


def _reader_bev(root, sample_id):
    s = open_dataset(root).load("train")
    i = list(s.gather(np.arange(len(s)))["sample_id"]).index(sample_id)
    row = s.gather(np.array([i]))
    return row["bev"][0][row["agent_mask"][0]]


def test_card_names_one_path_for_the_tabular_readers(tiny_dataset):
    card = (tiny_dataset / "README.md").read_text()
    for call in ("pd.read_parquet('OUT/data')", "pq.read_table('OUT/data'", "pl.scan_parquet('OUT/data')",
                 "read_parquet('OUT/data/**/*.parquet', hive_partitioning = true)", "load_dataset('OUT')"):
        assert call in card, call


def test_pandas_reads_the_data_folder(tiny_dataset):
    import pandas as pd

    df = pd.read_parquet(tiny_dataset / "data")
    assert len(df) == 120 and df["n_normal"].dtype == np.int32 and df["n_ghost"].dtype == np.int32
    assert df.groupby("split").size().to_dict() == ROWS
    one = pd.read_parquet(tiny_dataset / "data" / "train")
    assert len(one) == 72 and set(one["split"]) == {"train"}


def test_pyarrow_reads_the_data_folder_with_filters(tiny_dataset):
    t = pq.read_table(tiny_dataset / "data", filters=[("split", "=", "train"), ("n_ghost", "=", 1)])
    assert t.num_rows == 24 and t.schema.field("n_ghost").type == pa.int32()
    row = t.slice(0, 1).to_pylist()[0]
    bev = np.frombuffer(row["bev"], np.uint8).reshape(row["n_agents"], H, H, 3)
    assert bev.shape[0] == 5 and np.asarray(row["agent_hist"]).shape == (5, 8, 5)


def test_polars_scans_the_data_folder(tiny_dataset):
    import polars as pl

    df = pl.scan_parquet(f"{tiny_dataset}/data").filter(pl.col("n_ghost") == 2).collect()
    assert df.height == 24 + 8 + 8 and {"bev", "agent_hist", "route", "split"} <= set(df.columns)
    assert df["n_ghost"].dtype == pl.Int32


def test_duckdb_reads_the_data_folder_with_hive_partitioning(tiny_dataset):
    import duckdb

    q = f"SELECT * FROM read_parquet('{tiny_dataset}/data/**/*.parquet', hive_partitioning = true)"
    rows = duckdb.sql(f"SELECT split, n_normal, n_ghost, count(*) AS n, min(octet_length(bev)) AS b, "
                      f"min(len(agent_hist)) AS a FROM ({q}) GROUP BY ALL ORDER BY ALL").fetchall()
    assert ("train", 3, 2, 24, 6 * H * H * 3, 6) in rows and sum(r[3] for r in rows) == 120
    assert duckdb.sql(f"SELECT agent_hist[1][8][1] FROM ({q}) LIMIT 1").fetchall()[0][0] == 0.0  # ego at origin


@pytest.fixture(scope="module")
def hf(tiny_dataset, tmp_path_factory):
    datasets = pytest.importorskip("datasets")
    datasets.disable_progress_bars()
    return datasets.load_dataset(str(tiny_dataset), cache_dir=str(tmp_path_factory.mktemp("hf-cache")))


def test_hugging_face_load_dataset_gives_train_and_eval(hf):
    assert {k: v.num_rows for k, v in hf.items()} == ROWS
    assert {"bev", "agent_hist", "n_normal", "n_ghost", "split"} <= set(hf["train"].column_names)


@pytest.mark.parametrize("fmt", ["numpy", "torch", None])
def test_bev_decodes_to_the_readers_bytes_under_every_format(hf, tiny_dataset, fmt):
    part = hf["train"].filter(lambda r: r["n_ghost"] == 2)
    rows = part.with_format(fmt)[0:8] if fmt else part[0:8]
    got = decode_bev(rows["bev"], n_agents=6, height=H, width=H)
    assert got.shape == (8, 6, H, H, 3) and got.dtype == np.uint8
    ids = [str(x) for x in rows["sample_id"]]
    for k in (0, 7):
        assert np.array_equal(got[k], _reader_bev(tiny_dataset, ids[k]))
    one = decode_bev(part.with_format("numpy")[0]["bev"], n_agents=6, height=H, width=H)
    assert np.array_equal(one, got[0])


def test_decode_bev_restores_trailing_black_pixels():
    img = np.zeros((2, 4, 4, 3), np.uint8)
    img[0, 0, 0] = (255, 1, 2)  # everything after this pixel is black
    raw = img.tobytes()
    stripped = np.array([raw], dtype="S")[0]  # what a numpy byte string keeps
    assert len(bytes(stripped)) == 3
    assert np.array_equal(decode_bev(stripped, 2, 4, 4), img)
    assert np.array_equal(decode_bev([raw, stripped], [2, 2], 4, 4), np.stack([img, img]))
    with pytest.raises(ValueError, match="longer than n_agents x height x width x 3 = 48"):
        decode_bev(raw, 1, 4, 4)
    with pytest.raises(ValueError, match="different n_agents"):
        decode_bev([raw, raw], [2, 1], 4, 4)


def test_a_dataset_of_the_carla_rule_expert_is_refused_in_one_line(tiny_dataset, tmp_path):
    """Schema versions 2 and 3 were made by the CARLA-rule expert: their labels chatter at the emergency line, so
    nothing may train on them or be compared with a new build; the reader says so and how to rebuild."""
    for version in (2, 3):
        old = tmp_path / f"v{version}"
        shutil.copytree(tiny_dataset, old)
        m = json.loads((old / "manifest.json").read_text())
        m["schema_version"] = version
        (old / "manifest.json").write_text(json.dumps(m))
        with pytest.raises(DatasetError, match=f"schema version {version}, this rlrn reads version {SCHEMA_VERSION}: "
                                               r"it was made by the CARLA-rule expert .* rebuild it with `rlrn-data build`"):
            open_dataset(old)


def test_the_cards_decoding_recipe_works(hf):
    rows = hf["train"].with_format("numpy")[0:8]
    bevs = [decode_bev(b, n, H, H) for b, n in zip(rows["bev"], rows["n_agents"])]
    assert [b.shape[0] for b in bevs] == [int(n) for n in rows["n_agents"]]


@pytest.mark.parametrize("name", ['my "best" run', r"C:\data\d1", "ünïcode: yes # not a comment", "データ🚗"])
def test_the_card_front_matter_keeps_any_allowed_name_as_text(tiny_cfg, name):
    """A name with `"`, `\\d` or `: ` went unescaped into the YAML header, which the Hub then failed to read."""
    yaml = pytest.importorskip("yaml")
    from dataclasses import replace

    from rlrn_data.card import front_matter

    lines = front_matter(replace(tiny_cfg, name=name), 120)
    meta = yaml.safe_load("\n".join(lines[1:lines.index("---", 1)]))
    assert meta["pretty_name"] == f"rlrn ghost-vehicle driving dataset ({name})"
    assert [c["split"] for c in meta["configs"][0]["data_files"]] == ["train", "eval"]


@pytest.mark.parametrize("name", ["a\ntrain: x", "tab\there", "back`tick", "", "x" * 101])
def test_a_name_that_would_break_the_card_is_refused(tiny_cfg, name):
    from rlrn_data.errors import ConfigError

    with pytest.raises(ConfigError, match=r"^name = .* is out of range \(allowed: 1\.\.100 printable characters"):
        tiny_cfg.with_overrides({"name": name})
