r"""Landing laws from the landing gap x_lc = 1.5 mm to the seat (docs/theory.md §10, Sec. 5.4).

``profile`` (beyond the thesis: a velocity reference as a function of the gap with a PI
velocity loop and a force loop on the flux-driven model, :class:`ProfileLanding`),
``flatness`` (``clapper_control.flatness``: the SLSQP-optimised nominal trajectory of Table 5.1 plus a
quintic correction that matches the engagement state and vanishes at the seat), ``pi`` (position
PI on the flat-map current with a proportional current loop, Sec. 5.4.4) and ``lti-linear`` /
``lti-saturable`` (state feedback about the reference on the model linearised at x_e = 3.25 mm,
same poles, Sec. 5.4.2-5.4.3).

Beyond the thesis, the flatness and LTI laws carry **integral action**: a force bias
:math:`F_I`, :math:`\dot F_I = K_I\,(y_{ref} - y)` (``SimConfig.integral_gain_N_per_m_s``, clipped at
``integral_limit_N``, frozen while the bridge saturates in its direction), added to the known
disturbance.  It removes the steady tracking error a wrong spring, preload or force model leaves
(the thesis reports a 0.05 mm bias with a 10 % stiffer spring), and after the reference's end it keeps
pulling toward the seat.  :meth:`FlatnessLanding.replan` starts a new gentle approach from the present
state when the armature is still not seated.
"""

from __future__ import annotations

import copy
import hashlib
import math
import pickle
from collections import OrderedDict
from typing import Protocol, runtime_checkable

import numpy as np

from lpm.magnets import MagnetModel
from lpm.mechanics import TABLE_B2, MechParams
from lpm.numerics import bisect
from lpm.published import HALF_STROKE_M, LANDING_GAP_M, MAGNETS

from .config import CONTROLLERS, LawSettings, ReferenceSettings, SimConfig
from .flatness import Reference, control_voltage, flat_states, force_derivatives, gains, optimise_reference, quintic
from .profile_kernel import profile_kernel

__all__ = ["NOMINAL_REFERENCE_LAWS", "nominal_references", "CorrectedReference", "FlatnessLanding", "ProfileLanding",
           "PILanding", "LTILanding", "LandingLaw", "landing_law"]


#: Nominal references already optimised in this process: inputs digest -> result (see nominal_references).
_NOMINAL_MEMO: OrderedDict = OrderedDict()
NOMINAL_MEMO_SIZE = 32
#: Memo hits and misses of this process (tests and benchmarks read them).
nominal_memo_stats = {"hits": 0, "misses": 0}


def _nominal_key(ctrl_magnets, mech, ref: ReferenceSettings) -> str | None:
    """Digest of everything the nominal references depend on, or None if the inputs do not pickle."""
    parts = (ctrl_magnets, mech, ref)
    try:
        return hashlib.sha256(pickle.dumps(parts, protocol=pickle.HIGHEST_PROTOCOL)).hexdigest()
    except Exception:  # whatever stops pickling (a closure, a C handle, a custom reducer): no memo, no error
        return None


