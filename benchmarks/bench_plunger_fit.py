"""The LPM forms fitted to the plunger's FEA tables (do the hinged ones carry over, does fringing earn its place).

    python benchmarks/bench_plunger_fit.py [--order 2] [--gaps 12]

Solves the plunger's table (``fem.axisym.plunger_table``: log-spaced gaps 0.25-5 mm x currents 0.05-3 A,
axisymmetric FEA) and fits every form of ``lpm.forms.PLUNGER_FORMS`` with ``fit.plunger_fit.fit_plunger_forms``,
which is what ``fit --actuator plunger`` runs.  Prints each form's flux-linkage and force residuals, its BIC and
the selected form's targets (lambda RMS <= 4 %, max <= 10 %, force RMS <= 8 %).
"""

import argparse
import dataclasses
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from fem.axisym import plunger_table  # noqa: E402
from fem.materials import STEEL_9SMNPB28  # noqa: E402
from fit.plunger_fit import PLUNGER_TARGETS, fit_plunger_forms  # noqa: E402
from geometry.plunger import ARMATURE, STATOR, PlungerGeometry  # noqa: E402


def main():
    """Run the benchmark and print its figures."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--order", type=int, default=2)
    ap.add_argument("--gaps", type=int, default=12)
    a = ap.parse_args()
    t0 = time.perf_counter()
    geom = PlungerGeometry()
    ds = plunger_table(geom, a.gaps, a.order, {STATOR: STEEL_9SMNPB28, ARMATURE: STEEL_9SMNPB28})
    print(f"tables: {a.gaps} x {ds.sizes['current_A'] - 1} points at P{a.order} in {time.perf_counter() - t0:.0f} s")
    X, Ic = np.meshgrid(ds.gap_m.values, ds.current_A.values, indexing="ij")
    t1 = time.perf_counter()
    fits, selected = fit_plunger_forms(geom, X, Ic, ds.flux_linkage_Wb.values, -ds.force_N.values)
    print(f"fits: {time.perf_counter() - t1:.1f} s")
    print("| form | lambda RMS | lambda max | force RMS | force max | BIC | parameters |")
    print("|---|---|---|---|---|---|---|")
    for name, f in fits.items():
        params = ", ".join(f"{k} {v:.4g}" for k, v in dataclasses.asdict(f.params).items())
        print(f"| {name}{' (selected)' if name == selected else ''} | {f.lambda_rel_rms:.1%} | "
              f"{f.lambda_rel_max:.1%} | {f.force_rel_rms:.1%} | {f.force_rel_max:.1%} | {f.bic:.0f} | {params} |")
    s = fits[selected]
    for what, target in PLUNGER_TARGETS.items():
        v = getattr(s, what)
        print(f"target {what} <= {target:.0%}: {v:.1%} -> {'met' if v <= target else 'MISSED'}")


if __name__ == "__main__":
    main()
