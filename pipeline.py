"""Command line of the hinged-actuator toolchain.

    python pipeline.py static --magnet opener --gap-mm 0.5 --mmf-At 1000 --json
    python pipeline.py calibrate [--fit]
    python pipeline.py tables [--magnet both] [--grid thesis | --grid-file FILE] [--workers N] [--scheduler ADDR]
    python pipeline.py simulate [--model DIR] [--cycles N] [--evo-bar random:1:5] [--controller flatness] --json
    python pipeline.py run [--config FILE] [--quick] [--out DIR]

Every user error ends in one line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
import tempfile
import time
import tomllib
from dataclasses import dataclass, field

import numpy as np

from fem.driver import SolverSettings, materials_for, solve_point
from fem.sweep import write_text_atomic
from fem.materials import MaterialError
from geometry import GAP_MAX_M, GAP_MIN_M, Actuator, GeometryError, actuator_from_dict

__all__ = ["Config", "load_config", "main"]


class UsageError(Exception):
    """Bad input from the user: reported as one line, exit status 2."""


@dataclass(frozen=True)
class Config:
    """Everything a run depends on (loaded from TOML; every key has a default).

    Tables: ``[opener]``, ``[closer]`` (geometry, see ``geometry.MagnetGeometry``),
    ``[mesh]`` (``geometry.MeshSettings``), ``[solver]`` (``fem.driver.SolverSettings``)
    and the top-level key ``materials_dir``.
    """

    actuator: Actuator = field(default_factory=Actuator)
    solver: SolverSettings = field(default_factory=SolverSettings)
    materials_dir: str | None = None
    transient: dict = field(default_factory=lambda: dict(TRANSIENT_DEFAULTS))
    simulate: dict = field(default_factory=lambda: dict(SIMULATE_DEFAULTS))


# the run's downstream stages (``[transient]`` and ``[simulate]`` in the config; --quick overrides some)
TRANSIENT_DEFAULTS = {"magnet": "opener", "gaps_mm": [0.50, 0.75, 1.00, 1.50, 2.00], "voltage_V": 42.0,
                      "on_ms": 1.74, "end_ms": 3.5, "scheme": "cn", "dt_us": 10.0}
SIMULATE_DEFAULTS = {"cycles": 200, "evo_bar": "random:1:5", "seed": 0, "supply_V": 42.0, "sensing": "flux",
                     "controller": "flatness"}


def load_config(path: str | None) -> Config:
    """Read a TOML config; unknown keys and bad values raise :class:`UsageError`."""
    if path is None:
        return Config()
    try:
        with open(path, "rb") as fh:
            raw = tomllib.load(fh)
    except OSError as exc:
        raise UsageError(f"config {path}: cannot read ({exc.strerror})") from None
    except tomllib.TOMLDecodeError as exc:
        raise UsageError(f"config {path}: not valid TOML ({exc})") from None
    allowed = {"opener", "closer", "mesh", "solver", "materials_dir", "transient", "simulate"}
    unknown = sorted(set(raw) - allowed)
    if unknown:
        raise UsageError(f"config {path}: unknown key {unknown[0]!r}")
    try:
        act = actuator_from_dict({k: raw[k] for k in ("opener", "closer", "mesh") if k in raw})
    except GeometryError as exc:
        raise UsageError(f"config {path}: {exc}") from None
    solver = SolverSettings()
    s = raw.get("solver", {})
    names = {f.name for f in dataclasses.fields(SolverSettings)}
    for k in s:
        if k not in names:
            raise UsageError(f"config {path}: unknown key 'solver.{k}'")
    solver = dataclasses.replace(solver, **s)
    _check_solver(solver, f"config {path}")
    md = raw.get("materials_dir")
    if md is not None:
        md = os.path.join(os.path.dirname(os.path.abspath(path)), md)
    tr = _section(raw, "transient", TRANSIENT_DEFAULTS, path)
    sm = _section(raw, "simulate", SIMULATE_DEFAULTS, path)
    if tr["magnet"] not in ("opener", "closer") or tr["scheme"] not in ("be", "cn"):
        raise UsageError(f"config {path}: transient.magnet must be opener/closer and transient.scheme be/cn")
    if not tr["gaps_mm"] or any(not isinstance(g, (int, float)) for g in tr["gaps_mm"]):
        raise UsageError(f"config {path}: transient.gaps_mm must be a non-empty list of numbers")
    for k in ("voltage_V", "on_ms", "end_ms", "dt_us"):
        if not tr[k] > 0:
            raise UsageError(f"config {path}: transient.{k} must be positive")
    if not (isinstance(sm["cycles"], int) and sm["cycles"] > 0) or not sm["supply_V"] > 0:
        raise UsageError(f"config {path}: simulate.cycles and simulate.supply_V must be positive")
    if sm["sensing"] not in ("flux", "ideal") or sm["controller"] not in ("flatness", "pi", "lti-linear",
                                                                          "lti-saturable"):
        raise UsageError(f"config {path}: simulate.sensing must be flux/ideal and simulate.controller one of "
                         "flatness, pi, lti-linear, lti-saturable")
    try:
        from lpm.cycle import pressure_sequence

        pressure_sequence(sm["evo_bar"], 1, 0)
    except ValueError as exc:
        raise UsageError(f"config {path}: simulate.evo_bar: {exc}") from None
    return Config(actuator=act, solver=solver, materials_dir=md, transient=tr, simulate=sm)


def _section(raw, name, defaults, path):
    """A config table merged over its defaults; unknown keys and wrong types are errors."""
    sec = raw.get(name, {})
    if not isinstance(sec, dict):
        raise UsageError(f"config {path}: {name!r} must be a table")
    out = dict(defaults)
    for k, v in sec.items():
        if k not in defaults:
            raise UsageError(f"config {path}: unknown key '{name}.{k}'")
        d = defaults[k]
        ok = (isinstance(v, (int, float)) and not isinstance(v, bool)) if isinstance(d, float) else \
            isinstance(v, type(d)) and not (isinstance(v, bool) and not isinstance(d, bool))
        if not ok:
            raise UsageError(f"config {path}: {name}.{k} must be of type {type(d).__name__}")
        out[k] = float(v) if isinstance(d, float) else v
    return out


def _check_solver(s: SolverSettings, where: str):
    if s.boundary not in ("kelvin", "dirichlet"):
        raise UsageError(f"{where}: solver.boundary must be 'kelvin' or 'dirichlet', got {s.boundary!r}")
    if s.element_order not in (1, 2):
        raise UsageError(f"{where}: solver.element_order must be 1 or 2, got {s.element_order!r}")
    if not (isinstance(s.tol, float) and 0 < s.tol < 1e-3):
        raise UsageError(f"{where}: solver.tol must be a float in (0, 1e-3)")


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2
        raise UsageError(f"{self.prog}: {message}")


def _emit(args, summary) -> bool:
    """Keep a command's summary for ``run`` (``args.summary``), print it as JSON with ``--json``; True when
    the command should print its own text lines instead (neither ``silent`` nor ``--json``)."""
    args.summary = summary
    if getattr(args, "silent", False):
        return False
    if args.json:
        print(json.dumps(summary, indent=1, default=float))
        return False
    return True


def _gap_m(gap_mm: float) -> float:
    if not (math.isfinite(gap_mm) and GAP_MIN_M * 1e3 - 1e-12 <= gap_mm <= GAP_MAX_M * 1e3 + 1e-12):
        raise UsageError(f"--gap-mm {gap_mm:g}: the valve gap must lie in [0.02, 8.00] mm")
    return gap_mm * 1e-3


def cmd_static(args) -> int:
    """One nonlinear static solve; prints JSON (or a short line) and optionally exports."""
    cfg = load_config(args.config)
    if not (math.isfinite(args.mmf_At) and args.mmf_At >= 0):
        raise UsageError(f"--mmf-At {args.mmf_At:g}: the MMF must be a non-negative number")
    gap = _gap_m(args.gap_mm)
    if args.mesh_scale <= 0 or not math.isfinite(args.mesh_scale):
        raise UsageError(f"--mesh-scale {args.mesh_scale:g}: must be positive")
    settings = cfg.solver
    if args.boundary:
        settings = dataclasses.replace(settings, boundary=args.boundary)
    if args.element_order:
        settings = dataclasses.replace(settings, element_order=args.element_order)
    geom = cfg.actuator.magnet(args.magnet)
    mesh = dataclasses.replace(cfg.actuator.mesh, scale=cfg.actuator.mesh.scale * args.mesh_scale)
    mats = materials_for(geom, cfg.materials_dir)
    t0 = time.perf_counter()
    res, sol, model = solve_point(geom, gap, args.mmf_At, mesh, settings, mats)
    out = dataclasses.asdict(res)
    out.update(magnet=args.magnet, nodes=model.md.nodes, elements=model.md.elements,
               boundary=settings.boundary, element_order=settings.element_order,
               end_winding_inductance_H=geom.end_winding_inductance_H, gap_layers=model.md.n_layers,
               wall_time_s=time.perf_counter() - t0)
    if args.export:
        from fem.export import export_problem

        export_problem(args.export, model, sol, geom, out)
    if args.json:
        print(json.dumps(out, indent=1))
    else:
        print(f"{args.magnet} gap {args.gap_mm:g} mm, {args.mmf_At:g} A-turns: lambda {res.flux_linkage_Wb:.5f} Wb, "
              f"T {res.torque_Nm:.4f} N m (virtual work {res.torque_virtual_work_Nm:.4f}), "
              f"F_valve {res.force_valve_N:.1f} N, Newton {res.newton_iterations} it, "
              f"residual {res.residual:.1e}, converged {res.converged}")
    return 0 if res.converged else 1


def cmd_calibrate(args) -> int:
    """Evaluate (and with --fit, refit) the default geometry against SPEC §3's targets."""
    import calibrate as C

    cfg = load_config(args.config)
    rows = []
    for name in ("opener", "closer"):
        geom = cfg.actuator.magnet(name)
        if args.fit:
            geom, res = C.calibrate_magnet(geom, cfg.actuator.mesh, verbose=not args.json)
            print(f"# {name}: " + json.dumps({k: getattr(geom, k) for k in C.FITTED}), file=sys.stderr)
        rows += C.evaluate(geom, C.CALIBRATION_POINTS + C.INFORMATIONAL_POINTS, cfg.actuator.mesh,
                           dataclasses.replace(cfg.solver, virtual_work=False))
    cal = [r for r in rows if (r["magnet"], r["gap_mm"], r["current_A"]) in set(C.CALIBRATION_POINTS)]
    summary = {
        "max_abs_flux_error": max(abs(r["flux_error"]) for r in cal),
        "max_abs_force_error": max(abs(r["force_error"]) for r in cal),
        "flux_within_20pct": all(abs(r["flux_error"]) <= 0.20 for r in cal),
        "force_within_35pct": all(abs(r["force_error"]) <= 0.35 for r in cal),
    }
    if args.json:
        print(json.dumps({"points": rows, "summary": summary}, indent=1))
    else:
        print(C.report_rows(rows))
        print(json.dumps(summary))
    return 0


