"""``pipeline.py tables``: the static FEA tables over an air-gap x MMF grid (resumable), with their figures."""

from __future__ import annotations

import dataclasses
import os
import sys

from tqdm import tqdm

from fem.driver import materials_for, solve_point
from fem.export import export_problem
from fem.figures import field, flux_vs_current, force_vs_gap, geometry_mesh
from fem.grids import GRIDS, GridError
from fem.io import load_grid_file, write_tables
from fem.sweep import process_pool, stop_pool, sweep
from fem.tables import build_dataset
from lpm.atomic import save_figure
from lpm.published import MAGNETS

from .common import connect, emit, parse_points, writable_dir
from .config import load_config
from .errors import UsageError
from .ranges import check

__all__ = ["register", "command", "make_tables", "Interrupted"]


class Interrupted(Exception):
    """Ctrl-C during a sweep; the finished points are kept in the cache."""

    def __init__(self, cache: str):
        n = sum(len(fs) for _, _, fs in os.walk(cache)) if os.path.isdir(cache) else 0
        super().__init__(f"interrupted; {n} finished points are kept in {cache}; run the same command to resume")


def _field_files(name, geom, cfg, mats, points, out, vtu) -> dict:
    files = {}
    for g, m in points:
        res, sol, model = solve_point(geom, g * 1e-3, m, cfg.actuator.mesh, cfg.solver, mats)
        stem = f"field_{name}_{g:g}mm_{m:g}At"
        if vtu:
            export_problem(os.path.join(out, stem), model, sol, geom, dataclasses.asdict(res))
            files[stem] = os.path.join(out, stem)
        else:
            save_figure(field(model, sol), os.path.join(out, stem + ".png"))
            files[stem] = os.path.join(out, stem + ".png")
            if (g, m) == points[0]:
                mp = os.path.join(out, f"mesh_{name}_{g:g}mm.png")
                save_figure(geometry_mesh(model), mp)
                files[os.path.basename(mp)] = mp
    return files


def make_tables(cfg, grid, out: str, materials: dict, *, workers: int = 1, client=None, scheduler: str = "",
                field_points=(), vtu: bool = False, quiet: bool = True):
    """Sweep ``grid`` for each magnet into the cache of ``out``; write the tables and figures.

    ``materials``: magnet -> region curves.

    Returns (summary, {magnet: Dataset}).  Raises :class:`Interrupted` on Ctrl-C (finished points kept).
    """
    mats = materials
    cache = os.path.join(out, ".cache", "fea")
    summary = {"grid": grid.name, "points_per_magnet": grid.size, "executor":
               f"dask {scheduler}" if client else ("serial" if workers == 1 else f"{workers} processes"),
               "magnets": {}}
    datasets = {}
    pool = process_pool(workers) if client is None and workers > 1 else None
    try:
        for name in mats:
            geom = cfg.actuator.magnet(name)
            with tqdm(total=grid.size, desc=f"FEA {name}", unit="pt", disable=quiet, file=sys.stderr) as bar:
                stats, points = sweep(geom, cfg.actuator.mesh, cfg.solver, mats[name], grid, cache, workers=workers,
                                      client=client, progress=bar.update, pool=pool)
                bar.update(grid.size - bar.n)
            for msg in stats.discarded:
                print(f"warning: {msg}; recomputed", file=sys.stderr)
            ds = build_dataset(name, geom, cfg.actuator.mesh, cfg.solver, mats[name], grid, points, stats)
            datasets[name] = ds
            files = write_tables(ds, out)
            for fn, fig in ((f"fea_{name}_force_vs_gap.png", force_vs_gap), (f"fea_{name}_flux_vs_current.png",
                                                                              flux_vs_current)):
                save_figure(fig(ds), os.path.join(out, fn))
                files[fn] = os.path.join(out, fn)
            files.update(_field_files(name, geom, cfg, mats[name], list(field_points), out, vtu))
            summary["magnets"][name] = {
                "points": stats.points, "computed": stats.computed, "reused": stats.reused,
                "discarded_cache_entries": len(stats.discarded),
                "unconverged": [list(p) for p in stats.unconverged],
                "failed": [list(p) for p in stats.failed], "wall_time_s": round(stats.wall_time_s, 3),
                "solve_time_s": round(stats.solve_time_s, 3),
                "mesh_nodes": [int(ds.mesh_nodes.min()), int(ds.mesh_nodes.max())],
                "geometry_hash": ds.attrs["geometry_hash"], "files": files,
            }
    except KeyboardInterrupt:
        raise Interrupted(cache) from None
    finally:
        if pool is not None:
            stop_pool(pool)
    return summary, datasets


def command(args) -> int:
    """Run ``tables``; exit 1 if a point did not converge, 130 on Ctrl-C."""
    cfg = load_config(args.config)
    try:
        grid = load_grid_file(args.grid_file) if args.grid_file else GRIDS[args.grid]
    except GridError as exc:
        raise UsageError(str(exc)) from None
    points = parse_points(args.field_points)
    if args.workers is not None:
        check("--workers", args.workers, integer=True)
    check("--connect-timeout-s", args.connect_timeout_s)
    workers = args.workers or os.cpu_count() or 1
    magnets = list(MAGNETS) if args.magnet == "both" else [args.magnet]
    mats = {m: materials_for(cfg.actuator.magnet(m), cfg.materials_dir) for m in magnets}
    client = connect(args.scheduler, args.connect_timeout_s) if args.scheduler else None
    try:
        out = writable_dir(args.out)
        summary, _ = make_tables(cfg, grid, out, mats, workers=workers, client=client, scheduler=args.scheduler,
                                 field_points=points, vtu=args.vtu, quiet=args.json or not sys.stderr.isatty())
    except Interrupted as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 130
    finally:
        if client is not None:
            client.close()
    bad = any(v["unconverged"] or v["failed"] for v in summary["magnets"].values())
    if emit(summary, args.json):
        for name, v in summary["magnets"].items():
            print(f"{name}: {v['points']} points ({v['computed']} computed, {v['reused']} reused) in "
                  f"{v['wall_time_s']:.1f} s; unconverged {len(v['unconverged'])}, failed {len(v['failed'])}; "
                  f"wrote {v['files']['netcdf']}")
    return 1 if bad else 0


def register(sub) -> None:
    """Add the ``tables`` subcommand."""
    t = sub.add_parser("tables", help="regenerate the static FEA tables over an air-gap x MMF grid")
    t.add_argument("--magnet", choices=["opener", "closer", "both"], default="both")
    g = t.add_mutually_exclusive_group()
    g.add_argument("--grid", choices=sorted(GRIDS), default="thesis")
    g.add_argument("--grid-file", help="TOML with arrays gap_mm = [...] and mmf_At = [...]")
    t.add_argument("--config", help="TOML config file")
    t.add_argument("--workers", type=int, help="local worker processes (default: all cores; 1 = in process)")
    t.add_argument("--scheduler", help="Dask scheduler address tcp://HOST:PORT (runs the tasks there)")
    t.add_argument("--connect-timeout-s", type=float, default=10.0, help="how long to try the scheduler")
    t.add_argument("--out", default="out")
    t.add_argument("--field-points", default="0.49:1000,1.98:1000",
                   help="GAP_MM:MMF_AT,... points whose flux lines and |B| are plotted ('' for none)")
    t.add_argument("--vtu", action="store_true", help="also export VTU + problem.json of the field points")
    t.add_argument("--json", action="store_true", help="print a JSON summary; no progress bar")
    t.set_defaults(func=command)
