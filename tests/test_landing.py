"""Robust landing (issue 14): sensing to the seat, integral action, honest landings, energy bookkeeping.

Each test can fail: the integral-action test has its negative control (the same run without it),
the lift-off test forces one, and the energy balance closes only if every term is integrated
consistently with the state.
"""

import dataclasses

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from clapper_control import plant_kernel as pk
from clapper_control.config import CLOSER_SETTINGS, OPENER_SETTINGS, SimConfig
from clapper_control.cycle import CycleSimulation
from clapper_control.feedforward import capture_current
from clapper_control.landing import ProfileLanding, nominal_references
from clapper_control.models import ControllerModel, PlantModel
from clapper_control.observer import Observer
from clapper_control.plant import ENERGY_NAMES
from clapper_control.profile_kernel import natural_profile, profile_kernel
from clapper_control.records import Sample
from clapper_control.simulation import Scenario, run_simulation, simulate_cycles
from clapper_control.stiffness import flight_stiffness
from fit.lookup import TableInterpolant, build_lookup
from lpm.gas import TESTBENCH_F1, GasParams
from lpm.magnets import SaturableMagnet
from lpm.mechanics import TABLE_B2
from lpm.published import HALF_STROKE_M, LANDING_GAP_M, RESISTANCE_OHM
from lpm.saturable import TABLE_B1, flux_linkage, force


def _published():
    return {m: SaturableMagnet(TABLE_B1[m], RESISTANCE_OHM[m]) for m in ("opener", "closer")}


# -- sensing to the seat -------------------------------------------------------------------------------------
def test_position_table_is_strictly_monotone_down_to_the_seat_and_round_trips_there():
    p = TABLE_B1["closer"]
    residual = p.kappa_m - HALF_STROKE_M  # the seat's residual magnetic gap of the published LPM
    gap = np.concatenate([[0.0], np.geomspace(5e-6, 8e-3, 40)])
    cur = np.linspace(0.5, 40.0, 60)
    X, Ic = np.meshgrid(gap, cur, indexing="ij")
    lam = flux_linkage(p, X, Ic)
    lt = build_lookup("closer", gap, cur, lam, force(p, X, Ic), gap_offset_m=residual)  # the exported sizes
    # gap(i, r) falls strictly with the normalised flux r in every row, and reaches the seat
    pos = lt.position
    assert np.all(np.diff(pos, axis=1) < 0), "position table not strictly monotone"
    # it reaches the seat in every row of the landing currents (above ~30 A this LPM saturates flat at psi,
    # where the seat and 0.2 um off it link the same flux)
    rows = lt.pos_cur <= 20.0
    assert np.allclose(pos[rows, -1], 0.0, atol=1e-9), "the table does not reach the seat"
    # the round trip holds on the last 20 um before the seat (where the old tables were flat), at the
    # currents the coil carries there (the landing ends at 1-2 A, the hold is 4 A); at 10 A this LPM's
    # iron saturates near the seat and the error grows to ~2.5 um (measured)
    S = TableInterpolant(gap, cur, lam)
    xs = np.linspace(0.0, 20e-6, 11)
    cs = np.linspace(1.0, 5.0, 5)
    Xq, Cq = np.meshgrid(xs, cs, indexing="ij")
    back = lt.lookup("position_gap", Cq, S(Xq, Cq))
    assert np.max(np.abs(back - Xq)) < 0.1e-6, np.max(np.abs(back - Xq))
    # and the sensed flux itself is strictly monotone there: the seat is observable
    assert np.all(np.diff(S(Xq, Cq), axis=0) < 0)


# -- integral action ------------------------------------------------------------------------------------------
def _stiff_run(integral: bool, cycles=4, controller="flatness"):
    """The published LPM as plant and controller, the plant's spring 10 % stiffer than the controller's."""
    cfg = SimConfig.noise_free(integral=integral, bias_observer=integral,
                               landing_bias_observer=None if integral else False, controller=controller)
    doc, _ = run_simulation(cfg, cycles, "random:1:5", scenario=Scenario(stiffness_scale=1.1))
    return doc


@pytest.mark.parametrize("controller", ["flatness", "profile"])
def test_with_a_ten_percent_stiffer_spring_every_stroke_reaches_the_seat_below_0_15_m_per_s(controller):
    doc = _stiff_run(True, controller=controller)
    for c in doc["cycles"]:
        for m in ("opener", "closer"):
            r = c[m]
            assert r["impacts"] >= 1 and r["impact_velocity_m_per_s"] < 0.15, (c["cycle"], m, r)
    assert doc["summary"]["opener"]["landed_fraction"] == 1.0


@pytest.mark.parametrize("controller", ["flatness", "profile"])
def test_without_integral_action_the_stiffer_spring_run_does_not_land_softly(controller):
    s = _stiff_run(False, controller=controller)["summary"]
    worst = max(s[m]["impact_velocity_m_per_s"]["max"] or np.inf for m in ("opener", "closer"))
    failed = any(s[m]["landed_fraction"] < 1.0 for m in ("opener", "closer"))
    assert failed or worst >= 0.15, worst


def test_the_landing_observer_recovers_a_constant_force_bias_it_was_not_told_about():
    """Synthetic landing: the plant carries a 40 N force the observer's model lacks (a 10 % spring error at
    the seat is ~45 N).  In bias mode (gas estimate frozen) the third state converges to it: after 1.2 ms
    (7 time constants of the 6000 rad/s poles) to 2.7 % (measured; what is left is the 50 kHz observer's lag
    behind an armature moving at 2 m/s).
    """
    m, F_pre, dF = TABLE_B2, TABLE_B2.F_v_N, 40.0
    gas = 200.0  # the gas force the observer already estimated, frozen at engagement (its shape f1)
    Fm = lambda y: 150.0 + 2.0e4 * (y - 2.5e-3)  # noqa: E731  a pull rising toward the seat [N]
    obs = Observer(m, F_pre, 6000.0, TESTBENCH_F1, gas, gas=True, gamma_max=1e4)
    f1 = obs.f1
    obs.to_bias(300.0)
    assert obs.gamma == gas and obs.z[2] == 0.0
    y, v, dt = 2.5e-3, 2.0, 20e-6
    obs.z[0], obs.z[1] = y, v
    for _ in range(60):  # 1.2 ms, sampled at 50 kHz; the plant by small explicit steps
        for _ in range(20):
            a = (-m.b_N_s_per_m * v - m.k_N_per_m * y + F_pre + Fm(y) - gas * f1(y) - dF) / m.m_kg
            y, v = y + v * dt / 20, v + a * dt / 20
        obs.update(dt, y, Fm)
    assert obs.z[2] == pytest.approx(dF, rel=0.05), obs.z[2]
    assert obs.disturbance(y) == pytest.approx(gas * f1(y) + obs.z[2], rel=1e-12)
    assert abs(obs.z[1] - v) < 0.03, (obs.z[1], v)


