"""Controller foundation (issue 6, partial): flat maps, the Lambert-W branch, the SLSQP
reference trajectory's constraints, and the plant's energy and diode behaviour.
"""

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from clapper_control.config import SimConfig
from clapper_control.flatness import flat_current, flat_states, optimise_reference
from clapper_control.models import ControllerModel, PlantModel
from clapper_control.observer import Observer
from clapper_control.plant import MagnetChannel, Plant
from clapper_control.sensors import lpm_gap
from clapper_control.simulation import simulate_cycles
from lpm.circuit import constant_waveform, lpm_curve, simulate_circuit
from lpm.gas import TESTBENCH_F1, GasParams
from lpm.magnets import SaturableMagnet
from lpm.mechanics import TABLE_B2, MechParams
from lpm.published import HALF_STROKE_M as S2
from lpm.saturable import TABLE_B1

MECH = TABLE_B2


@pytest.fixture(scope="module", params=["opener", "closer"])
def landing(request):
    name = request.param
    mag = SaturableMagnet(TABLE_B1[name], 0.51 if name == "opener" else 0.46)
    F_pre = MECH.F_v_N if name == "opener" else -MECH.F_v_N
    v0, i0, tf = (2.58, 5.5, 2.35e-3) if name == "opener" else (2.34, 7.0, 2.60e-3)
    ref, info = optimise_reference(mag, MECH, F_pre, S2 - 1.5e-3, v0, i0, tf)
    return mag, F_pre, v0, i0, ref, info


def test_lambert_w_branch_gives_the_force_over_the_operating_range():
    mag = SaturableMagnet(TABLE_B1["opener"], 0.51)
    for gap in (0.02e-3, 0.5e-3, 1.5e-3, 4e-3):
        for i in (0.5, 5.5, 20.0, 40.0):
            F = mag.force(gap, i)
            # deep saturation (0.02 mm, 40 A: u = i g ~ 30) leaves ~8 digits in 1 - Phi(u)
            assert flat_current(mag, S2 - gap, F) == pytest.approx(i, rel=1e-7)


def test_reference_trajectory_satisfies_every_table_5_1_constraint(landing):
    mag, F_pre, v0, i0, ref, info = landing
    assert info["success"], info["message"]
    y0, yd0, ydd0, _ = ref(0.0)
    yf, ydf, yddf, _ = ref(ref.tf)
    assert y0 == pytest.approx(S2 - 1.5e-3, abs=1e-9) and yd0 == pytest.approx(v0, abs=1e-6)
    assert ydd0 == pytest.approx(info["a0"], rel=1e-6)  # the acceleration the initial current makes
    assert yf == pytest.approx(S2, abs=1e-9) and 0 <= ydf <= 0.1 and abs(yddf) < 1e-3
    ts = np.linspace(0, ref.tf, 400)
    vals = np.array([ref(t) for t in ts])
    assert np.all(vals[:, 1] >= 0)  # velocity sign
    F_req = MECH.m_kg * vals[:, 2] + MECH.b_N_s_per_m * vals[:, 1] + MECH.k_N_per_m * vals[:, 0] - F_pre
    assert np.all(F_req >= -1e-6)  # attractive force only (the acceleration bound)
    volts = np.array([flat_states(mag, MECH, F_pre, tuple(r))[2] for r in vals[1:]])
    assert np.max(np.abs(volts)) <= 42.0 * (1 + 1e-4)
    i_start = flat_states(mag, MECH, F_pre, tuple(vals[0]))[0]
    assert i_start == pytest.approx(i0, rel=1e-6)


