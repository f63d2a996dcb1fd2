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


@pytest.fixture
def disk_full_at(monkeypatch):
    """``disk_full_at(NAME, ...)``: every atomic write of a file named NAME fails with ENOSPC (the disk
    fills up exactly there); other writes go through. ``disk_full_at.names.clear()`` frees the disk."""
    import errno

    from rlrn_common import files

    real = files._write_file
    names: set[str] = set()

    def write(path, blob):
        if path.name.removeprefix(".").removesuffix(".tmp") in names:
            with open(path, "wb") as fh:  # a partial temporary, as a real full disk leaves it
                fh.write(blob[: len(blob) // 2])
            raise OSError(errno.ENOSPC, "No space left on device")
        real(path, blob)

    monkeypatch.setattr(files, "_write_file", write)

    def fill(*n: str) -> None:
        names.update(n)
    fill.names = names
    return fill


@pytest.fixture(scope="session")
def s3():
    """An S3-compatible store for the tests: moto's server on a free local port, in this process (pool
    and Ray workers reach it over HTTP like any S3 endpoint). ``s3(prefix)`` makes a new bucket and
    returns the ``s3://`` URI of ``prefix`` in it, with the endpoint in its query; the credentials are
    in the environment, where pyarrow (and every worker) finds them."""
    import itertools
    import logging
    import os

    import pyarrow.fs as pafs
    from moto.server import ThreadedMotoServer

    logging.getLogger("werkzeug").setLevel(logging.ERROR)
    env = {"AWS_ACCESS_KEY_ID": "AKIDRLRNTEST", "AWS_SECRET_ACCESS_KEY": "rlrn-secret-in-env", "AWS_DEFAULT_REGION": "us-east-1",
           "AWS_EC2_METADATA_DISABLED": "true"}
    saved = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    server = ThreadedMotoServer(ip_address="127.0.0.1", port=0, verbose=False)
    server.start()
    host, port = server.get_host_and_port()
    query = f"endpoint_override={host}:{port}&scheme=http&region=us-east-1"
    admin = pafs.S3FileSystem(endpoint_override=f"{host}:{port}", scheme="http", region="us-east-1",
                              allow_bucket_creation=True)
    counter = itertools.count()

    def make(prefix: str = "ds") -> str:
        bucket = f"rlrn-test-{next(counter)}"
        admin.create_dir(bucket)
        return f"s3://{bucket}/{prefix}?{query}"

    make.query = query
    make.admin = admin
    try:
        yield make
    finally:
        server.stop()
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
