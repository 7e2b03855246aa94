"""``pipeline.py fit``: LM fits of the LPM to the FEA tables, lookup tables and C header, the gas-shape refit."""

from __future__ import annotations

import argparse
import dataclasses
import json
import os

from fit.gas_fit import fit_f1
from fit.identify import fea_table, identify_magnet
from fit.io import write_identification
from fit.lookup import LookupResolution
from fit.saturable_fit import FitError
from lpm import strict_json
from lpm.atomic import write_text_atomic
from lpm.published import MAGNETS

from .common import emit, read_table, writable_dir
from .config import family_geometry, load_config
from .errors import UsageError
from .plunger import fit_command
from .ranges import check

__all__ = ["command", "fit_stage"]


def fit_stage(datasets: dict, out: str, *, lookup_scale: float = 1.0, header_float32: bool = False):
    """Identify every magnet of ``datasets`` (magnet -> FEA Dataset) and refit the gas shape; write the files.

    ``lookup_scale`` multiplies the lookup tables' points per axis (the header's size goes with its square);
    ``header_float32`` stores the C header's tables as ``float``.  Returns (summary, {magnet: Identification},
    {magnet: FeaTable}, gas-fit document).
    """
    d = LookupResolution()
    resolution = dataclasses.replace(d, **{k: max(int(round(getattr(d, k) * lookup_scale)), 8) for k in
                                           ("n_gap", "n_cur", "n_lam", "pos_n_cur", "pos_n_lam")})
    summary = {"magnets": {}}
    idents, tables = {}, {}
    for m, ds in datasets.items():
        tables[m] = fea_table(ds)
        try:
            idents[m] = identify_magnet(tables[m], resolution)
        except FitError as exc:
            raise UsageError(f"fit {m}: {exc}") from None
        doc = write_identification(idents[m], tables[m], out, header_float32)
        summary["magnets"][m] = {k: doc[k] for k in ("published_table_B1", "recommended", "lookup", "forms",
                                                     "selected")}
        summary["magnets"][m]["fits"] = {k: {kk: v[kk] for kk in ("parameters", "standard_errors", "residuals",
                                                                   "relative_to_published", "fit_region")}
                                         for k, v in doc["fits"].items()}
    gas = fit_f1()
    write_text_atomic(os.path.join(out, "gas_f1.json"), strict_json.dumps(gas, indent=1))
    summary["gas_f1"] = {k: v for k, v in gas.items() if k not in ("simulated_shape", "lift_grid_m")}
    return summary, idents, tables, gas


def command(args: argparse.Namespace) -> int:
    """Run ``fit``."""
    geom = family_geometry(args, load_config(args.config))
    if geom is not None:
        return fit_command(args, geom)
    magnets = list(MAGNETS) if args.magnet in (None, "both") else [args.magnet]
    datasets = {m: read_table(args.tables, m) for m in magnets}
    out = writable_dir(args.out or args.tables)
    check("--lookup-scale", args.lookup_scale)
    summary, _, _, gas = fit_stage(datasets, out, lookup_scale=args.lookup_scale, header_float32=args.header_float32)
    if emit(summary, args.json):
        for m, v in summary["magnets"].items():
            f = v["fits"]["control_region"]
            print(f"{m}: control-region fit {json.dumps(f['parameters'])}; lambda rms "
                  f"{f['residuals']['lambda_rms_Wb']:.2e} Wb; wrote {out}/lpm_{m}.json, lookup_{m}.nc, fluxdat_{m}.h")
            for name, fm in v["forms"].items():
                print(f"  form {name:18s} lambda rel RMS {fm['lambda_rel_rms']:.1%} max {fm['lambda_rel_max']:.1%}, "
                      f"force rel RMS {fm['force_rel_rms']:.1%} max {fm['force_rel_max']:.1%}, BIC {fm['bic']:.0f}"
                      + ("  <- selected" if name == v["selected"] else ""))
        print(f"gas f1: c = {gas['c1']:.4g}, {gas['c2_per_m']:.4g} 1/m, {gas['c3_per_m2']:.4g} 1/m^2 "
              f"(Table B.2: 0.997, 31.875, -11437.5)")
    return 0
