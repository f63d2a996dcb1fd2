"""Reader: filters, shapes, padding, scene hold-out; other tools can read every column."""

import numpy as np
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


# -- nothing trains on corrupted data -----------------------------------------------------------


def _first_train_shard(root):
    import json

    m = json.loads((root / "manifest.json").read_text())
    return m, next(s for s in m["shards"] if s["split"] == "train")


def test_a_flipped_byte_is_refused_naming_the_shard(tiny_copy):
    _, shard = _first_train_shard(tiny_copy)
    path = tiny_copy / shard["path"]
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(DatasetError, match=rf"{path.name}: sha256 [0-9a-f]{{16}}\.\.\., the manifest says "
                                            rf"{shard['sha256'][:16]}\.\.\. \(altered\); run `rlrn-data validate"):
        open_dataset(tiny_copy).load("train")


def test_a_rewritten_shard_is_refused_and_no_verify_reads_it(tiny_copy):
    import pyarrow as pa
    import pyarrow.parquet as pq

    _, shard = _first_train_shard(tiny_copy)
    path = tiny_copy / shard["path"]
    t = pq.read_table(path)
    t = t.set_column(t.schema.get_field_index("steer"), t.schema.field("steer"),
                     pa.array(np.full(t.num_rows, 5.0, np.float32)))
    pq.write_table(t, path)  # a valid Parquet file, another size and hash
    with pytest.raises(DatasetError, match="bytes, the manifest says"):
        open_dataset(tiny_copy, verify=False).load("train")  # the size is checked always (it is free)
    import json
    m = json.loads((tiny_copy / "manifest.json").read_text())
    next(s for s in m["shards"] if s["path"] == shard["path"])["bytes"] = path.stat().st_size
    (tiny_copy / "manifest.json").write_text(json.dumps(m))  # the size edited to match: only the hash tells
    with pytest.raises(DatasetError, match=r"sha256 [0-9a-f]{16}\.\.\., the manifest says"):
        open_dataset(tiny_copy).load("train")
    s = open_dataset(tiny_copy, verify=False).load("train")  # the user's choice: validated elsewhere
    assert (s.arrays["action"][:, 0] == 5.0).any()


def test_the_content_id_follows_the_shards(tiny_dataset, tiny_copy):
    import json

    assert open_dataset(tiny_copy).content_id == open_dataset(tiny_dataset).content_id
    m, shard = _first_train_shard(tiny_copy)
    shard["sha256"] = "0" * 64
    (tiny_copy / "manifest.json").write_text(json.dumps(m))
    ds = open_dataset(tiny_copy)
    assert ds.fingerprint == open_dataset(tiny_dataset).fingerprint and ds.content_id != open_dataset(tiny_dataset).content_id


@pytest.mark.parametrize("edit, match", [
    (lambda m: [], r"the manifest must be a JSON object, got list"),
    (lambda m: {**m, "shards": None}, r"'shards' must be a list, got NoneType"),
    (lambda m: {**m, "shards": [{k: v for k, v in m["shards"][0].items() if k != "path"}]}, r"shards\[0\] has no 'path'"),
    (lambda m: {**m, "shards": [{**m["shards"][0], "rows": "16"}]}, r"shards\[0\].rows = '16' must be int"),
    (lambda m: {**m, "shards": [{**m["shards"][0], "path": "../../etc/passwd"}]}, r"leaves the dataset folder"),
    (lambda m: {**m, "shards": [{**m["shards"][0], "path": "/etc/passwd"}]}, r"leaves the dataset folder"),
])
def test_bad_manifests_are_one_line_errors(tiny_copy, edit, match):
    import json

    m = json.loads((tiny_copy / "manifest.json").read_text())
    (tiny_copy / "manifest.json").write_text(json.dumps(edit(m)))
    with pytest.raises(DatasetError, match=match):
        open_dataset(tiny_copy)


def test_a_manifest_that_is_not_utf8(tiny_copy):
    (tiny_copy / "manifest.json").write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(DatasetError, match="not a UTF-8 text file"):
        open_dataset(tiny_copy)


def test_damaged_pages_unchecked_are_one_error_not_a_decoder_traceback(tiny_copy):
    """16 flipped bytes at one of 24 places in the file, read with verify=False: each load either decodes
    (garbage only the sha256 catches) or raises a DatasetError naming the shard; the zstd decoder's
    OSError or Arrow's errors never escape. Some of the places must hit the decoder."""
    _, shard = _first_train_shard(tiny_copy)
    path = tiny_copy / shard["path"]
    clean = path.read_bytes()
    errors = 0
    for place in range(24):
        data = bytearray(clean)
        start = 4 + place * (len(clean) - 8) // 24
        for k in range(16):
            data[start + k] ^= 0x5A
        path.write_bytes(bytes(data))
        try:
            open_dataset(tiny_copy, verify=False).load("train")
        except DatasetError as e:
            assert path.name in str(e) and "rlrn-data validate" in str(e) and "\n" not in str(e)
            errors += 1
    assert errors >= 3


