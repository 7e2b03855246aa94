"""Calibration of the default geometry to the published electrical behaviour (SPEC §3).

The thesis gives no drawing dimensions.  The default cross-section is found
by fitting a few dimensions of each magnet so that the FEA flux linkage
λ(gap, i) matches the published saturable LPM (Table B.1 with (4.6)) at the
calibration points of SPEC §3 (the control region, gap <= 2 mm).  The force
is *not* fitted: the valve force T/l_v then follows from the same coenergy
and is reported as a check.

Fitted per magnet (bounded least squares on log(λ_FEA/λ_ref),
``scipy.optimize.least_squares``, trust-region reflective with bounds):

* ``depth_m``                 stack depth (sets the pole area),
* ``pole_width_m``            radial pole width (area and saturation level),
* ``pole_center_radius_m``    mean pole radius (the wedge gap r·g/l_v at the poles),
* ``root_thickness_m``        root (yoke) thickness: where the core saturates first, which
                              separates the saturated flux from the gap permeance.

Everything else keeps its physical default (window, legs, root, armature,
coil).  The end-winding inductance is estimated from the coil geometry, not fitted.
Run with ``python pipeline.py calibrate [--fit]``; the defaults in ``geometry/params.py``
(``DEFAULTS``) and ``docs/calibration.md`` record the result.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np

from fem.driver import SolverSettings, magnet_model, materials_for
from fem.post import evaluate_point
from geometry import MagnetGeometry, MeshSettings
from lpm.saturable import TABLE_B1
from lpm.saturable import flux_linkage as lpm_flux
from lpm.saturable import force as lpm_force

from .lsq import least_squares_fit

__all__ = ["CALIBRATION_POINTS", "INFORMATIONAL_POINTS", "FITTED", "BOUNDS", "evaluate", "calibrate_magnet",
           "report_rows"]

#: (magnet, gap_mm, current_A) of SPEC §3's calibration table
CALIBRATION_POINTS = [
    ("opener", 0.10, 10.0), ("opener", 0.50, 10.0), ("opener", 0.50, 20.0), ("opener", 1.00, 20.0),
    ("opener", 1.50, 5.5), ("opener", 1.50, 20.0), ("opener", 2.00, 40.0),
    ("closer", 0.50, 20.0), ("closer", 1.00, 20.0), ("closer", 1.50, 7.0), ("closer", 1.50, 20.0),
    ("closer", 2.00, 40.0),
]
INFORMATIONAL_POINTS = [("opener", 4.00, 20.0), ("opener", 8.00, 40.0), ("closer", 4.00, 20.0),
                        ("closer", 8.00, 40.0)]

FITTED = ("depth_m", "pole_width_m", "pole_center_radius_m", "root_thickness_m")
BOUNDS = {"depth_m": (0.08, 0.20), "pole_width_m": (6e-3, 16e-3), "pole_center_radius_m": (12e-3, 26e-3),
          "root_thickness_m": (5e-3, 16e-3)}


def evaluate(geom: MagnetGeometry, points, mesh: MeshSettings | None = None,
             settings: SolverSettings | None = None) -> list[dict]:
    """FEA vs published LPM at ``points`` (those of ``geom.name``), one mesh per gap."""
    mesh = mesh or MeshSettings()
    settings = settings or SolverSettings(virtual_work=False)
    mats = materials_for(geom)
    p = TABLE_B1[geom.name]
    rows = []
    pts = [(g, i) for (m, g, i) in points if m == geom.name]
    for gap_mm in sorted({g for g, _ in pts}):
        model = magnet_model(geom, gap_mm * 1e-3, mesh, settings, mats)
        a = None
        for i in sorted(i for g, i in pts if g == gap_mm):
            sol = model.solve(i * geom.turns, a, tol=settings.tol)
            a = sol.a
            r = evaluate_point(model, sol, geom, virtual_work=settings.virtual_work)
            lam_ref = float(lpm_flux(p, gap_mm * 1e-3, i))
            f_ref = float(lpm_force(p, gap_mm * 1e-3, i))
            rows.append(dict(magnet=geom.name, gap_mm=gap_mm, current_A=i,
                             flux_linkage_Wb=r.flux_linkage_Wb, flux_linkage_ref_Wb=lam_ref,
                             flux_error=r.flux_linkage_Wb / lam_ref - 1,
                             force_valve_N=r.force_valve_N, force_ref_N=f_ref,
                             force_error=r.force_valve_N / f_ref - 1, converged=r.converged))
    return rows


def calibrate_magnet(geom: MagnetGeometry, mesh: MeshSettings | None = None, verbose: bool = False):
    """Fit ``FITTED`` dimensions of ``geom`` to the calibration λ; returns (geometry, result)."""
    x0 = np.array([getattr(geom, k) for k in FITTED])
    lo = np.array([BOUNDS[k][0] for k in FITTED])
    hi = np.array([BOUNDS[k][1] for k in FITTED])

    def with_x(x):
        return dataclasses.replace(geom, **{k: float(v) for k, v in zip(FITTED, x, strict=True)})

    def resid(x):
        g = with_x(x)
        try:
            g.validate()
        except ValueError:
            return np.full(sum(1 for m, *_ in CALIBRATION_POINTS if m == geom.name), 10.0)
        rows = evaluate(g, CALIBRATION_POINTS, mesh)
        r = np.array([np.log1p(row["flux_error"]) for row in rows])
        if verbose:
            print(json.dumps({k: float(v) for k, v in zip(FITTED, x, strict=True)}), np.round(100 * r, 2).tolist(),
                  flush=True)
        return r

    res = least_squares_fit(resid, x0, bounds=(lo, hi), x_scale=x0, diff_step=2e-2, xtol=1e-3, ftol=1e-4,
                            max_nfev=60)
    return with_x(res.theta), res


def report_rows(rows: list[dict]) -> str:
    """Markdown table of FEA vs published LPM."""
    out = ["| magnet | gap mm | i A | λ FEA Wb | λ LPM Wb | λ err % | F FEA N | F LPM N | F err % |",
           "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| {r['magnet']} | {r['gap_mm']:.2f} | {r['current_A']:g} | {r['flux_linkage_Wb']:.4f} | "
                   f"{r['flux_linkage_ref_Wb']:.4f} | {100 * r['flux_error']:+.1f} | {r['force_valve_N']:.0f} | "
                   f"{r['force_ref_N']:.0f} | {100 * r['force_error']:+.1f} |")
    return "\n".join(out)
