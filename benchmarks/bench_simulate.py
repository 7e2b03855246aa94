"""Controller simulation at the issue's size: 200 random 1-5 bar cycles, flux sensing, 42 V, seed 0.

    python benchmarks/bench_simulate.py [--model DIR]

Prints the wall time and the statistics the issue's targets are stated in.
"""

import argparse
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from clapper_control.config import SimConfig  # noqa: E402
from clapper_control.simulation import run_simulation  # noqa: E402
from fit.io import load_model  # noqa: E402


def main():
    """Run the benchmark and print its figures."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--model")
    ap.add_argument("--cycles", type=int, default=200)
    a = ap.parse_args()
    t0 = time.perf_counter()
    model = load_model(a.model) if a.model else None
    doc, _ = run_simulation(SimConfig(), a.cycles, "random:1:5", model=model)
    wall = time.perf_counter() - t0
    print(f"{a.cycles} cycles ({doc['config']['model']}): {wall:.1f} s wall")
    for m, s in doc["summary"].items():
        iv, t98 = s["impact_velocity_m_per_s"], s["transition_98_s"]
        print(f"  {m}: landed {s['landed_fraction']:.1%}; impact mean {iv['mean']:.3f} std {iv['std']:.3f} "
              f"p95 {iv['p95']:.3f} max {iv['max']:.3f} m/s; 98-98 max {t98['max'] * 1e3:.2f} ms; "
              f"peak current {s['peak_current_A']['max']:.1f} A; energy mean {s['energy_J']['mean']:.3f} J")


if __name__ == "__main__":
    main()
