"""The plant step's kernels, compiled with numba on first use (:func:`compiled_step`).

The same arithmetic, operation for operation, as ``control.plant`` with ``lpm.magnets.TableMagnet`` or
``lpm.magnets.SaturableMagnet`` magnets and ``lpm.gas.outflow`` / ``lpm.gas.cylinder_volume``;
``control.plant_kernel`` packs the parameters.  numba is imported only by :func:`compiled_step` (importing it
costs ~0.6 s); ``cache=True`` keeps the machine code beside this module for the next process.
"""

from __future__ import annotations

import math

import numpy as np

from lpm.published import HALF_STROKE_M

__all__ = ["compiled_step"]

N_STATE = 14  # STATE_NAMES (5) + ENERGY_NAMES (9) of control.plant

S2 = HALF_STROKE_M


def _cell(t, u, w, nx, ny):
    u = 0.0 if u < 0.0 else (nx - 1.0 if u > nx - 1.0 else u)
    w = 0.0 if w < 0.0 else (ny - 1.0 if w > ny - 1.0 else w)
    i = int(u)
    j = int(w)
    if i > nx - 2:
        i = nx - 2
    if j > ny - 2:
        j = ny - 2
    fu, fw = u - i, w - j
    return ((1 - fu) * (1 - fw) * t[i, j] + fu * (1 - fw) * t[i + 1, j] + (1 - fu) * fw * t[i, j + 1]
            + fu * fw * t[i + 1, j + 1])

def _saturable_current_force(mp, gap, lam):
    # mp: psi, beta, off, alpha, (unused x5), lever, kind 1 -- lpm.magnets.SaturableMagnet's current and force
    if lam <= 0.0:
        return 0.0, 0.0
    psi, beta, off, alpha = mp[0], mp[1], mp[2], mp[3]
    d = off + (gap if gap > 0.0 else 0.0)
    g = beta / d + alpha
    r = min(lam / psi, 1.0 - 1e-15)
    i = -math.log1p(-r) / g
    if i <= 0.0:
        return i, 0.0
    u = i * g
    return i, mp[9] * psi * (beta / (d * d)) * (-math.expm1(-u) - u * math.exp(-u)) / (g * g)

def _current_force(mp, cur_t, F_t, gap, lam):
    # mp: g0, lg0, dlg, off, n_gap, dl, n_lam, di, n_cur, lever, kind 0 (a TableMagnet)
    if mp[10] == 1.0:
        return _saturable_current_force(mp, gap, lam)
    if lam <= 0.0:
        return 0.0, 0.0
    g0, lg0, dlg, off, n_gap = mp[0], mp[1], mp[2], mp[3], int(mp[4])
    u = ((math.log(gap + off) if gap > g0 else lg0) - lg0) / dlg
    u = u if u < n_gap - 1.0 else n_gap - 1.0
    i = _cell(cur_t, u, lam / mp[5], n_gap, int(mp[6]))
    if i <= 0.0:
        return 0.0, 0.0
    F = _cell(F_t, u, i / mp[7], n_gap, int(mp[8]))
    return i, (mp[9] * F if F > 0.0 else 0.0)

def _coil(u, lam, R, i_m, R_e):
    if lam <= 0.0 and u < 0.0:
        return 0.0, 0.0, 0.0
    if R_e:
        e = (u - R * i_m) / (1.0 + R / R_e)
        i_e = e / R_e
        return e, i_m + i_e, i_e
    return u - R * i_m, i_m, 0.0

def _outflow(gp, P, lift_m):
    # gp: A_v, C_gf, p_atm, R_g, T_K, d_os, d_is, k_t, C_d, valves, rpm, volume, bore, piston stroke, rod, theta0
    if P <= gp[2]:
        return 0.0
    d = lift_m if lift_m > 0.0 else 0.0
    w = gp[5] - gp[6]
    if d <= w:
        area = math.pi * d / math.sqrt(2) * (gp[6] + d / 2)
    else:
        area = math.pi * (gp[5] + gp[6]) / 2 * math.sqrt((d - w / 2) ** 2 + (w / 2) ** 2)
    k = gp[7]
    M = math.sqrt(2 / (k - 1) * ((P / gp[2]) ** ((k - 1) / k) - 1))
    if M > 1.0:
        M = 1.0
    return (gp[9] * gp[8] * area * M * P * math.sqrt(k / (gp[3] * gp[4]))
            / (1 + (k - 1) * M * M / 2) ** ((k + 1) / (2 * (k - 1))))

def _volume(gp, t):
    if gp[10] == 0:
        return gp[11], 0.0
    th = math.pi * gp[10] * t / 30 + gp[15]
    dth = math.pi * gp[10] / 30
    a = gp[13] / 2
    root = math.sqrt(gp[14] ** 2 - (a * math.sin(th)) ** 2)
    V = math.pi * gp[12] ** 2 / 4 * (gp[14] + a - (a * math.cos(th) + root)) + gp[11]
    dV = math.pi * gp[12] ** 2 / 4 * (a * math.sin(th) + a * a * math.sin(th) * math.cos(th) / root) * dth
    return V, dV