def _parse_points(text: str) -> list[tuple[float, float]]:
    pts = []
    for item in filter(None, (s.strip() for s in text.split(","))):
        try:
            g, m = (float(x) for x in item.split(":"))
        except ValueError:
            raise UsageError(f"--field-points {text!r}: expected GAP_MM:MMF_AT[,GAP_MM:MMF_AT...]") from None
        _gap_m(g)
        if not (math.isfinite(m) and m > 0):
            raise UsageError(f"--field-points {item!r}: the MMF must be positive")
        pts.append((g, m))
    return pts


def _writable_dir(path: str, flag: str = "--out") -> str:
    try:
        os.makedirs(path, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=".probe-", dir=path)
        os.close(fd)
        os.unlink(tmp)
    except OSError as exc:
        raise UsageError(f"{flag} {path}: cannot write there ({exc.strerror or exc})") from None
    return path


def _connect(address: str, timeout_s: float = 10.0):
    """A dask.distributed Client for ``address`` or a one-line UsageError."""
    if not (math.isfinite(timeout_s) and timeout_s > 0):
        raise UsageError(f"--connect-timeout-s {timeout_s:g}: must be positive")
    try:
        from dask.distributed import Client

        return Client(address, timeout=f"{timeout_s}s")
    except (OSError, ValueError, TypeError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise UsageError(f"--scheduler {address}: cannot connect ({msg})") from None


def cmd_tables(args) -> int:
    """Regenerate the static FEA tables over an air-gap x MMF grid (resumable)."""
    from fem import sweep as S
    from fem import tables as T

    cfg = load_config(args.config)
    try:
        grid = S.load_grid_file(args.grid_file) if args.grid_file else S.GRIDS[args.grid]
    except S.GridError as exc:
        raise UsageError(str(exc)) from None
    points = _parse_points(args.field_points)
    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers {args.workers}: must be at least 1")
    workers = args.workers or os.cpu_count() or 1
    magnets = ["opener", "closer"] if args.magnet == "both" else [args.magnet]
    mats = {m: materials_for(cfg.actuator.magnet(m), cfg.materials_dir) for m in magnets}
    client = _connect(args.scheduler, args.connect_timeout_s) if args.scheduler else None
    out = _writable_dir(args.out)
    cache = os.path.join(out, ".cache", "fea")
    summary = {"grid": grid.name, "points_per_magnet": grid.size, "executor":
               f"dask {args.scheduler}" if client else ("serial" if workers == 1 else f"{workers} processes"),
               "magnets": {}}
    quiet = args.json or not sys.stderr.isatty()
    pool = S.process_pool(workers) if client is None and workers > 1 else None
    try:
        for name in magnets:
            geom = cfg.actuator.magnet(name)
            from tqdm import tqdm

            with tqdm(total=grid.size, desc=f"FEA {name}", unit="pt", disable=quiet, file=sys.stderr) as bar:
                def progress(n, bar=bar):
                    bar.update(n)

                stats = S.sweep(geom, cfg.actuator.mesh, cfg.solver, mats[name], grid, cache, workers=workers,
                                client=client, progress=progress, pool=pool)
                bar.update(grid.size - bar.n)
            ds = T.build_dataset(name, geom, cfg.actuator.mesh, cfg.solver, mats[name], grid, cache, stats)
            files = T.write_tables(ds, out)
            for fn, plot in ((f"fea_{name}_force_vs_gap.png", T.plot_force_vs_gap),
                             (f"fea_{name}_flux_vs_current.png", T.plot_flux_vs_current)):
                plot(ds, os.path.join(out, fn))
                files[fn] = os.path.join(out, fn)
            for g, m in points:
                res, sol, model = solve_point(geom, g * 1e-3, m, cfg.actuator.mesh, cfg.solver, mats[name])
                stem = f"field_{name}_{g:g}mm_{m:g}At"
                if args.vtu:
                    from fem.export import export_problem

                    export_problem(os.path.join(out, stem), model, sol, geom, dataclasses.asdict(res))
                    files[stem] = os.path.join(out, stem)
                else:
                    from fem.export import plot_field, plot_geometry_mesh

                    plot_field(model, sol, os.path.join(out, stem + ".png"))
                    files[stem] = os.path.join(out, stem + ".png")
                    if (g, m) == points[0]:
                        mp = os.path.join(out, f"mesh_{name}_{g:g}mm.png")
                        plot_geometry_mesh(model, mp)
                        files[os.path.basename(mp)] = mp
            summary["magnets"][name] = {
                "points": stats.points, "computed": stats.computed, "reused": stats.reused,
                "unconverged": [list(p) for p in stats.unconverged],
                "failed": [list(p) for p in stats.failed], "wall_time_s": round(stats.wall_time_s, 3),
                "solve_time_s": round(stats.solve_time_s, 3),
                "mesh_nodes": [int(ds.mesh_nodes.min()), int(ds.mesh_nodes.max())],
                "geometry_hash": ds.attrs["geometry_hash"], "files": files,
            }
    except KeyboardInterrupt:
        n = sum(len(fs) for _, _, fs in os.walk(cache)) if os.path.isdir(cache) else 0
        print(f"error: interrupted; {n} finished points are kept in {cache}; run the same command to resume",
              file=sys.stderr)
        return 130
    finally:
        if client is not None:
            client.close()
        if pool is not None:
            S.stop_pool(pool)
    bad = any(v["unconverged"] or v["failed"] for v in summary["magnets"].values())
    if _emit(args, summary):
        for name, v in summary["magnets"].items():
            print(f"{name}: {v['points']} points ({v['computed']} computed, {v['reused']} reused) in "
                  f"{v['wall_time_s']:.1f} s; unconverged {len(v['unconverged'])}, failed {len(v['failed'])}; "
                  f"wrote {v['files']['netcdf']}")
    return 1 if bad else 0


def _read_table(directory: str, magnet: str, flag: str = "--tables"):
    from fem.tables import read_tables

    path = os.path.join(directory, f"fea_{magnet}.nc")
    if not os.path.exists(path):
        raise UsageError(f"{flag} {directory}: no fea_{magnet}.nc there (run 'python pipeline.py tables' first)")
    try:
        return read_tables(path)
    except (OSError, ValueError) as exc:
        raise UsageError(f"{path}: not a readable FEA table ({exc})") from None


def cmd_fit(args) -> int:
    """Refit the saturable LPM to the FEA tables; lookup tables, C header, gas-model fit."""
    from fit.saturable_fit import FitError
    from fit.stage import fit_magnet
    from lpm.gas import fit_f1

    magnets = ["opener", "closer"] if args.magnet == "both" else [args.magnet]
    tables = [_read_table(args.tables, m) for m in magnets]
    out = _writable_dir(args.out or args.tables)
    summary = {"magnets": {}}
    for m, ds in zip(magnets, tables):
        try:
            r = fit_magnet(ds, out)
        except FitError as exc:
            raise UsageError(f"fit {m}: {exc}") from None
        summary["magnets"][m] = {k: r[k] for k in ("published_table_B1", "recommended", "lookup")}
        summary["magnets"][m]["fits"] = {k: {kk: v[kk] for kk in ("parameters", "standard_errors", "residuals",
                                                                   "relative_to_published", "fit_region")}
                                         for k, v in r["fits"].items()}
    gas = fit_f1()
    gas_path = os.path.join(out, "gas_f1.json")
    write_text_atomic(gas_path, json.dumps(gas, indent=1))
    summary["gas_f1"] = {k: v for k, v in gas.items() if k not in ("simulated_shape", "lift_grid_m")}
    if _emit(args, summary):
        for m, v in summary["magnets"].items():
            f = v["fits"]["control_region"]
            print(f"{m}: control-region fit {json.dumps(f['parameters'])}; lambda rms "
                  f"{f['residuals']['lambda_rms_Wb']:.2e} Wb; wrote {out}/lpm_{m}.json, lookup_{m}.nc, fluxdat_{m}.h")
        print(f"gas f1: c = {gas['c1']:.4g}, {gas['c2_per_m']:.4g} 1/m, {gas['c3_per_m2']:.4g} 1/m^2 "
              f"(Table B.2: 0.997, 31.875, -11437.5)")
    return 0


def cmd_validate(args) -> int:
    """Measured (or example) forces vs the FEA tables and the LPM."""
    import csv as _csv

    from fit.stage import fea_force_interpolant, load_identified
    from fit.validate import DataError, compare, example_path, plot_error_map, read_force_csv
    from lpm.saturable import force as lpm_force

    cfg = load_config(args.config)
    measured = args.measured or example_path()
    turns = {m: cfg.actuator.magnet(m).turns for m in ("opener", "closer")}
    try:
        pts = read_force_csv(measured, args.magnet, turns)
    except DataError as exc:
        raise UsageError(str(exc)) from None
    mags = sorted(set(pts["magnet"].tolist()))
    tables = {m: _read_table(args.tables, m) for m in mags} if not args.solve else {}
    out = _writable_dir(args.out or args.tables)
    fea = np.full(pts["force_N"].size, np.nan)
    lpm = np.full(pts["force_N"].size, np.nan)
    lpm_source = {}
    for m in mags:
        sel = pts["magnet"] == m
        p, lpm_source[m] = load_identified(args.tables, m)
        lpm[sel] = lpm_force(p, pts["gap_mm"][sel] * 1e-3, pts["current_A"][sel])
        if args.solve:
            geom = cfg.actuator.magnet(m)
            mats = materials_for(geom, cfg.materials_dir)
            for k in np.nonzero(sel)[0]:
                res, _, _ = solve_point(geom, pts["gap_mm"][k] * 1e-3, pts["current_A"][k] * geom.turns,
                                        cfg.actuator.mesh, dataclasses.replace(cfg.solver, virtual_work=False), mats)
                fea[k] = res.force_valve_N if res.converged else np.nan
        else:
            fea[sel] = fea_force_interpolant(tables[m])(pts["gap_mm"][sel] * 1e-3, pts["current_A"][sel])
    rows, stats = compare(pts, fea, lpm)
    stem = os.path.splitext(os.path.basename(measured))[0]
    csv_path = os.path.join(out, f"validation_{stem}.csv")
    png_path = os.path.join(out, f"validation_{stem}.png")
    with open(csv_path + ".tmp", "w", newline="") as fh:
        w = _csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    plot_error_map(rows, png_path + ".tmp.png")
    os.replace(csv_path + ".tmp", csv_path)
    os.replace(png_path + ".tmp.png", png_path)
    summary = {"measured": measured, "points": len(rows), "magnets": mags,
               "fea_source": "new static solves (--solve)" if args.solve else "FEA tables, monotone interpolation",
               "lpm_source": lpm_source, "statistics": stats, "files": {"csv": csv_path, "error_map": png_path}}
    if _emit(args, summary):
        for w in ("fea", "lpm"):
            a = stats[w]["all"]
            print(f"{w.upper()}: {a['n']} points, RMS {a['rms_abs_N']:.1f} N, max {a['max_abs_N']:.1f} N, "
                  f"RMS rel {a['rms_rel']:.3f}")
        print(f"wrote {csv_path} and {png_path}")
    return 0


def cmd_identify_mechanics(args) -> int:
    """Grey-box identification of m, b, F_v from free-release records (k given)."""
    from fit.mechanics import identify_mechanics, read_release_csv
    from fit.validate import DataError

    if not (math.isfinite(args.k_N_per_m) and args.k_N_per_m > 0):
        raise UsageError(f"--k-N-per-m {args.k_N_per_m:g}: must be positive")
    try:
        recs = read_release_csv(args.data)
        r = identify_mechanics(recs, args.k_N_per_m)
    except DataError as exc:
        raise UsageError(str(exc) if str(exc).startswith(args.data) else f"{args.data}: {exc}") from None
    except RuntimeError as exc:
        raise UsageError(f"{args.data}: {exc}") from None
    if args.json:
        print(json.dumps(r, indent=1))
    else:
        p = r["parameters"]
        print(f"m {p['m_kg']:.4f} kg, b {p['b_N_s_per_m']:.3f} N s/m, F_v {p['F_v_N']:.2f} N "
              f"(k {p['k_N_per_m']:.0f} N/m given); fit {r['fit_percent']:.1f} % on the {r['held_out']}")
    return 0


def _transient_case(cfg, magnet, gap_mm, waveform, dt_s, theta, out):
    """One transient comparison; writes the time series (netCDF) and a PNG; returns the JSON summary."""
    import xarray as xr

    from fem.driver import magnet_model
    from fem.sweep import publish
    from fem.transient import compare_case

    geom = cfg.actuator.magnet(magnet)
    settings = dataclasses.replace(cfg.solver, element_order=1)
    model = magnet_model(geom, gap_mm * 1e-3, cfg.actuator.mesh, settings, materials_for(geom, cfg.materials_dir))
    r = compare_case(model, geom, magnet, waveform, dt_s=dt_s, theta=theta)
    tr = r.pop("_traces")
    fea = tr["fea"]
    stem = os.path.join(out, f"transient_{magnet}_{gap_mm:.2f}mm")
    ds = xr.Dataset({"voltage_V": ("t_s", fea.v_V, {"units": "V"}), "current_A": ("t_s", fea.i_A, {"units": "A"}),
                     "flux_linkage_Wb": ("t_s", fea.lambda_Wb, {"units": "Wb"}),
                     "torque_Nm": ("t_s", fea.torque_Nm, {"units": "N m"}),
                     "force_valve_N": ("t_s", fea.force_valve_N, {"units": "N"}),
                     "eddy_power_W": ("t_s", fea.eddy_power_W, {"units": "W"})},
                    coords={"t_s": ("t_s", fea.t_s, {"units": "s"})},
                    attrs={"magnet": magnet, "gap_mm": gap_mm, "waveform": waveform.label, "scheme": r["scheme"],
                           "dt_s": dt_s, "summary_json": json.dumps(r)})
    ds.to_netcdf(stem + ".nc.tmp", engine="h5netcdf")
    publish(stem + ".nc.tmp", stem + ".nc")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(11, 4), dpi=110)
    ax[0].plot(fea.t_s * 1e3, fea.i_A, "k", label="transient FEA")
    for k, st in (("hybrid", "--"), ("lpm", ":"), ("hybrid_eddy", "-.")):
        ax[0].plot(tr[k]["t"] * 1e3, tr[k]["i"], st, label=k)
        ax[1].plot(tr[k]["t"] * 1e3, tr[k]["F"], st, label=k)
    ax[1].plot(fea.t_s * 1e3, fea.force_valve_N, "k", label="transient FEA")
    ax[0].set_ylabel("current [A]")
    ax[1].set_ylabel("valve force [N]")
    for a in ax:
        a.set_xlabel("t [ms]")
        a.grid(alpha=0.3)
        a.legend(fontsize=7)
    fig.suptitle(f"{magnet}, gap {gap_mm:g} mm: {waveform.label}")
    fig.tight_layout()
    fig.savefig(stem + ".png")
    plt.close(fig)
    r["files"] = {"netcdf": stem + ".nc", "png": stem + ".png"}
    flat = {"peak_current_A": r["fea"]["peak_current_A"], "peak_force_valve_N": r["fea"]["peak_force_valve_N"],
            "time_to_peak_current_s": r["fea"]["time_to_peak_current_s"], "eddy_loss_J": r["fea"]["eddy_loss_J"],
            "energy_balance_error": r["fea"]["energy_balance_error"]}
    return {**flat, **r}