def nominal_references(ctrl_magnets: dict, mech: MechParams = TABLE_B2, ref: ReferenceSettings | None = None) -> dict:
    """SLSQP reference per magnet from the nominal engagement state (Table 5.1 constraints).

    The optimisation is a deterministic function of the controller's magnets, the mechanics and the landing
    settings (~0.4 s per call); a process that simulates the same controller again (a parameter study, the
    test suite: 37 of its 42 calls had inputs seen before) gets a copy of the first result.  The key is a
    digest of the pickled inputs, so equal bytes mean equal inputs; inputs that do not pickle are computed
    every time.
    """
    ref = ref or SimConfig().reference
    key = _nominal_key(ctrl_magnets, mech, ref)
    if key is not None and key in _NOMINAL_MEMO:
        _NOMINAL_MEMO.move_to_end(key)
        nominal_memo_stats["hits"] += 1
        return copy.deepcopy(_NOMINAL_MEMO[key])
    nominal_memo_stats["misses"] += 1
    out = {}
    for name in MAGNETS:
        F_pre = (1 if name == "opener" else -1) * mech.F_v_N
        ms = ref.magnet(name)
        out[name] = optimise_reference(ctrl_magnets[name], mech, F_pre, HALF_STROKE_M - LANDING_GAP_M,
                                       ms.v_engage_m_per_s, ms.i_engage_A, ms.t_land_s, v_final=ref.v_final_m_per_s,
                                       v_supply=ref.supply_V * ref.voltage_fraction, n_eval=80,
                                       y_end=HALF_STROKE_M + ref.overtravel_m)
    if key is not None:
        _NOMINAL_MEMO[key] = copy.deepcopy(out)
        while len(_NOMINAL_MEMO) > NOMINAL_MEMO_SIZE:
            _NOMINAL_MEMO.popitem(last=False)
    return out


class CorrectedReference:
    """Nominal optimised reference plus a quintic that removes the engagement-state mismatch by the seat."""

    def __init__(self, nominal: Reference, y0: float, v0: float, a0: float):
        self.n = nominal
        self.tf = nominal.tf
        r0 = nominal(0.0)
        self.d = quintic(y0 - r0[0], v0 - r0[1], a0 - r0[2], 0.0, 0.0, 0.0, self.tf)

    def __call__(self, t):
        """(y, dy/dt, d2y/dt2, d3y/dt3) of the corrected reference at ``t`` [s]."""
        a, b = self.n(t), self.d(t)
        return (a[0] + b[0], a[1] + b[1], a[2] + b[2], a[3] + b[3])


class FlatnessLanding:
    """Flatness-based landing law (5.23)-(5.32), re-derived energy-consistently (``clapper_control.flatness``).

    ``start`` at engagement builds the reference (the nominal SLSQP trajectory plus a quintic
    correction that matches the engagement state); ``voltage`` is the exact-linearising law.
    """

    name = "flatness"

    def __init__(self, ctrl: MagnetModel, mech: MechParams, F_pre: float, settings: LawSettings,
                 nominal: Reference | None, t_land_s: float):
        self.ctrl, self.mech, self.F_pre, self.settings = ctrl, mech, F_pre, settings
        self.K = gains(settings.poles)
        self.nominal = nominal
        self.t_land_s = t_land_s
        self.tf = t_land_s  # the planned landing time; start() sets the reference's

    def with_mech(self, mech: MechParams) -> FlatnessLanding:
        """Return this law with the controller's mechanics ``mech`` (an estimated spring): a new value.

        The law's design that depends on the mechanics at construction (the LTI gain) is kept: it was
        placed on the nominal model.
        """
        new = copy.copy(self)
        new.mech = mech
        return new

    def _acceleration(self, y, yd, lam, F_d):
        m = self.mech
        F, _, _, _ = force_derivatives(self.ctrl, y, lam)
        return (F - m.b_N_s_per_m * yd - m.k_N_per_m * y + self.F_pre - F_d) / m.m_kg

    def start(self, y: float, yd: float, lam: float, F_d: float):
        """Engage at y [m], dy/dt [m/s], lambda [Wb] with the known disturbance ``F_d`` [N]."""
        a0 = self._acceleration(y, yd, lam, F_d)
        if self.nominal is not None:
            self.ref = CorrectedReference(self.nominal, y, yd, a0)
        else:
            st = self.settings
            self.ref = quintic(y, yd, a0, HALF_STROKE_M + st.overtravel_m, st.v_final_m_per_s, 0.0,
                               self.t_land_s)
        self.tf = self.ref.tf
        self.F_I, self.t_prev = 0.0, 0.0

    def replan(self, y: float, yd: float, lam: float, F_d: float, t_span: float):
        """Plan a new gentle approach from the present state: a quintic to the seat at the seating velocity.

        The integral force is kept (it is what the model lacked); time restarts at 0.
        """
        a0 = self._acceleration(y, yd, lam, F_d + self.F_I)
        st = self.settings
        self.ref = quintic(y, yd, a0, HALF_STROKE_M + st.overtravel_m, st.v_final_m_per_s, 0.0, t_span)
        self.tf = t_span
        self.t_prev = 0.0

    def _integral_step(self, t, y, y_ref):
        """Advance the integral force F_I by the tracking error y_ref - y; returns (F_I before, F_I after, error).

        ``y`` is the *measured* position when there is one: the observer's estimate carries the model's bias.
        """
        old = self.F_I
        if not self.settings.integral:
            return old, old, 0.0
        e = y_ref - y
        dt = max(t - self.t_prev, 0.0)
        self.t_prev = t
        lim = self.settings.integral_limit_N
        self.F_I = min(max(old + self.settings.integral_gain_N_per_m_s * e * dt, -lim), lim)
        return old, self.F_I, e

    def voltage(self, t: float, y: float, yd: float, lam: float, i: float, F_d: float, y_meas: float | None = None):
        """Coil voltage command [V] at time ``t`` [s] after engagement (with the integral force on F_d)."""
        r = self.ref(t)  # once per sample: each evaluation is eight spline calls
        old, new, e = self._integral_step(t, y if y_meas is None else y_meas, r[0])
        u, _ = control_voltage(self.ctrl, self.mech, self.F_pre, y, yd, max(lam, 1e-9), r, F_d + new, 0.0, self.K)
        if abs(u) > self.settings.supply_V and (u > 0) == (e > 0) and new != old:
            # the bridge saturates in the direction the integral pushes: conditional integration (anti-windup)
            self.F_I = old
            u, _ = control_voltage(self.ctrl, self.mech, self.F_pre, y, yd, max(lam, 1e-9), r, F_d + old,
                                   0.0, self.K)
        return 0.0 if math.isnan(u) else u


