"""Where a dataset lives: a local folder (a :class:`pathlib.Path`) or a ``pyarrow.fs`` URI (an
:class:`ObjectPath`: ``s3://bucket/prefix``, ``gs://bucket/prefix``, ``hdfs://...``).

The build, the merge and the reader take either. :func:`location` turns what a user typed into one
of the two; the few operations whose meaning differs between them are functions here
(:func:`replace`, :func:`write_atomic`, :func:`sha256`, :func:`copy_file`, :func:`remove_tree`,
:func:`lock`, :func:`free_bytes`, :func:`parquet_target`). Everything else is the part of the
``pathlib.Path`` interface that :class:`ObjectPath` also offers.

What holds where (the choices, written down):

* **Local folder** (also ``file://`` URIs): every file is written to a hidden temporary, fsynced and
  ``os.replace``-d into place (atomic); the build lock is an ``flock`` that the kernel frees when
  the build dies; the free disk space is checked before a build.
* **Object store** (any other scheme): an object becomes visible whole, when its upload completes, or
  not at all, so a single write is already atomic; a shard is still written under a temporary key
  and moved to its final key (on S3 a server-side copy and a delete), so that the job record,
  written last, is the commit point of a job as it is locally, and resume removes what no record
  lists. The lock is a *lease*: the object ``.rlrn/lock`` names its holder (host, pid namespace, pid) and is
  rewritten every :data:`LEASE_HEARTBEAT_S` seconds; a build that finds a lease refreshed less than
  :data:`LEASE_TTL_S` seconds ago refuses to start, unless its holder is a process of this host (and
  pid namespace) that no longer exists (a killed build resumes at once on the same machine, otherwise after the TTL).
  Object stores offer no atomic create through ``pyarrow.fs``, so two builds started within the same
  moment can both pass the check; the lease reads its own write back after a short wait and gives
  up if another build's token is there, which narrows that window but does not close it. A build
  that loses its lease anyway (stopped for longer than the TTL while another build took OUT) finds
  out at its next job or at the end: jobs, the card and the manifest are published only while
  ``.rlrn/build.json`` names the build; it then stops with one line and cleans up nothing. Free
  space is not checked (a store has no such figure).

Credentials come from the store's usual places (for S3: ``AWS_ACCESS_KEY_ID`` /
``AWS_SECRET_ACCESS_KEY``, ``~/.aws``, an instance profile; for GCS: application-default
credentials) on the driver *and on every worker*; the URI's query may carry pyarrow's options
(``?endpoint_override=host:port&scheme=http&region=...``, e.g. for MinIO or another S3-compatible
store). Messages name a location without its query or its user-info part, so that keys given in a
URI are never printed.
"""

from __future__ import annotations

import contextlib
import fnmatch
import hashlib
import json
import os
import posixpath
import re
import shutil
import socket
import threading
import time
import uuid
from pathlib import Path, PurePosixPath
from typing import Any, Iterator, Union

import pyarrow as pa
import pyarrow.fs as pafs

from rlrn_common.files import Locked, exclusive_lock, json_text, refuse_non_utf8, sha256_file
from rlrn_common.files import write_atomic as _write_atomic_local

from .errors import ConfigError, DatasetError

_SCHEME = re.compile(r"^([A-Za-z][A-Za-z0-9+.-]*)://")
_ONE_SLASH = re.compile(r"^([A-Za-z][A-Za-z0-9+.-]+):/(?!/)")  # s3:/bucket: a URI with a slash missing
_USERINFO = re.compile(r"([A-Za-z][A-Za-z0-9+.-]*://)[^/@\s?#]*@")


class StoreError(DatasetError, OSError):
    """An object store failed (unreachable, refused our credentials, throttled): one line naming the
    location, the operation and the store's reason. Also an ``OSError``, so that code that handles a
    failed write or read handles it too."""
LEASE_TTL_S = 120.0  # [s] a lease not refreshed for this long is free
LEASE_HEARTBEAT_S = 20.0  # [s] how often a running build refreshes its lease
LEASE_SETTLE_S = 1.0  # [s] how long a new lease waits before it reads its own write back


def is_uri(where: str | os.PathLike) -> bool:
    """True for ``scheme://...`` (``file://`` included)."""
    return isinstance(where, str) and _SCHEME.match(where) is not None


