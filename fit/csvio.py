"""CSV inputs of the identification stage.

Force data (``validate``) and release records (``identify-mechanics``).

Every row is checked before anything is computed; a bad file raises :class:`DataError` with one
line naming the file, the row and the problem.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence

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
    lines = [(n, line) for n, line in enumerate(text.splitlines(), start=1)
             if line and not line.isspace() and line.lstrip()[:1] != "#"]
    if not lines:
        raise DataError(f"{path}: empty file (no header row)")
    return [n for n, _ in lines], [line for _, line in lines]


def _delimiter(header_line: str) -> str:
    """Return the cells' delimiter, read from the header row: ',' or, in a spreadsheet's export, ';' or a tab."""
    if "," in header_line:
        return ","
    return next((d for d in (";", "\t") if d in header_line), ",")


def _canonical_header(path, lineno, header, names) -> list[str]:
    """Return the header with each quantity matched case-blind (``Gap_mm`` is ``gap_mm``); units stay exact."""
    out = []
    for h in header:
        quantity, _, unit = h.partition("_")
        match = [a for a in names if a != h and a.partition("_")[0].lower() == quantity.lower()]
        exact = [a for a in match if a.partition("_")[2] == unit]
        if exact:
            out.append(exact[0])
            continue
        blind = [a for a in match if a.partition("_")[2].lower() == unit.lower() and unit]
        if blind:  # 'GAP_MM', 'force_n': a unit symbol's case is its meaning (mm, MM; N, n)
            raise DataError(f"{path}: row {lineno}: column {h!r}: unit symbols are case-sensitive; "
                            f"write {blind[0]!r}")
        out.append(h)
    return out


def read_csv_columns(path: str, required: Sequence, optional: Sequence = (), numeric: set[str] | None = None,
                     units: dict | None = None):
    """Rows of a CSV as {column: list}; strict about names, units and numbers.

    ``units`` maps a physical prefix to (expected name, wrong-unit names) so
    that e.g. ``gap_m`` is reported as a unit mismatch instead of a missing column.  The delimiter is ','
    or, as a spreadsheet exports it, ';' or a tab (read from the header row); a column's quantity is
    matched case-blind (``Gap_mm``), its unit exactly.
    """
    linenos, lines = _rows(path)
    delim = _delimiter(lines[0])
    header = [h.strip() for h in next(csv.reader([lines[0]], delimiter=delim))]
    names = {a for r in required for a in (r if isinstance(r, tuple) else (r,))} | set(optional)
    header = _canonical_header(path, linenos[0], header, names)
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
    allowed = names
    extra = [h for h in header if h not in allowed]
    if extra:
        raise DataError(f"{path}: row {linenos[0]}: unknown column {extra[0]!r} "
                        f"(expected {', '.join(sorted(allowed))})")
    if len(lines) < 2:
        raise DataError(f"{path}: no data rows")
    rows = None
    numeric = set(numeric if numeric is not None else allowed)
    fast = _fast_columns(path, header, linenos, lines, numeric, delim)
    if fast is not None:
        return fast
    rows = list(csv.reader(lines[1:], delimiter=delim))
    if len(rows) != len(lines) - 1:  # a quoted cell ran over its line's end: the reader joined lines
        n = next(n for n, line in zip(linenos[1:], lines[1:], strict=True) if line.count('"') % 2)
        raise DataError(f"{path}: row {n}: a quoted cell runs past the end of the line (no line breaks in cells)")
    cols = {h: [] for h in header}
    for n, row in zip(linenos[1:], rows, strict=True):
        if len(row) != len(header):
            raise DataError(f"{path}: row {n}: {len(row)} cells, the header has {len(header)}")
        for h, cell in zip(header, row, strict=True):
            cell = cell.strip()
            if h in numeric:
                try:
                    if "_" in cell:  # Python's float reads '0_5' as 5
                        raise ValueError(cell)
                    v = float(cell)
                except ValueError:
                    comma = (" (a decimal comma? write a decimal point)" if delim != "," and "," in cell else
                             " (an underscore is not a decimal point)" if "_" in cell else "")
                    raise DataError(f"{path}: row {n}: column {h!r}: {cell!r} is not a number{comma}") from None
                if not math.isfinite(v):
                    raise DataError(f"{path}: row {n}: column {h!r}: {cell!r} is not a finite number")
                cols[h].append(v)
            else:
                cols[h].append(cell)
    cols = {h: (np.array(v, float) if h in numeric else np.array(v, dtype=str)) for h, v in cols.items()}
    cols["_row"] = np.array(linenos[1:], dtype=np.int64)
    return cols


def _fast_columns(path, header, linenos, lines, numeric, delim=","):
    """Return the columns parsed in C (``numpy.loadtxt``) when the file is plain and every cell parses.

    None for quoted cells, ragged rows or a cell that does not parse: the row-by-row parser then finds and
    names the first bad cell.
    """
    body = lines[1:]
    joined = "\n".join(body)
    # no quotes; the comma total of a rectangular file (a long row needs a short one to balance it, and
    # loadtxt refuses the short one)
    if '"' in joined or "_" in joined or joined.count(delim) != len(body) * (len(header) - 1):
        return None
    idx = {h: k for k, h in enumerate(header)}
    num = [h for h in header if h in numeric]
    try:
        a = (np.loadtxt(body, delimiter=delim, usecols=[idx[h] for h in num], ndmin=2, dtype=float, comments=None)
             if num else np.empty((len(body), 0)))
        txt = {h: np.char.strip(np.loadtxt(body, delimiter=delim, usecols=[idx[h]], dtype=str, ndmin=1,
                                           comments=None)) for h in header if h not in numeric}
    except ValueError:
        return None
    if a.shape[0] != len(body):
        return None
    finite = np.isfinite(a)
    if not finite.all():
        r, c = np.argwhere(~finite)[0]
        cell = body[r].split(delim)[idx[num[c]]].strip()
        raise DataError(f"{path}: row {linenos[1 + r]}: column {num[c]!r}: {cell!r} is not a finite number")
    cols = {h: a[:, k].copy() for k, h in enumerate(num)}
    cols.update(txt)
    cols["_row"] = np.array(linenos[1:], dtype=np.int64)
    return {h: cols[h] for h in [*header, "_row"]}


def _first(path, rows, checks):
    """Raise the first failing check in file order: ``checks`` = [(mask, message(k)), ...]."""
    first = None
    for mask, msg in checks:
        hit = np.flatnonzero(mask)
        if hit.size and (first is None or hit[0] < first[0]):
            first = (hit[0], msg)
    if first is not None:
        k, msg = first
        raise DataError(f"{path}: row {rows[k]}: {msg(k)}")


def read_force_csv(path: str, magnet: str | None = None, turns: dict | None = None):
    """Read validated points: a dict of arrays ``magnet, gap_mm, current_A, force_N, row``.

    ``turns``: magnet -> excitation turns, to turn ``mmf_At`` into current (default 50).  Every check is
    vectorised; the first offending row in file order is reported.
    """
    cols = read_csv_columns(path, ["gap_mm", ("current_A", "mmf_At"), "force_N"], optional=["magnet"],
                            numeric={"gap_mm", "current_A", "mmf_At", "force_N"}, units=_UNIT_ALTERNATIVES)
    if "current_A" in cols and "mmf_At" in cols:
        raise DataError(f"{path}: give either 'current_A' or 'mmf_At', not both")
    rows = cols["_row"]
    n = rows.size
    mags = cols["magnet"] if "magnet" in cols else np.full(n, magnet or "opener")
    turns = turns or {"opener": 50, "closer": 50}
    g, F = cols["gap_mm"], cols["force_N"]
    if "current_A" in cols:
        cur = cols["current_A"]
    else:
        cur = cols["mmf_At"] / np.where(mags == "closer", turns.get("closer", 50), turns.get("opener", 50))
    known = (mags == "opener") | (mags == "closer")
    _first(path, rows, [
        (~known, lambda k: f"magnet {mags[k]!r} is not 'opener' or 'closer'"),
        (g < 0, lambda k: f"negative gap_mm {g[k]:g}"),
        (g > STROKE_MM, lambda k: f"gap_mm {g[k]:g} is beyond the stroke ({STROKE_MM:g} mm)"),
        (cur < 0, lambda k: f"negative current {cur[k]:g} A"),
        (cur > CURRENT_MAX_A, lambda k: f"current {cur[k]:g} A beyond the tables' {CURRENT_MAX_A:g} A"),
        (F < 0, lambda k: f"negative force_N {F[k]:g} (the magnet only attracts; the valve-equivalent force of "
                          "docs/theory.md §3: >= 0)"),
        (F > FORCE_MAX_N, lambda k: f"force_N {F[k]:g} beyond {FORCE_MAX_N:g} N (wrong units?)"),
    ])
    # a point measured again (repeated measurements, up and down sweeps) is kept: each reading is compared with
    # the prediction at its point, and validate reports the spread between the repeats
    sel = np.ones(n, bool) if magnet is None else (mags == magnet)
    if not sel.any():
        raise DataError(f"{path}: no rows for magnet {magnet!r}")
    return {"magnet": np.asarray(mags)[sel], "gap_mm": g[sel], "current_A": cur[sel], "force_N": F[sel],
            "row": rows[sel]}


_UNITS = {"t": ("t_s", ("t", "t_ms", "t_us", "time", "time_s")), "x": ("x_m", ("x", "x_mm", "x_um", "position")),
          "v": ("v_m_per_s", ("v", "v_mm_per_s", "velocity", "v_m_s"))}


def read_release_csv(path: str):
    """Read records [(t, x, v or None)] from a CSV with t_s, x_m[, v_m_per_s][, record]."""
    cols = read_csv_columns(path, ["t_s", "x_m"], optional=["v_m_per_s", "record"],
                            numeric={"t_s", "x_m", "v_m_per_s"}, units=_UNITS)
    rec = cols["record"].tolist() if "record" in cols else ["1"] * len(cols["_row"])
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
