r"""Grey-box identification of the valve-armature mechanics from free-release records.

Model (docs/theory.md §6 (4.20), no magnet or gas force): :math:`m\ddot x = -b\dot x - kx + F_v`.
An unforced response only fixes :math:`k/m`, :math:`b/m` and :math:`F_v/m`;
one absolute value — the spring stiffness from a static force measurement
(thesis Fig. B.3; default Table B.2's k) — must be given, and the others
follow from it.

Each record is fitted with the closed-form solution of the linear ODE and
its own initial position and velocity; samples after the armature first
reaches a stroke stop are not used (the stop is not part of the model).
Fit quality is the normalised-RMS "fit percent"
:math:`100\,(1 - \lVert y - \hat y\rVert / \lVert y - \bar y\rVert)` on a
held-out record (the last one; with a single record, its second half), predicted by the identified
dynamics from an initial state estimated on its first samples only (:data:`HELD_OUT_IC_FRACTION`):
the score is computed on samples the fit did not see.

Identifiability is checked before anything is reported: every record must move (peak to peak at least
:data:`MIN_MOTION_M`) for at least :data:`MIN_FREE_TIME_S`, and the identified ratios must have finite
standard errors below :data:`MAX_REL_STDERR` of their value; otherwise :class:`IdentificationError`
says which condition failed.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from lpm.mechanics import TABLE_B2, free_response
from lpm.published import HALF_STROKE_M

from .lsq import least_squares_fit

__all__ = ["identify_mechanics", "fit_percent", "IdentificationError"]


class IdentificationError(ValueError):
    """Records from which the mechanics cannot be identified (one line)."""


#: A record must move at least this much peak to peak [m] (5 % of the half stroke) ...
MIN_MOTION_M = 0.2e-3
#: ... for at least this long [s] (a quarter of Table B.2's natural period is 1.6 ms).
MIN_FREE_TIME_S = 1.0e-3
#: The identified ratios k/m, b/m, F_v/m must be determined to this relative standard error.
MAX_REL_STDERR = 0.25
#: The held-out record's initial state is estimated on this fraction of its samples (at least 10).
HELD_OUT_IC_FRACTION = 0.1


def fit_percent(y: np.ndarray, yhat: np.ndarray) -> float:
    """Normalised-RMS fit [%]: 100 (1 - |y - yhat| / |y - mean(y)|)."""
    y, yhat = np.asarray(y, float), np.asarray(yhat, float)
    return float(100.0 * (1.0 - np.linalg.norm(y - yhat) / np.linalg.norm(y - y.mean())))


def _free_part(t, x, v, tol=2e-6):
    """Select the samples from release until the armature first reaches a stop again."""
    at_stop = np.abs(x) >= HALF_STROKE_M - tol
    free = np.nonzero(~at_stop)[0]
    if free.size == 0:
        return slice(0, 0)
    k0 = max(free[0] - 1, 0)
    later = np.nonzero(at_stop[free[0]:])[0]
    k1 = free[0] + later[0] if later.size else x.size
    return slice(k0, k1)


def _residuals(theta, recs, scale_v):
    k_m, b_m, fv_m = theta[:3]
    out = []
    for n, (t, x, v) in enumerate(recs):
        x0, v0 = theta[3 + 2 * n], theta[4 + 2 * n]
        xs, vs = free_response(k_m, b_m, fv_m, x0, v0, t - t[0])
        out.append(xs - x)
        if v is not None:
            out.append((vs - v) * scale_v)
    return np.concatenate(out)


def _fit(recs, theta0, fixed_dyn=None):
    scale_v = 1.0 / np.sqrt(theta0[0])  # velocity residuals in metres: v / omega_n
    if fixed_dyn is None:
        return least_squares_fit(lambda th: _residuals(th, recs, scale_v), theta0, n_stderr=3, x_scale="jac",
                                 method="trf", xtol=1e-14, ftol=1e-14, gtol=1e-14, max_nfev=20000)

    def r(ic: np.ndarray):
        return _residuals(np.concatenate([fixed_dyn, ic]), recs, scale_v)

    return least_squares_fit(r, theta0[3:], x_scale="jac", method="trf", xtol=1e-14, ftol=1e-14, max_nfev=5000)


def _ic_guess(t, x, v):
    if v is not None:
        return [x[0], v[0]]
    dt = t[1] - t[0]
    return [x[0], (x[1] - x[0]) / dt]


def identify_mechanics(records: Sequence[tuple], k_N_per_m: float = TABLE_B2.k_N_per_m) -> dict:
    """Identify m, b, F_v (k given) from free-release records [(t_s, x_m, v_m_per_s or None), ...]."""
    if k_N_per_m <= 0 or not np.isfinite(k_N_per_m):
        raise ValueError("k_N_per_m must be positive")
    used = []
    for t, x, v in records:
        sl = _free_part(t, x, v)
        t, x = t[sl], x[sl]
        v = None if v is None else v[sl]
        if t.size < 20:
            raise IdentificationError(f"a record has only {t.size} free-motion samples before a stop (need 20)")
        if np.ptp(x) < MIN_MOTION_M or t[-1] - t[0] < MIN_FREE_TIME_S:
            raise IdentificationError(
                f"a record moves {np.ptp(x) * 1e3:.3f} mm over {(t[-1] - t[0]) * 1e3:.2f} ms of free motion: too "
                f"little to identify the dynamics (need {MIN_MOTION_M * 1e3:g} mm over {MIN_FREE_TIME_S * 1e3:g} ms)")
        used.append((t, x, v))
    if len(used) >= 2:
        fit_recs, held = used[:-1], [used[-1]]
        held_note = "last record"
    else:
        t, x, v = used[0]
        h = t.size // 2
        fit_recs = [(t[:h], x[:h], None if v is None else v[:h])]
        held = [(t[h:], x[h:], None if v is None else v[h:])]
        held_note = "second half of the only record"
    # start: Table B.2 ratios (a free-release record of this valve sits near them)
    p0 = TABLE_B2
    theta0 = [k_N_per_m / p0.m_kg, p0.b_N_s_per_m / p0.m_kg, p0.F_v_N / p0.m_kg]
    for t, x, v in fit_recs:
        theta0 += _ic_guess(t, x, v)
    sol = _fit(fit_recs, np.array(theta0, float))
    if not sol.success:
        raise IdentificationError(f"mechanical identification did not converge: {sol.message}")
    k_m, b_m, fv_m = sol.theta[:3]
    m = k_N_per_m / k_m
    se = sol.stderr
    rel = np.abs(se / sol.theta[:3])
    if not np.all(np.isfinite(se)) or np.any(rel > MAX_REL_STDERR):
        names = ("k/m", "b/m", "F_v/m")
        worst = int(np.nanargmax(np.where(np.isfinite(rel), rel, np.inf)))
        raise IdentificationError(f"the records do not determine {names[worst]} (relative standard error "
                                  f"{rel[worst]:.0%}, at most {MAX_REL_STDERR:.0%}): more motion or more records")
    # held-out: dynamics fixed, the initial state estimated on the first samples, the score on the rest
    scores = []
    for t, x, v in held:
        n0 = max(10, int(HELD_OUT_IC_FRACTION * t.size))
        head = (t[:n0], x[:n0], None if v is None else v[:n0])
        ic = _fit([head], np.array([*sol.theta[:3], *_ic_guess(*head)]), fixed_dyn=sol.theta[:3])
        xh, _ = free_response(k_m, b_m, fv_m, ic.theta[0], ic.theta[1], t - t[0])
        if np.linalg.norm(x[n0:] - x[n0:].mean()) == 0.0:
            raise IdentificationError("the held-out record does not move after its first samples: no fit to score")
        scores.append(fit_percent(x[n0:], xh[n0:]))
    return {
        "parameters": {"m_kg": float(m), "k_N_per_m": float(k_N_per_m), "b_N_s_per_m": float(b_m * m),
                       "F_v_N": float(fv_m * m)},
        "given": ["k_N_per_m"],
        "identified": ["m_kg", "b_N_s_per_m", "F_v_N"],
        "ratios": {"k_over_m_per_s2": float(k_m), "b_over_m_per_s": float(b_m), "F_v_over_m_m_per_s2": float(fv_m),
                   "standard_errors": [float(s) for s in se]},
        "natural_frequency_Hz": float(np.sqrt(k_m) / (2 * np.pi)),
        "damping_ratio": float(b_m / (2 * np.sqrt(k_m))),
        "fit_percent": float(min(scores)),
        "held_out": held_note,
        "records_used": len(fit_recs),
        "samples_used": int(sum(t.size for t, _, _ in fit_recs)),
        "table_B2": {"m_kg": TABLE_B2.m_kg, "k_N_per_m": TABLE_B2.k_N_per_m, "b_N_s_per_m": TABLE_B2.b_N_s_per_m,
                     "F_v_N": TABLE_B2.F_v_N},
    }
