"""The controller's spring stiffness estimated in closed loop (beyond the thesis; used by ``clapper_control.cycle``).

A spring 10 % off the model defeats every landing law: the feedforward, the observer and the landing
profile all plan with the model's k.  Two estimates, each from what the controller measures:

* :func:`landing_stiffness` (the default, ``SimConfig.stiffness_estimate = "landing"``): the opener's
  landing observer estimates a force bias, and a spring off its stiffness shows there as Δk·S/2 at the
  seat, where the models are at their best (the flux-based position and the force table are exact at the
  seat's residual gap).  The bias line over the landing, taken at the seat, is read as a stiffness error.
  A force-model error of another FEA run (``--controller-model``) hardly moves it (+0.2 % measured).
  A landing that turned back before the seat is not a spring's bias; for it the closing flight that
  follows is fitted instead (:func:`flight_stiffness`): at a constant 1.0 bar with a 10 % softer spring
  every opening failed, and would have kept failing.
* :func:`flight_stiffness` (``"flight"``): least squares of the closing flight (no gas there), which
  recovers a pure stiffness error to 0.1 %, but also absorbs a controller model's force and sensing
  errors over the whole stroke (+8.9 % with the controller model from mesh 1.6).

:func:`moved_stiffness` blends each estimate into the controller's k.
"""

from __future__ import annotations

import numpy as np

from lpm.mechanics import MechParams
from lpm.published import HALF_STROKE_M

__all__ = ["flight_stiffness", "landing_stiffness", "moved_stiffness"]


def flight_stiffness(flight: list[tuple[float, float, float]], mech: MechParams, F_pre: float,
                     max_rms_m: float = 80e-6) -> float | None:
    """Spring stiffness [N/m] fitted to one closing flight, or None if it is too short or fits badly.

    ``flight``: (t [s], measured y [m], net magnet force [N]) from release to engagement, 0.3 mm off either
    seat.  Least squares of the twice-integrated equation of motion (no differentiated data):
    m y'' = -k y + F_pre + F_m - b y' + c gives
    y(t) = y0 + v0 t + (II(F_pre + F_m) - k II(y) - b I(y - y0) + c t^2/2) / m, linear in (y0, v0, k, c)
    (c takes a constant force error, e.g. of the preload).  A fit whose residual exceeds ``max_rms_m`` is not
    used: mid-stroke the flux-based position is coarse (steps of up to 1 mm were seen where the sensing
    coil's current is low), and one such flight read a 10 % softer spring as 27 % stiffer (residual 140 um;
    flights that read it to a few per cent left 45-70 um, measured).
    """
    if len(flight) < 40:
        return None
    t, y, Fm = (np.array(c) for c in zip(*flight, strict=True))
    if np.ptp(y) < 3e-3:
        return None
    t = t - t[0]

    def cum(f: np.ndarray):
        return np.concatenate([[0.0], np.cumsum(0.5 * (f[1:] + f[:-1]) * np.diff(t))])

    lhs = y - cum(cum(F_pre + Fm)) / mech.m_kg + mech.b_N_s_per_m * cum(y - y[0]) / mech.m_kg
    A = np.column_stack([np.ones_like(t), t, -cum(cum(y)) / mech.m_kg, 0.5 * t * t / mech.m_kg])
    sol, *_ = np.linalg.lstsq(A, lhs, rcond=None)
    if np.sqrt(np.mean((A @ sol - lhs) ** 2)) > max_rms_m:
        return None  # the measured flight is not one the model describes (position steps mid-stroke): no fit
    return float(sol[2])


def landing_stiffness(bias_samples: list[tuple[float, float]], k_N_per_m: float) -> float | None:
    """Spring stiffness [N/m] the landing's force bias implies, or None if the landing gave too little.

    ``bias_samples``: (estimated y [m], the observer's force bias [N]) over the landing, from 0.2 ms after
    engagement to the seat; ``k_N_per_m``: the stiffness the observer assumed.  The line fitted to the bias
    over y, at the seat y = S/2, is Δk·S/2: k + bias(S/2)/(S/2).
    """
    if len(bias_samples) < 20:
        return None
    y, b = (np.array(c) for c in zip(*bias_samples, strict=True))
    if np.ptp(y) < 0.2e-3:
        return None
    bias_seat = float(np.polyfit(y - HALF_STROKE_M, b, 1)[1])
    return k_N_per_m + bias_seat / HALF_STROKE_M


def moved_stiffness(k: float, k_fit: float, k_nominal: float, n_fits: int, forgetting: float) -> float:
    """Return the controller's new k: the mean of the first ``n_fits`` fits, then exponential forgetting.

    The fit is clipped to ±30 % of the nominal k first (a spring that drifts is followed).
    """
    a = max(forgetting, 1.0 / n_fits)
    return (1 - a) * k + a * min(max(k_fit, 0.7 * k_nominal), 1.3 * k_nominal)
