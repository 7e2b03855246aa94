"""CSV inputs of the identification stage.

Force data (``validate``) and release records (``identify-mechanics``).

Every row is checked before anything is computed; a bad file raises :class:`DataError` with one
line naming the file, the row and the problem.
"""

from __future__ import annotations

import csv
import io
import math

import numpy as np

from lpm.published import HALF_STROKE_M, STROKE_M
from lpm.textfiles import TextFileError, read_text

__all__ = ["DataError", "read_csv_columns", "read_force_csv", "read_release_csv"]

STROKE_MM = STROKE_M * 1e3
#: Physical range of a force data point: the tables' currents (up to 100 A), attractive forces up to 100 kN.
CURRENT_MAX_A = 100.0
FORCE_MAX_N = 1e5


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
        text = read_text(path, "data file")
    except TextFileError as exc:
        raise DataError(str(exc).replace("data file ", "", 1)) from None
    lines = [(n, line) for n, line in enumerate(io.StringIO(text, newline=""), start=1)
             if line.strip() and not line.lstrip().startswith("#")]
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
        raise DataError(f"{path}: row {linenos[0]}: unknown column {extra[0]!r} "
                        f"(expected {', '.join(sorted(allowed))})")
    if len(rows) < 2:
        raise DataError(f"{path}: no data rows")
    numeric = set(numeric if numeric is not None else allowed)
    cols = {h: [] for h in header}
    for n, row in zip(linenos[1:], rows[1:], strict=True):
        if len(row) != len(header):
            raise DataError(f"{path}: row {n}: {len(row)} cells, the header has {len(header)}")
        for h, cell in zip(header, row, strict=True):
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
    """Read validated points: a dict of arrays ``magnet, gap_mm, current_A, force_N, row``.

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
        cur = [m / turns.get(g, 50) for m, g in zip(cols["mmf_At"], mags, strict=True)]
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
        if cur[k] < 0:
            raise DataError(f"{path}: row {row}: negative current {cur[k]:g} A")
        if cur[k] > CURRENT_MAX_A:
            raise DataError(f"{path}: row {row}: current {cur[k]:g} A beyond the tables' {CURRENT_MAX_A:g} A")
        F = cols["force_N"][k]
        if F < 0:
            raise DataError(f"{path}: row {row}: negative force_N {F:g} (the magnet only attracts; the valve-"
                            "equivalent force of SPEC 3 is >= 0)")
        if F > FORCE_MAX_N:
            raise DataError(f"{path}: row {row}: force_N {F:g} beyond {FORCE_MAX_N:g} N (wrong units?)")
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



_UNITS = {"t": ("t_s", ("t", "t_ms", "t_us", "time", "time_s")), "x": ("x_m", ("x", "x_mm", "x_um", "position")),
          "v": ("v_m_per_s", ("v", "v_mm_per_s", "velocity", "v_m_s"))}


def read_release_csv(path):
    """Read records [(t, x, v or None)] from a CSV with t_s, x_m[, v_m_per_s][, record]."""
    cols = read_csv_columns(path, ["t_s", "x_m"], optional=["v_m_per_s", "record"],
                            numeric={"t_s", "x_m", "v_m_per_s"}, units=_UNITS)
    rec = cols.get("record", ["1"] * len(cols["_row"]))
    order = []
    groups = {}
    for k, r in enumerate(rec):
        if r not in groups:
            groups[r] = []
            order.append(r)
        groups[r].append(k)
    out = []
    for r in order:
        idx = groups[r]
        t = np.array([cols["t_s"][k] for k in idx])
        x = np.array([cols["x_m"][k] for k in idx])
        rows = [cols["_row"][k] for k in idx]
        for a in range(1, t.size):
            if t[a] == t[a - 1]:
                raise DataError(f"{path}: row {rows[a]}: duplicate time {t[a]:g} s in record {r!r}")
            if t[a] < t[a - 1]:
                raise DataError(f"{path}: row {rows[a]}: time {t[a]:g} s is not increasing in record {r!r}")
        bad = np.nonzero(np.abs(x) > HALF_STROKE_M * 1.01)[0]
        if bad.size:
            raise DataError(f"{path}: row {rows[bad[0]]}: x_m {x[bad[0]]:g} is beyond the stroke (|x| <= 0.004 m)")
        v = np.array([cols["v_m_per_s"][k] for k in idx]) if "v_m_per_s" in cols else None
        out.append((t, x, v))
    return out