def location(where: "str | os.PathLike | ObjectPath", what: str = "dataset") -> "Path | ObjectPath":
    """What the user typed as a :class:`Path` (a local folder, or a ``file://`` URI) or an
    :class:`ObjectPath` (any other ``pyarrow.fs`` URI); a one-line ConfigError (a usage mistake, exit 2)
    naming ``what`` and the location when pyarrow cannot open that URI (an unknown scheme, a malformed query), when its path
    has empty, ``.`` or ``..`` parts (an object key names them literally; say what you mean), or when
    it has one slash after the scheme (``s3:/bucket``: a typo, not a folder named ``s3:``)."""
    if isinstance(where, (Path, ObjectPath)):
        return where
    text = os.fspath(where)
    m = _SCHEME.match(text)
    if m is None:
        typo = _ONE_SLASH.match(text)
        if typo and len(typo.group(1)) > 1:
            raise ConfigError(f"{what} {redact(text)}: a URI needs two slashes ({typo.group(1)}://...); for a local "
                               f"folder of that name write ./{redact(text)}")
        if what == "OUT":  # written by pyarrow and SUMO, which take UTF-8 names
            refuse_non_utf8(text, what)
        return Path(text)
    scheme = m.group(1).lower()
    tail = text[m.end():].split("?", 1)[0].split("#", 1)[0].rstrip("/")
    if any(part in ("", ".", "..") for part in tail.split("/")[1:]):  # before pyarrow, which may ask the network
        raise ConfigError(f"{what} {redact(text)}: its path has an empty, '.' or '..' part; an object store "
                           f"takes them literally: write the path without them")
    try:
        fs, path = pafs.FileSystem.from_uri(text)
    except (pa.ArrowInvalid, pa.ArrowNotImplementedError, OSError, ValueError, TypeError) as e:
        first = redact_text(" ".join(str(e).split())[:200])
        kind = DatasetError if isinstance(e, OSError) else ConfigError  # the store did not answer / a malformed URI
        raise kind(f"{what} {redact(text)}: pyarrow cannot open this URI ({first}); a location is a folder "
                   f"or a pyarrow.fs URI such as s3://bucket/prefix or gs://bucket/prefix") from None
    if isinstance(fs, pafs.LocalFileSystem):
        return Path(path)
    query = text.split("?", 1)[1].split("#", 1)[0] if "?" in text else ""
    if isinstance(fs, pafs.S3FileSystem):
        _finalize_s3_at_exit()
    return ObjectPath(fs, path.rstrip("/"), scheme, query)


_S3_AT_EXIT = False


def _finalize_s3_at_exit() -> None:
    """Shut the AWS SDK down before the interpreter does, once no S3 filesystem is left: left to
    pyarrow's own exit hook, a command that used S3 aborted now and then *after* it had finished
    (``terminate called without an active exception``, exit 134; 2 of 30 runs of ``validate``)."""
    global _S3_AT_EXIT
    if _S3_AT_EXIT:
        return
    _S3_AT_EXIT = True
    import atexit
    import gc

    def finalize() -> None:
        gc.collect()  # filesystems held only by reference cycles go first
        with contextlib.suppress(Exception):
            pafs.finalize_s3()
    atexit.register(finalize)  # runs before pyarrow's hook (registered earlier, at import)


def reopenable(where) -> str:
    """A string that :func:`location` turns back into ``where`` (for run records): a local path, or an
    object store's URI with its query (its options) but without keys."""
    return where.uri if isinstance(where, ObjectPath) else str(where)


def as_argument(where) -> str:
    """``where`` as a command-line argument for the hints in messages (quoted for a shell when needed):
    an object store's URI keeps its query, so that a pasted command reaches the same store."""
    import shlex

    return shlex.quote(reopenable(where))


def redact_text(text: str) -> str:
    """``text`` with the ``user:secret@`` part of every URI in it removed."""
    return _USERINFO.sub(r"\1", text)


def redact(uri: str) -> str:
    """``uri`` without its query and without a ``user:secret@`` part."""
    m = _SCHEME.match(uri)
    if m is None:
        return uri
    rest = uri[m.end():].split("?", 1)[0].split("#", 1)[0]
    host, sep, tail = rest.partition("/")
    if "@" in host:
        host = host.rsplit("@", 1)[1]
    return f"{m.group(1)}://{host}{sep}{tail}"


class _Stat:
    def __init__(self, size: int):
        self.st_size = size


