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


@pytest.mark.parametrize("command", [["rlrn_data.cli", "presets"], ["rlrn_model.cli", "models"],
                                     ["rlrn_model.cli", "--version"], ["rlrn_data.cli", "build", "--help"]])
@pytest.mark.parametrize("stdout", ["full", "closed"])
def test_an_output_that_cannot_be_written_is_one_line_and_exit_3(command, stdout):
    """`rlrn-data presets > /dev/full` and `rlrn-train models >&-` (a full disk, a closed descriptor):
    one line naming stdout, exit 3, and no "Exception ignored" when the interpreter exits; `--version` and
    `--help` too, which argparse writes (and once exited 0 with nothing written)."""
    import os
    import subprocess
    import sys

    with open(os.devnull if stdout == "closed" else "/dev/full", "w") as sink:
        p = subprocess.run([sys.executable, "-m", *command], stdout=sink, stderr=subprocess.PIPE, text=True,
                           preexec_fn=(lambda: os.close(1)) if stdout == "closed" else None, timeout=120)
    lines = [line for line in p.stderr.splitlines() if "pyarrow" not in line]  # libsumo's version warning
    assert p.returncode == 3, p.stderr
    assert lines == [f"{'rlrn-data' if 'data' in command[0] else 'rlrn-train'}: error: cannot write the output to "
                     f"stdout ({'disk full' if stdout == 'full' else 'stdout is closed'})"]