def test_a_shard_of_another_partition_is_one_error(tiny_copy):
    """The file of n_ghost=2 in the place of n_ghost=0 (sizes edited to match): the reader names the shard
    and its partition instead of failing in a reshape."""
    import json
    import shutil

    m = json.loads((tiny_copy / "manifest.json").read_text())
    by_part = {(s["split"], s["n_ghost"]): s for s in m["shards"] if s["n_normal"] == 3}
    src, dst = by_part[("train", 2)], by_part[("train", 0)]
    shutil.copy(tiny_copy / src["path"], tiny_copy / dst["path"])
    dst.update(bytes=src["bytes"], rows=src["rows"])
    (tiny_copy / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(DatasetError, match=rf"{dst['path'].split('/')[-1]}: rows of n_ghost = 2, the manifest says 0"):
        open_dataset(tiny_copy, verify=False).load("train", n_ghost=0)


def test_a_manifest_edit_that_moves_eval_rows_into_train_is_refused(tiny_copy, tiny_dataset):
    """Setting an eval shard's split to train in manifest.json once had fit train on eval rows, with the same
    content id. Now the manifest check refuses the edit (the path is not one of a train shard); a forgery
    that also moves and renames the file and fixes every count changes the content id, and the reader
    refuses the shard, whose rows disagree with the manifest."""
    import json

    m = json.loads((tiny_copy / "manifest.json").read_text())
    shard = next(s for s in m["shards"] if s["split"] == "eval" and s["n_normal"] == 3)
    shard["split"] = "train"
    (tiny_copy / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(DatasetError, match=r"is not a shard path of its entry \(data/train/n_normal3_n_ghost"):
        open_dataset(tiny_copy)
    old = tiny_copy / shard["path"]
    shard["path"] = f"data/train/n_normal3_n_ghost{shard['n_ghost']}/train-s000001-099.parquet"
    (tiny_copy / shard["path"]).parent.mkdir(parents=True, exist_ok=True)
    old.rename(tiny_copy / shard["path"])
    key = f"n_normal=3/n_ghost={shard['n_ghost']}"
    m["rows"]["eval"][key] -= shard["rows"]
    m["rows"]["train"][key] += shard["rows"]
    m["rows"]["eval"] = {k: v for k, v in m["rows"]["eval"].items() if v}
    (tiny_copy / "manifest.json").write_text(json.dumps(m))
    ds = open_dataset(tiny_copy)
    assert ds.content_id != open_dataset(tiny_dataset).content_id
    with pytest.raises(DatasetError, match=r"train-s000001-099.parquet: rows of split = 'eval', the manifest "
                                           r"says 'train'"):
        ds.load("train", n_normal=3)


def test_a_config_edited_without_its_fingerprint_is_refused(tiny_copy):
    import json

    m = json.loads((tiny_copy / "manifest.json").read_text())
    m["config"]["sampling"]["obs_range"] = 60.0
    (tiny_copy / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(DatasetError, match=r"manifest.json: its config does not give its fingerprint .* \(edited by "
                                           r"hand\?\)"):
        open_dataset(tiny_copy)


@pytest.fixture
def no_hang():
    """Fail (not hang) a test whose code would block on a FIFO or read /dev/zero forever."""
    import signal

    def stop(signum, frame):
        raise AssertionError("the reader blocked or read without end")

    old = signal.signal(signal.SIGALRM, stop)
    signal.alarm(20)
    yield
    signal.alarm(0)
    signal.signal(signal.SIGALRM, old)


@pytest.mark.parametrize("make, match", [
    (lambda p, root: p.symlink_to("/dev/zero"), "the shard is a link to /dev/zero, outside the dataset"),
    (lambda p, root: p.symlink_to(root.parent / "elsewhere.parquet"), "the shard is a link to .*, outside the dataset"),
    (lambda p, root: __import__("os").mkfifo(p), "not a regular file"),
])
def test_a_shard_that_is_no_file_of_the_dataset_is_refused_before_reading(tiny_copy, no_hang, make, match):
    from rlrn_data.validate import validate_dataset

    shard = sorted(tiny_copy.glob("data/train/*/*.parquet"))[0]
    (tiny_copy.parent / "elsewhere.parquet").write_bytes(shard.read_bytes())
    shard.unlink()
    make(shard, tiny_copy)
    with pytest.raises(DatasetError, match=f"{shard}: {match}"):
        open_dataset(tiny_copy).load("train")
    with pytest.raises(DatasetError, match=f"{shard}: {match}"):
        validate_dataset(tiny_copy)


def test_a_link_to_another_file_inside_the_dataset_is_read(tiny_copy):
    shard = sorted(tiny_copy.glob("data/train/*/*.parquet"))[0]
    keep = tiny_copy / "data" / "kept.bin"
    shard.rename(keep)
    shard.symlink_to(keep)
    assert len(open_dataset(tiny_copy).load("train")) > 0


def test_a_manifest_that_is_a_device_or_too_deep_is_one_line(tiny_copy, no_hang):
    manifest = tiny_copy / "manifest.json"
    text = manifest.read_text()
    manifest.write_text(text[:-1].rstrip().rstrip("}") + ', "x": ' + "[" * 100 + "]" * 100 + "}")
    with pytest.raises(DatasetError, match="manifest.json: JSON nested more than 64 deep; run `rlrn-data validate"):
        open_dataset(tiny_copy)
    manifest.unlink()
    manifest.symlink_to("/dev/zero")
    with pytest.raises(DatasetError, match="manifest.json: not a regular file"):
        open_dataset(tiny_copy)