class ObjectPath:
    """A file or folder on a ``pyarrow.fs`` filesystem, with the part of ``pathlib.Path`` that the dataset
    code uses. ``str()`` is ``scheme://path`` (no query, no keys); ``uri`` adds the query (the store's
    options, e.g. ``endpoint_override``). Picklable (the filesystem pickles with its options), so it
    travels to pool and Ray workers."""

    __slots__ = ("fs", "path", "scheme", "query")

    def __init__(self, fs: pafs.FileSystem, path: str, scheme: str, query: str = ""):
        self.fs, self.path, self.scheme, self.query = fs, path, scheme, query

    def _at(self, path: str) -> "ObjectPath":
        return ObjectPath(self.fs, path, self.scheme, self.query)

    @property
    def uri(self) -> str:
        return str(self) + (f"?{self.query}" if self.query else "")

    # -- names -------------------------------------------------------------------------------------
    def __truediv__(self, rel: str | os.PathLike) -> "ObjectPath":
        rel = PurePosixPath(os.fspath(rel)).as_posix()
        return self._at(posixpath.normpath(posixpath.join(self.path, rel)) if rel != "." else self.path)

    def __str__(self) -> str:
        return f"{self.scheme}://{self.path}"

    def __repr__(self) -> str:
        return f"ObjectPath({str(self)!r})"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, ObjectPath) and (self.scheme, self.path) == (other.scheme, other.path)

    def __hash__(self) -> int:
        return hash((self.scheme, self.path))

    def __lt__(self, other: "ObjectPath") -> bool:
        return (self.scheme, self.path) < (other.scheme, other.path)

    def _io(self, what: str, call, *args):
        """``call(*args)`` on the store; its failures as one-line StoreErrors (FileNotFoundError stays)."""
        try:
            return call(*args)
        except FileNotFoundError:
            raise
        except (OSError, pa.ArrowInvalid) as e:
            reason = redact_text(" ".join(str(e).split())[:240])
            raise StoreError(f"{self}: cannot {what} ({reason})") from None

    @property
    def name(self) -> str:
        return posixpath.basename(self.path)

    @property
    def parent(self) -> "ObjectPath":
        return self._at(posixpath.dirname(self.path) or self.path)

    @property
    def parents(self) -> list["ObjectPath"]:
        out, p = [], self
        while p.parent.path != p.path:
            p = p.parent
            out.append(p)
        return out

    def with_name(self, name: str) -> "ObjectPath":
        return self.parent / name

    def relative_to(self, other: "ObjectPath") -> PurePosixPath:
        if self.path == other.path:
            return PurePosixPath(".")
        prefix = other.path.rstrip("/") + "/"
        if not self.path.startswith(prefix):
            raise ValueError(f"{self} is not inside {other}")
        return PurePosixPath(self.path[len(prefix):])

    def resolve(self) -> "ObjectPath":
        return self

    # -- queries ---------------------------------------------------------------------------------
    def _type(self) -> pafs.FileType:
        return self._io("read it", self.fs.get_file_info, self.path).type

    def exists(self) -> bool:
        return self._type() != pafs.FileType.NotFound

    def is_file(self) -> bool:
        return self._type() == pafs.FileType.File

    def is_dir(self) -> bool:
        return self._type() == pafs.FileType.Directory

    def stat(self) -> _Stat:
        info = self._io("read it", self.fs.get_file_info, self.path)
        if info.type != pafs.FileType.File:
            raise FileNotFoundError(f"{self}: no such file")
        return _Stat(int(info.size))

    def _walk(self, recursive: bool) -> list[pafs.FileInfo]:
        try:
            return self._io("list it", self.fs.get_file_info,
                            pafs.FileSelector(self.path, allow_not_found=True, recursive=recursive))
        except FileNotFoundError:
            return []

    def iterdir(self) -> Iterator["ObjectPath"]:
        for info in sorted(self._walk(False), key=lambda i: i.path):
            yield self._at(info.path.rstrip("/"))

    def glob(self, pattern: str) -> Iterator["ObjectPath"]:
        """Files and folders below this one whose relative path matches ``pattern`` (``*``, ``?``, ``[..]``
        within a name, ``**`` for any number of folders), as ``pathlib.Path.glob`` matches them."""
        parts = PurePosixPath(pattern).parts
        dirs_only = pattern.endswith("/")
        for info in sorted(self._walk(True), key=lambda i: i.path):
            if dirs_only and info.type != pafs.FileType.Directory:
                continue
            rel = self._at(info.path.rstrip("/")).relative_to(self)
            if _match(rel.parts, parts):
                yield self._at(info.path.rstrip("/"))

    # -- contents --------------------------------------------------------------------------------
    def read_bytes(self) -> bytes:
        def read() -> bytes:
            with self.fs.open_input_stream(self.path) as fh:
                return fh.read()
        try:
            return self._io("read it", read)
        except StoreError:
            if not self.exists():
                raise FileNotFoundError(f"{self}: no such file") from None
            raise

    def read_text(self, encoding: str = "utf-8") -> str:
        return self.read_bytes().decode(encoding)

    def write_bytes(self, data: bytes) -> None:
        def write() -> None:
            with self.fs.open_output_stream(self.path) as fh:
                fh.write(data)
        self._io("write it", write)

    def unlink(self, missing_ok: bool = False) -> None:
        try:
            self._io("delete it", self.fs.delete_file, self.path)
        except FileNotFoundError:
            if not missing_ok:
                raise
        except StoreError:
            if self.exists() or not missing_ok:
                raise

    def mkdir(self, parents: bool = False, exist_ok: bool = False) -> None:
        if self.is_file():
            raise FileExistsError(f"{self} is a file")
        self._io("create it", lambda: self.fs.create_dir(self.path, recursive=True))

    def rmdir(self) -> None:
        if any(True for _ in self.iterdir()):
            raise OSError(f"{self}: folder not empty")
        self._io("delete it", self.fs.delete_dir, self.path)


