r"""Flatness-based landing control on the saturable LPM (docs/theory.md §10), derived anew (energy-consistent).

The landing magnet's own coordinate ``y`` is the valve travel toward its
poles, ``y = S/2`` seated (the opener: y = x; the closer: y = -x).  The
mechanics (docs/theory.md §6) read :math:`m\ddot y = -b\dot y - k y + F_{pre} + F_m(y, i) - F_d`
with :math:`F_{pre} = +F_v` (opener) or :math:`-F_v` (closer) and the
disturbance :math:`F_d` (the gas force on the opener).  The flat output is y.

Flat maps.  :math:`F_{req} = m\ddot y + b\dot y + k y - F_{pre} + F_d`; with
:math:`\Phi(u) = 1 - (1 + u)e^{-u} = F_{req} g^2/(\psi g')` the current is
:math:`i = u/g`, :math:`u = -1 - W_{-1}(-(1 - \Phi)/e)` — the lower branch, because
u > 0 means :math:`-(1 + u) < -1`.  Then :math:`\lambda = \psi(1 - e^{-u})`.

Control law (exact linearisation of the flux-driven model).  At fixed
:math:`\lambda`, u is fixed, so :math:`F_\lambda = \partial F/\partial\lambda|_y = g' u/g^2`
and :math:`F_y = \partial F/\partial y|_\lambda = \psi\Phi(u)\,\partial_y(g'/g^2)`; with
:math:`\dot\lambda = v - Ri`,

.. math:: v = R i + \frac{m\,\dddot y_{cmd} + b\ddot y + k\dot y + \dot F_d - F_y\dot y}{F_\lambda},
   \qquad \dddot y_{cmd} = \dddot y_d - k_2\ddot e - k_1\dot e - k_0 e,

with the error poles of docs/theory.md §10 (-10000, -10000, -1500 rad/s).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from scipy.interpolate import BSpline
from scipy.optimize import minimize

from lpm.magnets import MagnetModel
from lpm.mechanics import MechParams
from lpm.published import FLATNESS_POLES_RAD_S, HALF_STROKE_M, SUPPLY_V

__all__ = ["flat_current", "flat_states", "control_voltage", "force_derivatives", "gains", "quintic",
           "optimise_reference", "Reference"]


def gains(poles: tuple = FLATNESS_POLES_RAD_S):
    """Coefficients (k2, k1, k0) of the error polynomial with the given poles [rad/s]."""
    p = [-q for q in poles]
    return (p[0] + p[1] + p[2], p[0] * p[1] + p[0] * p[2] + p[1] * p[2], p[0] * p[1] * p[2])


def flat_current(mag: MagnetModel, y: float, F_req: float):
    """Return the current [A] that makes the force F_req at position y (the magnet's flat map); NaN if unreachable.

    The saturable form inverts in closed form by Lambert W_-1, the two-reluctance form explicitly.
    """
    return mag.current_for_force(HALF_STROKE_M - y, F_req)


def force_derivatives(mag: MagnetModel, y: float, lam: float):
    """F [N], dF/dy at fixed lambda [N/m], dF/dlambda at fixed y [N/Wb], and i [A] of the magnet's LPM."""
    return mag.force_flux_derivatives(y, lam)


def control_voltage(mag: MagnetModel, mech: MechParams, F_pre: float, y: float, yd: float, lam: float,
                    ref: Callable[[float], tuple], F_d: float = 0.0, F_d_dot: float = 0.0,
                    K: tuple[float, float, float] | None = None):
    """Flatness-based voltage for the state (y, y', lambda) tracking ``ref`` = (y, y', y'', y''')_d."""
    K = K or gains()
    F, F_y, F_lam, i = force_derivatives(mag, y, lam)
    ydd = (F - mech.b_N_s_per_m * yd - mech.k_N_per_m * y + F_pre - F_d) / mech.m_kg
    e0, e1, e2 = y - ref[0], yd - ref[1], ydd - ref[2]
    yddd = ref[3] - K[0] * e2 - K[1] * e1 - K[2] * e0
    num = mech.m_kg * yddd + mech.b_N_s_per_m * ydd + mech.k_N_per_m * yd + F_d_dot - F_y * yd
    if F_lam < 1e-12:  # no flux, no authority: the bridge's full voltage in the needed direction
        return math.copysign(math.inf, num), i
    return mag.R * i + num / F_lam, i


def flat_states(mag: MagnetModel, mech: MechParams, F_pre: float, ref: Callable[[float], tuple], F_d: float = 0.0,
                F_d_dot: float = 0.0):
    """(i, lambda, v) of the reference point ``ref`` = (y, y', y'', y''') through the flat maps."""
    y, yd, ydd, yddd = ref
    F_req = mech.m_kg * ydd + mech.b_N_s_per_m * yd + mech.k_N_per_m * y - F_pre + F_d
    if F_req <= 0:  # the magnet can only attract
        return 0.0, 0.0, float("nan")
    i = flat_current(mag, y, F_req)
    lam = mag.flux(HALF_STROKE_M - y, i)
    v, _ = control_voltage(mag, mech, F_pre, y, yd, lam, ref, F_d, F_d_dot)
    return i, lam, v


class Reference:
    """A flat-output trajectory y(t) on [0, tf] with its first three derivatives."""

    def __init__(self, spline: BSpline, tf: float):
        self.s = spline
        self.d = [spline.derivative(k) for k in (1, 2, 3)]
        self.tf = tf

    def __call__(self, t):
        """(y, dy/dt, d2y/dt2, d3y/dt3) at time ``t`` [s], clamped to [0, tf]."""
        t = min(max(t, 0.0), self.tf)
        return (float(self.s(t)), float(self.d[0](t)), float(self.d[1](t)), float(self.d[2](t)))


def quintic(y0: float, v0: float, a0: float, y1: float, v1: float, a1: float, tf: float) -> Reference:
    """Build the quintic with the given end states (as a degree-5 Bezier spline)."""
    T = tf
    c = [y0, y0 + v0 * T / 5, y0 + 2 * v0 * T / 5 + a0 * T * T / 20,
         y1 - 2 * v1 * T / 5 + a1 * T * T / 20, y1 - v1 * T / 5, y1]
    knots = np.r_[[0.0] * 6, [T] * 6]
    return Reference(BSpline(knots, np.array(c), 5), T)


def optimise_reference(mag: MagnetModel, mech: MechParams, F_pre: float, y0: float, v0: float, i0: float, tf: float,
                       v_final: float = 0.05, v_supply: float = SUPPLY_V, n_coef: int = 11, n_eval: int = 160,
                       F_d: float = 0.0, y_end: float = HALF_STROKE_M):
    """SLSQP B-spline landing trajectory under the Table 5.1 constraints (docs/theory.md §10).

    Equalities: y(0), y'(0), y''(0) from the dynamics with i(0) = i0; y(tf) = ``y_end`` (S/2, or a little
    beyond the seat so that the armature crosses it still moving),
    y'(tf) = ``v_final``, y''(tf) = 0.  Inequalities on ``n_eval`` points:
    y' >= 0 (velocity sign), attractive force only (F_req >= 0, i.e. the
    acceleration bound), |v| <= ``v_supply`` through the flat map.  Objective:
    the coil's voltage effort int v^2 dt (smoothest feasible landing).
    """
    k = 5
    inner = np.linspace(0, tf, n_coef - k + 1)[1:-1]
    knots = np.r_[[0.0] * (k + 1), inner, [tf] * (k + 1)]
    a0 = (mag.force(HALF_STROKE_M - y0, i0) - mech.b_N_s_per_m * v0 - mech.k_N_per_m * y0 + F_pre - F_d) / mech.m_kg
    q = quintic(y0, v0, a0, y_end, v_final, 0.0, tf)
    ts = np.linspace(0, tf, n_coef * 4)
    A = BSpline.design_matrix(ts, knots, k).toarray()
    c0, *_ = np.linalg.lstsq(A, np.array([q(t)[0] for t in ts]), rcond=None)
    te = np.linspace(0, tf, n_eval)
    scale = 1e-3

    def spl(c: np.ndarray):
        return BSpline(knots, np.asarray(c) * scale, k)

    def evals(c: np.ndarray):
        s = spl(c)
        d = [s.derivative(j)(te) for j in (1, 2, 3)]
        return s(te), d[0], d[1], d[2]

    def voltages(c: np.ndarray):
        y, yd, ydd, yddd = evals(c)
        out = np.empty(te.size)
        for j in range(te.size):
            _, _, v = flat_states(mag, mech, F_pre, (y[j], yd[j], ydd[j], yddd[j]), F_d)
            out[j] = v if np.isfinite(v) else 1e6
        return out

    def freq(c: np.ndarray):
        y, yd, ydd, _ = evals(c)
        return mech.m_kg * ydd + mech.b_N_s_per_m * yd + mech.k_N_per_m * y - F_pre + F_d

    def ends(c: np.ndarray):
        s = spl(c)
        return np.array([s(0) - y0, s.derivative(1)(0) - v0, (s.derivative(2)(0) - a0) * 1e-3, s(tf) - y_end,
                         s.derivative(1)(tf) - v_final, s.derivative(2)(tf) * 1e-3]) / np.array(
            [1e-3, 1, 1, 1e-3, 1, 1])

    cons = [{"type": "eq", "fun": ends},
            # velocity sign, with a 1 mm/s margin so that it also holds between the evaluation points
            {"type": "ineq", "fun": lambda c: evals(c)[1] - 1e-3},
            {"type": "ineq", "fun": lambda c: freq(c) / 100.0},
            {"type": "ineq", "fun": lambda c: (v_supply - np.abs(voltages(c))) / v_supply}]
    obj = lambda c: float(np.mean(voltages(c) ** 2)) / v_supply ** 2  # noqa: E731
    res = minimize(obj, c0 / scale, method="SLSQP", constraints=cons, options={"maxiter": 200, "ftol": 1e-9})
    ref = Reference(spl(res.x), tf)
    return ref, {"success": bool(res.success), "message": str(res.message), "nit": int(res.nit), "a0": a0,
                 "max_abs_voltage_V": float(np.max(np.abs(voltages(res.x)))),
                 "min_velocity_m_per_s": float(np.min(evals(res.x)[1])),
                 "min_force_N": float(np.min(freq(res.x))), "end_residuals": ends(res.x).tolist()}
