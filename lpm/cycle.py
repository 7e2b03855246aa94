r"""Multi-cycle simulation of the valve actuator under the thesis' control strategy (SPEC §8, §10).

Plant (``_Plant``): the rigid valve-armature of SPEC §6 (energy-consistent
magnet forces) with stroke stops (plastic contact: the impact velocity is
|ẋ| at contact); two coils driven by flux linkage, ``dλ/dt = v − R i``, with
the current and force from the plant's magnet model — the FEA tables for
the hybrid LPM-FEA plant, or the saturable LPM; an H-bridge **averaged over
its 50 kHz PWM period** (the commanded voltage clipped to ±V_supply; the −V
mode only while i > 0 — the flux cannot go below zero, which is the diodes
blocking); a 40 A current limit; the exhaust blowdown gas force on the
opener (compressible flow, ``lpm.gas``; fixed head volume, or the piston
motion when ``GasParams.rpm`` > 0).  Fixed-step RK4 at ``substeps`` steps per
20 µs control period: the plant is not stiff at that step (its fastest poles
— R/L of a coil at large gap, ~200 1/s, the mechanics ~1000 rad/s — are far
below 1/h).

Sensors: Hall current (optional noise, ADC quantisation); flux-coil
integrators with linear drift ``c_fd·t``, reset to the controller's belief
whenever the coil current is zero or the coil starts holding.  With
``sensing="flux"`` the position comes from a coil's (current, sensed flux)
through the position table (identified model) or the controller's LPM
inverse (5.54), from the coil nearest the armature among those carrying at
least 0.5 A; the velocity and the gas amplitude come from the disturbance
observer.  With ``sensing="ideal"`` the controller sees the plant's
position, velocity and flux (the laser reference — for comparison only).

Controller at 50 kHz, one cycle = hold closed (on-off 4.0 ± 0.1 A) →
release → energy-based feedforward + observer → landing control from
1.5 mm gap → hold open → release → feedforward → landing on the closer →
hold closed (Fig. 5.2).  The pieces:

* **Energy-based feedforward** (5.55)–(5.67), the same energy balance for
  both strokes: the kinetic energy predicted at the landing point (spring,
  preload, friction, the observer's gas work γ̂∫f1, and the landing coil's
  coenergy work at constant current) is set to the nominal engagement energy
  ½ m v_e².  The landing coil's current is the solution of that balance, but
  never below the engagement current (5.5 A opener, 7.0 A closer: the coil
  must carry flux at engagement, and the flux gives the position).
  **Addition to the thesis:** when even that minimum current predicts *too
  much* energy (low EVO pressure: in this model the spring preload alone
  brings the armature to 1.5 mm gap at ~2.7–3.0 m/s, outside the landing
  law's capture region), the releasing coil brakes: it free-wheels (0 V,
  keeping its flux and its pull) instead of discharging at −V while its
  current is below the one whose pull would take the predicted excess out
  over its first 3 mm of gap.  Magnets only attract, so this is the only
  actuator that can take energy out of the stroke.
* **Disturbance observer** (5.68)–(5.77) on (y, ẏ, γ) with the gain
  ℓ3(y) = −λ0³ m / f1(y) (all three error poles at −λ0) and, beyond the
  thesis, the magnets' stiffness ∂F/∂y at the measured currents in ℓ2 (near
  the poles it is of the order of 3λ0² m and would otherwise move the poles);
  discretised by the trapezoidal (Tustin) rule with one predictor-corrector
  pass for the nonlinear terms; γ̂ starts at the 1 bar equivalent; order 2
  (γ = 0) when closing.  Its force model is the identified lookup table when
  the model has one, else the controller's LPM.
* **Landing laws** from 1.5 mm gap: ``flatness`` (``lpm.flatness``: the
  SLSQP-optimised nominal trajectory plus a quintic correction that matches
  the engagement state and vanishes at the seat), ``pi`` (position PI on the
  flat-map current with a proportional current loop) and ``lti-linear`` /
  ``lti-saturable`` (state feedback about the reference on the model
  linearised at x_e = 3.25 mm, same poles).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .flatness import TABLE_B2_MECH, Mech, Reference, _F_y_lam, control_voltage, flat_states, gains, \
    optimise_reference, quintic
from .gas import GasParams, _volume, curtain_area, mass_flow
from .magnets import SaturableMagnet
from .saturable import STROKE_M

__all__ = ["SimConfig", "Coil", "simulate_cycles", "pressure_sequence", "summarise", "CONTROLLERS", "SENSING",
           "nominal_references", "Observer", "land_from"]

S2 = STROKE_M / 2
X_LC_GAP = 1.5e-3   # landing control engages at this gap (x_lc)
X98 = 3.84e-3       # 98 % of the half stroke
CONTROLLERS = ("flatness", "pi", "lti-linear", "lti-saturable")
SENSING = ("flux", "ideal")
MAGNETS = ("opener", "closer")


@dataclass
class SimConfig:
    supply_V: float = 42.0
    dt_control_s: float = 20e-6
    substeps: int = 2
    i_hold_A: float = 4.0
    hold_band_A: float = 0.1
    hold_s: float = 2e-3
    settle_s: float = 0.3e-3           # after first contact: seated this long counts as landed
    i_limit_A: float = 40.0
    controller: str = "flatness"
    sensing: str = "flux"
    v_final_m_per_s: float = 0.03      # the reference's seating velocity
    v_engage_m_per_s: tuple = (2.2, 2.2)   # nominal velocity at engagement (opener, closer)
    # engagement velocity targeted by the feedforward as a function of the engagement current (the landing
    # law's capture band: the more current at engagement, the slower the armature must come in)
    v_engage_vs_i: tuple = (((5.5, 2.3), (11.0, 2.1), (15.0, 1.9), (20.0, 1.6)),
                            ((7.0, 2.3), (11.0, 2.3), (15.0, 2.1), (20.0, 1.8)))
    brake_after_s: float = 0.1e-3     # braking only once the observer has watched the armature this long
    i_engage_A: tuple = (5.5, 7.0)     # minimum landing-coil current before engagement
    t_land_s: tuple = (2.35e-3, 2.60e-3)  # nominal landing durations (Sec. 5.5)
    brake: bool = True                 # releasing coil brakes while the energy is in excess
    brake_range_m: float = 3e-3        # ... spreading the excess over its gap up to this
    i_sense_min_A: float = 0.5         # flux-based position needs this much current (the table starts here)
    flux_drift_Wb_per_s: float = 2e-4
    current_noise_A: float = 0.0
    flux_noise_Wb: float = 0.0
    adc_bits: int = 0                  # 0: no quantisation
    current_range_A: float = 50.0
    flux_range_Wb: float = 0.2
    observer_pole_rad_s: float = 3000.0
    gamma0_bar: float = 1.0
    timeout_s: float = 12e-3
    poles: tuple = (-10000.0, -10000.0, -1500.0)
    f1: tuple = (1.009, -55.9, -19980.0)   # the observer's gas shape (c1, c2 [1/m], c3 [1/m^2])
    seed: int = 0
    force_correction: bool = True      # identified tables: the landing law's acceleration from the force table


@dataclass
class Coil:
    mag: object          # plant magnet: current(gap, lam), force(gap, i), flux(gap, i)
    ctrl: object         # controller's model (SaturableMagnet)
    sign: int            # +1 opener (pulls +x), -1 closer
    position: object = None  # (i, lam_sense) -> gap, or None for the LPM inverse
    obs_model: object = None  # the observer's force model F(gap, i) (the identified lookup table), else ctrl
    lam: float = 0.0     # plant state
    u: float = 0.0       # bridge command [V]
    L_ew: float = 0.0    # end-winding leakage not seen by the flux coil [H]
    R_e: float = 0.0     # eddy-current LPM: coil-referred resistance parallel to the magnetising branch (0: none)
    # flux-coil integrator
    integ_offset: float = 0.0
    integ_t0: float = 0.0

    def gap(self, x):
        return S2 - self.sign * x

    def current(self, x):
        """Magnetising current (what makes flux and force)."""
        return self.mag.current(self.gap(x), self.lam)

    def terminal_current(self, x, i_m=None):
        """Coil terminal current: the magnetising current ``i_m`` (computed if not given) plus the eddy
        branch's (u - R i_m)/(R + R_e)."""
        i = self.mag.current(self.gap(x), self.lam) if i_m is None else i_m
        if self.R_e and self.lam > 0.0:
            i += (self.u - self.mag.R * i) / (self.mag.R + self.R_e)
        return i


