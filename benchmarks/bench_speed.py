"""Issue-16 speed rows, before and after in one run (wall time of the real commands).

    python benchmarks/bench_speed.py [--baseline REV] [--model DIR] [--rows tables,one,transient,...] [--tests]

The baseline is a git worktree of ``REV`` (default: the commit before the speed work, 1cfd395) checked out
in a temporary directory and run with the same interpreter; "after" is this tree.  Every row runs each
command once per tree, one after the other on an otherwise idle machine, into fresh output directories:

tables      ``tables --grid thesis`` (both magnets, default mesh, with its figures)
one         ``tables`` on a one-point grid file (start-up, meshing, netCDF, figures)
transient   ``transient --gap-mm 0.5`` (10 us steps, 3.5 ms)
simpub      ``simulate --cycles 200`` (published model)
simid       ``simulate --cycles 200 --model DIR`` (an identified model; needs ``--model``)
run         ``run`` from nothing (default: thesis grid)
tests       ``python -m pytest`` (with ``--tests``; minutes per tree)

Prints seconds before / after and the ratio.  For the grid it then prints, for this tree only, the
per-point cost per core and the scaling from 1 to 2 workers (``tables --workers 1`` and ``2``).
"""

import os
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
THESIS_POINTS = 840  # 2 magnets x 21 gaps x 20 MMFs


def _timed(cmd, cwd, env=None):
    t = time.perf_counter()
    out = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, env=env)
    wall = time.perf_counter() - t
    if out.returncode not in (0, 1):
        raise RuntimeError(f"{' '.join(cmd)} in {cwd}: exit {out.returncode}: {out.stderr.strip()[-400:]}")
    return wall


def _rows(model):
    py = sys.executable
    one = os.path.join(tempfile.mkdtemp(), "one.toml")
    with open(one, "w") as f:
        f.write("gap_mm = [0.5]\nmmf_At = [500]\n")
    rows = {
        "tables": lambda out: [py, "pipeline.py", "tables", "--grid", "thesis", "--out", out],
        "one": lambda out: [py, "pipeline.py", "tables", "--grid-file", one, "--out", out],
        "transient": lambda out: [py, "pipeline.py", "transient", "--gap-mm", "0.5", "--out", out],
        "simpub": lambda out: [py, "pipeline.py", "simulate", "--cycles", "200", "--out", out],
        "run": lambda out: [py, "pipeline.py", "run", "--out", out],
        "tests": lambda out: [py, "-m", "pytest", "-q", "-p", "no:cacheprovider"],
    }
    if model:
        rows["simid"] = lambda out: [py, "pipeline.py", "simulate", "--cycles", "200", "--model", model, "--out", out]
    return rows


def main():
    """Run the benchmark and print its figures."""
    args = sys.argv[1:]

    def opt(name, default):
        return args[args.index(name) + 1] if name in args else default

    baseline = opt("--baseline", "1cfd395")
    model = opt("--model", "")
    rows = _rows(os.path.abspath(model) if model else "")
    order = ["tables", "one", "transient", "simpub", "simid", "run"] + (["tests"] if "--tests" in args else [])
    chosen = [r for r in opt("--rows", ",".join(order)).split(",") if r in rows]
    work = tempfile.mkdtemp(prefix="bench_speed_")
    base = os.path.join(work, "baseline")
    subprocess.run(["git", "worktree", "add", "--detach", base, baseline], cwd=ROOT, check=True, capture_output=True)
    try:
        print(f"baseline {baseline} ({base}) vs this tree ({ROOT}); {os.cpu_count()} cores", flush=True)
        print(f"{'row':10} {'before s':>9} {'after s':>9} {'ratio':>6}", flush=True)
        for r in chosen:
            t = {}
            for label, tree in (("before", base), ("after", ROOT)):
                t[label] = _timed(rows[r](os.path.join(work, f"{label}_{r}")), tree)
            print(f"{r:10} {t['before']:9.1f} {t['after']:9.1f} {t['before'] / t['after']:6.2f}", flush=True)
        if "tables" in chosen:
            w = {}
            for n in (1, 2):
                cmd = rows["tables"](os.path.join(work, f"w{n}")) + ["--workers", str(n), "--field-points", ""]
                w[n] = _timed(cmd, ROOT)
            print(f"grid, this tree, no field figures: 1 worker {w[1]:.1f} s ({w[1] / THESIS_POINTS * 1e3:.0f} ms "
                  f"per point per core), 2 workers {w[2]:.1f} s ({2 * w[2] / THESIS_POINTS * 1e3:.0f} ms per point "
                  f"per core); scaling 1 -> 2 workers {w[1] / w[2]:.2f}x", flush=True)
    finally:
        subprocess.run(["git", "worktree", "remove", "--force", base], cwd=ROOT, capture_output=True)


if __name__ == "__main__":
    main()