def test_flat_maps_fed_through_the_plant_reproduce_the_trajectory(landing):
    mag, F_pre, v0, i0, ref, info = landing
    _, lam0, _ = flat_states(mag, MECH, F_pre, ref(0.0))

    def rhs(t, s):
        y, yd, lam = s
        i = mag.current(S2 - y, lam)
        F = mag.force(S2 - y, i)
        v = flat_states(mag, MECH, F_pre, ref(t))[2]
        return [yd, (F - MECH.b_N_s_per_m * yd - MECH.k_N_per_m * y + F_pre) / MECH.m_kg, v - mag.R * i]

    y0 = ref(0.0)
    sol = solve_ivp(rhs, (0, ref.tf * 0.999), [y0[0], y0[1], lam0], method="LSODA", rtol=1e-10,
                    atol=[1e-12, 1e-9, 1e-12], dense_output=True)
    err = max(abs(sol.sol(t)[0] - ref(t)[0]) for t in np.linspace(0, ref.tf * 0.999, 80))
    assert err < 1e-7  # 0.1 um over the 1.5 mm landing, open loop


def _plant(mech, mags=None, R_e_closer=0.0):
    mags = mags or {m: SaturableMagnet(TABLE_B1[m], 0.5) for m in ("opener", "closer")}
    o = MagnetChannel(mags["opener"], +1)
    c = MagnetChannel(mags["closer"], -1, R_e=R_e_closer)
    return Plant(mech, o, c, GasParams())


def test_free_oscillation_without_damping_or_magnets_conserves_mechanical_energy():
    mech = MechParams(m_kg=0.116, b_N_s_per_m=0.0, k_N_per_m=117.010e3, F_v_N=0.0)
    p = _plant(mech)
    p.x, p.v = -3.0e-3, 0.0
    E0 = 0.5 * mech.k_N_per_m * p.x ** 2
    h = 10e-6
    worst = 0.0
    for _ in range(2000):  # 20 ms, three periods
        p.step(h, 0.0, 0.0)
        E = 0.5 * mech.m_kg * p.v ** 2 + 0.5 * mech.k_N_per_m * p.x ** 2
        worst = max(worst, abs(E / E0 - 1))
    assert worst < 1e-6


def test_minus_42_volt_mode_stops_at_zero_current():
    p = _plant(MechParams())
    p.x, p.v = -S2, 0.0
    p.c.lam = p.c.mag.flux(0.0, 4.0)
    seen_zero = None
    for k in range(2000):
        p.step(10e-6, 0.0, -42.0)
        i = p.c.mag.current(S2 + p.x, p.c.lam)
        assert i >= 0.0
        if i == 0.0 and seen_zero is None:
            seen_zero = k
    assert seen_zero is not None and p.c.lam == 0.0  # the diodes hold it at zero from then on


def test_observer_converges_to_the_true_gas_amplitude_on_a_noiseless_plant():
    """Free release from the closed stop against a gas force of exactly the observer's form; the
    observer starts at the 1 bar equivalent and must find the true 3.5 bar one.
    """
    f1c = TESTBENCH_F1
    gas = GasParams()
    gam_true = 3.5e5 * gas.C_gf * gas.A_v_m2

    def f1(y):
        L = y + S2
        return max(f1c[0] + f1c[1] * L + f1c[2] * L * L, 0.0)

    def rhs(t, s):
        y, v = s
        return [v, (-MECH.b_N_s_per_m * v - MECH.k_N_per_m * y + MECH.F_v_N - gam_true * f1(y)) / MECH.m_kg]

    dt = 20e-6
    ts = np.arange(0, 2.2e-3, dt)
    sol = solve_ivp(rhs, (0, ts[-1]), [-S2, 0.0], t_eval=ts, rtol=1e-10, atol=1e-13)
    obs = Observer(MECH, MECH.F_v_N, 3000.0, f1c, gamma0=1e5 * gas.C_gf * gas.A_v_m2, gas=True)
    obs.z = [-S2, 0.0, obs.z[2]]
    for y in sol.y[0][:-1]:  # each update predicts the next sample's state
        obs.update(dt, float(y), lambda yy: 0.0)
    assert sol.y[0][-1] + S2 < 5.5e-3  # still where f1 > 0: the gas is observable throughout
    # from 71 % low to within 5 %: the gain l3 = -w0^3 m / f1(y) freezes the error poles at -w0, but f1
    # falls 5x along the way, so the error system is time-varying and overshoots by a few per cent
    assert obs.z[2] / gam_true == pytest.approx(1.0, abs=0.05)


