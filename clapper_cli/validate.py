"""``pipeline.py validate``: force data against the FEA tables (or new solves) and the LPM."""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import os

import numpy as np

from fem.axisym import characteristic
from fem.driver import materials_for, solve_point
from fem.materials import STEEL_9SMNPB28
from fit.csvio import DataError, read_force_csv
from fit.figures import error_map, plunger_validation
from fit.identify import fea_force_interpolant, fea_table
from fit.io import load_identified
from fit.reference import PLUNGER_REFERENCE_CURRENT_A, compare_plunger, plunger_fea_reference
from fit.validate import compare, error_statistics, example_path, repeat_statistics
from geometry.plunger import ARMATURE, STATOR, PlungerGeometry
from lpm.atomic import atomic_path, save_figure
from lpm.forms import form_force as lpm_force

from .common import emit, read_table, refuse_hinged_options, writable_dir
from .config import Config, family_geometry, load_config
from .errors import UsageError

__all__ = ["command", "validate_stage", "plunger_validation_stage"]

#: The name of the plunger's validation files: the reference is the Modelica library's FEA, not a measurement.
PLUNGER_REFERENCE_NAME = "plunger_msl_fea"


def _solved_forces(cfg, magnet, gap_mm, current_A):
    geom = cfg.actuator.magnet(magnet)
    mats = materials_for(geom, cfg.materials_dir)
    settings = dataclasses.replace(cfg.solver, virtual_work=False)
    out = np.full(gap_mm.size, np.nan)
    for k in range(gap_mm.size):
        res, _, _ = solve_point(geom, gap_mm[k] * 1e-3, current_A[k] * geom.turns, cfg.actuator.mesh, settings, mats)
        out[k] = res.force_valve_N if res.converged else np.nan
    return out


def _write_columns(path: str, cols: dict, chunk: int = 20000) -> None:
    """Write the comparison columns as CSV (9 significant digits), formatted in chunks: 10^6 rows in ~2 s."""
    names = list(cols)
    fmt = ",".join("%d" if n == "row" else "%s" if n == "magnet" else "%.9g" for n in names) + "\n"
    lists = [np.asarray(cols[n]).tolist() for n in names]
    with atomic_path(path) as tmp, open(tmp, "w", newline="", encoding="utf-8") as fh:
        fh.write(",".join(names) + "\n")
        for a in range(0, len(lists[0]), chunk):
            part = [c[a:a + chunk] for c in lists]
            fh.write((fmt * len(part[0])) % tuple(itertools.chain.from_iterable(zip(*part, strict=True))))


def validate_stage(cfg: Config, points: dict, name: str, out: str, *, tables: dict | None = None,
                   lpm: dict | None = None):
    """Compare ``points`` (``fit.csvio.read_force_csv``) with the FEA and the LPM; write the CSV and error map.

    ``tables``: magnet -> FeaTable (None: new static solves); ``lpm``: magnet -> (parameters, source).
    """
    mags = sorted(set(points["magnet"].tolist()))
    fea = np.full(points["force_N"].size, np.nan)
    lpm_F = np.full(points["force_N"].size, np.nan)
    lpm_source = {}
    for m in mags:
        sel = points["magnet"] == m
        p, lpm_source[m] = lpm[m]
        g, i = points["gap_mm"][sel], points["current_A"][sel]
        lpm_F[sel] = lpm_force(p, g * 1e-3, i)
        fea[sel] = _solved_forces(cfg, m, g, i) if tables is None else fea_force_interpolant(tables[m])(g * 1e-3, i)
    cols, stats = compare(points, fea, lpm_F)
    by_magnet = {m: {w: error_statistics(cols["measured_N"][sel], cols[f"{w}_N"][sel], cols["gap_mm"][sel])
                     for w in ("fea", "lpm")} for m in mags for sel in [cols["magnet"] == m]}
    csv_path = os.path.join(out, f"validation_{name}.csv")
    png_path = os.path.join(out, f"validation_{name}.png")
    _write_columns(csv_path, cols)
    save_figure(error_map(cols), png_path)
    return {"points": int(cols["row"].size), "magnets": mags,
            "fea_source": "new static solves (--solve)" if tables is None else "FEA tables, monotone interpolation",
            "lpm_source": lpm_source, "statistics": stats, "statistics_by_magnet": by_magnet,
            "repeats": repeat_statistics(points),
            "files": {"csv": csv_path, "error_map": png_path}}


