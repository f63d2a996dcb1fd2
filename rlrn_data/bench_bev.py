"""``python -m rlrn_data.bench_bev DATASET``: how the ``bev`` column should be stored (issue 16, §7).

Today ``bev`` is one ``binary`` cell per row: the row's N agent images, uint8 (N, H, W, 3), C order.
Hugging Face ``datasets`` turns a binary column into numpy's ``|S`` dtype under ``with_format('numpy')``,
which drops trailing zero bytes (a BEV ends in black pixels), so ``rlrn_data.hub.decode_bev`` is needed.
This measures the two alternatives the issue names, on the shards of one partition of DATASET, each
written with the writer's Parquet options (zstd level 3):

* ``binary``    — today's column;
* ``list_uint8`` — ``list<uint8>`` of N·H·W·3 values (any reader, numpy format included, gets it whole);
* ``png``       — ``list<struct<bytes: binary, path: string>>``, one PNG (RGB) per agent image: the layout of
  ``datasets.Sequence(datasets.Image())``, which the Hub's viewer draws.

For each: the column's bytes on disk per sample; decoding the column of a read table into the reader's
uint8 array (samples/s, best of ``--repeats``); and whether ``datasets``'s numpy format gives the exact
bytes back. Training speed: ``reader.load`` decodes a split once into memory and every epoch gathers
from there, so a format changes the load (the decode figure), not the steps. A benchmark: it asserts
nothing; compare the ratios of one run.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from .reader import binary_block, open_dataset
from .writer import PARQUET_OPTIONS


def _images(table: pa.Table, n: int, h: int, w: int) -> np.ndarray:
    """uint8 (B, N, H, W, 3) of a table's binary ``bev`` column (the reader's decoding)."""
    return binary_block(table.column("bev").combine_chunks(), n * h * w * 3).reshape(-1, n, h, w, 3)


def encode(images: np.ndarray, fmt: str) -> pa.Array:
    """The ``bev`` column of ``images`` (B, N, H, W, 3) in ``fmt``."""
    b = len(images)
    if fmt == "binary":
        return pa.array([images[i].tobytes() for i in range(b)], pa.binary())
    if fmt == "list_uint8":
        flat = pa.array(images.reshape(-1), pa.uint8())
        return pa.ListArray.from_arrays(pa.array(np.arange(b + 1) * images[0].size, pa.int32()), flat)
    import cv2

    cells = [[{"bytes": cv2.imencode(".png", img[..., ::-1])[1].tobytes(), "path": None} for img in row]
             for row in images]  # cv2 writes BGR: reversed, the PNG holds the channels in their order
    return pa.array(cells, pa.list_(pa.struct([("bytes", pa.binary()), ("path", pa.string())])))


def decode(column: pa.ChunkedArray, fmt: str, shape: tuple[int, int, int]) -> np.ndarray:
    """uint8 (B, N, H, W, 3) from a ``bev`` column of ``fmt``."""
    n, h, w = shape
    arr = column.combine_chunks()
    if fmt == "binary":
        return binary_block(arr, n * h * w * 3).reshape(-1, n, h, w, 3)
    if fmt == "list_uint8":
        return arr.values.to_numpy().reshape(-1, n, h, w, 3)
    import cv2

    pngs = arr.values.field("bytes").to_pylist()
    out = np.stack([cv2.imdecode(np.frombuffer(p, np.uint8), cv2.IMREAD_COLOR)[..., ::-1] for p in pngs])
    return out.reshape(-1, n, h, w, 3)


def _hf_numpy_intact(path: Path, fmt: str, images: np.ndarray) -> bool | None:
    """Does ``datasets`` (numpy format) give back the exact images? None without ``datasets``."""
    try:
        import datasets
    except ImportError:
        return None
    datasets.disable_progress_bars()
    with tempfile.TemporaryDirectory() as cache:
        ds = datasets.Dataset.from_parquet(str(path), cache_dir=cache)
        if fmt == "png":
            ds = ds.cast_column("bev", datasets.Sequence(datasets.Image()))
        got = ds.with_format("numpy")[0:8]["bev"]
        if fmt == "binary":  # numpy's |S strings, trailing zeros dropped
            try:
                got = np.stack([np.frombuffer(bytes(x), np.uint8) for x in got]).reshape(images[:8].shape)
            except ValueError:
                return False
        elif fmt == "png":
            got = np.stack([np.stack(list(row)) for row in got])
        return bool(np.array_equal(np.asarray(got).reshape(images[:8].shape), images[:8]))


def measure(root: str, split: str = "train", repeats: int = 3, limit: int = 2000) -> dict:
    ds = open_dataset(root)
    k, g = max(ds.partitions(split), key=lambda p: (p[0] + p[1], p))
    table = ds.columns(split, ["bev"], k, g).slice(0, limit)
    n, h, w = 1 + k + g, ds.config.raster.size, ds.config.raster.size
    images = _images(table, n, h, w)
    out: dict = {"dataset": str(root), "partition": f"n_normal={k}/n_ghost={g}", "samples": len(images),
                 "image": [n, h, w, 3], "formats": {}}
    with tempfile.TemporaryDirectory() as tmp:
        for fmt in ("binary", "list_uint8", "png"):
            t0 = time.perf_counter()
            col = encode(images, fmt)
            encode_s = time.perf_counter() - t0
            path = Path(tmp) / f"{fmt}.parquet"
            pq.write_table(pa.table({"bev": col}), path, row_group_size=len(images),
                           compression=PARQUET_OPTIONS["compression"],
                           compression_level=PARQUET_OPTIONS["compression_level"])
            best = float("inf")
            for _ in range(repeats):
                t0 = time.perf_counter()
                got = decode(pq.read_table(path).column("bev"), fmt, (n, h, w))
                best = min(best, time.perf_counter() - t0)
            assert np.array_equal(got, images), fmt  # a format that loses pixels is not a candidate
            out["formats"][fmt] = {"bytes_per_sample": path.stat().st_size / len(images),
                                   "read_decode_samples_per_s": len(images) / best,
                                   "encode_samples_per_s": len(images) / encode_s,
                                   "hf_numpy_intact": _hf_numpy_intact(path, fmt, images)}
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m rlrn_data.bench_bev", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("dataset", help="a built dataset folder (e.g. data/default)")
    p.add_argument("--split", default="train")
    p.add_argument("--samples", type=int, default=2000, help="rows of the largest partition (default: 2000)")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--out", default=None, help="also write the figures as JSON here")
    args = p.parse_args(argv)
    from .errors import RlrnDataError

    try:
        r = measure(args.dataset, args.split, args.repeats, args.samples)
    except RlrnDataError as e:
        print(f"bench_bev: error: {e}", file=sys.stderr)
        return 3
    base = r["formats"]["binary"]
    print(f"{r['samples']} samples of {r['partition']}, images {r['image']}")
    print(f"{'format':<11} {'bytes/sample':>12} {'vs binary':>9} {'read+decode/s':>14} {'vs binary':>9} "
          f"{'encode/s':>9} {'HF numpy intact':>16}")
    for fmt, f in r["formats"].items():
        print(f"{fmt:<11} {f['bytes_per_sample']:>12.0f} {f['bytes_per_sample'] / base['bytes_per_sample']:>9.2f} "
              f"{f['read_decode_samples_per_s']:>14.0f} "
              f"{f['read_decode_samples_per_s'] / base['read_decode_samples_per_s']:>9.2f} "
              f"{f['encode_samples_per_s']:>9.0f} {str(f['hf_numpy_intact']):>16}")
    if args.out:
        Path(args.out).write_text(json.dumps(r, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
