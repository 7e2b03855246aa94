r"""Exhaust blowdown gas force (docs/theory.md §9, thesis Sec. 4.5) and its quadratic simplification.

Compressible-flow model: the cylinder (volume V, optionally driven by the
piston (4.26)–(4.29) with :math:`\theta_c = \pi N_e t/30 + \theta_o`, docs/theory.md §12)
empties through the valve curtain.  Isentropic nozzle flow (4.23) with the
throat Mach number of docs/theory.md §9, capped at 1 (choked flow); isothermal ideal
gas (4.25), so :math:`d(PV)/dt = -\dot m R_g T`.  The valve force pushes the
valve closed: :math:`F_g = C_{gf}(P - P_{atm})A_v` (4.32) — the gauge
pressure, so that no force acts once the cylinder is at ambient.

At engine speed the cylinder empties through all its exhaust valves (``exhaust_valves``, 2 for the
engine's four-valve head, docs/theory.md §9); each valve's force is :math:`F_g` of its own face.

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
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.integrate import solve_ivp

from .mechanics import TABLE_B2, MechParams
from .published import (
    BORE_M,
    DISCHARGE_COEFFICIENT,
    GAS_FORCE_COEFFICIENT,
    HEAD_VOLUME_M3,
    P_ATM,
    STROKE_M,
    VALVE_AREA_M2,
)

__all__ = ["GasParams", "gas_force_N", "curtain_area_m2", "mass_flow_kg_per_s", "outflow", "curtain_area", "mass_flow",
           "cylinder_volume", "pressure_rate_Pa_per_s", "blowdown_opening", "f1", "TESTBENCH_F1"]

#: The gas-force shape f1 (c1, c2 [1/m], c3 [1/m^2]) of the testbench blowdown, refitted from this module's
#: compressible-flow model by ``fit.gas_fit.fit_f1`` and rounded (Table B.2's c-values contradict the thesis'
#: own figure, docs/theory.md §12): the observer's and the feedforward's gas model unless an identification
#: or the engine speed gives another.
TESTBENCH_F1 = (1.009, -55.9, -19980.0)


@dataclass(frozen=True)
class GasParams:
    """Cylinder, valve and gas (SI). Defaults: the testbench (sealed head volume, compressed air)."""

    volume_m3: float = HEAD_VOLUME_M3
    A_v_m2: float = VALVE_AREA_M2
    C_d: float = DISCHARGE_COEFFICIENT
    C_gf: float = GAS_FORCE_COEFFICIENT
    d_os_m: float = 26.0e-3
    d_is_m: float = 23.5e-3
    k_t: float = 1.4
    R_g: float = 287.0
    T_K: float = 293.0
    p_atm_Pa: float = P_ATM
    # piston motion (4.26)-(4.29); rpm = 0 keeps the volume fixed
    rpm: float = 0.0
    #: valves the cylinder blows down through, moving together: 1 on the testbench (one valve on the sealed
    #: head volume), EXHAUST_VALVES_PER_CYLINDER = 2 in the engine (four-valve head, docs/theory.md §9)
    exhaust_valves: int = 1
    bore_m: float = BORE_M
    piston_stroke_m: float = 90.0e-3
    rod_m: float = 150.0e-3
    theta0_rad: float = math.radians(130.0)


def gas_force_N(p: GasParams, gauge_Pa: float) -> float:
    """Gas force on the valve [N] at the cylinder's gauge pressure [Pa], holding it closed: C_gf (P - P_atm) A_v."""
    return p.C_gf * max(gauge_Pa, 0.0) * p.A_v_m2


def curtain_area_m2(p: GasParams, lift_m: float) -> float:
    """Valve curtain flow area [m^2] of one valve at lift ``lift_m`` [m] (45° seat, Blair; scalar kernel)."""
    d = lift_m if lift_m > 0.0 else 0.0
    w = p.d_os_m - p.d_is_m
    if d <= w:
        return math.pi * d / math.sqrt(2) * (p.d_is_m + d / 2)
    return math.pi * (p.d_os_m + p.d_is_m) / 2 * math.sqrt((d - w / 2) ** 2 + (w / 2) ** 2)


def mass_flow_kg_per_s(p: GasParams, P: float, area: float, valves: float = 1.0) -> float:
    """Isentropic outflow [kg/s] through ``valves`` curtains of ``area`` [m^2] from ``P`` [Pa abs] (scalar kernel).

    Zero when ``P`` is at or below ambient; the throat Mach number is capped at 1 (choked flow).
    """
    if P <= p.p_atm_Pa:
        return 0.0
    k = p.k_t
    M = math.sqrt(2 / (k - 1) * ((P / p.p_atm_Pa) ** ((k - 1) / k) - 1))
    if M > 1.0:
        M = 1.0
    return (valves * p.C_d * area * M * P * math.sqrt(k / (p.R_g * p.T_K))
            / (1 + (k - 1) * M * M / 2) ** ((k + 1) / (2 * (k - 1))))