def _rhs(t, x, u_o, u_c, mech, gp, mo, co, Fo, mc, cc, Fc, R):
    # R: R_o, R_c, R_e_o, R_e_c
    pos, v, lam_o, lam_c, P = x[0], x[1], x[2], x[3], x[4]
    i_o, F_o = _current_force(mo, co, Fo, S2 - pos, lam_o)
    i_c, F_c = _current_force(mc, cc, Fc, S2 + pos, lam_c)
    F_g = gp[1] * max(P - gp[2], 0.0) * gp[0]
    a = (-mech[1] * v - mech[2] * pos + mech[3] - F_g + F_o - F_c) / mech[0]
    if (pos >= S2 and a > 0 and v >= 0) or (pos <= -S2 and a < 0 and v <= 0):
        a, v = 0.0, 0.0
    dP = 0.0
    if P > gp[2]:
        V, dV = _volume(gp, t)
        dP = (-_outflow(gp, P, pos + S2) * gp[3] * gp[4] - P * dV) / V
    eo, it_o, ie_o = _coil(u_o, lam_o, R[0], i_o, R[2])
    ec, it_c, ie_c = _coil(u_c, lam_c, R[1], i_c, R[3])
    po, pc = u_o * it_o, u_c * it_c
    out = np.empty(N_STATE)
    out[0], out[1], out[2], out[3], out[4] = v, a, eo, ec, dP
    out[5], out[6] = po, pc
    out[7] = -po if po < 0.0 else 0.0
    out[8] = -pc if pc < 0.0 else 0.0
    out[9], out[10] = R[0] * it_o * it_o, R[1] * it_c * it_c
    out[11], out[12] = R[2] * ie_o * ie_o, R[3] * ie_c * ie_c
    out[13] = (F_o - F_c) * v
    return out

def _rk4(tg, s, h, u_o, u_c, mech, gp, mo, co, Fo, mc, cc, Fc, R):
    k1 = _rhs(tg, s, u_o, u_c, mech, gp, mo, co, Fo, mc, cc, Fc, R)
    y = np.empty(N_STATE)
    for n in range(N_STATE):
        y[n] = s[n] + h / 2 * k1[n]
    k2 = _rhs(tg + h / 2, y, u_o, u_c, mech, gp, mo, co, Fo, mc, cc, Fc, R)
    for n in range(N_STATE):
        y[n] = s[n] + h / 2 * k2[n]
    k3 = _rhs(tg + h / 2, y, u_o, u_c, mech, gp, mo, co, Fo, mc, cc, Fc, R)
    for n in range(N_STATE):
        y[n] = s[n] + h * k3[n]
    k4 = _rhs(tg + h, y, u_o, u_c, mech, gp, mo, co, Fo, mc, cc, Fc, R)
    out = np.empty(N_STATE)
    for n in range(N_STATE):
        out[n] = s[n] + h / 6 * (k1[n] + 2 * k2[n] + 2 * k3[n] + k4[n])
    return out

def _step(s, tg, h, u_o, u_c, restitution, rest_v, mech, gp, mo, co, Fo, mc, cc, Fc, R):
    """Return (state, t_gas, impact (-1: none), last contact (0: none))."""
    impact = -1.0
    contact = 0
    remaining = h
    for _ in range(6):
        s1 = _rk4(tg, s, remaining, u_o, u_c, mech, gp, mo, co, Fo, mc, cc, Fc, R)
        k = -1
        target = 0.0
        if s1[0] > S2 and s[0] < S2:
            k, target = 0, S2
        elif s1[0] < -S2 and s[0] > -S2:
            k, target = 0, -S2
        elif s1[2] < 0.0 < s[2] and u_o < 0.0:
            k = 2
        elif s1[3] < 0.0 < s[3] and u_c < 0.0:
            k = 3
        if k < 0:
            s, tg = s1, tg + remaining
            break
        # regula falsi on the step length
        a, fa = 0.0, s[k] - target
        b, fb = remaining, s1[k] - target
        c = b
        for _ in range(40):
            c = b - fb * (b - a) / (fb - fa) if fb != fa else 0.5 * (a + b)
            c = min(max(c, a + 1e-3 * (b - a)), b - 1e-3 * (b - a))
            fc = _rk4(tg, s, c, u_o, u_c, mech, gp, mo, co, Fo, mc, cc, Fc, R)[k] - target
            if abs(fc) <= 1e-13 * max(abs(target), 1e-3) or b - a < 1e-15:
                break
            if (fc > 0) == (fa > 0):
                a, fa = c, fc
            else:
                b, fb = c, fc
        tau = c
        s = _rk4(tg, s, tau, u_o, u_c, mech, gp, mo, co, Fo, mc, cc, Fc, R)
        tg += tau
        remaining -= tau
        s[k] = target
        if k == 0:
            v_in = abs(s[1])
            impact = v_in if impact < 0 else max(impact, v_in)
            contact = 1 if target > 0 else -1
            v_out = -restitution * s[1]
            s[1] = v_out if abs(v_out) >= rest_v else 0.0
        if remaining <= 1e-15:
            break
    s[0] = min(max(s[0], -S2), S2)
    if abs(s[0]) == S2 and s[1] * s[0] > 0:
        v_in = abs(s[1])
        impact = v_in if impact < 0 else max(impact, v_in)
        contact = 1 if s[0] > 0 else -1
        s[1] = 0.0
    s[2], s[3] = max(s[2], 0.0), max(s[3], 0.0)
    s[4] = max(s[4], gp[2])
    return s, tg, impact, contact


_KERNELS = ("_cell", "_saturable_current_force", "_current_force", "_coil", "_outflow", "_volume", "_rhs", "_rk4",
            "_step")
_compiled = False


def compiled_step():
    """Return the compiled step function (compiling the kernels, or loading them from numba's cache, once)."""
    global _compiled
    if not _compiled:
        import numba

        g = globals()
        for name in _KERNELS:  # the callers find their callees as compiled module globals
            g[name] = numba.njit(cache=True, nogil=True)(g[name])
        _compiled = True
    return _step
