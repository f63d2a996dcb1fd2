"""Writing files so that a reader never sees half of one, their sha256, and reading the files someone hands
us (JSON, shards) with bounds: a regular file of a bounded size. The one copy of each."""

from __future__ import annotations

import contextlib
import errno
import fcntl
import hashlib
import json
import math
import os
import re
import stat
import tempfile
from pathlib import Path
from typing import Any, Callable, Iterator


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


MAX_JSON_BYTES = 64 * 2**20  # a manifest of 100,000 shards is ~30 MiB; run records and configs are KiB
MAX_JSON_DEPTH = 64  # ours nest 5 deep; Python's parser would overflow its stack near 1,000


def regular_file(path: str | os.PathLike, limit: int, error: Callable[[str], Exception]) -> int:
    """The size of ``path`` if it is a regular file (after links) of at most ``limit`` bytes; ``error(message)``
    naming it otherwise: a FIFO, a device such as /dev/zero, or a huge file is refused before it is read."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise error(f"{path}: no such file") from None
    except (OSError, ValueError) as e:  # ValueError: a NUL in the path
        raise error(f"{path}: cannot read it ({getattr(e, 'strerror', None) or e})") from None
    if not stat.S_ISREG(st.st_mode):
        raise error(f"{path}: not a regular file") from None
    if st.st_size > limit:
        raise error(f"{path}: {st.st_size:,} bytes, more than the {limit:,} this file may have") from None
    return st.st_size


def read_bounded(path: str | os.PathLike, limit: int, error: Callable[[str], Exception]) -> bytes:
    """The bytes of the regular file ``path`` of at most ``limit`` bytes (:func:`regular_file`); never more than
    ``limit`` are read, even from a file that grows meanwhile."""
    regular_file(path, limit, error)
    try:
        with open(path, "rb") as fh:
            data = fh.read(limit + 1)
    except OSError as e:
        raise error(f"{path}: cannot read it ({e.strerror or e})") from None
    if len(data) > limit:
        raise error(f"{path}: more than the {limit:,} bytes this file may have") from None
    return data


def parse_json(data: bytes | str, where: str, error: Callable[[str], Exception]) -> Any:
    """JSON ``data`` (from ``where``), with one-line errors: not UTF-8, not JSON, a number of more digits than
    Python converts (4,300), nesting deeper than :data:`MAX_JSON_DEPTH`."""
    try:
        text = data.decode("utf-8") if isinstance(data, bytes) else data
    except UnicodeDecodeError:
        raise error(f"{where}: not a UTF-8 text file (damaged?)") from None
    try:
        value = json.loads(text)
    except json.JSONDecodeError as e:
        raise error(f"{where}: not valid JSON ({e.msg} at line {e.lineno} column {e.colno})") from None
    except ValueError as e:  # int('1' * 5000): Python refuses to convert it
        raise error(f"{where}: a number too long to read ({str(e).split(';')[0].split(':')[0]})") from None
    except RecursionError:
        raise error(f"{where}: JSON nested more than {MAX_JSON_DEPTH} deep") from None
    if _deeper_than(value, MAX_JSON_DEPTH):
        raise error(f"{where}: JSON nested more than {MAX_JSON_DEPTH} deep") from None
    return value


def _deeper_than(value: Any, limit: int) -> bool:
    """Whether lists and objects nest more than ``limit`` deep in ``value`` (iteratively: no recursion)."""
    stack = [(value, 0)]
    while stack:
        node, depth = stack.pop()
        if isinstance(node, (list, dict)):
            if depth >= limit:
                return True
            stack.extend((child, depth + 1) for child in (node.values() if isinstance(node, dict) else node))
    return False


def read_json(path: str | os.PathLike, error: Callable[[str], Exception], limit: int = MAX_JSON_BYTES) -> Any:
    """The JSON of the regular file ``path`` (:func:`read_bounded`, :func:`parse_json`)."""
    return parse_json(read_bounded(path, limit, error), str(path), error)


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


def json_default(x: Any) -> Any:
    """``json.dumps(default=...)`` for numpy scalars (``np.float32(1.5)`` -> 1.5), without importing numpy:
    a 0-d value with ``item()``; TypeError for anything else, as json does."""
    item = getattr(x, "item", None)
    if callable(item) and getattr(x, "shape", None) == ():
        return item()
    raise TypeError(f"not JSON: {type(x).__name__}")


def refuse_uri(path: str | os.PathLike | None, what: str) -> None:
    """A one-line :class:`WriteError` when ``path`` (an output: runs, predictions, reports, a PNG) looks like
    a URI (``s3://...``, or ``s3:/...`` with a slash missing): those are written to local folders only;
    a URI would become a folder named ``s3:`` here. Datasets may live at a URI (rlrn_data.storage)."""
    if path is None or not _URI_LIKE.match(str(path)):
        return
    shown = re.sub(r"^([^:]+://)[^/@?#]*@", r"\1", str(path)).split("?", 1)[0]
    raise WriteError(f"{what} {shown}: outputs are written to a local folder; a URI is for datasets only "
                     f"(--data, rlrn-data build --out)")


def refuse_non_utf8(path: str | os.PathLike | None, what: str) -> None:
    """A one-line :class:`WriteError` when ``path`` (an output), made absolute, is not valid UTF-8 (a name
    of bytes such as ``\\xff``, or such a current folder): pyarrow, safetensors and SUMO take file names
    as UTF-8 text and would fail half-way through the work. Reading such a path works and is allowed."""
    if path is None:
        return
    raw = os.fsencode(os.path.abspath(os.fspath(path)))
    try:
        raw.decode("utf-8")
    except UnicodeDecodeError:
        shown = raw.decode("utf-8", "backslashreplace")
        raise WriteError(f"{what} {shown}: the path is not valid UTF-8; pyarrow, safetensors and SUMO take UTF-8 "
                         f"file names: choose a name (and a folder) of UTF-8 text") from None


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


def missing_ancestor(folder: str | os.PathLike) -> Path | None:
    """The outermost folder of ``folder``'s path that does not exist yet (what ``mkdir -p`` would make),
    or None: taken before a command makes its output folders, so that a failure can remove them again."""
    missing = None
    folder = Path(os.path.abspath(folder))  # `..` taken lexically: `new/../old` is old, never new
    for f in [folder, *folder.parents]:
        if f.exists() or f.is_symlink():
            break
        missing = f
    return missing


def remove_empty_dirs(folder: str | os.PathLike, created: Path | None) -> None:
    """Remove ``folder`` and its parents up to ``created`` (from :func:`missing_ancestor`) while they
    are empty: a failed command leaves no folder it made and left empty, and never one it did not make.
    Both paths are made absolute the same way, so a ``..`` in ``folder`` cannot reach a folder of before
    (``mkdir -p new/../old`` makes ``new``, which is then left: left behind, never removed wrongly)."""
    if created is None:
        return
    f = Path(os.path.abspath(folder))
    if f != created and created not in f.parents:
        return
    while True:
        try:
            f.rmdir()  # only an empty folder goes
        except OSError:
            return
        if f == created:
            return
        f = f.parent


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