@pytest.mark.parametrize("v0", [1.2, 1.8, 2.3, 2.5])
def test_the_profile_law_reference_is_voltage_feasible_and_joins_engagement_to_seat(v0):
    """The profile passes through the engagement state and ends at the seating velocity, and along it the
    pull rises no faster than the planned fraction of the bridge's rate (the property the time reference
    lacked: its final pull rise outran the 42 V flux slew) — to 10 % from 10 um out (measured 7 %: the
    first-order integration on its 2 um grid).  Faster engagements raise the fraction: the default (0.2)
    carries the published opener's engagements at 1.5 mm up to 1.4 m/s (measured), faster ones need more.
    """
    mags = _published()
    cfg = SimConfig.noise_free(controller="profile")
    m = TABLE_B2
    law = ProfileLanding(mags["opener"], m, m.F_v_N, cfg.law, None, 2e-3)
    g0 = 1.5e-3
    law.start(HALF_STROKE_M - g0, v0, 0.05, 0.0)
    assert law.profile(g0)[0] == pytest.approx(v0, rel=0.01)
    assert law.profile(0.0)[0] == pytest.approx(cfg.v_final_m_per_s, rel=1e-12)
    g, v, dec = law._g, law._v, law._d
    assert np.all(np.diff(v) > 0) and dec[0] == 0.0
    # the pull along the profile and its rate in time (dt = dg / v)
    F = m.k_N_per_m * (HALF_STROKE_M - g) - m.F_v_N - m.m_kg * dec
    dF_dt = -np.diff(F) / (np.diff(g) / (0.5 * (v[1:] + v[:-1])))
    Fm = 0.5 * (F[1:] + F[:-1])
    allowed = law.rate_N_per_s * np.sqrt(Fm / law.F_seat_N)
    far = g[1:] >= 10e-6
    assert np.all(Fm > 0) and np.all(dF_dt[far] <= 1.10 * allowed[far]), float(np.max(dF_dt[far] / allowed[far]))
    assert (law.rho_used > cfg.profile_slew_fraction) == (v0 > 1.5)
    # its duration is the time the profile takes, between the two constant-speed bounds
    assert g0 / v0 < law.tf < g0 / cfg.v_final_m_per_s


def test_the_profile_kernel_converges_at_first_order_to_its_ode():
    """``natural_profile`` is explicit Euler on d(v^2)/dg = 2 dec, d(dec)/dg = max(rate sqrt(F/F_s)/(m v) - k/m, 0):
    against scipy's solution of that ODE (rtol 1e-11) the speed's error halves with the step (first order) and
    is below 0.2 % at the controller's 2 um, here over 1.5 mm with the clamp at 0 active over most of it."""
    m = TABLE_B2
    k, mm, F_pre, F_d, rate, vf = m.k_N_per_m, m.m_kg, m.F_v_N, 20.0, 3e4, 0.05
    F_seat, G = k * HALF_STROKE_M - F_pre + F_d, 1.5e-3

    def rhs(g, z):
        F = max(k * (HALF_STROKE_M - g) - F_pre + F_d - mm * z[1], 1e-3)
        return [2.0 * z[1], max(rate * np.sqrt(F / F_seat) / (mm * np.sqrt(z[0])) - k / mm, 0.0)]

    ref = solve_ivp(rhs, (0.0, G), [vf * vf, 0.0], rtol=1e-11, atol=1e-14, dense_output=True)
    err, clamped = [], 0
    for h in (2e-6, 1e-6):
        gs = np.arange(int(round(G / h)) + 1) * h
        v, dec = natural_profile(gs, h, k, mm, F_pre, F_d, F_seat, rate, vf, HALF_STROKE_M)
        err.append(np.max(np.abs(v - np.sqrt(ref.sol(gs)[0]))))
        clamped = max(clamped, int(np.sum(np.diff(dec) == 0.0)))
    assert 1.9 < err[0] / err[1] < 2.1 and err[0] < 2e-3 * np.sqrt(ref.y[0, -1])
    assert clamped > 300


@pytest.mark.extras
def test_the_compiled_profile_kernel_gives_the_interpreted_ones_numbers():
    """``natural_profile`` compiled by numba against the same function interpreted, at 300 random plans over the
    range the controller meets (spring 0.5-1.5 x, gas and bias forces -50..300 N, seat pulls 1-400 N, pull rates
    1e3-1e6 N/s, 2-1501 steps): bit-identical here, 1e-12 relative allows a different libm."""
    if not pk.HAVE_NUMBA:
        pytest.skip("numba is not installed: the profile is integrated interpreted only")
    compiled, m = profile_kernel(compiled=True), TABLE_B2
    assert compiled is not natural_profile
    rng = np.random.default_rng(3)
    for _ in range(300):
        h = 2e-6
        gs = np.arange(int(rng.integers(2, 1502))) * h
        args = (gs, h, m.k_N_per_m * rng.uniform(0.5, 1.5), m.m_kg, m.F_v_N * rng.uniform(0.9, 1.1),
                rng.uniform(-50.0, 300.0), rng.uniform(1.0, 400.0), 10 ** rng.uniform(3.0, 6.0),
                rng.uniform(0.01, 0.2), HALF_STROKE_M)
        for a, b in zip(natural_profile(*args), compiled(*args), strict=True):
            np.testing.assert_allclose(b, a, rtol=1e-12, atol=0.0)


def _engaged_profile_law(**settings):
    """The published opener's profile law, engaged at 1.5 mm at 2.2 m/s (the settings changed as given)."""
    mag, m = _published()["opener"], TABLE_B2
    law = ProfileLanding(mag, m, m.F_v_N, SimConfig.noise_free(controller="profile", **settings).law, None, 2e-3)
    law.start(HALF_STROKE_M - 1.5e-3, 2.2, 0.05, 0.0)
    return mag, m, law


def _raises_the_flux(gap_m, pull_over_push, y_meas=None, seat_spring=False, **settings):
    """Whether the engaged profile law raises the flux (dlambda/dt = u - R i > 0) at ``gap_m`` moving at 0.3 m/s
    with a pull ``pull_over_push`` times the spring's push (at the present gap, or at the seat); (bool, u, R i)."""
    mag, m, law = _engaged_profile_law(**settings)
    y = HALF_STROKE_M - gap_m
    spring = m.k_N_per_m * (HALF_STROKE_M if seat_spring else y) - m.F_v_N
    i = mag.current_for_force(gap_m, pull_over_push * spring)
    u = law.voltage(1e-3, y, 0.3, mag.flux(gap_m, i), i, 0.0, y_meas=y_meas)
    return u > mag.R * i, u, mag.R * i


