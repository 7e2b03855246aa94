"""FEA tables over the air-gap x MMF grid: one task per gap, on local processes or a Dask cluster.

The worker meshes its gap once and solves the MMFs in ascending order by
continuation (secant predictor from the two previous converged solutions).
Every finished point goes into the cache (:mod:`fem.cache`) the moment it is
solved, with its solution vector; a resumed sweep reloads those vectors as the
predictors of the missing points, so it repeats the uninterrupted run's
arithmetic exactly and the tables are identical, not merely close.

Executors: in-process (one worker), local processes
(:class:`concurrent.futures.ProcessPoolExecutor`) or a Dask distributed
cluster (:class:`dask.distributed.Client`).  The points are always read back
from the cache, so the tables do not depend on which executor computed them.
"""

from __future__ import annotations

import hashlib
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from geometry import MagnetGeometry, MeshSettings
from lpm.atomic import quiet_full_disk_errors

from .cache import MESH_FIELDS, load_points, read_point, remove_stale_temporaries, solve_key, write_point
from .driver import SolverSettings, continuation, magnet_model
from .grids import Grid
from .post import raw_point

__all__ = ["GapTask", "GapResult", "run_gap", "SweepStats", "sweep", "process_pool", "stop_pool", "start_worker_server",
           "SchedulerLost"]


@dataclass
class GapTask:
    """All MMFs of one gap; ``seeds`` are cached converged solutions (MMF -> vector)."""

    key: str
    geom: MagnetGeometry
    mesh: MeshSettings
    settings: SolverSettings
    materials: dict
    gap_mm: float
    mmfs: tuple[float, ...]
    todo: tuple[float, ...]
    seeds: dict = field(default_factory=dict)
    seed_digest: str = ""
    cache_root: str | None = None


@dataclass
class GapResult:
    """What a worker returns for one gap."""

    key: str
    gap_mm: float
    mesh_stats: dict
    digest: str
    points: dict  # mmf -> (raw, a)
    errors: dict  # mmf -> message (points that raised; not cached)
    wall_time_s: float


_GMSH_LOCK = threading.Lock()  # gmsh is not thread-safe (Dask workers may run threads)


def _digest(md) -> str:
    return hashlib.sha256(md.p.tobytes() + md.t.tobytes()).hexdigest()[:16]


def run_gap(task: GapTask, on_point: Callable | None = None) -> GapResult:
    """Mesh one gap and solve the MMFs in ``task.todo`` by continuation over ``task.mmfs``.

    Points already solved (``task.seeds``) serve as predictors exactly as they
    did when they were computed.  A point whose Newton solve fails is kept
    with ``converged = False`` and does not seed its neighbours; a point that
    raises is reported in ``errors`` and not cached.
    """
    t0 = time.perf_counter()
    todo = set(task.todo)
    try:
        with _GMSH_LOCK:
            model = magnet_model(task.geom, task.gap_mm * 1e-3, task.mesh, task.settings, task.materials)
    except Exception as exc:  # a geometry gmsh cannot mesh at this gap: every point fails
        msg = f"meshing failed: {type(exc).__name__}: {exc}"
        return GapResult(task.key, task.gap_mm, {k: 0 for k in MESH_FIELDS}, "", {}, {m: msg for m in todo},
                         time.perf_counter() - t0)
    md = model.md
    stats = {"nodes": int(md.nodes), "elements": int(md.elements), "gap_layers": int(md.n_layers)}
    digest = _digest(md)
    seeds = task.seeds if task.seed_digest == digest else {}
    points, errors = {}, {}
    for m, sol in continuation(model, task.mmfs, task.settings.tol, todo, seeds):
        try:
            if isinstance(sol, Exception):
                raise sol
            raw = raw_point(model, sol, task.geom, task.settings.virtual_work)
        except Exception as exc:
            errors[m] = f"{type(exc).__name__}: {exc}"
            continue
        a = sol.a if sol.converged else None
        points[m] = (raw, a)
        if task.cache_root is not None:
            write_point(task.cache_root, task.key, m, raw, stats, a, digest)
        if on_point is not None:
            on_point(m)
    return GapResult(task.key, task.gap_mm, stats, digest, points, errors, time.perf_counter() - t0)


@dataclass
class SweepStats:
    """What a sweep did."""

    points: int = 0
    reused: int = 0
    computed: int = 0
    failed: list = field(default_factory=list)       # (gap_mm, mmf_At, message): not cached, retried next run
    unconverged: list = field(default_factory=list)  # (gap_mm, mmf_At)
    discarded: list = field(default_factory=list)    # messages of damaged cache entries (removed, recomputed)
    wall_time_s: float = 0.0
    solve_time_s: float = 0.0