def pressure_sequence(spec: str, n: int, seed: int) -> list[float]:
    """EVO gauge pressures [bar] per cycle: 'P', 'random:LO:HI' or 'alternate:LO:HI'."""
    rng = np.random.default_rng(seed)
    parts = str(spec).split(":")
    try:
        if parts[0] == "random" and len(parts) == 3:
            lo, hi = float(parts[1]), float(parts[2])
            if hi < lo:
                raise ValueError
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
        self.t_gas = 0.0  # time since the exhaust valve was commanded open (crank angle of the piston motion)

    def forces(self, x, lam_o, lam_c, P):
        io = self.o.mag.current(S2 - x, lam_o)
        ic = self.c.mag.current(S2 + x, lam_c)
        Fo = self.o.mag.force(S2 - x, io)
        Fc = self.c.mag.force(S2 + x, ic)
        Fg = self.gas.C_gf * max(P - self.gas.p_atm_Pa, 0.0) * self.gas.A_v_m2 if self.gas_on else 0.0
        return io, ic, Fo, Fc, Fg

    def rhs(self, x, v, lo, lc, P, uo, uc, tg=0.0):
        m = self.mech
        io, ic, Fo, Fc, Fg = self.forces(x, lo, lc, P)
        a = (-m.b_N_s_per_m * v - m.k_N_per_m * x + m.F_v_N - Fg + Fo - Fc) / m.m_kg
        if (x >= S2 and a > 0) or (x <= -S2 and a < 0):
            a, v = 0.0, 0.0
        dP = 0.0
        if self.gas_on and P > self.gas.p_atm_Pa:
            g = self.gas
            V, dV = _volume(g, tg)  # fixed head volume, or the piston motion (4.26)-(4.29) when rpm > 0
            dP = (-float(mass_flow(g, P, float(curtain_area(g, x + S2)))) * g.R_g * g.T_K - P * dV) / V
        # flux rates: with an eddy-current branch R_e the terminal voltage drop R i_t includes its current,
        # d(lambda)/dt = (u - R i_m) / (1 + R / R_e)
        do = (uo - self.o.mag.R * io) / (1.0 + self.o.mag.R / self.o.R_e) if self.o.R_e else uo - self.o.mag.R * io
        dc = (uc - self.c.mag.R * ic) / (1.0 + self.c.mag.R / self.c.R_e) if self.c.R_e else uc - self.c.mag.R * ic
        return v, a, do, dc, dP

    def step(self, h, uo, uc):
        """One RK4 step; returns the impact velocity if a stop was hit (else None)."""
        s = (self.x, self.v, self.o.lam, self.c.lam, self.P)
        tg = self.t_gas
        k1 = self.rhs(*s, uo, uc, tg)
        k2 = self.rhs(*[a + h / 2 * b for a, b in zip(s, k1)], uo, uc, tg + h / 2)
        k3 = self.rhs(*[a + h / 2 * b for a, b in zip(s, k2)], uo, uc, tg + h / 2)
        k4 = self.rhs(*[a + h * b for a, b in zip(s, k3)], uo, uc, tg + h)
        self.t_gas = tg + h
        x, v, lo, lc, P = [a + h / 6 * (b1 + 2 * b2 + 2 * b3 + b4) for a, b1, b2, b3, b4 in zip(s, k1, k2, k3, k4)]
        self.o.lam, self.c.lam = max(lo, 0.0), max(lc, 0.0)  # diodes: no negative flux / current
        self.P = max(P, self.gas.p_atm_Pa)
        impact = None
        if x >= S2:
            if v > 0:
                impact = v
            x, v = S2, 0.0
        elif x <= -S2:
            if v < 0:
                impact = -v
            x, v = -S2, 0.0
        self.x, self.v = x, v
        return impact


