"""Transient eddy-current FEA: time order of the theta-scheme against the analytic diffusion
solution, the RL limit, the energy balance, and bad input.
"""

import dataclasses
import math

import numpy as np
import pytest
from scipy.special import erfc
from skfem import Basis, BilinearForm, ElementTriP1, FacetBasis, LinearForm, MeshTri
from skfem.helpers import dot, grad

import pipeline
from fem import LinearMaterial, SolverSettings
from fem.driver import magnet_model, materials_for
from fem.post import flux_linkage
from fem.transient import CoupledProblem, run_transient, theta_step
from fit.eddy import fit_eddy_resistance
from geometry import MeshSettings, default_opener
from geometry import regions as R
from lpm.circuit import Waveform, constant_waveform, lpm_curve, simulate_circuit, thesis_waveform
from lpm.saturable import TABLE_B1

SIGMA, NU = 1.0, 1.0  # D = nu / sigma = 1


def _ierfc(z):
    return np.exp(-z * z) / math.sqrt(math.pi) - z * erfc(z)


def _exact(x, t, H0=1.0):
    """Sigma A_t = nu A_xx on x > 0, -nu A_x(0) = H0 (a surface current sheet), A(x, 0) = 0."""
    D = NU / SIGMA
    return 2 * H0 / NU * np.sqrt(D * t) * _ierfc(x / (2 * np.sqrt(D * t)))


def _slab_arrays():
    """The slab x in [0, 8] (height 0.01, h = 0.01) with a unit surface current sheet on its left edge."""
    m = MeshTri.init_tensor(np.linspace(0, 8.0, 801), np.array([0.0, 0.01]))
    b = Basis(m, ElementTriP1())
    M = BilinearForm(lambda u, v, w: SIGMA * u * v).assemble(b)
    K = BilinearForm(lambda u, v, w: NU * dot(grad(u), grad(v))).assemble(b)
    left = FacetBasis(m, ElementTriP1(), facets=m.facets_satisfying(lambda x: x[0] < 1e-12))
    f = LinearForm(lambda v, w: 1.0 * v).assemble(left)
    return m, b, M.tocsr(), K.tocsr(), f


@pytest.fixture(scope="module")
def slab():
    return _slab_arrays()


def _integrate(slab, theta, n, t0=0.25, t1=1.0, rannacher=4):
    """The production theta step (fem.transient.theta_step) with the surface sheet as a prescribed unit current;
    the first interval in ``rannacher`` backward-Euler substeps (CN does not damp the stiff modes of the
    initial data, which would cost it its second order)."""
    m, b, M, K, f = slab
    prob = CoupledProblem(M, f, 1.0, 1.0, 0.0, 0.0, lambda x: K @ x, lambda x: K, theta, tol=1e-13, maxiter=30)
    x = _exact(m.p[0], t0)
    dt = (t1 - t0) / n
    steps = [(dataclasses.replace(prob, theta=1.0), dt / rannacher)] * rannacher + [(prob, dt)] * (n - 1)
    lu = {}
    for p, h in steps:
        x, _, _, _, lu[p.theta, h] = theta_step(p, x, 1.0, K @ x, h, 0.0, 0.0, "current", lu.get((p.theta, h)), 1.0)
    return x


def test_theta_scheme_against_the_analytic_diffusion_solution_and_its_time_order(slab):
    m, b, M, K, f = slab
    exact = _exact(m.p[0], 1.0)
    ref = _integrate(slab, 0.5, 4096)  # the semi-discrete solution (time error ~1e-9)
    # the mesh resolves the analytic solution: its spatial error is far below the time errors measured
    assert np.max(np.abs(ref - exact)) / np.max(exact) < 2e-4
    for theta, order in ((1.0, 1.0), (0.5, 2.0)):
        errs = [np.max(np.abs(_integrate(slab, theta, n) - ref)) for n in (16, 32, 64)]
        rates = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
        assert np.all(np.abs(rates - order) < 0.15), (theta, rates)
        # and against the analytic solution at the coarse steps, where time dominates
        assert np.max(np.abs(_integrate(slab, theta, 16) - exact)) == pytest.approx(errs[0], rel=0.2)