def _transient_job(job):
    cfg, magnet, gap_mm, waveform, dt_s, theta, out = job
    return _transient_case(cfg, magnet, gap_mm, waveform, dt_s, theta, out)


def cmd_transient(args) -> int:
    """Transient eddy-current FEA of a voltage-driven coil at a fixed gap, vs the hybrid and analytic LPMs."""
    from fem.transient import WaveformError, constant_waveform, read_waveform, thesis_waveform

    cfg = load_config(args.config)
    if not (math.isfinite(args.dt_us) and args.dt_us > 0):
        raise UsageError(f"--dt-us {args.dt_us:g}: the time step must be positive")
    if not (math.isfinite(args.on_ms) and args.on_ms > 0):
        raise UsageError(f"--on-ms {args.on_ms:g}: must be positive")
    if args.waveform:
        try:
            wf = read_waveform(args.waveform)
        except WaveformError as exc:
            raise UsageError(str(exc)) from None
    elif args.constant:
        wf = constant_waveform(args.voltage_V, args.end_ms * 1e-3)
    else:
        wf = thesis_waveform(args.voltage_V, args.on_ms * 1e-3, args.end_ms * 1e-3)
    theta = 0.5 if args.scheme == "cn" else 1.0
    if getattr(args, "gaps", None):
        gaps, magnet = list(args.gaps), args.magnet or "opener"
    elif args.thesis_gaps:
        gaps, magnet = [0.50, 0.75, 1.00, 1.50, 2.00], args.magnet or "opener"
    else:
        if args.gap_mm is None:
            raise UsageError("transient: give --gap-mm G or --thesis-gaps")
        gaps, magnet = [args.gap_mm], args.magnet or "opener"
    for g in gaps:
        _gap_m(g)
    out = _writable_dir(args.out)
    jobs = [(cfg, magnet, g, wf, args.dt_us * 1e-6, theta, out) for g in gaps]
    if len(jobs) > 1 and (args.workers or os.cpu_count() or 1) > 1:
        from fem.sweep import process_pool

        with process_pool(min(args.workers or os.cpu_count() or 1, len(jobs))) as pool:
            results = list(pool.map(_transient_job, jobs))
    else:
        results = [_transient_job(j) for j in jobs]
    summary = results[0] if len(results) == 1 else {"magnet": magnet, "cases": results}
    if args.thesis_gaps or len(results) > 1:
        lines = ["| gap mm | FEA peak i A | hybrid | LPM | FEA peak F N | hybrid | LPM | eddy loss mJ | energy balance |",
                 "|---|---|---|---|---|---|---|---|---|"]
        for r in results:
            lines.append(f"| {r['gap_mm']:.2f} | {r['peak_current_A']:.3f} | "
                         f"{r['hybrid']['relative_to_fea']['peak_current_A']:+.1%} | "
                         f"{r['lpm']['relative_to_fea']['peak_current_A']:+.1%} | {r['peak_force_valve_N']:.1f} | "
                         f"{r['hybrid']['relative_to_fea']['peak_force_valve_N']:+.1%} | "
                         f"{r['lpm']['relative_to_fea']['peak_force_valve_N']:+.1%} | "
                         f"{r['eddy_loss_J'] * 1e3:.2f} | {r['energy_balance_error']:.1e} |")
        lines += ["", "Thesis (0.50 mm): hybrid +14 % peak current, LPM -15 % peak force."]
        tp = os.path.join(out, f"transient_{magnet}_thesis_gaps.md")
        with open(tp, "w") as fh:
            fh.write("\n".join(lines) + "\n")
        summary["table"] = tp
    if _emit(args, summary):
        for r in results:
            print(f"{magnet} {r['gap_mm']:.2f} mm: peak i {r['peak_current_A']:.3f} A (hybrid "
                  f"{r['hybrid']['relative_to_fea']['peak_current_A']:+.1%}, LPM "
                  f"{r['lpm']['relative_to_fea']['peak_current_A']:+.1%}), peak F {r['peak_force_valve_N']:.1f} N "
                  f"(LPM {r['lpm']['relative_to_fea']['peak_force_valve_N']:+.1%}), eddy loss "
                  f"{r['eddy_loss_J'] * 1e3:.2f} mJ, energy balance {r['energy_balance_error']:.1e}")
    return 0