@pytest.mark.parametrize("controller", [
    "profile",
    pytest.param("flatness", marks=pytest.mark.xfail(
        strict=True, reason="issue 14: with the thesis' law the 5 bar opening re-seats after a 5.5 um lift-off, "
                            "just over the 5 um of the honest landing criterion (impacts 0.06 m/s)"))])
def test_a_short_multi_cycle_run_lands_every_cycle_softly_with_flux_sensing(controller):
    mags = {m: SaturableMagnet(TABLE_B1[m], 0.51 if m == "opener" else 0.46) for m in ("opener", "closer")}
    cfg = SimConfig.noise_free(sensing="flux", controller=controller)
    cycles, _ = simulate_cycles(PlantModel(mags), ControllerModel(mags), [1.0, 5.0, 2.5, 4.0], cfg)
    for c in cycles:
        for d in ("open", "close"):
            r = c[d]
            assert r["landed"], (c["evo_bar"], d)
            assert r["impact_velocity_m_per_s"] < 0.1, (c["evo_bar"], d, r["impact_velocity_m_per_s"])
            assert r["peak_current_A"] <= 40.0
    # the observer saw the pressure: its estimate orders the cycles like the true EVO pressures
    est = [c["open"]["gas_estimate_bar"] for c in cycles]
    assert est[1] > est[3] > est[2] > est[0]


def test_without_the_feedforward_the_high_pressure_opening_does_not_land():
    """The check above can fail: with the landing coil's minimum current only (no energy
    feedforward, no braking), 5 bar stalls the armature or slams it.
    """
    mags = {m: SaturableMagnet(TABLE_B1[m], 0.51 if m == "opener" else 0.46) for m in ("opener", "closer")}
    cfg = SimConfig.noise_free(sensing="flux", brake=False)
    never = ((0.0, 50.0), (40.0, 50.0))  # a target engagement velocity no current can reach: minimum current
    cfg = dataclasses.replace(cfg, opener=dataclasses.replace(cfg.opener, v_engage_vs_i=never),
                              closer=dataclasses.replace(cfg.closer, v_engage_vs_i=never))
    cycles, _ = simulate_cycles(PlantModel(mags), ControllerModel(mags), [5.0], cfg)
    r = cycles[0]["open"]
    assert not r["landed"] or r["impact_velocity_m_per_s"] > 0.1


@pytest.mark.parametrize("cfg", [SimConfig.noise_free(), SimConfig()], ids=["noise-free", "realistic"])
def test_initialisation_swing_brings_the_armature_from_rest_onto_the_closer(cfg):
    """Fig. 5.2: alternate half-period pulses pump the spring-mass up in resonance; the closer
    catches and holds it.  Then the first cycle runs from that hold.  With the realistic sensors the seat is
    the measured gap within 3 sigma of the sensors' noise: asking for 1 um, the swing never ended (0.15 s).
    """
    mags = {m: SaturableMagnet(TABLE_B1[m], 0.51 if m == "opener" else 0.46) for m in ("opener", "closer")}
    cycles, tr = simulate_cycles(PlantModel(mags), ControllerModel(mags), [2.0], cfg, initialise=True, trace=True)
    init = cycles[0]["initialisation"]
    assert init["initialised"] and init["time_s"] < 0.1
    assert init["half_periods"] >= 3  # it took a swing-up, not a single pull from mid-stroke
    modes = np.array(tr["mode"])
    x = np.array(tr["x"])
    assert abs(x[0] - MECH.F_v_N / MECH.k_N_per_m) < 1e-4  # started at rest at the equilibrium
    assert x[np.nonzero(modes == "init")[0][-1]] == -S2  # ended seated on the closer
    assert cycles[0]["open"]["landed"] and cycles[0]["close"]["landed"]