@pytest.fixture(scope="module")
def linear_rl():
    """The opener at 1 mm with linear iron and no conductivity: a pure RL circuit, L from a static solve."""
    g = default_opener()
    lin = LinearMaterial("linear iron", 2000.0)
    mats = {R.CORE_LEGS: lin, R.CORE_ROOT: lin, R.ARMATURE: lin}
    model = magnet_model(g, 1.0e-3, MeshSettings(scale=1.6), SolverSettings(), mats)
    L = flux_linkage(model, model.solve(g.turns * 1.0), g.end_winding_inductance_H) / 1.0
    return g, model, L


def test_without_conductivity_and_with_linear_iron_the_current_is_the_rl_response(linear_rl):
    g, model, L = linear_rl
    tau = L / g.resistance_ohm
    V, T = 42.0, 2e-3
    r = run_transient(model, g, constant_waveform(V, T), dt_s=10e-6, theta=0.5, resistivity={})
    i_rl = V / g.resistance_ohm * (1 - np.exp(-r.t_s / tau))
    assert np.max(np.abs(r.i_A - i_rl)) / np.max(i_rl) < 1e-4
    assert r.energy["eddy_loss_J"] == 0.0
    assert abs(r.energy["balance_error"]) < 1e-6


def _rl_reversal_exact(t, V, R_, L, t_on):
    """+V until t_on, then -V while i > 0: i(t) of the RL circuit (the diodes block at zero)."""
    tau = L / R_
    i_on = V / R_ * (1 - math.exp(-t_on / tau))
    up = V / R_ * (1 - np.exp(-t / tau))
    down = np.maximum(-V / R_ + (i_on + V / R_) * np.exp(-(t - t_on) / tau), 0.0)
    return np.where(t <= t_on, up, down)


@pytest.mark.parametrize("t_on_s", [0.3e-3, 0.3137e-3])  # on a step boundary of every dt below / inside a step
def test_crank_nicolson_keeps_second_order_through_the_voltage_reversal(linear_rl, t_on_s):
    """A 42 V pulse and its reversal on the RL circuit: CN's current error after the switch falls as dt^2
    whether the reversal lands on a step boundary or inside a step (the step is then cut at the switch).
    A switching step that averaged +V and -V (0 V for one step) left an error of order dt for the whole -V
    phase.
    """
    g, model, L = linear_rl
    V = 42.0
    wf = Waveform(np.array([0.0, t_on_s]), np.array([V, V]), reverse_after_s=t_on_s, reverse_V=-V, end_s=0.45e-3)
    errs = []
    dts = (20e-6, 10e-6, 5e-6)
    for dt in dts:
        r = run_transient(model, g, wf, dt_s=dt, theta=0.5, resistivity={})
        after = (r.t_s > t_on_s) & (r.i_A > 0)
        exact = _rl_reversal_exact(r.t_s[after], V, g.resistance_ohm, L, t_on_s)
        errs.append(np.max(np.abs(r.i_A[after] - exact)))
    rates = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(np.abs(rates - 2.0) < 0.25), (rates, errs)


def test_energy_balance_on_the_thesis_test_within_1_percent():
    g = default_opener()
    model = magnet_model(g, 0.5e-3, MeshSettings(scale=1.6), SolverSettings(), materials_for(g))
    r = run_transient(model, g, thesis_waveform(end_s=4.0e-3), dt_s=20e-6, theta=0.5)
    e = r.energy
    assert abs(e["balance_error"]) < 0.01, e
    assert e["eddy_loss_J"] > 0 and r.mode[-1] == "open" and r.i_A[-1] == 0.0
    assert np.all(r.i_A >= 0)  # the diodes never let the current reverse
    k = int(np.argmax(r.i_A))
    assert r.t_s[k] == pytest.approx(1.74e-3, abs=1e-9)  # the current peaks at the reversal