def cmd_simulate(args) -> int:
    """Controller simulation on the identified (or published) model: cycles, statistics, figures."""
    from lpm.cycle import SimConfig
    from lpm.simulate import ModelError, run_simulation, thesis_comparison

    if not (isinstance(args.cycles, int) and args.cycles > 0):
        raise UsageError(f"--cycles {args.cycles}: must be a positive integer")
    for flag, val in (("--supply-V", args.supply_V), ("--stiffness-scale", args.stiffness_scale),
                      ("--damping-scale", args.damping_scale)):
        if not (math.isfinite(val) and val > 0):
            raise UsageError(f"{flag} {val:g}: must be positive")
    if not (math.isfinite(args.rpm) and args.rpm >= 0):
        raise UsageError(f"--rpm {args.rpm:g}: must be zero (fixed volume) or positive")
    out = _writable_dir(args.out)
    try:
        if args.thesis_comparison:
            res = thesis_comparison(args.model)
            path = os.path.join(out, "simulate_thesis_comparison.md")
            write_text_atomic(path, res["markdown"])
            res["files"] = {"table": path}
            if _emit(args, res):
                print(res["markdown"])
            return 0
        from lpm.cycle import pressure_sequence

        try:
            pressure_sequence(args.evo_bar, 1, 0)
        except ValueError as exc:
            raise UsageError(f"--evo-bar: {exc}") from None
        for flag, val in (("--current-noise-A", args.current_noise_A), ("--flux-noise-Wb", args.flux_noise_Wb),
                          ("--flux-drift-Wb-per-s", args.flux_drift_Wb_per_s)):
            if not (math.isfinite(val) and val >= 0):
                raise UsageError(f"{flag} {val:g}: must be zero or positive")
        if args.eddy_R_ohm is not None and not (math.isfinite(args.eddy_R_ohm) and args.eddy_R_ohm > 0):
            raise UsageError(f"--eddy-R-ohm {args.eddy_R_ohm:g}: must be positive")
        if not 0 <= args.adc_bits <= 24:
            raise UsageError(f"--adc-bits {args.adc_bits}: use 0 (none) to 24")
        cfg = SimConfig(supply_V=args.supply_V, controller=args.controller, sensing=args.sensing, seed=args.seed,
                        current_noise_A=args.current_noise_A, flux_noise_Wb=args.flux_noise_Wb,
                        flux_drift_Wb_per_s=args.flux_drift_Wb_per_s, adc_bits=args.adc_bits)
        t0 = time.perf_counter()
        doc = run_simulation(cfg, args.cycles, args.evo_bar, model_dir=args.model, rpm=args.rpm,
                             stiffness_scale=args.stiffness_scale, damping_scale=args.damping_scale, out_dir=out,
                             progress=not (args.json or getattr(args, "silent", False)),
                             initialise=getattr(args, "initialise", False),
                             lever_convention=getattr(args, "lever_convention", "energy"),
                             eddy_R_ohm=getattr(args, "eddy_R_ohm", None))
    except ModelError as exc:
        raise UsageError(str(exc)) from None
    doc["config"]["wall_time_s"] = round(time.perf_counter() - t0, 2)
    path = os.path.join(out, "simulate.json")
    write_text_atomic(path, json.dumps(doc, indent=1, default=float))
    doc.setdefault("files", {})["json"] = path
    if _emit(args, doc):
        for m, s in doc["summary"].items():
            iv = s["impact_velocity_m_per_s"]
            t98 = s["transition_98_s"]
            print(f"{m}: landed {s['landed_fraction']:.1%}, impact velocity mean {iv['mean']:.3f} / max "
                  f"{iv['max']:.3f} m/s, 98-98 transition mean {t98['mean'] * 1e3:.2f} ms, peak current max "
                  f"{s['peak_current_A']['max']:.1f} A")
        print(f"wrote {path} in {doc['config']['wall_time_s']:.1f} s")
    return 0


