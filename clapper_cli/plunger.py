"""``tables --actuator plunger`` and ``fit --actuator plunger``: the plunger family's tables, LPM fits and lookups.

``tables`` solves the axisymmetric FEA over the plunger's gap x current table and writes ``fea_plunger.nc``
(the table ``pull-in`` runs on).  ``fit`` fits every form of ``lpm.forms.PLUNGER_FORMS`` to it
(``fit.plunger_fit``), selects one by BIC, and writes ``lpm_plunger.json`` and the lookup tables
(``lookup_plunger.nc``/``.csv``, ``fluxdat_plunger.h``) of the table itself, as for the hinged magnets.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time

import numpy as np

from fit.io import plunger_transient_document, transient_file, write_lookup
from fit.lookup import LookupResolution, build_lookup
from fit.plunger_fit import (
    PLUNGER_FIT_CURRENTS_A,
    PLUNGER_FORCE_FLOOR_N,
    PLUNGER_TARGETS,
    fit_plunger_forms,
    targets_met,
)
from geometry.plunger import PlungerGeometry
from lpm import strict_json
from lpm.atomic import write_text_atomic

from .common import emit, refuse_hinged_options, writable_dir
from .errors import UsageError
from .pullin import identify_eddy, read_table, table_file, table_geometry, write_plunger_table
from .ranges import check

__all__ = ["tables_command", "fit_command", "fit_plunger_stage", "plunger_transient_command", "PLUNGER_TABLE_FILE",
           "table_file",
           "PLUNGER_CONDUCTIVITY_S_PER_M", "PLUNGER_TRANSIENT_GAPS_MM"]

PLUNGER_TABLE_FILE = table_file("plunger")
#: The conductivity of 9SMnPb28 the transient uses (5-7 MS/m; ``pull-in --conductivity-MS-per-m`` sets it there).
PLUNGER_CONDUCTIVITY_S_PER_M = 6e6
#: The fixed positions of ``transient --actuator plunger`` [mm]: the stop, the middle, the open end.
PLUNGER_TRANSIENT_GAPS_MM = (0.25, 1.0, 5.0)


def tables_command(args: argparse.Namespace, geom: PlungerGeometry) -> int:
    """Run ``tables --actuator NAME`` on ``geom`` (the config's ``[NAME]``, e.g. ``[plunger]``)."""
    refuse_hinged_options(args, "tables", "magnet", "grid", "grid_file", "scheduler", "field_points", "vtu",
                          "verbose", family=geom.name)
    n_gaps = 12 if args.gaps is None else args.gaps
    if not 4 <= n_gaps <= 60:
        raise UsageError(f"--gaps {n_gaps}: between 4 and 60 gaps")
    order = 2 if args.order is None else args.order
    if args.workers is not None:
        check("--workers", args.workers, integer=True)
    workers = args.workers or os.cpu_count() or 1
    out = writable_dir(args.out)
    path = os.path.join(out, table_file(geom.name))
    quiet = args.json or args.quiet or not sys.stderr.isatty()
    t0 = time.perf_counter()
    bar = None
    if not quiet:
        from tqdm import tqdm

        bar = tqdm(total=n_gaps, desc=f"{geom.name} gaps", unit="gap", file=sys.stderr)
    try:
        ds = write_plunger_table(geom, order, n_gaps, path, bar.update if bar else None, workers=workers)
    finally:
        if bar is not None:
            bar.close()
    summary = {"actuator": geom.name, "gaps": n_gaps, "currents": int(ds.sizes["current_A"]) - 1,
               "element_order": order, "workers": workers, "newton_iterations": int(ds.attrs["newton_iterations"]),
               "wall_time_s": round(time.perf_counter() - t0, 2), "files": {"netcdf": path}}
    if emit(summary, args.json):
        print(f"{geom.name}: {n_gaps} gaps x {summary['currents']} currents at P{order} in "
              f"{summary['wall_time_s']:.1f} s; "
              f"wrote {path}")
    return 0


def _resolution(scale: float, gap_max_m: float) -> LookupResolution:
    """Return the lookup resolution: the family's gaps, its currents, the position table over its current range."""
    d = LookupResolution(gap_max_m=gap_max_m, cur_max_A=PLUNGER_FIT_CURRENTS_A[1],
                         pos_cur=PLUNGER_FIT_CURRENTS_A, pos_gap_max_m=gap_max_m)
    return dataclasses.replace(d, **{k: max(int(round(getattr(d, k) * scale)), 8) for k in
                                     ("n_gap", "n_cur", "n_lam", "pos_n_cur", "pos_n_lam")})


def fit_plunger_stage(ds, source: str, out: str, *, lookup_scale: float = 1.0, header_float32: bool = False) -> dict:
    """Fit the plunger forms to the table ``ds`` (read from ``source``), write the files, return the summary.

    The start values come from the geometry the table was solved for; the files are named after its family.
    """
    geom = table_geometry(ds)
    name = geom.name
    gaps, cur = ds.gap_m.values, ds.current_A.values
    lam, attraction = ds.flux_linkage_Wb.values, -ds.force_N.values  # the forms' force closes the gap, positive
    X, Ic = np.meshgrid(gaps, cur, indexing="ij")
    fits, selected = fit_plunger_forms(geom, X, Ic, lam, attraction)
    lookup = build_lookup(name, gaps, cur, lam, attraction,
                          resolution=_resolution(lookup_scale, geom.gap_range_m[1]),
                          source=f"{os.path.basename(source)} (axisymmetric FEA, P{ds.attrs.get('element_order')})")
    files = write_lookup(lookup, out, header_float32)
    doc = {"actuator": name, "selected": selected, "targets": PLUNGER_TARGETS,
           "targets_met": targets_met(fits[selected]),
           "forms": {k: {**f.summary(), "targets_met": targets_met(f)} for k, f in fits.items()},
           "force_sign": "the forms' force is the attraction (closing the gap), positive; the table's is negative",
           "fit_region": {"gap_m": [float(gaps[0]), float(gaps[-1])], "current_A": list(PLUNGER_FIT_CURRENTS_A),
                          "force_floor_N": PLUNGER_FORCE_FLOOR_N},
           "source": {"table": source, "geometry": ds.attrs.get("geometry"),
                      "element_order": ds.attrs.get("element_order")},
           "lookup": {"files": [files["netcdf"], files["c_header"], files["csv_metadata"], *files["csv"].values()]}}
    path = os.path.join(out, f"lpm_{name}.json")
    write_text_atomic(path, strict_json.dumps(doc, indent=1))
    doc["files"] = {"lpm": path, "lookup": files["netcdf"], "c_header": files["c_header"]}
    return doc


def fit_command(args: argparse.Namespace, geom) -> int:
    """Run ``fit --actuator NAME`` on the table of ``geom``'s family in ``--tables``."""
    refuse_hinged_options(args, "fit", "magnet", family=geom.name)
    check("--lookup-scale", args.lookup_scale)
    source = os.path.join(args.tables, table_file(geom.name))
    if not os.path.isfile(source):
        raise UsageError(f"--tables {args.tables}: no {table_file(geom.name)} (run tables --actuator {geom.name} "
                         "first)")
    ds = read_table(source, geom.name)
    out = writable_dir(args.out or args.tables)
    doc = fit_plunger_stage(ds, source, out, lookup_scale=args.lookup_scale, header_float32=args.header_float32)
    if emit(doc, args.json):
        for name, f in doc["forms"].items():
            print(f"{doc['actuator']} form {name:18s} lambda rel RMS {f['lambda_rel_rms']:.1%} max "
                  f"{f['lambda_rel_max']:.1%}, "
                  f"force rel RMS {f['force_rel_rms']:.1%} max {f['force_rel_max']:.1%}, BIC {f['bic']:.0f}"
                  + ("  <- selected" if name == doc["selected"] else ""))
        met = doc["targets_met"]
        print(f"targets (lambda RMS <= 4 %, max <= 10 %, force RMS <= 8 %): "
              f"{'met' if all(met.values()) else 'missed: ' + ', '.join(k for k, v in met.items() if not v)}; "
              f"wrote {', '.join(doc['files'].values())} and the lookup CSVs")
    return 0


def plunger_transient_command(args: argparse.Namespace, geom: PlungerGeometry) -> int:
    """Run ``transient --actuator plunger``: a voltage step at fixed positions, its energy books and eddy branch."""
    refuse_hinged_options(args, "transient", "magnet", "thesis_gaps", "on_ms", "constant", "waveform", "small_signal",
                          "bias_A", "freq_Hz", "workers", family=geom.name)
    voltage = 12.0 if args.voltage_V is None else args.voltage_V
    end_ms = 4.0 if args.end_ms is None else args.end_ms
    dt_us = 20.0 if args.dt_us is None else args.dt_us
    for flag, val in (("--dt-us", dt_us), ("--end-ms", end_ms), ("--voltage-V", voltage)):
        check(flag, val)
    if not 0 < voltage <= 100:
        raise UsageError(f"--voltage-V {voltage:g}: the plunger's 10 ohm coil takes (0, 100] V")
    gaps_mm = list(PLUNGER_TRANSIENT_GAPS_MM) if args.gap_mm is None else [args.gap_mm]
    for g in gaps_mm:
        if not 0.25 <= g <= 5.0:
            raise UsageError(f"--gap-mm {g:g}: the plunger's stoppers hold it in [0.25, 5] mm")
    if end_ms * 1e3 / dt_us > 20000:
        raise UsageError(f"--end-ms {end_ms:g} at --dt-us {dt_us:g}: more than 20000 steps")
    theta = 0.5 if (args.scheme or "cn") == "cn" else 1.0
    out = writable_dir(args.out)
    cases = []
    for g in gaps_mm:
        cases.append(identify_eddy(geom, PLUNGER_CONDUCTIVITY_S_PER_M, g * 1e-3, t_end_s=end_ms * 1e-3,
                                   voltage_V=voltage, dt_s=dt_us * 1e-6, theta=theta, trace=True))
    csv_path = os.path.join(out, f"transient_{geom.name}.csv")
    rows = [f"{g:g},{t:.9g},{i:.9g},{lam:.9g}\n" for g, c in zip(gaps_mm, cases, strict=True)
            for t, i, lam in zip(c["t_s"], c["current_A"], c["flux_linkage_Wb"], strict=True)]
    write_text_atomic(csv_path, "gap_mm,t_s,current_A,flux_linkage_Wb\n" + "".join(rows))
    doc = plunger_transient_document([{k: v for k, v in c.items() if not isinstance(v, np.ndarray)} for c in cases],
                                     {"trace": csv_path, "summary": os.path.join(out, transient_file(geom.name))},
                                     geom.name)
    write_text_atomic(doc["files"]["summary"], strict_json.dumps(doc, indent=1))
    if emit(doc, args.json):
        for c in doc["cases"]:
            print(f"{geom.name} {c['gap_m'] * 1e3:g} mm, {c['voltage_V']:g} V step: eddy loss "
                  f"{c['eddy_loss_J'] * 1e3:.2f} mJ of {c['supply_J'] * 1e3:.1f} mJ drawn, energy books closed to "
                  f"{c['energy_balance_error']:.1e}, R_e {c['R_e_ohm']:.1f} ohm")
        print(f"wrote {', '.join(doc['files'].values())}")
    return 0
