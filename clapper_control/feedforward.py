"""Energy-based feedforward of the landing coil and the releasing coil's braking (thesis (5.55)-(5.67)).

The kinetic energy predicted at the landing point (spring, preload, friction, the observer's gas
work, and the landing coil's coenergy work at constant current) is set to the target engagement
energy ½ m v_e(i)².  Magnets only attract: when even the minimum landing current predicts *too
much* energy, the releasing coil must take the excess out (an addition to the thesis, see
``clapper_control.cycle``), at the current :func:`current_for_force` gives.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from lpm.gas import f1 as gas_shape
from lpm.magnets import MagnetModel
from lpm.mechanics import MechParams
from lpm.numerics import bisect
from lpm.published import HALF_STROKE_M, LANDING_GAP_M

__all__ = ["energy_excess", "feedforward_current", "current_for_force", "capture_current"]


def _path_work(mech: MechParams, sign, y, yd, gamma, f1):
    """Work [J] of spring, preload, friction and gas from ``y`` to the landing point (independent of the current)."""
    y_lc = HALF_STROKE_M - LANDING_GAP_M
    F_pre = sign * mech.F_v_N
    W = -0.5 * mech.k_N_per_m * (y_lc * y_lc - y * y) + F_pre * (y_lc - y)
    W -= mech.b_N_s_per_m * max(abs(yd), 1.0) * (y_lc - y)
    if gamma > 0.0:
        # gas work: gamma * int f1(x_L) dy, x_L = y + S/2 (opener only), trapezoid on 9 points
        ys = np.linspace(y, y_lc, 9)
        L = ys + HALF_STROKE_M
        W -= gamma * float(np.trapezoid(np.clip(gas_shape(f1, L), 0.0, None), ys))
    return W


def _excess(ctrl, mech, y, yd, W_path, i, v_target):
    ke_target = 0.5 * mech.m_kg * v_target(i) ** 2
    W = W_path + getattr(ctrl, "lever", 1.0) * (ctrl.coenergy(LANDING_GAP_M, i) - ctrl.coenergy(HALF_STROKE_M - y, i))
    return 0.5 * mech.m_kg * yd * yd + W - ke_target


def energy_excess(ctrl: MagnetModel, mech: MechParams, sign: int, y: float, yd: float, gamma: float, f1: tuple,
                  i: float, v_target: float | Callable[[float], float]):
    """Predicted kinetic energy at the landing point minus ½ m v_target(i)² [J], constant landing current i.

    ``ctrl``: the landing coil's model (``coenergy(gap, i)``); ``y``, ``yd``: the landing coordinate [m]
    and its rate [m/s]; ``gamma`` [N] with the gas shape ``f1`` (c1, c2, c3); ``v_target(i)`` [m/s].
    """
    return _excess(ctrl, mech, y, yd, _path_work(mech, sign, y, yd, gamma, f1), i, v_target)


def feedforward_current(ctrl: MagnetModel, mech: MechParams, sign: int, y: float, yd: float, gamma: float, f1: tuple,
                        i_min: float, i_max: float, v_target: float | Callable[[float], float]):
    """Energy-based feedforward (5.55)–(5.67): (landing-coil current [A], predicted excess at ``i_min`` [J]).

    The current solves the energy balance to the landing point (bisection on the
    coenergy; ``v_target`` a number or a non-increasing function of the current,
    so the balance stays monotone); if even ``i_min`` predicts too much energy it returns ``i_min``
    and the positive excess, which the releasing coil must take out.  The current-independent work is
    computed once for the whole bisection.
    """
    ke = v_target if callable(v_target) else (lambda i, v=v_target: v)
    W_path = _path_work(mech, sign, y, yd, gamma, f1)
    ex = _excess(ctrl, mech, y, yd, W_path, i_min, ke)
    if ex >= 0.0:
        return i_min, ex
    if _excess(ctrl, mech, y, yd, W_path, i_max, ke) < 0.0:
        return i_max, ex
    _, hi = bisect(lambda i: _excess(ctrl, mech, y, yd, W_path, i, ke), 0.0, i_min, i_max, 30)
    return hi, ex


def current_for_force(model: MagnetModel, gap: float, F: float, i_max: float):
    """Find the current [A] at which ``model`` pulls with ``F`` [N] at ``gap`` [m] (bisection; i_max if unreachable)."""
    if model.force(gap, i_max) <= F:
        return i_max
    return bisect(lambda i: model.force(gap, i), F, 0.0, i_max, 30)[1]


def capture_current(model: MagnetModel, mech: MechParams, sign: int, gamma: float, f1: tuple,
                    v_target: Callable[[float], float], i_min: float, i_max: float, iters: int = 3):
    r"""Return the least landing current [A] with which the landing law can take over at the landing gap.

    The landing profile starts at the engagement gap :math:`g_{lc}` with a deceleration close to the one
    that stops the engagement speed at the seat, :math:`v_e^2 / (2 g_{lc})`, so its pull there is

    .. math:: F_{need} = k\,y_{lc} - F_{pre} + F_{gas}(y_{lc}) - m\,\frac{v_e(i)^2}{2 g_{lc}}.

    An armature that arrives with less pull decelerates faster than the profile; at that gap the bridge
    cannot raise the pull in time (the flux is small and the force goes with its square), so it nearly
    stalls short of the seat and is then pulled in by a wound-up integral -- a hard landing.  The
    current whose pull is :math:`F_{need}` at :math:`g_{lc}` (``model.force``) is therefore the floor of the
    feedforward; a few fixed-point steps settle :math:`v_e(i)`, the engagement speed for that current.
    Returns at least ``i_min`` (the thesis' engagement current), at most ``i_max``.
    """
    y_lc = HALF_STROKE_M - LANDING_GAP_M
    F_push = mech.k_N_per_m * y_lc - sign * mech.F_v_N
    if gamma > 0.0:
        F_push += gamma * max(float(gas_shape(f1, y_lc + HALF_STROKE_M)), 0.0)
    i = i_min
    for _ in range(iters):
        F_need = F_push - mech.m_kg * v_target(i) ** 2 / (2.0 * LANDING_GAP_M)
        i = max(i_min, current_for_force(model, LANDING_GAP_M, F_need, i_max) if F_need > 0.0 else 0.0)
    return i