class PILanding(FlatnessLanding):
    """Position PI on top of the flat-map current of the reference (Sec. 5.4.4).

    A proportional current loop (bandwidth ``w_c``) acts through the controller model's incremental inductance.
    """

    name = "pi"

    def __init__(self, *a, kp_A_per_m: float = 4000.0, ki_A_per_m_s: float = 2.0e6, w_c: float = 8000.0, **k):
        super().__init__(*a, **k)
        self.kp, self.ki, self.wc = kp_A_per_m, ki_A_per_m_s, w_c

    def start(self, *a):
        """Engage (see :meth:`FlatnessLanding.start`) and reset the integrator."""
        super().start(*a)
        self.integ, self.t_prev = 0.0, 0.0

    def replan(self, *a):
        """Re-plan (see :meth:`FlatnessLanding.replan`); the position integral is kept."""
        super().replan(*a)
        self.t_prev = 0.0

    def voltage(self, t: float, y: float, yd: float, lam: float, i: float, F_d: float, y_meas: float | None = None):
        """PI voltage [V]: flat-map current plus position PI, through a proportional current loop."""
        r = self.ref(t)
        i_ref, _, v_ref = flat_states(self.ctrl, self.mech, self.F_pre, r, F_d)
        e = r[0] - y
        self.integ += e * (t - self.t_prev)
        self.t_prev = t
        i_cmd = max(i_ref + self.kp * e + self.ki * self.integ, 0.0)
        c = self.ctrl
        gap = HALF_STROKE_M - y
        L = c.dflux_di(gap, i)
        v_ff = v_ref if math.isfinite(v_ref) else 0.0
        return v_ff + c.R * (i - i_ref) + L * self.wc * (i_cmd - i)


