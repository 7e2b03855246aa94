"""``pipeline.py pull-in``: the plunger's pull-in stroke on its FEA tables, against the Modelica library's FEA.

The plunger's static tables (flux linkage and force over gap x current, axisymmetric FEA) are solved, or read
back from ``fea_plunger.nc``; a 12 V step then pulls the armature from 5 mm with the library's load and
stoppers.  Writes ``fea_plunger.nc`` (the tables, with units), ``pullin_plunger.csv`` (the trace),
``pullin_plunger.png`` (ours and the library's FEA) and ``pullin_plunger.json`` (the figures of both).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys

import numpy as np
import xarray as xr

from clapper_control.pullin import PullInSettings, TableActuator, figures_of_merit, pull_in
from fem.axisym import PLUNGER_TABLE_CURRENTS_A, build_axisym_model, plunger_table
from fem.axisym_transient import transient_step_response
from fem.io import TableError, read_plunger_table
from fem.materials import STEEL_9SMNPB28
from fem.sweep import process_pool, stop_pool
from fit.eddy import eddy_resistance_from_loss
from fit.reference import plunger_pullin_reference
from geometry.families import family, geometry_class
from geometry.plunger import ARMATURE, STATOR, PlungerGeometry
from lpm import strict_json
from lpm.atomic import atomic_path, save_figure, write_text_atomic
from lpm.figure import fixed_layout, new_figure

from .common import emit, writable_dir
from .config import load_config
from .errors import UsageError

__all__ = ["command", "pullin_stage", "write_plunger_table", "read_table", "table_file", "table_geometry"]


def table_file(name: str) -> str:
    """Return the file name of an axisymmetric family's gap x current table (``fea_<name>.nc``)."""
    return f"fea_{name}.nc"


def write_plunger_table(geom: PlungerGeometry, order: int, n_gaps: int, path: str, progress=None,
                        workers: int = 1) -> xr.Dataset:
    """Solve the plunger's table (``fem.axisym.plunger_table``) and write it to ``path`` atomically.

    ``workers`` > 1: the gaps are solved in that many worker processes (the same table bit for bit).
    """
    mats = {STATOR: STEEL_9SMNPB28, ARMATURE: STEEL_9SMNPB28}
    if workers > 1:
        pool = process_pool(min(workers, n_gaps))
        try:
            ds = plunger_table(geom, n_gaps, order, mats, progress, executor=pool)
        finally:
            stop_pool(pool)
    else:
        ds = plunger_table(geom, n_gaps, order, mats, progress)
    with atomic_path(path) as tmp:
        ds.to_netcdf(tmp, engine="h5netcdf")
    return ds


def table_geometry(ds: xr.Dataset):
    """Return the geometry a table was solved for: its family's dimensions (``actuator``) from ``geometry``."""
    try:
        return geometry_class(family(ds.attrs["actuator"]))(**json.loads(ds.attrs["geometry"]))
    except (KeyError, TypeError, ValueError) as exc:
        raise UsageError(f"the {ds.attrs.get('actuator', 'plunger')} table has no readable geometry ({exc})") from None


def read_table(path: str, name: str = "plunger") -> xr.Dataset:
    """Return the checked table of family ``name`` in ``path`` (``fem.io.read_plunger_table``); UsageError if not."""
    try:
        return read_plunger_table(path, name)
    except TableError as exc:
        raise UsageError(str(exc)) from None


