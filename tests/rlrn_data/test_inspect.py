"""info and show on shards with values validate refuses: counted as invalid or refused in one line, never a
traceback (an out-of-range route_command was counted as change_right; a short BEV crashed show)."""

import pyarrow as pa
import pytest

from rlrn_data.cli import main
from rlrn_data.errors import DatasetError
from rlrn_data.inspect import dataset_info, show_sample


def _first(t, name, value):
    return [value] + t.column(name).to_pylist()[1:]


@pytest.mark.parametrize("value, name", [(-1, "invalid (-1)"), (7, "invalid (7)")])
def test_info_counts_an_invalid_route_command_as_such(edit_shard, tiny_copy, value, name):
    edit_shard(tiny_copy, lambda t: edit_shard.set(t, "route_command", _first(t, "route_command", value)))
    train = dataset_info(tiny_copy)["route_commands"]["train"]
    assert train[name] == 1
    assert sum(train.values()) == 72


def test_info_on_a_column_with_nulls_is_one_line(edit_shard, tiny_copy, capsys):
    def null(t):
        i = t.schema.get_field_index("route_command")
        f = t.schema.field(i).with_nullable(True)
        return t.set_column(i, f, pa.array(_first(t, "route_command", None), f.type))

    p = edit_shard(tiny_copy, null)
    assert main(["info", str(tiny_copy)]) == 3
    err = capsys.readouterr().err.strip()
    assert err == f"rlrn-data: error: {p}: column 'route_command' is nullable, expected not null (written by " \
                  f"another tool?); every rlrn column is required"


@pytest.mark.parametrize("column, value, match", [
    ("bev", b"short", r"bev has 5 bytes, expected \d+ \(\d+ images of 32x32x3\)"),
    ("expert_mode", 9, r"expert_mode = 9 is out of range \[0, 4\]"),
    ("mode_if_ghosts_real", -2, r"mode_if_ghosts_real = -2 is out of range \[0, 4\]"),
])
def test_show_refuses_a_sample_it_cannot_draw(edit_shard, tiny_copy, tmp_path, column, value, match):
    pattern = "data/eval/n_normal1_n_ghost2/*.parquet"  # the shard show draws by default
    p = edit_shard(tiny_copy, lambda t: edit_shard.set(t, column, _first(t, column, value)), pattern)
    with pytest.raises(DatasetError, match=rf"{p}: sample '.*': {match}; run `rlrn-data validate`"):
        show_sample(tiny_copy, tmp_path / "s.png")
    assert not (tmp_path / "s.png").exists()


def test_show_refuses_a_null_inside_the_histories(edit_shard, tiny_copy, tmp_path):
    def hole(t):
        hist = t.column("agent_hist").to_pylist()
        hist[0][1][0][0] = None
        return edit_shard.set(t, "agent_hist", hist)

    edit_shard(tiny_copy, hole, "data/eval/n_normal1_n_ghost2/*.parquet")
    with pytest.raises(DatasetError, match="agent_hist holds a null"):
        show_sample(tiny_copy, tmp_path / "s.png")