class LTILanding(FlatnessLanding):
    """State feedback on (y, y', i) about the reference's flat states (Sec. 5.4.2–5.4.3).

    The gain is placed on the model linearised at x_e = 3.25 mm (gap 0.75 mm) at its equilibrium current.
    ``linear=True`` uses the unsaturated limit of the LPM, lambda = psi (beta/(kappa - x) + alpha) i.
    """

    def __init__(self, *a, linear: bool = False, **k):
        super().__init__(*a, **k)
        self.linear = linear
        self.name = "lti-linear" if linear else "lti-saturable"
        self.Kx = self._gain()

    def _model(self, gap, i):
        """(F, dlambda/di, dlambda/dy) of the law's model at (gap, i)."""
        c = self.ctrl
        if self.linear:
            if hasattr(c, "g"):  # the saturable form's unsaturated limit, lambda = psi g i
                g, gp = c.g(gap), c.gp(gap)
                # F = psi gp i^2 / 2, dlam/di = psi g, dlam/dy = psi gp i
                return 0.5 * c.psi * gp * i * i, c.psi * g, c.psi * gp * i
            # any other form: its small-current inductance L0(gap), lambda = L0 i
            h = 1e-7
            L0 = c.dflux_di(gap, 0.0)
            dL0 = (c.dflux_di(gap - h, 0.0) - c.dflux_di(gap + h, 0.0)) / (2 * h)
            return 0.5 * dL0 * i * i, L0, dL0 * i
        return c.force(gap, i), c.dflux_di(gap, i), c.dflux_dy(gap, i)

    def _current_for(self, gap, F, iters):
        lo, hi = bisect(lambda i: self._model(gap, i)[0], F, 0.0, 60.0, iters)
        return 0.5 * (lo + hi)

    def _gain(self):
        m = self.mech
        gap_e = HALF_STROKE_M - 3.25e-3
        y_e = 3.25e-3
        F_need = m.k_N_per_m * y_e - self.F_pre
        i_e = self._current_for(gap_e, F_need, 60)
        h = 1e-7
        F0, Li, Ly = self._model(gap_e, i_e)
        F_y = (self._model(gap_e - h, i_e)[0] - self._model(gap_e + h, i_e)[0]) / (2 * h)
        F_i = (self._model(gap_e, i_e + 1e-5)[0] - self._model(gap_e, i_e - 1e-5)[0]) / 2e-5
        A = np.array([[0, 1, 0], [(-m.k_N_per_m + F_y) / m.m_kg, -m.b_N_s_per_m / m.m_kg, F_i / m.m_kg],
                      [0, -Ly / Li, -self.ctrl.R / Li]])
        B = np.array([0.0, 0.0, 1.0 / Li])
        # Ackermann (single input; repeated poles are fine)
        Cm = np.column_stack([B, A @ B, A @ A @ B])
        coeffs = np.poly(np.array(self.settings.poles))
        phi = A @ A @ A + coeffs[1] * A @ A + coeffs[2] * A + coeffs[3] * np.eye(3)
        return np.array([0.0, 0.0, 1.0]) @ np.linalg.solve(Cm, phi)

    def voltage(self, t: float, y: float, yd: float, lam: float, i: float, F_d: float, y_meas: float | None = None):
        """State-feedback voltage [V] about the reference's flat states (with the integral force on F_d)."""
        r = self.ref(t)
        F_d = F_d + self._integral_step(t, y if y_meas is None else y_meas, r[0])[1]
        gap = HALF_STROKE_M - r[0]
        m = self.mech
        F_req = m.m_kg * r[2] + m.b_N_s_per_m * r[1] + m.k_N_per_m * r[0] - self.F_pre + F_d
        i_ref = self._current_for(gap, F_req, 40) if F_req > 0 else 0.0
        _, Li, Ly = self._model(gap, max(i_ref, 1e-6))
        # feedforward voltage of the model along the reference (di/dt by a small difference)
        r2 = self.ref(t + 1e-6)
        F2 = m.m_kg * r2[2] + m.b_N_s_per_m * r2[1] + m.k_N_per_m * r2[0] - self.F_pre + F_d
        i2 = self._current_for(HALF_STROKE_M - r2[0], F2, 40) if F2 > 0 else 0.0
        v_ff = self.ctrl.R * i_ref + Li * (i2 - i_ref) / 1e-6 + Ly * r[1]
        dx = np.array([y - r[0], yd - r[1], i - i_ref])
        return v_ff - float(self.Kx @ dx)


