r"""Scalar magnet models for the time-domain plant and controller (fast pure-Python math).

Every model is written in the magnet's own **gap** g (valve travel to its
poles, 0 = seated) and its coil flux linkage :math:`\lambda`:

* ``current(g, lam)`` — the coil current :math:`i(g, \lambda)`,
* ``force(g, i)`` — the valve-equivalent attraction toward the poles
  :math:`F = \partial W'/\partial x` (docs/theory.md §3), times ``lever`` (1, or the thesis'
  l_m/l_v for the comparison convention of docs/theory.md §6),
* ``flux(g, i)`` — :math:`\lambda(g, i)`, ``coenergy(g, i)`` — :math:`W'(g, i)`.

:class:`SaturableMagnet` is the analytic Ilić-Spong LPM (docs/theory.md §6);
:class:`TableMagnet` evaluates regular tables on a logarithmic gap axis
(:class:`GapTables`, built by ``fit`` from the FEA) by bilinear lookup — the
hybrid LPM-FEA plant, and the identified force table the observer uses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from scipy.special import lambertw

from .numerics import bilinear_cell, log_gap_index
from .published import HALF_STROKE_M
from .saturable import SaturableParams, saturable_current_force, saturable_force

__all__ = ["MagnetModel", "SaturableMagnet", "GapTables", "TableMagnet", "coenergy_rows", "table_current_force"]


@runtime_checkable
class MagnetModel(Protocol):
    """What the plant, the observer, the feedforward and the landing laws ask of a magnet model.

    This module's models and the LPM forms of ``lpm.forms`` satisfy it: gap g [m], current i [A], flux
    linkage lam [Wb].
    """

    R: float  # coil resistance [Ω]

    def flux(self, gap: float, i: float) -> float: ...  # noqa: D102

    def current(self, gap: float, lam: float) -> float: ...  # noqa: D102

    def force(self, gap: float, i: float) -> float: ...  # noqa: D102

    def coenergy(self, gap: float, i: float) -> float: ...  # noqa: D102


class SaturableMagnet:
    """The saturable LPM in gap coordinates (the form the flatness law of docs/theory.md §10 was derived for).

    Parameters
    ----------
    p : SaturableParams
        psi, beta, kappa, alpha.
    R_ohm : float
        Coil resistance [Ω].
    lever : float
        Factor on the force the mechanics sees: 1 (energy-consistent) or l_m/l_v (thesis (4.19)).
    """

    def __init__(self, p: SaturableParams, R_ohm: float, lever: float = 1.0):
        self.p = p
        self.psi, self.beta, self.kappa, self.alpha = p.psi_Wb, p.beta_m_per_A, p.kappa_m, p.alpha_per_A
        self.R = R_ohm
        self.off = self.kappa - HALF_STROKE_M  # kappa - x = off + gap
        self.lever = lever
        self.end_winding_H = 0.0

    def with_lever(self, lever: float) -> SaturableMagnet:
        """Return the same magnet with another force factor."""
        return SaturableMagnet(self.p, self.R, lever)

    # gaps below zero do not exist (the armature is on the poles); estimates that stray there are clamped
    def g(self, gap: float):
        """G = beta/(kappa - x) + alpha [1/A]."""
        return self.beta / (self.off + (gap if gap > 0.0 else 0.0)) + self.alpha

    def gp(self, gap: float):
        """dg/dx = beta/(kappa - x)^2 [1/(A m)]."""
        d = self.off + (gap if gap > 0.0 else 0.0)
        return self.beta / (d * d)

    def flux(self, gap: float, i: float):
        """lambda(gap, i) [Wb]."""
        return self.psi * (1.0 - math.exp(-i * self.g(gap)))

    def current(self, gap: float, lam: float):
        """i(gap, lambda) [A]."""
        return saturable_current_force(self.psi, self.beta, self.off, self.alpha, self.lever, gap, lam)[0]

    def current_force(self, gap: float, lam: float):
        """(i(gap, lambda) [A], F(gap, i) [N]): the plant's kernel :func:`lpm.saturable.saturable_current_force`."""
        return saturable_current_force(self.psi, self.beta, self.off, self.alpha, self.lever, gap, lam)

    def force(self, gap: float, i: float):
        """Valve-equivalent attraction [N] (times ``lever``)."""
        return saturable_force(self.psi, self.beta, self.off, self.alpha, self.lever, gap, i)

    def coenergy(self, gap: float, i: float):
        """W'(gap, i) [J]."""
        g = self.g(gap)
        return self.psi * (i + math.expm1(-i * g) / g)

    def dflux_di(self, gap: float, i: float):
        """D lambda / d i [H]."""
        g = self.g(gap)
        return self.psi * g * math.exp(-i * g)

    def dflux_dy(self, gap: float, i: float):
        """D lambda / d y at fixed current [Wb/m] (y toward the poles)."""
        g = self.g(gap)
        return self.psi * i * self.gp(gap) * math.exp(-i * g)

    def current_for_force(self, gap: float, F: float):
        """Return the current [A] that makes the force F [N] at ``gap`` (Lambert W_-1); NaN if unreachable.

        With Phi(u) = 1 - (1 + u) e^{-u} = F g^2 / (psi g'), u = -1 - W_{-1}(-(1 - Phi)/e) (the lower branch:
        u > 0 means -(1 + u) < -1) and i = u / g.
        """
        g, gp = self.g(gap), self.gp(gap)
        phi = F * g * g / (self.lever * self.psi * gp)
        if F <= 0:
            return 0.0
        if phi >= 1.0:
            return float("nan")
        u = -1.0 - lambertw(-(1.0 - phi) / math.e, -1).real
        return u / g

    def force_flux_derivatives(self, y: float, lam: float):
        """F [N], dF/dy at fixed lambda [N/m], dF/dlambda at fixed y [N/Wb] (closed form), and i [A].

        ``y`` is the magnet's own coordinate (valve travel toward its poles, S/2 seated).
        """
        gap = max(HALF_STROKE_M - y, 0.0)
        d = self.off + gap
        g = self.beta / d + self.alpha
        gp = self.beta / (d * d)
        r = min(max(lam, 0.0) / self.psi, 1 - 1e-15)
        u = -math.log1p(-r)
        phi = -math.expm1(-u) - u * math.exp(-u)
        F = self.psi * gp * phi / (g * g)
        dgp_dy = 2 * self.beta / d ** 3  # d(gap)/dy = -1, d(d)/dy = -1
        F_y = self.psi * phi * (dgp_dy / (g * g) - 2 * gp * gp / g ** 3)
        F_lam = gp * u / (g * g)
        s = self.lever
        return s * F, s * F_y, s * F_lam, u / g

    def gap_from(self, i: float, lam: float):
        """Closed-form position (5.54) [m]: the gap at which current i [A] links lambda [Wb]."""
        g = -math.log1p(-min(max(lam, 0.0) / self.psi, 1 - 1e-12)) / i
        return self.beta / max(g - self.alpha, 1e-9) - self.off


