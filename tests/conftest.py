"""Shared fixtures: the tiny dataset, built once per test session from the committed tiny scenario."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from rlrn_data.config import get_preset


@pytest.fixture(scope="session")
def tiny_cfg():
    return get_preset("tiny")


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory, tiny_cfg) -> Path:
    """A finished tiny dataset (read-only for tests: copy it before changing anything)."""
    from rlrn_data.build import build_dataset

    out = tmp_path_factory.mktemp("data") / "tiny"
    build_dataset(tiny_cfg, out, workers=1, progress=False, log=lambda m: None)
    return out


@pytest.fixture
def tiny_copy(tiny_dataset, tmp_path) -> Path:
    """A private copy of the tiny dataset that a test may damage."""
    dst = tmp_path / "tiny"
    shutil.copytree(tiny_dataset, dst)
    return dst