def identify_eddy(geom: PlungerGeometry, conductivity_S_per_m: float, gap_m: float = 1e-3, size_scale: float = 1.0,
                  t_end_s: float = 4e-3, voltage_V: float = 12.0, dt_s: float = 20e-6, theta: float = 0.5,
                  trace: bool = False) -> dict:
    """Identify the eddy branch from the transient FEA: a voltage step at ``gap_m`` (P1).

    The defaults are a 12 V step, Crank-Nicolson, 20 us steps.  R_e is the resistance that dissipates the
    FEA's eddy loss for its flux trace (``fit.eddy``).  ``trace``: also return the time, current and
    flux-linkage arrays (``t_s``, ``current_A``, ``flux_linkage_Wb``).
    """
    mats = {STATOR: STEEL_9SMNPB28, ARMATURE: STEEL_9SMNPB28}
    model = build_axisym_model(geom.mesh(gap_m, size_scale=size_scale), mats, 1)
    sigma = {STATOR: conductivity_S_per_m, ARMATURE: conductivity_S_per_m}
    r = transient_step_response(model, sigma, voltage_V, geom.resistance_ohm, dt_s, t_end_s, theta=theta)
    out = {"R_e_ohm": eddy_resistance_from_loss(r["t_s"], r["flux_linkage_Wb"], float(r["eddy_J"][-1])),
           "gap_m": gap_m, "conductivity_S_per_m": conductivity_S_per_m, "mesh_size_scale": size_scale,
           "t_end_s": t_end_s, "voltage_V": voltage_V, "dt_s": dt_s, "theta": theta,
           "eddy_loss_J": float(r["eddy_J"][-1]), "supply_J": float(r["supply_J"][-1]),
           "energy_balance_error": r["energy_balance_error"],
           "current_at_0.1ms_A": float(np.interp(1e-4, r["t_s"], r["current_A"]))}
    if trace:
        out.update({k: np.asarray(r[k]) for k in ("t_s", "current_A", "flux_linkage_Wb")})
    return out


def _figure(ours: dict, ref: dict):
    fig = new_figure(figsize=(12, 4), dpi=110)
    axes = fig.subplots(1, 3)
    for ax, (key, rkey, label, scale) in zip(axes, (("i_A", "current_A", "current [A]", 1.0),
                                                    ("x_m", "x_m", "working gap [mm]", 1e3),
                                                    ("force_N", "force_N", "magnet force [N]", 1.0)), strict=True):
        ax.plot(ref["t_s"] * 1e3, ref[rkey] * scale, "k-", lw=1.5, label="Modelica library FEA")
        ax.plot(ours["t_s"] * 1e3, ours[key] * scale, "C0--", lw=1.2, label="this project (FEA tables)")
        ax.set_xlabel("time [ms]")
        ax.set_title(label, fontsize=9)
    axes[0].legend(fontsize=7)
    fig.suptitle("plunger pull-in after a 12 V step from 5 mm (reference: an independent FEA, not a measurement)")
    fixed_layout(fig, top_in=0.6, wspace=0.3)
    return fig


_FIGURES = ("first_contact_s", "current_at_contact_A", "peak_current_A", "peak_current_s", "current_dip_A",
            "current_dip_s", "bounces")


def _relative(ours: dict, ref: dict) -> dict:
    return {k: (ours[k] / ref[k] - 1.0 if ours[k] is not None and ref[k] else None) for k in _FIGURES
            if k != "bounces"}


def pullin_stage(out: str, settings: PullInSettings, order: int = 2, n_gaps: int = 12, tables: str | None = None,
                 geom: PlungerGeometry | None = None, table: xr.Dataset | None = None) -> dict:
    """Solve (or read) the tables, run the pull-in, compare with the library's FEA; write the files.

    ``table``: the checked table of the file ``tables``, when the caller has read it already.
    """
    geom = geom or PlungerGeometry()
    name = geom.name
    nc = os.path.join(out, table_file(name))
    if table is not None:
        ds = table
    else:
        ds = read_table(tables, name) if tables else write_plunger_table(geom, order, n_gaps, nc)
    act = TableActuator(ds["gap_m"].values, ds["current_A"].values, ds["flux_linkage_Wb"].values,
                        ds["force_N"].values)
    res = pull_in(act, settings)
    ref = plunger_pullin_reference()
    fr = figures_of_merit(ref["t_s"], ref["x_m"], ref["current_A"], settings.x_min_m)
    ours = {k: res[k] for k in _FIGURES}
    rel = _relative(ours, fr)
    csv_path, png_path = os.path.join(out, f"pullin_{name}.csv"), os.path.join(out, f"pullin_{name}.png")
    with atomic_path(csv_path) as tmp:
        cols = np.column_stack([res[k] for k in ("t_s", "x_m", "v_m_per_s", "i_A", "lambda_Wb", "force_N")])
        np.savetxt(tmp, cols, delimiter=",", header="t_s,x_m,v_m_per_s,i_A,lambda_Wb,force_N", comments="",
                   fmt="%.9g")
    save_figure(_figure(res, ref), png_path)
    doc = {"settings": dataclasses.asdict(settings), "ours": ours, "reference": fr,
           "reference_source": "Modelica Standard Library, SolenoidActuator.ComparisonPullInStroke: an independent "
                               "FEA, not a measurement (fit/data/msl_solenoid_fea.md); first 16 ms",
           "relative_difference": rel, "energy_J": res["energy_J"],
           "eddy_R_ohm": settings.eddy_R_ohm or None,
           "current_at_0.1ms_A": {"ours": float(np.interp(1e-4, res["t_s"], res["i_A"])),
                                  "reference": float(np.interp(1e-4, ref["t_s"], ref["current_A"]))},
           "files": {"tables": tables or nc, "trace": csv_path, "figure": png_path}}
    write_text_atomic(os.path.join(out, f"pullin_{name}.json"), strict_json.dumps(doc, indent=1))
    doc["files"]["summary"] = os.path.join(out, f"pullin_{name}.json")
    return doc


