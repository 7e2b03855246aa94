r"""Grey-box identification of the valve-armature mechanics from free-release records.

Model (SPEC §6 (4.20), no magnet or gas force): :math:`m\ddot x = -b\dot x - kx + F_v`.
An unforced response only fixes :math:`k/m`, :math:`b/m` and :math:`F_v/m`;
one absolute value — the spring stiffness from a static force measurement
(thesis Fig. B.3; default Table B.2's k) — must be given, and the others
follow from it.

Each record is fitted with the closed-form solution of the linear ODE and
its own initial position and velocity; samples after the armature first
reaches a stroke stop are not used (the stop is not part of the model).
Fit quality is the normalised-RMS "fit percent"
:math:`100\,(1 - \lVert y - \hat y\rVert / \lVert y - \bar y\rVert)` on a
held-out record (the last one; with a single record, its second half).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from .validate import DataError, read_csv_columns

__all__ = ["MechParams", "TABLE_B2", "free_response", "identify_mechanics", "read_release_csv", "fit_percent"]

STROKE_M = 8.0e-3


@dataclass(frozen=True)
class MechParams:
    m_kg: float
    k_N_per_m: float
    b_N_s_per_m: float
    F_v_N: float


TABLE_B2 = MechParams(m_kg=0.116, k_N_per_m=117.010e3, b_N_s_per_m=3.390, F_v_N=23.402)


def free_response(k_m, b_m, fv_m, x0, v0, t):
    """Position and velocity of x'' = -b_m x' - k_m x + fv_m from (x0, v0) at t = 0 (underdamped)."""
    t = np.asarray(t, float)
    wn2 = k_m
    xe = fv_m / wn2
    s = 0.5 * b_m
    wd = np.sqrt(max(wn2 - s * s, 1e-12))
    A = x0 - xe
    B = (v0 + s * A) / wd
    e = np.exp(-s * t)
    c, sn = np.cos(wd * t), np.sin(wd * t)
    x = xe + e * (A * c + B * sn)
    v = e * ((-s * A + wd * B) * c + (-s * B - wd * A) * sn)
    return x, v


def fit_percent(y, yhat) -> float:
    y, yhat = np.asarray(y, float), np.asarray(yhat, float)
    return float(100.0 * (1.0 - np.linalg.norm(y - yhat) / np.linalg.norm(y - y.mean())))


def _free_part(t, x, v, tol=2e-6):
    """Samples from release until the armature first reaches a stop again."""
    at_stop = np.abs(x) >= STROKE_M / 2 - tol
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
        sol = least_squares(_residuals, theta0, args=(recs, scale_v), x_scale="jac", method="trf",
                            xtol=1e-14, ftol=1e-14, gtol=1e-14, max_nfev=20000)
        return sol

    def r(ic):
        return _residuals(np.concatenate([fixed_dyn, ic]), recs, scale_v)

    return least_squares(r, theta0[3:], x_scale="jac", method="trf", xtol=1e-14, ftol=1e-14, max_nfev=5000)


def _ic_guess(t, x, v):
    if v is not None:
        return [x[0], v[0]]
    dt = t[1] - t[0]
    return [x[0], (x[1] - x[0]) / dt]


def identify_mechanics(records, k_N_per_m: float = TABLE_B2.k_N_per_m) -> dict:
    """Identify m, b, F_v (k given) from free-release records [(t_s, x_m, v_m_per_s or None), ...]."""
    if k_N_per_m <= 0 or not np.isfinite(k_N_per_m):
        raise ValueError("k_N_per_m must be positive")
    used = []
    for t, x, v in records:
        sl = _free_part(t, x, v)
        t, x = t[sl], x[sl]
        v = None if v is None else v[sl]
        if t.size < 20:
            raise DataError(f"a record has only {t.size} free-motion samples before a stop (need 20)")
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
        raise RuntimeError(f"mechanical identification did not converge: {sol.message}")
    k_m, b_m, fv_m = sol.x[:3]
    m = k_N_per_m / k_m
    # held-out: dynamics fixed, only the initial state of each held-out record estimated
    scores = []
    for t, x, v in held:
        ic = _fit([(t, x, v)], np.array([*sol.x[:3], *_ic_guess(t, x, v)]), fixed_dyn=sol.x[:3])
        xh, _ = free_response(k_m, b_m, fv_m, ic.x[0], ic.x[1], t - t[0])
        scores.append(fit_percent(x, xh))
    J = sol.jac
    dof = max(sol.fun.size - sol.x.size, 1)
    try:
        cov = np.linalg.inv(J.T @ J) * (2 * sol.cost / dof)
        se = np.sqrt(np.clip(np.diag(cov)[:3], 0, None))
    except np.linalg.LinAlgError:
        se = np.full(3, np.nan)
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


_UNITS = {"t": ("t_s", ("t", "t_ms", "t_us", "time", "time_s")), "x": ("x_m", ("x", "x_mm", "x_um", "position")),
          "v": ("v_m_per_s", ("v", "v_mm_per_s", "velocity", "v_m_s"))}


def read_release_csv(path):
    """Records [(t, x, v or None)] from a CSV with t_s, x_m[, v_m_per_s][, record]."""
    cols = read_csv_columns(path, ["t_s", "x_m"], optional=["v_m_per_s", "record"],
                            numeric={"t_s", "x_m", "v_m_per_s"}, units=_UNITS)
    rec = cols.get("record", ["1"] * len(cols["_row"]))
    order = []
    groups = {}
    for k, r in enumerate(rec):
        if r not in groups:
            groups[r] = []
            order.append(r)
        groups[r].append(k)
    out = []
    for r in order:
        idx = groups[r]
        t = np.array([cols["t_s"][k] for k in idx])
        x = np.array([cols["x_m"][k] for k in idx])
        rows = [cols["_row"][k] for k in idx]
        for a in range(1, t.size):
            if t[a] == t[a - 1]:
                raise DataError(f"{path}: row {rows[a]}: duplicate time {t[a]:g} s in record {r!r}")
            if t[a] < t[a - 1]:
                raise DataError(f"{path}: row {rows[a]}: time {t[a]:g} s is not increasing in record {r!r}")
        bad = np.nonzero(np.abs(x) > STROKE_M / 2 * 1.01)[0]
        if bad.size:
            raise DataError(f"{path}: row {rows[bad[0]]}: x_m {x[bad[0]]:g} is beyond the stroke (|x| <= 0.004 m)")
        v = np.array([cols["v_m_per_s"][k] for k in idx]) if "v_m_per_s" in cols else None
        out.append((t, x, v))
    return out
