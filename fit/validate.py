"""Validation of the FEA and LPM forces against a force dataset (measured or otherwise).

Input CSV (``#`` lines are comments): columns ``gap_mm``, one of ``current_A``
or ``mmf_At``, ``force_N`` (valve-equivalent), optionally ``magnet``.  Every
row is checked before anything is computed; a bad file raises
:class:`DataError` with one line naming the file, the row and the problem.
"""

from __future__ import annotations

import csv
import math
import os

import numpy as np

__all__ = ["DataError", "read_force_csv", "error_statistics", "compare", "plot_error_map", "write_example"]

STROKE_MM = 8.0


class DataError(ValueError):
    """A data file that cannot be used (one line: file, row, problem)."""


_UNIT_ALTERNATIVES = {
    "gap": ("gap_mm", ("gap_m", "gap_um", "gap", "gap_in")),
    "current": ("current_A", ("current_mA", "current", "i_A", "current_a")),
    "mmf": ("mmf_At", ("mmf", "mmf_kAt", "mmf_a")),
    "force": ("force_N", ("force_kN", "force", "force_lbf", "force_n")),
}


def _rows(path):
    try:
        with open(path, newline="") as fh:
            lines = [(n, line) for n, line in enumerate(fh, start=1) if line.strip() and not line.lstrip().startswith("#")]
    except OSError as exc:
        raise DataError(f"{path}: cannot read ({exc.strerror})") from None
    except UnicodeDecodeError:
        raise DataError(f"{path}: not a text CSV file") from None
    if not lines:
        raise DataError(f"{path}: empty file (no header row)")
    reader = csv.reader([line for _, line in lines])
    rows = list(reader)
    return [n for n, _ in lines], rows


def read_csv_columns(path, required, optional=(), numeric=None, units=None):
    """Rows of a CSV as {column: list}; strict about names, units and numbers.

    ``units`` maps a physical prefix to (expected name, wrong-unit names) so
    that e.g. ``gap_m`` is reported as a unit mismatch instead of a missing column.
    """
    linenos, rows = _rows(path)
    header = [h.strip() for h in rows[0]]
    units = units or {}
    for h in header:
        for expected, wrong in units.values():
            if h in wrong:
                raise DataError(f"{path}: row {linenos[0]}: column {h!r} has the wrong units or no units; "
                                f"expected {expected!r}")
    dup = sorted({h for h in header if header.count(h) > 1})
    if dup:
        raise DataError(f"{path}: row {linenos[0]}: duplicate column {dup[0]!r}")
    for r in required:
        alts = r if isinstance(r, tuple) else (r,)
        if not any(a in header for a in alts):
            raise DataError(f"{path}: row {linenos[0]}: missing column {' or '.join(repr(a) for a in alts)} "
                            f"(header: {', '.join(header)})")
    allowed = {a for r in required for a in (r if isinstance(r, tuple) else (r,))} | set(optional)
    extra = [h for h in header if h not in allowed]
    if extra:
        raise DataError(f"{path}: row {linenos[0]}: unknown column {extra[0]!r} (expected {', '.join(sorted(allowed))})")
    if len(rows) < 2:
        raise DataError(f"{path}: no data rows")
    numeric = set(numeric if numeric is not None else allowed)
    cols = {h: [] for h in header}
    for n, row in zip(linenos[1:], rows[1:]):
        if len(row) != len(header):
            raise DataError(f"{path}: row {n}: {len(row)} cells, the header has {len(header)}")
        for h, cell in zip(header, row):
            cell = cell.strip()
            if h in numeric:
                try:
                    v = float(cell)
                except ValueError:
                    raise DataError(f"{path}: row {n}: column {h!r}: {cell!r} is not a number") from None
                if not math.isfinite(v):
                    raise DataError(f"{path}: row {n}: column {h!r}: {cell!r} is not a finite number")
                cols[h].append(v)
            else:
                cols[h].append(cell)
    cols["_row"] = linenos[1:]
    return cols


def read_force_csv(path, magnet=None, turns=None):
    """Validated points: dict of arrays ``magnet, gap_mm, current_A, force_N, row``.

    ``turns``: magnet -> excitation turns, to turn ``mmf_At`` into current (default 50).
    """
    cols = read_csv_columns(path, ["gap_mm", ("current_A", "mmf_At"), "force_N"], optional=["magnet"],
                            numeric={"gap_mm", "current_A", "mmf_At", "force_N"}, units=_UNIT_ALTERNATIVES)
    if "current_A" in cols and "mmf_At" in cols:
        raise DataError(f"{path}: give either 'current_A' or 'mmf_At', not both")
    n = len(cols["_row"])
    mags = cols.get("magnet", [magnet or "opener"] * n)
    turns = turns or {"opener": 50, "closer": 50}
    if "current_A" in cols:
        cur = cols["current_A"]
    else:
        cur = [m / turns.get(g, 50) for m, g in zip(cols["mmf_At"], mags)]
    seen = {}
    for k in range(n):
        row = cols["_row"][k]
        g = cols["gap_mm"][k]
        if mags[k] not in ("opener", "closer"):
            raise DataError(f"{path}: row {row}: magnet {mags[k]!r} is not 'opener' or 'closer'")
        if g < 0:
            raise DataError(f"{path}: row {row}: negative gap_mm {g:g}")
        if g > STROKE_MM:
            raise DataError(f"{path}: row {row}: gap_mm {g:g} is beyond the stroke ({STROKE_MM:g} mm)")
        if g < 0.02:
            raise DataError(f"{path}: row {row}: gap_mm {g:g} is below the smallest FEA gap (0.02 mm)")
        if cur[k] < 0:
            raise DataError(f"{path}: row {row}: negative current {cur[k]:g} A")
        key = (mags[k], g, cur[k])
        if key in seen:
            raise DataError(f"{path}: row {row}: duplicate point ({mags[k]}, {g:g} mm, {cur[k]:g} A) "
                            f"of row {seen[key]}")
        seen[key] = row
    sel = [k for k in range(n) if magnet is None or mags[k] == magnet]
    if not sel:
        raise DataError(f"{path}: no rows for magnet {magnet!r}")
    return {"magnet": np.array([mags[k] for k in sel]), "gap_mm": np.array([cols["gap_mm"][k] for k in sel]),
            "current_A": np.array([cur[k] for k in sel]), "force_N": np.array([cols["force_N"][k] for k in sel]),
            "row": np.array([cols["_row"][k] for k in sel])}