def command(args: argparse.Namespace) -> int:
    """Run ``pull-in``."""
    if args.tables and not os.path.isfile(args.tables):
        raise UsageError(f"--tables {args.tables}: no such file")
    name = getattr(args, "family", None) or "plunger"  # simulate --actuator NAME runs this command for its family
    table = read_table(args.tables, name) if args.tables else None  # checked before anything is written
    # the armature's mass from the geometry the table is of, else the config's
    geom = table_geometry(table) if table is not None else load_config(args.config).geometry(name)
    if args.load_kg < 0 or args.spring_N_per_m < 0:
        raise UsageError("--load-kg and --spring-N-per-m must not be negative")
    if args.identify_eddy and args.eddy_R_ohm:
        raise UsageError("--identify-eddy and --eddy-R-ohm: give one")
    if not (np.isfinite(args.conductivity_MS_per_m) and 0 < args.conductivity_MS_per_m <= 60):
        raise UsageError(f"--conductivity-MS-per-m {args.conductivity_MS_per_m:g}: between 0 and 60 MS/m")
    try:
        settings = PullInSettings(voltage_V=args.voltage_V, mass_kg=geom.armature_mass_kg + args.load_kg,
                                  spring_N_per_m=args.spring_N_per_m, t_end_s=args.t_end_ms * 1e-3,
                                  eddy_R_ohm=args.eddy_R_ohm)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if not 4 <= args.gaps <= 60:
        raise UsageError(f"--gaps {args.gaps}: between 4 and 60 gaps")
    out = writable_dir(args.out)
    eddy = None
    if args.identify_eddy:
        print("identifying the eddy branch: transient FEA at 1 mm ...", file=sys.stderr, flush=True)
        eddy = identify_eddy(geom, args.conductivity_MS_per_m * 1e6)
        settings = dataclasses.replace(settings, eddy_R_ohm=eddy["R_e_ohm"])
    if not args.tables:
        print(f"solving the plunger's tables: {args.gaps} gaps x {PLUNGER_TABLE_CURRENTS_A.size - 1} currents at "
              f"P{args.order} ...", file=sys.stderr, flush=True)
    doc = pullin_stage(out, settings, args.order, args.gaps, args.tables, geom, table)
    if eddy is not None:
        doc["eddy_identification"] = eddy
        write_text_atomic(doc["files"]["summary"], strict_json.dumps(doc, indent=1))
    if emit(doc, args.json):
        o, r = doc["ours"], doc["reference"]
        for k, unit, scale in (("first_contact_s", "ms", 1e3), ("current_at_contact_A", "A", 1.0),
                               ("peak_current_A", "A", 1.0), ("current_dip_A", "A", 1.0)):
            if o[k] is not None:
                print(f"{k}: {o[k] * scale:.4g} {unit} (library FEA {r[k] * scale:.4g} {unit}, "
                      f"{doc['relative_difference'][k]:+.1%})")
        c = doc["current_at_0.1ms_A"]
        print(f"current at 0.1 ms: {c['ours']:.4f} A (library FEA {c['reference']:.4f} A)"
              + (f"; eddy branch R_e = {doc['eddy_R_ohm']:.1f} ohm" if doc["eddy_R_ohm"] else "; no eddy branch"))
        print(f"bounces in {args.t_end_ms:g} ms: {o['bounces']} (library FEA, 16 ms: {r['bounces']}); energy drawn "
              f"{doc['energy_J']:.3f} J; wrote {', '.join(doc['files'].values())}")
    return 0