def outflow(p: GasParams, P: float, lift_m: float) -> float:
    """Outflow of the cylinder [kg/s] through every exhaust valve at lift ``lift_m`` (the plant's kernel)."""
    return mass_flow_kg_per_s(p, P, curtain_area_m2(p, lift_m), p.exhaust_valves)


def curtain_area(p: GasParams, lift_m: ArrayLike):
    """:func:`curtain_area_m2` element by element over ``lift_m`` [m] (array in, array out)."""
    return np.vectorize(lambda d: curtain_area_m2(p, float(d)), otypes=[float])(lift_m)


def mass_flow(p: GasParams, P: ArrayLike, area: ArrayLike):
    """:func:`mass_flow_kg_per_s` of one valve element by element over ``P`` [Pa abs] and ``area`` [m^2]."""
    return np.vectorize(lambda pp, a: mass_flow_kg_per_s(p, float(pp), float(a)), otypes=[float])(P, area)


def cylinder_volume(p: GasParams, t: float):
    r"""Cylinder volume [m^3] and its rate [m^3/s] at time ``t`` [s] after the exhaust valve opens.

    Fixed head volume for ``rpm = 0``; else the piston motion (4.26)-(4.29) with
    :math:`\theta_c = \pi N_e t/30 + \theta_o` (docs/theory.md §12).
    """
    if p.rpm == 0:
        return p.volume_m3, 0.0
    th = math.pi * p.rpm * t / 30 + p.theta0_rad
    dth = math.pi * p.rpm / 30
    a = p.piston_stroke_m / 2
    root = math.sqrt(p.rod_m ** 2 - (a * math.sin(th)) ** 2)
    V = math.pi * p.bore_m ** 2 / 4 * (p.rod_m + a - (a * math.cos(th) + root)) + p.volume_m3
    dV = math.pi * p.bore_m ** 2 / 4 * (a * math.sin(th) + a * a * math.sin(th) * math.cos(th) / root) * dth
    return V, dV


def pressure_rate_Pa_per_s(p: GasParams, P: float, lift_m: float, t: float) -> float:
    """Return dP/dt [Pa/s] of the cylinder at ``P`` [Pa abs] with every exhaust valve at ``lift_m`` [m] (scalar kernel).

    ``t`` [s] is the time since the valve was commanded open (the piston's crank angle at speed); isothermal,
    d(PV)/dt = -m' R_g T (docs/theory.md §9).  The plant, the gas-shape fit and the landing observer use it.
    """
    V, dV = cylinder_volume(p, t)
    return (-outflow(p, P, lift_m) * p.R_g * p.T_K - P * dV) / V


def blowdown_opening(p: GasParams, p0_gauge_Pa: float, mech: MechParams = TABLE_B2, stroke_m: float = STROKE_M,
                     t_end_s: float = 6e-3):
    """Free opening flight from closed (lift 0) against the gas force, with the blowdown.

    Returns (t, lift, gauge pressure) until the valve reaches full lift, turns back
    (no magnet catches it here) or ``t_end_s``.
    ``mech``: the mechanics of docs/theory.md §6 (default Table B.2); x = lift - S/2.
    """
    m, b, k, Fv = mech.m_kg, mech.b_N_s_per_m, mech.k_N_per_m, mech.F_v_N

    def rhs(t: float, y: np.ndarray):
        P, x, v = y
        lift = x + stroke_m / 2
        dP = pressure_rate_Pa_per_s(p, P, lift, t)
        Fg = gas_force_N(p, P - p.p_atm_Pa)
        a = (-b * v - k * x + Fv - Fg) / m
        return [dP, v, a]

    def full(t: float, y: np.ndarray):
        return y[1] - stroke_m / 2

    def turn(t: float, y: np.ndarray):  # without a magnet the valve may turn back before full lift
        return y[2] if t > 0 else 1.0

    full.terminal = True
    full.direction = 1
    turn.terminal = True
    turn.direction = -1
    y0 = [p.p_atm_Pa + p0_gauge_Pa, -stroke_m / 2, 0.0]
    sol = solve_ivp(rhs, (0, t_end_s), y0, method="LSODA", events=[full, turn], rtol=1e-8, atol=[1e-3, 1e-10, 1e-8],
                    max_step=2e-6, dense_output=False)
    return sol.t, sol.y[1] + stroke_m / 2, sol.y[0] - p.p_atm_Pa


def f1(c: Sequence[float], lift_m: ArrayLike):
    """Quadratic pressure shape f1 = c1 + c2 x_L + c3 x_L^2 (dimensionless)."""
    lift_m = np.asarray(lift_m, float)
    return c[0] + c[1] * lift_m + c[2] * lift_m ** 2