def error_statistics(measured, predicted, gap_mm) -> dict:
    """RMS and max absolute [N] and relative errors, overall and split at 0.5 mm."""
    measured = np.asarray(measured, float)
    predicted = np.asarray(predicted, float)
    gap_mm = np.asarray(gap_mm, float)

    def block(sel):
        if not np.any(sel):
            return {"n": 0}
        e = predicted[sel] - measured[sel]
        nz = sel & (measured != 0)
        rel = (predicted[nz] - measured[nz]) / measured[nz]
        return {"n": int(sel.sum()), "rms_abs_N": float(np.sqrt(np.mean(e ** 2))), "max_abs_N": float(np.max(np.abs(e))),
                "rms_rel": float(np.sqrt(np.mean(rel ** 2))) if rel.size else None,
                "max_rel": float(np.max(np.abs(rel))) if rel.size else None}

    allp = np.ones(measured.size, bool)
    return {"all": block(allp), "gap_below_0.5mm": block(gap_mm < 0.5), "gap_from_0.5mm": block(gap_mm >= 0.5)}


def compare(points, fea_force, lpm_force) -> tuple[list[dict], dict]:
    """Per-point rows and statistics of the FEA and LPM predictions."""
    meas = points["force_N"]
    rows = []
    for k in range(meas.size):
        r = {"row": int(points["row"][k]), "magnet": str(points["magnet"][k]), "gap_mm": float(points["gap_mm"][k]),
             "current_A": float(points["current_A"][k]), "measured_N": float(meas[k]),
             "fea_N": float(fea_force[k]), "lpm_N": float(lpm_force[k])}
        for name in ("fea", "lpm"):
            e = r[f"{name}_N"] - r["measured_N"]
            r[f"{name}_error_N"] = e
            r[f"{name}_rel_error"] = e / r["measured_N"] if r["measured_N"] != 0 else float("nan")
        rows.append(r)
    stats = {"fea": error_statistics(meas, fea_force, points["gap_mm"]),
             "lpm": error_statistics(meas, lpm_force, points["gap_mm"])}
    return rows, stats


def plot_error_map(rows, path, which="fea"):
    """Relative force error over (gap, current), thesis Fig. 7.5 style."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5), dpi=110, sharey=True)
    for ax, w in zip(axes, ("fea", "lpm")):
        g = np.array([r["gap_mm"] for r in rows])
        i = np.array([r["current_A"] for r in rows])
        e = np.array([r[f"{w}_rel_error"] for r in rows]) * 100
        lim = max(5.0, float(np.nanpercentile(np.abs(e), 98))) if e.size else 5.0
        sc = ax.scatter(g, i, c=e, cmap="coolwarm", vmin=-lim, vmax=lim, s=22, edgecolors="k", linewidths=0.2)
        ax.set_xscale("log")
        ax.set_xlabel("valve gap [mm]")
        ax.set_title(f"{w.upper()} - data, relative force error [%]")
        fig.colorbar(sc, ax=ax)
    axes[0].set_ylabel("current [A]")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


#: Table 6.1 grid (SPEC §4)
TABLE61_GAPS_MM = (0.02, 0.03, 0.04, 0.05, 0.08, 0.10, 0.12, 0.14, 0.16, 0.18, 0.20, 0.22, 0.24, 0.28, 0.30, 0.32,
                   0.34, 0.36, 0.38, 0.40, 0.42, 0.44, 0.46, 0.50, 0.55, 0.60, 0.65, 0.70, 0.75, 0.80, 0.85, 0.90,
                   0.95, 1.00, 1.25, 1.50, 1.75, 2.00, 2.50, 3.00, 3.50, 4.00, 4.50, 5.00, 6.00)
TABLE61_MMF_AT = (50, 100, 150, 200, 250, 300, 350, 400, 450, 500, 600, 700, 800, 900, 1000, 1250, 1500, 1750, 2000)
EXAMPLE_NAME = "example_force_published_lpm_table61_NOT_MEASURED.csv"


def write_example(path: str) -> str:
    """The default example dataset: the *published LPM* on the Table 6.1 grid (not measurements)."""
    from lpm.saturable import TABLE_B1, force

    with open(path, "w") as fh:
        fh.write("# NOT MEASURED DATA. Published saturable LPM (thesis Table B.1), energy-consistent valve force\n")
        fh.write("# F = dW'/dx (SPEC 3), evaluated on the Table 6.1 grid (45 gaps x 19 MMFs, N = 50 turns).\n")
        fh.write("# The thesis' measured force data are not published; use this file to exercise the tools.\n")
        fh.write("magnet,gap_mm,mmf_At,force_N\n")
        for magnet in ("opener", "closer"):
            for g in TABLE61_GAPS_MM:
                for m in TABLE61_MMF_AT:
                    fh.write(f"{magnet},{g:.2f},{m:d},{float(force(TABLE_B1[magnet], g * 1e-3, m / 50)):.6g}\n")
    return path


def example_path() -> str:
    return os.path.join(os.path.dirname(os.path.abspath(__file__)), "data", EXAMPLE_NAME)
