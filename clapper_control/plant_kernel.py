r"""The plant's right-hand side and its event-splitting RK4 step: one set of plain functions.

:func:`rhs` is the model (``rhs(t, x, u, params)``, python-control's contract) and :func:`step` advances
it over one plant step, locating contacts with a stop and a coil's flux reaching zero under a negative
command inside the step.  Both take the parameters as typed records (:class:`PlantRecord`,
:class:`MagnetRecord`, :class:`MechRecord` and the gas record of :func:`gas_record`): named fields, no
positional arrays.  The interpreter runs these functions as they are; :func:`kernels` hands out either
them or the same functions compiled by numba (:mod:`lpm.jit`), so there is one plant, not a Python plant
and a compiled twin (``tests/test_plant.py`` holds the two execution paths equal over the plant's whole
input space).

Magnet kinds (``MagnetRecord.kind``): :data:`TABLE` (the hybrid plant's FEA tables,
:class:`lpm.magnets.TableMagnet`) and :data:`SATURABLE` (the analytic Ilić-Spong LPM,
:class:`lpm.magnets.SaturableMagnet`); both are evaluated by the very functions those classes use
(:func:`lpm.numerics.bilinear_cell`, :func:`lpm.saturable.saturable_current_force`).
"""

from __future__ import annotations

import dataclasses
import os
from typing import NamedTuple

import numpy as np

from lpm.gas import (
    GasParams,
    curtain_area_m2,
    cylinder_volume,
    gas_force_N,
    mass_flow_kg_per_s,
    outflow,
    pressure_rate_Pa_per_s,
)
from lpm.jit import HAVE_NUMBA, compile_kernels
from lpm.magnets import SaturableMagnet, TableMagnet, table_current_force
from lpm.mechanics import MechParams
from lpm.numerics import bilinear_cell, log_gap_index
from lpm.published import HALF_STROKE_M
from lpm.saturable import saturable_current_force, saturable_force

__all__ = ["TABLE", "SATURABLE", "N_STATE", "KERNELS", "GasRecord", "MechRecord", "MagnetRecord", "PlantRecord",
           "gas_record", "mech_record", "magnet_record", "plant_record", "current_force", "coil", "rhs", "rk4", "step",
           "kernels", "compiled_available"]

TABLE, SATURABLE = 0, 1
#: Length of the state vector: 5 physical states and 9 energy accumulators (``clapper_control.plant``).
N_STATE = 14
S2 = HALF_STROKE_M

#: The gas record: :class:`lpm.gas.GasParams`' fields as a named tuple (what a compiled kernel can take).
GasRecord = NamedTuple("GasRecord", [(f.name, float) for f in dataclasses.fields(GasParams)])


class MechRecord(NamedTuple):
    """The mechanics of :class:`lpm.mechanics.MechParams` (SI)."""

    m_kg: float
    b_N_s_per_m: float
    k_N_per_m: float
    F_v_N: float


class MagnetRecord(NamedTuple):
    """One coil and its magnet: kind, resistances, force factor, and the fields of its kind.

    Saturable: ``psi_Wb, beta_m_per_A, alpha_per_A`` and ``off_m`` = κ − S/2.  Table: the log gap axis
    (``gap0_m, log_gap0, log_gap_step, off_m`` the axis offset, ``n_gap``), the flux axis of ``current``
    (``flux_step_Wb, n_lam``) and the current axis of ``force`` (``current_step_A, n_cur``).  The other
    kind's fields are zero and its tables 1 × 1.
    """

    kind: int
    R_ohm: float
    eddy_R_ohm: float
    lever: float
    off_m: float
    psi_Wb: float
    beta_m_per_A: float
    alpha_per_A: float
    gap0_m: float
    log_gap0: float
    log_gap_step: float
    n_gap: int
    flux_step_Wb: float
    n_lam: int
    current_step_A: float
    n_cur: int
    current: object
    force: object


class PlantRecord(NamedTuple):
    """Everything :func:`rhs` needs: mechanics, gas, both magnets."""

    mech: MechRecord
    gas: tuple
    opener: MagnetRecord
    closer: MagnetRecord


def gas_record(gas: GasParams) -> tuple:
    """:class:`lpm.gas.GasParams` as the kernels' record (every field a float)."""
    return GasRecord(*(float(getattr(gas, f)) for f in GasRecord._fields))


def magnet_record(mag: SaturableMagnet | TableMagnet, eddy_R_ohm: float = 0.0, arrays: bool = False) -> MagnetRecord:
    """Return the record of a :class:`~lpm.magnets.TableMagnet` or :class:`~lpm.magnets.SaturableMagnet`.

    ``arrays``: the tables as NumPy arrays (for compiled kernels), else as row lists (faster interpreted).
    """
    if isinstance(mag, SaturableMagnet):
        one = np.zeros((1, 1)) if arrays else [[0.0]]
        return MagnetRecord(SATURABLE, float(mag.R), float(eddy_R_ohm), float(mag.lever), float(mag.off),
                            float(mag.psi), float(mag.beta), float(mag.alpha), 0.0, 0.0, 1.0, 1, 1.0, 1, 1.0, 1,
                            one, one)
    if not isinstance(mag, TableMagnet):
        raise TypeError(f"the plant takes TableMagnet or SaturableMagnet magnets, not {type(mag).__name__}")
    cur = np.ascontiguousarray(mag.tables.current, float) if arrays else mag.cur_t
    force = np.ascontiguousarray(mag.tables.force, float) if arrays else mag.F_t
    return MagnetRecord(TABLE, float(mag.R), float(eddy_R_ohm), float(mag.lever), float(mag.off), 0.0, 0.0, 0.0,
                        float(mag.g0), float(mag.lg0), float(mag.dlg), int(mag.n_gap), float(mag.dl), int(mag.n_lam),
                        float(mag.di), int(mag.n_cur), cur, force)


