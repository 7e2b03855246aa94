"""The project's one atomic file writer: write to a temporary name beside the target, then rename.

A reader never sees a half-written file, and an interrupted write leaves no temporary behind.  After a
SIGKILL, which no cleanup sees, the temporary's name carries the writer's process id
(``.tmp-<pid>-*``): :func:`remove_stale_temporaries` removes those of writers that are gone (every
command's output directory is swept so), and the FEA cache sweeps its own.  It sits on the
ground floor because every stage's ``io`` module and the command line use it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from matplotlib.figure import Figure

import contextlib
import errno
import os
import sys
import tempfile

__all__ = ["atomic_path", "write_text_atomic", "write_bytes_atomic", "publish", "save_figure",
           "remove_stale_temporaries", "disk_full", "exception_chain", "quiet_full_disk_errors"]


def _umask() -> int:
    m = os.umask(0)
    os.umask(m)
    return m


def publish(tmp: str, path: str) -> None:
    """Give ``tmp`` the usual file mode and rename it onto ``path`` (atomic on POSIX)."""
    os.chmod(tmp, 0o666 & ~_umask())
    os.replace(tmp, path)


@contextlib.contextmanager
def atomic_path(path: str):
    """Context manager yielding a temporary path beside ``path``; published onto ``path`` on success.

    The temporary keeps ``path``'s extension (writers such as matplotlib choose the format by it).
    On any exception (KeyboardInterrupt included) the temporary is removed and nothing is published.
    """
    d = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=f".tmp-{os.getpid()}-", suffix=os.path.splitext(path)[1], dir=d)
    os.close(fd)
    try:
        yield tmp
        publish(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_text_atomic(path: str, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    with atomic_path(path) as tmp, open(tmp, "w", encoding="utf-8") as fh:
        fh.write(text)


def write_bytes_atomic(path: str, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        fh.write(data)


def save_figure(fig: Figure, path: str) -> None:
    """Save a matplotlib ``Figure`` (built without pyplot) to ``path`` atomically."""
    with atomic_path(path) as tmp:
        fig.savefig(tmp)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process
        return True
    return True


def remove_stale_temporaries(directory: str, unnamed_age_s: float | None = None) -> list[str]:
    """Remove the ``.tmp-<pid>-*`` files in ``directory`` whose writer process is gone; returns their names.

    Temporaries of running writers (this process included) stay, so do files of any other name.  With
    ``unnamed_age_s``, ``.tmp-*`` files without a writer's pid (older versions' names) older than that go too.
    """
    removed = []
    try:
        names = os.listdir(directory)
    except OSError:
        return removed
    for name in names:
        parts = name.split("-", 2)
        path = os.path.join(directory, name)
        if len(parts) == 3 and parts[0] == ".tmp" and parts[1].isdigit():
            stale = not _alive(int(parts[1]))
        else:
            stale = name.startswith(".tmp-") and unnamed_age_s is not None and _older(path, unnamed_age_s)
        if stale:
            try:
                os.unlink(path)
                removed.append(name)
            except OSError:
                pass
    return removed


def _older(path: str, age_s: float) -> bool:
    import time

    try:
        return time.time() - os.path.getmtime(path) > age_s
    except OSError:
        return False


def disk_full(exc: BaseException) -> str | None:
    """If ``exc`` (or what caused it) is a full disk or quota: "" or " writing FILE"; else None.

    The libraries report it in several ways: an ``OSError`` with ``ENOSPC``/``EDQUOT`` (Python's own
    writes), or an error of HDF5 or netCDF whose message quotes the system's ("No space left on device").
    """
    for e in exception_chain(exc):
        if isinstance(e, OSError) and e.errno in (errno.ENOSPC, errno.EDQUOT):
            return f" writing {e.filename}" if e.filename else ""
        if "No space left on device" in str(e) or "Disk quota exceeded" in str(e):
            return ""
    return None


def exception_chain(exc: BaseException | None):
    """Yield ``exc`` and what caused it (``__cause__``, else ``__context__``), each once."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        yield exc
        exc = exc.__cause__ or exc.__context__


def _quiet_when_full(default, unraisable: bool = True):
    """Wrap the hook ``default``: drop the destructor errors of a full disk (HDF5 repeats one per object).

    Cython's destructors print their traceback through ``sys.excepthook``, then report through
    ``sys.unraisablehook``; both are wrapped.  The command line's one-line message says it instead; any other
    exception goes to ``default``.
    """
    if unraisable:
        def hook(u):
            if disk_full(u.exc_value) is None:
                default(u)
    else:
        def hook(typ, value, tb):
            if disk_full(value) is None:
                default(typ, value, tb)
    return hook


def quiet_full_disk_errors() -> None:
    """Install the hooks of :func:`_quiet_when_full` in this process (the command line and each worker)."""
    if not getattr(sys.unraisablehook, "quiet_full_disk", False):
        sys.unraisablehook = _quiet_when_full(sys.unraisablehook)
        sys.unraisablehook.quiet_full_disk = True
    if not getattr(sys.excepthook, "quiet_full_disk", False):
        sys.excepthook = _quiet_when_full(sys.excepthook, unraisable=False)
        sys.excepthook.quiet_full_disk = True
