"""``pipeline.py calibrate``: the default geometry against docs/theory.md §3's targets; ``--fit`` refits it."""

from __future__ import annotations

import argparse
import sys

from fit.calibration import (
    CALIBRATION_POINTS,
    INFORMATIONAL_POINTS,
    RADIUS_TOLERANCE,
    calibrate,
    evaluate,
    report_rows,
)
from geometry.buildability import buildability
from lpm import strict_json
from lpm.published import MAGNETS

from .config import Config, load_config
from .errors import UsageError
from .ranges import check

__all__ = ["command", "calibration_report"]


def _summary(rows: list[dict]) -> dict:
    cal = [r for r in rows if (r["magnet"], r["gap_mm"], r["current_A"]) in set(CALIBRATION_POINTS)]
    return {
        "max_abs_flux_error": max(abs(r["flux_error"]) for r in cal),
        "max_abs_force_error": max(abs(r["force_error"]) for r in cal),
        "max_abs_radius_error": max(abs(r["radius_error"]) for r in cal),
        "flux_within_20pct": all(abs(r["flux_error"]) <= 0.20 for r in cal),
        "force_within_35pct": all(abs(r["force_error"]) <= 0.35 for r in cal),
        "radius_within_15pct": all(abs(r["radius_error"]) <= RADIUS_TOLERANCE for r in cal),
    }


def calibration_report(cfg: Config, refit: bool = False, verbose: bool = False, max_evaluations: int = 450,
                       buildable: bool = False) -> dict:
    """Every calibration and informational point (FEA vs the published LPM), the target summary, buildability.

    With ``refit`` the calibration runs first (from its documented start, ``buildable``: with the mechanics and
    winding constraints) and its values are reported.
    """
    out = {}
    act = cfg.actuator
    if refit:
        res = calibrate(cfg.actuator, max_evaluations=max_evaluations, verbose=verbose,
                        log=lambda s: print(s, file=sys.stderr, flush=True), buildable=buildable)
        rows, act = res.rows, res.actuator
        out["calibrated"] = {"values": res.values, "evaluations": res.evaluations, "objective": res.objective,
                             "optimizer": res.message,
                             "geometry": {m: {k: getattr(res.actuator.magnet(m), k) for k in
                                              ("depth_m", "pole_center_radius_m", "pole_width_m", "window_width_m",
                                               "root_thickness_m", "pole_shoe_m", "armature_thickness_m",
                                               "armature_end_m")} for m in MAGNETS}}
    else:
        rows = [r for m in MAGNETS for r in evaluate(cfg.actuator.magnet(m), CALIBRATION_POINTS + INFORMATIONAL_POINTS,
                                                     cfg.actuator.mesh)]
    return {"points": rows, "summary": _summary(rows), "buildability": buildability(act), **out}


def command(args: argparse.Namespace) -> int:
    """Run ``calibrate``."""
    cfg = load_config(args.config)
    check("--max-evaluations", args.max_evaluations, integer=True)
    if args.buildable and not args.fit:
        raise UsageError("calibrate: --buildable constrains the refit; give it with --fit")
    rep = calibration_report(cfg, refit=args.fit, verbose=args.fit and not args.json,
                             max_evaluations=args.max_evaluations, buildable=args.buildable)
    if args.json:
        print(strict_json.dumps(rep, indent=1))
    else:
        if "calibrated" in rep:
            print(strict_json.dumps(rep["calibrated"]["geometry"], indent=1))
        print(report_rows(rep["points"]))
        print(strict_json.dumps(rep["summary"]))
        print(strict_json.dumps({"buildability": rep["buildability"]}))
    return 0
