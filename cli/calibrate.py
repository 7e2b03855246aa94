"""``pipeline.py calibrate``: the default geometry against SPEC §3's targets; ``--fit`` refits it."""

from __future__ import annotations

import dataclasses
import json
import sys

from fit.calibration import CALIBRATION_POINTS, FITTED, INFORMATIONAL_POINTS, calibrate_magnet, evaluate, report_rows
from lpm.published import MAGNETS

from .config import load_config

__all__ = ["register", "command", "calibration_report"]


def calibration_report(cfg, refit: bool = False, verbose: bool = False) -> dict:
    """Every calibration and informational point (FEA vs the published LPM) and the target summary."""
    rows = []
    for name in MAGNETS:
        geom = cfg.actuator.magnet(name)
        if refit:
            geom, _ = calibrate_magnet(geom, cfg.actuator.mesh, verbose=verbose)
            print(f"# {name}: " + json.dumps({k: getattr(geom, k) for k in FITTED}), file=sys.stderr)
        rows += evaluate(geom, CALIBRATION_POINTS + INFORMATIONAL_POINTS, cfg.actuator.mesh,
                         dataclasses.replace(cfg.solver, virtual_work=False))
    cal = [r for r in rows if (r["magnet"], r["gap_mm"], r["current_A"]) in set(CALIBRATION_POINTS)]
    summary = {
        "max_abs_flux_error": max(abs(r["flux_error"]) for r in cal),
        "max_abs_force_error": max(abs(r["force_error"]) for r in cal),
        "flux_within_20pct": all(abs(r["flux_error"]) <= 0.20 for r in cal),
        "force_within_35pct": all(abs(r["force_error"]) <= 0.35 for r in cal),
    }
    return {"points": rows, "summary": summary}


def command(args) -> int:
    """Run ``calibrate``."""
    cfg = load_config(args.config)
    rep = calibration_report(cfg, refit=args.fit, verbose=args.fit and not args.json)
    if args.json:
        print(json.dumps(rep, indent=1))
    else:
        print(report_rows(rep["points"]))
        print(json.dumps(rep["summary"]))
    return 0


def register(sub) -> None:
    """Add the ``calibrate`` subcommand."""
    c = sub.add_parser("calibrate", help="default geometry vs the published LPM (SPEC §3)")
    c.add_argument("--config")
    c.add_argument("--fit", action="store_true", help="refit the calibrated dimensions per magnet "
                                                      f"({', '.join(FITTED)})")
    c.add_argument("--json", action="store_true")
    c.set_defaults(func=command)
