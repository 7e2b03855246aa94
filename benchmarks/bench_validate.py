"""``validate`` at scale: 10^4, 10^5 and 10^6 measured rows against one magnet's FEA tables.

    python benchmarks/bench_validate.py TABLE_DIR [--rows 10000 100000 1000000]

TABLE_DIR holds ``fea_opener.nc`` (e.g. from ``pipeline.py run``).  Each size runs in a fresh
process (``pipeline.py validate``) so its peak memory is its own; prints wall time and peak RSS.
Issue 15's target: 10^6 rows in <= 10 s and <= 1 GB.
"""

import argparse
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")


def write_rows(path, n, seed=0):
    """``n`` distinct (gap, current, force) rows inside the thesis grid (force: a plausible positive value)."""
    rng = np.random.default_rng(seed)
    gap = rng.uniform(0.0, 8.0, n)
    cur = rng.uniform(0.5, 40.0, n)
    F = 50.0 + 900.0 * cur / 40.0 / (1.0 + gap)
    with open(path, "w") as fh:
        fh.write("gap_mm,current_A,force_N\n")
        np.savetxt(fh, np.column_stack([gap, cur, F]), fmt="%.9g", delimiter=",")


def main():
    """Run the benchmark and print its figures."""
    ap = argparse.ArgumentParser()
    ap.add_argument("tables")
    ap.add_argument("--rows", type=int, nargs="+", default=[10_000, 100_000, 1_000_000])
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        for n in a.rows:
            csv = os.path.join(tmp, f"rows_{n}.csv")
            write_rows(csv, n)
            cmd = [sys.executable, "-c", "import resource, runpy, sys; sys.argv = sys.argv[1:]; "
                   "rc = 0\ntry:\n    runpy.run_path(sys.argv[0], run_name='__main__')\nexcept SystemExit as e:\n"
                   "    rc = e.code or 0\nprint('maxrss_kB', resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, "
                   "file=sys.stderr)\nsys.exit(rc)",
                   os.path.join(ROOT, "pipeline.py"), "validate", "--measured", csv, "--magnet", "opener",
                   "--tables", a.tables, "--out", os.path.join(tmp, f"out_{n}"), "--json"]
            t0 = time.perf_counter()
            p = subprocess.run(cmd, capture_output=True, text=True)
            wall = time.perf_counter() - t0
            rss = [ln for ln in p.stderr.splitlines() if ln.startswith("maxrss_kB")]
            rss_mb = int(rss[-1].split()[1]) / 1024 if rss else float("nan")
            status = "ok" if p.returncode == 0 else f"exit {p.returncode}: {p.stderr.strip().splitlines()[0]}"
            print(f"{n:>9d} rows: {wall:6.2f} s wall, peak RSS {rss_mb:7.1f} MB ({status})", flush=True)


if __name__ == "__main__":
    main()