# ---------------------------------------------------------------------------------------------------------------
# sensing


def _quantise(val, full_scale, bits):
    if bits <= 0:
        return val
    q = 2.0 * full_scale / (1 << bits)
    return round(val / q) * q


def _lpm_gap(ctrl: SaturableMagnet, i, lam):
    """Closed-form position (5.54) from the controller's LPM: g = -ln(1 - lam/psi)/i."""
    g = -math.log1p(-min(max(lam, 0.0) / ctrl.psi, 1 - 1e-12)) / i
    return ctrl.beta / max(g - ctrl.alpha, 1e-9) - ctrl.off


class Observer:
    r"""Nonlinear disturbance observer (5.68)–(5.77) in the landing coil's coordinate y.

    ``z = (ŷ, ŷ', γ̂)``; :math:`m\ddot y = -b\dot y - ky + F_{pre} + F_m - \gamma f_1(y)`.
    Gains place the three error poles at ``-w0`` (``l3 = -w0^3 m / f1(ŷ)``); with
    ``gas=False`` (closing) γ is held at zero and the observer is of order 2.
    Discretised by the trapezoidal (Tustin) rule with one predictor-corrector pass.
    """

    def __init__(self, mech: Mech, F_pre, w0, f1, gamma0=0.0, gas=True, gamma_max=math.inf):
        self.m, self.F_pre, self.w0, self.f1c, self.gas = mech, F_pre, w0, f1, gas
        self.z = [0.0, 0.0, gamma0 if gas else 0.0]
        self.gamma_max = gamma_max

    def f1(self, y):
        if not self.gas:
            return 0.0
        L = y + S2
        c = self.f1c
        return max(c[0] + c[1] * L + c[2] * L * L, 0.0)

    def _rate(self, z, y_meas, Fm, Fm_y):
        m = self.m
        y, v, gam = z
        f1 = self.f1(y)
        acc = (-m.b_N_s_per_m * v - m.k_N_per_m * y + self.F_pre + Fm(y) - gam * f1) / m.m_kg
        if y_meas is None:
            return [v, acc, 0.0]
        e = y_meas - y
        w = self.w0
        l1 = 3 * w - m.b_N_s_per_m / m.m_kg
        # the magnets' stiffness at fixed current enters the error dynamics: compensated in l2
        l2 = 3 * w * w - (m.k_N_per_m - Fm_y) / m.m_kg - l1 * m.b_N_s_per_m / m.m_kg
        l3 = -(w ** 3) * m.m_kg / f1 if (self.gas and f1 > 0.05) else 0.0
        return [v + l1 * e, acc + l2 * e, l3 * e]

    def update(self, dt, y_meas, Fm):
        """One sample: ``Fm(y)`` the net magnet force at position y (the measured currents held)."""
        z0 = self.z
        h = 1e-6
        Fm_y = (Fm(z0[0] + h) - Fm(z0[0] - h)) / (2 * h)
        r0 = self._rate(z0, y_meas, Fm, Fm_y)
        zp = [a + dt * b for a, b in zip(z0, r0)]
        r1 = self._rate(zp, y_meas, Fm, Fm_y)
        z = [a + dt / 2 * (b + c) for a, b, c in zip(z0, r0, r1)]
        z[2] = min(max(z[2], 0.0), self.gamma_max) if self.gas else 0.0
        self.z = z

    def pin(self, y):
        """On the starting stop: the observer's model has no contact force, so hold it at rest there."""
        self.z[0], self.z[1] = y, 0.0


# ---------------------------------------------------------------------------------------------------------------
# feedforward


def _energy_excess(ctrl, mech: Mech, sign, y, yd, gamma, f1, i, v_target):
    """Predicted kinetic energy at the landing point minus ½ m v_target(i)² [J], constant landing current i."""
    ke_target = 0.5 * mech.m_kg * v_target(i) ** 2
    y_lc = S2 - X_LC_GAP
    F_pre = sign * mech.F_v_N
    W = -0.5 * mech.k_N_per_m * (y_lc * y_lc - y * y) + F_pre * (y_lc - y)
    W -= mech.b_N_s_per_m * max(abs(yd), 1.0) * (y_lc - y)
    if gamma > 0.0:
        # gas work: gamma * int f1(x_L) dy, x_L = y + S/2 (opener only), on 9 Simpson-like points
        ys = np.linspace(y, y_lc, 9)
        L = ys + S2
        W -= gamma * float(np.trapezoid(np.clip(f1[0] + f1[1] * L + f1[2] * L * L, 0.0, None), ys))
    W += getattr(ctrl, "lever", 1.0) * (ctrl.coenergy(X_LC_GAP, i) - ctrl.coenergy(S2 - y, i))
    return 0.5 * mech.m_kg * yd * yd + W - ke_target


def feedforward_current(ctrl, mech: Mech, sign, y, yd, gamma, f1, i_min, i_max, v_target):
    """Energy-based feedforward (5.55)–(5.67): (landing-coil current, predicted excess at ``i_min`` [J]).

    The current solves the energy balance to the landing point (bisection on the
    coenergy; ``v_target`` a number or a non-increasing function of the current,
    so the balance stays monotone); if even ``i_min`` predicts too much energy it returns ``i_min``
    and the positive excess, which the releasing coil must take out.
    """
    ke = v_target if callable(v_target) else (lambda i, v=v_target: v)
    ex = _energy_excess(ctrl, mech, sign, y, yd, gamma, f1, i_min, ke)
    if ex >= 0.0:
        return i_min, ex
    if _energy_excess(ctrl, mech, sign, y, yd, gamma, f1, i_max, ke) < 0.0:
        return i_max, ex
    lo, hi = i_min, i_max
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        if _energy_excess(ctrl, mech, sign, y, yd, gamma, f1, mid, ke) < 0.0:
            lo = mid
        else:
            hi = mid
    return hi, ex


def _current_for_force(model, gap, F, i_max):
    """The current at which ``model`` pulls with F at ``gap`` (bisection; i_max if out of reach)."""
    if model.force(gap, i_max) <= F:
        return i_max
    lo, hi = 0.0, i_max
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if model.force(gap, mid) < F else (lo, mid)
    return hi


