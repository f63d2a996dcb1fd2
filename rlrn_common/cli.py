"""The error handling both command lines share: every failure a user can cause is one line on stderr
and an exit code by kind (documented in the README):

- 0: done (also when the reader of our output left early, as ``| head`` does);
- 1: a training run diverged (a NaN/inf loss);
- 2: usage and configuration (an unknown option, preset, setting, model or scenario; a value out of range);
- 3: data and files (a dataset or output that is missing, corrupt, locked or does not match; a folder
  that is not ours or not writable; a full disk);
- 130: interrupted (Ctrl-C or SIGTERM); what was finished is kept and the same command resumes.
"""

from __future__ import annotations

import errno
import os
import signal
import sys
from typing import Any, Callable

from .files import WriteError

EXIT_USAGE, EXIT_DATA, EXIT_INTERRUPTED = 2, 3, 130


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread so that the same clean-up runs as for Ctrl-C."""


def _on_sigterm(signum, frame):  # pragma: no cover - exercised by the SIGTERM tests in subprocesses
    raise Terminated()


class _Stdout:
    """``sys.stdout`` that turns a failed write (a full disk or ``/dev/full``, a closed descriptor) into a
    :class:`WriteError` naming stdout; a reader that left (EPIPE) stays a BrokenPipeError (exit 0)."""

    def __init__(self, stream: Any):
        self._stream = stream

    def _failed(self, e: OSError) -> WriteError:
        _silence_stdout()  # the buffered rest would fail again at the interpreter's exit
        return WriteError("cannot write the output to stdout (" +
                          ("disk full" if e.errno in (errno.ENOSPC, errno.EDQUOT) else e.strerror or str(e)) + ")")

    def write(self, text: str) -> int:
        if self._stream is None:  # started with stdout closed (`>&-`)
            raise self._failed(OSError(errno.EBADF, "stdout is closed"))
        try:
            return self._stream.write(text)
        except BrokenPipeError:
            raise
        except OSError as e:
            raise self._failed(e) from None

    def flush(self) -> None:
        if self._stream is None:
            return
        try:
            self._stream.flush()
        except BrokenPipeError:
            raise
        except OSError as e:
            raise self._failed(e) from None

    def __getattr__(self, name: str) -> Any:
        if self._stream is None:
            raise AttributeError(name)
        return getattr(self._stream, name)


def _silence_stdout() -> None:
    """Point descriptor 1 at /dev/null, so that what is still buffered for it is dropped quietly."""
    try:
        os.dup2(os.open(os.devnull, os.O_WRONLY), 1)
    except OSError:  # pragma: no cover - nothing left to do about it
        pass


def run_cli(prog: str, call: Callable[[], int], handled: tuple[type[BaseException], ...],
            interrupted: str = "interrupted") -> int:
    """Run ``call`` and turn what it raises into one line ``PROG: error: ...`` and an exit code.

    ``handled`` are the user-facing error classes (their ``exit_code`` attribute, else 2)."""
    previous = signal.signal(signal.SIGTERM, _on_sigterm)
    for stream in (sys.stdout, sys.stderr):  # PYTHONIOENCODING=ascii: a name in French must not end in a traceback
        if stream is not None and hasattr(stream, "reconfigure"):
            try:
                stream.reconfigure(errors="backslashreplace")
            except (ValueError, OSError):  # pragma: no cover - a stream that cannot be reconfigured
                pass
    real_stdout = sys.stdout
    if not isinstance(real_stdout, _Stdout):
        sys.stdout = _Stdout(real_stdout)
    try:
        code = call()
        sys.stdout.flush()  # here, so that a reader that left (`| head`) is seen inside the try
        return code
    except (WriteError, *handled) as e:
        message = " ".join(str(e).split()) or type(e).__name__
        print(f"{prog}: error: {message}", file=sys.stderr)
        return getattr(e, "exit_code", EXIT_USAGE)
    except KeyboardInterrupt:
        print(f"{prog}: {interrupted}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # `rlrn-data info DIR | head`: the reader left, which is not an error
        _silence_stdout()
        return 0
    finally:
        signal.signal(signal.SIGTERM, previous)
        sys.stdout = real_stdout


def write_stdout(prog: str, text: str) -> None:
    """Write ``text`` to stdout and flush it, outside :func:`run_cli` (``--help``, ``--version``): a failed
    write is one line and exit code 3, as inside it; a reader that left (EPIPE) is exit 0."""
    try:
        if sys.stdout is None:  # started with stdout closed (`>&-`)
            raise OSError(errno.EBADF, "stdout is closed")
        sys.stdout.write(text)
        sys.stdout.flush()
    except BrokenPipeError:
        _silence_stdout()
        raise SystemExit(0) from None
    except OSError as e:
        _silence_stdout()
        reason = "disk full" if e.errno in (errno.ENOSPC, errno.EDQUOT) else e.strerror or str(e)
        print(f"{prog}: error: cannot write the output to stdout ({reason})", file=sys.stderr)
        raise SystemExit(EXIT_DATA) from None


def one_line_parser(**kwargs):
    """An ``argparse.ArgumentParser`` whose usage errors are one line (``PROG: error: ...; see PROG --help``,
    exit 2), as every other error; its subcommands' parsers are of the same class."""
    import argparse

    class OneLineParser(argparse.ArgumentParser):
        def error(self, message: str):  # argparse prints the usage block first: several lines
            self.exit(EXIT_USAGE, f"{self.prog}: error: {' '.join(message.split())}; see {self.prog} --help\n")

        def _print_message(self, message: str, file: Any = None) -> None:
            # argparse drops a failed write: `--help > /dev/full` and `--version >&-` exited 0 with nothing written
            if message and (file is None or file is sys.stdout):
                write_stdout(self.prog.split()[0], message)
            elif message:
                super()._print_message(message, file)

    return OneLineParser(**kwargs)


def add_common_options(parser, subparsers=()) -> None:
    """``--version`` on ``parser``, and ``-q``/``--quiet`` accepted before or after the subcommand (the
    same flag on ``parser`` and on every one of ``subparsers``; ``args.quiet`` is False unless given)."""
    import argparse

    from rlrn import __version__

    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    quiet_help = "warnings and errors only (no progress bars or per-step lines)"
    parser.add_argument("-q", "--quiet", action="store_true", help=quiet_help)
    for sub in subparsers:  # SUPPRESS: a subcommand without -q keeps what was given before it
        sub.add_argument("-q", "--quiet", action="store_true", default=argparse.SUPPRESS, help=quiet_help)
