"""The few numerical kernels every floor shares, each written once.

* table lookup on regular grids: :func:`bilinear` / :func:`linear` (vectorised, the C header's
  functions) and their scalar twins :func:`bilinear_cell` / :func:`linear_cell`, pure Python for
  the time-domain plant and controller, where a NumPy call per sample would cost more than the
  arithmetic (the scalar ones are plant kernels, :mod:`lpm.jit`); ``tests/test_numerics.py`` holds both
  against :class:`scipy.interpolate.RegularGridInterpolator`;
* :func:`bisect`: the bracket of a monotone function's crossing of a target;
* :func:`log_gap_index`: the fractional index on the tables' logarithmic gap axis;
* :func:`rk4_step_scalar`: one classical Runge-Kutta step of a scalar ``f(t, y)``.

They live on the ground floor because the FEA, the identification and the controller all use
them; no well-kept library offers a scalar bilinear cell or an RK4 step without per-call overhead
that would dominate a 50 kHz simulation loop.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["bilinear", "linear", "bilinear_cell", "linear_cell", "log_gap_index", "bisect", "rk4_step_scalar"]


def bilinear(x0: float, dx: float, y0: float, dy: float, table: np.ndarray, x: ArrayLike, y: ArrayLike):
    """Bilinear lookup on a regular grid, clamped at its edges (vectorised).

    Parameters
    ----------
    x0, dx, y0, dy : float
        First value and step of the two axes.
    table : array_like, shape (nx, ny)
        Values on the grid.
    x, y : array_like
        Query points (broadcast together).
    """
    table = np.asarray(table, float)
    nx, ny = table.shape
    u = np.clip((np.asarray(x, float) - x0) / dx, 0.0, nx - 1.0)
    w = np.clip((np.asarray(y, float) - y0) / dy, 0.0, ny - 1.0)
    i = np.minimum(np.floor(u).astype(int), nx - 2)
    j = np.minimum(np.floor(w).astype(int), ny - 2)
    fu, fw = u - i, w - j
    return ((1 - fu) * (1 - fw) * table[i, j] + fu * (1 - fw) * table[i + 1, j]
            + (1 - fu) * fw * table[i, j + 1] + fu * fw * table[i + 1, j + 1])


def linear(x0: float, dx: float, table: np.ndarray, x: ArrayLike):
    """Linear lookup on a regular 1-D grid, clamped at its edges (vectorised)."""
    table = np.asarray(table, float)
    u = np.clip((np.asarray(x, float) - x0) / dx, 0.0, table.size - 1.0)
    k = np.minimum(np.floor(u).astype(int), table.size - 2)
    f = u - k
    return (1 - f) * table[k] + f * table[k + 1]


def bilinear_cell(rows: Sequence[Sequence[float]], u: float, w: float, nx: int, ny: int):
    """Bilinear value of the row-list table ``rows`` at fractional indices (u, w), clamped (scalar)."""
    u = 0.0 if u < 0.0 else (nx - 1.0 if u > nx - 1.0 else u)
    w = 0.0 if w < 0.0 else (ny - 1.0 if w > ny - 1.0 else w)
    i = int(u)
    j = int(w)
    if i > nx - 2:
        i = nx - 2
    if j > ny - 2:
        j = ny - 2
    fu, fw = u - i, w - j
    r0, r1 = rows[i], rows[i + 1]
    return (1 - fu) * (1 - fw) * r0[j] + fu * (1 - fw) * r1[j] + (1 - fu) * fw * r0[j + 1] + fu * fw * r1[j + 1]


def linear_cell(values: Sequence[float], u: float, n: int):
    """Linear value of the list ``values`` at fractional index u, clamped (scalar)."""
    u = 0.0 if u < 0.0 else (n - 1.0 if u > n - 1.0 else u)
    k = int(u)
    if k > n - 2:
        k = n - 2
    f = u - k
    return (1 - f) * values[k] + f * values[k + 1]


def bisect(f: Callable[[float], float], target: float, lo: float, hi: float, iters: int):
    """Bracket ``(lo, hi)`` of where the non-decreasing ``f`` crosses ``target``, after ``iters`` halvings.

    At every step the midpoint replaces ``lo`` if ``f(mid) < target``, else ``hi``.
    """
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        if f(mid) < target:
            lo = mid
        else:
            hi = mid
    return lo, hi


def log_gap_index(gap: float, gap0: float, log_gap0: float, log_gap_step: float, offset: float, n_gap: int) -> float:
    """Fractional index of ``gap`` [m] on a gap axis uniform in ln(gap + ``offset``) from ``gap0`` (scalar kernel).

    Gaps below the first clamp to index 0, beyond the last to ``n_gap - 1``.
    """
    u = ((math.log(gap + offset) if gap > gap0 else log_gap0) - log_gap0) / log_gap_step
    return u if u < n_gap - 1.0 else n_gap - 1.0


def rk4_step_scalar(f: Callable[[float, float], float], t: float, y: float, h: float):
    """One classical fourth-order Runge-Kutta step of the scalar ``y' = f(t, y)`` over ``h``."""
    k1 = f(t, y)
    k2 = f(t + h / 2, y + h / 2 * k1)
    k3 = f(t + h / 2, y + h / 2 * k2)
    k4 = f(t + h, y + h * k3)
    return y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