@pytest.mark.parametrize("seat_gap_m", [SimConfig.profile_seat_gap_m, 0.0])
def test_within_the_last_micrometres_the_profile_law_stops_braking_and_holds_the_seat(seat_gap_m):
    """3 um from the seat, faster than the profile, with a pull below the spring's: far from the seat the law
    would brake (lower the flux); in the last 5 um (the default) it raises the pull to the spring's instead,
    so that the armature is not thrown off the seat after contact (the 3000 rpm lift-offs).  Without: it brakes.
    """
    raising, u, Ri = _raises_the_flux(3e-6, 0.8, profile_seat_gap_m=seat_gap_m)
    assert raising == (seat_gap_m > 0), (u, Ri)


@pytest.mark.parametrize("margin", [SimConfig.profile_seated_margin, 0.0])
def test_measured_at_the_seat_the_profile_law_pulls_above_the_spring_while_its_estimate_lags(margin):
    """Contact made (the measured position at the seat) while the estimate is still 20 um out, with a pull 5 %
    above the model's push: without a margin the law keeps tracking its profile and brakes (lowers the flux),
    which on the one-coenergy plant lifted 1 % of the armatures 5-7 um off the seat after contact; with the
    default 10 % margin over the push it raises the pull instead."""
    raising, u, Ri = _raises_the_flux(20e-6, 1.05, y_meas=HALF_STROKE_M, seat_spring=True,
                                      profile_seated_margin=margin)
    assert raising == (margin > 0.05), (u, Ri)


@pytest.mark.parametrize("latch_m", [SimConfig.profile_contact_latch, 0.0])
def test_once_measured_seated_the_profile_law_keeps_its_margin_through_the_noisy_readings(latch_m):
    """One measurement seated with the estimate 2.5 um out, then a reading 6 um out (the noise at the seat is
    2-4 um) with the estimate 3 um out and a pull 5 % above the push: with the latch (the default 3 um) the law keeps
    raising the pull to its seated margin.  Without it, it lowers the flux on the second reading.  That is how 1 in
    200 openings met the seat with the pull 7-9 % short, drifted 5-7 um off before three readings confirmed the
    contact, and was not landed: with the latch the largest lift-off after contact went from 2.5-5.3 to 0.6-3.0 um
    on the nominal, other-FEA, combined and 3000-rpm runs (docs/simulate.md)."""
    mag, m, law = _engaged_profile_law(profile_contact_latch=latch_m)

    def command(gap_m, y_meas, pull_over_push):
        y = HALF_STROKE_M - gap_m
        i = mag.current_for_force(gap_m, pull_over_push * (m.k_N_per_m * HALF_STROKE_M - m.F_v_N))
        return law.voltage(1e-3, y, 0.05, mag.flux(gap_m, i), i, 0.0, y_meas=y_meas), mag.R * i

    u, Ri = command(2.5e-6, HALF_STROKE_M, 1.05)
    assert u > Ri  # measured seated: the margin, with or without the latch
    u, Ri = command(3e-6, HALF_STROKE_M - 6e-6, 1.05)
    assert (u > Ri) == (latch_m > 0), (u, Ri)
    law.replan(HALF_STROKE_M - 3e-6, 0.05, 0.0, 0.0, 1e-3)  # a re-plan (or the seat confirmation's hand-back) ...
    u, Ri = command(3e-6, HALF_STROKE_M - 6e-6, 1.05)
    assert u <= Ri, (u, Ri)  # ... forgets the contact


@pytest.mark.parametrize("contact_gap_m", [SimConfig.profile_contact_gap_m, 0.0])
def test_with_its_estimate_at_the_seat_the_profile_law_pulls_above_the_spring(contact_gap_m):
    """The estimate 1.5 um from the seat (no seated measurement yet), arriving faster than the profile, with a
    pull 5 % above the model's push: with the default 2 um contact gap the law raises the pull to its seated
    margin (the 3000 rpm openings that arrived at ~0.1 m/s and were pushed 5-7 um back off the seat);
    without it the law only holds the spring's push and lowers the flux."""
    raising, u, Ri = _raises_the_flux(1.5e-6, 1.05, profile_contact_gap_m=contact_gap_m)
    assert raising == (contact_gap_m > 1.5e-6), (u, Ri)


def test_an_engagement_too_fast_for_any_feasible_profile_uses_the_full_rate():
    law = ProfileLanding(_published()["opener"], TABLE_B2, TABLE_B2.F_v_N,
                         SimConfig.noise_free(controller="profile").law, None, 2e-3)
    law.start(HALF_STROKE_M - 1.5e-3, 2.7, 0.05, 0.0)
    assert law.rho_used == pytest.approx(1.0) and law.profile(1.5e-3)[0] < 2.7


@pytest.mark.parametrize("name", ["opener", "closer"])
def test_the_capture_current_pulls_what_the_landing_profile_starts_with(name):
    """The feedforward's capture current and the landing law's profile are two views of one engagement: the
    pull of the capture current at the landing gap is the pull the profile planned from that engagement
    (spring, preload, less the profile's deceleration there) -- above it by 9 % (closer) and 15 % (opener)
    (measured; the profile's cap decelerates a little harder than v^2 / 2g).  The thesis' engagement
    current pulls about half of it: 56 of 102 N for the closer, 50 of 63 N for the opener (measured).
    """
    mag, m = _published()[name], TABLE_B2
    sign, ms = (1, OPENER_SETTINGS) if name == "opener" else (-1, CLOSER_SETTINGS)
    vi, vv = zip(*ms.v_engage_vs_i, strict=True)
    v_target = lambda i: float(np.interp(i, vi, vv))  # noqa: E731
    i = capture_current(mag, m, sign, 0.0, TESTBENCH_F1, v_target, ms.i_engage_A, 40.0)
    y = HALF_STROKE_M - LANDING_GAP_M
    law = ProfileLanding(mag, m, sign * m.F_v_N, SimConfig.noise_free().law, None, 2e-3)
    law.start(y, v_target(i), mag.flux(LANDING_GAP_M, i), 0.0)
    v, dv_dg = law.profile(LANDING_GAP_M)
    F_profile = m.k_N_per_m * y - sign * m.F_v_N - m.m_kg * v * dv_dg
    assert v == pytest.approx(v_target(i), rel=0.01)
    assert F_profile <= mag.force(LANDING_GAP_M, i) <= 1.2 * F_profile, (mag.force(LANDING_GAP_M, i), F_profile)
    assert mag.force(LANDING_GAP_M, ms.i_engage_A) < 0.85 * F_profile
    # never below the thesis' current, and no more than it where the need is below its pull
    assert i > ms.i_engage_A
    assert capture_current(mag, m, sign, 0.0, TESTBENCH_F1, lambda i: 3.0, ms.i_engage_A, 40.0) == ms.i_engage_A


