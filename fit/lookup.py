r"""Lookup tables on regular grids from an FEA table, and their C-header export.

The FEA table is given on the (irregular) gap x MMF grid.  It is turned into
a monotone interpolant :class:`TableInterpolant` — PCHIP along the current
for each gap, then PCHIP along the gap — which preserves the monotonicity of
the data (lambda and force rise with the current and fall with the gap), so
the inverse tables are single-valued.  On regular grids it gives

* ``lambda(x, i)`` [Wb] and ``force(x, i)`` [N] (valve-equivalent),
* ``current(x, lambda)`` [A], the inverse in the current (hybrid plant),
* ``position(i, lambda)`` [m], the inverse in the gap: the flux-based position
  sensor of thesis Fig. 5.15 (``fluxdat.h``).  It is built on the flux
  linkage the sensing coil measures, scaled to the excitation coil
  (:math:`N_{ec}/N_{fc}\,\lambda_{fc}`, docs/theory.md §7 (5.52)), which excludes the
  end-winding leakage that the coil's own terminal flux linkage contains.
  Its flux axis is **normalised per current row**: r = (lambda - lambda_lo(i)) /
  (lambda_hi(i) - lambda_lo(i)) with lambda_lo/hi the sensed flux at the largest and
  the smallest gap, so every current row spends its full resolution on its own
  flux range (a shared flux axis leaves the low-current rows a few cells and
  gives errors of ~0.5 mm at large gaps).  ``lookup("position_gap", i, lambda)``
  and the C header's ``fluxdat_<m>_position_gap(i, lambda)`` do the normalisation.

Here ``x`` is the **valve gap** to the magnet's poles (0 = seated); lookups
on the regular grids are bilinear, exactly as in the exported C header.  The
gap axis of the three (gap, ·) tables is **logarithmic** (uniform in ln gap
from the smallest FEA gap to 8 mm, attribute ``gap_spacing = "log"``): the
field changes fastest at small gaps, and a uniform 40 µm axis left the force
table 6 % off there, which is exactly where the landing law needs it.  Below
the first gap the lookups clamp to it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike
from scipy.interpolate import PchipInterpolator

from lpm.numerics import bilinear, linear

__all__ = ["TableInterpolant", "LookupTables", "LookupResolution", "build_lookup", "table_accuracy", "relative_flux",
           "log_axis", "invert_rows", "c_header_text", "axis_units"]


class TableInterpolant:
    """Separable monotone (PCHIP) interpolation of a table ``v[gap, current]``."""

    def __init__(self, gap_m: ArrayLike, current_A: ArrayLike, values: ArrayLike):
        self.gap = np.asarray(gap_m, float)
        self.cur = np.asarray(current_A, float)
        self.v = np.asarray(values, float)
        if self.v.shape != (self.gap.size, self.cur.size):
            raise ValueError("values must have shape (gaps, currents)")
        # anchor the current axis at i = 0 where every flux and force vanish
        self._cur0 = np.concatenate([[0.0], self.cur]) if self.cur[0] > 0 else self.cur
        pad = self._cur0.size - self.cur.size
        self._rows = [PchipInterpolator(self._cur0, np.concatenate([np.zeros(pad), r]), extrapolate=True)
                      for r in self.v]

    def column(self, current_A: float) -> PchipInterpolator:
        """Return the 1-D monotone interpolant along the gap at one current."""
        vals = np.array([r(float(current_A)) for r in self._rows])
        return PchipInterpolator(self.gap, vals, extrapolate=False)

    def __call__(self, gap_m, current_A, chunk: int = 65536):
        """Values at scattered points (NaN outside the table's gap range), vectorised over the points.

        The PCHIP along the gap on a point's interval [g_k, g_k+1] depends only on the rows k-1..k+2 (its
        node derivatives use the neighbouring slopes; at the table's ends the end formula uses the first or
        last three nodes), so the points are grouped by that four-row window: each window's rows are
        evaluated at its points' currents and one PCHIP along those four gaps (``axis=0``) gives the same
        cubic as :meth:`column` — four row evaluations per point instead of one per gap row.
        """
        g, c = np.broadcast_arrays(np.atleast_1d(np.asarray(gap_m, float)),
                                   np.atleast_1d(np.asarray(current_A, float)))
        shape = g.shape
        g, c = g.ravel(), c.ravel()
        out = np.full(g.size, np.nan)
        x = self.gap
        n = x.size
        width = min(4, n)
        for s in range(0, g.size, chunk):
            gs, cs = g[s:s + chunk], c[s:s + chunk]
            k = np.clip(np.searchsorted(x, gs, side="right") - 1, 0, n - 2)
            lo = np.clip(k - 1, 0, n - width)
            v = np.empty(gs.size)
            for w0 in np.unique(lo):
                sel = np.nonzero(lo == w0)[0]
                vals = np.array([self._rows[j](cs[sel]) for j in range(w0, w0 + width)])  # (width, m)
                spl = PchipInterpolator(x[w0:w0 + width], vals, axis=0, extrapolate=False)
                kk = k[sel] - w0
                dx = gs[sel] - x[k[sel]]
                coef = spl.c[:, kk, np.arange(sel.size)]  # (4, m): the cubic of each point's interval
                v[sel] = ((coef[0] * dx + coef[1]) * dx + coef[2]) * dx + coef[3]
            inside = (gs >= x[0]) & (gs <= x[-1])
            out[s:s + chunk] = np.where(inside, v, np.nan)
        return out.reshape(shape)

    def grid(self, gap_m: ArrayLike, current_A: ArrayLike):
        """Values on the tensor grid ``gap_m`` x ``current_A`` (fast path)."""
        g = np.asarray(gap_m, float)
        c = np.asarray(current_A, float)
        rows = np.array([r(c) for r in self._rows])  # (ngap_table, nc)
        return PchipInterpolator(self.gap, rows, axis=0, extrapolate=False)(g)


def invert_rows(xs: np.ndarray, values: ArrayLike, targets: np.ndarray, clamp: bool):
    """For each row of ``values`` (monotone in ``xs``), the ``xs`` where it equals each target."""
    out = np.empty((values.shape[0], targets.size))
    for k, row in enumerate(values):
        order = np.argsort(row)
        r, xx = row[order], xs[order]
        keep = np.concatenate([[True], np.diff(r) > 0])
        r, xx = r[keep], xx[keep]
        inv = PchipInterpolator(r, xx, extrapolate=False)(targets)
        lo, hi = targets < r[0], targets > r[-1]
        if clamp:
            inv[lo], inv[hi] = xx[0], xx[-1]
        else:  # beyond the last sample: linear continuation of the inverse (saturated iron ~ air slope)
            s_hi = (xx[-1] - xx[-2]) / (r[-1] - r[-2])
            inv[hi] = xx[-1] + s_hi * (targets[hi] - r[-1])
            inv[lo] = xx[0] * targets[lo] / r[0] if r[0] > 0 else xx[0]
        out[k] = inv
    return out


def table_accuracy(lt: "LookupTables", L: "TableInterpolant", S: "TableInterpolant", Fi: "TableInterpolant",
                   gap_max_m: float = 2e-3, cur: np.ndarray = (2.0, 10.0)) -> dict:
    """Worst bilinear-table error against the monotone interpolant on an off-grid check set."""
    xs = np.linspace(lt.gap[0] * 1.013, gap_max_m, 97)
    cs = np.linspace(cur[0], cur[1], 53)
    X, C = np.meshgrid(xs, cs, indexing="ij")
    lam = L(X, C)
    sl = S(X, C)
    F = Fi(X, C)
    return {"check_region": {"gap_max_m": gap_max_m, "current_A": list(cur)},
            "position_max_abs_error_m": float(np.max(np.abs(lt.lookup("position_gap", C, sl) - X))),
            "flux_linkage_max_rel_error": float(np.max(np.abs(lt.lookup("flux_linkage", X, C) / lam - 1))),
            "force_max_rel_error": float(np.max(np.abs(lt.lookup("force_valve", X, C) / F - 1))),
            "current_max_rel_error": float(np.max(np.abs(lt.lookup("current", X, lam) / C - 1)))}


@dataclass(frozen=True)
class LookupTables:
    """The four regular tables of one magnet (SI; ``gap`` is the valve gap).

    Attributes
    ----------
    magnet : str
        ``"opener"`` or ``"closer"``.
    gap, cur, lam_grid : ndarray
        The logarithmic gap axis [m], the current axis [A] and the flux axis [Wb] (from 0).
    pos_cur, pos_r : ndarray
        Axes of the position table: current [A] and the per-row relative sensed flux [1].
    lam, force, current, position : ndarray
        lambda(gap, i) [Wb], F(gap, i) [N], i(gap, lambda) [A], gap(i, r) [m].
    source : str
        Where the tables come from.
    pos_lam_lo, pos_lam_hi : ndarray
        Sensed flux at the largest / smallest gap of each position-table row [Wb].
    gap_offset_m : float
        The gap axis is uniform in ln(gap + gap_offset_m): the seat's residual magnetic gap, so that
        the seat (gap 0) is on the axis and the steps are finest there.
    accuracy : dict
        Bilinear errors against the monotone interpolant (:func:`table_accuracy`).
    """

    magnet: str
    gap: np.ndarray
    cur: np.ndarray
    lam_grid: np.ndarray
    pos_cur: np.ndarray
    pos_r: np.ndarray
    lam: np.ndarray
    force: np.ndarray
    current: np.ndarray
    position: np.ndarray
    source: str
    pos_lam_lo: np.ndarray
    pos_lam_hi: np.ndarray
    gap_offset_m: float = 0.0
    accuracy: dict = field(default_factory=dict)

    def tables(self):
        """Name -> (axis0 name, axis0, axis1 name, axis1, values, units)."""
        return {
            "flux_linkage": ("gap_m", self.gap, "current_A", self.cur, self.lam, "Wb"),
            "force_valve": ("gap_m", self.gap, "current_A", self.cur, self.force, "N"),
            "current": ("gap_m", self.gap, "flux_linkage_Wb", self.lam_grid, self.current, "A"),
            "position_gap": ("current_A", self.pos_cur, "relative_sense_flux", self.pos_r, self.position, "m"),
        }

    def lookup(self, name: str, a: ArrayLike, b: ArrayLike):
        """Bilinear lookup of table ``name`` at (a, b), as the C header does it."""
        n0, ax0, _, ax1, v, _ = self.tables()[name]
        if name == "position_gap":
            b = relative_flux(self.pos_cur, self.pos_lam_lo, self.pos_lam_hi, a, b)
        if n0 == "gap_m":  # logarithmic gap axis
            lg0, dlg = log_axis(ax0, self.gap_offset_m)
            a = np.log(np.maximum(np.asarray(a, float), ax0[0]) + self.gap_offset_m)
            return bilinear(lg0, dlg, ax1[0], ax1[1] - ax1[0], v, a, b)
        return bilinear(ax0[0], ax0[1] - ax0[0], ax1[0], ax1[1] - ax1[0], v, a, b)


def log_axis(gap: np.ndarray, offset: float = 0.0):
    """(ln(gap[0] + offset), step) of an axis uniform in ln(gap + offset)."""
    g = np.asarray(gap, float) + offset
    return float(np.log(g[0])), float(np.log(g[-1] / g[0]) / (g.size - 1))


def relative_flux(pos_cur: tuple[float, float], lam_lo: np.ndarray, lam_hi: np.ndarray, current_A: ArrayLike,
                  lam: ArrayLike):
    """Return the position table's flux coordinate r in [0, 1] at (current, sensed flux)."""
    c0, dc = float(pos_cur[0]), float(pos_cur[1] - pos_cur[0])
    lo = linear(c0, dc, lam_lo, current_A)
    hi = linear(c0, dc, lam_hi, current_A)
    return (np.asarray(lam, float) - lo) / (hi - lo)


