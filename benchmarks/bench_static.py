"""Per-solve wall time and Newton iterations of the static solver (issue 2 benchmark).

    python benchmarks/bench_static.py

For both magnets across the thesis gap grid (a subset by default, ``--all`` for
all 20 gaps): nodes per mesh, time of a nonlinear solve from zero, and the
median time per solve with continuation over the 20 thesis MMFs (without and
with the two extra virtual-work solves).  One process, one core.
"""

import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from fem.driver import SolverSettings, magnet_model, materials_for, solve_gap_sweep  # noqa: E402
from geometry import MeshSettings, default_closer, default_opener  # noqa: E402

GAPS = [0.02, 0.03, 0.05, 0.07, 0.10, 0.13, 0.20, 0.33, 0.49, 0.66, 0.99, 1.32, 1.98, 2.63, 3.29, 3.95, 4.61,
        5.27, 6.58, 8.00]
MMFS = np.array([10, 25, 50, 100, 200, 300, 400, 500, 600, 800, 1000, 1250, 1500, 1750, 2000, 2250, 2500, 3000,
                 3750, 5000], float)


def main():
    """Run the benchmark and print its figures."""
    gaps = GAPS if "--all" in sys.argv else [0.02, 0.10, 0.49, 1.98, 8.00]
    print(f"{'magnet':7} {'gap mm':>6} {'nodes':>6} {'mesh s':>7} {'zero s':>7} {'zero it':>7} "
          f"{'cont s/pt':>9} {'cont it':>7} {'+vw s/pt':>8}")
    per_pt, per_pt_vw = [], []
    for geom in (default_opener(), default_closer()):
        mats = materials_for(geom)
        for gap in gaps:
            t = time.perf_counter()
            model = magnet_model(geom, gap * 1e-3, MeshSettings(), SolverSettings(), mats)
            t_mesh = time.perf_counter() - t
            t = time.perf_counter()
            s0 = model.solve(1000.0)
            t_zero = time.perf_counter() - t
            res = {}
            for vw in (False, True):
                t = time.perf_counter()
                out, _ = solve_gap_sweep(geom, gap * 1e-3, MMFS, MeshSettings(), SolverSettings(virtual_work=vw),
                                         mats)
                res[vw] = (time.perf_counter() - t - t_mesh) / len(MMFS), out
            its = np.median([r.newton_iterations for r in res[False][1].values()])
            per_pt.append(res[False][0])
            per_pt_vw.append(res[True][0])
            print(f"{geom.name:7} {gap:6.2f} {model.md.nodes:6d} {t_mesh:7.3f} {t_zero:7.3f} {s0.newton_iterations:7d} "
                  f"{res[False][0]:9.3f} {its:7.1f} {res[True][0]:8.3f}", flush=True)
    print(f"median per converged solve with continuation: {np.median(per_pt):.3f} s "
          f"(with virtual-work torque: {np.median(per_pt_vw):.3f} s)")


if __name__ == "__main__":
    main()