def mech_record(mech: MechParams) -> MechRecord:
    """Return the :class:`MechRecord` of the mechanics ``mech``."""
    return MechRecord(float(mech.m_kg), float(mech.b_N_s_per_m), float(mech.k_N_per_m), float(mech.F_v_N))


def plant_record(mech: MechParams, gas: GasParams, opener: SaturableMagnet | TableMagnet,
                 closer: SaturableMagnet | TableMagnet, eddy_R_opener_ohm: float = 0.0, eddy_R_closer_ohm: float = 0.0,
                 arrays: bool = False) -> PlantRecord:
    """Return the :class:`PlantRecord` of the plant's mechanics, gas and magnets (see :func:`magnet_record`)."""
    return PlantRecord(mech_record(mech), gas_record(gas), magnet_record(opener, eddy_R_opener_ohm, arrays),
                       magnet_record(closer, eddy_R_closer_ohm, arrays))


def current_force(mag: MagnetRecord, gap: float, lam: float):
    """(magnetising current [A], valve-equivalent force [N]) of one magnet at ``gap`` [m] and flux ``lam`` [Wb]."""
    if mag.kind == SATURABLE:
        return saturable_current_force(mag.psi_Wb, mag.beta_m_per_A, mag.off_m, mag.alpha_per_A, mag.lever, gap, lam)
    u = log_gap_index(gap, mag.gap0_m, mag.log_gap0, mag.log_gap_step, mag.off_m, mag.n_gap)
    return table_current_force(mag.current, mag.force, u, lam, mag.flux_step_Wb, mag.n_gap, mag.n_lam,
                               mag.current_step_A, mag.n_cur, mag.lever)


def coil(u: float, lam: float, R: float, i_m: float, R_e: float):
    """(dλ/dt, terminal current, eddy current) of one coil; a blocked diode (λ <= 0, u < 0) carries nothing."""
    if lam <= 0.0 and u < 0.0:
        return 0.0, 0.0, 0.0
    if R_e:
        e = (u - R * i_m) / (1.0 + R / R_e)
        i_e = e / R_e
        return e, i_m + i_e, i_e
    return u - R * i_m, i_m, 0.0


def rhs(t: float, x: np.ndarray, u: tuple[float, float, float], params: PlantRecord):
    """Time derivative of the plant state ``x`` (``clapper_control.plant.STATE_NAMES``, then the energy accumulators).

    ``t`` [s]: time since the exhaust valve was commanded open (the crank angle of the piston motion);
    ``u`` = (u_opener [V], u_closer [V], F_gas [N]): the bridge voltages and an external gas force on the valve,
    positive toward the seat as the blowdown's own (an FMU's or a co-simulation's gas model; 0 for none).
    """
    pos, v, lam_o, lam_c, P = x[0], x[1], x[2], x[3], x[4]
    u_o, u_c, F_x = u[0], u[1], u[2]
    m, gas, mo, mc = params.mech, params.gas, params.opener, params.closer
    i_o, F_o = current_force(mo, S2 - pos, lam_o)
    i_c, F_c = current_force(mc, S2 + pos, lam_c)
    F_g = gas_force_N(gas, P - gas.p_atm_Pa)
    a = (-m.b_N_s_per_m * v - m.k_N_per_m * pos + m.F_v_N - F_g - F_x + F_o - F_c) / m.m_kg
    # on a stop, pressed into it and not rebounding: at rest
    if (pos >= S2 and a > 0 and v >= 0) or (pos <= -S2 and a < 0 and v <= 0):
        a, v = 0.0, 0.0
    dP = 0.0
    if P > gas.p_atm_Pa:
        # fixed head volume, or the piston motion (4.26)-(4.29) when rpm > 0
        dP = pressure_rate_Pa_per_s(gas, P, pos + S2, t)
    eo, it_o, ie_o = coil(u_o, lam_o, mo.R_ohm, i_o, mo.eddy_R_ohm)
    ec, it_c, ie_c = coil(u_c, lam_c, mc.R_ohm, i_c, mc.eddy_R_ohm)
    po, pc = u_o * it_o, u_c * it_c
    out = np.empty(N_STATE)
    out[0], out[1], out[2], out[3], out[4] = v, a, eo, ec, dP
    out[5], out[6] = po, pc
    out[7] = -po if po < 0.0 else 0.0
    out[8] = -pc if pc < 0.0 else 0.0
    out[9], out[10] = mo.R_ohm * it_o * it_o, mc.R_ohm * it_c * it_c
    out[11], out[12] = mo.eddy_R_ohm * ie_o * ie_o, mc.eddy_R_ohm * ie_c * ie_c
    out[13] = (F_o - F_c) * v
    return out