def _stage_hash(*parts) -> str:
    import hashlib

    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()[:16]


def _file_digest(path: str) -> str:
    import hashlib

    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()[:16]


class _Stages:
    """Stage records in ``OUT/.stages.json``: inputs hash, outputs, wall time; a stage whose
    inputs hash is unchanged and whose outputs all exist is not run again."""

    def __init__(self, out: str):
        self.path = os.path.join(out, ".stages.json")
        try:
            with open(self.path) as fh:
                self.done = json.load(fh)
        except (OSError, ValueError):
            self.done = {}
        self.ran: dict[str, str] = {}

    def run(self, name: str, inputs: str, fn):
        rec = self.done.get(name)
        if rec and rec["inputs"] == inputs and all(os.path.exists(p) for p in rec["outputs"]):
            self.ran[name] = "cached"
            return rec
        t0 = time.perf_counter()
        outputs, info = fn()
        rec = {"inputs": inputs, "outputs": outputs, "info": info, "wall_time_s": round(time.perf_counter() - t0, 2)}
        self.done[name] = rec
        self.ran[name] = "ran"
        write_text_atomic(self.path, json.dumps(self.done, indent=1))
        return rec


def cmd_run(args) -> int:
    """Main job: geometry -> meshes -> FEA tables -> fits and lookup tables -> validation -> report.

    Each stage is skipped when its inputs are unchanged (see :class:`_Stages`);
    a failing stage stops the run and leaves the earlier stages' results intact.
    """
    from fem import sweep as S
    from fem.driver import materials_for as mats_for
    from fem.sweep import _materials_digest
    from fit.validate import example_path
    from geometry import as_dict

    t_start = time.perf_counter()
    cfg = load_config(args.config)
    out = _writable_dir(args.out)
    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers {args.workers}: must be at least 1")
    grid = S.GRIDS["quick" if args.quick else "thesis"]
    stages = _Stages(out)
    fea_inputs = _stage_hash(
        {m: as_dict(cfg.actuator.magnet(m)) for m in ("opener", "closer")}, as_dict(cfg.actuator.mesh),
        dataclasses.asdict(cfg.solver),
        {m: _materials_digest(mats_for(cfg.actuator.magnet(m), cfg.materials_dir)) for m in ("opener", "closer")},
        dataclasses.asdict(grid))

    def tables():
        ns = argparse.Namespace(config=args.config, grid=grid.name, grid_file=None, field_points="0.49:1000,1.98:1000"
                                if not args.quick else "0.5:500", workers=args.workers, scheduler=args.scheduler,
                                connect_timeout_s=10.0, out=out, vtu=False, json=True, magnet="both", silent=True)
        rc = cmd_tables(ns)
        if rc != 0:
            raise UsageError("stage tables: some points did not converge (see the table's 'converged')")
        files = [f for v in ns.summary["magnets"].values() for f in v["files"].values()]
        return files, ns.summary

    rec_t = stages.run("tables", fea_inputs, tables)
    fea_files = [os.path.join(out, f"fea_{m}.nc") for m in ("opener", "closer")]
    fit_inputs = _stage_hash([_file_digest(f) for f in fea_files])

    def fits():
        ns = argparse.Namespace(tables=out, out=out, magnet="both", json=True, silent=True)
        cmd_fit(ns)
        files = [f for v in ns.summary["magnets"].values() for f in v["lookup"]["files"].values()]
        return files + [os.path.join(out, "gas_f1.json")], ns.summary

    rec_f = stages.run("fit", fit_inputs, fits)
    lpm_files = [os.path.join(out, f"lpm_{m}.json") for m in ("opener", "closer")]
    val_inputs = _stage_hash([_file_digest(f) for f in fea_files + lpm_files + [example_path()]])

    def validate():
        ns = argparse.Namespace(measured=None, magnet=None, tables=out, config=args.config, solve=False, out=out,
                                json=True, silent=True)
        cmd_validate(ns)
        return list(ns.summary["files"].values()), ns.summary

    rec_v = stages.run("validate", val_inputs, validate)
    tcfg = dict(cfg.transient)
    if args.quick:
        tcfg.update(gaps_mm=[tcfg["gaps_mm"][0]], dt_us=max(tcfg["dt_us"], 20.0))
    tr_inputs = _stage_hash(fea_inputs, tcfg)

    def transient():
        ns = argparse.Namespace(config=args.config, magnet=tcfg["magnet"], gap_mm=None, thesis_gaps=False,
                                gaps=tcfg["gaps_mm"], voltage_V=tcfg["voltage_V"], on_ms=tcfg["on_ms"],
                                end_ms=tcfg["end_ms"], constant=False, waveform=None, scheme=tcfg["scheme"],
                                dt_us=tcfg["dt_us"], workers=args.workers, out=out, json=True, silent=True)
        cmd_transient(ns)
        cases = ns.summary["cases"] if "cases" in ns.summary else [ns.summary]
        info = {"magnet": tcfg["magnet"], "cases": [
            {k: c[k] for k in ("gap_mm", "peak_current_A", "peak_force_valve_N", "eddy_loss_J",
                               "energy_balance_error")} | {
                "hybrid": c["hybrid"]["relative_to_fea"], "lpm": c["lpm"]["relative_to_fea"],
                "R_e_from_loss_ohm": c["eddy_lpm"]["R_e_from_loss_ohm"]} for c in cases]}
        path = os.path.join(out, "transient_summary.json")
        write_text_atomic(path, json.dumps(info, indent=1, default=float))
        return [path] + ([ns.summary["table"]] if "table" in ns.summary else []), info

    rec_tr = stages.run("transient", tr_inputs, transient)
    model_files = [os.path.join(out, f) for f in ("lookup_opener.nc", "lookup_closer.nc", "lpm_opener.json",
                                                   "lpm_closer.json", "gas_f1.json", "transient_summary.json")]
    scfg = dict(cfg.simulate)
    if args.quick:
        scfg["cycles"] = min(scfg["cycles"], 10)
    n_cycles = scfg["cycles"]

    def simulate(model, tag):
        def fn():
            sub = os.path.join(out, f"simulate_{tag}")
            os.makedirs(sub, exist_ok=True)
            ns = argparse.Namespace(model=model, cycles=n_cycles, evo_bar=scfg["evo_bar"], rpm=0.0, seed=scfg["seed"],
                                    controller=scfg["controller"], supply_V=scfg["supply_V"], stiffness_scale=1.0,
                                    damping_scale=1.0, sensing=scfg["sensing"], thesis_comparison=False, out=sub,
                                    json=True, silent=True,
                                    current_noise_A=0.0, flux_noise_Wb=0.0, flux_drift_Wb_per_s=2e-4, adc_bits=0,
                                    eddy_R_ohm=None)
            cmd_simulate(ns)
            return list(ns.summary["files"].values()), {"summary": ns.summary["summary"],
                                                        "model": ns.summary["config"]["model"],
                                                        "wall_time_s": ns.summary["config"]["wall_time_s"],
                                                        "files": ns.summary["files"]}
        return fn

    rec_si = stages.run("simulate_identified", _stage_hash([_file_digest(f) for f in model_files], scfg),
                        simulate(out, "identified"))
    rec_sp = stages.run("simulate_published", _stage_hash("table_B1", scfg), simulate(None, "published"))

    def comparison():
        ns = argparse.Namespace(model=None, cycles=1, evo_bar="1", rpm=0.0, seed=0, controller="flatness",
                                supply_V=42.0, stiffness_scale=1.0, damping_scale=1.0, sensing="flux",
                                thesis_comparison=True, out=out, json=True, silent=True)
        cmd_simulate(ns)
        return [ns.summary["files"]["table"]], {"rows": ns.summary["rows"]}

    rec_c = stages.run("thesis_comparison", _stage_hash("table_B1", "5.4.6"), comparison)
    report = _write_report(out, cfg, grid, stages, rec_t, rec_f, rec_v, time.perf_counter() - t_start,
                           extra={"transient": rec_tr, "simulate_identified": rec_si, "simulate_published": rec_sp,
                                  "comparison": rec_c})
    summary = {"out": out, "stages": stages.ran, "report": report,
               "wall_time_s": round(time.perf_counter() - t_start, 2)}
    if args.json:
        print(json.dumps(summary, indent=1))
    else:
        print(" ".join(f"{k}: {v};" for k, v in stages.ran.items()) + f" wrote {report['markdown']} and "
              f"{report['html']} in {summary['wall_time_s']:.1f} s")
    return 0