@dataclass(frozen=True)
class LookupResolution:
    """Sizes and ranges of the exported lookup tables (the defaults are what ``fit`` exports).

    Attributes
    ----------
    n_gap, n_cur, n_lam : int
        Points of the (gap, current) tables' axes and of the current table's flux axis.
    gap_max_m, cur_max_A : float
        Their largest gap [m] and current [A] (each at most the FEA table's).
    pos_cur : tuple of float
        Current range [A] of the position table; ``pos_n_cur``, ``pos_n_lam`` its points in current and in
        the normalised flux; ``pos_gap_max_m`` its largest gap [m] (clamped there).
    """

    n_gap: int = 201
    n_cur: int = 201
    n_lam: int = 801
    gap_max_m: float = 8e-3
    cur_max_A: float = 40.0
    pos_cur: tuple[float, float] = (0.5, 40.0)
    pos_n_cur: int = 313
    pos_n_lam: int = 800
    pos_gap_max_m: float = 8e-3


def build_lookup(magnet: str, gap_m: ArrayLike, current_A: ArrayLike, lam: ArrayLike, force: ArrayLike,
                 sense_equiv_lam: ArrayLike | None = None, *, resolution: LookupResolution = LookupResolution(),
                 source: str = "", gap_offset_m: float = 0.0):
    """Regular lookup tables from a table on (gap_m x current_A), sized by ``resolution``.

    ``sense_equiv_lam`` is the sensing-coil flux linkage scaled to the
    excitation turns (defaults to ``lam``).  The position table covers
    currents ``pos_cur`` and gaps up to ``pos_gap_max_m`` (clamped at its ends).
    The (gap, ·) tables are uniform in ln(gap + ``gap_offset_m``) (the seat's residual gap: it may be 0
    only if the smallest gap is positive).
    """
    res = resolution
    n_gap, n_cur, n_lam, gap_max_m, cur_max_A = res.n_gap, res.n_cur, res.n_lam, res.gap_max_m, res.cur_max_A
    pos_cur, pos_n_cur, pos_n_lam, pos_gap_max_m = res.pos_cur, res.pos_n_cur, res.pos_n_lam, res.pos_gap_max_m
    gap_m = np.asarray(gap_m, float)
    current_A = np.asarray(current_A, float)
    cur_max_A = min(cur_max_A or float(current_A.max()), float(current_A.max()))
    L = TableInterpolant(gap_m, current_A, lam)
    Fi = TableInterpolant(gap_m, current_A, force)
    S = TableInterpolant(gap_m, current_A, lam if sense_equiv_lam is None else sense_equiv_lam)
    g_lo, g_hi = gap_m.min(), min(gap_max_m, gap_m.max())
    if not g_lo + gap_offset_m > 0:
        raise ValueError(f"the table reaches gap {g_lo:g} m: a logarithmic gap axis needs gap_offset_m > 0 "
                         f"(the seat's residual gap), got {gap_offset_m:g}")
    gap = np.geomspace(g_lo + gap_offset_m, g_hi + gap_offset_m, n_gap) - gap_offset_m
    gap[0], gap[-1] = g_lo, g_hi  # exact ends (the interpolant's range)
    cur = np.linspace(0.0, cur_max_A, n_cur)
    lam_t = L.grid(gap, cur)
    F_t = Fi.grid(gap, cur)
    lam_grid = np.linspace(0.0, float(np.nanmax(lam_t)), n_lam)
    cur_t = invert_rows(cur, lam_t, lam_grid, clamp=False)
    pc = np.linspace(pos_cur[0], pos_cur[1], pos_n_cur)
    pg = np.linspace(gap_m.min(), min(pos_gap_max_m, gap_m.max()), 800)
    sl = S.grid(pg, pc).T  # (ncur, ngap), falls with the gap
    lam_hi, lam_lo = sl[:, 0].copy(), sl[:, -1].copy()
    pr = np.linspace(0.0, 1.0, pos_n_lam)
    targets = lam_lo[:, None] + pr[None, :] * (lam_hi - lam_lo)[:, None]
    pos_t = np.vstack([invert_rows(pg, sl[k:k + 1], targets[k], clamp=True) for k in range(pc.size)])
    # the inverse of a PCHIP-on-a-sample is exact only at the samples: refine by Newton on the interpolant
    pos_t = _refine_position(S, pc, targets, pos_t, pg[0], pg[-1])
    lt = LookupTables(magnet, gap, cur, lam_grid, pc, pr, lam_t, F_t, cur_t, pos_t, source, lam_lo, lam_hi,
                      float(gap_offset_m))
    return dataclasses.replace(lt, accuracy=table_accuracy(lt, L, S, Fi))