def test_the_capture_current_keeps_a_stiffer_springs_closing_from_stalling_short_of_the_seat(monkeypatch):
    """Published model, spring 10 % stiffer (the controller estimates it in closed loop), 12 cycles: with the
    thesis' engagement current the closer arrives with half the pull its profile needs, the bridge saturates
    for up to 1.2 ms while the armature slows far from the seat, and the wound-up integral brings it in
    harder; raised to the capture current 1 mm before the landing gap it saturates about half as long.
    Measured: closer mean 0.057 against 0.044 m/s, 680 against 375 saturated samples (6 cycles, before the
    seat confirmation drew the sensors' noise differently: 0.065 against 0.045 m/s).
    """
    saturated = []
    voltage = ProfileLanding.voltage

    def spy(self, t, y, yd, lam, i, F_d, y_meas=None):
        u = voltage(self, t, y, yd, lam, i, F_d, y_meas)
        if self.F_pre < 0:  # the closer's law
            saturated.append(u > self.settings.supply_V)
        return u

    monkeypatch.setattr(ProfileLanding, "voltage", spy)
    out = {}
    for lead in (SimConfig.capture_lead_m, 0.0):
        saturated.clear()
        doc, _ = run_simulation(dataclasses.replace(SimConfig(), capture_lead_m=lead), 12, "random:1:5",
                                scenario=Scenario(stiffness_scale=1.1))
        iv = [c["closer"]["impact_velocity_m_per_s"] for c in doc["cycles"]]
        out[lead] = (all(c["closer"]["landed"] for c in doc["cycles"]), float(np.mean(iv)), sum(saturated))
    (landed, iv_on, sat_on), (_, iv_off, sat_off) = out[SimConfig.capture_lead_m], out[0.0]
    assert landed and iv_on < 0.05 and iv_off > 0.055, out
    assert sat_on < 0.6 * sat_off, out


# -- the spring identified from the closing flight ----------------------------------------------------------
@pytest.mark.parametrize("scale", [0.9, 1.1])
def test_the_controller_identifies_a_wrong_spring_stiffness_from_the_closing_flight(scale):
    """Parameter recovery from the closed loop: the controller starts from the nominal k, the plant's spring is
    10 % off; after one closing flight its k is the plant's to 0.2 % (measured 0.04-0.06 %).  Without the
    option it keeps the nominal k.
    """
    k_true = scale * TABLE_B2.k_N_per_m
    doc, _ = run_simulation(SimConfig.noise_free(stiffness_estimate="flight"), 2, "random:1:5",
                            scenario=Scenario(stiffness_scale=scale))
    for c in doc["cycles"]:
        assert c["controller_stiffness_N_per_m"] == pytest.approx(k_true, rel=2e-3), c["controller_stiffness_N_per_m"]
    doc, _ = run_simulation(SimConfig.noise_free(stiffness_estimate="off"), 1, "random:1:5",
                            scenario=Scenario(stiffness_scale=scale))
    assert doc["cycles"][0]["controller_stiffness_N_per_m"] == TABLE_B2.k_N_per_m


def test_with_the_identified_stiffness_the_softer_spring_opening_lands_and_without_it_does_not():
    """Published LPM, plant spring 10 % softer: the thesis' flatness law plans with the wrong k and no opening
    lands (negative control); identified from the first closing flight, every later opening lands softly.
    """
    runs = {}
    for ident in (False, True):
        cfg = SimConfig.noise_free(controller="flatness", stiffness_estimate="flight" if ident else "off")
        doc, _ = run_simulation(cfg, 4, "random:1:5", scenario=Scenario(stiffness_scale=0.9))
        runs[ident] = [c["opener"] for c in doc["cycles"]]
    assert not any(r["landed"] for r in runs[False]), [r["impact_velocity_m_per_s"] for r in runs[False]]
    later = runs[True][1:]  # the first opening comes before any closing flight
    assert all(r["landed"] and r["impact_velocity_m_per_s"] < 0.1 for r in later), \
        [(r["landed"], r["impact_velocity_m_per_s"]) for r in later]


#: The mechanism tests below plan with the gas estimate as it is: the pessimistic planning margin (the default)
#: would itself rescue the low-pressure openings their negative controls need to fail.
EXACT_GAS = {"gas_planning_margin_bar": 0.0}


# -- the spring moved by the landing's force bias at the seat (the default) ------------------------------------
@pytest.mark.parametrize("scale", [0.9, 1.1])
def test_the_landing_bias_at_the_seat_moves_the_controller_to_the_plants_spring_stiffness(scale):
    """Closed-loop parameter recovery from the opener's landing: the controller starts from the nominal k, the
    plant's spring is 10 % off; after the first landing its k is the plant's to 1 % (measured 0.7 % and
    0.2 %), and the next landings bring it closer.
    """
    k_true = scale * TABLE_B2.k_N_per_m
    doc, _ = run_simulation(SimConfig.noise_free(), 3, "random:1:5", scenario=Scenario(stiffness_scale=scale))
    err = [abs(c["controller_stiffness_N_per_m"] / k_true - 1) for c in doc["cycles"]]
    assert err[0] < 0.01 and err[-1] < err[0], err


@pytest.mark.slow
def test_with_the_landing_stiffness_estimate_the_softer_spring_lands_and_without_it_does_not():
    """Published LPM, plant spring 10 % softer, 12 random 1-5 bar cycles: the low-pressure openings (cycles 2,
    3, 11) come in too fast for the nominal k and are thrown off the seat (negative control); with the
    stiffness from the first landings every opening lands below 0.1 m/s.
    """
    runs = {}
    for est in ("landing", "off"):
        doc, _ = run_simulation(SimConfig.noise_free(stiffness_estimate=est, **EXACT_GAS), 12, "random:1:5",
                                scenario=Scenario(stiffness_scale=0.9))
        runs[est] = [c["opener"] for c in doc["cycles"]]
    assert not all(r["landed"] for r in runs["off"])
    assert all(r["landed"] and r["impact_velocity_m_per_s"] < 0.1 for r in runs["landing"]), \
        [(r["landed"], r["impact_velocity_m_per_s"]) for r in runs["landing"]]


