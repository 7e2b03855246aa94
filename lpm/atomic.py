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
import os
import tempfile

__all__ = ["atomic_path", "write_text_atomic", "write_bytes_atomic", "publish", "save_figure",
           "remove_stale_temporaries"]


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


def remove_stale_temporaries(directory: str) -> list[str]:
    """Remove the ``.tmp-<pid>-*`` files in ``directory`` whose writer process is gone; returns their names.

    Temporaries of running writers (this process included) stay, so do files of any other name.
    """
    removed = []
    try:
        names = os.listdir(directory)
    except OSError:
        return removed
    for name in names:
        parts = name.split("-", 2)
        if len(parts) == 3 and parts[0] == ".tmp" and parts[1].isdigit() and not _alive(int(parts[1])):
            try:
                os.unlink(os.path.join(directory, name))
                removed.append(name)
            except OSError:
                pass
    return removed
