"""Wall time of one thesis transient case (issue 4 benchmark).

    python benchmarks/bench_transient.py [--gap-mm 0.5] [--dt-us 10]

The opener at the given gap, the thesis waveform (42 V for 1.74 ms, reversal,
3.5 ms simulated), default mesh, Crank-Nicolson and backward Euler: prints the
FEA wall time, steps, Newton iterations, peaks and energy balance.
"""

import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from fem.driver import SolverSettings, magnet_model, materials_for  # noqa: E402
from fem.transient import run_transient  # noqa: E402
from geometry import MeshSettings, default_opener  # noqa: E402
from lpm.circuit import thesis_waveform  # noqa: E402


def main():
    """Run the benchmark and print its figures."""
    a = sys.argv[1:]
    gap = float(a[a.index("--gap-mm") + 1]) if "--gap-mm" in a else 0.5
    dt = float(a[a.index("--dt-us") + 1]) * 1e-6 if "--dt-us" in a else 10e-6
    g = default_opener()
    t = time.perf_counter()
    model = magnet_model(g, gap * 1e-3, MeshSettings(), SolverSettings(), materials_for(g))
    t_mesh = time.perf_counter() - t
    print(f"opener {gap} mm: mesh {model.md.nodes} nodes in {t_mesh:.2f} s")
    for name, theta in (("cn", 0.5), ("be", 1.0)):
        t = time.perf_counter()
        r = run_transient(model, g, thesis_waveform(), dt_s=dt, theta=theta)
        wall = time.perf_counter() - t
        print(f"{name}: {wall:.1f} s for {r.t_s.size - 1} steps of {dt * 1e6:g} us ({r.t_s[-1] * 1e3:.2f} ms), "
              f"{int(r.newton_iterations.sum())} Newton iterations; peak i {r.i_A.max():.3f} A, "
              f"peak F {r.force_valve_N.max():.1f} N, eddy loss {r.energy['eddy_loss_J'] * 1e3:.3f} mJ, "
              f"energy balance {r.energy['balance_error']:.1e}")


if __name__ == "__main__":
    main()