def _write_report(out, cfg, grid, stages, rec_t, rec_f, rec_v, wall, extra=None):
    """report.md and a self-contained report.html (figures embedded as base64)."""
    import base64
    import html

    from fem.tables import software_versions
    from lpm.saturable import TABLE_B1

    figs = []
    for m in ("opener", "closer"):
        figs += [(f"{m}: force vs gap (Fig. 7.1/7.3 style)", f"fea_{m}_force_vs_gap.png"),
                 (f"{m}: flux linkage vs current", f"fea_{m}_flux_vs_current.png"),
                 (f"{m}: LPM fit residuals", f"lpm_{m}_residuals.png")]
    figs = [(f"geometry and mesh: {p[5:-4].replace('_', ' at ')}", p) for p in sorted(os.listdir(out))
            if p.startswith("mesh_") and p.endswith(".png")] + figs
    figs += [(os.path.basename(p), os.path.basename(p)) for p in sorted(os.listdir(out))
             if p.startswith("field_") and p.endswith(".png")]
    val_png = os.path.basename(rec_v["info"]["files"]["error_map"])
    figs.append(("validation error map (Fig. 7.5 style) on the example dataset", val_png))
    md = ["# Hinged actuator: end-to-end run", "",
          f"Grid: **{grid.name}** ({len(grid.gap_mm)} gaps x {len(grid.mmf_At)} MMFs per magnet). "
          f"This run: {wall:.1f} s; stages " + ", ".join(f"{k} {v}" for k, v in stages.ran.items())
          + " (wall time when each last ran: " + ", ".join(f"{k} {v.get('wall_time_s', 0)} s"
                                                           for k, v in stages.done.items()) + ").", "",
          "## FEA tables", ""]
    for m, v in rec_t["info"]["magnets"].items():
        md.append(f"- {m}: {v['points']} points ({v['computed']} computed, {v['reused']} reused), "
                  f"unconverged {len(v['unconverged'])}, mesh {v['mesh_nodes'][0]}-{v['mesh_nodes'][1]} nodes, "
                  f"geometry hash `{v['geometry_hash']}`")
    md += ["", "## Saturable LPM fit (control region, gap <= 2 mm) beside Table B.1", "",
           "| magnet | parameter | fitted | std. error | Table B.1 | rel. to B.1 |", "|---|---|---|---|---|---|"]
    for m, v in rec_f["info"]["magnets"].items():
        f = v["fits"]["control_region"]
        for k, val in f["parameters"].items():
            md.append(f"| {m} | {k} | {val:.5g} | {f['standard_errors'][k]:.2g} | {getattr(TABLE_B1[m], k):.5g} | "
                      f"{f['relative_to_published'][k]:+.1%} |")
        r = f["residuals"]
        md.append(f"| {m} | lambda residual | RMS {r['lambda_rms_Wb']:.3g} Wb | max {r['lambda_max_abs_Wb']:.3g} Wb | "
                  f"| RMS rel {r['lambda_rms_relative']:.1%} |")
    g = rec_f["info"]["gas_f1"]
    md += ["", f"Gas f1 refit: c1 = {g['c1']:.4g}, c2 = {g['c2_per_m']:.4g} 1/m, c3 = {g['c3_per_m2']:.4g} 1/m^2 "
           f"(Table B.2: 0.997, 31.875, -11437.5); f1(4 mm) = {g['f1_at_4mm']:.3f} "
           f"(Table B.2's: {g['table_B2']['f1_at_4mm']:.3f}). {g['note']}", "",
           "## Validation on the example dataset (published LPM on the Table 6.1 grid, NOT measurements)", "",
           "| model | region | n | RMS [N] | max [N] | RMS rel | max rel |", "|---|---|---|---|---|---|---|"]
    for w, st in rec_v["info"]["statistics"].items():
        for region, b in st.items():
            if b["n"]:
                md.append(f"| {w.upper()} | {region} | {b['n']} | {b['rms_abs_N']:.1f} | {b['max_abs_N']:.1f} | "
                          f"{b['rms_rel']:.3f} | {b['max_rel']:.3f} |")
    md += _report_downstream(out, extra or {}, figs)
    md += ["", "## Figures", ""]
    for cap, fn in figs:
        if os.path.exists(os.path.join(out, fn)):
            md.append(f"![{cap}]({fn})")
    md += ["", "## Provenance", "", f"- software: `{json.dumps(software_versions())}`",
           f"- solver: `{json.dumps(dataclasses.asdict(cfg.solver))}`",
           "- stage wall times: " + ", ".join(f"{k} {v.get('wall_time_s', 0)} s" for k, v in stages.done.items())]
    md_path = os.path.join(out, "report.md")
    write_text_atomic(md_path, "\n".join(md) + "\n")
    body, in_table = [], False
    for line in md:
        if in_table and not line.startswith("|"):
            body.append("</table>")
            in_table = False
        if line.startswith("!["):
            cap, fn = line[2:].split("](")
            fn = fn.rstrip(")")
            with open(os.path.join(out, fn), "rb") as fh:
                b64 = base64.b64encode(fh.read()).decode()
            body.append(f'<figure><img src="data:image/png;base64,{b64}" style="max-width:100%"><figcaption>'
                        f"{html.escape(cap)}</figcaption></figure>")
        elif line.startswith("#"):
            lvl = len(line) - len(line.lstrip("#"))
            body.append(f"<h{lvl}>{html.escape(line.lstrip('# '))}</h{lvl}>")
        elif line.startswith("|"):
            if set(line) <= set("|-"):
                continue
            if not in_table:
                body.append("<table border=1 cellspacing=0 cellpadding=3>")
                in_table = True
            cells = [html.escape(c.strip()) for c in line.strip("|").split("|")]
            body.append("<tr>" + "".join(f"<td>{c}</td>" for c in cells) + "</tr>")
        elif line.startswith("- "):
            body.append(f"<li>{html.escape(line[2:])}</li>")
        elif line:
            body.append(f"<p>{html.escape(line)}</p>")
    if in_table:
        body.append("</table>")
    text = "\n".join(body)
    html_path = os.path.join(out, "report.html")
    write_text_atomic(html_path, "<!doctype html><html><head><meta charset='utf-8'><title>clapper-valve report"
                      "</title></head><body>" + text + "</body></html>\n")
    return {"markdown": md_path, "html": html_path}