def _executor(workers: int, client):
    if client is not None:
        return "dask"
    return "serial" if workers <= 1 else "processes"


WORKER_MODULE = f"{__package__}.worker"  # what the worker server imports once (:mod:`fem.worker`)


def start_worker_server() -> None:
    """Start the process that forks the workers (``multiprocessing``'s forkserver), if it is not running.

    It imports :data:`WORKER_MODULE` once; every worker is then a fork of it, ready in milliseconds.  The
    server is single-threaded and has done no work, so forking it is safe where forking this process
    (threads, a factorisation library already initialised) would not be.  Called early by ``pipeline.py``
    so that its imports overlap with the command's own.
    """
    import multiprocessing as mp
    from multiprocessing import forkserver

    mp.set_forkserver_preload([WORKER_MODULE])
    forkserver.ensure_running()


def _worker_init(env: dict, owner_pid: int | None = None):
    """Workers see the caller's environment, leave Ctrl-C to the parent, clean up on SIGTERM, die with their owner.

    A forked worker inherits the server's environment, taken when the server started; ``env`` is the
    caller's at the time of the pool (as a spawned worker would have had it), e.g. the linear-solver choice.
    """
    import os
    import signal

    def term(signum: int, frame):
        signal.signal(signal.SIGTERM, signal.SIG_IGN)  # a second SIGTERM must not cut the cleanup short
        raise SystemExit(143)  # unwinds through _write_point's cleanup: no stray temporary file

    os.environ.clear()
    os.environ.update(env)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, term)
    quiet_full_disk_errors()  # the command's one line says it; HDF5 would repeat it once per object
    if owner_pid is not None:
        _die_with(owner_pid)


def _die_with(owner_pid: int) -> None:
    """SIGTERM this worker as soon as the process that made its pool (``owner_pid``) is gone.

    Even after a SIGKILL of that process, which no handler sees: without this, its workers would run on.
    They hold its stdout and stderr open, and so does the worker server, which waits for them. Whatever
    waits for the command's output would then hang.  A daemon thread waits on a pidfd of the owner
    (Linux 5.3 and later: ``os.pidfd_open``); elsewhere it polls the owner once a second.
    """
    import os
    import select
    import signal
    import threading
    import time

    def watch():
        try:
            fd = os.pidfd_open(owner_pid)
        except (AttributeError, OSError):
            fd = None
        if fd is not None:
            select.select([fd], [], [])
        else:
            while True:
                try:
                    os.kill(owner_pid, 0)
                except ProcessLookupError:
                    break
                except PermissionError:
                    pass
                time.sleep(1.0)
        os.kill(os.getpid(), signal.SIGTERM)

    threading.Thread(target=watch, name="owner-watch", daemon=True).start()


def process_pool(workers: int):
    """Start the local executor: ``workers`` processes forked from the worker server."""
    import multiprocessing as mp
    import os
    from concurrent.futures import ProcessPoolExecutor

    start_worker_server()
    return ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("forkserver"),
                               initializer=_worker_init, initargs=(dict(os.environ), os.getpid()))


def stop_pool(pool) -> None:
    """Stop a process pool now: cancel queued tasks and terminate the running ones.

    Finished points are already on disk; a point in progress is abandoned
    (its temporary file is removed by the worker's SIGTERM handler).
    ``ProcessPoolExecutor`` has no public way to stop running tasks before
    Python 3.14, hence the look at its process table.
    """
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        if p.is_alive():
            p.terminate()
    for p in procs:
        p.join(timeout=10)


