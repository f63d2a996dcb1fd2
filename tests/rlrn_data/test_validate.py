"""validate: a good dataset passes; truncated, altered, missing or extra shards are named."""

import json
import re
import shutil

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from rlrn_data.errors import DatasetError
from rlrn_data.schema import SCHEMA_VERSION
from rlrn_data.validate import validate_dataset


def _first_shard(root, pattern="data/train/*/*.parquet"):
    return sorted(root.glob(pattern))[0]


def test_valid(tiny_dataset):
    r = validate_dataset(tiny_dataset)
    assert r["rows"] == 120 and r["shards"] == len(json.loads((tiny_dataset / "manifest.json").read_text())["shards"])


def test_validate_decodes_shards_without_the_dataset_scanner(tiny_dataset, monkeypatch):
    """``pq.read_table`` on in-memory bytes runs pyarrow's dataset scanner, whose pool thread could drop the
    last reference to the bytes after it returned: ``rlrn-data validate`` then aborted at exit (SIGABRT,
    about 1 run in 20, core dump in arrow::py::PyBuffer::~PyBuffer). Shards are decoded by ParquetFile."""
    def scanner(source, *a, **k):
        if isinstance(source, pa.BufferReader):
            raise AssertionError("pq.read_table on in-memory bytes: the dataset scanner (aborts at exit)")
        return real(source, *a, **k)

    real = pq.read_table
    monkeypatch.setattr(pq, "read_table", scanner)
    assert validate_dataset(tiny_dataset)["rows"] > 0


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


def test_out_of_range_label(edit_shard, tiny_copy):
    p = edit_shard(tiny_copy, lambda t: edit_shard.set(t, "throttle", [1.5] + t.column("throttle").to_pylist()[1:]))
    with pytest.raises(DatasetError, match=f"{p}: row 0 .*column throttle = 1.5 is out of range \\[0, 1\\]"):
        validate_dataset(tiny_copy)


def test_nan(edit_shard, tiny_copy):
    p = edit_shard(tiny_copy, lambda t: edit_shard.set(t, "ego_speed", [float("nan")] + t.column("ego_speed").to_pylist()[1:]))
    with pytest.raises(DatasetError, match=f"{p}: row 0 .*column ego_speed holds NaN or inf"):
        validate_dataset(tiny_copy)


def test_ghost_count_mismatch(edit_shard, tiny_copy):
    def flip(t):
        rows = t.column("agent_is_ghost").to_pylist()
        rows[0] = [False] * len(rows[0])
        return edit_shard.set(t, "agent_is_ghost", rows)

    p = edit_shard(tiny_copy, flip, "data/train/n_normal3_n_ghost1/*.parquet")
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
    ("route_command", 3, r"column route_command = 3 is out of range \[0, 2\]"),
    ("route_command", -1, r"column route_command = -1 is out of range \[0, 2\]"),
    ("expert_state_count", 9, r"column expert_state_count = 9 is out of range \[0, 3\]"),
])
def test_the_expert_columns_out_of_range(edit_shard, tiny_copy, column, value, match):
    p = edit_shard(tiny_copy, lambda t: edit_shard.set(t, column, [value] + t.column(column).to_pylist()[1:]))
    with pytest.raises(DatasetError, match=f"{p}: row 0 .*{match}"):
        validate_dataset(tiny_copy)


def test_a_margin_or_cause_without_a_hazard_is_refused(edit_shard, tiny_copy):
    def lose_gap(t):
        gaps = t.column("hazard_gap").to_pylist()
        k = next(i for i, g in enumerate(gaps) if g == g)  # a row with a hazard
        modes = t.column("expert_mode").to_pylist()
        gaps[k], modes[k] = float("nan"), 0
        S = edit_shard.set
        return S(S(S(t, "hazard_gap", gaps), "expert_mode", modes), "mode_if_ghosts_real", modes)

    edit_shard(tiny_copy, lose_gap)
    with pytest.raises(DatasetError, match=r"emergency_margin = .*, hazard_cause = .* do not fit hazard_gap = nan"):
        validate_dataset(tiny_copy)


