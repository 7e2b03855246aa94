r"""Calibration of the default actuator to the published electrical behaviour, under buildability constraints.

The thesis gives no drawing dimensions.  The default cross-sections are found by fitting dimensions of
both magnets so that the FEA flux linkage :math:`\lambda(gap, i)` matches the published saturable LPM
(Table B.1 with (4.6)) at the calibration points of docs/theory.md §3 — the control region, gap <= 2 mm, with
0.10 and 0.25 mm at 20 A added for both magnets.  The targets are stated point by point ("within ±20 %
at every calibration point"), so the fit is **minimax**: with two bound variables :math:`t_\lambda, t_F`,

.. math:: \min\; t_\lambda + w_F t_F \quad\text{s.t.}\quad |\ln(\lambda_k/\lambda_{ref,k})| \le t_\lambda,
          \; |\ln(F_k/F_{ref,k})| \le t_F \;\forall k,

with the valve force :math:`F = T/l_v` weighted by :data:`FORCE_WEIGHT`: the force follows from the same
coenergy, but a 2-D section cannot have both the published LPM's unsaturated inductance at 1.5 mm and its
saturated force near the seat (the first asks for wide pole faces, the second for narrow ones), so the
force's target (±35 %, docs/theory.md §3) is also a hard constraint.  Buildability enters as **constraints of the
optimiser**, not penalties (derivative-free COBYQA, ``scipy.optimize.minimize``):

* **pivot clearance** — a bound: the inner pole edge lies at least ``pivot_clearance_m`` (default 4 mm)
  from the pivot axis (the torsion bar, Sec. 4.1);
* **resultant radius** — nonlinear inequalities: T/F_n within ±15 % of the published l_m at every
  calibration point, F_n the total normal force on the armature from the same Maxwell-stress band;
* **one armature plate** — both magnets share the stack depth and the armature thickness; the plate
  reaches 3 mm past the outer pole edges and at least 2 mm past the valve lever.

Free: the shared depth and armature thickness; per magnet the inner pole edge, the pole (leg) width, the
window width, the root thickness and the pole shoes (overhang and thickness: T-shaped poles widen the face,
and their thin tips saturate first, which a plain U-core cannot do).  The start is the documented
:data:`START`, not a previous result.  Run ``python pipeline.py calibrate --fit``; the defaults in
``geometry/params.py`` (``DEFAULTS``) and ``docs/calibration.md`` record the result.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence

import numpy as np
from scipy.optimize import minimize

from fem.driver import SolverSettings, magnet_model, materials_for
from fem.post import evaluate_point
from geometry import Actuator, MagnetGeometry, MeshSettings, estimate_end_winding_inductance
from geometry.buildability import allowed_inertia, armature_inertia, copper_fill, stem_clearance
from lpm.published import LEVER_MAGNET_M, LEVER_VALVE_M, MAGNETS
from lpm.saturable import TABLE_B1
from lpm.saturable import flux_linkage as lpm_flux
from lpm.saturable import force as lpm_force

__all__ = ["CALIBRATION_POINTS", "INFORMATIONAL_POINTS", "FITTED", "SHARED", "START", "BOUNDS", "FORCE_WEIGHT",
           "RADIUS_TOLERANCE", "FORCE_TOLERANCE", "evaluate", "calibrate", "apply", "report_rows", "CalibrationResult",
           "INERTIA_TOLERANCE", "MAX_COPPER_FILL", "buildable_margins"]

#: (magnet, gap_mm, current_A) of docs/theory.md §3's calibration table, with 0.10 and 0.25 mm at 20 A for both magnets
CALIBRATION_POINTS = [
    ("opener", 0.10, 10.0), ("opener", 0.10, 20.0), ("opener", 0.25, 20.0), ("opener", 0.50, 10.0),
    ("opener", 0.50, 20.0), ("opener", 1.00, 20.0), ("opener", 1.50, 5.5), ("opener", 1.50, 20.0),
    ("opener", 2.00, 40.0),
    ("closer", 0.10, 20.0), ("closer", 0.25, 20.0), ("closer", 0.50, 20.0), ("closer", 1.00, 20.0),
    ("closer", 1.50, 7.0), ("closer", 1.50, 20.0), ("closer", 2.00, 40.0),
]
INFORMATIONAL_POINTS = [("opener", 4.00, 20.0), ("opener", 8.00, 40.0), ("closer", 4.00, 20.0),
                        ("closer", 8.00, 40.0)]

#: Per-magnet free dimensions [m] (the inner pole edge is fitted, the pole-centre radius follows from it).
FITTED = ("inner_edge_m", "pole_width_m", "window_width_m", "root_thickness_m", "pole_shoe_m", "pole_shoe_height_m")
#: Dimensions both magnets share: one armature plate.
SHARED = ("depth_m", "armature_thickness_m")
#: The documented start (docs/calibration.md): N = 50, M400-50A, pole width 10-14 mm, depth 120-160 mm
#: with the inner pole edge just outside the pivot clearance and small shoes (not a previous result).
START = {"depth_m": 0.150, "armature_thickness_m": 9.0e-3, "inner_edge_m": 4.5e-3, "pole_width_m": 13.0e-3,
         "window_width_m": 9.0e-3, "root_thickness_m": 9.0e-3, "pole_shoe_m": 1.0e-3, "pole_shoe_height_m": 1.2e-3}
BOUNDS = {"depth_m": (0.10, 0.20), "armature_thickness_m": (6e-3, 14e-3), "inner_edge_m": (None, 12e-3),
          "pole_width_m": (7e-3, 18e-3), "window_width_m": (6e-3, 16e-3), "root_thickness_m": (6e-3, 16e-3),
          "pole_shoe_m": (0.0, 5e-3), "pole_shoe_height_m": (0.6e-3, 1.6e-3)}
FORCE_WEIGHT = 0.25
RADIUS_TOLERANCE = 0.15
#: docs/theory.md §3: the FEA valve force within ±35 % of the published LPM's at every calibration point.
FORCE_TOLERANCE = 0.35
#: ``--buildable``: the plate's inertia within this of what Table B.2 allows, the copper fill at most this.
INERTIA_TOLERANCE = 0.15
MAX_COPPER_FILL = 0.6
#: The armature plate reaches this far past the outer pole edge [m], and at least this far past l_v.
PLATE_OVERHANG_M = 3.0e-3
LEVER_OVERHANG_M = 2.0e-3


def apply(geom: MagnetGeometry, values: dict) -> MagnetGeometry:
    """Return the geometry with the calibrated values (``inner_edge_m`` sets the pole-centre radius)."""
    kw = {k: v for k, v in values.items() if k != "inner_edge_m"}
    g = dataclasses.replace(geom, **kw)
    if "inner_edge_m" in values:
        centre = values["inner_edge_m"] + g.pole_width_m + g.pole_shoe_m + g.window_width_m / 2
        g = dataclasses.replace(g, pole_center_radius_m=centre)
    return dataclasses.replace(g, end_winding_inductance_H=estimate_end_winding_inductance(g))


def _plate(act: Actuator) -> Actuator:
    """Both magnets on one armature plate: the same extent, reaching past the outer poles and the lever."""
    end = max(max(act.magnet(m).pole_edges_m[3] for m in MAGNETS) + PLATE_OVERHANG_M,
              LEVER_VALVE_M + LEVER_OVERHANG_M)
    return dataclasses.replace(act, opener=dataclasses.replace(act.opener, armature_end_m=end),
                               closer=dataclasses.replace(act.closer, armature_end_m=end))


def evaluate(geom: MagnetGeometry, points: Sequence[tuple[float, float]], mesh: MeshSettings | None = None,
             settings: SolverSettings | None = None) -> list[dict]:
    """FEA vs published LPM at ``points`` (those of ``geom.name``), one mesh per gap.

    Each row: flux linkage and valve force of both, their relative errors, and the resultant radius
    T/F_n [m] with its error against the published l_m.
    """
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
                             force_error=r.force_valve_N / f_ref - 1,
                             resultant_radius_m=r.resultant_radius_m,
                             radius_error=r.resultant_radius_m / LEVER_MAGNET_M[geom.name] - 1,
                             converged=r.converged))
    return rows


@dataclasses.dataclass(frozen=True)
class CalibrationResult:
    """The calibrated actuator, the values found, the rows at the calibration points and the optimiser's outcome."""

    actuator: Actuator
    values: dict
    rows: list
    objective: float
    evaluations: int
    success: bool
    message: str