def test_a_landing_that_turned_back_moves_no_stiffness_and_the_closing_flight_after_it_is_fitted():
    """Published LPM, spring 10 % softer, a constant 1.0 bar: the first opening comes in too fast and is thrown
    back, and its bias is not a spring's (it moved k +7 %, the wrong way, before the guard).  The closing
    flight after it is fitted instead: k within 0.2 % of the plant's (measured 0.05 %), and every later
    opening lands below 0.1 m/s.  Negative control: with the model's k no opening lands.
    """
    k_true = 0.9 * TABLE_B2.k_N_per_m
    doc, _ = run_simulation(SimConfig.noise_free(**EXACT_GAS), 3, "1.0", scenario=Scenario(stiffness_scale=0.9))
    c = doc["cycles"]
    assert not c[0]["opener"]["landed"]
    assert c[0]["controller_stiffness_N_per_m"] == pytest.approx(k_true, rel=2e-3)
    assert all(r["opener"]["landed"] and r["opener"]["impact_velocity_m_per_s"] < 0.1 for r in c[1:]), \
        [(r["opener"]["landed"], r["opener"]["impact_velocity_m_per_s"]) for r in c]
    off, _ = run_simulation(SimConfig.noise_free(stiffness_estimate="off", **EXACT_GAS), 3, "1.0",
                            scenario=Scenario(stiffness_scale=0.9))
    assert not any(r["opener"]["landed"] for r in off["cycles"])


def test_driving_the_releasing_coil_brings_a_low_pressure_opening_to_its_engagement_speed():
    """At 1.0 bar even the minimum landing current predicts too much energy and the closer must brake: driven at
    +V up to its braking current the opener engages within 0.03 m/s of the 2.3 m/s target (measured 2.309);
    free-wheeling only, more than 0.05 m/s too fast (measured 2.377; 2.53 before the gas estimate's pole was
    lowered to 3000 rad/s against sensor noise, which brings the free-wheeling case closer).
    """
    v = {}
    for drive in (True, False):
        _, tr = run_simulation(SimConfig.noise_free(brake_drive=drive, **EXACT_GAS), 1, "1.0", trace=True)
        x, vel = np.array(tr["x"]), np.array(tr["v"])
        v[drive] = vel[np.argmax(x > HALF_STROKE_M - LANDING_GAP_M)]
    target = OPENER_SETTINGS.v_engage_vs_i[0][1]
    assert abs(v[True] - target) < 0.03 and v[False] > target + 0.05, v


# -- honest landings ------------------------------------------------------------------------------------------
def test_a_lift_off_during_the_hold_is_counted_and_the_plant_state_stays_continuous():
    # a hold current far below what holds the armature against the spring (0.8 A pulls 208 / 290 N against a
    # push of 445 / 491 N), held for 20 ms: the hold free-wheels the landing's current down towards it (a few
    # mA per ms at the seat's inductance), and once it is below the push's current the armature must leave
    # the seat.  (With the default 2 ms hold the current stays above it: the lift-offs this test once saw
    # were landings thrown off the seat after contact, which the profile law's seated margin prevents.)
    cfg = SimConfig.noise_free(i_hold_A=0.8, hold_band_A=0.05, hold_s=20e-3)
    mags = _published()
    cycles, tr = simulate_cycles(PlantModel(mags), ControllerModel(mags), [2.0, 2.0], cfg, trace=True)
    strokes = [c[d] for c in cycles for d in ("open", "close")]
    assert any(r["lift_offs"] > 0 for r in strokes), [r["lift_offs"] for r in strokes]
    failed = [r for r in strokes if r["lift_offs"] > 0]
    assert all(not r["landed"] for r in failed) and all(r["max_lift_off_m"] > cfg.liftoff_tolerance_m for r in failed)
    # no reset of the plant: position moves at most |v| dt per sample, velocity never jumps except at a stop
    x, v, t = np.array(tr["x"]), np.array(tr["v"]), np.array(tr["t"])
    dx = np.abs(np.diff(x))
    vmax = np.maximum(np.abs(v[1:]), np.abs(v[:-1]))
    assert np.all(dx <= vmax * np.diff(t) * 1.5 + 1e-9), float(np.max(dx - vmax * np.diff(t)))


def test_a_bouncing_stop_is_counted_as_bounces():
    cfg = SimConfig.noise_free()
    mags = _published()
    cycles, _ = simulate_cycles(PlantModel(mags, restitution=0.6), ControllerModel(mags), [2.0], cfg)
    rec = [cycles[0][d] for d in ("open", "close")]
    assert all(r["bounces"] > 0 for r in rec), [(r["impacts"], r["impact_velocity_m_per_s"]) for r in rec]
    # the rebounds are slower than the first contact (restitution 0.6), and each bounce is a new contact
    assert all(r["impacts"] == r["bounces"] + 1 for r in rec)
    plastic, _ = simulate_cycles(PlantModel(mags), ControllerModel(mags), [2.0], SimConfig.noise_free())
    assert sum(plastic[0][d]["bounces"] for d in ("open", "close")) < sum(r["bounces"] for r in rec)


# -- energy bookkeeping ---------------------------------------------------------------------------------------
def cycle_energy_books(sim: CycleSimulation, cfg: SimConfig):
    """Run a hold and two strokes; return (supply [J], supply - losses - stored change - work [J], the parts)."""
    p = sim.plant

    def stored():
        return sim.o.stored_energy(p.x) + sim.c.stored_energy(p.x)

    W0, E0 = stored(), dict(zip(ENERGY_NAMES, p.energy, strict=True))
    sim.hold(sim.c, sim.o, cfg.hold_s)
    sim.stroke(sim.o, sim.c, 3.0)
    sim.stroke(sim.c, sim.o, 0.0)
    E = {k: v - E0[k] for k, v in zip(ENERGY_NAMES, p.energy, strict=True)}
    supply = E["supply_opener_J"] + E["supply_closer_J"]
    losses = E["copper_opener_J"] + E["copper_closer_J"] + E["eddy_opener_J"] + E["eddy_closer_J"]
    return supply, supply - (losses + (stored() - W0) + E["work_on_armature_J"]), E


@pytest.mark.parametrize("R_e", [0.0, 4.0])
def test_energy_drawn_equals_losses_plus_stored_energy_change_plus_work_over_a_cycle(R_e):
    """Supply = copper + eddy + change of the stored magnetic energy + electromagnetic work on the armature.

    At 5 us RK4 steps (four per control period) it closes to 9e-8 (R_e 0) and 1.5e-8 (R_e 4) of the supply
    energy; at 10 us to 1.0e-6 and 1.0e-7, at the default single 20 us step to 8.7e-7 and 6.5e-7 (measured).
    The error does not fall as h^4 at these steps: the stops' contacts and the diodes' turn-offs are located
    by regula falsi inside a step, and at 10 us one of them falls badly for R_e 0.
    """
    cfg = SimConfig.noise_free(substeps=4)
    mags = _published()
    nominal = {k: v[0] for k, v in nominal_references(mags, TABLE_B2, cfg.reference).items()}
    eddy = {"opener": R_e, "closer": R_e}
    sim = CycleSimulation(PlantModel(mags, eddy_R_ohm=eddy), ControllerModel(mags, eddy_R_ohm=eddy, nominal=nominal),
                          cfg)
    supply, balance, E = cycle_energy_books(sim, cfg)
    assert supply > 0.1 and E["work_on_armature_J"] != 0.0
    assert (E["eddy_opener_J"] > 0) == (R_e > 0)
    assert abs(balance) <= 2e-7 * supply, (balance, supply)
    # returned energy: the discharges at -V put energy back into the supply
    assert E["returned_opener_J"] + E["returned_closer_J"] > 0.0