def plunger_validation_stage(out: str, rows: np.ndarray, order: int = 2, geom: PlungerGeometry | None = None,
                             progress=None) -> dict:
    """Solve the plunger at the reference's positions ``rows`` and compare with the Modelica library's FEA.

    Writes ``validation_plunger_msl_fea.csv`` (per position: ours, the reference, the error of inductance,
    armature flux and force) and ``.png``; returns the summary.
    """
    ref = plunger_fea_reference()
    geom = geom or PlungerGeometry()
    mats = {STATOR: STEEL_9SMNPB28, ARMATURE: STEEL_9SMNPB28}
    ours = characteristic(geom, ref["x_m"][rows], PLUNGER_REFERENCE_CURRENT_A, mats, order, progress=progress)
    res = compare_plunger(ours, ref, rows)
    csv_path = os.path.join(out, f"validation_{PLUNGER_REFERENCE_NAME}.csv")
    png_path = os.path.join(out, f"validation_{PLUNGER_REFERENCE_NAME}.png")
    _write_columns(csv_path, res["table"])
    save_figure(plunger_validation(res["table"], "Modelica library FEA"), png_path)
    return {"reference": "Modelica Standard Library, SolenoidActuator.ComparisonQuasiStationary: an independent "
                         "FEA, not a measurement (fit/data/msl_solenoid_fea.md)",
            "current_A": PLUNGER_REFERENCE_CURRENT_A, "element_order": order, "positions": int(len(rows)),
            "statistics": res["summary"], "files": {"csv": csv_path, "figure": png_path}}


_HINGED_ONLY = ("measured", "magnet", "tables", "solve")


def _plunger_command(args: argparse.Namespace, geom: PlungerGeometry) -> int:
    refuse_hinged_options(args, "validate", *_HINGED_ONLY, family=geom.name)
    if geom != PlungerGeometry():
        raise UsageError("validate --actuator plunger: the config's [plunger] dimensions differ from the Modelica "
                         "library's, whose FEA is the reference; validate the library's dimensions")
    ref = plunger_fea_reference()
    rows = np.arange(ref["x_m"].size)
    if args.positions_mm:
        try:
            want = [float(v) for v in args.positions_mm.split(",")]
        except ValueError:
            raise UsageError(f"--positions-mm {args.positions_mm!r}: a comma-separated list of gaps in mm") from None
        rows = []
        for w in want:
            k = int(np.argmin(np.abs(ref["x_m"] * 1e3 - w)))
            if abs(ref["x_m"][k] * 1e3 - w) > 1e-9:
                raise UsageError(f"--positions-mm {w:g}: not a reference position (0.25 to 5 mm in 0.25 mm steps)")
            rows.append(k)
        rows = np.array(rows)
    out = writable_dir(args.out or "out")
    summary = plunger_validation_stage(out, rows, args.order or 2)
    if emit(summary, args.json):
        for key, st in summary["statistics"].items():
            if isinstance(st, dict):
                print(f"{key}: largest |error| {st['max_abs_error']:.2%}, RMS {st['rms_error']:.2%} over "
                      f"{summary['positions']} positions")
        print(f"force methods (Maxwell stress vs virtual work): within "
              f"{summary['statistics']['force_methods_max_rel_difference']:.1e}")
        print(f"wrote {summary['files']['csv']} and {summary['files']['figure']}")
    return 0


def command(args: argparse.Namespace) -> int:
    """Run ``validate``."""
    cfg = load_config(args.config)
    geom = family_geometry(args, cfg)
    if geom is not None:
        return _plunger_command(args, geom)
    if args.order is not None or args.positions_mm is not None:
        raise UsageError("validate: --order and --positions-mm belong to --actuator plunger")
    args.tables = args.tables or "out"
    measured = args.measured or example_path()
    turns = {m: cfg.actuator.magnet(m).turns for m in ("opener", "closer")}
    try:
        pts = read_force_csv(measured, args.magnet, turns)
    except DataError as exc:
        raise UsageError(str(exc)) from None
    mags = sorted(set(pts["magnet"].tolist()))
    tables = None if args.solve else {m: fea_table(read_table(args.tables, m)) for m in mags}
    out = writable_dir(args.out or args.tables)
    lpm = {m: load_identified(args.tables, m) for m in mags}
    summary = {"measured": measured, **validate_stage(cfg, pts, os.path.splitext(os.path.basename(measured))[0], out,
                                                      tables=tables, lpm=lpm)}
    if emit(summary, args.json):
        for m, stats in summary["statistics_by_magnet"].items():
            for w in ("fea", "lpm"):
                a = stats[w]["all"]
                print(f"{m} {w.upper()}: {a['n']} points, RMS {a['rms_abs_N']:.1f} N, max {a['max_abs_N']:.1f} N, "
                      f"RMS rel {a['rms_rel']:.3f}")
        print(f"wrote {summary['files']['csv']} and {summary['files']['error_map']}")
    return 0