def _stats_row(name, s):
    iv, t98, tc = s["impact_velocity_m_per_s"], s["transition_98_s"], s["transition_command_s"]

    def f(d, k, scale=1.0, fmt=".3f"):
        return "-" if d[k] is None else format(d[k] * scale, fmt)

    return (f"| {name} | {s['landed_fraction']:.1%} | {f(iv, 'mean')} | {f(iv, 'std')} | {f(iv, 'max')} | "
            f"{f(tc, 'mean', 1e3, '.2f')} | {f(t98, 'mean', 1e3, '.2f')} / {f(t98, 'max', 1e3, '.2f')} | "
            f"{f(s['energy_J'], 'mean')} | {f(s['peak_current_A'], 'max', 1, '.1f')} |")


def _report_downstream(out, extra, figs):
    """Report sections of the transient check and the controller simulation."""
    md = []
    tr = extra.get("transient")
    if tr:
        md += ["", "## Transient eddy-current FEA vs hybrid and LPM (opener, 42 V with reversal)", "",
               "| gap mm | FEA peak i A | hybrid | LPM | FEA peak F N | LPM | eddy loss mJ | energy balance |",
               "|---|---|---|---|---|---|---|---|"]
        for c in tr["info"]["cases"]:
            md.append(f"| {c['gap_mm']:.2f} | {c['peak_current_A']:.3f} | {c['hybrid']['peak_current_A']:+.1%} | "
                      f"{c['lpm']['peak_current_A']:+.1%} | {c['peak_force_valve_N']:.1f} | "
                      f"{c['lpm']['peak_force_valve_N']:+.1%} | {c['eddy_loss_J'] * 1e3:.2f} | "
                      f"{c['energy_balance_error']:.1e} |")
        md += ["", "Thesis (0.50 mm): hybrid +14 % peak current, LPM -15 % peak force."]
    sims = [(k, extra[k]) for k in ("simulate_identified", "simulate_published") if extra.get(k)]
    if sims:
        md += ["", "## Controller simulation (flatness landing, observer, energy feedforward, flux sensing, 42 V)",
               "", "Random EVO pressure 1-5 bar, seed 0. Thesis testbench (Sec. 7.4): mean impact < 0.1 m/s, "
               "sigma 0.06 m/s over 200 cycles, worst 0.17 m/s (alternating 1/5 bar); command-to-impact "
               "4.1-6.2 ms; 98 %-98 % 3.0-4.5 ms; energy not reported.", "",
               "| plant / magnet | landed | impact mean m/s | std | max | command-impact ms | 98-98 mean / max ms "
               "| energy J | peak i A |", "|---|---|---|---|---|---|---|---|---|"]
        for k, rec in sims:
            md.append(f"| **{rec['info']['model']}** | | | | | | | | |")
            for m, s in rec["info"]["summary"].items():
                md.append(_stats_row(m, s))
        for k, rec in sims:
            for name, key in (("traces", "traces"), ("phase plane", "phase_plane"), ("impact histograms",
                                                                                     "histograms")):
                p = rec["info"]["files"].get(key)
                if p and os.path.exists(p):
                    figs.append((f"{k.replace('_', ' ')}: {name}", os.path.relpath(p, out)))
    cmp_ = extra.get("comparison")
    if cmp_:
        md += ["", "## Sec. 5.4.6 landing-law comparison (published model, full state, no gas)", "",
               "| supply | case | controller | impact velocity m/s | thesis |", "|---|---|---|---|---|"]
        for r in cmp_["info"]["rows"]:
            iv = f"{r['impact_velocity_m_per_s']:.3f}" if r["landed"] else \
                f"no landing ({r['stall_gap_mm']:.2f} mm short)"
            md.append(f"| {r['supply_V']:g} V | {r['case']} | {r['controller']} | {iv} | {r['thesis']} |")
    return md


