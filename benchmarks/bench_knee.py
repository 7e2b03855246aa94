"""Held-out FEA points near the seat against an identified plant's tables: how well the grid resolves the knee.

    python benchmarks/bench_knee.py DIR

``DIR``: the output directory of ``python pipeline.py run`` (or ``tables`` + ``fit``).  For both magnets it
solves the FEA directly (default mesh and solver) at gaps 0.01, 0.04 and 0.08 mm and currents 1.5-4.5 A (the
holding and landing currents, across the iron's saturation knee) and prints the relative error of the plant's
interpolated flux linkage and force there, then the worst of each.
"""

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def main():
    """Print the held-out errors of the plant tables of ``DIR``."""
    from clapper_control.models import control_magnets
    from fem.driver import SolverSettings, magnet_model, materials_for
    from fem.post import evaluate_point
    from fit.io import load_model
    from geometry import MeshSettings, default_closer, default_opener

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("model")
    a = ap.parse_args()
    mags = control_magnets(load_model(a.model))
    for geom in (default_opener(), default_closer()):
        mats, table = materials_for(geom), mags.plant[geom.name]
        worst = [0.0, 0.0]
        for gap_mm in (0.01, 0.04, 0.08):
            model = magnet_model(geom, gap_mm * 1e-3, MeshSettings(), SolverSettings(), mats)
            for i in (1.5, 2.7, 3.5, 4.5):
                r = evaluate_point(model, model.solve(i * geom.turns), geom, virtual_work=False)
                el = table.flux(gap_mm * 1e-3, i) / r.flux_linkage_Wb - 1
                ef = table.force(gap_mm * 1e-3, i) / r.force_valve_N - 1
                worst = [max(worst[0], abs(el)), max(worst[1], abs(ef))]
                print(f"{geom.name} {gap_mm:5.2f} mm {i:4.1f} A  flux {el:+.2%}  force {ef:+.2%}")
        print(f"{geom.name}: worst flux {worst[0]:.2%}, force {worst[1]:.2%}")


if __name__ == "__main__":
    main()