@pytest.mark.parametrize("argv,msg", [
    (["--gap-mm", "-0.01"], "--gap-mm"),
    (["--gap-mm", "0.5", "--dt-us", "0"], "--dt-us 0: must lie in"),
    (["--gap-mm", "0.5", "--dt-us", "-3"], "--dt-us -3"),
])
def test_transient_bad_input(tmp_path, capsys, argv, msg):
    rc = pipeline.main(["transient", "--out", str(tmp_path / "o"), *argv])
    err = capsys.readouterr().err
    assert rc == 2 and msg in err and err.count("\n") == 1
    assert not (tmp_path / "o").exists()


def test_transient_waveform_file_that_is_not_time_increasing(tmp_path, capsys):
    w = tmp_path / "w.csv"
    w.write_text("t_s,v_V\n0,42\n1e-3,42\n0.5e-3,0\n")
    rc = pipeline.main(["transient", "--gap-mm", "0.5", "--waveform", str(w), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2 and "row 4: time 0.0005 s is not increasing" in err and str(w) in err


def test_eddy_resistance_is_recovered_from_a_synthetic_trace():
    curve = lpm_curve(TABLE_B1["opener"], 0.5e-3)
    wf = thesis_waveform()
    ref = simulate_circuit(curve, 0.51, wf, dt_s=2e-6, R_e_ohm=8.0)
    r = fit_eddy_resistance(curve, 0.51, wf, ref["t"][::5], ref["i"][::5])
    assert r["R_e_ohm"] == pytest.approx(8.0, rel=1e-2) and r["identified"]
    assert r["rms_current_error_A"] < 1e-3 < r["rms_current_error_without_A"]


def test_a_trace_without_eddy_currents_does_not_identify_an_eddy_resistance():
    """The negative control of the check above: the trace of the model without the eddy branch (plus
    the FEA-like noise of a different time step) pushes the optimum to the open-circuit end of the range,
    which is reported as not identified instead of a resistance at the bound."""
    curve = lpm_curve(TABLE_B1["opener"], 0.5e-3)
    wf = thesis_waveform()
    ref = simulate_circuit(curve, 0.51, wf, dt_s=5e-6)
    r = fit_eddy_resistance(curve, 0.51, wf, ref["t"][::5], ref["i"][::5])
    assert not r["identified"] and r["R_e_ohm"] is None
    assert "not identified" in r["identification_note"]


def test_a_trace_written_without_xarray_reads_back_with_xarray(tmp_path):
    """write_trace uses h5netcdf's netCDF4 API directly: xarray must read the time axis as a coordinate,
    every series bit for bit with its units, and the global attributes."""
    import xarray as xr

    from fem.io import write_trace

    t = np.linspace(0.0, 3.5e-3, 351)
    cols = {"t_s": (t, "s"), "current_A": (np.sin(t * 1e3), "A"), "force_valve_N": (t ** 2 * 1e7, "N")}
    attrs = {"magnet": "opener", "gap_mm": 0.5, "summary_json": '{"a": 1}'}
    write_trace(str(tmp_path / "tr.nc"), cols, attrs)
    with xr.open_dataset(tmp_path / "tr.nc") as ds:
        assert list(ds.coords) == ["t_s"] and ds.t_s.attrs["units"] == "s"
        for k, (v, u) in cols.items():
            assert np.array_equal(ds[k].values, v) and ds[k].attrs["units"] == u, k
        assert ds.attrs == attrs
    assert [p.name for p in tmp_path.iterdir()] == ["tr.nc"]  # atomic: no temporary left


def test_the_hybrid_circuits_rk4_steps_the_reversal_with_the_voltage_inside_the_step():
    """lpm.circuit.simulate_circuit on a linear coil (L = 10 mH, R = 0.51 ohm) through the thesis pulse: the
    current matches the exact RL response to 1e-9 of its peak at 10 us steps (RK4 on a linear ODE), which
    holds only if the step that starts at the reversal sees -V from its first stage.
    """
    from lpm.circuit import CircuitCurve

    L, R_, V, t_on = 10e-3, 0.51, 42.0, 1.74e-3
    i = np.linspace(0.01, 200.0, 2000)
    curve = CircuitCurve(i, L * i, 0.0 * i)
    wf = thesis_waveform(V, t_on, end_s=2.5e-3)
    out = simulate_circuit(curve, R_, wf, dt_s=10e-6)
    exact = _rl_reversal_exact(out["t"], V, R_, L, t_on)
    assert np.max(np.abs(out["i"] - exact)) < 1e-9 * np.max(exact), np.max(np.abs(out["i"] - exact))


def test_the_small_signal_admittance_of_a_conducting_half_space_is_the_skin_effects():
    """The sine experiment (fem.transient.sine_response, fit.eddy.admittance) on the diffusion slab, started in
    its periodic steady state: the admittance of a conducting half-space driven by a surface current sheet is
    Y = (nu k) / (h j w), k = (1 + j)/delta, delta = sqrt(2 nu / (w sigma)) (h: the sheet's height, 0.01 here),
    so Re Y = -Im Y = nu / (h w delta) -- a 45 degree phase that no sign or frequency slip leaves intact.
    """
    from fem.transient import sine_response
    from fit.eddy import admittance

    m, b, M, K, f = _slab_arrays()
    prob = CoupledProblem(M, f, 1.0, 1.0, 0.0, 0.0, lambda x: K @ x, lambda x: K, 0.5, tol=1e-13, maxiter=30)
    freq, amp, h = 1.0, 0.7, 0.01
    w = 2 * np.pi * freq
    delta = np.sqrt(2 * NU / (w * SIGMA))
    k = (1 + 1j) / delta
    x0 = np.real(-1j * amp * np.exp(-k * m.p[0]) / (NU * k))  # i = amp sin(wt) = Re(-j amp e^{jwt}) at t = 0
    r = sine_response(prob, x0, 0.0, amp, freq, steps_per_period=200, periods=4)
    y = admittance(r["t"], r["i"], r["lam"], freq, r["dt"])
    w_eff = 2 * np.pi * y["freq_Hz_effective"]
    expected = NU * (1 + 1j) / delta / (h * 1j * w_eff) * np.sqrt(w_eff / w)  # delta at the mapped frequency
    assert y["Y_S"] == pytest.approx(expected, rel=1e-3), (y["Y_S"], expected)
    assert y["settled"] < 1e-4



def test_a_coil_without_conductors_has_a_purely_reactive_admittance_of_its_static_inductance(linear_rl):
    """The negative control of the eddy branch: linear iron without conductivity has no eddy branch (R_e
    infinite), and the sine's incremental inductance is the static solve's L."""
    from fit.eddy import small_signal_eddy

    g, model, L = linear_rl
    r = small_signal_eddy(model, g, 2.0, freq_Hz=1000.0, resistivity={})
    assert r["R_e_ohm"] > 1e9 and r["L_inc_H"] == pytest.approx(L, rel=1e-6)


def test_the_small_signal_eddy_resistance_agrees_with_the_fea_eddy_loss_of_the_same_sine():
    """Two readings of one FEA sine about 3 A at 0.5 mm: R_e = 1/Re(Y) and the mean square EMF over the FEA's
    mean eddy power.  They are one energy balance (power in = eddy loss over whole periods), so they agree
    to the periodic steady state's accuracy; R_e lies in the kilo-ohm range of the laminated iron."""
    from fit.eddy import small_signal_eddy

    g = default_opener()
    model = magnet_model(g, 0.5e-3, MeshSettings(scale=1.6), dataclasses.replace(SolverSettings(), element_order=1),
                         materials_for(g))
    r = small_signal_eddy(model, g, 3.0, freq_Hz=1000.0)
    assert r["R_e_ohm"] == pytest.approx(r["R_e_from_loss_ohm"], rel=1e-3), r
    assert 1e3 < r["R_e_ohm"] < 2e4 and r["settled"] < 1e-3
