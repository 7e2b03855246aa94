"""Wall time of a full FEA table regeneration (issue 3 benchmark).

    python benchmarks/bench_tables.py [--grid thesis] [--workers 1,2]

For each worker count: a fresh output directory, ``pipeline.py tables`` for both
magnets over the grid (default: thesis, 2 x 400 points) at the default mesh,
through the real command line.  Prints wall time, per-point cost, the
speed-up from 1 to N workers and the mesh sizes.
"""

import json
import os
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def main():
    """Run the benchmark and print its figures."""
    grid = "thesis"
    workers = [1, 2]
    args = sys.argv[1:]
    if "--grid" in args:
        grid = args[args.index("--grid") + 1]
    if "--workers" in args:
        workers = [int(w) for w in args[args.index("--workers") + 1].split(",")]
    times = {}
    for w in workers:
        with tempfile.TemporaryDirectory() as d:
            t = time.perf_counter()
            out = subprocess.run([sys.executable, os.path.join(ROOT, "pipeline.py"), "tables", "--grid", grid,
                                  "--workers", str(w), "--out", d, "--json", "--field-points", ""],
                                 capture_output=True, text=True, cwd=ROOT)
            wall = time.perf_counter() - t
            if out.returncode not in (0, 1):
                sys.exit(out.stderr)
            s = json.loads(out.stdout)
            n = sum(v["points"] for v in s["magnets"].values())
            bad = sum(len(v["unconverged"]) + len(v["failed"]) for v in s["magnets"].values())
            nodes = [x for v in s["magnets"].values() for x in v["mesh_nodes"]]
            times[w] = wall
            print(f"workers {w}: {n} points in {wall:.1f} s wall (command incl. start-up and plots), "
                  f"{wall / n * 1e3:.0f} ms/point wall, {w * wall / n * 1e3:.0f} ms/point per core; "
                  f"unconverged/failed {bad}; nodes {min(nodes)}-{max(nodes)}", flush=True)
    if 1 in times:
        for w, t in times.items():
            if w != 1:
                print(f"speed-up 1 -> {w} workers: {times[1] / t:.2f}x")


if __name__ == "__main__":
    main()
