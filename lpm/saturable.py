r"""Saturable (Ilić-Spong) lumped-parameter magnet model (docs/theory.md §6), vectorised.

With :math:`g(s) = \beta/(\kappa - s) + \alpha` where :math:`s` is the
magnet's own position coordinate (valve travel toward its poles; the valve
gap to the poles is :math:`S/2 - s`):

.. math::
    \lambda = \psi\,(1 - e^{-i g}),\qquad
    W' = \psi\left(i + \frac{e^{-i g} - 1}{g}\right),\qquad
    F = \frac{\partial W'}{\partial s} = \psi g' \frac{1 - (1 + i g) e^{-i g}}{g^2}.

All functions here take the **valve gap** to the magnet's poles
``gap_m`` [m]: the opener's position is ``x = S/2 - gap`` and the closer's
mirrored coordinate ``x' = S/2 - gap``, so ``kappa - x = kappa - S/2 + gap``.
The force returned is the energy-consistent valve-equivalent force
:math:`\partial W'/\partial x` (positive: attraction toward the poles).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from .published import HALF_STROKE_M, TABLE_B1_VALUES

__all__ = ["SaturableParams", "TABLE_B1", "flux_linkage", "coenergy", "force", "dlambda_di", "dlambda_dx",
           "saturable_current_force", "saturable_force"]


@dataclass(frozen=True)
class SaturableParams:
    """Parameters of the saturable LPM (Table B.1).

    Parameters
    ----------
    psi_Wb : float
        Saturation flux linkage [Wb].
    beta_m_per_A : float
        [m/A].
    kappa_m : float
        [m].
    alpha_per_A : float
        [1/A].
    """

    psi_Wb: float
    beta_m_per_A: float
    kappa_m: float
    alpha_per_A: float

    def g(self, gap_m: ArrayLike):
        """G = beta/(kappa - x) + alpha [1/A] at valve gap ``gap_m`` [m]."""
        d = self.kappa_m - (HALF_STROKE_M - np.asarray(gap_m, float))
        return self.beta_m_per_A / d + self.alpha_per_A

    def dg(self, gap_m: ArrayLike):
        """dg/dx = beta/(kappa - x)^2 [1/(A m)]."""
        d = self.kappa_m - (HALF_STROKE_M - np.asarray(gap_m, float))
        return self.beta_m_per_A / d ** 2


#: Table B.1 (the numbers are defined in :mod:`lpm.published`).
TABLE_B1 = {m: SaturableParams(**v) for m, v in TABLE_B1_VALUES.items()}


def flux_linkage(p: SaturableParams, gap_m: ArrayLike, i_A: ArrayLike):
    """lambda(x, i) [Wb]."""
    return p.psi_Wb * (1 - np.exp(-np.asarray(i_A, float) * p.g(gap_m)))


def dlambda_di(p: SaturableParams, gap_m: ArrayLike, i_A: ArrayLike):
    """D lambda / d i [H]."""
    g = p.g(gap_m)
    return p.psi_Wb * g * np.exp(-np.asarray(i_A, float) * g)


def dlambda_dx(p: SaturableParams, gap_m: ArrayLike, i_A: ArrayLike):
    """D lambda / d x [Wb/m] (x toward the poles)."""
    i = np.asarray(i_A, float)
    return p.psi_Wb * i * p.dg(gap_m) * np.exp(-i * p.g(gap_m))


def coenergy(p: SaturableParams, gap_m: ArrayLike, i_A: ArrayLike):
    """W'(x, i) [J] (5.66)."""
    i = np.asarray(i_A, float)
    g = p.g(gap_m)
    return p.psi_Wb * (i + np.expm1(-i * g) / g)


def force(p: SaturableParams, gap_m: ArrayLike, i_A: ArrayLike):
    """F = dW'/dx [N] (4.18 without the lever factor; attraction positive)."""
    i = np.asarray(i_A, float)
    g = p.g(gap_m)
    return p.psi_Wb * p.dg(gap_m) * (1 - (1 + i * g) * np.exp(-i * g)) / g ** 2


def saturable_current_force(psi: float, beta: float, off: float, alpha: float, lever: float, gap: float,
                            lam: float):
    r"""Return (current [A], force [N]) of the saturable LPM at gap ``gap`` [m] and flux ``lam`` [Wb] (scalar kernel).

    With :math:`d = \mathrm{off} + \max(g, 0)` (``off`` = κ − S/2), :math:`G = \beta/d + \alpha`:
    :math:`i = -\ln(1 - \lambda/\psi)/G` (4.6 inverted) and the valve-equivalent
    :math:`F = \mathrm{lever}\,\psi (\beta/d^2)(1 - (1 + iG)e^{-iG})/G^2` (4.18), ``lever`` 1 in the
    energy-consistent convention.  Both zero for ``lam <= 0``.
    """
    if lam <= 0.0:
        return 0.0, 0.0
    d = off + (gap if gap > 0.0 else 0.0)
    g = beta / d + alpha
    r = min(lam / psi, 1.0 - 1e-15)
    i = -math.log1p(-r) / g
    return i, saturable_force(psi, beta, off, alpha, lever, gap, i)


def saturable_force(psi: float, beta: float, off: float, alpha: float, lever: float, gap: float, i: float) -> float:
    """Return the valve-equivalent force [N] (4.18) of the saturable LPM at gap ``gap`` [m] and current ``i`` [A].

    The scalar kernel of :func:`force` (zero for ``i <= 0``); ``lever`` 1 in the energy-consistent convention.
    """
    if i <= 0.0:
        return 0.0
    d = off + (gap if gap > 0.0 else 0.0)
    g = beta / d + alpha
    u = i * g
    return lever * psi * (beta / (d * d)) * (-math.expm1(-u) - u * math.exp(-u)) / (g * g)