def build_parser() -> argparse.ArgumentParser:
    """The argparse tree of all subcommands."""
    p = _Parser(prog="pipeline.py", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    s = sub.add_parser("static", help="one nonlinear magnetostatic solve")
    s.add_argument("--magnet", required=True, choices=["opener", "closer"])
    s.add_argument("--gap-mm", type=float, required=True, help="valve gap [mm], 0.02..8.00")
    s.add_argument("--mmf-At", type=float, required=True, help="ampere-turns N i [A]")
    s.add_argument("--config", help="TOML config file")
    s.add_argument("--boundary", choices=["kelvin", "dirichlet"])
    s.add_argument("--element-order", type=int, choices=[1, 2])
    s.add_argument("--mesh-scale", type=float, default=1.0, help="multiplies every element size")
    s.add_argument("--export", metavar="DIR", help="write mesh.msh, problem.json, solution.vtu, field.png")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_static)

    c = sub.add_parser("calibrate", help="default geometry vs the published LPM (SPEC §3)")
    c.add_argument("--config")
    c.add_argument("--fit", action="store_true", help="refit depth, pole width and pole radius per magnet")
    c.add_argument("--json", action="store_true")
    c.set_defaults(func=cmd_calibrate)

    t = sub.add_parser("tables", help="regenerate the static FEA tables over an air-gap x MMF grid")
    t.add_argument("--magnet", choices=["opener", "closer", "both"], default="both")
    g = t.add_mutually_exclusive_group()
    g.add_argument("--grid", choices=["thesis", "measurement", "quick"], default="thesis")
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
    t.set_defaults(func=cmd_tables)

    f = sub.add_parser("fit", help="refit the LPM to the FEA tables; lookup tables and C header; gas f1 fit")
    f.add_argument("--tables", default="out", help="directory with fea_<magnet>.nc")
    f.add_argument("--out", help="output directory (default: the tables directory)")
    f.add_argument("--magnet", choices=["opener", "closer", "both"], default="both")
    f.add_argument("--json", action="store_true")
    f.set_defaults(func=cmd_fit)

    v = sub.add_parser("validate", help="force data vs FEA tables and LPM")
    v.add_argument("--measured", help="CSV: gap_mm, current_A or mmf_At, force_N[, magnet] "
                                      "(default: the example generated from the published LPM, NOT measured)")
    v.add_argument("--magnet", choices=["opener", "closer"])
    v.add_argument("--tables", default="out", help="directory with fea_<magnet>.nc (and lpm_<magnet>.json)")
    v.add_argument("--config")
    v.add_argument("--solve", action="store_true", help="new static solves instead of table interpolation")
    v.add_argument("--out", help="output directory (default: the tables directory)")
    v.add_argument("--json", action="store_true")
    v.set_defaults(func=cmd_validate)

    im = sub.add_parser("identify-mechanics", help="m, b, F_v from free-release records (k given)")
    im.add_argument("--data", required=True, help="CSV: t_s, x_m[, v_m_per_s][, record]")
    im.add_argument("--k-N-per-m", type=float, default=117.010e3, help="spring stiffness from a static test")
    im.add_argument("--json", action="store_true")
    im.set_defaults(func=cmd_identify_mechanics)

    tr = sub.add_parser("transient", help="transient eddy-current FEA at a fixed gap vs hybrid and LPM")
    tr.add_argument("--magnet", choices=["opener", "closer"])
    tr.add_argument("--gap-mm", type=float)
    tr.add_argument("--thesis-gaps", action="store_true", help="the opener at 0.50, 0.75, 1.00, 1.50, 2.00 mm")
    tr.add_argument("--voltage-V", type=float, default=42.0)
    tr.add_argument("--on-ms", type=float, default=1.74, help="time at +V before the reversal")
    tr.add_argument("--end-ms", type=float, default=3.5, help="simulated time")
    tr.add_argument("--constant", action="store_true", help="hold the voltage (no reversal)")
    tr.add_argument("--waveform", help="CSV t_s,v_V: piecewise-linear voltage")
    tr.add_argument("--scheme", choices=["be", "cn"], default="cn")
    tr.add_argument("--dt-us", type=float, default=10.0)
    tr.add_argument("--workers", type=int)
    tr.add_argument("--config")
    tr.add_argument("--out", default="out")
    tr.add_argument("--json", action="store_true")
    tr.set_defaults(func=cmd_transient)

    sm = sub.add_parser("simulate", help="controller simulation: cycles with gas disturbance, statistics, figures")
    sm.add_argument("--model", help="directory from 'fit' (FEA tables as plant, identified LPM as controller); "
                                    "default: the published Table B.1 LPM for both")
    sm.add_argument("--cycles", type=int, default=200)
    sm.add_argument("--evo-bar", default="random:1:5", help="P, random:LO:HI or alternate:LO:HI [bar gauge]")
    sm.add_argument("--rpm", type=float, default=0.0, help="engine speed for the piston motion (0: fixed volume)")
    sm.add_argument("--seed", type=int, default=0)
    sm.add_argument("--controller", choices=["flatness", "pi", "lti-linear", "lti-saturable"], default="flatness")
    sm.add_argument("--supply-V", type=float, default=42.0)
    sm.add_argument("--stiffness-scale", type=float, default=1.0, help="plant spring stiffness x this")
    sm.add_argument("--damping-scale", type=float, default=1.0, help="plant damping x this")
    sm.add_argument("--sensing", choices=["flux", "ideal"], default="flux")
    sm.add_argument("--lever-convention", choices=["energy", "thesis"], default="energy",
                    help="'thesis' multiplies the magnet forces by l_m/l_v as (4.19)-(4.20) do (not energy-consistent)")
    sm.add_argument("--current-noise-A", type=float, default=0.0, help="Hall sensor noise (standard deviation)")
    sm.add_argument("--flux-noise-Wb", type=float, default=0.0, help="flux integrator noise (standard deviation)")
    sm.add_argument("--flux-drift-Wb-per-s", type=float, default=2e-4, help="flux integrator drift c_fd")
    sm.add_argument("--adc-bits", type=int, default=0, help="ADC resolution of both sensors (0: none)")
    sm.add_argument("--eddy-R-ohm", type=float, help="eddy-current LPM in the plant: parallel resistance [ohm] "
                                                     "(default: from DIR/transient_summary.json with --model, else none)")
    sm.add_argument("--initialise", action="store_true",
                    help="start from rest at the spring equilibrium: the initialisation swing first (Fig. 5.2)")
    sm.add_argument("--thesis-comparison", action="store_true", help="the Sec. 5.4.6 study beside the thesis")
    sm.add_argument("--out", default="out")
    sm.add_argument("--json", action="store_true")
    sm.set_defaults(func=cmd_simulate)

    r = sub.add_parser("run", help="main job on the default model: tables -> fits -> validation -> transient -> "
                                   "controller simulations -> report")
    r.add_argument("--config")
    r.add_argument("--quick", action="store_true", help="the quick grid (CI, a few minutes at most)")
    r.add_argument("--out", default="out")
    r.add_argument("--workers", type=int, help="local worker processes (default: all cores)")
    r.add_argument("--scheduler", help="Dask scheduler address for the FEA tables")
    r.add_argument("--json", action="store_true")
    r.set_defaults(func=cmd_run)
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    try:
        args = build_parser().parse_args(argv)
        return args.func(args)
    except (UsageError, GeometryError, MaterialError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
