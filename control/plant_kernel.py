r"""The plant's event-splitting RK4 step compiled with numba, for plants of FEA tables or the saturable LPM.

Profiling 200 identified-model cycles put the plant's step at about half of the cycle time, spread over
many small Python calls (four right-hand sides per step, each two bilinear lookups per magnet, the
blowdown and the energy accumulators).  This module is the same arithmetic, operation for operation, as
:meth:`control.plant.Plant.step` with :class:`lpm.magnets.TableMagnet` or :class:`~lpm.magnets.SaturableMagnet`
magnets and :func:`lpm.gas.outflow` / :func:`lpm.gas.cylinder_volume`, compiled once (``cache=True`` keeps
the machine code beside the module for the next process).  ``tests/test_control.py`` checks that both paths
give the same simulation.

Without numba (or with ``CLAPPER_PLANT=python``) the pure-Python :class:`~control.plant.Plant` runs.
"""

from __future__ import annotations

import importlib.util
import os

import numpy as np

from lpm.magnets import SaturableMagnet, TableMagnet

from .plant_jit import compiled_step

__all__ = ["available", "PlantKernel"]

#: Whether numba can be imported (found without importing it: it costs ~0.6 s, and only the plant needs it).
HAVE_NUMBA = importlib.util.find_spec("numba") is not None


def available(plant_magnets) -> bool:
    """Whether the compiled step can run these plant magnets (tables or saturable LPMs; numba there, not disabled)."""
    if not HAVE_NUMBA or os.environ.get("CLAPPER_PLANT", "auto") == "python":
        return False
    return all(type(m) in (TableMagnet, SaturableMagnet) for m in plant_magnets)


def _magnet_arrays(mag):
    if type(mag) is SaturableMagnet:  # kind 1: the closed forms (no tables: 1 x 1 placeholders)
        mp = np.array([mag.psi, mag.beta, mag.off, mag.alpha, 0, 0, 0, 0, 0, mag.lever, 1], float)
        return mp, np.zeros((1, 1)), np.zeros((1, 1))
    t = mag.tables
    mp = np.array([mag.g0, mag.lg0, mag.dlg, mag.off, mag.n_gap, mag.dl, mag.n_lam, mag.di, mag.n_cur, mag.lever, 0],
                  float)
    return mp, np.ascontiguousarray(t.current, float), np.ascontiguousarray(t.force, float)


class PlantKernel:
    """The compiled step of one :class:`~control.plant.Plant` (its parameters packed once, mechanics updatable)."""

    def __init__(self, plant):
        self._step = compiled_step()
        self.plant = plant
        g = plant.gas
        self.gp = np.array([g.A_v_m2, g.C_gf, g.p_atm_Pa, g.R_g, g.T_K, g.d_os_m, g.d_is_m, g.k_t, g.C_d,
                            g.exhaust_valves, g.rpm, g.volume_m3, g.bore_m, g.piston_stroke_m, g.rod_m,
                            g.theta0_rad], float)
        self.mo, self.co, self.Fo = _magnet_arrays(plant.o.mag)
        self.mc, self.cc, self.Fc = _magnet_arrays(plant.c.mag)
        self.R = np.array([plant.o.mag.R, plant.c.mag.R, plant.o.R_e, plant.c.R_e], float)
        self.set_mechanics(plant.mech)

    def set_mechanics(self, mech) -> None:
        """Pack the plant's mechanics (per-cycle variability changes them)."""
        self.mech = np.array([mech.m_kg, mech.b_N_s_per_m, mech.k_N_per_m, mech.F_v_N], float)

    def step(self, s, t_gas, h, u_o, u_c, restitution, rest_v):
        """One plant step: (state list, t_gas, impact or None, last contact or 0)."""
        # floats throughout: one compiled signature (an int 0 V would compile another)
        out, tg, impact, contact = self._step(np.array(s, float), float(t_gas), float(h), float(u_o), float(u_c),
                                              float(restitution), float(rest_v), self.mech, self.gp, self.mo,
                                              self.co, self.Fo, self.mc, self.cc, self.Fc, self.R)
        return out.tolist(), tg, (None if impact < 0 else impact), contact
