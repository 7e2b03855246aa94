"""Refit of the quadratic gas-force shape f1 (4.33)-(4.34) from the compressible-flow blowdown model.

docs/theory.md §12: Table B.2's c-values contradict Sec. 5.8; c1..c3 are refitted from ``lpm.gas`` and both
sets are reported.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy.integrate import solve_ivp

from lpm.gas import GasParams, blowdown_opening, f1, pressure_rate_Pa_per_s
from lpm.mechanics import TABLE_B2, MechParams
from lpm.published import STROKE_M, TABLE_B2_F1

__all__ = ["fit_f1", "fit_f1_stroke"]


def fit_f1(p: GasParams | None = None, pressures_bar: Sequence[float] = (1, 2, 3, 4, 5), max_lift_m: float = 4.0e-3,
           mech: MechParams = TABLE_B2) -> dict:
    """Least-squares c1, c2, c3 of f1 = (P - P_atm)/P_o over lift 0..``max_lift_m``, pooled over pressures."""
    p = p or GasParams()
    L, Y = [], []
    per = {}
    grid = np.linspace(0, max_lift_m, 81)
    for pb in pressures_bar:
        t, lift, pg = blowdown_opening(p, pb * 1e5, mech)
        y = np.interp(grid, lift, pg / (pb * 1e5), right=np.nan)
        if np.isnan(y).any():
            raise RuntimeError(f"at {pb} bar the valve did not reach {max_lift_m * 1e3:g} mm lift")
        L.append(grid)
        Y.append(y)
        per[pb] = y
    L, Y = np.concatenate(L), np.concatenate(Y)
    A = np.vstack([np.ones_like(L), L, L * L]).T
    c, *_ = np.linalg.lstsq(A, Y, rcond=None)
    res = A @ c - Y
    return {
        "c1": float(c[0]), "c2_per_m": float(c[1]), "c3_per_m2": float(c[2]),
        "rms_residual": float(np.sqrt(np.mean(res ** 2))), "max_abs_residual": float(np.max(np.abs(res))),
        "fit_lift_range_m": [0.0, max_lift_m], "pressures_bar_gauge": list(pressures_bar),
        "f1_at_4mm": float(f1(c, 4e-3)), "f1_at_8mm": float(f1(c, 8e-3)),
        "table_B2": {"c1": TABLE_B2_F1[0], "c2_per_m": TABLE_B2_F1[1], "c3_per_m2": TABLE_B2_F1[2],
                     "f1_at_4mm": float(f1(TABLE_B2_F1, 4e-3)), "f1_at_8mm": float(f1(TABLE_B2_F1, 8e-3))},
        "note": ("docs/theory.md §12: Table B.2's c-values give f1(8 mm) = 0.52 and f1(4 mm) = 0.94, contradicting "
                 "Sec. 5.8 "
                 "(f1(4 mm) = 0.01); these are refitted from the compressible-flow model (testbench volume "
                 "60.2 cm^3, air at 293 K, assumed seat diameters 26.0/23.5 mm)."),
        "simulated_shape": {f"{pb}bar": per[pb].tolist() for pb in pressures_bar}, "lift_grid_m": grid.tolist(),
        "gas_parameters": {k: getattr(p, k) for k in p.__dataclass_fields__},
    }


def fit_f1_stroke(p: GasParams, pressures_bar: Sequence[float] = (1, 2, 3, 4, 5), opening_time_s: float = 4.5e-3,
                  stroke_m: float = STROKE_M) -> dict:
    """c1, c2, c3 of f1 over the **whole stroke** along a controlled opening, for the observer at engine speed.

    The free flight of :func:`fit_f1` turns back before full lift when the piston keeps the cylinder
    pressurised, and a shape fitted to 4 mm and clipped at zero tells the observer there is no gas near
    the seat.  Here the lift follows a controlled opening, L(t) = S/2 (1 - cos(pi t / T)) over
    ``opening_time_s`` (the 98-98 % transition of the landing laws), the blowdown (with the piston motion
    and every exhaust valve of ``p``) is integrated along it, and (P - P_atm)/P_o is fitted by least
    squares over 0..S, pooled over ``pressures_bar``.
    """
    T = opening_time_s
    grid = np.linspace(0.0, stroke_m, 81)
    L, Y = [], []
    for pb in pressures_bar:
        def rhs(t: float, y: np.ndarray):
            lift = 0.5 * stroke_m * (1 - math.cos(math.pi * min(t, T) / T))
            return [pressure_rate_Pa_per_s(p, y[0], lift, t)]
        ts = T / math.pi * np.arccos(1 - 2 * grid / stroke_m)  # the times the grid lifts are passed
        sol = solve_ivp(rhs, (0.0, T), [p.p_atm_Pa + pb * 1e5], t_eval=ts, rtol=1e-8, atol=1e-3, max_step=2e-6)
        L.append(grid)
        Y.append((sol.y[0] - p.p_atm_Pa) / (pb * 1e5))
    L, Y = np.concatenate(L), np.concatenate(Y)
    A = np.vstack([np.ones_like(L), L, L * L]).T
    c, *_ = np.linalg.lstsq(A, Y, rcond=None)
    res = A @ c - Y
    return {"c1": float(c[0]), "c2_per_m": float(c[1]), "c3_per_m2": float(c[2]),
            "rms_residual": float(np.sqrt(np.mean(res ** 2))), "max_abs_residual": float(np.max(np.abs(res))),
            "fit_lift_range_m": [0.0, stroke_m], "opening_time_s": T, "rpm": p.rpm, "exhaust_valves": p.exhaust_valves,
            "f1_at_full_lift": float(f1(c, stroke_m)), "min_shape_over_stroke": float(Y.min())}