def test_energy_per_cycle_is_reported_with_its_split():
    doc, _ = run_simulation(SimConfig.noise_free(), 2, "3")
    e = doc["energy_per_cycle_J"]
    assert set(e) == {"supply_J", "returned_J", "copper_J", "eddy_J", "work_on_armature_J", "hysteresis_J"}
    assert e["hysteresis_J"] is None  # the published LPM has no loop data
    assert e["supply_J"] > e["copper_J"] > 0 and e["returned_J"] > 0
    rec = doc["cycles"][0]["opener"]["energy"]
    assert rec["supply_J"] == pytest.approx(doc["cycles"][0]["opener"]["energy_J"])


@pytest.mark.slow
def test_engine_speed_blows_down_through_both_exhaust_valves_with_a_gas_shape_over_the_stroke():
    doc, _ = run_simulation(SimConfig.noise_free(), 1, "3", scenario=Scenario(rpm=3000.0))
    c = doc["config"]
    assert c["exhaust_valves"] == 2
    shape = c["observer_gas_shape_at_speed"]
    assert shape["fit_lift_range_m"] == [0.0, 0.008] and shape["f1_at_full_lift"] > 0.1
    assert tuple(c["observer_gas_shape"]) == (shape["c1"], shape["c2_per_m"], shape["c3_per_m2"])
    one = dataclasses.replace(GasParams(rpm=3000.0), exhaust_valves=1)
    from fit.gas_fit import fit_f1_stroke

    assert fit_f1_stroke(one)["f1_at_full_lift"] > shape["f1_at_full_lift"]  # two valves empty it faster


def test_nominal_references_are_memoised_by_their_inputs_and_equal_a_fresh_optimisation():
    """Equal inputs: a copy of the first result, equal to a new optimisation (cleared memo); a changed landing
    setting or mechanics optimises anew; what a caller does to its copy does not reach the memo."""
    from clapper_control import landing as L

    mags, cfg = _published(), SimConfig.noise_free()
    L._NOMINAL_MEMO.clear()
    first = nominal_references(mags, TABLE_B2, cfg.reference)
    hits, misses = L.nominal_memo_stats["hits"], L.nominal_memo_stats["misses"]
    # another SimConfig (its seed differs) with the same reference settings: the seed is not an input
    again = nominal_references(_published(), TABLE_B2, dataclasses.replace(cfg, seed=7).reference)
    assert (L.nominal_memo_stats["hits"], L.nominal_memo_stats["misses"]) == (hits + 1, misses)
    again["opener"][1]["nit"] = -1
    # the change did not leak
    assert nominal_references(mags, TABLE_B2, cfg.reference)["opener"][1] == first["opener"][1]
    L._NOMINAL_MEMO.clear()
    fresh = nominal_references(mags, TABLE_B2, cfg.reference)
    assert L.nominal_memo_stats["misses"] == misses + 1
    for name in ("opener", "closer"):
        for t in np.linspace(0.0, first[name][0].tf, 50):
            assert again[name][0](t) == fresh[name][0](t) == first[name][0](t)
    assert first["opener"][1] == fresh["opener"][1]
    for other in (dataclasses.replace(cfg, v_final_m_per_s=0.05), dataclasses.replace(cfg, supply_V=36.0)):
        n = L.nominal_memo_stats["misses"]
        nominal_references(mags, TABLE_B2, other.reference)
        assert L.nominal_memo_stats["misses"] == n + 1
    n = L.nominal_memo_stats["misses"]
    nominal_references(mags, dataclasses.replace(TABLE_B2, k_N_per_m=1.1 * TABLE_B2.k_N_per_m),
                       cfg.reference)
    assert L.nominal_memo_stats["misses"] == n + 1


@pytest.mark.slow
def test_planning_on_a_pessimistic_gas_estimate_keeps_the_noisy_low_pressure_openings_landing():
    """Real sensors (the defaults), published LPM, spring 10 % softer, 20 cycles at 1-2 bar: the gas estimate's noise
    (+-2 bar) makes some openings come in too fast when the feedforward plans with the estimate as it is (75 %
    landed, 1.6 m/s measured); planned with 2 bar less, every opening lands below 0.1 m/s (measured 0.071)."""
    res = {}
    for margin in (2.0, 0.0):
        doc, _ = run_simulation(SimConfig(gas_planning_margin_bar=margin), 20, "random:1:2",
                                scenario=Scenario(stiffness_scale=0.9))
        res[margin] = doc["summary"]["opener"]
    assert res[2.0]["landed_fraction"] == 1.0 and res[2.0]["impact_velocity_m_per_s"]["max"] < 0.1, res[2.0]
    assert res[0.0]["landed_fraction"] < 0.95, res[0.0]


@pytest.mark.parametrize("kind", ["profile", "flatness", "pi", "lti-linear", "lti-saturable"])
def test_every_landing_law_is_a_landing_law_and_with_mech_returns_a_new_value(kind):
    from clapper_control.landing import LandingLaw, landing_law

    mech = TABLE_B2
    law = landing_law(kind, _published()["opener"], mech, mech.F_v_N, SimConfig.noise_free().law, None, 2e-3)
    assert isinstance(law, LandingLaw)
    stiffer = dataclasses.replace(mech, k_N_per_m=1.1 * mech.k_N_per_m)
    new = law.with_mech(stiffer)
    assert new is not law and new.mech == stiffer and law.mech == mech  # the old law is untouched