# ---------------------------------------------------------------------------------------------------------------
# landing laws


def nominal_references(ctrl_magnets, mech: Mech = TABLE_B2_MECH, cfg: SimConfig | None = None) -> dict:
    """SLSQP reference per magnet from the nominal engagement state (Table 5.1 constraints)."""
    cfg = cfg or SimConfig()
    out = {}
    for k, name in enumerate(MAGNETS):
        F_pre = (1 if name == "opener" else -1) * mech.F_v_N
        ref, info = optimise_reference(ctrl_magnets[name], mech, F_pre, S2 - X_LC_GAP, cfg.v_engage_m_per_s[k],
                                       cfg.i_engage_A[k], cfg.t_land_s[k], v_final=cfg.v_final_m_per_s,
                                       v_supply=cfg.supply_V, n_eval=80)
        out[name] = (ref, info)
    return out


class _Corrected:
    """Nominal optimised reference plus a quintic that removes the engagement-state mismatch by the seat."""

    def __init__(self, nominal: Reference, y0, v0, a0):
        self.n = nominal
        self.tf = nominal.tf
        r0 = nominal(0.0)
        self.d = quintic(y0 - r0[0], v0 - r0[1], a0 - r0[2], 0.0, 0.0, 0.0, self.tf)

    def __call__(self, t):
        a, b = self.n(t), self.d(t)
        return (a[0] + b[0], a[1] + b[1], a[2] + b[2], a[3] + b[3])


class FlatnessLanding:
    name = "flatness"

    def __init__(self, ctrl, mech, F_pre, cfg: SimConfig, nominal: Reference | None):
        self.ctrl, self.mech, self.F_pre, self.cfg = ctrl, mech, F_pre, cfg
        self.K = gains(cfg.poles)
        self.nominal = nominal

    def start(self, y, yd, lam, F_d):
        m = self.mech
        F, _, _, _ = _F_y_lam(self.ctrl, y, lam)
        a0 = (F - m.b_N_s_per_m * yd - m.k_N_per_m * y + self.F_pre - F_d) / m.m_kg
        if self.nominal is not None:
            self.ref = _Corrected(self.nominal, y, yd, a0)
        else:
            self.ref = quintic(y, yd, a0, S2, self.cfg.v_final_m_per_s, 0.0, self.cfg.t_land_s[0])
        self.tf = self.ref.tf

    def voltage(self, t, y, yd, lam, i, F_d):
        u, _ = control_voltage(self.ctrl, self.mech, self.F_pre, y, yd, max(lam, 1e-9), self.ref(t), F_d, 0.0, self.K)
        return 0.0 if math.isnan(u) else u


class PILanding(FlatnessLanding):
    """Position PI on top of the flat-map current of the reference, with a proportional current loop
    (bandwidth ``w_c``) through the controller model's incremental inductance (Sec. 5.4.4)."""

    name = "pi"

    def __init__(self, *a, kp_A_per_m=4000.0, ki_A_per_m_s=2.0e6, w_c=8000.0, **k):
        super().__init__(*a, **k)
        self.kp, self.ki, self.wc = kp_A_per_m, ki_A_per_m_s, w_c

    def start(self, *a):
        super().start(*a)
        self.integ, self.t_prev = 0.0, 0.0

    def voltage(self, t, y, yd, lam, i, F_d):
        r = self.ref(t)
        i_ref, _, v_ref = flat_states(self.ctrl, self.mech, self.F_pre, r, F_d)
        e = r[0] - y
        self.integ += e * (t - self.t_prev)
        self.t_prev = t
        i_cmd = max(i_ref + self.kp * e + self.ki * self.integ, 0.0)
        c = self.ctrl
        gap = S2 - y
        g = c.g(gap)
        L = c.psi * g * math.exp(-i * g)
        v_ff = v_ref if math.isfinite(v_ref) else 0.0
        return v_ff + c.R * (i - i_ref) + L * self.wc * (i_cmd - i)


class LTILanding(FlatnessLanding):
    """State feedback on (y, y', i) about the reference's flat states, the gain placed on the model
    linearised at x_e = 3.25 mm (gap 0.75 mm) at its equilibrium current (Sec. 5.4.2–5.4.3).
    ``linear=True`` uses the unsaturated limit of the LPM, lambda = psi (beta/(kappa - x) + alpha) i."""

    def __init__(self, *a, linear=False, **k):
        super().__init__(*a, **k)
        self.linear = linear
        self.name = "lti-linear" if linear else "lti-saturable"
        self.Kx = self._gain()

    def _model(self, gap, i):
        c = self.ctrl
        if self.linear:
            g, gp = c.g(gap), c.gp(gap)
            # lambda = psi g i: F = psi gp i^2 / 2, dlam/di = psi g, dlam/dy = psi gp i
            return 0.5 * c.psi * gp * i * i, c.psi * g, c.psi * gp * i
        g, gp = c.g(gap), c.gp(gap)
        e = math.exp(-i * g)
        return c.force(gap, i), c.psi * g * e, c.psi * i * gp * e

    def _gain(self):
        m = self.mech
        gap_e = S2 - 3.25e-3
        y_e = 3.25e-3
        F_need = m.k_N_per_m * y_e - self.F_pre
        lo, hi = 0.0, 60.0
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if self._model(gap_e, mid)[0] < F_need else (lo, mid)
        i_e = 0.5 * (lo + hi)
        h = 1e-7
        F0, Li, Ly = self._model(gap_e, i_e)
        F_y = (self._model(gap_e - h, i_e)[0] - self._model(gap_e + h, i_e)[0]) / (2 * h)
        F_i = (self._model(gap_e, i_e + 1e-5)[0] - self._model(gap_e, i_e - 1e-5)[0]) / 2e-5
        A = np.array([[0, 1, 0], [(-m.k_N_per_m + F_y) / m.m_kg, -m.b_N_s_per_m / m.m_kg, F_i / m.m_kg],
                      [0, -Ly / Li, -self.ctrl.R / Li]])
        B = np.array([0.0, 0.0, 1.0 / Li])
        # Ackermann (single input; repeated poles are fine)
        Cm = np.column_stack([B, A @ B, A @ A @ B])
        coeffs = np.poly(np.array(self.cfg.poles))
        phi = A @ A @ A + coeffs[1] * A @ A + coeffs[2] * A + coeffs[3] * np.eye(3)
        return np.array([0.0, 0.0, 1.0]) @ np.linalg.solve(Cm, phi)

    def voltage(self, t, y, yd, lam, i, F_d):
        r = self.ref(t)
        gap = S2 - r[0]
        m = self.mech
        F_req = m.m_kg * r[2] + m.b_N_s_per_m * r[1] + m.k_N_per_m * r[0] - self.F_pre + F_d
        lo, hi = 0.0, 60.0
        if F_req > 0:
            for _ in range(40):
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if self._model(gap, mid)[0] < F_req else (lo, mid)
        i_ref = 0.5 * (lo + hi) if F_req > 0 else 0.0
        _, Li, Ly = self._model(gap, max(i_ref, 1e-6))
        # feedforward voltage of the model along the reference (di/dt by a small difference)
        r2 = self.ref(t + 1e-6)
        F2 = m.m_kg * r2[2] + m.b_N_s_per_m * r2[1] + m.k_N_per_m * r2[0] - self.F_pre + F_d
        lo2, hi2 = 0.0, 60.0
        if F2 > 0:
            for _ in range(40):
                mid = 0.5 * (lo2 + hi2)
                lo2, hi2 = (mid, hi2) if self._model(S2 - r2[0], mid)[0] < F2 else (lo2, mid)
        i2 = 0.5 * (lo2 + hi2) if F2 > 0 else 0.0
        v_ff = self.ctrl.R * i_ref + Li * (i2 - i_ref) / 1e-6 + Ly * r[1]
        dx = np.array([y - r[0], yd - r[1], i - i_ref])
        return v_ff - float(self.Kx @ dx)


