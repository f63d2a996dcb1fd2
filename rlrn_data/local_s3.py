"""An S3 store on localhost, for the tests and ``make bench``: moto's server in this process (the dev
extra installs it). Pool and Ray workers reach it over HTTP like any S3 endpoint; the credentials go
into the environment while it runs, where pyarrow (and every worker) finds them. Nothing leaves the
machine."""

from __future__ import annotations

import contextlib
import itertools
import logging
import os
from typing import Iterator


class LocalS3:
    """A running local store: ``uri(prefix)`` makes a new bucket and returns the ``s3://`` URI of ``prefix``
    in it, with the endpoint in its query (``query``)."""

    def __init__(self, host: str, port: int, bucket_prefix: str):
        import pyarrow.fs as pafs

        self.host, self.port = host, port
        self.query = f"endpoint_override={host}:{port}&scheme=http&region=us-east-1"
        self.admin = pafs.S3FileSystem(endpoint_override=f"{host}:{port}", scheme="http", region="us-east-1",
                                       allow_bucket_creation=True)
        self._names = (f"{bucket_prefix}-{k}" for k in itertools.count())

    def uri(self, prefix: str = "ds") -> str:
        bucket = next(self._names)
        self.admin.create_dir(bucket)
        return f"s3://{bucket}/{prefix}?{self.query}"


@contextlib.contextmanager
def local_s3(access_key: str = "rlrn-local", secret_key: str = "rlrn-local",
             bucket_prefix: str = "rlrn") -> Iterator[LocalS3]:
    """Run the store while the block runs (its credentials in ``os.environ``, restored after)."""
    from moto.server import ThreadedMotoServer

    logging.getLogger("werkzeug").setLevel(logging.ERROR)  # one line per request otherwise
    env = {"AWS_ACCESS_KEY_ID": access_key, "AWS_SECRET_ACCESS_KEY": secret_key, "AWS_DEFAULT_REGION": "us-east-1",
           "AWS_EC2_METADATA_DISABLED": "true"}
    saved = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    server = ThreadedMotoServer(ip_address="127.0.0.1", port=0, verbose=False)
    server.start()
    try:
        host, port = server.get_host_and_port()
        yield LocalS3(host, port, bucket_prefix)
    finally:
        server.stop()
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