def _closing_flight(k_true, steps=False, seed=0):
    """A closing flight of the published mechanics with the spring k_true: (t, measured y, magnet force)."""
    m = TABLE_B2
    F_pre = -m.F_v_N
    rng = np.random.default_rng(seed)
    y, v, h, out = -3.7e-3, 0.0, 1e-6, []
    for n in range(2200):  # 2.2 ms in 1 us steps, sampled every 20 us
        Fm = 20.0 + 30.0 * n * h / 2.2e-3  # the landing coil's pull rising as it closes in [N]
        if n % 20 == 0:
            y_meas = y + rng.normal(0.0, 5e-6)
            if steps and -2.6e-3 < y < 0.0:  # the coarse mid-stroke position: 1 mm steps
                y_meas = np.floor(y / 1e-3) * 1e-3 + 0.5e-3
            out.append((n * h, y_meas, Fm))
        a = (-k_true * y + F_pre + Fm - m.b_N_s_per_m * v) / m.m_kg
        y, v = y + v * h + 0.5 * a * h * h, v + a * h
    return out


def test_the_closing_flight_fit_recovers_the_spring_and_refuses_a_flight_it_cannot_describe():
    """A clean flight (5 um position noise) gives the plant's k to 1 % (measured 0.3 %); one whose mid-stroke
    position comes in 1 mm steps fits badly and is refused -- fitted anyway it reads the spring 10 % low.
    """
    m, k_true = TABLE_B2, 0.9 * TABLE_B2.k_N_per_m
    k = flight_stiffness(_closing_flight(k_true), m, -m.F_v_N)
    assert k == pytest.approx(k_true, rel=0.01)
    stepped = _closing_flight(k_true, steps=True)
    assert flight_stiffness(stepped, m, -m.F_v_N) is None
    k_bad = flight_stiffness(stepped, m, -m.F_v_N, max_rms_m=np.inf)
    assert abs(k_bad / k_true - 1.0) > 0.05, k_bad / k_true


@pytest.mark.parametrize("stall_speed", [SimConfig.stall_speed_m_per_s, 0.0])
def test_an_armature_stalling_short_of_the_landing_gap_is_handed_to_the_landing_law(stall_speed):
    """2 mm from the seat at 0.3 m/s (3000 rpm with a 10 % stiffer spring: the gas the feedforward did not
    expect stopped it there) the landing law takes over; left to the feedforward, the current climbed to 27 A
    on the stalled armature, which then came in at 2 m/s (measured on the identified model; with the hand-over
    that opening landed at 0.093 m/s, and the 200-cycle row went from 98.5 to 99.5 % landed).  Without it
    (stall speed 0) the feedforward keeps the stroke.
    """
    mags = _published()
    cfg = SimConfig.noise_free(stall_speed_m_per_s=stall_speed)
    nominal = {k: v[0] for k, v in nominal_references(mags, TABLE_B2, cfg.reference).items()}
    sim = CycleSimulation(PlantModel(mags), ControllerModel(mags, nominal=nominal), cfg)
    st = sim._start_stroke(sim.o, sim.c, 3.0)
    st.moved, st.t_moved, st.n = True, 0.0, 1
    y, lam = HALF_STROKE_M - 2.0e-3, mags["opener"].flux(2.0e-3, 15.0)
    s = Sample(15.0, lam, 0.0, y, y, 0.3, 0.0, 0.0)
    sim._feedforward_voltage(st, s)
    assert st.mode == ("landing" if stall_speed > 0 else "feedforward")
    # at speed the same gap is ordinary flight: no hand-over before the landing gap
    st2 = sim._start_stroke(sim.o, sim.c, 3.0)
    st2.moved, st2.t_moved, st2.n = True, 0.0, 1
    sim._feedforward_voltage(st2, Sample(15.0, lam, 0.0, y, y, 2.0, 0.0, 0.0))
    assert st2.mode == "feedforward"


@pytest.mark.parametrize("settle_s", [0.5e-3, 0.0])
def test_seated_by_the_measurement_the_landing_law_settles_the_armature_before_the_hold(settle_s):
    """The hold's on-off regulation to 4 A pulls hard, so a false seat must not start it: in 1000 identified
    nominal cycles one opening stalled 6 um short while its measured position read seated, and the hold brought it
    in at 0.12 m/s.  Seated by the measurement, the landing law (pull at contact 10 % over the push) keeps the
    coil for ``settle_s`` (0.5 ms: 25 control periods) before the hold; with ``settle_s`` 0 (the default, since it
    costs openings at engine speed: docs/simulate.md) the hold starts at once.
    """
    mags = _published()
    cfg = SimConfig.noise_free(settle_s=settle_s)
    sim = CycleSimulation(PlantModel(mags), ControllerModel(mags), cfg)
    st = sim._start_stroke(sim.o, sim.c, 3.0)
    st.moved, st.t_moved, st.n = True, 0.0, 1
    y = HALF_STROKE_M - 1.4e-3
    sim._feedforward_voltage(st, Sample(8.0, mags["opener"].flux(1.4e-3, 8.0), 0.0, y, y, 1.0, 0.0, 0.0))
    assert st.mode == "landing"
    seat = Sample(1.5, mags["opener"].flux(0.0, 1.5), 0.0, HALF_STROKE_M, HALF_STROKE_M, 0.0, 0.0, 0.0)
    modes = []
    for _ in range(60):
        sim._landing_voltage(st, seat)
        modes.append(st.mode)
        if st.mode == "hold":
            break
        sim.t += cfg.bridge.dt_control_s
    assert modes.index("hold") == round(settle_s / cfg.bridge.dt_control_s)


def _false_seat(cfg: SimConfig, gap_m: float, pull_over_push: float, closing: bool = True, trace: bool = False):
    """A stroke the controller has just read seated while the armature stands ``gap_m`` off its seat, at rest,
    pulled with ``pull_over_push`` times the spring's push there: the simulation and the stroke, both at the
    moment the hold would start."""
    mags = _published()
    sim = CycleSimulation(PlantModel(mags), ControllerModel(mags), cfg, trace=trace)
    land, other = (sim.c, sim.o) if closing else (sim.o, sim.c)
    st = sim._start_stroke(land, other, 0.0)  # (an opening at zero EVO pressure: no gas)
    name = "closer" if closing else "opener"
    y = HALF_STROKE_M - gap_m
    push = TABLE_B2.k_N_per_m * y + (TABLE_B2.F_v_N if closing else -TABLE_B2.F_v_N)
    i = mags[name].current_for_force(gap_m, pull_over_push * push)
    sim.plant.x, sim.plant.v = st.sign * y, 0.0
    land.lam, other.lam = mags[name].flux(gap_m, i), 0.0
    sim.sensors.reset_at_zero(land)
    st.moved, st.t_moved, st.n = True, sim.t, 1
    st.observer.pin(y)
    st.law.start(y, 0.0, land.lam, 0.0)
    st.t_land0 = sim.t - 5e-3  # its reference has long ended
    st.mode, st.t_seated = "hold", sim.t  # read seated by the measurement
    return sim, st


