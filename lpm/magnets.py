r"""Scalar magnet models for the time-domain plant and controller (fast pure-Python math).

Every model is written in the magnet's own **gap** g (valve travel to its
poles, 0 = seated) and its coil flux linkage :math:`\lambda`:

* ``current(g, lam)`` — the coil current :math:`i(g, \lambda)`,
* ``force(g, i)`` — the valve-equivalent attraction toward the poles
  :math:`F = \partial W'/\partial x` (SPEC §3),
* ``flux(g, i)`` — :math:`\lambda(g, i)`.

:class:`SaturableMagnet` is the analytic Ilić-Spong LPM (SPEC §6);
:class:`TableMagnet` is the FEA table (bilinear on regular grids of the
monotone interpolant, see ``fit.lookup``) — the hybrid LPM-FEA plant.
"""

from __future__ import annotations

import math

from .saturable import STROKE_M, SaturableParams

__all__ = ["SaturableMagnet", "TableMagnet"]


class SaturableMagnet:
    """The saturable LPM in gap coordinates."""

    def __init__(self, p: SaturableParams, R_ohm: float):
        self.p = p
        self.psi, self.beta, self.kappa, self.alpha = p.psi_Wb, p.beta_m_per_A, p.kappa_m, p.alpha_per_A
        self.R = R_ohm
        self.off = self.kappa - STROKE_M / 2  # kappa - x = off + gap
        self.lever = 1.0  # force factor seen by the mechanics: 1 (energy-consistent), l_m/l_v (thesis (4.19))

    # gaps below zero do not exist (the armature is on the poles); estimates that stray there are clamped
    def g(self, gap):
        return self.beta / (self.off + (gap if gap > 0.0 else 0.0)) + self.alpha

    def gp(self, gap):
        d = self.off + (gap if gap > 0.0 else 0.0)
        return self.beta / (d * d)

    def flux(self, gap, i):
        return self.psi * (1.0 - math.exp(-i * self.g(gap)))

    def current(self, gap, lam):
        if lam <= 0.0:
            return 0.0
        r = min(lam / self.psi, 1.0 - 1e-15)
        return -math.log1p(-r) / self.g(gap)

    def force(self, gap, i):
        if i <= 0.0:
            return 0.0
        g = self.g(gap)
        u = i * g
        return self.lever * self.psi * self.gp(gap) * (-math.expm1(-u) - u * math.exp(-u)) / (g * g)

    def force_lam(self, gap, lam):
        """F at (gap, lambda): with e^{-u} = 1 - lambda/psi."""
        return self.force(gap, self.current(gap, lam))

    def coenergy(self, gap, i):
        g = self.g(gap)
        return self.psi * (i + math.expm1(-i * g) / g)


def _bilinear(x0, dx, nx, y0, dy, ny, t, x, y):
    return _cell(t, (x - x0) / dx, (y - y0) / dy, nx, ny)


def _cell(t, u, w, nx, ny):
    """Bilinear value of the row-list table ``t`` at fractional indices (u, w), clamped to the table."""
    u = 0.0 if u < 0.0 else (nx - 1.0 if u > nx - 1.0 else u)
    w = 0.0 if w < 0.0 else (ny - 1.0 if w > ny - 1.0 else w)
    i = int(u)
    j = int(w)
    if i > nx - 2:
        i = nx - 2
    if j > ny - 2:
        j = ny - 2
    fu, fw = u - i, w - j
    r0, r1 = t[i], t[i + 1]
    return (1 - fu) * (1 - fw) * r0[j] + fu * (1 - fw) * r1[j] + (1 - fu) * fw * r0[j + 1] + fu * fw * r1[j + 1]


class TableMagnet:
    """FEA-table magnet: i(gap, lambda), F(gap, i), lambda(gap, i) by bilinear lookup."""

    def __init__(self, lookup, R_ohm: float):
        self.R = R_ohm
        self.lever = 1.0
        self.lt = lookup
        self._t = {}
        for name, (a0, x0, a1, x1, v, _) in lookup.tables().items():
            if a0 == "gap_m":  # logarithmic gap axis (fit.lookup): the lookups take ln(gap)
                lg0, dlg = math.log(float(x0[0])), math.log(float(x0[-1]) / float(x0[0])) / (len(x0) - 1)
                self._t[name] = (lg0, dlg, len(x0), float(x1[0]), float(x1[1] - x1[0]), len(x1),
                                 [list(map(float, row)) for row in v])
                self.g0 = float(x0[0])
            else:
                self._t[name] = (float(x0[0]), float(x0[1] - x0[0]), len(x0), float(x1[0]), float(x1[1] - x1[0]),
                                 len(x1), [list(map(float, row)) for row in v])
        # coenergy W'(gap, i) = int_0^i lambda di (trapezoid along the current axis of the flux table)
        g0, dg, ng, c0, dc, nc, lam = self._t["flux_linkage"]
        W = []
        for row in lam:
            acc, out = 0.0, [0.0]
            for a, b in zip(row[:-1], row[1:]):
                acc += 0.5 * (a + b) * dc
                out.append(acc)
            W.append(out)
        self._t["coenergy"] = (g0, dg, ng, c0, dc, nc, W)

    def _lg(self, gap):
        return math.log(gap if gap > self.g0 else self.g0)

    def current(self, gap, lam):
        if lam <= 0.0:
            return 0.0
        return max(_bilinear(*self._t["current"], self._lg(gap), lam), 0.0)

    def force(self, gap, i):
        if i <= 0.0:
            return 0.0
        return self.lever * max(_bilinear(*self._t["force_valve"], self._lg(gap), i), 0.0)

    def flux(self, gap, i):
        return _bilinear(*self._t["flux_linkage"], self._lg(gap), i)

    def force_lam(self, gap, lam):
        return self.force(gap, self.current(gap, lam))

    def coenergy(self, gap, i):
        return _bilinear(*self._t["coenergy"], self._lg(gap), i)
