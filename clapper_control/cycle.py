r"""Multi-cycle simulation of the valve actuator under the thesis' control strategy (docs/theory.md §8, §10).

One cycle = hold closed (on-off 4.0 ± 0.1 A) → release → energy-based feedforward + observer →
landing control from 1.5 mm gap → hold open → release → feedforward → landing on the closer →
hold closed (Fig. 5.2), at the 50 kHz control rate.  The pieces live in their own modules of this package:
the plant (``plant``), the H-bridge (``hbridge``), the sensors (``sensors``), the observer (``observer``), the
feedforward (``feedforward``) and the landing laws (``landing``).
This module is the mode machine: one small method per mode of a stroke.

* **Energy-based feedforward** (5.55)–(5.67), the same energy balance for both strokes; the landing
  coil's current never below the engagement current (5.5 A opener, 7.0 A closer: the coil must carry
  flux at engagement, and the flux gives the position).
* **Addition to the thesis — braking by the releasing coil.** When even the minimum landing current
  predicts *too much* energy (low EVO pressure: in this model the spring preload alone brings the
  armature to 1.5 mm gap at ~2.7–3.0 m/s, outside the landing law's capture region), the releasing
  coil is driven at +V (``brake_drive``; else it free-wheels at 0 V, keeping its flux and its pull)
  instead of discharging at −V while its current is below the one whose pull would take the predicted
  excess out over its first 3 mm of gap.  Magnets only attract, so this is the only actuator that can
  take energy out of the stroke.  (Free-wheeling alone left the 1.0 bar openings 0.1–0.2 m/s too fast
  with a 10 % softer spring, and some of them were thrown off the seat.)
* **Spring stiffness estimated in closed loop** (``stiffness_estimate``, ``clapper_control.stiffness``): by
  default each opener landing's force bias at the seat moves the controller's k (feedforward, observer,
  landing profile), and after a landing that turned back the closing flight that follows is fitted
  instead; the per-cycle value is recorded as ``controller_stiffness_N_per_m``.
* **Observer** (5.68)–(5.77) with, beyond the thesis, the magnets' stiffness in its second gain; its
  force model is the identified lookup table when the model has one, else the controller's LPM.
* **Landing** from 1.5 mm gap with the selected law (with integral action), the coil current never
  below the sensing floor ``i_bias_A`` (the thesis' bias current, Sec. 7.4: the flux-based position stays
  measurable to the seat); hold once seated by the estimate; if the estimate is not seated
  ``replan_after_s`` after the reference's end, a new gentle approach (up to ``max_replans``).
* **Honest landings.**  The stroke ends when the *controller* believes the armature seated (its own
  estimate); the plant's contact is only measured.  A stroke is *landed* when the armature reached the
  seat and never left it by more than ``liftoff_tolerance_m`` (5 µm) from the first contact to the end of
  the following hold; every contact (impact velocity, bounces) and every lift-off is counted.  A failed
  stroke continues physically — no reset of the plant: the hold may re-catch the armature.
* **Energy** per stroke (the transition and the hold after it): drawn from the supply, returned to it,
  copper and eddy losses and the work on the armature, from the plant's integrated accumulators.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from lpm.published import GAMMA_PER_BAR_N, HALF_STROKE_M, LANDING_GAP_M, POSITION_98_M

from .config import SimConfig
from .feedforward import capture_current, current_for_force, feedforward_current
from .flatness import force_derivatives
from .hbridge import clip_to_supply, current_limit, hold_voltage
from .initialise import swing_closed
from .landing import NOMINAL_REFERENCE_LAWS, landing_law, nominal_references
from .models import ControllerModel, PlantModel
from .observer import stroke_observer
from .plant import MagnetChannel, Plant
from .records import Sample, Stroke, StrokeBook, stroke_record
from .release import RELEASE_GAP_M
from .seatcal import SeatCalibration
from .sensors import Sensors
from .stiffness import flight_stiffness, landing_stiffness, moved_stiffness
from .view import MagnetView

__all__ = ["CycleSimulation", "TRACE_KEYS"]

TRACE_KEYS = ("t", "x", "v", "io", "ic", "uo", "uc", "P", "mode", "x_est", "v_est", "x_meas")


class CycleSimulation:
    """The closed loop of plant, sensors and controller over cycles (see the module docstring).

    Parameters
    ----------
    plant : PlantModel
        The simulated actuator (its magnets, mechanics, gas, eddy branch, supply sag, stops).
    controller : ControllerModel
        What the controller knows (its LPMs, mechanics, position and force tables, gas shape, eddy branch).
    cfg : SimConfig
        The settings; each component is given its own slice.
    trace : bool
        Record the time series (for the figures).
    """

    def __init__(self, plant: PlantModel, controller: ControllerModel, cfg: SimConfig, trace: bool = False):
        self.cfg, self.gas_shape, self.gas, mech = cfg, controller.gas_shape, controller.gas, controller.mech
        self.mech = mech  # the controller's mechanics: its spring moves with the closed-loop estimate
        pe, ce = plant.eddy_R_ohm or {}, controller.eddy_R_ohm or {}
        self.o, self.c = (MagnetChannel(plant.magnets[n], s, float(pe.get(n) or 0.0))
                          for n, s in (("opener", 1), ("closer", -1)))
        #: per coil sign the controller's model of the magnet (its own identification's, never the plant's)
        self.views = {s: MagnetView(controller.magnets[n], s, controller.positions.get(n),
                                    controller.observer_forces.get(n), float(ce.get(n) or 0.0))
                      for n, s in (("opener", 1), ("closer", -1))}
        self.plant = Plant(plant.mech, self.o, self.c, plant.gas, plant.restitution, plant.supply_scale)
        self.t = 0.0
        self.sensors = Sensors(cfg.sensors, self.plant, lambda: self.t, self.views, plant.flux_sensor_gain)
        self.seatcal = SeatCalibration(cfg.seat_calibration)  # the controller's flux scale per coil
        self.tr = {k: [] for k in TRACE_KEYS} if trace else None
        nominal = controller.nominal
        if nominal is None:
            nominal = ({k: v[0] for k, v in nominal_references(controller.magnets, mech, cfg.reference).items()}
                       if cfg.controller in NOMINAL_REFERENCE_LAWS else {})
        self.laws = {s: landing_law(cfg.controller, self.views[s].ctrl, mech, s * mech.F_v_N, cfg.law,
                                    nominal.get(name), cfg.magnet(name).t_land_s)
                     for s, name in ((1, "opener"), (-1, "closer"))}
        # start seated on the closer, holding at 4 A, integrators reset there
        self.plant.x = -HALF_STROKE_M
        self.c.lam = self.c.mag.flux(0.0, cfg.i_hold_A)
        if self.seatcal.settings.enabled:  # as if energised from zero into the hold: that hold calibrates it
            self.sensors.reset_at_zero(self.c)
        else:
            self.sensors.reset(self.c, self.sensors.seated_flux(self.c, cfg.i_hold_A))
        self.sensors.reset(self.o, 0.0)
        self._watch = None  # the stroke whose seat the hold after it keeps watching
        self.k_nominal, self.k_history = mech.k_N_per_m, []  # the controller's spring: nominal, then identified
        # whether the next closing flight is fitted for the spring (always for "flight"; for "landing" after an
        # opener landing that turned back)
        self._flight_wanted = cfg.stiffness_estimate == "flight"

    # time stepping and records ------------------------------------------------------------------------------
    def _record(self, mode, y_est=None, sign=1, v_est=None, y_meas=None):
        tr = self.tr
        if tr is None:
            return
        p = self.plant
        for k, v in (("t", self.t), ("x", p.x), ("v", p.v), ("io", self.o.current(p.x)),
                     ("ic", self.c.current(p.x)), ("uo", self.o.u), ("uc", self.c.u), ("P", p.P), ("mode", mode),
                     ("x_est", np.nan if y_est is None else sign * y_est),
                     ("v_est", np.nan if v_est is None else sign * v_est),
                     ("x_meas", np.nan if y_meas is None else sign * y_meas)):
            tr[k].append(v)

    def _advance(self):
        """One control period: the current limit per substep, ``substeps`` plant steps; the impact velocity or None."""
        br, p = self.cfg.bridge, self.plant
        h = br.dt_control_s / br.substeps
        impact = None
        u_cmd = (self.o.u, self.c.u)
        for _ in range(br.substeps):
            for coil, u in zip((self.o, self.c), u_cmd, strict=True):
                coil.u = current_limit(u, coil.current(p.x), br.i_limit_A, br.supply_V)
            r = p.step(h, self.o.u, self.c.u)
            if r is not None:
                impact = r if impact is None else max(impact, r)
        self.t += br.dt_control_s
        self.sensors.tick(self.o, self.c)
        if self._watch is not None:
            self._seat_watch(self._watch, impact)
        return impact

    def _seat_watch(self, st: Stroke, impact) -> None:
        """Contacts and lift-offs at the stroke's seat, from its first contact through the hold after it."""
        p = self.plant
        st.book.watch(impact if p.last_contact == st.sign else None, self.t, HALF_STROKE_M - st.sign * p.x,
                      self.cfg.landing.liftoff_tolerance_m)

    # holds and the initialisation ---------------------------------------------------------------------------
    def hold(self, coil: MagnetChannel, other: MagnetChannel, duration: float, after_stroke: bool = False) -> None:
        """Hold ``coil`` ``duration`` [s] (the last ``pre_release_s`` at ``pre_release_A``); ``other`` discharges.

        ``after_stroke``: the hold follows a stroke, whose integrator was last reset at zero current.  With
        the seat calibration on, the readings of the hold's settled end (before any pre-release) move the coil's
        flux scale (:mod:`clapper_control.seatcal`); the stroke resets the integrator after the hold.  Without,
        the integrator is reset to the seat belief at the hold's start too.
        """
        hs, br, t_end = self.cfg.hold, self.cfg.bridge, self.t + duration
        samples = [] if after_stroke and self.seatcal.settings.enabled else None
        if after_stroke and samples is None:
            self._reset_seated(coil)
        while self.t < t_end - 1e-12:
            i, lam = self.sensors.measure(coil)
            pre = t_end - self.t <= hs.pre_release_s + 1e-12  # the ECU knows the next event: hold it lower
            if samples is not None and not pre and self.seatcal.window(t_end - hs.pre_release_s - self.t, i,
                                                                        hs.i_hold_A):
                samples.append((lam, self.sensors.seated_flux(coil, i)))
            coil.u = hold_voltage(i, coil.u, hs.pre_release_A if pre else hs.i_hold_A, hs.hold_band_A,
                                  br.supply_V, br.discharge_V if pre else 0.0)
            other.u = -br.discharge_V  # discharging: the bridge's diodes block it once the current is zero
            self._advance()
            self._record("hold")
        if samples:
            self.seatcal.update(coil.sign, samples)

    def initialise(self, **kw) -> dict:
        """Swing the armature from rest onto the closer (:func:`clapper_control.initialise.swing_closed`)."""
        return swing_closed(self, **kw)

    # one stroke -----------------------------------------------------------------------------------------------
    def stroke(self, land: MagnetChannel, other: MagnetChannel, p_bar: float) -> dict:
        """One stroke toward ``land``'s poles (EVO gauge pressure ``p_bar`` [bar], opening only) and the hold after it.

        The transition runs until the controller's estimate says seated (or its timeout), then ``land``
        holds for ``hold_s`` while the seat is watched; the hold's first ``seat_confirm_s`` confirms the seat
        (:meth:`_seat_holds`) and hands a stroke that reads unseated back to the landing law.
        """
        st = self._start_stroke(land, other, p_bar)
        confirmed = self._transition(st)
        st.t_hold = self.t - confirmed
        self.hold(land, other, self.cfg.hold.hold_s - confirmed, after_stroke=True)
        self._watch = None
        # at the end of the hold the armature has sat on the seat (if it landed): the integrator is reset to
        # the seated flux again, so an early belief at the hold's start does not carry into the next stroke
        self._reset_seated(land)
        return self._finish_stroke(st)

    def _transition(self, st: Stroke) -> float:
        """Run the stroke's control periods until the controller holds (or the time-out).

        Returns for how long [s] the hold's start has already confirmed the seat (:meth:`_seat_holds`; 0 without
        the confirmation).
        """
        while self.t - st.t_cmd < self.cfg.landing.timeout_s:
            if self._stroke_step(st):
                t0 = self.t
                if st.t_seated is None or self._seat_holds(st):  # (a hold after the last re-plan is not watched)
                    return self.t - t0
                st.mode, st.t_seated, st.seated_n, st.seat_window = "landing", None, 0, []
        return 0.0

    def _seat_holds(self, st: Stroke) -> bool:
        """Hold for the first ``confirm_s`` watching the measured position; False if it reads unseated.

        A stall a few micrometres short of the seat can read seated on three noisy samples, and the hold's full
        voltage then pulls it onto the seat hard (docs/simulate.md).  Unseated: the mean of three measured gaps
        beyond ``unseat_gap_m`` and beyond ``unseat_sigmas`` (3) standard deviations of one reading at the seat at
        the present current (:meth:`Sensors.gap_variance`; the readings are clipped at the seat, so their mean
        there is biased by about 0.7 of one), i.e. about four of the mean's.  The stroke then goes back to the
        landing law, re-planned from where the armature is.
        """
        ls, hs, br, sens = self.cfg.landing, self.cfg.hold, self.cfg.bridge, self.sensors
        t_end, window = self.t + ls.confirm_s, []
        while self.t < t_end - 1e-12:
            s = self._measure(st)
            if s.y_meas is not None:
                window = (window + [HALF_STROKE_M - s.y_meas])[-3:]
                gap = sum(window) / 3
                if len(window) == 3 and gap > ls.unseat_gap_m and gap > ls.unseat_sigmas * math.sqrt(
                        sens.gap_variance(st.land, s.i_l, sens.seated_flux(st.land, s.i_l))):
                    # re-planned from here (not counted against max_replans)
                    st.law.replan(s.y, s.yd, s.lam_l, self._law_disturbance(st, s), ls.replan_time_s)
                    st.t_land0 = self.t
                    return False
            st.land.u = hold_voltage(s.i_l, st.land.u, hs.i_hold_A, hs.hold_band_A, br.supply_V, 0.0)
            st.other.u = -br.discharge_V
            self._advance()
            self._record("confirm", s.y, st.sign, s.yd, s.y_meas)
        return True

    def _start_stroke(self, land, other, p_bar) -> Stroke:
        sign = land.sign
        name = "opener" if sign > 0 else "closer"
        if sign > 0:
            self.plant.start_blowdown(p_bar * 1e5)
        obs = stroke_observer(self.cfg.observer, self.mech, sign, self.gas_shape, self.gas)
        self.sensors.reset(land, 0.0)  # the landing coil carries no current when its stroke starts
        other.u = -self.cfg.bridge.discharge_V
        land.u = 0.0
        ms = self.cfg.magnet(name)
        vt_i, vt_v = zip(*ms.v_engage_vs_i, strict=True)
        st = Stroke(land=land, other=other, view=self.views[sign], other_view=self.views[-sign], name=name, sign=sign,
                    t_cmd=self.t, observer=obs, law=self.laws[sign], v_target=lambda i: float(np.interp(i, vt_i, vt_v)),
                    book=StrokeBook(list(self.plant.energy)), i_ff=ms.i_engage_A)
        self._watch = st
        return st

    def _stroke_step(self, st: Stroke) -> bool:
        """One control period of a transition: measure, control, step, record; True once the controller holds."""
        s = self._measure(st)
        st.land.u, st.other.u = self._control(st, s)
        if st.mode == "hold":
            return True
        self._advance()
        st.n += 1  # the controller's sample count (its feedforward replans every 5th)
        self._book(st)
        if self.cfg.sensors.sensing == "ideal":
            self._record(st.mode)
        else:
            self._record(st.mode, s.y, st.sign, s.yd, s.y_meas)
        return False

    # measure ---------------------------------------------------------------------------------------------------
    def _measure(self, st: Stroke) -> Sample:
        """Read the sensors, measure the position, update the observer: what the controller knows now."""
        sens = self.sensors
        i_l, lam_l = sens.measure(st.land)
        i_o, lam_o = sens.measure(st.other)
        lam_l, lam_o = lam_l / self.seatcal.scale[st.sign], lam_o / self.seatcal.scale[-st.sign]  # model's scale
        y_meas, r = self._measured_position(st, i_l, lam_l, i_o, lam_o)
        if st.other.u < 0 and i_o <= 0.0:  # the releasing coil is empty: its integrator is known to read zero
            sens.reset(st.other, 0.0)
        y, yd = self._observe(st, y_meas, r, i_l, i_o)
        obs = st.observer
        s = Sample(i_l, lam_l, i_o, y_meas, y, yd, obs.gamma, obs.disturbance(y))
        if (self._flight_wanted and st.sign < 0 and st.moved and st.mode == "feedforward"
                and y_meas is not None and abs(y_meas) < HALF_STROKE_M - 0.3e-3):
            # the closing flight, free of gas: measured position and the known magnet forces
            lc, oc = st.view.force_model(), st.other_view.force_model()
            Fm = lc.force(HALF_STROKE_M - y_meas, i_l) - oc.force(HALF_STROKE_M + y_meas, i_o)
            # at the instant the (delayed) readings were taken
            st.flight.append((self.t - self.sensors.delay * self.cfg.bridge.dt_control_s, y_meas, Fm))
        return s

    def _measured_position(self, st: Stroke, i_l, lam_l, i_o, lam_o):
        """(landing coordinate, its variance [m²]) from the coil nearest the armature among those with enough current.

        The variance is the sensors' (:meth:`Sensors.gap_variance`) plus the position table's own error.
        """
        ss = self.cfg.sensors
        if ss.sensing == "ideal":
            return st.sign * self.plant.x, 0.0
        y_meas, best, pick = None, math.inf, None
        for coil, i_m, lam_m, s_ in ((st.land, i_l, lam_l, 1), (st.other, i_o, lam_o, -1)):
            if i_m >= ss.i_sense_min_A:
                g_est = self.sensors.gap_from(coil, i_m, lam_m)
                if g_est is not None and g_est < best:
                    best, y_meas, pick = g_est, s_ * (HALF_STROKE_M - g_est), (coil, i_m, lam_m)
        if pick is None or self.cfg.observer.estimator != "kalman":
            return y_meas, None
        return y_meas, self.sensors.gap_variance(*pick) + self.cfg.observer.position_sigma_m ** 2

    def _observe(self, st: Stroke, y_meas, r, i_l, i_o):
        """Update the observer with the measurement (variance ``r``); returns the controller's (y, y') now.

        With a sensor delay the readings are of ``delay`` periods ago, and so is the estimate: it is predicted
        over the delay (``predict_delay``) by the model with the readings' force held.
        """
        obs = st.observer
        lc, oc = st.view.force_model(), st.other_view.force_model()
        Fm = lambda yy: lc.force(HALF_STROKE_M - yy, i_l) - oc.force(HALF_STROKE_M + yy, i_o)  # noqa: E731
        if not st.moved and (y_meas is None or y_meas <= -HALF_STROKE_M + 50e-6):
            obs.pin(-HALF_STROKE_M)  # still on the starting stop (or not yet measurable there)
        else:
            if not st.moved:
                st.moved, st.t_moved = True, self.t
            obs.update(self.cfg.bridge.dt_control_s, y_meas, Fm, r)
        if self.cfg.sensors.sensing == "ideal":
            return st.sign * self.plant.x, st.sign * self.plant.v
        if self.sensors.delay and st.moved and self.cfg.observer.predict_delay:
            return obs.ahead(self.sensors.delay, self.cfg.bridge.dt_control_s, Fm)
        return obs.z[0], obs.z[1]

    # control: the mode machine, each mode a function of the sample that returns a command ------------------------
    def _control(self, st: Stroke, s: Sample) -> tuple[float, float]:
        """Return the bridge commands (landing coil, releasing coil) [V] of this sample; moves ``st.mode`` on."""
        u_other = self._releasing_voltage(st, s)
        u_land = st.land.u
        if st.mode in ("release", "feedforward"):
            u_land = self._feedforward_voltage(st, s)
        if st.mode == "landing":
            u_land = self._landing_voltage(st, s)
        return u_land, u_other

    def _law_disturbance(self, st: Stroke, s: Sample) -> float:
        """Return the force [N] the landing law treats as a known disturbance in sample ``s``.

        The observer's gas (and bias) estimate, the releasing coil's pull and, when the model has identified
        force tables, how much the law's LPM force F(y, lambda) exceeds the table's F(y, i) at the measured
        current — so the acceleration the law predicts is the table's, while its flat maps and derivatives stay
        the LPM's.
        """
        view, y = st.view, s.y
        F = st.other_view.force_model().force(HALF_STROKE_M + y, s.i_o)
        if view.obs_model is not None and self.cfg.landing.force_correction:
            F += force_derivatives(view.ctrl, y, s.lam_l)[0] - view.obs_model.force(HALF_STROKE_M - y, s.i_l)
        return s.F_gas + F  # (in this order: the sum as it was, to the last bit)

    def _releasing_voltage(self, st: Stroke, s: Sample) -> float:
        """Return the releasing coil's command: discharge at -V, or drive (free-wheel) it to brake an excess."""
        ff = self.cfg.feedforward
        if (st.mode == "feedforward" and st.brake and st.moved and s.i_o < st.i_brake
                and HALF_STROKE_M + s.y < ff.brake_range_m):
            return ff.supply_V if ff.brake_drive else 0.0
        return -self.cfg.bridge.discharge_V  # discharging: the bridge's diodes block it once the current is zero

    def _feedforward_voltage(self, st: Stroke, s: Sample) -> float:
        """Return the energy-based feedforward's command (replanned every 5th sample), braking; engage at x_lc."""
        ff, mech = self.cfg.feedforward, self.mech
        st.mode = "feedforward"
        ms = self.cfg.magnet(st.name)
        gap = HALF_STROKE_M - s.y  # the landing coil's gap as the controller estimates it
        if st.n % 5 == 0:
            # planned on a pessimistic gas estimate (less gas than estimated: the stroke comes in faster), so
            # that the estimate's noise errs toward braking, which the landing law can recover from
            gas = max(s.gamma - ff.gas_planning_margin_bar * GAMMA_PER_BAR_N, 0.0) if st.opening else 0.0
            i_min = ms.i_engage_A
            if gap <= LANDING_GAP_M + ff.capture_lead_m:
                # near engagement: at least the current whose pull the landing profile starts with, on the same
                # pessimistic gas (an overestimated gas would bring the armature in with too much pull)
                i_min = capture_current(st.view.force_model(), mech, st.sign, gas, self.gas_shape, st.v_target,
                                        ms.i_engage_A, ff.i_limit_A)
            st.i_ff, excess = feedforward_current(st.view.force_model(), mech, st.sign, s.y, s.yd, gas,
                                                  self.gas_shape, i_min, ff.i_limit_A, st.v_target)
            st.brake = (ff.brake and excess > 0.0 and st.t_moved is not None
                        and self.t - st.t_moved >= ff.brake_after_s)
            if st.brake:
                # the pull that takes the excess out before the releasing coil is 3 mm away
                gap_o = HALF_STROKE_M + s.y
                F_brake = excess / max(ff.brake_range_m - gap_o, 0.2e-3)
                st.i_brake = current_for_force(st.other_view.force_model(), gap_o, F_brake, ff.i_limit_A)
        u = ff.supply_V if s.i_l < st.i_ff else 0.0
        # engage at the landing gap, or earlier where the armature stalls short of it (the feedforward would
        # keep raising the current on the stalled armature and then bring it in far too fast)
        stalled = st.moved and gap <= ff.stall_gap_m and s.yd < ff.stall_speed_m_per_s
        if (gap <= LANDING_GAP_M or stalled) and (s.y_meas is not None or self.cfg.sensors.sensing == "ideal"):
            st.mode = "landing"
            if self.cfg.observer.landing_bias:
                st.observer.to_bias(self.cfg.observer.bias_limit_N, self.t - st.t_cmd)
            st.law.start(s.y, s.yd, s.lam_l, self._law_disturbance(st, s))
            st.t_land0 = self.t
        return u

    def _landing_voltage(self, st: Stroke, s: Sample) -> float:
        """Return the landing law's command (floor i_bias); hold once seated by the measurement, re-plan if late."""
        ls, V = self.cfg.landing, self.cfg.bridge.supply_V
        F_d = self._law_disturbance(st, s)
        tl = self.t - st.t_land0
        u = clip_to_supply(st.law.voltage(tl, s.y, s.yd, s.lam_l, s.i_l, F_d, s.y_meas), V)
        if s.i_l < ls.i_bias_A:  # the sensing floor: enough current for the flux-based position
            u = max(u, V)
        # the law tracks the reference's end point (y = S/2 at the seating velocity) until seated: by the
        # measured position (the observer's estimate may overshoot the stop), for seated_samples in a row
        y_seat = s.y if s.y_meas is None else s.y_meas
        if ls.seated_average_samples > 1:  # the mean of the last measurements: the noise averaged down
            st.seat_window = (st.seat_window + [y_seat])[-ls.seated_average_samples:]
            y_seat = sum(st.seat_window) / len(st.seat_window)
        y_reach = HALF_STROKE_M - ls.seated_tolerance_m
        if self.cfg.stiffness.estimate == "landing" and st.opening and s.y_meas is not None and st.y_best < y_reach:
            # until the seat is first reached: a landing that turned back (its measured position 20 um behind its
            # best) was not tracked, its bias estimate is not a spring's and moves no stiffness
            st.y_best = max(st.y_best, s.y_meas)
            st.tracked = st.tracked and s.y_meas > st.y_best - 20e-6
            if st.observer.gamma_frozen is not None and tl > 0.2e-3:
                st.bias_samples.append((s.y, st.observer.bias))  # the observer has had 0.2 ms to find the bias
        st.seated_n = st.seated_n + 1 if y_seat >= y_reach else 0
        early = s.y_meas is not None and not ls.hold_after_reference
        if st.seated_n >= ls.seated_samples and (tl > st.law.tf or early) and st.t_seated is None:
            st.t_seated = self.t  # seated by the measurement: the law settles it (a false seat is pulled in gently)
        if st.t_seated is not None and self.t - st.t_seated >= ls.settle_s - 1e-12:
            st.mode = "hold"
        elif st.t_seated is None and tl > st.law.tf + ls.replan_after_s:
            if st.replans < ls.max_replans:
                st.law.replan(s.y, s.yd, s.lam_l, F_d, ls.replan_time_s)
                st.t_land0, st.replans = self.t, st.replans + 1
            else:
                st.mode = "hold"
        return u

    # bookkeeping -------------------------------------------------------------------------------------------------
    def _book(self, st: Stroke) -> None:
        """Peak current, the release and the 98 % crossings of one control period (the stroke's book only)."""
        p = self.plant
        st.book.peak = max(st.book.peak, st.land.current(p.x), st.other.current(p.x))
        st.book.peak_lam = max(st.book.peak_lam, st.land.lam)
        yy = st.sign * p.x
        if st.book.t_off is None and yy > -HALF_STROKE_M + RELEASE_GAP_M:
            st.book.t_off = self.t
        if st.book.t98a is None and yy > -POSITION_98_M:
            st.book.t98a = self.t
        if st.book.t98b is None and yy >= POSITION_98_M:
            st.book.t98b = self.t

    def _reset_seated(self, coil: MagnetChannel) -> None:
        """Reset ``coil``'s flux integrator to the seated belief at its present current (the thesis resets at holds).

        The belief is on the reading's scale: the model's seat flux times the coil's calibrated flux scale.
        """
        sens = self.sensors
        sens.reset(coil, self.seatcal.scale[coil.sign] * sens.seated_flux(coil, sens.measure(coil)[0]))

    def _estimate_stiffness(self, st: Stroke) -> None:
        """Move the controller's spring stiffness by this stroke's estimate (``clapper_control.stiffness``)."""
        ks = self.cfg.stiffness
        if st.opening and ks.estimate == "landing":
            # a landing that turned back moves nothing itself; the closing flight after it is fitted instead
            self._flight_wanted = not st.tracked
            if not st.tracked:
                return
            k_fit = landing_stiffness(st.bias_samples, self.mech.k_N_per_m)
        elif not st.opening and (ks.estimate == "flight" or self._flight_wanted):
            k_fit = flight_stiffness(st.flight, self.mech, st.observer.F_pre)
            self._flight_wanted = ks.estimate == "flight"
        else:
            return
        if k_fit is None:
            return
        k_new = moved_stiffness(self.mech.k_N_per_m, k_fit, self.k_nominal, len(self.k_history) + 1, ks.forgetting)
        self.mech = dataclasses.replace(self.mech, k_N_per_m=float(k_new))
        self.laws = {sign: law.with_mech(self.mech) for sign, law in self.laws.items()}
        self.k_history.append(k_new)

    def _finish_stroke(self, st: Stroke) -> dict:
        self._estimate_stiffness(st)
        rec = stroke_record(st, self.plant, GAMMA_PER_BAR_N, self.cfg.landing.liftoff_tolerance_m)
        rec["flux_scale"] = self.seatcal.scale[st.sign]  # the landing coil's calibrated flux scale after its hold
        if st.opening:
            self.plant.end_blowdown()
        return rec