def _landing_law(kind, ctrl, mech, F_pre, cfg, nominal):
    if kind == "flatness":
        return FlatnessLanding(ctrl, mech, F_pre, cfg, nominal)
    if kind == "pi":
        return PILanding(ctrl, mech, F_pre, cfg, nominal)
    if kind in ("lti-linear", "lti-saturable"):
        return LTILanding(ctrl, mech, F_pre, cfg, nominal, linear=(kind == "lti-linear"))
    raise ValueError(f"controller {kind!r}: choose one of {', '.join(CONTROLLERS)}")


def land_from(plant_mag, ctrl_mag, magnet, y0, v0, i0, cfg: SimConfig | None = None, mech: Mech = TABLE_B2_MECH,
              plant_mech: Mech | None = None, nominal: Reference | None = None, t_end_s=6e-3):
    """Landing law alone from a full-state engagement (Sec. 5.4.6 study).

    Returns (impact velocity or None if the armature never seats, peak current, closest gap [m])."""
    cfg = cfg or SimConfig()
    sign = 1 if magnet == "opener" else -1
    F_pre = sign * mech.F_v_N
    land = Coil(plant_mag, ctrl_mag, sign)
    other = Coil(SaturableMagnet(ctrl_mag.p, ctrl_mag.R), ctrl_mag, -sign)
    o, c = (land, other) if sign > 0 else (other, land)
    plant = _Plant(plant_mech or mech, o, c, GasParams())
    plant.x, plant.v = sign * y0, sign * v0
    land.lam = plant_mag.flux(S2 - y0, i0)
    law = _landing_law(cfg.controller, ctrl_mag, mech, F_pre, cfg, nominal)
    law.start(y0, v0, land.lam, 0.0)
    dt, h = cfg.dt_control_s, cfg.dt_control_s / cfg.substeps
    t, peak, V, y_max = 0.0, 0.0, cfg.supply_V, y0
    while t < t_end_s:
        i = land.current(plant.x)
        peak = max(peak, i)
        u = law.voltage(t, sign * plant.x, sign * plant.v, land.lam, i, 0.0)
        land.u = min(max(u, -V), V)
        if land.u < 0 and land.lam <= 0.0:
            land.u = 0.0
        if i >= cfg.i_limit_A:
            land.u = min(land.u, 0.0) if i < 1.02 * cfg.i_limit_A else -V
        for _ in range(cfg.substeps):
            r = plant.step(h, o.u, c.u)
            y_max = max(y_max, sign * plant.x)
            if r is not None and sign * plant.x >= S2:
                return r, peak, 0.0
        t += dt
    return None, peak, S2 - y_max


# ---------------------------------------------------------------------------------------------------------------
# the cycle simulation


def _hold(i, u_prev, cfg):
    if i < cfg.i_hold_A - cfg.hold_band_A:
        return cfg.supply_V
    if i > cfg.i_hold_A + cfg.hold_band_A:
        return 0.0
    return u_prev


