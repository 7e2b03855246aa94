r"""Multi-cycle simulation of the valve actuator under the landing controller (SPEC §8, §10).

**Status: prototype (issue 6 open).**  The plant, the H-bridge and diode
logic, the observer and the closing landings work; the opening landing
against the gas is not yet reliable (impacts of 0.03–2.6 m/s in a 1/3/5 bar
trial) because the re-planned quintic is often infeasible under 42 V.  There
is no ``simulate`` command yet.

Plant: rigid valve-armature (SPEC §6, energy-consistent magnet forces) with
stroke stops; two coils driven through an H-bridge **averaged over the
50 kHz PWM period** (the controller's voltage command, clipped to ±V; the
−V mode only while i > 0: the flux linkage cannot fall below zero, which is
the diodes blocking); a 40 A current limit; the opener fights the exhaust
blowdown gas force (compressible-flow model, ``lpm.gas``).  The magnets are
the saturable LPM or the FEA tables (hybrid plant).

Controller at 50 kHz (20 µs), one cycle = hold closed → release the closer
(−V until i = 0) → energy-based feedforward on the opener (current chosen so
the predicted kinetic energy at the landing point is the nominal one,
including the estimated gas work) → flatness landing from 1.5 mm gap on a
trajectory re-planned from the state at engagement → hold open (4.0 ± 0.1 A
on-off) → release the opener → feedforward and landing on the closer → hold
closed.  The gas amplitude is estimated by the nonlinear disturbance
observer of (5.68)–(5.77) (gain ℓ3 = −λ0 m / f1(y)), discretised here by
forward Euler at 50 kHz (not Tustin).

Sensing: ``ideal`` (the plant's position, as the laser reference) or
``flux``: position from the landing coil's flux linkage and current through
the controller's LPM (the closed-form inverse), with a flux-integrator drift
``c_fd`` reset at every hold; velocity from the observer.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .flatness import Mech, TABLE_B2_MECH, control_voltage, flat_states, quintic
from .gas import GasParams, curtain_area, mass_flow
from .magnets import SaturableMagnet
from .saturable import STROKE_M

__all__ = ["SimConfig", "simulate_cycles", "pressure_sequence", "summarise"]

S2 = STROKE_M / 2
X_LC_GAP = 1.5e-3  # landing control engages at this gap
X98 = 3.84e-3


@dataclass
class SimConfig:
    supply_V: float = 42.0
    dt_control_s: float = 20e-6
    substeps: int = 2
    i_hold_A: float = 4.0
    hold_band_A: float = 0.1
    hold_s: float = 3e-3
    i_limit_A: float = 40.0
    v_final_m_per_s: float = 0.03
    sensing: str = "ideal"
    flux_drift_Wb_per_s: float = 2e-4
    observer_pole_rad_s: float = 3000.0
    ff_delay_s: float = 0.6e-3
    timeout_s: float = 12e-3
    poles: tuple = (-10000.0, -10000.0, -1500.0)
    f1: tuple = (1.0, 0.0, 0.0)
    i_engage_A: tuple = (5.5, 7.0)  # opener, closer  # the observer's quadratic gas shape (c1, c2 [1/m], c3 [1/m^2])


@dataclass
class Coil:
    mag: object        # plant magnet (i, F from gap and lambda)
    ctrl: object       # controller's model (SaturableMagnet)
    sign: int          # +1 opener (pulls +x), -1 closer
    lam: float = 0.0
    u: float = 0.0

    def gap(self, x):
        return S2 - self.sign * x


def pressure_sequence(spec: str, n: int, seed: int) -> list[float]:
    """EVO gauge pressures [bar] per cycle: '3', 'random:1:5', 'alternate:1:5'."""
    rng = np.random.default_rng(seed)
    parts = spec.split(":")
    try:
        if parts[0] == "random" and len(parts) == 3:
            lo, hi = float(parts[1]), float(parts[2])
            vals = list(rng.uniform(lo, hi, n))
        elif parts[0] == "alternate" and len(parts) == 3:
            lo, hi = float(parts[1]), float(parts[2])
            vals = [lo if k % 2 == 0 else hi for k in range(n)]
        elif len(parts) == 1:
            vals = [float(parts[0])] * n
        else:
            raise ValueError
    except ValueError:
        raise ValueError(f"pressure spec {spec!r}: use P, random:LO:HI or alternate:LO:HI (bar)") from None
    if any(not math.isfinite(v) or v < 0 or v > 10 for v in vals):
        raise ValueError(f"pressure spec {spec!r}: pressures must lie in [0, 10] bar")
    return vals


class _Plant:
    def __init__(self, mech: Mech, opener: Coil, closer: Coil, gas: GasParams):
        self.mech, self.o, self.c, self.gas = mech, opener, closer, gas
        self.x, self.v, self.P = -S2, 0.0, gas.p_atm_Pa
        self.gas_on = False
        self.limit_hits = 0

    def forces(self, x, lam_o, lam_c, P):
        io = self.o.mag.current(S2 - x, lam_o)
        ic = self.c.mag.current(S2 + x, lam_c)
        Fo = self.o.mag.force(S2 - x, io)
        Fc = self.c.mag.force(S2 + x, ic)
        Fg = self.gas.C_gf * max(P - self.gas.p_atm_Pa, 0.0) * self.gas.A_v_m2 if self.gas_on else 0.0
        return io, ic, Fo, Fc, Fg

    def rhs(self, x, v, lo, lc, P, uo, uc):
        m = self.mech
        io, ic, Fo, Fc, Fg = self.forces(x, lo, lc, P)
        a = (-m.b_N_s_per_m * v - m.k_N_per_m * x + m.F_v_N - Fg + Fo - Fc) / m.m_kg
        if (x >= S2 and a > 0) or (x <= -S2 and a < 0):
            a, v = 0.0, 0.0
        dP = 0.0
        if self.gas_on and P > self.gas.p_atm_Pa:
            g = self.gas
            dP = -mass_flow(g, P, float(curtain_area(g, x + S2))) * g.R_g * g.T_K / g.volume_m3
        return v, a, uo - self.o.mag.R * io, uc - self.c.mag.R * ic, float(dP)

    def step(self, h, uo, uc):
        """One RK4 step; returns the impact velocity if a stop was hit (else None)."""
        s = (self.x, self.v, self.o.lam, self.c.lam, self.P)
        k1 = self.rhs(*s, uo, uc)
        k2 = self.rhs(*[a + h / 2 * b for a, b in zip(s, k1)], uo, uc)
        k3 = self.rhs(*[a + h / 2 * b for a, b in zip(s, k2)], uo, uc)
        k4 = self.rhs(*[a + h * b for a, b in zip(s, k3)], uo, uc)
        new = [a + h / 6 * (b1 + 2 * b2 + 2 * b3 + b4) for a, b1, b2, b3, b4 in zip(s, k1, k2, k3, k4)]
        x, v, lo, lc, P = new
        self.o.lam, self.c.lam = max(lo, 0.0), max(lc, 0.0)  # diodes: no negative flux / current
        self.P = max(P, self.gas.p_atm_Pa)
        impact = None
        if x >= S2:
            if v > 0:
                impact = v
            x, v = S2, min(v, 0.0) if v < 0 else 0.0
        elif x <= -S2:
            if v < 0:
                impact = -v
            x, v = -S2, 0.0
        self.x, self.v = x, v
        return impact


def _hold(coil_i, u_prev, cfg):
    if coil_i < cfg.i_hold_A - cfg.hold_band_A:
        return cfg.supply_V
    if coil_i > cfg.i_hold_A + cfg.hold_band_A:
        return 0.0
    return u_prev


def _ff_current(ctrl: SaturableMagnet, mech: Mech, sign, x, v, gamma, f1, cfg, target_v):
    """Energy-based feedforward: constant landing-coil current giving the nominal kinetic energy at
    the landing point (spring, preload, friction estimate and the estimated gas work included)."""
    y = sign * x
    yd = sign * v
    y_lc = S2 - X_LC_GAP
    if y >= y_lc:
        return None
    F_pre = sign * mech.F_v_N
    W_spring = -0.5 * mech.k_N_per_m * (y_lc ** 2 - y ** 2) + F_pre * (y_lc - y)
    W_fric = -mech.b_N_s_per_m * max(abs(yd), 0.5) * (y_lc - y)
    W_gas = 0.0
    if sign > 0 and gamma > 0:
        ys = np.linspace(y, y_lc, 9)
        W_gas = -gamma * float(np.trapezoid(np.clip(f1[0] + f1[1] * (ys + S2) + f1[2] * (ys + S2) ** 2, 0, None), ys))
    need = 0.5 * mech.m_kg * target_v ** 2 - 0.5 * mech.m_kg * yd * yd - W_spring - W_fric - W_gas
    if need <= 0:
        return 0.0

    def work(i):
        return ctrl.coenergy(X_LC_GAP, i) - ctrl.coenergy(S2 - y, i)

    lo, hi = 0.0, cfg.i_limit_A
    if work(hi) < need:
        return hi
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if work(mid) < need:
            lo = mid
        else:
            hi = mid
    return hi


def _plan(ctrl, mech, F_pre, y, yd, ydd, F_d, cfg, tfs=np.arange(0.8e-3, 4.01e-3, 0.1e-3)):
    """Landing re-planned at engagement: of the quintics to y = S/2 (v_final, zero acceleration),
    the shortest within |v| <= V, attractive force and no reversal; if none is, the one that
    exceeds the voltage least (the feedback absorbs a short saturation)."""
    best, best_excess = None, math.inf
    for tf in tfs:
        ref = quintic(y, yd, ydd, S2, cfg.v_final_m_per_s, 0.0, tf)
        excess = 0.0
        for t in np.linspace(0, tf, 30):
            r = ref(t)
            if r[1] < -1e-6:
                excess = math.inf
                break
            i, lam, vv = flat_states(ctrl, mech, F_pre, r, F_d)
            if not math.isfinite(vv) or i > cfg.i_limit_A:
                if t == 0.0 and math.isfinite(vv):
                    continue
                excess = max(excess, 1e3 if not math.isfinite(vv) else abs(vv) - cfg.supply_V)
                continue
            excess = max(excess, abs(vv) - cfg.supply_V)
        if excess <= 0.0:
            return ref
        if excess < best_excess:
            best, best_excess = ref, excess
    return best if best is not None else ref


def simulate_cycles(plant_magnets, ctrl_magnets, pressures_bar, cfg: SimConfig | None = None, mech: Mech = TABLE_B2_MECH,
                    plant_mech: Mech | None = None, gas: GasParams | None = None, trace=False):
    """Run len(pressures_bar) open-close cycles; returns per-cycle records (and traces if asked)."""
    cfg = cfg or SimConfig()
    gas = gas or GasParams()
    pm = plant_mech or mech
    o = Coil(plant_magnets["opener"], ctrl_magnets["opener"], +1)
    c = Coil(plant_magnets["closer"], ctrl_magnets["closer"], -1)
    plant = _Plant(pm, o, c, gas)
    K = None
    from .flatness import gains

    K = gains(cfg.poles)
    dt = cfg.dt_control_s
    h = dt / cfg.substeps
    # start held closed at 4 A on the closer
    c.lam = c.mag.flux(0.0, cfg.i_hold_A) if hasattr(c.mag, "flux") else 0.0
    t = 0.0
    cycles = []
    tr = {k: [] for k in ("t", "x", "v", "io", "ic", "uo", "uc", "P", "mode")} if trace else None
    w0 = cfg.observer_pole_rad_s
    for n, p_bar in enumerate(pressures_bar):
        rec = {"cycle": n, "evo_bar": p_bar}
        for direction, land, other in (("open", o, c), ("close", c, o)):
            sign = land.sign
            F_pre = sign * mech.F_v_N
            # hold on the starting side
            t_end_hold = t + cfg.hold_s
            while t < t_end_hold:
                i_other = other.mag.current(other.gap(plant.x), other.lam)
                other.u = _hold(i_other, other.u, cfg)
                land.u = 0.0
                for _ in range(cfg.substeps):
                    plant.step(h, o.u, c.u)
                t += dt
                _trace(tr, t, plant, o, c, "hold")
            # release
            t_cmd = t
            if direction == "open":
                plant.gas_on = True
                plant.P = gas.p_atm_Pa + p_bar * 1e5
            other.u = -cfg.supply_V
            mode = "release"
            # observer in the landing coil's coordinate (gas amplitude only when opening)
            yh, vh, gam = sign * plant.x, sign * plant.v, (gas.C_gf * 1e5 * gas.A_v_m2 if sign > 0 else 0.0)
            gam_max = gas.C_gf * 10e5 * gas.A_v_m2
            drift0 = t
            ref, t_land0, i_ff = None, None, None
            impact, t98a, t98b, peak_i, energy = None, None, None, 0.0, 0.0
            landed = False
            while t - t_cmd < cfg.timeout_s:
                x, v = plant.x, plant.v
                i_land = land.mag.current(land.gap(x), land.lam)
                i_oth = other.mag.current(other.gap(x), other.lam)
                # sensing
                if cfg.sensing == "ideal":
                    y_meas = sign * x
                else:
                    lam_meas = land.lam + cfg.flux_drift_Wb_per_s * (t - drift0)
                    if i_land > 1.0:
                        ctrlm = land.ctrl
                        gg = -math.log1p(-min(lam_meas / ctrlm.psi, 1 - 1e-12)) / i_land
                        gap_est = ctrlm.beta / max(gg - ctrlm.alpha, 1e-9) - ctrlm.off
                        y_meas = S2 - min(max(gap_est, 0.0), STROKE_M)
                    else:
                        y_meas = None
                # observer (5.68)-(5.77): forward Euler at the control rate
                f1v = cfg.f1[0] + cfg.f1[1] * (yh + S2) + cfg.f1[2] * (yh + S2) ** 2 if sign > 0 else 0.0
                f1v = max(f1v, 0.0)
                Fm_hat = land.ctrl.force(S2 - yh, i_land) - other.ctrl.force(S2 + yh, i_oth)
                acc = (-mech.b_N_s_per_m * vh - mech.k_N_per_m * yh + F_pre + Fm_hat - gam * f1v) / mech.m_kg
                if y_meas is not None and y_meas <= -S2 + 10e-6:
                    yh, vh = y_meas, 0.0  # still on the stop: the observer's model has no contact force
                elif y_meas is not None:
                    e = y_meas - yh
                    l1 = 3 * w0 - mech.b_N_s_per_m / mech.m_kg
                    l2 = 3 * w0 * w0 - mech.k_N_per_m / mech.m_kg - l1 * mech.b_N_s_per_m / mech.m_kg
                    l3 = -(w0 ** 3) * mech.m_kg / f1v if (sign > 0 and f1v > 0.05) else 0.0
                    yh, vh, gam = yh + dt * (vh + l1 * e), vh + dt * (acc + l2 * e), min(max(gam + dt * l3 * e, 0.0), gam_max)
                else:
                    yh, vh = yh + dt * vh, vh + dt * acc
                y_c, yd_c = (sign * x, sign * v) if cfg.sensing == "ideal" else (yh, vh)
                # the other coil: release until its current is zero
                if other.lam <= 0.0:
                    other.u = 0.0
                # landing coil
                if mode == "release":
                    if t - t_cmd >= cfg.ff_delay_s:
                        mode = "feedforward"
                    land.u = 0.0
                if mode == "feedforward":
                    i_ff = _ff_current(land.ctrl, mech, sign, sign * y_c, sign * yd_c, gam, cfg.f1, cfg,
                                       target_v=2.4) if (i_ff is None or int((t - t_cmd) / dt) % 10 == 0) else i_ff
                    # never engage without flux: at least the thesis' landing-start current (5.5 / 7.0 A)
                    i_ff = max(0.0 if i_ff is None else i_ff, cfg.i_engage_A[0 if sign > 0 else 1])
                    land.u = cfg.supply_V if i_land < i_ff else 0.0
                    if S2 - y_c <= X_LC_GAP:
                        mode = "landing"
                        F, _, _, _ = _fy(land.ctrl, y_c, land.lam)
                        F_d = gam * f1v if sign > 0 else 0.0
                        ydd = (F - mech.b_N_s_per_m * yd_c - mech.k_N_per_m * y_c + F_pre - F_d) / mech.m_kg
                        ref = _plan(land.ctrl, mech, F_pre, y_c, yd_c, ydd, F_d, cfg)
                        t_land0 = t
                if mode == "landing":
                    F_d = gam * f1v if sign > 0 else 0.0
                    u, _ = control_voltage(land.ctrl, mech, F_pre, y_c, yd_c, max(land.lam, 1e-9), ref(t - t_land0),
                                           F_d, 0.0, K)
                    land.u = min(max(u, -cfg.supply_V), cfg.supply_V) if not math.isnan(u) else 0.0
                if i_land >= cfg.i_limit_A and land.u > 0:
                    land.u = land.mag.R * i_land  # current limit: hold the current
                    plant.limit_hits += 1
                hit = None
                for _ in range(cfg.substeps):
                    r = plant.step(h, o.u, c.u)
                    hit = hit if r is None else r
                    if r is not None and impact is None and sign * plant.x >= S2:
                        impact = r
                t += dt
                peak_i = max(peak_i, i_land)
                energy += dt * (o.u * o.mag.current(o.gap(plant.x), o.lam) + c.u * c.mag.current(c.gap(plant.x), c.lam))
                yy = sign * plant.x
                if t98a is None and yy > -X98:
                    t98a = t
                if t98b is None and yy >= X98:
                    t98b = t
                _trace(tr, t, plant, o, c, mode)
                if impact is not None and sign * plant.x >= S2 and abs(plant.v) < 1e-9:
                    landed = True
                    break
            rec[direction] = {
                "impact_velocity_m_per_s": float(impact) if impact is not None else None,
                "transition_command_s": (t - t_cmd) if landed else None,
                "transition_98_s": (t98b - t98a) if (t98a is not None and t98b is not None) else None,
                "energy_J": energy, "peak_current_A": peak_i, "landed": bool(landed),
                "gas_estimate_bar": gam / (gas.C_gf * gas.A_v_m2 * 1e5) if sign > 0 else None,
            }
            if not landed:
                # recover: put the armature back on the target side so the next phase can run
                plant.x, plant.v = sign * S2, 0.0
            plant.gas_on = False
            plant.P = gas.p_atm_Pa
        cycles.append(rec)
    return cycles, tr


def _fy(ctrl, y, lam):
    from .flatness import _F_y_lam

    return _F_y_lam(ctrl, y, lam)


def _trace(tr, t, plant, o, c, mode):
    if tr is None:
        return
    tr["t"].append(t)
    tr["x"].append(plant.x)
    tr["v"].append(plant.v)
    tr["io"].append(o.mag.current(o.gap(plant.x), o.lam))
    tr["ic"].append(c.mag.current(c.gap(plant.x), c.lam))
    tr["uo"].append(o.u)
    tr["uc"].append(c.u)
    tr["P"].append(plant.P)
    tr["mode"].append(mode)


def _stats(vals):
    v = np.array([a for a in vals if a is not None], float)
    if v.size == 0:
        return {"mean": None, "std": None, "p95": None, "max": None}
    return {"mean": float(v.mean()), "std": float(v.std()), "p95": float(np.percentile(v, 95)), "max": float(v.max())}


def summarise(cycles) -> dict:
    out = {}
    for direction, magnet in (("open", "opener"), ("close", "closer")):
        rows = [c[direction] for c in cycles]
        out[magnet] = {k: _stats([r[k] for r in rows]) for k in ("impact_velocity_m_per_s", "transition_command_s",
                                                                 "transition_98_s", "energy_J", "peak_current_A")}
        out[magnet]["landed_fraction"] = float(np.mean([r["landed"] for r in rows]))
    return out