def sweep(geom: MagnetGeometry, mesh: MeshSettings, settings: SolverSettings, materials: dict, grid: Grid,
          cache_root: str, workers: int = 1, client=None, progress: Callable[[int], None] | None = None,
          on_point: Callable | None = None, pool=None,
          cancel: Callable[[], bool] | None = None) -> tuple[SweepStats, dict]:
    """Bring the cache up to date for every point of ``grid``; returns (what was done, the points).

    The points are ``{(gap_mm, mmf_At): (raw, mesh_stats)}`` of every cached point of the grid
    (:func:`fem.cache.load_points`), the input of :func:`fem.tables.build_dataset`.

    ``workers`` local processes (1: in this process; ``pool`` reuses an open
    :func:`process_pool`) or, with ``client`` (a ``dask.distributed.Client``),
    the cluster's workers.  ``progress(n)`` is called with the number of newly
    finished points; ``on_point(mmf)`` (in-process executor only) after each
    point, e.g. to interrupt a test.  ``cancel`` (a ``threading.Event``, local processes): once set, the
    sweep stops waiting and raises ``KeyboardInterrupt`` (a sweep run in a thread while the main thread
    takes Ctrl-C and stops the pool: its futures would never complete).
    """
    t0 = time.perf_counter()
    geom.validate()  # inconsistent dimensions are a user error, not 400 failed points
    mesh.validate()
    stats = SweepStats(points=grid.size)
    keys = {g: solve_key(geom, mesh, settings, materials, g) for g in grid.gap_mm}
    remove_stale_temporaries(cache_root, keys.values())
    tasks = _pending_tasks(geom, mesh, settings, materials, grid, cache_root, keys, stats)
    kind = _executor(workers, client)

    def collect(res: GapResult):
        for m, (raw, a) in res.points.items():
            if kind == "dask":  # remote workers may not share this filesystem: the client writes
                write_point(cache_root, res.key, m, raw, res.mesh_stats, a, res.digest)
            stats.computed += 1
        for m, msg in res.errors.items():
            stats.failed.append((res.gap_mm, m, msg))
        stats.solve_time_s += res.wall_time_s
        if progress is not None:
            progress(len(res.points) + len(res.errors))

    if kind == "serial":
        for task in tasks:
            task.cache_root = cache_root
            collect(run_gap(task, on_point))
    elif kind == "processes":
        _run_on_processes(tasks, cache_root, workers, pool, collect, stats, cancel)
    else:
        _run_on_dask(tasks, client, collect, stats)
    points = load_points(cache_root, keys, grid.gap_mm, grid.mmf_At)
    for (g, m), (raw, _) in points.items():
        if not raw["converged"]:
            stats.unconverged.append((g, m))
    stats.wall_time_s = time.perf_counter() - t0
    return stats, points


def _pending_tasks(geom, mesh, settings, materials, grid, cache_root, keys, stats):
    """One task per gap with points missing from the cache, seeded with the cached solutions."""
    tasks = []
    for g in grid.gap_mm:
        seeds, todo, digest = {}, [], ""
        for m in grid.mmf_At:
            r = read_point(cache_root, keys[g], m, on_corrupt=stats.discarded.append)
            if r is None:
                todo.append(m)
            else:
                stats.reused += 1
                if r[2] is not None:
                    seeds[m] = r[2]
                    digest = r[3]
        if todo:
            tasks.append(GapTask(keys[g], geom, mesh, settings, materials, g, grid.mmf_At, tuple(todo), seeds, digest))
    return tasks


def _run_on_processes(tasks, cache_root, workers, pool, collect, stats, cancel=None):
    from concurrent.futures import FIRST_COMPLETED, wait

    for task in tasks:
        task.cache_root = cache_root  # same machine: each point is kept the moment it is solved
    ex = pool or process_pool(workers)
    try:
        futs = {ex.submit(run_gap, t): t for t in tasks}
        pending = set(futs)
        order = {f: k for k, f in enumerate(futs)}
        while pending:
            done, pending = wait(pending, timeout=0.1, return_when=FIRST_COMPLETED)
            for fut in sorted(done, key=order.get):  # a batch in submission order: the same stats every run
                _collect_future(fut, futs[fut], collect, stats)
            if cancel is not None and cancel.is_set():
                raise KeyboardInterrupt
    except BaseException:
        stop_pool(ex)
        raise
    if pool is None:
        ex.shutdown(wait=True)


class SchedulerLost(RuntimeError):
    """The Dask scheduler went away during a sweep; every point finished before it is in the cache."""


def _run_on_dask(tasks, client, collect, stats):
    from dask.distributed import as_completed as das_completed

    futs = {client.submit(run_gap, t, pure=False): t for t in tasks}
    try:
        for fut in das_completed(list(futs)):
            _collect_future(fut, futs[fut], collect, stats, client)
    except SchedulerLost:
        raise
    except BaseException:
        client.cancel(list(futs))
        raise


def _collect_future(fut, task, collect, stats, client=None):
    """Collect one gap's result: a worker that died fails its points; a lost Dask scheduler raises SchedulerLost."""
    try:
        res = fut.result()
    except BaseException as exc:  # a worker died (not a solver failure): report, keep going; the scheduler: stop
        lost = client is not None and (client.status != "running" or "Cancelled" in type(exc).__name__
                                       or type(exc).__name__ == "CommClosedError")
        if lost:
            address = getattr(getattr(client, "scheduler", None), "address", "")
            raise SchedulerLost(f"the Dask scheduler {address} went away during the sweep ({type(exc).__name__})") \
                from None
        if not isinstance(exc, Exception) or type(exc).__name__ == "BrokenProcessPool":
            raise  # a pool worker killed (the system's OOM killer, a signal): the pool is gone, the command stops
        for m in task.todo:
            stats.failed.append((task.gap_mm, m, f"worker failed: {type(exc).__name__}: {exc}"))
        return
    collect(res)
