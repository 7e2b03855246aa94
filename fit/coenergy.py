r"""One coenergy for the plant: flux linkage and force from one C¹ function W'(gap, i) (docs/theory.md §8).

The FEA table gives at each grid point the coenergy :math:`W'`, its current derivative, the flux linkage
:math:`\lambda = \partial W'/\partial i`, and its gap derivative, the valve force
:math:`F = -\partial W'/\partial g`.  Interpolating :math:`\lambda` and :math:`F` separately (as the
controller's lookup tables do) leaves a plant whose force is not the gap derivative of its own coenergy:
locally a few percent apart, so that the plant is not conservative.  Here both come from one function,
a Hermite interpolation of :math:`W'` that uses all three FEA quantities:

1. along the gap, at every FEA current :math:`i_j`: the cubic Hermite spline of :math:`W'(g, i_j)` with
   slopes :math:`-F(g, i_j)` (in :math:`u = \ln(g + g_{res})`, the seat's residual gap :math:`g_{res}`),
   and the monotone (PCHIP) interpolant of :math:`\lambda(g, i_j)`;
2. along the current, at any gap: the cubic Hermite spline through the values :math:`W'_j(g)` with slopes
   :math:`\lambda_j(g)` (and :math:`W' = \lambda = 0` at :math:`i = 0`).

Then :math:`W'(g, i) = \sum_j W'_j(g)\,h_j(i) + \lambda_j(g)\,\bar h_j(i)` with the Hermite basis
:math:`h_j, \bar h_j` of the current nodes, and

.. math:: \lambda = \partial W'/\partial i, \qquad F = -\partial W'/\partial g
          = \sum_j F_j(g)\,h_j(i) - \partial_g\lambda_j(g)\,\bar h_j(i)

exactly: the force between current nodes takes its slope from :math:`-\partial\lambda/\partial g`, the
FEA's own reciprocity.  At the FEA's nodes :math:`W'`, :math:`\lambda` and :math:`F` are the FEA's values.
The splines are scipy's (``CubicHermiteSpline``, ``PchipInterpolator``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike
from scipy.interpolate import CubicHermiteSpline, PchipInterpolator

__all__ = ["CoenergyInterpolant"]


class CoenergyInterpolant:
    """λ(g, i) and F(g, i) of one coenergy W'(g, i) through an FEA table's W', λ and F (module docstring).

    Parameters
    ----------
    gap_m, current_A : array_like
        The FEA grid: valve gaps [m] (increasing) and coil currents [A] (increasing, > 0).
    lam_Wb, force_N, coenergy_J : array_like, shape (gaps, currents)
        Flux linkage [Wb], valve force [N] and coenergy [J] at the grid points.
    gap_offset_m : float
        The seat's residual magnetic gap [m]: the gap axis is interpolated in ln(gap + offset).
    """

    def __init__(self, gap_m: ArrayLike, current_A: ArrayLike, lam_Wb: ArrayLike, force_N: ArrayLike,
                 coenergy_J: ArrayLike, gap_offset_m: float):
        self.gap = np.asarray(gap_m, float)
        self.off = float(gap_offset_m)
        cur = np.asarray(current_A, float)
        lam, F, W = (np.asarray(a, float) for a in (lam_Wb, force_N, coenergy_J))
        if not (lam.shape == F.shape == W.shape == (self.gap.size, cur.size)):
            raise ValueError("lam_Wb, force_N and coenergy_J must have shape (gaps, currents)")
        u = np.log(self.gap + self.off)
        s = self.gap + self.off  # dg/du
        self.cur = np.concatenate([[0.0], cur])
        self._W = [CubicHermiteSpline(u, W[:, j], -F[:, j] * s) for j in range(cur.size)]
        self._lam = [PchipInterpolator(u, lam[:, j]) for j in range(cur.size)]

    def grid(self, gap_m: ArrayLike, current_A: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Return λ [Wb] and F [N] on the tensor grid ``gap_m`` × ``current_A`` (gaps inside the table's)."""
        g = np.asarray(gap_m, float)
        c = np.asarray(current_A, float)
        if g.min() < self.gap[0] - 1e-15 or g.max() > self.gap[-1] + 1e-15:
            raise ValueError("gaps outside the table's range")
        W, dW, L, dL = self._nodes(g)
        lam = np.empty((g.size, c.size))
        F = np.empty_like(lam)
        for k in range(g.size):
            lam[k] = CubicHermiteSpline(self.cur, W[k], L[k])(c, 1)
            F[k] = -CubicHermiteSpline(self.cur, dW[k], dL[k])(c) / (g[k] + self.off)
        return lam, F

    def coenergy(self, gap_m: ArrayLike, current_A: ArrayLike) -> np.ndarray:
        """Return W' [J] on the tensor grid (the function whose derivatives :meth:`grid` gives)."""
        W, _, L, _ = self._nodes(np.asarray(gap_m, float))
        c = np.asarray(current_A, float)
        return np.array([CubicHermiteSpline(self.cur, W[k], L[k])(c) for k in range(W.shape[0])])

    def _nodes(self, g: np.ndarray):
        """W', dW'/du, lambda, dlambda/du at the gaps ``g`` and every current node (i = 0 first)."""
        uo = np.log(g + self.off)
        zero = np.zeros(uo.size)
        return tuple(np.column_stack([zero] + [f(uo, d) for f in fs])
                     for fs, d in ((self._W, 0), (self._W, 1), (self._lam, 0), (self._lam, 1)))
