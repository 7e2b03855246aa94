"""``pipeline.py tables``: the static FEA tables over an air-gap x MMF grid (resumable), with their figures."""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import threading
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor

from tqdm import tqdm

from fem.driver import materials_for, solve_point
from fem.export import export_problem
from fem.figures import field, flux_vs_current, force_against_spring, force_vs_gap, geometry_mesh
from fem.grids import GRIDS, Grid, GridError, work_estimate
from fem.io import load_grid_file, write_tables
from fem.sweep import SchedulerLost, process_pool, stop_pool, sweep
from fem.tables import build_dataset
from lpm.atomic import remove_stale_temporaries, save_figure
from lpm.published import MAGNETS

from .common import connect, emit, parse_points, refuse_plunger_options, writable_dir
from .config import Config, family_geometry, load_config
from .errors import Interrupted, Stopped, UsageError
from .parsers import DEFAULT_FIELD_POINTS
from .plunger import tables_command
from .ranges import check

__all__ = ["command", "make_tables", "Interrupted"]


def _field_task(name, geom, cfg, mats, g, m, out, vtu, with_mesh) -> dict:
    """Solve one field point and write its figure (or VTU export); returns {name: path}.  Runs in a worker."""
    res, sol, model = solve_point(geom, g * 1e-3, m, cfg.actuator.mesh, cfg.solver, mats)
    stem = f"field_{name}_{g:g}mm_{m:g}At"
    if vtu:
        export_problem(os.path.join(out, stem), model, sol, geom, dataclasses.asdict(res))
        return {stem: os.path.join(out, stem)}
    files = {stem: os.path.join(out, stem + ".png")}
    save_figure(field(model, sol), files[stem])
    if with_mesh:
        mp = os.path.join(out, f"mesh_{name}_{g:g}mm.png")
        save_figure(geometry_mesh(model), mp)
        files[os.path.basename(mp)] = mp
    return files


def _magnet_tables_task(name, geom, cfg, mats, grid, pts, stats, out, want_dataset) -> tuple:
    """Build one magnet's table from its swept points, write it, draw its figures.  Runs in a worker.

    Returns (files, mesh node range, geometry hash, the Dataset if ``want_dataset``): with ``want_dataset``
    false the caller never needs xarray (its import and first Dataset cost ~1 s, which the worker server
    paid once when it started).
    """
    ds = build_dataset(name, geom, cfg.actuator.mesh, cfg.solver, mats, grid, pts, stats)
    files = write_tables(ds, out)
    for fn, fig in ((f"fea_{name}_force_vs_gap.png", force_vs_gap), (f"fea_{name}_flux_vs_current.png",
                                                                      flux_vs_current),
                    (f"fea_{name}_force_vs_spring.png", force_against_spring)):
        files[fn] = os.path.join(out, fn)
        save_figure(fig(ds), files[fn])
    nodes = [int(ds.mesh_nodes.min()), int(ds.mesh_nodes.max())]
    return files, nodes, ds.attrs["geometry_hash"], ds if want_dataset else None


def _pool_pays(grid, n_field: int, n_magnets: int) -> bool:
    """Whether the serial work is worth handing to worker processes (the two cores halve it at best).

    Estimated from this machine's costs (:func:`fem.grids.work_estimate`), ~0.5 s per field figure (solve
    and draw) and ~0.5 s per magnet for its table and figures; the workers cost ~0.6 s before they take
    work when ``pipeline.py`` started their server with the command (its imports overlap the command's
    own), more the first time in a process that did not.
    """
    serial_s = work_estimate(grid, n_magnets).serial_s + n_magnets * (0.5 * n_field + 0.5)
    return serial_s / 2 > 0.6


class _Inline:
    """The executor when there is no process pool: runs each task at once (a finished future)."""

    def submit(self, fn: Callable, *args, **kw):
        fut = Future()
        fut.set_result(fn(*args, **kw))
        return fut


