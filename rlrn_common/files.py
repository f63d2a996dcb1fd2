"""Writing files so that a reader never sees half of one, and their sha256. The one copy of each."""

from __future__ import annotations

import contextlib
import errno
import fcntl
import hashlib
import json
import math
import os
import re
import tempfile
from pathlib import Path
from typing import Any, Iterator


class WriteError(Exception):
    """A file could not be written (disk full, read-only, a folder in the way): one line naming the file.
    Both command lines print it as an error and exit with 3 (a problem of the files, not of the command)."""

    exit_code = 3


def write_error(path: str | os.PathLike, e: OSError) -> WriteError:
    """The one-line :class:`WriteError` of ``e`` raised while writing ``path``."""
    if e.errno in (errno.ENOSPC, errno.EDQUOT):
        return WriteError(f"disk full while writing {path}; nothing of it was kept")
    return WriteError(f"cannot write {path} ({e.strerror or e})")


def _write_file(path: Path, blob: bytes) -> None:
    """Write and fsync ``blob`` to ``path`` (the one place a test injects a full disk)."""
    with open(path, "wb") as fh:
        fh.write(blob)
        fh.flush()
        os.fsync(fh.fileno())


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a hidden temporary beside ``path`` for the block to write; ``os.replace`` it into place when
    the block succeeds. On any failure the temporary is removed and ``path`` is untouched; an ``OSError``
    (disk full, read-only folder) is raised as a one-line :class:`WriteError` naming ``path``.

    The temporary is unique to this writer (``mkstemp`` in the same folder, ``.NAME.<random>.tmp``), so two
    processes writing the same file never write into each other's temporary: the last to finish wins."""
    path = Path(path)
    try:
        fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        os.close(fd)
        os.chmod(name, 0o666 & ~_umask())  # mkstemp makes 0600; the file gets what the user's umask gives
    except OSError as e:
        raise write_error(path, e) from None
    tmp = Path(name)
    try:
        yield tmp
        os.replace(tmp, path)
    except OSError as e:
        tmp.unlink(missing_ok=True)
        raise write_error(path, e) from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def write_atomic(path: str | os.PathLike, data: bytes | str) -> None:
    """Write ``data`` (text is UTF-8) through :func:`atomic_path`, fsynced: a reader sees the old file or
    the new one, never half of one."""
    blob = data.encode("utf-8") if isinstance(data, str) else data
    with atomic_path(path) as tmp:
        _write_file(tmp, blob)


def json_text(data: Any, indent: int | None = 2, sort_keys: bool = False, default=None) -> str:
    """``data`` as strict JSON: NaN and infinities become ``null`` (Python's ``json`` would write ``NaN``,
    which no other JSON reader accepts); numpy scalars and arrays become numbers and lists; anything else
    goes through ``default`` if given."""
    def clean(x: Any) -> Any:
        if isinstance(x, (str, bool, type(None))):
            return x
        if isinstance(x, float):
            return x if math.isfinite(x) else None
        if isinstance(x, int):
            return x
        if isinstance(x, dict):
            return {k: clean(v) for k, v in x.items()}
        if isinstance(x, (list, tuple)):
            return [clean(v) for v in x]
        if hasattr(x, "tolist"):  # a numpy scalar or array
            return clean(x.tolist())
        return clean(default(x)) if default is not None else x

    return json.dumps(clean(data), indent=indent, sort_keys=sort_keys, allow_nan=False)


def write_json_atomic(path: str | os.PathLike, data: Any, indent: int = 2) -> None:
    """``data`` as indented strict JSON (:func:`json_text`, and a final newline) through :func:`write_atomic`."""
    write_atomic(path, json_text(data, indent=indent) + "\n")


def sha256_file(path: str | os.PathLike) -> str:
    """Hex sha256 of a file, read in 1 MiB chunks."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


_URI_LIKE = re.compile(r"^[A-Za-z][A-Za-z0-9+.-]+:/")


def refuse_uri(path: str | os.PathLike | None, what: str) -> None:
    """A one-line :class:`WriteError` when ``path`` (an output: runs, predictions, reports, a PNG) looks like
    a URI (``s3://...``, or ``s3:/...`` with a slash missing): those are written to local folders only;
    a URI would become a folder named ``s3:`` here. Datasets may live at a URI (rlrn_data.storage)."""
    if path is None or not _URI_LIKE.match(str(path)):
        return
    shown = re.sub(r"^([^:]+://)[^/@?#]*@", r"\1", str(path)).split("?", 1)[0]
    raise WriteError(f"{what} {shown}: outputs are written to a local folder; a URI is for datasets only "
                     f"(--data, rlrn-data build --out)")


def check_writable_dir(path: str | os.PathLike, what: str) -> Path:
    """``path`` as a folder we can write (created if missing), or a one-line :class:`WriteError` naming
    ``what`` (e.g. ``"fit --out"``): a file in the way, a folder that cannot be created or written."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise WriteError(f"{what} {path} is a file, not a folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / f".rlrn-probe-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as e:
        raise WriteError(f"{what} {path} is not a writable folder ({e.strerror or e})") from None
    return path


class Locked(Exception):
    """Another process holds the lock; ``holder`` is its pid as it wrote it (or ``?``)."""

    def __init__(self, holder: str):
        super().__init__(holder)
        self.holder = holder


@contextlib.contextmanager
def exclusive_lock(path: str | os.PathLike) -> Iterator[None]:
    """Hold an exclusive ``flock`` on ``path`` (created, holding our pid) while the block runs; raise
    :class:`Locked` at once if another process holds it. The kernel frees it if we are killed."""
    fh = open(path, "a+")
    try:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        fh.seek(0)
        holder = fh.read().strip() or "?"
        fh.close()
        raise Locked(holder) from None
    try:
        fh.seek(0)
        fh.truncate()
        fh.write(str(os.getpid()))
        fh.flush()
        yield
    finally:
        if os.path.exists(path):  # the block may have removed the folder of the lock
            with open(path, "w"):
                pass
        fcntl.flock(fh.fileno(), fcntl.LOCK_UN)
        fh.close()
