r"""Pull-in stroke of a translating armature on its FEA tables (the plunger family; docs/plunger.md).

A voltage step on the coil from the armature at rest at ``x_start``.  State: position x [m] (the working gap),
velocity v [m/s] and the coil's flux linkage lambda [Wb]:

.. math::
    \dot\lambda = \frac{u - R\,i(x, \lambda)}{1 + R/R_e},\qquad m\dot v = F(x, i) + F_{stop}(x, v) - k\,(x - x_0)

with :math:`i(x, \lambda)` the inverse of the FEA's :math:`\lambda(x, i)` (bicubic splines on the tables), the
magnet force :math:`F(x, i)` negative (closing the gap) and the stoppers at ``x_min`` and ``x_max`` as the
Modelica library models them (a penalty contact: :math:`c\,\delta - d\,v` while penetrating by
:math:`\delta`, never pulling).  An eddy-current branch :math:`R_e` parallel to the magnetising branch
(identified from the plunger's transient FEA, ``fem.axisym_transient``; 0: none) carries :math:`\dot\lambda/R_e`,
so the coil's terminal current is :math:`i + \dot\lambda/R_e`.  Integrated with scipy's LSODA (the contact
stiffness makes it stiff).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp
from scipy.interpolate import RectBivariateSpline

from .config import PULLIN_LOAD_KG, PULLIN_VOLTAGE_V

__all__ = ["PullInSettings", "TableActuator", "pull_in", "figures_of_merit"]


@dataclass(frozen=True)
class PullInSettings:
    """The pull-in experiment (defaults: the Modelica library's ``ComparisonPullInStroke``)."""

    voltage_V: float = PULLIN_VOLTAGE_V
    resistance_ohm: float = 10.0
    #: the moving mass: armature plus load (the default is the load alone)
    mass_kg: float = PULLIN_LOAD_KG
    x_start_m: float = 5e-3
    x_min_m: float = 0.25e-3
    x_max_m: float = 5e-3
    stop_stiffness_N_per_m: float = 1e11
    stop_damping_N_s_per_m: float = 400.0
    spring_N_per_m: float = 0.0
    #: the eddy-current branch parallel to the magnetising one, coil-referred [ohm] (0: none)
    eddy_R_ohm: float = 0.0
    t_end_s: float = 0.05
    max_step_s: float = 2e-5

    def __post_init__(self):
        for name in ("voltage_V", "resistance_ohm", "mass_kg", "t_end_s", "max_step_s", "stop_stiffness_N_per_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"pull-in {name} = {v!r}: must be a positive number")
        if not (math.isfinite(self.eddy_R_ohm) and self.eddy_R_ohm >= 0):
            raise ValueError(f"pull-in eddy_R_ohm = {self.eddy_R_ohm!r}: must be 0 (none) or positive")
        if not self.x_min_m < self.x_max_m or not self.x_min_m <= self.x_start_m <= self.x_max_m:
            raise ValueError("pull-in: need x_min_m < x_max_m and x_start_m between them")


class TableActuator:
    """lambda(x, i) and F(x, i) of an actuator's tables as bicubic splines, and i(x, lambda) by Newton on them."""

    def __init__(self, gap_m, current_A, flux_linkage_Wb, force_N):
        self.gap, self.cur = np.asarray(gap_m, float), np.asarray(current_A, float)
        self.lam = RectBivariateSpline(self.gap, self.cur, np.asarray(flux_linkage_Wb, float), kx=3, ky=3)
        self.F = RectBivariateSpline(self.gap, self.cur, np.asarray(force_N, float), kx=3, ky=3)
        self._i = 0.0

    def current(self, x: float, lam: float) -> float:
        """i(x, lambda) [A]: safeguarded Newton on the lambda spline, from the last answer."""
        if lam <= 0.0:
            return 0.0
        x = min(max(x, self.gap[0]), self.gap[-1])
        lo, hi, i = 0.0, float(self.cur[-1]), min(max(self._i, 0.0), float(self.cur[-1]))
        for _ in range(50):
            f = float(self.lam(x, i)[0, 0]) - lam
            if abs(f) <= 1e-12 * max(lam, 1e-9):
                break
            if f > 0:
                hi = i
            else:
                lo = i
            d = float(self.lam(x, i, dy=1)[0, 0])
            step = i - f / d if d > 0 else 0.5 * (lo + hi)
            i = step if lo < step < hi else 0.5 * (lo + hi)
        self._i = i
        return i

    def force(self, x: float, i: float) -> float:
        """Magnet force [N] (negative: closing the gap)."""
        x = min(max(x, self.gap[0]), self.gap[-1])
        return float(self.F(x, i)[0, 0])


def _stop(s: PullInSettings, x: float, v: float) -> float:
    if x < s.x_min_m:
        return max(s.stop_stiffness_N_per_m * (s.x_min_m - x) - s.stop_damping_N_s_per_m * v, 0.0)
    if x > s.x_max_m:
        return min(-s.stop_stiffness_N_per_m * (x - s.x_max_m) - s.stop_damping_N_s_per_m * v, 0.0)
    return 0.0


def pull_in(act: TableActuator, s: PullInSettings = PullInSettings()) -> dict:
    """Integrate the pull-in stroke; returns the traces and its figures of merit.

    Traces ``t_s``, ``x_m``, ``v_m_per_s``, ``i_A`` (the terminal current), ``i_magnetising_A``, ``lambda_Wb``,
    ``force_N``; ``energy_J`` (drawn from the
    supply), ``final_current_A`` and the figures of :func:`figures_of_merit`.
    """
    def emf(i):
        e = s.voltage_V - s.resistance_ohm * i
        return e / (1.0 + s.resistance_ohm / s.eddy_R_ohm) if s.eddy_R_ohm else e

    def rhs(t, y):
        x, v, lam = y
        i = act.current(x, lam)
        a = (act.force(x, i) + _stop(s, x, v) - s.spring_N_per_m * (x - s.x_start_m)) / s.mass_kg
        return [v, a, emf(i)]

    sol = solve_ivp(rhs, (0.0, s.t_end_s), [s.x_start_m, 0.0, 0.0], method="LSODA", max_step=s.max_step_s,
                    rtol=1e-8, atol=[1e-10, 1e-7, 1e-10], dense_output=False)
    t, (x, v, lam) = sol.t, sol.y
    i_m = np.array([act.current(xx, ll) for xx, ll in zip(x, lam, strict=True)])
    F = np.array([act.force(xx, ii) for xx, ii in zip(x, i_m, strict=True)])
    i = i_m + (np.array([emf(ii) for ii in i_m]) / s.eddy_R_ohm if s.eddy_R_ohm else 0.0)  # the terminal current
    return {"t_s": t, "x_m": x, "v_m_per_s": v, "i_A": i, "i_magnetising_A": i_m, "lambda_Wb": lam, "force_N": F,
            "energy_J": float(np.trapezoid(s.voltage_V * i, t)), "final_current_A": float(i[-1]),
            "solver_message": sol.message, **figures_of_merit(t, x, i, s.x_min_m)}


def figures_of_merit(t, x, i, x_min_m: float, after_contact_s: float = 1e-3) -> dict:
    """Return the pull-in's figures of a trace (ours or a reference's; one definition for both).

    ``first_contact_s`` and ``current_at_contact_A`` (the first time x reaches ``x_min_m``; None if never),
    ``peak_current_A`` / ``peak_current_s`` (the largest current before it), ``current_dip_A`` /
    ``current_dip_s`` (the smallest current from the peak to ``after_contact_s`` after the first contact: the
    pull-in dip, where the back-EMF of the closing gap and the bounces pull the current down) and ``bounces``
    (how often x leaves ``x_min_m`` again).
    """
    t, x, i = (np.asarray(a, float) for a in (t, x, i))
    on = x <= x_min_m * (1 + 1e-9)
    touch = np.nonzero(on)[0]
    out = {"first_contact_s": None, "current_at_contact_A": None, "peak_current_A": None, "peak_current_s": None,
           "current_dip_A": None, "current_dip_s": None, "bounces": 0}
    if not touch.size:
        return out
    k = int(touch[0])
    kp = int(np.argmax(i[:k + 1]))
    window = np.nonzero((t >= t[kp]) & (t <= t[k] + after_contact_s))[0]
    kd = int(window[np.argmin(i[window])])
    out.update(first_contact_s=float(t[k]), current_at_contact_A=float(i[k]), peak_current_A=float(i[kp]),
               peak_current_s=float(t[kp]), current_dip_A=float(i[kd]), current_dip_s=float(t[kd]),
               bounces=int(np.count_nonzero(on[:-1] & ~on[1:])))
    return out