class _Sim:
    def __init__(self, plant_magnets, ctrl_magnets, cfg, mech, plant_mech, gas, positions, trace, nominal,
                 eddy_R_ohm=None):
        self.cfg, self.mech, self.gas = cfg, mech, gas
        self.o = Coil(plant_magnets["opener"], ctrl_magnets["opener"], +1, positions.get("opener"),
                      getattr(positions.get("opener"), "force_model", None))
        self.c = Coil(plant_magnets["closer"], ctrl_magnets["closer"], -1, positions.get("closer"),
                      getattr(positions.get("closer"), "force_model", None))
        for coil, name in ((self.o, "opener"), (self.c, "closer")):
            coil.L_ew = getattr(coil.mag, "L_ew", 0.0)
            coil.R_e = float((eddy_R_ohm or {}).get(name) or 0.0)
        self.plant = _Plant(plant_mech or mech, self.o, self.c, gas)
        self.rng = np.random.default_rng(cfg.seed)
        self.t = 0.0
        self.tr = {k: [] for k in ("t", "x", "v", "io", "ic", "uo", "uc", "P", "mode", "x_est", "v_est")} if trace else None
        self.nominal = nominal
        self.laws = {s: _landing_law(cfg.controller, coil.ctrl, mech, s * mech.F_v_N, cfg,
                                     nominal.get("opener" if s > 0 else "closer") if nominal else None)
                     for s, coil in ((1, self.o), (-1, self.c))}
        # start seated on the closer, holding at 4 A, integrators reset there
        self.plant.x = -S2
        self.c.lam = self.c.mag.flux(0.0, cfg.i_hold_A)
        self._reset(self.c, self._seated_flux(self.c, cfg.i_hold_A))
        self._reset(self.o, 0.0)

    # sensors ------------------------------------------------------------------------------------------------
    def _sensed(self, coil, i):
        """The flux the sensing coil links (scaled to N_ec): the plant's own table if it has one."""
        if hasattr(coil.mag, "sense"):
            return coil.mag.sense(coil.gap(self.plant.x), i)
        return coil.lam - coil.L_ew * i

    def _seated_flux(self, coil, i):
        """The controller's belief of the sensed flux when seated at current i: the lookup table when the
        model has one (the same tables that give the position), else its LPM."""
        if coil.position is not None:
            return coil.mag.sense(0.0, i) if hasattr(coil.mag, "sense") else coil.mag.flux(0.0, i) - coil.L_ew * i
        return coil.ctrl.flux(0.0, i)

    def _reset(self, coil, believed):
        """Flux integrator reset: from now on it reads ``believed`` plus the change of the true flux."""
        coil.integ_offset = believed - self._sensed(coil, coil.current(self.plant.x))
        coil.integ_t0 = self.t

    def _meas(self, coil):
        cfg = self.cfg
        i_m = coil.current(self.plant.x)
        lam_s = self._sensed(coil, i_m)
        i = coil.terminal_current(self.plant.x, i_m)  # what the Hall sensor sees
        if cfg.sensing == "ideal":
            return i_m, lam_s
        i_m = i + (self.rng.normal(0.0, cfg.current_noise_A) if cfg.current_noise_A else 0.0)
        lam_m = lam_s + coil.integ_offset + cfg.flux_drift_Wb_per_s * (self.t - coil.integ_t0)
        if cfg.flux_noise_Wb:
            lam_m += self.rng.normal(0.0, cfg.flux_noise_Wb)
        i_q = _quantise(i_m, cfg.current_range_A, cfg.adc_bits)
        if coil.R_e:  # the identified eddy-current LPM: magnetising current from the terminal one and the command
            R = coil.ctrl.R
            i_q = max((i_q * (R + coil.R_e) - coil.u) / coil.R_e, 0.0)
        return i_q, _quantise(lam_m, cfg.flux_range_Wb, cfg.adc_bits)

    def _gap_from(self, coil, i, lam):
        """Flux-based gap of one coil, or None outside the position table (current range, far edge)."""
        if coil.position is not None:
            g = coil.position(i, lam)
            lo, hi, g_max = getattr(coil.position, "range", (0.0, math.inf, math.inf))
            if not (lo <= i <= hi) or g >= 0.98 * g_max:
                return None
            return min(max(g, 0.0), STROKE_M)
        return min(max(_lpm_gap(coil.ctrl, i, lam), 0.0), STROKE_M)

    def _record(self, mode, y_est=None, sign=1, v_est=None):
        tr = self.tr
        if tr is None:
            return
        p = self.plant
        tr["t"].append(self.t)
        tr["x"].append(p.x)
        tr["v"].append(p.v)
        tr["io"].append(self.o.current(p.x))
        tr["ic"].append(self.c.current(p.x))
        tr["uo"].append(self.o.u)
        tr["uc"].append(self.c.u)
        tr["P"].append(p.P)
        tr["mode"].append(mode)
        tr["x_est"].append(np.nan if y_est is None else sign * y_est)
        tr["v_est"].append(np.nan if v_est is None else sign * v_est)

    def _advance(self, energy=None):
        cfg, p = self.cfg, self.plant
        h = cfg.dt_control_s / cfg.substeps
        impact = None
        for coil in (self.o, self.c):
            i = coil.current(p.x)
            if i >= cfg.i_limit_A:  # current limit (chopper): no more supply; reverse if it still rises
                coil.u = min(coil.u, 0.0) if i < 1.02 * cfg.i_limit_A else -cfg.supply_V
        e = 0.0
        for _ in range(cfg.substeps):
            e += h * (self.o.u * self.o.terminal_current(p.x) + self.c.u * self.c.terminal_current(p.x))
            r = p.step(h, self.o.u, self.c.u)
            if r is not None:
                impact = r if impact is None else max(impact, r)
        self.t += cfg.dt_control_s
        return impact, e

    def _force_error(self, land, other, y, lam, i_l, i_o):
        """Force the landing law treats as a known disturbance: the releasing coil's pull and, when the
        model has identified force tables, how much the law's LPM force F(y, lambda) exceeds the table's
        F(y, i) at the measured current — so the acceleration the law predicts is the table's, while its
        flat maps and derivatives stay the LPM's.  (With the earlier uniform-gap, 1 A-step tables this
        correction made the landings worse: their own force error near the poles was 5-6 %.)"""
        om = other.obs_model or other.ctrl
        F = om.force(S2 + y, i_o)
        if land.obs_model is not None and self.cfg.force_correction:
            F += _F_y_lam(land.ctrl, y, lam)[0] - land.obs_model.force(S2 - y, i_l)
        return F

    # phases -------------------------------------------------------------------------------------------------
    def hold(self, coil, other, duration):
        cfg = self.cfg
        t_end = self.t + duration
        other.u = 0.0
        while self.t < t_end - 1e-12:
            i, _ = self._meas(coil)
            coil.u = _hold(i, coil.u, cfg)
            self._advance()
            self._record("hold")

    def initialise(self, i_pulse_A=10.0, max_s=0.15):
        """Initialisation swing (Fig. 5.2): from rest at the spring equilibrium, alternate closer and
        opener pulses, each half a natural period long and current-regulated at ``i_pulse_A``, so the
        armature swings up in resonance; once the closer senses it within the landing gap the closer
        keeps pulling until it is seated, then holds (4 A).  Returns a record of the swing."""
        cfg, p, m = self.cfg, self.plant, self.mech
        V = cfg.supply_V
        p.x, p.v = m.F_v_N / m.k_N_per_m, 0.0
        self.o.lam = self.c.lam = 0.0
        self._reset(self.o, 0.0)
        self._reset(self.c, 0.0)
        half = math.pi * math.sqrt(m.m_kg / m.k_N_per_m)
        t0, catching, t_seat, impact = self.t, False, None, None
        while self.t - t0 < max_s:
            n_half = int((self.t - t0) / half)
            on, off = (self.c, self.o) if (catching or n_half % 2 == 0) else (self.o, self.c)
            i_on, lam_on = self._meas(on)
            on.u = V if i_on < i_pulse_A else 0.0
            off.u = -V if off.lam > 0.0 else 0.0
            if off.lam <= 0.0:
                self._reset(off, 0.0)
            if on is self.c and not catching and i_on >= cfg.i_sense_min_A:
                gap = (S2 + p.x) if cfg.sensing == "ideal" else self._gap_from(self.c, i_on, lam_on)
                catching = gap is not None and gap <= X_LC_GAP
            imp, _ = self._advance()
            if imp is not None and p.x <= -S2:
                impact = imp if impact is None else max(impact, imp)
                catching = True
            seated = p.x <= -S2 and p.v == 0.0
            t_seat = (t_seat if t_seat is not None else self.t) if (catching and seated) else None
            self._record("init")
            if t_seat is not None and self.t - t_seat >= cfg.settle_s:
                break
        done = t_seat is not None and p.x <= -S2
        if done:
            self._reset(self.c, self._seated_flux(self.c, self._meas(self.c)[0]))
        return {"initialised": bool(done), "time_s": self.t - t0, "half_periods": int((self.t - t0) / half) + 1,
                "impact_velocity_m_per_s": impact}

    def transition(self, land: Coil, other: Coil, p_bar):
        cfg, mech, p, gas = self.cfg, self.mech, self.plant, self.gas
        sign = land.sign
        k = 0 if sign > 0 else 1
        F_pre = sign * mech.F_v_N
        V = cfg.supply_V
        dt = cfg.dt_control_s
        t_cmd = self.t
        opening = sign > 0
        if opening:
            p.gas_on = True
            p.P = gas.p_atm_Pa + p_bar * 1e5
            p.t_gas = 0.0
        gam_unit = gas.C_gf * 1e5 * gas.A_v_m2  # gamma of 1 bar
        obs = Observer(mech, F_pre, cfg.observer_pole_rad_s, cfg.f1, cfg.gamma0_bar * gam_unit, gas=opening,
                       gamma_max=10 * gam_unit)
        obs.pin(-S2)
        self._reset(land, 0.0)  # the landing coil carries no current when its stroke starts
        law = self.laws[sign]
        mode = "release"
        other.u = -V
        land.u = 0.0
        i_ff, brake, i_brake = cfg.i_engage_A[k], False, 0.0
        impacts, t_first, t98a, t98b, t_land0 = [], None, None, None, None
        peak, energy, moved, t_moved = 0.0, 0.0, False, None
        vt_i, vt_v = zip(*cfg.v_engage_vs_i[k])
        v_target = lambda i: float(np.interp(i, vt_i, vt_v))  # noqa: E731
        landed = False
        n = 0
        while self.t - t_cmd < cfg.timeout_s:
            i_l, lam_l = self._meas(land)
            i_o, lam_o = self._meas(other)
            # position measurement: from the coil nearest the armature among those with enough current
            if cfg.sensing == "ideal":
                y_meas = sign * p.x
            else:
                y_meas, best = None, math.inf
                for coil, i_m, lam_m, s_ in ((land, i_l, lam_l, 1), (other, i_o, lam_o, -1)):
                    if i_m >= cfg.i_sense_min_A:
                        g_est = self._gap_from(coil, i_m, lam_m)
                        if g_est is not None and g_est < best:
                            best, y_meas = g_est, s_ * (S2 - g_est)
            if other.u < 0 and i_o <= 0.0:
                self._reset(other, 0.0)
            # observer
            lc, oc = land.obs_model or land.ctrl, other.obs_model or other.ctrl
            Fm = lambda yy, lc=lc, oc=oc, a=i_l, b=i_o: lc.force(S2 - yy, a) - oc.force(S2 + yy, b)  # noqa: E731
            if not moved and (y_meas is None or y_meas <= -S2 + 50e-6):
                obs.pin(-S2)  # still on the starting stop (or not yet measurable there)
            else:
                if not moved:
                    moved, t_moved = True, self.t
                obs.update(dt, y_meas, Fm)
            if cfg.sensing == "ideal":
                y, yd = sign * p.x, sign * p.v
            else:
                y, yd = obs.z[0], obs.z[1]
            gam = obs.z[2]
            F_gas = gam * obs.f1(y)
            # releasing coil: discharge at -V, or free-wheel to brake while the energy is in excess
            if mode == "feedforward" and brake and moved and i_o < i_brake and S2 + y < cfg.brake_range_m:
                other.u = 0.0
            else:
                other.u = -V if other.lam > 0.0 else 0.0
            # landing coil
            if mode in ("release", "feedforward"):
                mode = "feedforward"
                if n % 5 == 0:
                    i_ff, excess = feedforward_current(land.obs_model or land.ctrl, mech, sign, y, yd,
                                                       gam if opening else 0.0,
                                                       cfg.f1, cfg.i_engage_A[k], cfg.i_limit_A, v_target)
                    brake = cfg.brake and excess > 0.0 and t_moved is not None and \
                        self.t - t_moved >= cfg.brake_after_s
                    if brake:
                        # the pull that takes the excess out before the releasing coil is 3 mm away
                        gap_o = S2 + y
                        F_brake = excess / max(cfg.brake_range_m - gap_o, 0.2e-3)
                        i_brake = _current_for_force(other.obs_model or other.ctrl, gap_o, F_brake, cfg.i_limit_A)
                land.u = V if i_l < i_ff else 0.0
                if S2 - y <= X_LC_GAP and (y_meas is not None or cfg.sensing == "ideal"):
                    mode = "landing"
                    F_d = F_gas + self._force_error(land, other, y, lam_l, i_l, i_o)
                    law.start(y, yd, lam_l, F_d)
                    t_land0 = self.t
            if mode == "landing":
                F_d = F_gas + self._force_error(land, other, y, lam_l, i_l, i_o)
                tl = self.t - t_land0
                land.u = min(max(law.voltage(tl, y, yd, lam_l, i_l, F_d), -V), V)
                # seated by the estimate (within 5 um), or long past the reference: hold.  Until then the law
                # keeps tracking the reference's end point (y = S/2 at the seating velocity)
                if (tl > law.tf and y >= S2 - 5e-6) or tl > law.tf + 2e-3:
                    mode = "hold"
            elif mode == "hold":
                land.u = _hold(i_l, land.u, cfg)
            if land.u < 0 and land.lam <= 0.0:
                land.u = 0.0
            imp, e = self._advance()
            energy += e
            n += 1
            i_now = land.current(p.x)
            peak = max(peak, i_now, other.current(p.x))
            yy = sign * p.x
            if t98a is None and yy > -X98:
                t98a = self.t
            if t98b is None and yy >= X98:
                t98b = self.t
            if imp is not None and yy >= S2:
                impacts.append(imp)
                if t_first is None:
                    t_first = self.t
            self._record(mode, y if cfg.sensing != "ideal" else None, sign, yd if cfg.sensing != "ideal" else None)
            if t_first is not None and self.t - t_first >= cfg.settle_s:
                landed = yy >= S2 and p.v == 0.0
                break
        rec = {
            "impact_velocity_m_per_s": float(max(impacts)) if impacts else None,
            "first_impact_velocity_m_per_s": float(impacts[0]) if impacts else None,
            "impacts": len(impacts),
            "transition_command_s": (t_first - t_cmd) if t_first is not None else None,
            "transition_98_s": (t98b - t98a) if (t98a is not None and t98b is not None) else None,
            "energy_J": float(energy), "peak_current_A": float(peak), "landed": bool(landed),
            "gas_estimate_bar": obs.z[2] / gam_unit if opening else None,
        }
        if not landed:
            # a failed stroke is recorded as such; put the armature on the target side so the next stroke runs
            p.x, p.v = sign * S2, 0.0
            land.lam = land.mag.flux(0.0, cfg.i_hold_A)
            other.lam = 0.0
            self._reset(land, self._seated_flux(land, cfg.i_hold_A))
        p.gas_on = False
        p.P = gas.p_atm_Pa
        # hold from here: the controller's integrator reset at the hold (the thesis resets at holds)
        self._reset(land, self._seated_flux(land, self._meas(land)[0]))
        return rec


