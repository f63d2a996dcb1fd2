"""The Makefile passes its variables on to the commands (`make -n`: printed, not run)."""

from __future__ import annotations

import pathlib
import shutil
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]


def _dry(*args: str) -> str:
    if shutil.which("make") is None:
        pytest.skip("make is not installed")
    return subprocess.run(["make", "-n", "-C", str(ROOT), *args], capture_output=True, text=True, check=True).stdout


def test_make_dagger_passes_the_row_weight_only_when_given():
    assert "--row-weight time" in _dry("dagger", "MODEL=rlrn-t", "ROW_WEIGHT=time")
    plain = _dry("dagger", "MODEL=rlrn-t")
    assert "rlrn-train dagger --model rlrn-t" in plain and "--row-weight" not in plain  # the run's own
