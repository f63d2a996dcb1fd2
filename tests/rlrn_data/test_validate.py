"""validate: a good dataset passes; truncated, altered, missing or extra shards are named."""

import json
import shutil

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from rlrn_data.errors import DatasetError
from rlrn_data.schema import SCHEMA_VERSION
from rlrn_data.validate import validate_dataset
from rlrn_common.files import sha256_file


def _first_shard(root, pattern="data/train/*/*.parquet"):
    return sorted(root.glob(pattern))[0]


def test_valid(tiny_dataset):
    r = validate_dataset(tiny_dataset)
    assert r["rows"] == 120 and r["shards"] == len(json.loads((tiny_dataset / "manifest.json").read_text())["shards"])


def test_truncated_shard(tiny_copy):
    p = _first_shard(tiny_copy)
    p.write_bytes(p.read_bytes()[:-50])
    with pytest.raises(DatasetError, match=f"{p}: shard is \\d+ bytes, the manifest says \\d+ \\(truncated or altered\\)"):
        validate_dataset(tiny_copy)


def test_altered_shard(tiny_copy):
    p = _first_shard(tiny_copy)
    data = bytearray(p.read_bytes())
    data[len(data) // 2] ^= 0xFF
    p.write_bytes(bytes(data))
    with pytest.raises(DatasetError, match=f"{p}: sha256 does not match the manifest"):
        validate_dataset(tiny_copy)


def test_missing_shard(tiny_copy):
    p = _first_shard(tiny_copy)
    p.unlink()
    with pytest.raises(DatasetError, match=f"{p}: shard listed in the manifest is missing"):
        validate_dataset(tiny_copy)


def test_extra_shard(tiny_copy):
    p = _first_shard(tiny_copy)
    extra = p.with_name("stray.parquet")
    shutil.copy(p, extra)
    with pytest.raises(DatasetError, match=f"{extra}: extra shard not in the manifest"):
        validate_dataset(tiny_copy)


def _rewrite(root, fn, pattern="data/train/*/*.parquet"):
    """Change a shard's table with fn and fix its manifest entry, so only the value check can fail."""
    p = _first_shard(root, pattern)
    t = fn(pq.read_table(p))
    pq.write_table(t, p, compression="zstd")
    m = json.loads((root / "manifest.json").read_text())
    rel = p.relative_to(root).as_posix()
    for s in m["shards"]:
        if s["path"] == rel:
            s["bytes"], s["sha256"] = p.stat().st_size, sha256_file(p)
    (root / "manifest.json").write_text(json.dumps(m))
    return p


def _set(t, name, values):
    i = t.schema.get_field_index(name)
    return t.set_column(i, t.schema.field(i), pa.array(values, type=t.schema.field(i).type))


def test_out_of_range_label(tiny_copy):
    p = _rewrite(tiny_copy, lambda t: _set(t, "throttle", [1.5] + t.column("throttle").to_pylist()[1:]))
    with pytest.raises(DatasetError, match=f"{p}: row 0 .*column throttle = 1.5 is out of range \\[0, 1\\]"):
        validate_dataset(tiny_copy)


def test_nan(tiny_copy):
    p = _rewrite(tiny_copy, lambda t: _set(t, "ego_speed", [float("nan")] + t.column("ego_speed").to_pylist()[1:]))
    with pytest.raises(DatasetError, match=f"{p}: row 0 .*column ego_speed holds NaN or inf"):
        validate_dataset(tiny_copy)


def test_ghost_count_mismatch(tiny_copy):
    def flip(t):
        rows = t.column("agent_is_ghost").to_pylist()
        rows[0] = [False] * len(rows[0])
        return _set(t, "agent_is_ghost", rows)

    p = _rewrite(tiny_copy, flip, "data/train/n_normal3_n_ghost1/*.parquet")
    with pytest.raises(DatasetError, match=f"{p}: row 0 .*agent_is_ghost marks 0 ghosts, n_ghost = 1"):
        validate_dataset(tiny_copy)


def test_schema_version_mismatch(tiny_copy):
    m = json.loads((tiny_copy / "manifest.json").read_text())
    m["schema_version"] = 0
    (tiny_copy / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(DatasetError, match=f"schema version 0, this rlrn reads version {SCHEMA_VERSION}: regenerate it"):
        validate_dataset(tiny_copy)


@pytest.mark.parametrize("column, value, match", [
    ("hazard_cause", 7, r"column hazard_cause = 7 is out of range \[0, 4\]"),
    ("expert_state_count", 9, r"column expert_state_count = 9 is out of range \[0, 3\]"),
])
def test_the_expert_columns_out_of_range(tiny_copy, column, value, match):
    p = _rewrite(tiny_copy, lambda t: _set(t, column, [value] + t.column(column).to_pylist()[1:]))
    with pytest.raises(DatasetError, match=f"{p}: row 0 .*{match}"):
        validate_dataset(tiny_copy)


def test_a_margin_or_cause_without_a_hazard_is_refused(tiny_copy):
    def lose_gap(t):
        gaps = t.column("hazard_gap").to_pylist()
        k = next(i for i, g in enumerate(gaps) if g == g)  # a row with a hazard
        modes = t.column("expert_mode").to_pylist()
        gaps[k], modes[k] = float("nan"), 0
        return _set(_set(_set(t, "hazard_gap", gaps), "expert_mode", modes), "mode_if_ghosts_real", modes)

    _rewrite(tiny_copy, lose_gap)
    with pytest.raises(DatasetError, match=r"emergency_margin = .*, hazard_cause = .* do not fit hazard_gap = nan"):
        validate_dataset(tiny_copy)