class ProfileLanding(FlatnessLanding):
    r"""Velocity-profile landing: the reference is a velocity as a function of the gap, not of time.

    A time reference is only as good as the model that predicted when the armature gets where: with a
    softer spring the armature runs ahead of it, with a stiffer one behind it, and tracking the clock then
    pulls or starves it near the seat.  Here the reference is :math:`v^*(g)`, and it is *voltage-feasible*:
    along it the pull :math:`F = k y - F_{pre} + F_d - m\,dec(g)` rises no faster than the fraction
    :math:`\rho` (``profile_slew_fraction``) of what the bridge can do, with :math:`F \propto \lambda^2`,

    .. math:: \dot F \le \rho\,\frac{2\sqrt{F F_s}}{\lambda_s}(V - R i_s)
       = \rho\,F_\lambda(F_s)\,(V - R i_s)\sqrt{F/F_s},

    :math:`F_s` the seat's pull (the spring's force there), :math:`\lambda_s, i_s` its flux and current.
    At engagement the profile is integrated from the seat outward (:math:`v(0) = v_f`, :math:`dec(0) = 0`,
    :math:`v\,(k + m\,d(dec)/dg) = \dot F`), :math:`\rho` raised in steps of 0.1 until the profile reaches
    the engagement speed at the engagement gap, and its deceleration capped where it passes through
    :math:`(g_0, v_0)`.  So the deceleration tapers to 0 at the seat no faster than the flux can follow,
    and a late or early armature simply finds the reference at its own gap.

    Outer loop (velocity, PI with a double pole at :math:`-K_v/2`):
    :math:`a^* = -\frac{dv^*}{dg}\dot y + K_v (v^* - \dot y)`, :math:`\dot F_I = m\,\tfrac{K_v^2}{4}(v^* - \dot y)`
    (frozen while the bridge saturates in its direction, and once the measured position is seated);
    :math:`F^* = m a^* + b\dot y + k y - F_{pre} + F_d + F_I`, optionally never below
    ``profile_force_floor`` times the spring's :math:`k y - F_{pre} + F_d`.  Near the seat there is no impact
    left to soften: within ``profile_seat_gap_m`` (by the estimate) :math:`F^*` is at least the spring's, and at
    contact (the measured position seated, or the estimate within ``profile_contact_gap_m``) at least
    :math:`1 +` ``profile_seated_margin`` times it, so that the pull at contact exceeds the push by more than
    the model's error there (the armature is not pushed back off the seat).  A contact measured with the estimate
    within ``profile_contact_latch`` keeps that margin until a re-plan, whatever the next noisy readings say.
    Inner loop (the flux-driven model's force, exact in :math:`\lambda`):
    :math:`u = R i + (K_F (F^* - F(y, \lambda)) - F_y \dot y)/F_\lambda`.
    """

    name = "profile"

    def __init__(self, *a, **k):
        super().__init__(*a, **k)
        c = self.settings
        self.K_v, self.K_F = c.profile_velocity_gain_per_s, c.profile_force_gain_per_s
        self.K_i = self.K_v * self.K_v / 4.0
        self.rho, self.floor = c.profile_slew_fraction, c.profile_force_floor
        self.seat_gap, self.seated_margin = c.profile_seat_gap_m, c.profile_seated_margin
        self.contact_gap = c.profile_contact_gap_m
        self.latch, self.contact = c.profile_contact_latch, False  # [m]; whether the contact was measured
        self.a_dec = 0.0

    def start(self, y: float, yd: float, lam: float, F_d: float):
        """Plan the profile from the engagement state (y [m], dy/dt [m/s]); reset the integral force."""
        cfg, m, c = self.settings, self.mech, self.ctrl
        g0 = max(HALF_STROKE_M - y, 1e-6)
        vf = cfg.v_final_m_per_s
        v0 = max(yd, vf)
        # the seat's pull (the spring's force there) and how fast the bridge raises the pull: with F ~ lambda^2,
        # dF/dt = F_lambda (V - R i) = 2 sqrt(F F_s) (V - R i_s) / lambda_s
        F_seat = max(m.k_N_per_m * HALF_STROKE_M - self.F_pre + F_d, 1.0)
        i_s = c.current_for_force(0.0, F_seat)
        if not (i_s > 0 and math.isfinite(i_s)):
            i_s = 1.0
        F_lam = force_derivatives(c, HALF_STROKE_M, c.flux(0.0, i_s))[2]
        n, h = 1500, 2e-6
        gi = min(g0, n * h)
        n = min(n, int(math.ceil(gi / h)) + 1)  # beyond the first point past g0 nothing of the profile is used
        gs = np.arange(n + 1) * h
        # the natural profile, integrated from the seat outward: the pull F = k y - F_pre + F_d - m dec rises at
        # the fraction rho of the bridge's rate, v (k + m d(dec)/dg) = rho dF/dt; dec(0) = 0, v(0) = v_f.
        # The smallest rho (from profile_slew_fraction up to 1) whose profile reaches v0 at the engagement gap.
        integrate = profile_kernel()
        for rho in np.arange(self.rho, 1.0001, 0.1):
            rate = rho * F_lam * max(cfg.supply_V - c.R * i_s, 1.0)
            vn, dn = integrate(gs, h, m.k_N_per_m, m.m_kg, self.F_pre, F_d, F_seat, float(rate), vf, HALF_STROKE_M)
            if np.interp(gi, gs, vn) >= v0:
                break
        self.rho_used, self.rate_N_per_s, self.F_seat_N = float(rho), float(rate), float(F_seat)
        # cap the deceleration where the capped profile reaches v0 exactly at g0
        reach = np.sqrt(vn * vn + 2 * dn * np.maximum(gi - gs, 0.0))
        reach[gs > gi] = np.inf
        jc = min(max(int(np.searchsorted(reach, v0)), 1), n)
        self._g, self._v, self._d = gs[:jc + 1], vn[:jc + 1], dn[:jc + 1]
        self._gc, self._vc, self._dc = gs[jc], vn[jc], dn[jc]
        gq = np.linspace(0.0, g0, 200)
        far = gq >= self._gc
        vq = np.where(far, np.sqrt(self._vc * self._vc + 2 * self._dc * np.maximum(gq - self._gc, 0.0)),
                      np.interp(gq, self._g, self._v))
        self.tf = float(np.trapezoid(1.0 / vq, gq))
        self.F_I, self.t_prev = 0.0, 0.0
        self.contact = False

    def replan(self, y: float, yd: float, lam: float, F_d: float, t_span: float):
        """Not seated in time: the profile is a function of the gap and stays; only the clock restarts."""
        self.tf = t_span
        self.t_prev = 0.0
        self.contact = False

    def profile(self, g: float):
        """(v*, dv*/dg) at the gap g [m]."""
        g = max(g, 0.0)
        if g >= self._gc:
            vs = math.sqrt(self._vc * self._vc + 2 * self._dc * (g - self._gc))
            return vs, self._dc / vs
        vs = float(np.interp(g, self._g, self._v))
        return vs, float(np.interp(g, self._g, self._d)) / vs

    def voltage(self, t: float, y: float, yd: float, lam: float, i: float, F_d: float, y_meas: float | None = None):
        """Coil voltage command [V] (see the class docstring)."""
        m, cfg = self.mech, self.settings
        vs, dvdg = self.profile(HALF_STROKE_M - y)
        ev = vs - yd
        dt = max(t - self.t_prev, 0.0)
        self.t_prev = t
        old = self.F_I
        seated = y_meas is not None and y_meas >= HALF_STROKE_M - cfg.seated_tolerance_m
        if cfg.integral and not seated:
            lim = cfg.integral_limit_N
            self.F_I = min(max(old + m.m_kg * self.K_i * ev * dt, -lim), lim)
        a_star = -dvdg * yd + self.K_v * ev
        spring = m.k_N_per_m * y - self.F_pre + F_d
        F_star = max(m.m_kg * a_star + m.b_N_s_per_m * yd + spring + self.F_I, self.floor * spring, 0.0)
        # once measured seated with the estimate within ``profile_contact_latch``, the contact is kept until a
        # re-plan: the next readings, 2-4 um of noise at the seat, must not drop the margin while the pull is short
        self.contact = self.contact or (self.latch > 0 and seated and HALF_STROKE_M - y < self.latch)
        if seated or self.contact or HALF_STROKE_M - y <= self.contact_gap:  # at the seat by the measurement (the
            # estimate may lag) or by the estimate: no impact left to soften, pull it there with a margin over the push
            F_star = max(F_star, (1.0 + self.seated_margin) * spring)
        elif HALF_STROKE_M - y < self.seat_gap:  # the last micrometres: no more braking, the pull holds the seat
            F_star = max(F_star, spring)
        F, F_y, F_lam, i_m = force_derivatives(self.ctrl, y, max(lam, 1e-9))
        num = self.K_F * (F_star - F) - F_y * yd
        if F_lam < 1e-12:  # no flux, no authority: the bridge's full voltage in the needed direction
            return math.copysign(cfg.supply_V, num)
        u = self.ctrl.R * i_m + num / F_lam
        if abs(u) > cfg.supply_V and (u > 0) == (ev > 0):
            self.F_I = old  # conditional integration (anti-windup)
        return u


