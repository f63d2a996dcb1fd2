"""rlrn_common/cli.py: what each kind of failure becomes — one line on stderr and its exit code."""

from __future__ import annotations

import pytest

from rlrn_common.cli import run_cli
from rlrn_common.files import WriteError


class Usage(Exception):
    exit_code = 2


class Data(Exception):
    exit_code = 3


def _raise(e):
    def call():
        raise e
    return call


@pytest.mark.parametrize("error, code, line", [
    (Usage("unknown\n  preset 'x'"), 2, "prog: error: unknown preset 'x'"),
    (Data("shard altered"), 3, "prog: error: shard altered"),
    (WriteError("disk full while writing f"), 3, "prog: error: disk full while writing f"),
    (KeyboardInterrupt(), 130, "prog: stopped; rerun"),
])
def test_each_failure_is_one_line_and_its_code(capsys, error, code, line):
    assert run_cli("prog", _raise(error), (Usage, Data), interrupted="stopped; rerun") == code
    assert capsys.readouterr().err == line + "\n"


def test_success_and_an_unhandled_bug():
    assert run_cli("prog", lambda: 0, ()) == 0
    with pytest.raises(ZeroDivisionError):  # a bug keeps its traceback
        run_cli("prog", lambda: 1 / 0, (Usage,))