def _match(parts: tuple[str, ...], pattern: tuple[str, ...]) -> bool:
    if not pattern:
        return not parts
    if pattern[0] == "**":
        return any(_match(parts[i:], pattern[1:]) for i in range(len(parts) + 1))
    return bool(parts) and fnmatch.fnmatchcase(parts[0], pattern[0]) and _match(parts[1:], pattern[1:])


Location = Union[Path, "ObjectPath"]  # where a dataset lives (what :func:`location` returns)


def replace(src, dst) -> None:
    """Move ``src`` onto ``dst`` (same store): ``os.replace`` locally, ``FileSystem.move`` elsewhere."""
    if isinstance(src, ObjectPath):
        src._io(f"move it to {dst}", src.fs.move, src.path, dst.path)
    else:
        os.replace(src, dst)


def write_atomic(path, data: bytes | str) -> None:
    """A reader sees the old ``path`` or the new one, never half of one (see the module docstring);
    an ``OSError`` is a one-line WriteError naming ``path``."""
    if not isinstance(path, ObjectPath):
        _write_atomic_local(path, data)
        return
    path.write_bytes(data.encode("utf-8") if isinstance(data, str) else data)  # one object: whole or not at all


def write_json(path, data: Any, indent: int = 2) -> None:
    """``data`` as indented JSON (and a final newline) through :func:`write_atomic`."""
    write_atomic(path, json_text(data, indent=indent) + "\n")


def sha256(path) -> str:
    """Hex sha256 of a file, read in 1 MiB chunks."""
    if not isinstance(path, ObjectPath):
        return sha256_file(path)
    def digest() -> str:
        h = hashlib.sha256()
        with path.fs.open_input_stream(path.path) as fh:
            while chunk := fh.read(1 << 20):
                h.update(chunk)
        return h.hexdigest()
    return path._io("read it", digest)


def _arrow(path) -> tuple[pafs.FileSystem, str]:
    if isinstance(path, ObjectPath):
        return path.fs, path.path
    return pafs.LocalFileSystem(), str(Path(path).absolute())


def copy_file(src, dst) -> None:
    """Copy one file between any two stores."""
    if not isinstance(src, ObjectPath) and not isinstance(dst, ObjectPath):
        shutil.copyfile(src, dst)
        return
    (sfs, spath), (dfs, dpath) = _arrow(src), _arrow(dst)

    def copy() -> None:
        with sfs.open_input_stream(spath) as fin, dfs.open_output_stream(dpath) as fout:
            while chunk := fin.read(8 << 20):
                fout.write(chunk)
    (src if isinstance(src, ObjectPath) else dst)._io(f"copy {src} to {dst}", copy)


