"""Top floor: the command line.

One module per subcommand, each a thin adapter from arguments to the library functions of the
floors below; ``run`` composes the same stage functions with values in memory.  The argparse tree is
``clapper_cli.parsers``: it names each command's module, which is imported only when the command runs.

Every user error ends in one line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import os
import sys
from concurrent.futures import BrokenExecutor

from lpm.atomic import disk_full, exception_chain, quiet_full_disk_errors
from lpm.errors import InputError

from .errors import Interrupted, Stopped, UsageError
from .parsers import DESCRIPTION, Parser
from .parsers import build_parser as _build_tree
from .versioning import version

__all__ = ["main", "build_parser", "UsageError", "DESCRIPTION"]


class _Version(argparse.Action):
    """``--version``: print :func:`version` and exit (git is asked only then)."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, help=None):
        super().__init__(option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        print(version())
        parser.exit()


def build_parser() -> Parser:
    """Build the argparse tree of all subcommands (``clapper_cli.parsers``; no command module is imported)."""
    prog = os.path.basename(sys.argv[0]) if sys.argv and sys.argv[0] else "pipeline.py"
    return _build_tree(prog if prog in ("pipeline.py", "clapper-valve") else "pipeline.py", _Version)


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    args = None
    quiet_full_disk_errors()
    terminated = _terminate_as_interrupt()
    try:
        args = build_parser().parse_args(argv)
        return args.func(args)
    except (UsageError, InputError) as exc:  # InputError: a geometry or a material the model cannot use
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except Stopped as exc:  # a sweep whose cluster went away: the finished points are kept
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except Interrupted as exc:  # Ctrl-C in a sweep (``run``'s tables stage): the finished points are kept
        print(f"error: {exc}" + (" (SIGTERM)" if terminated.is_set() else ""), file=sys.stderr)
        return 143 if terminated.is_set() else 130
    except KeyboardInterrupt:
        print("error: terminated (SIGTERM)" if terminated.is_set() else "error: interrupted", file=sys.stderr)
        return 143 if terminated.is_set() else 130
    except Exception as exc:
        if _caused_by(exc, MemoryError):  # numpy's, SuperLU's, or one a library re-raised as its own error
            print(f"error: out of memory{_where(args)}; files already written are whole and a sweep's finished "
                  "points are kept (a coarser mesh, a smaller grid, fewer --workers or more memory)", file=sys.stderr)
            return 1
        full = disk_full(exc)
        out = getattr(args, "out", None)
        if full is None and out is not None and _nearly_full(out):
            full = f" under {out}"  # e.g. a worker that died writing, or a library that hides the errno
        if full is None and _caused_by(exc, BrokenExecutor):
            print("error: a worker process was killed (by the system's out-of-memory killer or a signal)"
                  f"{_where(args)}; files already written are whole and a sweep's finished points are kept (fewer"
                  " --workers needs less memory)", file=sys.stderr)
            return 1
        if full is None:
            raise
        print(f"error: no space left on the device{full}; the finished work is kept, free space and run the "
              "command again (it resumes)", file=sys.stderr)
        return 1


def _where(args) -> str:
    """`` under OUT`` for a command that writes into a directory, else ""."""
    out = getattr(args, "out", None) or getattr(args, "export", None)
    return f" under {out}" if isinstance(out, str) else ""


def _caused_by(exc: BaseException, kind: type) -> bool:
    """Whether ``exc`` or anything in its cause/context chain is a ``kind``."""
    return any(isinstance(e, kind) for e in exception_chain(exc))


def _terminate_as_interrupt():
    """SIGTERM in the main thread ends the command the way Ctrl-C does: the workers stopped, finished work kept.

    The exit status is then 143 (128 + SIGTERM) instead of 130.  Returns the ``threading.Event`` set when it
    happened.
    """
    import signal
    import threading

    flag = threading.Event()
    if threading.current_thread() is not threading.main_thread():
        return flag

    def handler(signum, frame):
        flag.set()
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, handler)
    return flag


def _nearly_full(path: str, free_bytes: int = 1 << 20) -> bool:
    """Whether the file system of ``path`` (or of its nearest existing parent) has less than ``free_bytes`` free."""
    import shutil

    p = os.path.abspath(path)
    while not os.path.exists(p) and os.path.dirname(p) != p:
        p = os.path.dirname(p)
    try:
        return shutil.disk_usage(p).free < free_bytes
    except OSError:
        return False