def test_the_force_table_correction_rescues_the_landing_under_model_mismatch():
    """Plant with psi 15 % above the controller's LPM (as an identified model's force table would
    show): the landing law predicting its acceleration from the table lands softly, the bare LPM
    law does not.
    """
    R = {"opener": 0.51, "closer": 0.46}
    plant = {m: SaturableMagnet(dataclasses.replace(TABLE_B1[m], psi_Wb=1.15 * TABLE_B1[m].psi_Wb), R[m]) for m in R}
    ctrl = {m: SaturableMagnet(TABLE_B1[m], R[m]) for m in R}

    class Sensor:  # the identified model: position from the plant's flux map, force table = the plant's
        range = (0.0, math.inf, math.inf)

        def __init__(self, m):
            self.pm = plant[m]

        def __call__(self, i, lam):
            return lpm_gap(self.pm, i, lam)

        def seat_flux(self, i):  # the identified flux map's seat row
            return self.pm.flux(0.0, i)

    pos = {m: Sensor(m) for m in R}
    res = {}
    for fc in (True, False):  # the bare law without it: no integral action or bias observer either
        cfg = SimConfig.noise_free(force_correction=fc, integral=fc, bias_observer=fc)
        cycles, _ = simulate_cycles(PlantModel(plant), ControllerModel(ctrl, positions=pos, observer_forces=plant),
                                    [1.5, 4.5], cfg)
        res[fc] = [c[d]["impact_velocity_m_per_s"] for c in cycles for d in ("open", "close")]
        assert all(c[d]["landed"] for c in cycles for d in ("open", "close"))
    assert max(res[True]) < 0.1
    assert min(res[False]) > 0.3


def test_plant_eddy_branch_matches_the_issue_4_circuit_model():
    """Armature held on the closer's poles, +42 V on the closer for 1.5 ms: the cycle plant's terminal
    current with an eddy branch R_e follows lpm.circuit.simulate_circuit (the eddy-current LPM that was
    identified against the transient FEA), and differs visibly from the plant without it.
    """
    R_e = 20.0
    mags = {m: SaturableMagnet(TABLE_B1[m], 0.46) for m in ("opener", "closer")}
    traces = {}
    for re_ in (R_e, 0.0):
        p = _plant(MechParams(k_N_per_m=0.0, F_v_N=0.0), mags, re_)  # no spring: the closer's pull keeps it seated
        p.x, p.v = -S2, 0.0
        p.c.u = 42.0
        out = []
        for _ in range(150):
            p.step(10e-6, 0.0, 42.0)
            assert p.x == -S2  # held on the poles
            out.append(p.c.terminal_current(p.x))
        traces[re_] = np.array(out)
    ref = simulate_circuit(lpm_curve(TABLE_B1["closer"], 0.0, i_max=20.0), 0.46, constant_waveform(42.0, 1.5e-3),
                           R_e_ohm=R_e)
    t = 10e-6 * np.arange(1, 151)
    i_ref = np.interp(t, ref["t"], ref["i"])
    assert np.max(np.abs(traces[R_e] - i_ref)) < 0.01 * np.max(i_ref)
    assert np.max(np.abs(traces[0.0] - i_ref)) > 0.05 * np.max(i_ref)


# -- the compiled plant step (clapper_control/plant_kernel.py) -----------------------------------------------------
def _leaves(d, path=""):
    if isinstance(d, dict):
        for k, v in d.items():
            yield from _leaves(v, f"{path}.{k}")
    elif isinstance(d, list | tuple):
        for k, v in enumerate(d):
            yield from _leaves(v, f"{path}[{k}]")
    else:
        yield path, d


