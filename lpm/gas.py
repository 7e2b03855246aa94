r"""Exhaust blowdown gas force (SPEC §9, thesis Sec. 4.5) and its quadratic simplification.

Compressible-flow model: the cylinder (volume V, optionally driven by the
piston (4.26)–(4.29) with :math:`\theta_c = \pi N_e t/30 + \theta_o`, SPEC §12)
empties through the valve curtain.  Isentropic nozzle flow (4.23) with the
throat Mach number of SPEC §9, capped at 1 (choked flow); isothermal ideal
gas (4.25), so :math:`d(PV)/dt = -\dot m R_g T`.  The valve force pushes the
valve closed: :math:`F_g = C_{gf}(P - P_{atm})A_v` (4.32) — the gauge
pressure, so that no force acts once the cylinder is at ambient.

Curtain area: Blair's frustum for a 45° seat.  Note: the thesis' (4.31)
prints the two branches the wrong way round (its first branch does not
vanish at zero lift); Blair's stage 1 :math:`A = \pi d\cos\phi\,(d_{is} +
d\sin\phi\cos\phi)` holds for :math:`d \le d_{lim} = d_{os} - d_{is}`,
stage 2 :math:`A = \pi\frac{d_{os}+d_{is}}{2}\sqrt{(d - \frac{d_{os}-d_{is}}{2})^2
+ (\frac{d_{os}-d_{is}}{2})^2}` beyond; the two meet continuously at
:math:`d_{lim}`.  The seat diameters are not published: the defaults
(26.0 / 23.5 mm) match the valve face area A_v of Table B.2 and are an assumption.

Quadratic simplification (4.33)–(4.34): :math:`F_{gs} = \gamma f_1(x_L)`,
:math:`\gamma = C_{gf}P_oA_v`, :math:`f_1 = c_1 + c_2x_L + c_3x_L^2`
(:math:`P_o` the gauge pressure at valve opening).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

__all__ = ["GasParams", "curtain_area", "mass_flow", "blowdown_opening", "fit_f1", "TABLE_B2_F1", "f1"]

P_ATM = 101325.0
TABLE_B2_F1 = (0.997, 31.875, -11437.5)  # c1 [1], c2 [1/m], c3 [1/m^2] as printed in Table B.2


@dataclass(frozen=True)
class GasParams:
    """Cylinder, valve and gas (SI). Defaults: the testbench (sealed head volume, compressed air)."""

    volume_m3: float = 60.2e-6
    A_v_m2: float = 5.309e-4
    C_d: float = 0.9
    C_gf: float = 0.8
    d_os_m: float = 26.0e-3
    d_is_m: float = 23.5e-3
    k_t: float = 1.4
    R_g: float = 287.0
    T_K: float = 293.0
    p_atm_Pa: float = P_ATM
    # piston motion (4.26)-(4.29); rpm = 0 keeps the volume fixed
    rpm: float = 0.0
    bore_m: float = 97.0e-3
    piston_stroke_m: float = 90.0e-3
    rod_m: float = 150.0e-3
    theta0_rad: float = math.radians(130.0)


def curtain_area(p: GasParams, lift_m):
    """Valve curtain flow area [m^2] at valve lift ``lift_m`` (45° seat, Blair)."""
    d = np.maximum(np.asarray(lift_m, float), 0.0)
    w = p.d_os_m - p.d_is_m
    s1 = np.pi * d / math.sqrt(2) * (p.d_is_m + d / 2)
    s2 = np.pi * (p.d_os_m + p.d_is_m) / 2 * np.sqrt((d - w / 2) ** 2 + (w / 2) ** 2)
    return np.where(d <= w, s1, s2)


def mass_flow(p: GasParams, P, area):
    """Outflow [kg/s] through ``area`` from pressure ``P`` [Pa abs] to ambient (0 if P <= ambient)."""
    k = p.k_t
    ratio = np.maximum(P / p.p_atm_Pa, 1.0)
    M = np.minimum(np.sqrt(2 / (k - 1) * (ratio ** ((k - 1) / k) - 1)), 1.0)
    return p.C_d * area * M * P * np.sqrt(k / (p.R_g * p.T_K)) / (1 + (k - 1) * M * M / 2) ** ((k + 1) / (2 * (k - 1)))


def _volume(p: GasParams, t):
    if p.rpm == 0:
        return p.volume_m3, 0.0
    th = math.pi * p.rpm * t / 30 + p.theta0_rad
    dth = math.pi * p.rpm / 30
    a = p.piston_stroke_m / 2
    root = math.sqrt(p.rod_m ** 2 - (a * math.sin(th)) ** 2)
    V = math.pi * p.bore_m ** 2 / 4 * (p.rod_m + a - (a * math.cos(th) + root)) + p.volume_m3
    dV = math.pi * p.bore_m ** 2 / 4 * (a * math.sin(th) + a * a * math.sin(th) * math.cos(th) / root) * dth
    return V, dV


def blowdown_opening(p: GasParams, p0_gauge_Pa: float, mech=None, stroke_m=8.0e-3, t_end_s=6e-3):
    """Free opening flight from closed (lift 0) against the gas force, with the blowdown.

    Returns (t, lift, gauge pressure) until the valve reaches full lift, turns back
    (no magnet catches it here) or ``t_end_s``.
    ``mech``: (m, b, k, F_v) of SPEC §6 (default Table B.2); x = lift - S/2.
    """
    m, b, k, Fv = mech or (0.116, 3.390, 117.010e3, 23.402)

    def rhs(t, y):
        P, x, v = y
        lift = x + stroke_m / 2
        V, dV = _volume(p, t)
        mdot = mass_flow(p, P, curtain_area(p, lift))
        dP = (-mdot * p.R_g * p.T_K - P * dV) / V
        Fg = p.C_gf * max(P - p.p_atm_Pa, 0.0) * p.A_v_m2
        a = (-b * v - k * x + Fv - Fg) / m
        return [dP, v, a]

    def full(t, y):
        return y[1] - stroke_m / 2

    def turn(t, y):  # without a magnet the valve may turn back before full lift
        return y[2] if t > 0 else 1.0

    full.terminal = True
    full.direction = 1
    turn.terminal = True
    turn.direction = -1
    y0 = [p.p_atm_Pa + p0_gauge_Pa, -stroke_m / 2, 0.0]
    sol = solve_ivp(rhs, (0, t_end_s), y0, method="LSODA", events=[full, turn], rtol=1e-8, atol=[1e-3, 1e-10, 1e-8],
                    max_step=2e-6, dense_output=False)
    return sol.t, sol.y[1] + stroke_m / 2, sol.y[0] - p.p_atm_Pa


def f1(c, lift_m):
    """Quadratic pressure shape f1 = c1 + c2 x_L + c3 x_L^2 (dimensionless)."""
    lift_m = np.asarray(lift_m, float)
    return c[0] + c[1] * lift_m + c[2] * lift_m ** 2


def fit_f1(p: GasParams | None = None, pressures_bar=(1, 2, 3, 4, 5), max_lift_m=4.0e-3, mech=None) -> dict:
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
        "note": ("SPEC §12: Table B.2's c-values give f1(8 mm) = 0.52 and f1(4 mm) = 0.94, contradicting Sec. 5.8 "
                 "(f1(4 mm) = 0.01); these are refitted from the compressible-flow model (testbench volume "
                 "60.2 cm^3, air at 293 K, assumed seat diameters 26.0/23.5 mm)."),
        "simulated_shape": {f"{pb}bar": per[pb].tolist() for pb in pressures_bar}, "lift_grid_m": grid.tolist(),
        "gas_parameters": {k: getattr(p, k) for k in p.__dataclass_fields__},
    }