def rk4(t: float, s: np.ndarray, h: float, u: tuple[float, float, float], params: PlantRecord):
    """One classical fourth-order Runge-Kutta step of :func:`rhs` from state ``s`` at ``t`` over ``h`` [s]."""
    k1 = rhs(t, s, u, params)
    k2 = rhs(t + h / 2, s + h / 2 * k1, u, params)
    k3 = rhs(t + h / 2, s + h / 2 * k2, u, params)
    k4 = rhs(t + h, s + h * k3, u, params)
    return s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def _event(s0, s1, u):
    """(state index, target) of the first event crossed over a step, or (-1, 0.0): a stop, then a diode."""
    if s1[0] > S2 and s0[0] < S2:
        return 0, S2
    if s1[0] < -S2 and s0[0] > -S2:
        return 0, -S2
    if s1[2] < 0.0 < s0[2] and u[0] < 0.0:
        return 2, 0.0
    if s1[3] < 0.0 < s0[3] and u[1] < 0.0:
        return 3, 0.0
    return -1, 0.0


def _locate(t: float, s0, h: float, u, params: PlantRecord, k: int, target: float) -> float:
    """Step length in (0, h] at which state ``k`` reaches ``target`` (regula falsi on the RK4 step length)."""
    a, fa = 0.0, s0[k] - target
    b, fb = h, rk4(t, s0, h, u, params)[k] - target
    c = b
    for _ in range(40):
        c = b - fb * (b - a) / (fb - fa) if fb != fa else 0.5 * (a + b)
        c = min(max(c, a + 1e-3 * (b - a)), b - 1e-3 * (b - a))
        fc = rk4(t, s0, c, u, params)[k] - target
        if abs(fc) <= 1e-13 * max(abs(target), 1e-3) or b - a < 1e-15:
            return c
        if (fc > 0) == (fa > 0):
            a, fa = c, fc
        else:
            b, fb = c, fc
    return c


def step(s: np.ndarray, t: float, h: float, u: tuple[float, float, float], restitution: float, rest_velocity: float,
         params: PlantRecord):
    """Advance the state ``s`` (array) at gas time ``t`` over ``h`` [s] under ``u`` = (u_o [V], u_c [V], F_gas [N]).

    Events inside the step (a stop, a coil's flux reaching zero under a negative command) are located, the
    step split there, the event applied exactly (the armature placed on the stop with the velocity
    ``-restitution v``, zero below ``rest_velocity``; the flux set to zero) and the rest integrated.
    Returns (state, gas time, largest impact velocity or -1.0, the stop hit: +1 opener, -1 closer, 0 none).
    """
    impact = -1.0
    contact = 0
    remaining = h
    for _ in range(6):  # at most a few events in one step
        s1 = rk4(t, s, remaining, u, params)
        k, target = _event(s, s1, u)
        if k < 0:
            s, t = s1, t + remaining
            break
        tau = _locate(t, s, remaining, u, params, k, target)
        s = rk4(t, s, tau, u, params)
        t += tau
        remaining -= tau
        s[k] = target
        if k == 0:  # contact: restitution, or plastic
            v_in = abs(s[1])
            impact = v_in if impact < 0 else max(impact, v_in)
            contact = 1 if target > 0 else -1
            v_out = -restitution * s[1]
            s[1] = v_out if abs(v_out) >= rest_velocity else 0.0
        if remaining <= 1e-15:
            break
    # round-off guards: the stops and the diodes
    s[0] = min(max(s[0], -S2), S2)
    if abs(s[0]) == S2 and s[1] * s[0] > 0:
        v_in = abs(s[1])
        impact = v_in if impact < 0 else max(impact, v_in)
        contact = 1 if s[0] > 0 else -1
        s[1] = 0.0
    s[2], s[3] = max(s[2], 0.0), max(s[3], 0.0)
    s[4] = max(s[4], params.gas.p_atm_Pa)
    return s, t, impact, contact


#: Every function the step calls, in this module and below it (compiled together).
KERNELS = (bilinear_cell, log_gap_index, table_current_force, saturable_force, saturable_current_force, gas_force_N,
           cylinder_volume, curtain_area_m2, mass_flow_kg_per_s, outflow, pressure_rate_Pa_per_s, current_force, coil,
           rhs, rk4, _event, _locate, step)


def compiled_available() -> bool:
    """Whether the compiled kernels can be used (numba installed, not disabled by ``CLAPPER_PLANT=python``)."""
    return HAVE_NUMBA and os.environ.get("CLAPPER_PLANT", "auto") != "python"


def kernels(compiled: bool):
    """Return the plant's ``(step, rhs)``: the functions of this module, or the same functions compiled by numba."""
    if not compiled:
        return step, rhs
    k = compile_kernels(KERNELS)
    return k["step"], k["rhs"]