def _unpack(x, names):
    return dict(zip(names, (float(v) for v in x), strict=True))


def buildable_margins(act: Actuator) -> np.ndarray:
    """Return the ``--buildable`` constraints of an actuator, each >= 0 when met (geometry.buildability).

    The plate's inertia about the pivot within :data:`INERTIA_TOLERANCE` of what Table B.2's identified mass
    allows, each coil's copper fill at most :data:`MAX_COPPER_FILL`, the stem-side pole edge inside the stem
    allowance (in mm, so that all are of order one).
    """
    r = armature_inertia(act.opener) / allowed_inertia()
    return np.array([INERTIA_TOLERANCE - (r - 1.0), INERTIA_TOLERANCE + (r - 1.0),
                     *(MAX_COPPER_FILL - copper_fill(act.magnet(m)) for m in MAGNETS),
                     stem_clearance(act.opener) * 1e3])


def calibrate(act: Actuator, *, max_evaluations: int = 400, verbose: bool = False,
              log: Callable[[str], None] = print, buildable: bool = False) -> CalibrationResult:
    """Fit :data:`SHARED` and, per magnet, :data:`FITTED` dimensions under the buildability constraints.

    ``buildable``: also the mechanics and winding constraints of :func:`buildable_margins`.
    """
    names = list(SHARED) + [f"{m}.{k}" for m in MAGNETS for k in FITTED]
    clearance = {m: act.magnet(m).pivot_clearance_m for m in MAGNETS}
    lo, hi, x0 = [], [], []
    for n in names:
        k = n.split(".")[-1]
        b = BOUNDS[k]
        lo.append(clearance[n.split(".")[0]] if k == "inner_edge_m" else b[0])
        hi.append(b[1])
        x0.append(max(START[k], lo[-1]))
    scale = np.array([max(abs(v), 1e-3) for v in x0])
    lo_b, hi_b = np.array(lo, float), np.array(hi, float)
    mesh = act.mesh
    cache: dict = {}

    def actuator_at(x: np.ndarray):
        # COBYQA may probe a point a little outside the bounds; the geometry is evaluated inside them
        vals = _unpack(np.clip(np.asarray(x) * scale, lo_b, hi_b), names)
        shared = {k: vals[k] for k in SHARED}
        per = {m: {**shared, **{k: vals[f"{m}.{k}"] for k in FITTED}} for m in MAGNETS}
        return _plate(Actuator(opener=apply(act.opener, per["opener"]), closer=apply(act.closer, per["closer"]),
                               mesh=mesh)), vals

    def rows_at(x: np.ndarray):
        key = tuple(np.round(np.asarray(x), 12))
        if key not in cache:
            a, _ = actuator_at(x)
            cache[key] = [r for m in MAGNETS for r in evaluate(a.magnet(m), CALIBRATION_POINTS, mesh)]
        return cache[key]

    n = len(names)

    def errors(z: np.ndarray):
        rows = rows_at(z[:n])
        return (np.array([math.log1p(r["flux_error"]) for r in rows]),
                np.array([math.log1p(r["force_error"]) for r in rows]),
                np.array([r["radius_error"] for r in rows]))

    def objective(z: np.ndarray):
        if verbose:
            el, ef, er = errors(z)
            log(f"t_lambda {z[n]:.4f} t_F {z[n + 1]:.4f}  worst lambda {np.max(np.abs(np.expm1(el))):.1%} "
                f"force {np.max(np.abs(np.expm1(ef))):.1%}  radius {er.min():+.1%}..{er.max():+.1%}")
        return z[n] + FORCE_WEIGHT * z[n + 1]

    def margins(z: np.ndarray
    ):  # every entry >= 0: the minimax bounds, |T/F_n / l_m - 1| <= 15 %, |F/F_ref - 1| <= 35 %
        el, ef, er = errors(z)
        rel_F = np.expm1(ef)
        extra = buildable_margins(actuator_at(z[:n])[0]) if buildable else []
        return np.concatenate([z[n] - el, z[n] + el, z[n + 1] - ef, z[n + 1] + ef,
                               RADIUS_TOLERANCE - er, RADIUS_TOLERANCE + er,
                               FORCE_TOLERANCE - rel_F, FORCE_TOLERANCE + rel_F, extra])

    z0 = np.array(x0) / scale
    el, ef, _ = errors(z0)
    z0 = np.concatenate([z0, [np.max(np.abs(el)), np.max(np.abs(ef))]])
    bounds = list(zip(np.array(lo) / scale, np.array(hi) / scale, strict=True)) + [(0.0, 2.0), (0.0, 2.0)]
    res = minimize(objective, z0, method="COBYQA", bounds=bounds, constraints=[{"type": "ineq", "fun": margins}],
                   options={"maxfev": max_evaluations, "initial_tr_radius": 0.1, "final_tr_radius": 2e-3})
    best, vals = actuator_at(res.x[:n])
    rows = [r for m in MAGNETS for r in evaluate(best.magnet(m), CALIBRATION_POINTS + INFORMATIONAL_POINTS, mesh)]
    return CalibrationResult(best, vals, rows, float(res.fun), int(res.nfev), bool(res.success), str(res.message))


def report_rows(rows: list[dict]) -> str:
    """Markdown table of FEA vs published LPM, with the resultant radius."""
    out = ["| magnet | gap mm | i A | λ FEA Wb | λ LPM Wb | λ err % | F FEA N | F LPM N | F err % "
           "| T/F_n mm | vs l_m |",
           "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| {r['magnet']} | {r['gap_mm']:.2f} | {r['current_A']:g} | {r['flux_linkage_Wb']:.4f} | "
                   f"{r['flux_linkage_ref_Wb']:.4f} | {100 * r['flux_error']:+.1f} | {r['force_valve_N']:.0f} | "
                   f"{r['force_ref_N']:.0f} | {100 * r['force_error']:+.1f} | {r['resultant_radius_m'] * 1e3:.1f} | "
                   f"{100 * r['radius_error']:+.1f} |")
    return "\n".join(out)
