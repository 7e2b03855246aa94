r"""Mechanics of the rigid valve-armature (docs/theory.md §6, (4.20)) and its free response.

:math:`m\ddot x = -b\dot x - k x + F_v - F_g + F_o - F_c`, x the valve position; the
magnet forces :math:`F_o, F_c \ge 0` are valve-equivalent (energy-consistent, docs/theory.md §3).
Without magnet and gas forces the response from a release is the damped oscillation of
:func:`free_response`, which the grey-box identification (``fit.mechanics``) fits.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from .published import TABLE_B2_VALUES

__all__ = ["MechParams", "TABLE_B2", "free_response"]


@dataclass(frozen=True)
class MechParams:
    """Mechanical parameters of the valve-armature (valve coordinates).

    Parameters
    ----------
    m_kg : float
        Effective moving mass [kg].
    b_N_s_per_m : float
        Viscous damping [N s/m].
    k_N_per_m : float
        Spring stiffness [N/m].
    F_v_N : float
        Spring preload toward the open side at x = 0 [N].
    """

    m_kg: float = TABLE_B2_VALUES["m_kg"]
    b_N_s_per_m: float = TABLE_B2_VALUES["b_N_s_per_m"]
    k_N_per_m: float = TABLE_B2_VALUES["k_N_per_m"]
    F_v_N: float = TABLE_B2_VALUES["F_v_N"]


#: Table B.2 (the numbers are defined in :mod:`lpm.published`).
TABLE_B2 = MechParams()


def free_response(k_m: float, b_m: float, fv_m: float, x0: float, v0: float, t: ArrayLike):
    """Position [m] and velocity [m/s] of x'' = -b_m x' - k_m x + fv_m from (x0, v0) at t = 0.

    Parameters
    ----------
    k_m, b_m, fv_m : float
        k/m [1/s^2], b/m [1/s] and F_v/m [m/s^2] (underdamped).
    x0, v0 : float
        Initial position [m] and velocity [m/s].
    t : array_like
        Times from the release [s].
    """
    t = np.asarray(t, float)
    wn2 = k_m
    xe = fv_m / wn2
    s = 0.5 * b_m
    wd = np.sqrt(max(wn2 - s * s, 1e-12))
    A = x0 - xe
    B = (v0 + s * A) / wd
    e = np.exp(-s * t)
    c, sn = np.cos(wd * t), np.sin(wd * t)
    x = xe + e * (A * c + B * sn)
    v = e * ((-s * A + wd * B) * c + (-s * B - wd * A) * sn)
    return x, v