@pytest.mark.extras
@pytest.mark.parametrize("kind", ["table", "saturable"])
def test_the_compiled_plant_step_gives_the_interpreted_plants_simulation(monkeypatch, kind):
    """The same kernels interpreted and compiled, closed loop: a table plant (the published LPM sampled on a log
    gap grid) and the published LPM itself, two cycles, 2 and 4.5 bar, one with a bouncing stop: every number of
    every stroke record agrees within 1e-10 relative (bit-identical here).
    """
    from test_plant import table_magnet

    from clapper_control.plant_kernel import compiled_available

    if not compiled_available():
        pytest.skip("numba is not installed (or CLAPPER_PLANT=python): only the interpreted plant runs")
    ctrl = {n: SaturableMagnet(TABLE_B1[n], 0.51 if n == "opener" else 0.46) for n in ("opener", "closer")}
    plant = {n: table_magnet(m) if kind == "table" else SaturableMagnet(m.p, m.R) for n, m in ctrl.items()}
    runs = {}
    for mode in ("python", "auto"):
        monkeypatch.setenv("CLAPPER_PLANT", mode)
        runs[mode], _ = simulate_cycles(PlantModel(plant, restitution=0.3), ControllerModel(ctrl), [2.0, 4.5],
                                        SimConfig.noise_free())
    a, b = dict(_leaves(runs["python"])), dict(_leaves(runs["auto"]))
    assert a.keys() == b.keys()
    assert any(v for k, v in a.items() if k.endswith("bounces"))  # the event path (contacts, rebounds) ran
    for k, v in a.items():
        if isinstance(v, float):
            assert b[k] == pytest.approx(v, rel=1e-10, abs=1e-300), k
        else:
            assert b[k] == v, k


def test_the_landing_observer_follows_the_cylinder_s_blowdown_in_time_not_the_gas_shape_in_lift():
    """A slow landing at 3000 rpm (two valves): from 5.8 mm lift at 5 ms after the command to the seat in 6.4 ms.

    The cylinder empties in time, so at the seat the gas is nearly gone, while the shape f1, fitted in lift along
    one nominal (faster) stroke, still says ~40 % of the amplitude.  With its gas model the observer's frozen gas
    is the cylinder's pressure propagated by the blowdown through the estimated lift: it must follow the true
    blowdown (solve_ivp on the prescribed lift) within 1 N all the way, and its bias stay near zero.
    """
    from fit.gas_fit import fit_f1_stroke
    from lpm.gas import cylinder_volume, gas_force_N, outflow

    gas = GasParams(rpm=3000.0, exhaust_valves=2)
    shape = fit_f1_stroke(gas)
    f1c = (shape["c1"], shape["c2_per_m"], shape["c3_per_m2"])
    t0, T, lift0, P0 = 5e-3, 6.4e-3, 5.8e-3, gas.p_atm_Pa + 3.4e5
    v = (2 * S2 - lift0) / T
    lift = lambda t: min(lift0 + v * (t - t0), 2 * S2)  # noqa: E731

    def rhs(t, P):
        V, dV = cylinder_volume(gas, t)
        return [(-outflow(gas, P[0], lift(t)) * gas.R_g * gas.T_K - P[0] * dV) / V]

    dt = 20e-6
    ts = t0 + np.arange(0, T + dt / 2, dt)
    true = solve_ivp(rhs, (t0, ts[-1]), [P0], t_eval=ts, rtol=1e-9, atol=1e-3).y[0]
    F_true = [gas_force_N(gas, P - gas.p_atm_Pa) for P in true]
    obs = Observer(MECH, MECH.F_v_N, 6000.0, f1c, gas=True, gamma_max=1e4, blowdown=gas)
    y0 = lift0 - S2
    f_shape = lambda y: f1c[0] + f1c[1] * (y + S2) + f1c[2] * (y + S2) ** 2  # noqa: E731
    obs.z = [y0, v, F_true[0] / f_shape(y0)]  # the gas estimate found before the landing
    obs.to_bias(300.0, t0)
    err = []
    for k, t in enumerate(ts[:-1]):
        # the magnet force that moves the armature along the prescribed lift against the true gas (over the step)
        F_mid = 0.5 * (F_true[k] + F_true[k + 1])
        Fm = lambda yy, F=F_mid: MECH.k_N_per_m * yy + MECH.b_N_s_per_m * v - MECH.F_v_N + F  # noqa: E731
        obs.update(dt, lift(t) - S2, Fm)
        y = obs.z[0]
        err.append(obs.disturbance(y) - obs.bias - F_true[k + 1])
    assert F_true[-1] < 0.1 * F_true[0]  # nearly empty at the seat
    assert obs.gamma_frozen * f_shape(S2) - F_true[-1] > 40.0  # what the shape would still have said [N]
    assert max(abs(e) for e in err) < 1.0
    assert abs(obs.bias) < 1.0