def simulate_cycles(plant_magnets, ctrl_magnets, pressures_bar, cfg: SimConfig | None = None,
                    mech: Mech = TABLE_B2_MECH, plant_mech: Mech | None = None, gas: GasParams | None = None,
                    positions: dict | None = None, nominal: dict | None = None, trace=False, progress=None,
                    initialise=False, eddy_R_ohm: dict | None = None):
    """Run one open-close cycle per entry of ``pressures_bar`` (EVO gauge pressure [bar]).

    ``initialise``: start from rest at the spring equilibrium and swing the armature closed first
    (its record is the first cycle's ``initialisation``).  ``eddy_R_ohm``: per magnet the eddy-current
    LPM's parallel resistance in the plant (issue 4's identification), or None.

    ``nominal``: the SLSQP references from :func:`nominal_references` (computed here if None);
    ``positions``: per magnet a function (i, lam_sense) -> gap (the position table), else the LPM inverse.
    Returns (per-cycle records, trace dict or None).
    """
    cfg = cfg or SimConfig()
    if cfg.controller not in CONTROLLERS:
        raise ValueError(f"controller {cfg.controller!r}: choose one of {', '.join(CONTROLLERS)}")
    if cfg.sensing not in SENSING:
        raise ValueError(f"sensing {cfg.sensing!r}: choose one of {', '.join(SENSING)}")
    if nominal is None:
        nominal = {k: v[0] for k, v in nominal_references(ctrl_magnets, mech, cfg).items()}
    sim = _Sim(plant_magnets, ctrl_magnets, cfg, mech, plant_mech, gas or GasParams(), positions or {}, trace,
               nominal, eddy_R_ohm)
    cycles = []
    init = sim.initialise() if initialise else None
    for n, p_bar in enumerate(pressures_bar):
        rec = {"cycle": n, "evo_bar": float(p_bar)}
        if n == 0 and init is not None:
            rec["initialisation"] = init
        sim.hold(sim.c, sim.o, cfg.hold_s)
        rec["open"] = sim.transition(sim.o, sim.c, p_bar)
        sim.hold(sim.o, sim.c, cfg.hold_s)
        rec["close"] = sim.transition(sim.c, sim.o, 0.0)
        cycles.append(rec)
        if progress is not None:
            progress(n)
    return cycles, sim.tr


def _stats(vals):
    v = np.array([a for a in vals if a is not None], float)
    if v.size == 0:
        return {"mean": None, "std": None, "p95": None, "max": None}
    return {"mean": float(v.mean()), "std": float(v.std()), "p95": float(np.percentile(v, 95)),
            "max": float(v.max())}


def summarise(cycles) -> dict:
    """Per magnet: {quantity: {mean, std, p95, max}} and the landed fraction."""
    out = {}
    for direction, magnet in (("open", "opener"), ("close", "closer")):
        rows = [c[direction] for c in cycles]
        out[magnet] = {k: _stats([r[k] for r in rows]) for k in ("impact_velocity_m_per_s", "transition_command_s",
                                                                 "transition_98_s", "energy_J", "peak_current_A")}
        out[magnet]["landed_fraction"] = float(np.mean([r["landed"] for r in rows])) if rows else 0.0
        out[magnet]["failed_cycles"] = [c["cycle"] for c in cycles if not c[direction]["landed"]]
    return out