def coenergy_rows(flux_rows: np.ndarray, current_step_A: float) -> np.ndarray:
    """Coenergy W'(gap, i) = int_0^i lambda di [J] on the current axis of a flux table (trapezoid rule)."""
    lam = np.asarray(flux_rows, float)
    return np.concatenate([np.zeros((lam.shape[0], 1)),
                           np.cumsum(0.5 * (lam[:, 1:] + lam[:, :-1]) * current_step_A, axis=1)], axis=1)


@dataclass(frozen=True)
class GapTables:
    """Regular tables of one magnet over (valve gap on a logarithmic axis) x (an axis from 0).

    The gap axis is uniform in ln(gap + ``gap_offset_m``) from ``gap0_m`` with step ``log_gap_step`` (the
    offset is the seat's residual magnetic gap, so the seat, gap 0, is on the axis); the
    current axis of ``flux``, ``force`` and ``sense`` runs from 0 in steps ``current_step_A``,
    the flux axis of ``current`` from 0 in steps ``flux_step_Wb``.  Below the first gap a
    lookup clamps to it.

    Parameters
    ----------
    gap0_m : float
        First gap [m].
    log_gap0, log_gap_step : float
        ln(first gap + offset) and the step of the logarithmic gap axis.
    gap_offset_m : float
        The offset of the logarithmic axis [m].
    current_step_A, flux_step_Wb : float
        Steps of the current [A] and flux-linkage [Wb] axes.
    flux, force, current : ndarray
        lambda(gap, i) [Wb], valve force F(gap, i) [N], i(gap, lambda) [A].
    sense : ndarray or None
        Flux linkage of the flux-sensing coil scaled to the excitation turns, (gap, i) [Wb].
    """

    gap0_m: float
    log_gap0: float
    log_gap_step: float
    current_step_A: float
    flux_step_Wb: float
    flux: np.ndarray
    force: np.ndarray
    current: np.ndarray
    sense: np.ndarray | None = None
    gap_offset_m: float = 0.0