def _refine_position(S, pc, targets, pos, gmin, gmax, iters=8):
    """Solve S(x, i) = lambda for x by Newton on the gap interpolant, from the tabulated inverse.

    ``targets[k]``: the flux values of current row k.
    """
    x = pos.copy()
    for k, c in enumerate(pc):
        P = S.column(c)
        dP = P.derivative()
        xk = x[k]
        for _ in range(iters):
            f = P(xk) - targets[k]
            d = dP(xk)
            ok = np.isfinite(f) & (d < 0)
            xk = np.where(ok, np.clip(xk - np.where(ok, f, 0) / np.where(ok, d, -1), gmin, gmax), xk)
        x[k] = xk
    return x


def axis_units(axis_name: str):
    """Units of a lookup-table axis."""
    return {"gap_m": "m", "current_A": "A", "flux_linkage_Wb": "Wb", "sense_flux_linkage_Wb": "Wb",
            "relative_sense_flux": "1"}[axis_name]


#: The helpers every generated header shares, defined once however many headers a translation unit includes.
_C_COMMON = """#ifndef FLUXDAT_COMMON_H
#define FLUXDAT_COMMON_H
/* Shared by every fluxdat_<magnet>.h: bilinear and linear lookups on double or float tables, clamped at the
 * edges, evaluated in double. */
#define FLUXDAT_BILINEAR(T, t, x0, dx, nx, y0, dy, ny, x, y) do { \\
    double u_ = ((x) - (x0)) / (dx), w_ = ((y) - (y0)) / (dy), fu_, fw_; \\
    int i_, j_; \\
    if (u_ < 0.0) u_ = 0.0; \\
    if (u_ > (nx) - 1.0) u_ = (nx) - 1.0; \\
    if (w_ < 0.0) w_ = 0.0; \\
    if (w_ > (ny) - 1.0) w_ = (ny) - 1.0; \\
    i_ = (int)u_; if (i_ > (nx) - 2) i_ = (nx) - 2; \\
    j_ = (int)w_; if (j_ > (ny) - 2) j_ = (ny) - 2; \\
    fu_ = u_ - i_; fw_ = w_ - j_; \\
    T = (1.0 - fu_) * (1.0 - fw_) * (t)[i_ * (ny) + j_] + fu_ * (1.0 - fw_) * (t)[(i_ + 1) * (ny) + j_] \\
      + (1.0 - fu_) * fw_ * (t)[i_ * (ny) + j_ + 1] + fu_ * fw_ * (t)[(i_ + 1) * (ny) + j_ + 1]; \\
} while (0)

static inline double fluxdat_bilinear(double x0, double dx, int nx, double y0, double dy, int ny,
                                      const double *t, double x, double y)
{
    double r;
    FLUXDAT_BILINEAR(r, t, x0, dx, nx, y0, dy, ny, x, y);
    return r;
}

static inline double fluxdat_bilinear_f(double x0, double dx, int nx, double y0, double dy, int ny,
                                        const float *t, double x, double y)
{
    double r;
    FLUXDAT_BILINEAR(r, t, x0, dx, nx, y0, dy, ny, x, y);
    return r;
}

static inline double fluxdat_linear(double x0, double dx, int n, const double *t, double x)
{
    double u = (x - x0) / dx, f;
    int k;
    if (u < 0.0) u = 0.0;
    if (u > n - 1.0) u = n - 1.0;
    k = (int)u; if (k > n - 2) k = n - 2;
    f = u - k;
    return (1.0 - f) * t[k] + f * t[k + 1];
}
#endif /* FLUXDAT_COMMON_H */
"""