@runtime_checkable
class LandingLaw(Protocol):
    """What the mode machine asks of a landing law (every law of :data:`~clapper_control.config.CONTROLLERS`).

    ``start`` plans from the engagement state, ``voltage`` is the command at time ``t`` after engagement,
    ``replan`` a new gentle approach, ``tf`` the planned landing time; ``with_mech`` returns the law for other
    controller mechanics (a new value: the cycle never writes into a law from outside).
    """

    name: str
    tf: float

    def start(self, y: float, yd: float, lam: float, F_d: float) -> None: ...  # noqa: D102

    def replan(self, y: float, yd: float, lam: float, F_d: float, t_span: float) -> None: ...  # noqa: D102

    def voltage(self, t: float, y: float, yd: float, lam: float, i: float, F_d: float,  # noqa: D102
                y_meas: float | None = None) -> float: ...

    def with_mech(self, mech: MechParams) -> LandingLaw: ...  # noqa: D102


#: The landing laws that track the SLSQP nominal reference (``profile`` plans its own from the engagement state):
#: only for them is it optimised (~3 s a simulation on the identified model).
NOMINAL_REFERENCE_LAWS = frozenset({"flatness", "pi", "lti-linear", "lti-saturable"})


def landing_law(kind: str, ctrl: MagnetModel, mech: MechParams, F_pre: float, settings: LawSettings,
                nominal: Reference | None, t_land_s: float) -> LandingLaw:
    """Build the landing law ``kind`` (one of :data:`~clapper_control.config.CONTROLLERS`) for one magnet."""
    if kind == "flatness":
        return FlatnessLanding(ctrl, mech, F_pre, settings, nominal, t_land_s)
    if kind == "profile":
        return ProfileLanding(ctrl, mech, F_pre, settings, nominal, t_land_s)
    if kind == "pi":
        return PILanding(ctrl, mech, F_pre, settings, nominal, t_land_s)
    if kind in ("lti-linear", "lti-saturable"):
        return LTILanding(ctrl, mech, F_pre, settings, nominal, t_land_s, linear=(kind == "lti-linear"))
    raise ValueError(f"controller {kind!r}: choose one of {', '.join(CONTROLLERS)}")