def _magnet_summary(stats, nodes, geometry_hash, files) -> dict:
    """Return one magnet's part of the tables summary (what its sweep did, its mesh, its files)."""
    return {"points": stats.points, "computed": stats.computed, "reused": stats.reused,
            "discarded_cache_entries": len(stats.discarded), "unconverged": [list(p) for p in stats.unconverged],
            "failed": [list(p) for p in stats.failed], "wall_time_s": round(stats.wall_time_s, 3),
            "solve_time_s": round(stats.solve_time_s, 3), "mesh_nodes": nodes, "geometry_hash": geometry_hash,
            "files": files}


def make_tables(cfg: Config, grid: Grid, out: str, materials: dict, *, workers: int = 1, client=None,
                scheduler: str = "", field_points: Sequence[tuple[float, float]] = (), vtu: bool = False,
                quiet: bool = True, serial_if_small: bool = False, pool=None, want_datasets: bool = True):
    """Sweep ``grid`` for each magnet into the cache of ``out``; write the tables and figures.

    ``materials``: magnet -> region curves.  ``serial_if_small``: run in this process when the work would not
    pay for starting the workers (:func:`_pool_pays`).  With local worker processes one pool takes everything:
    the field figures first (they do not depend on the sweep), then both magnets' gap sweeps side by side
    (one thread each feeds the pool, so the second magnet does not wait for the first one's last gap),
    then each magnet's table (built, written and drawn by one task) as soon as its sweep is done.  ``pool``: a
    process pool of ``workers`` processes owned by the caller (``run`` keeps it for its later stages); it is
    stopped here only on Ctrl-C.

    Returns (summary, {magnet: Dataset, or None without ``want_datasets``}).  Raises :class:`Interrupted` on
    Ctrl-C (finished points kept).
    """
    mats = materials
    cache = os.path.join(out, ".cache", "fea")
    summary = {"grid": grid.name, "points_per_magnet": grid.size, "executor": "", "magnets": {}}
    owned = pool is None
    if owned and serial_if_small and workers > 1 and not _pool_pays(grid, len(field_points), len(mats)):
        workers = 1  # the workers would cost more than they save
    summary["executor"] = f"dask {scheduler}" if client else ("serial" if workers == 1 else f"{workers} processes")
    if client is not None:
        pool = None
    elif owned and workers > 1:
        pool = process_pool(workers)
    tasks = pool or _Inline()
    threads = ThreadPoolExecutor(len(mats)) if pool is not None else None
    cancelled = threading.Event()
    try:
        points = list(field_points)
        field_futs = {name: [tasks.submit(_field_task, name, cfg.actuator.magnet(name), cfg, mats[name], g, m, out,
                                          vtu, k == 0) for k, (g, m) in enumerate(points)] for name in mats}

        def one_magnet(k: int, name: str):
            geom = cfg.actuator.magnet(name)
            with tqdm(total=grid.size, desc=f"FEA {name}", unit="pt", disable=quiet, file=sys.stderr,
                      position=k) as bar:
                stats, pts = sweep(geom, cfg.actuator.mesh, cfg.solver, mats[name], grid, cache, workers=workers,
                                   client=client, progress=bar.update, pool=pool, cancel=cancelled)
                bar.update(grid.size - bar.n)
            if cancelled.is_set():  # Ctrl-C while this thread's sweep ran: write nothing
                raise KeyboardInterrupt
            return stats, tasks.submit(_magnet_tables_task, name, geom, cfg, mats[name], grid, pts, stats, out,
                                       want_datasets)

        if threads is None:
            done = {name: one_magnet(k, name) for k, name in enumerate(mats)}
        else:
            futs = {name: threads.submit(one_magnet, k, name) for k, name in enumerate(mats)}
            done = {name: f.result() for name, f in futs.items()}
        datasets = {}
        for name, (stats, table_fut) in done.items():
            for msg in stats.discarded:
                print(f"warning: {msg}; recomputed", file=sys.stderr)
            files, nodes, geometry_hash, datasets[name] = table_fut.result()
            for f in field_futs[name]:
                files.update(f.result())
            summary["magnets"][name] = _magnet_summary(stats, nodes, geometry_hash, files)
    except SchedulerLost as exc:  # stop here: the tables would need the points the cluster took with it
        raise Stopped(str(exc), cache) from None
    except KeyboardInterrupt:
        cancelled.set()
        if pool is not None and not owned:  # the caller's pool: its queued and running tasks end here too
            stop_pool(pool)
            remove_stale_temporaries(out)
        raise Interrupted(cache) from None
    finally:
        if pool is not None and owned:
            stop_pool(pool)
            remove_stale_temporaries(out)  # a worker stopped while drawing a figure may leave its temporary
        if threads is not None:  # their sweeps end with the pool; wait, so nothing is written after this
            threads.shutdown(wait=True, cancel_futures=True)
    return summary, datasets


