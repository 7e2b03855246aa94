"""Command line of the hinged-actuator toolchain (the entry point; the commands live in ``clapper_cli/``).

    python pipeline.py run [--config FILE] [--quick] [--out DIR]
    python pipeline.py static --magnet opener --gap-mm 0.5 --mmf-At 1000 --json
    python pipeline.py calibrate [--fit]
    python pipeline.py tables [--magnet both] [--grid thesis | --grid-file FILE] [--workers N] [--scheduler ADDR]
    python pipeline.py fit | validate | identify-mechanics | transient | simulate ...

Every user error ends in one line on stderr and exit status 2.
"""

from __future__ import annotations

import sys

WORKER_MODULE = "fem.worker"  # what the worker server imports: fem.sweep.WORKER_MODULE (a test holds them equal)


def _may_use_workers(argv: list[str]) -> bool:
    """Whether the command line may fork worker processes: ``tables``, ``run``, ``transient --thesis-gaps``.

    A guess from the raw arguments (argparse would need the imports it is meant to overlap); a wrong guess
    only leaves the worker server idle, or starts it when the first pool is made.
    """
    if not argv or {"-h", "--help", "--scheduler"} & set(argv):
        return False
    if "--workers=1" in argv or ("--workers" in argv and argv[argv.index("--workers") + 1:][:1] == ["1"]):
        return False
    return argv[0] in ("tables", "run") or (argv[0] == "transient" and "--thesis-gaps" in argv)


def _start_workers_early() -> None:
    """Start the worker server (``fem.sweep.start_worker_server``) before this process imports the FEM stack.

    The server imports what the workers need (:data:`WORKER_MODULE`) on the second core while this process does the
    same, so a command's workers are ready when it needs them instead of ~1 s later.
    """
    import multiprocessing as mp
    from multiprocessing import forkserver

    mp.set_forkserver_preload([WORKER_MODULE])
    forkserver.ensure_running()


if __name__ == "__main__" and _may_use_workers(sys.argv[1:]):
    _start_workers_early()

from clapper_cli import main  # noqa: E402

__all__ = ["main"]

if __name__ == "__main__":
    sys.exit(main())