def remove_tree(path) -> None:
    """Remove a file or a folder and everything in it; nothing if it is missing."""
    if isinstance(path, ObjectPath):
        if path.is_dir():
            path._io("delete it", path.fs.delete_dir, path.path)
        else:
            path.unlink(missing_ok=True)
    elif path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    elif path.exists() or path.is_symlink():
        path.unlink()


def free_bytes(path) -> int | None:
    """Free bytes on the disk of a local folder; None for an object store (it has no such figure)."""
    if isinstance(path, ObjectPath):
        return None
    return shutil.disk_usage(path).free


def parquet_target(path) -> tuple[Any, pafs.FileSystem | None]:
    """``(where, filesystem)`` for ``pyarrow.parquet.write_table`` / ``read_table``; a local path goes with
    the local filesystem, so that pyarrow never reads a folder named ``s3:`` as a URI."""
    if isinstance(path, ObjectPath):
        return path.path, path.fs
    return str(Path(path).absolute()), pafs.LocalFileSystem()


# -- the lock ---------------------------------------------------------------------------------

@contextlib.contextmanager
def lock(path) -> Iterator[None]:
    """Hold the exclusive lock ``path`` while the block runs, or raise :class:`Locked` (whose ``holder``
    describes who holds it): an ``flock`` locally, a lease on an object store (module docstring)."""
    if not isinstance(path, ObjectPath):
        with exclusive_lock(path):
            yield
        return
    lease = _Lease(path)
    lease.acquire()
    try:
        yield
    finally:
        lease.release()


class _Lease:
    def __init__(self, path: ObjectPath):
        self.path = path
        self.token = uuid.uuid4().hex
        self.holder = f"pid {os.getpid()} on {socket.gethostname()}"
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def _read(self) -> dict | None:
        """The lease as written, or None when there is none or it is not a lease (unreadable JSON); a store
        that fails to answer raises (a failed read must not pass for a free lease)."""
        try:
            held = json.loads(self.path.read_bytes().decode("utf-8"))
        except FileNotFoundError:
            return None
        except (UnicodeDecodeError, json.JSONDecodeError):
            return None
        return held if isinstance(held, dict) else None

    def _write(self) -> None:
        write_json(self.path, {"holder": self.holder, "host": socket.gethostname(), "pidns": _pid_namespace(),
                               "pid": os.getpid(), "token": self.token, "heartbeat": time.time()})

    def acquire(self) -> None:
        held = self._read()
        if held is not None and _alive(held):
            age = max(0.0, time.time() - float(held.get("heartbeat", 0.0)))
            raise Locked(f"{held.get('holder', '?')}, its lease refreshed {age:.0f} s ago; a lease not refreshed for "
                         f"{LEASE_TTL_S:.0f} s is free")
        try:
            self._write()
            time.sleep(LEASE_SETTLE_S)
            mine = self._read()
        except BaseException:  # Ctrl-C or a failing store while taking it: leave no lease of ours behind
            self.release()
            raise
        if mine is None or mine.get("token") != self.token:
            raise Locked(f"{(mine or {}).get('holder', '?')}, which took the lease at the same moment")
        self._thread = threading.Thread(target=self._beat, name="rlrn-lease", daemon=True)
        self._thread.start()

    def _beat(self) -> None:
        while not self._stop.wait(LEASE_HEARTBEAT_S):
            with contextlib.suppress(Exception):  # a missed beat is retried; the TTL allows several
                if (self._read() or {}).get("token") == self.token:
                    self._write()

    def release(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
        with contextlib.suppress(Exception):
            if (self._read() or {}).get("token") == self.token:
                self.path.unlink(missing_ok=True)


def _alive(held: dict) -> bool:
    """Whether a lease still binds: refreshed within the TTL, and not held by a dead process of this host."""
    try:
        age = time.time() - float(held.get("heartbeat", 0.0))
    except (TypeError, ValueError):
        return False
    if age > LEASE_TTL_S:
        return False
    if (held.get("host") == socket.gethostname() and held.get("pidns") == _pid_namespace()
            and isinstance(held.get("pid"), int)):  # the same machine *and* pid namespace: its pid means a process
        try:
            os.kill(held["pid"], 0)
        except ProcessLookupError:
            return False
        except PermissionError:
            return True
    return True


def _pid_namespace() -> str:
    """This process's pid namespace (``/proc/self/ns/pid``), or "" where there is none to read: two
    containers that share a host name do not share pids."""
    try:
        return os.readlink("/proc/self/ns/pid")
    except OSError:
        return ""
