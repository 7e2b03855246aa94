"""The plunger actuator against the Modelica library's stationary FEA (fit/data/msl_solenoid_fea.csv).

    python benchmarks/bench_plunger.py [--order 2] [--quick]

Prints, at 1.2 A:

* the validation table at the reference's 20 positions (ours, the reference and the error of inductance,
  armature flux and force), with both force methods;
* mesh convergence at 0.25, 1 and 5 mm (element sizes x1, x0.5) for P1 and P2;
* the open boundary: the air disc at 4 and 8 actuator sizes;
* the readings the dimensions leave open: coil inner radius at the armature (no guide clearance) instead of beyond it;
* wall time per point.
"""

import argparse
import dataclasses
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from fem.axisym import (  # noqa: E402
    build_axisym_model,
    flux_linkage,
    flux_through_disc,
    maxwell_force_z,
    solve_axisym,
    virtual_work_force_z,
)
from fem.materials import STEEL_9SMNPB28  # noqa: E402
from fit.reference import PLUNGER_REFERENCE_CURRENT_A as I_REF  # noqa: E402
from fit.reference import plunger_fea_reference  # noqa: E402
from geometry.plunger import ARMATURE, STATOR, PlungerGeometry, build_plunger_mesh  # noqa: E402


def point(geom, gap, order=2, scale=1.0, far=4.0, material=STEEL_9SMNPB28, vw=False):
    """(L [H], armature flux [Wb], Maxwell force [N], virtual-work force [N] or None, seconds, nodes)."""
    t0 = time.perf_counter()
    mesh = build_plunger_mesh(geom, gap, size_scale=scale, air_radius_factor=far)
    model = build_axisym_model(mesh, {STATOR: material, ARMATURE: material}, order=order)
    sol = solve_axisym(model, I_REF)
    L = flux_linkage(model, sol) / I_REF
    z0 = geom.pole_face_z_m + gap
    phi = max(flux_through_disc(model, sol, geom.r_armature_m * (1 - 1e-6), z)
              for z in np.linspace(z0 + 1e-6, z0 + geom.l_armature_m - 1e-6, 200))
    F = maxwell_force_z(model, sol)
    Fv = virtual_work_force_z(model, sol) if vw else None
    return L, phi, F, Fv, time.perf_counter() - t0, mesh.p.shape[1]


def main():
    """Run the benchmark and print its figures."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--order", type=int, default=2)
    ap.add_argument("--quick", action="store_true", help="the validation table only at 0.25, 1 and 5 mm")
    a = ap.parse_args()
    ref = plunger_fea_reference()
    geom = PlungerGeometry()
    keep = [k for k, x in enumerate(ref["x_m"]) if not a.quick or round(x * 1e3, 2) in (0.25, 1.0, 5.0)]
    print(f"validation at {I_REF} A, P{a.order}, default mesh (errors: ours / reference - 1; forces are negative)")
    print("| x mm | L H | ref | err | armature flux Wb | ref | err | F Maxwell N | F virtual work N | ref | err |"
          " s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    errs = {"L": [], "phi": [], "F": []}
    for k in keep:
        x = ref["x_m"][k]
        L, phi, F, Fv, dt, _ = point(geom, x, a.order, vw=True)
        e = (L / ref["inductance_H"][k] - 1, phi / ref["armature_flux_Wb"][k] - 1, F / ref["force_N"][k] - 1)
        for key, v in zip(errs, e, strict=True):
            errs[key].append(v)
        print(f"| {x * 1e3:.2f} | {L:.5f} | {ref['inductance_H'][k]:.5f} | {e[0]:+.2%} | {phi:.4e} | "
              f"{ref['armature_flux_Wb'][k]:.4e} | {e[1]:+.2%} | {F:.3f} | {Fv:.3f} | {ref['force_N'][k]:.3f} | "
              f"{e[2]:+.2%} | {dt:.1f} |")
    for key, v in errs.items():
        v = np.array(v)
        print(f"{key}: error from {v.min():+.2%} to {v.max():+.2%}, RMS {np.sqrt(np.mean(v ** 2)):.2%}")
    print("\nmesh convergence (L, armature flux, F Maxwell; nodes):")
    for gap in (0.25e-3, 1e-3, 5e-3):
        for order in (1, 2):
            for scale in (1.0, 0.5):
                L, phi, F, _, dt, n = point(geom, gap, order, scale)
                print(f"  {gap * 1e3:.2f} mm P{order} size x{scale:g}: L {L:.5f} H, phi {phi:.4e} Wb, F {F:.3f} N; "
                      f"{n} nodes, {dt:.1f} s")
    print("\nopen boundary (psi = 0 on a half disc of 4 and 8 actuator sizes), P2:")
    for gap in (0.25e-3, 5e-3):
        r4, r8 = point(geom, gap, far=4.0), point(geom, gap, far=8.0)
        print(f"  {gap * 1e3:.2f} mm: L {r4[0]:.5f} / {r8[0]:.5f} ({r4[0] / r8[0] - 1:+.2e}), "
              f"F {r4[2]:.3f} / {r8[2]:.3f} ({r4[2] / r8[2] - 1:+.2e})")
    print("\nthe reading left open: the coil's inner radius (default: the bore, 5.65 mm; here a 0.85 mm bobbin wall "
          "more, 6.5 mm), P2:")
    bobbin = dataclasses.replace(geom, coil_inner_radius_m=6.5e-3)
    for gap in (0.25e-3, 1e-3, 5e-3):
        base, other = point(geom, gap), point(bobbin, gap)
        print(f"  {gap * 1e3:.2f} mm: L {base[0]:.5f} / {other[0]:.5f} ({other[0] / base[0] - 1:+.2%}), "
              f"F {base[2]:.3f} / {other[2]:.3f} ({other[2] / base[2] - 1:+.2%})")
    print("\nmaterial through the B-H table machinery instead of the analytic law, P2:")
    table = STEEL_9SMNPB28.bh_curve()
    for gap in (0.25e-3, 5e-3):
        an, tb = point(geom, gap), point(geom, gap, material=table)
        print(f"  {gap * 1e3:.2f} mm: L {an[0]:.5f} / {tb[0]:.5f} ({tb[0] / an[0] - 1:+.2e}), "
              f"F {an[2]:.3f} / {tb[2]:.3f} ({tb[2] / an[2] - 1:+.2e})")


if __name__ == "__main__":
    main()