@pytest.mark.parametrize("column", ["hazard_agent", "hazard_gap", "sample_id"])
def test_a_null_is_refused(edit_shard, tiny_copy, column):
    def null(t):  # a required column cannot hold one: the field must be loosened (as pandas writes them)
        i = t.schema.get_field_index(column)
        f = t.schema.field(i).with_nullable(True)
        return t.set_column(i, f, pa.array([None] + t.column(column).to_pylist()[1:], f.type))

    p = edit_shard(tiny_copy, null)
    with pytest.raises(DatasetError, match=f"{p}: column '{column}' is nullable, expected not null"):
        validate_dataset(tiny_copy)


def test_a_null_inside_a_list_is_refused(edit_shard, tiny_copy):
    def hole(t):
        hist = t.column("agent_hist").to_pylist()
        hist[2][0][0][1] = None
        return edit_shard.set(t, "agent_hist", hist)

    p = edit_shard(tiny_copy, hole)
    with pytest.raises(DatasetError, match=f"{p}: row 2 .*column agent_hist holds a null"):
        validate_dataset(tiny_copy)


def test_duplicate_sample_ids_are_refused(edit_shard, tiny_copy):
    ids = []

    def dup(t):
        ids[:] = t.column("sample_id").to_pylist()
        return edit_shard.set(t, "sample_id", [ids[0], ids[0]] + ids[2:])

    p = edit_shard(tiny_copy, dup)
    with pytest.raises(DatasetError, match=f"{p}: row 1 .*sample_id '{ids[0]}' is also in this shard"):
        validate_dataset(tiny_copy)


def test_a_sample_id_of_another_shard_is_refused(edit_shard, tiny_copy):
    second = sorted(tiny_copy.glob("data/train/*/*.parquet"))[1]
    other = pq.read_table(second).column("sample_id")[0].as_py()
    p = edit_shard(tiny_copy, lambda t: edit_shard.set(t, "sample_id", [other] + t.column("sample_id").to_pylist()[1:]))
    with pytest.raises(DatasetError, match=f"{second}: row 0 .*sample_id '{other}' is also in {p} "):
        validate_dataset(tiny_copy)


def test_nullable_fields_are_refused_by_validate_and_the_reader(edit_shard, tiny_copy):
    from rlrn_data.inspect import dataset_info

    def loosen(t):
        return t.cast(pa.schema([f.with_nullable(True) for f in t.schema], metadata=t.schema.metadata))

    p = edit_shard(tiny_copy, loosen)
    with pytest.raises(DatasetError, match=f"{p}: column 'sample_id' is nullable, expected not null"):
        validate_dataset(tiny_copy)
    with pytest.raises(DatasetError, match="is nullable, expected not null"):  # info crashed on these
        dataset_info(tiny_copy)


def test_a_short_bev_names_its_shard(edit_shard, tiny_copy):
    p = edit_shard(tiny_copy, lambda t: edit_shard.set(t, "bev", [b"x"] + t.column("bev").to_pylist()[1:]))
    with pytest.raises(DatasetError, match=f"{p}: bev of row 0 has 1 bytes, expected"):
        validate_dataset(tiny_copy)


def _first(value):
    def edit(col):
        return [value] + col[1:]
    return edit


@pytest.mark.parametrize("column, edit, message", [
    ("agent_ghost_kind", lambda col: [["", "bogus"] + c[2:] for c in col[:1]] + col[1:], "holds 'bogus' (allowed:"),
    ("agent_ghost_placement", lambda col: [["x"] + c[1:] for c in col[:1]] + col[1:], "holds 'x' (allowed:"),
    ("seed", _first(2), "column seed = 2, the shard is of job train-s000001 (seed 1)"),
    ("sim_time", _first(-5.0), "column sim_time is negative"),
    ("scene_id", _first("eval-s1001-t1-ego.0"), "is not a scene of this shard's split and seed (train-s1-...)"),
])
def test_rows_that_contradict_their_shard_or_an_enum_are_refused(tiny_copy, edit_shard, column, edit, message):
    """The hostile pass rewrote such values (and re-hashed the manifest): validate said valid."""
    edit_shard(tiny_copy, lambda t: edit_shard.set(t, column, edit(t.column(column).to_pylist())),
               "data/train/n_normal3_n_ghost2/*.parquet")
    with pytest.raises(DatasetError, match=re.escape(message)):
        validate_dataset(tiny_copy)