def c_header_text(lt: LookupTables, float32: bool = False) -> str:
    """Return a self-contained C99 header: the tables as static arrays and bilinear lookups.

    Every name carries the magnet (``fluxdat_<magnet>_*``) and the shared helpers are guarded, so the
    opener's and the closer's headers compile together in one translation unit. ``float32`` stores the tables
    as ``float`` (half the size; lookups still in double; accuracy: the tables' relative rounding, 6e-8).
    """
    m = lt.magnet
    up = f"FLUXDAT_{m.upper()}_H"
    ctype, fmt, helper = ("float", ".9g", "fluxdat_bilinear_f") if float32 else ("double", ".17g", "fluxdat_bilinear")
    lines = [f"/* Lookup tables of the {m} magnet, generated by clapper-valve ({lt.source}).",
             " * SI units; gap = valve gap to the poles [m], on a logarithmic axis (link with -lm).",
             f" * Bilinear, clamped at the edges; tables stored as {ctype}.",
             " * Tables: flux_linkage(gap, i) [Wb], force_valve(gap, i) [N], current(gap, lambda) [A],",
             " *         position_gap(i, lambda_sense) [m] (flux-based position sensing). */",
             f"#ifndef {up}", f"#define {up}", "", "#include <math.h>", "", _C_COMMON]
    for name, (a0, x0, a1, x1, v, units) in lt.tables().items():
        base = f"fluxdat_{m}_{name}"
        nx, ny = v.shape
        lines.append(f"/* {name} [{units}] over {a0} ({nx} points) x {a1} ({ny} points) */")
        lines.append(f"static const {ctype} {base}_table[{nx * ny}] = {{")
        flat = [f"{val:{fmt}}" for val in np.asarray(v, float).ravel()]
        for k in range(0, len(flat), 6):
            lines.append("    " + ", ".join(flat[k:k + 6]) + ",")
        lines.append("};")
        if name == "position_gap":
            c0, dc = x0[0], x0[1] - x0[0]
            for bname, vals in (("lam_lo", lt.pos_lam_lo), ("lam_hi", lt.pos_lam_hi)):
                lines.append(f"static const double {base}_{bname}[{nx}] = {{")
                flat = [f"{val:.17g}" for val in np.asarray(vals, float)]
                for k in range(0, len(flat), 6):
                    lines.append("    " + ", ".join(flat[k:k + 6]) + ",")
                lines.append("};")
            lines.append(f"/* {base}(current_A, sense_flux_linkage_Wb): the flux normalised per current row */")
            lines.append(f"static inline double {base}(double a, double b)")
            lines.append("{")
            lines.append(f"    double lo = fluxdat_linear({c0:.17g}, {dc:.17g}, {nx}, {base}_lam_lo, a);")
            lines.append(f"    double hi = fluxdat_linear({c0:.17g}, {dc:.17g}, {nx}, {base}_lam_hi, a);")
            lines.append(f"    return {helper}({x0[0]:.17g}, {dc:.17g}, {nx}, "
                         f"{x1[0]:.17g}, {x1[1] - x1[0]:.17g}, {ny}, {base}_table, a, (b - lo) / (hi - lo));")
            lines.append("}")
            lines.append("")
            continue
        lines.append(f"/* {base}({a0}, {a1}) */")
        lines.append(f"static inline double {base}(double a, double b)")
        lines.append("{")
        if a0 == "gap_m":
            lg0, dlg = log_axis(x0, lt.gap_offset_m)
            lines.append(f"    if (a < {x0[0]:.17g}) a = {x0[0]:.17g};")
            lines.append(f"    return {helper}({lg0:.17g}, {dlg:.17g}, {nx}, {x1[0]:.17g}, "
                         f"{x1[1] - x1[0]:.17g}, {ny}, {base}_table, log(a + {lt.gap_offset_m:.17g}), b);")
        else:
            lines.append(f"    return {helper}({x0[0]:.17g}, {x0[1] - x0[0]:.17g}, {nx}, "
                         f"{x1[0]:.17g}, {x1[1] - x1[0]:.17g}, {ny}, {base}_table, a, b);")
        lines.append("}")
        lines.append("")
    lines.append(f"#endif /* {up} */")
    return "\n".join(lines) + "\n"
