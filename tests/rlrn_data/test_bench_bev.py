"""rlrn_data/bench_bev.py: the three layouts of the bev column measured there all give the reader's images back."""

from __future__ import annotations

import numpy as np
import pytest

from rlrn_data import bench_bev, reader


@pytest.mark.parametrize("fmt", ["binary", "list_uint8", "png"])
def test_each_layout_round_trips_the_images(tiny_dataset, fmt):
    ds = reader.open_dataset(tiny_dataset)
    table = ds.columns("train", ["bev"], 3, 2)
    size = ds.config.raster.size
    images = bench_bev._images(table, 6, size, size)
    assert images.shape == (len(table), 6, size, size, 3) and images.any()
    import pyarrow as pa

    col = pa.chunked_array([bench_bev.encode(images, fmt)])
    assert np.array_equal(bench_bev.decode(col, fmt, (6, size, size)), images)


def test_the_benchmark_reports_every_format(tiny_dataset, tmp_path, capsys):
    pytest.importorskip("datasets")
    assert bench_bev.main([str(tiny_dataset), "--repeats", "1", "--out", str(tmp_path / "r.json")]) == 0
    r = __import__("json").loads((tmp_path / "r.json").read_text())
    assert {f: v["hf_numpy_intact"] for f, v in r["formats"].items()} == {
        "binary": False, "list_uint8": True, "png": True}  # numpy's |S drops a BEV's trailing black bytes
    assert "list_uint8" in capsys.readouterr().out


def test_a_missing_dataset_is_one_line(tmp_path, capsys):
    assert bench_bev.main([str(tmp_path / "none")]) == 3
    assert capsys.readouterr().err.startswith("bench_bev: error: dataset ")