@pytest.mark.parametrize("confirm_s", [SimConfig.seat_confirm_s, 0.0])
def test_a_false_seat_a_few_micrometres_out_is_handed_back_to_the_landing_law(confirm_s):
    """A closing that stalled 10 um short with a pull 10 % below the push and read seated: the hold's rise to 4 A
    pulls it onto the seat at 0.17 m/s (as the spring x 0.9 first closing of seed 1 came in at 0.219 m/s, and the
    1000-cycle opening of seed 0 at 0.122).  With the seat confirmation (the default 0.3 ms) the measured 10 um
    hands it back to the landing law, which re-plans and lands it at 0.036 m/s."""
    cfg = SimConfig.noise_free(seat_confirm_s=confirm_s)
    sim, st = _false_seat(cfg, 10e-6, 0.9, trace=True)
    confirmed = sim._transition(st)
    sim.hold(st.land, st.other, cfg.hold.hold_s - confirmed, after_stroke=True)
    assert len(st.book.impacts) == 1 and st.book.lift_offs == 0
    assert confirmed == pytest.approx(confirm_s)
    modes = sim.tr["mode"]
    # the trace's modes: one hold after the stroke however often the confirmation hands it back (the figures and
    # the bench count strokes by the holds' starts)
    assert sum(1 for k, m in enumerate(modes) if m == "hold" and (k == 0 or modes[k - 1] != "hold")) == 1
    if confirm_s:
        assert st.book.impacts[0] < 0.08, st.book.impacts
        assert "landing" in modes[modes.index("confirm"):]  # handed back
    else:
        assert st.book.impacts[0] > 0.12, st.book.impacts


def test_a_stroke_handed_back_by_the_seat_confirmation_is_re_planned_and_forgets_its_contact():
    """The false seat above, but the contact was measured (the profile law's latch set) while its reference still
    ran: handed back, the law re-plans from where the armature is and lands it at 0.033 m/s.  Kept latched, the
    law would pull with its seated margin from 10 um out (0.094 m/s measured without the re-plan)."""
    cfg = SimConfig.noise_free()
    sim, st = _false_seat(cfg, 10e-6, 0.9)
    st.t_land0 = sim.t
    st.law.contact = True
    confirmed = sim._transition(st)
    sim.hold(st.land, st.other, cfg.hold.hold_s - confirmed, after_stroke=True)
    assert st.book.impacts and max(st.book.impacts) < 0.06, st.book.impacts
    assert st.replans == 0  # the hand-back's re-plan is not one of the time-out's max_replans


@pytest.mark.parametrize("confirm_s", [2e-3, 3e-3, -1e-4])
def test_a_seat_confirmation_not_inside_the_hold_is_refused(confirm_s):
    mags = _published()
    with pytest.raises(ValueError, match="seat_confirm_s"):
        simulate_cycles(PlantModel(mags), ControllerModel(mags), [2.0], SimConfig.noise_free(seat_confirm_s=confirm_s))


@pytest.mark.parametrize("sigmas", [SimConfig.unseat_sigmas, 0.0])
def test_the_seat_confirmation_reads_unseated_beyond_the_readings_noise_not_within_it(sigmas):
    """Seated on the opener at 1.2 A with realistic sensors: the pull is below the push, so the armature lifts up
    to 4 um (within the lift-off tolerance) before the hold's rising current pulls it back.  With the threshold at
    three standard deviations of one reading there (``Sensors.gap_variance``: 4.4 um at 1.2 A) it was read
    unseated on 1 of 40 seeds; on the fixed 7 um alone the noise handed 13 of them back to the landing law."""
    unseated = 0
    for seed in range(40):
        sim, st = _false_seat(dataclasses.replace(SimConfig(seed=seed), unseat_sigmas=sigmas), 0.0, 1.0,
                              closing=False)
        st.land.lam = sim.views[1].ctrl.flux(0.0, 1.2)
        sim.sensors.reset_at_zero(st.land)
        assert sim._stroke_step(st)
        unseated += not sim._seat_holds(st)
    if sigmas:
        assert unseated <= 3
    else:
        assert unseated >= 8


@pytest.mark.slow
def test_engine_speed_landings_against_a_late_slow_blowdown_are_softer_with_the_controller_s_blowdown_model():
    """3000 rpm with the plant's gas off the controller's (discharge coefficient x 0.8, EVO 5 deg late), 4-5 bar.

    The landing's frozen gas held along the shape f1 still pushes ~100 N at the seat where the cylinder is
    nearly empty; the bias estimate lags that fall and the landing law under-brakes.  Propagated by the
    controller's own (nominal) blowdown model it follows the cylinder: noise-free, every opening lands softer
    than the softest one without it (0.032-0.035 against 0.046-0.054 m/s when written).
    """
    sc = Scenario(rpm=3000.0, discharge_scale=0.8, evo_crank_offset_deg=5.0)
    impacts = {}
    for blowdown in (True, False):
        cfg = dataclasses.replace(SimConfig.noise_free(), landing_blowdown=blowdown)
        doc, _ = run_simulation(cfg, 4, "random:4:5", scenario=sc)
        impacts[blowdown] = [c["opener"]["impact_velocity_m_per_s"] for c in doc["cycles"]]
        assert all(c["opener"]["landed"] for c in doc["cycles"])
    assert max(impacts[True]) < min(impacts[False])


@pytest.mark.parametrize("estimator", ["poles", "kalman"])
def test_the_landing_observer_s_blowdown_clock_starts_at_the_command_as_the_cylinder_s(monkeypatch, estimator):
    """The controller commands the exhaust valve, so it knows the blowdown's time (its crank angle at speed): at
    the landing's start the observer's gas clock equals the plant cylinder's time since the command (with
    either estimator)."""
    import clapper_control.cycle as cy

    sims, clocks = [], []
    start = cy.CycleSimulation._start_stroke
    to_bias = Observer.to_bias

    def spy_start(self, *a):
        sims.append(self)
        return start(self, *a)

    def spy_bias(self, limit_N, t_gas=0.0):
        if self.blowdown is not None:
            clocks.append((t_gas, sims[-1].plant.t_gas))
        return to_bias(self, limit_N, t_gas)

    monkeypatch.setattr(cy.CycleSimulation, "_start_stroke", spy_start)
    monkeypatch.setattr(Observer, "to_bias", spy_bias)
    cfg = dataclasses.replace(SimConfig.noise_free(), estimator=estimator)
    doc, _ = run_simulation(cfg, 2, "4", scenario=Scenario(rpm=3000.0))
    assert all(c["opener"]["landed"] for c in doc["cycles"])
    assert len(clocks) == 2 and all(t > 2e-3 for t, _ in clocks)
    for t_obs, t_plant in clocks:
        assert t_obs == pytest.approx(t_plant, abs=1e-9)