def _check_work(grid, n_magnets: int, workers: int, max_points: int, cluster: bool) -> None:
    """Refuse a grid above ``max_points`` per magnet before any work; announce a long sweep on stderr."""
    est = work_estimate(grid, n_magnets, workers)
    cost = (f"~{est.wall_s / 60:.0f} min on {workers} local worker(s) and ~{est.cache_bytes / 1e9:.1f} GB of cache"
            if est.wall_s >= 60 else f"~{est.wall_s:.0f} s")
    if grid.size > max_points:
        raise UsageError(f"grid {grid.name!r}: {grid.size} points per magnet exceed --max-points {max_points} "
                         f"({cost}); raise --max-points to run it")
    if est.wall_s >= 300 and not cluster:
        print(f"tables: {n_magnets} x {grid.size} points, estimated {cost}", file=sys.stderr)


def command(args: argparse.Namespace) -> int:
    """Run ``tables``; exit 1 if a point did not converge, 130 on Ctrl-C."""
    cfg = load_config(args.config)
    geom = family_geometry(args, cfg)
    if geom is not None:
        return tables_command(args, geom)
    refuse_plunger_options(args, "tables", "gaps", "order")
    try:
        grid = load_grid_file(args.grid_file) if args.grid_file else GRIDS[args.grid or "thesis"]
    except GridError as exc:
        raise UsageError(str(exc)) from None
    points = parse_points(DEFAULT_FIELD_POINTS if args.field_points is None else args.field_points)
    if args.workers is not None:
        check("--workers", args.workers, integer=True)
    check("--max-points", args.max_points, integer=True)
    check("--connect-timeout-s", args.connect_timeout_s)
    workers = args.workers or os.cpu_count() or 1
    magnets = list(MAGNETS) if args.magnet in (None, "both") else [args.magnet]
    _check_work(grid, len(magnets), workers, args.max_points, args.scheduler is not None)
    mats = {m: materials_for(cfg.actuator.magnet(m), cfg.materials_dir) for m in magnets}
    client = connect(args.scheduler, args.connect_timeout_s, args.verbose) if args.scheduler else None
    try:
        out = writable_dir(args.out)
        quiet = args.json or args.quiet or not sys.stderr.isatty()
        summary, _ = make_tables(cfg, grid, out, mats, workers=workers, client=client, scheduler=args.scheduler,
                                 field_points=points, vtu=args.vtu, quiet=quiet, serial_if_small=args.workers is None,
                                 want_datasets=False)
    finally:  # Interrupted (Ctrl-C, SIGTERM) goes up to clapper_cli.main: one line, exit 130 or 143
        if client is not None:
            client.close()
    bad = any(v["unconverged"] or v["failed"] for v in summary["magnets"].values())
    if emit(summary, args.json):
        for name, v in summary["magnets"].items():
            print(f"{name}: {v['points']} points ({v['computed']} computed, {v['reused']} reused) in "
                  f"{v['wall_time_s']:.1f} s; unconverged {len(v['unconverged'])}, failed {len(v['failed'])}; "
                  f"wrote {v['files']['netcdf']}")
    return 1 if bad else 0