def table_current_force(cur_t: np.ndarray, F_t: np.ndarray, u: float, lam: float, flux_step_Wb: float, n_gap: int,
                        n_lam: int, current_step_A: float, n_cur: int, lever: float):
    """(i [A], F [N]) from the tables i(gap, lambda) ``cur_t`` and F(gap, i) ``F_t`` at gap index ``u`` (kernel).

    One gap index serves both lookups; no current or force below zero, both zero for ``lam <= 0``.
    """
    if lam <= 0.0:
        return 0.0, 0.0
    i = bilinear_cell(cur_t, u, lam / flux_step_Wb, n_gap, n_lam)
    if i <= 0.0:
        return 0.0, 0.0
    F = bilinear_cell(F_t, u, i / current_step_A, n_gap, n_cur)
    return i, (lever * F if F > 0.0 else 0.0)


def _rows(a):
    return np.asarray(a, float).tolist()  # Python floats, as the scalar kernels index them


class TableMagnet:
    """Bilinear lookups of :class:`GapTables`: i(gap, lambda), F(gap, i), lambda(gap, i), W'(gap, i).

    Parameters
    ----------
    tables : GapTables
        The tables.
    R_ohm : float
        Coil resistance [Ω].
    end_winding_H : float
        End-winding leakage in the coil's flux linkage, not linked by the sensing coil [H].
    lever : float
        Force factor (see :class:`SaturableMagnet`).
    """

    def __init__(self, tables: GapTables, R_ohm: float, end_winding_H: float = 0.0, lever: float = 1.0):
        self.tables = tables
        self.R = R_ohm
        self.end_winding_H = end_winding_H
        self.lever = lever
        self.g0, self.lg0, self.dlg = tables.gap0_m, tables.log_gap0, tables.log_gap_step
        self.off = tables.gap_offset_m
        self.n_gap = tables.flux.shape[0]
        self.di, self.dl = tables.current_step_A, tables.flux_step_Wb
        self.n_cur, self.n_lam = tables.flux.shape[1], tables.current.shape[1]
        self.lam_t, self.F_t, self.cur_t = _rows(tables.flux), _rows(tables.force), _rows(tables.current)
        self.W_t = _rows(coenergy_rows(tables.flux, self.di))
        self.S_t = _rows(tables.sense) if tables.sense is not None else None

    @property
    def has_sense(self) -> bool:
        """Whether the tables carry the sensing coil's own flux."""
        return self.S_t is not None

    def with_lever(self, lever: float) -> TableMagnet:
        """Return the same tables with another force factor."""
        return TableMagnet(self.tables, self.R, self.end_winding_H, lever)

    def _u(self, gap: float):
        return log_gap_index(gap, self.g0, self.lg0, self.dlg, self.off, self.n_gap)

    def current(self, gap: float, lam: float):
        """i(gap, lambda) [A]."""
        if lam <= 0.0:
            return 0.0
        return max(bilinear_cell(self.cur_t, self._u(gap), lam / self.dl, self.n_gap, self.n_lam), 0.0)

    def force(self, gap: float, i: float):
        """Valve-equivalent attraction [N] (times ``lever``)."""
        if i <= 0.0:
            return 0.0
        return self.lever * max(bilinear_cell(self.F_t, self._u(gap), i / self.di, self.n_gap, self.n_cur), 0.0)

    def current_force(self, gap: float, lam: float):
        """(i(gap, lambda) [A], F(gap, i) [N]) with one gap index (the plant's fast path)."""
        return table_current_force(self.cur_t, self.F_t, self._u(gap), lam, self.dl, self.n_gap, self.n_lam, self.di,
                                   self.n_cur, self.lever)

    def flux(self, gap: float, i: float):
        """lambda(gap, i) [Wb]."""
        return bilinear_cell(self.lam_t, self._u(gap), i / self.di, self.n_gap, self.n_cur)

    def coenergy(self, gap: float, i: float):
        """W'(gap, i) [J]."""
        return bilinear_cell(self.W_t, self._u(gap), i / self.di, self.n_gap, self.n_cur)

    def sense(self, gap: float, i: float):
        """Sensing-coil flux linkage times N_ec/N_fc [Wb] (what the flux-based position table inverts)."""
        return bilinear_cell(self.S_t, self._u(gap), i / self.di, self.n_gap, self.n_cur)
