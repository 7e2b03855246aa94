"""Contracts held over their whole input space (small and fast; no closed-loop runs).

* the FEA cache key changes exactly when a value the field solution depends on changes (every field of the
  geometry, the mesh and solver settings, and the B-H data);
* the armature's normal force from the Maxwell band equals the virtual work of a displacement along the
  plate's normal at every gap (its direction follows the wedge's rotation);
* the table magnets' coenergy integrates their flux (lambda = dW'/di) and its gap derivative is their force;
* the lever conventions: energy-consistent forces by default, the thesis' l_m/l_v only when asked;
* the observer's error dynamics have their three poles where its design puts them, with the magnets'
  stiffness in the loop.
"""

import dataclasses
import math

import numpy as np
import pytest

from clapper_control.models import control_magnets
from clapper_control.observer import Observer
from fem.cache import NOT_SOLVE_INPUTS, POST_ONLY_FIELDS, materials_digest, solve_key
from fem.driver import SolverSettings, magnet_model, materials_for
from fem.materials import BHCurve
from fem.post import coenergy, maxwell_band, normal_force, raw_point
from fem.static import factorize
from geometry import GeometryError, MeshSettings, default_closer, default_opener
from geometry import regions as R
from lpm.magnets import SaturableMagnet
from lpm.mechanics import TABLE_B2
from lpm.published import HALF_STROKE_M, LEVER_MAGNET_M, LEVER_VALVE_M
from lpm.saturable import TABLE_B1

COARSE = MeshSettings(scale=1.6)
GAP_MM, MMF = 0.5, 800.0


def _changed(v, factor=1.03):
    """A different value of the same kind (numbers ``factor`` larger, counts one more, another shipped steel)."""
    if isinstance(v, bool):
        return not v
    if isinstance(v, int):
        return v + 1
    if isinstance(v, float):
        return v * factor if v else 1e-4
    return {"M400-50A": "M270-35A", "opener": "closer"}.get(v, v)


def _valid_change(g0, name):
    """``g0`` with field ``name`` changed, 3 % up or, where that cannot be built, 3 % down."""
    for factor in (1.03, 0.97):
        g = dataclasses.replace(g0, **{name: _changed(getattr(g0, name), factor)})
        try:
            g.validate()
            return g
        except GeometryError:
            continue
    raise AssertionError(f"{name}: no valid change")


def _solve_raw(geom, mesh=COARSE, settings=None, gap_mm=GAP_MM):
    settings = settings or SolverSettings(virtual_work=False)
    model = magnet_model(geom, gap_mm * 1e-3, mesh, settings, materials_for(geom))
    return raw_point(model, model.solve(MMF, tol=settings.tol), geom, virtual_work=False), model


def _same_field(a, b):
    return all(a[k] == pytest.approx(b[k], rel=1e-12) for k in ("flux_per_turn_Wb", "sense_flux_per_turn_Wb",
                                                                  "coenergy_2d_J", "torque_Nm"))


def _key(geom, mesh=COARSE, settings=None):
    settings = settings or SolverSettings()
    return solve_key(geom, mesh, settings, materials_for(geom), GAP_MM)


def test_the_cache_key_changes_exactly_when_a_geometry_field_changes_the_field_solution():
    """Every geometry field changed on its own: the key changes if and only if the solved field changes
    (compared at one point per field; the per-turn flux, the coenergy and the torque)."""
    g0 = default_opener()
    raw0, _ = _solve_raw(g0)
    k0 = _key(g0)
    ignored = set(POST_ONLY_FIELDS) | set(NOT_SOLVE_INPUTS["geometry"])
    for f in dataclasses.fields(g0):
        g = _valid_change(g0, f.name)
        raw, _ = _solve_raw(g)
        same = _same_field(raw, raw0)
        assert same == (f.name in ignored), f"{f.name}: field {'unchanged' if same else 'changed'}"
        assert (_key(g) == k0) == same, f"{f.name}: the key {'ignores' if same else 'follows'} the wrong way"


def test_the_cache_key_follows_every_mesh_and_solver_setting_that_enters_the_solve_and_the_bh_data():
    g = default_opener()
    k0 = _key(g)
    # each setting where it binds: the layer counts at the seat (min) and the full stroke (max), their height between
    gaps = (0.02, 0.5, 8.0)
    raw0 = [_solve_raw(g, gap_mm=x)[0] for x in gaps]
    for f in dataclasses.fields(MeshSettings):
        v = getattr(COARSE, f.name)
        new = {"min_layers": v + 2, "max_layers": v // 2}.get(f.name, v * 0.6)
        mesh = dataclasses.replace(COARSE, **{f.name: new})
        same = all(_same_field(_solve_raw(g, mesh, gap_mm=x)[0], r0) for x, r0 in zip(gaps, raw0, strict=True))
        assert same == (f.name in NOT_SOLVE_INPUTS["mesh"]), f"mesh.{f.name}"
        assert (_key(g, mesh) == k0) == same, f"mesh.{f.name}"
    s0 = SolverSettings()
    for f in dataclasses.fields(SolverSettings):
        v = {"boundary": "dirichlet", "element_order": 2}.get(f.name, _changed(getattr(s0, f.name)))
        assert _key(g, settings=dataclasses.replace(s0, **{f.name: v})) != k0, f"solver.{f.name}"
    # the B-H data by value: the same points under another name are the same key, one point moved is not
    mats = materials_for(g)
    c = mats[R.ARMATURE]
    renamed = {**mats, R.ARMATURE: BHCurve("my-copy", c.H_A_per_m, c.B_T, c.tail_T)}
    assert solve_key(g, COARSE, s0, renamed, GAP_MM) == k0
    H = np.array(c.H_A_per_m, float)
    H[len(H) // 2] *= 1.001
    moved = {**mats, R.ARMATURE: BHCurve(c.name, H, c.B_T, c.tail_T)}
    assert materials_digest(moved)[R.ARMATURE] != materials_digest(mats)[R.ARMATURE]
    assert solve_key(g, COARSE, s0, moved, GAP_MM) != k0


@pytest.mark.parametrize("geom", [default_opener(), default_closer()], ids=["opener", "closer"])
def test_the_normal_force_is_the_virtual_work_along_the_plates_normal_at_every_gap(geom):
    """F_n from the band against -dW'/de for the armature translated by e along n = (-sin theta, cos theta)
    (fixed MMF, re-solved): within 0.5 % from the seat to the full stroke, where the plate turns by up to
    0.21 rad; the band's tangential component stays below 5 % of F_n (the pull is normal to the plate).
    """
    mats = materials_for(geom)
    for gap in (0.1e-3, 1e-3, 4e-3, 8e-3):
        model = magnet_model(geom, gap, COARSE, SolverSettings(), mats)
        sol = model.solve(1000.0)
        th = model.md.theta_rad
        nodes = np.unique(model.md.t[:, model.md.subdomains[R.ARMATURE]])
        n = np.array([-math.sin(th), math.cos(th)])
        eps = 2e-3 * gap
        W = []
        for sgn in (1.0, -1.0):
            p = model.mesh.p.copy()
            p[:, nodes] += sgn * eps * n[:, None]
            m2 = model.moved(p)
            f = m2.restrict(sol.mmf_At * m2.f_coil)
            x = sol.reduced.copy()
            K = factorize(m2.tangent_reduced(m2.expand(x)))
            for _ in range(40):
                r = m2.restrict(m2.residual_full(m2.expand(x))) - f
                if np.linalg.norm(r) <= 1e-11 * np.linalg.norm(f):
                    break
                x = x - K.solve(r)
            W.append(coenergy(m2, m2.expand(x)))
        F_vw = -(W[0] - W[1]) / (2 * eps)  # n points from the poles into the armature: the pull is -dW'/de
        F_n = normal_force(model, sol.a)
        _, gx, gy = maxwell_band(model, sol.a)
        F_t = math.cos(th) * gx + math.sin(th) * gy
        assert F_n == pytest.approx(F_vw, rel=5e-3), (gap, F_n, F_vw)
        assert abs(F_t) < 0.05 * F_n, (gap, F_t, F_n)


def test_table_magnets_coenergy_integrates_their_flux_and_its_gap_derivative_is_their_force():
    """On the published LPM sampled into FEA-like tables: dW'/di = lambda (the trapezoid coenergy is exact at
    the current nodes' midpoints) and -dW'/dgap = F within 2 % where the force is above 20 N (the tables'
    own discretisation); the feedforward's energy and the plant's flux come from one coenergy.
    """
    from test_plant import table_magnet

    for name in ("opener", "closer"):
        lpm = SaturableMagnet(TABLE_B1[name], 0.5)
        tm = table_magnet(lpm, n_gap=96, n_cur=161)
        di = tm.di
        for gap in (0.02e-3, 0.3e-3, 1.0e-3, 2.0e-3):
            for i in (2.0, 5.5, 12.0, 25.0):
                lo, hi = di * math.floor(i / di), di * math.floor(i / di) + di
                dW = (tm.coenergy(gap, hi) - tm.coenergy(gap, lo)) / di
                assert dW == pytest.approx(0.5 * (tm.flux(gap, lo) + tm.flux(gap, hi)), rel=1e-9)
                h = 0.02 * (gap + tm.off)
                F_w = -(tm.coenergy(gap + h, i) - tm.coenergy(max(gap - h, 0.0), i)) / (gap + h - max(gap - h, 0.0))
                F = tm.force(gap, i)
                if F > 20.0:
                    assert F_w == pytest.approx(F, rel=0.02), (name, gap, i, F_w, F)
                # and both against the analytic LPM (the tables' interpolation error)
                assert tm.coenergy(gap, i) == pytest.approx(lpm.coenergy(gap, i), rel=0.02, abs=1e-4)


def test_the_lever_conventions_scale_the_force_by_l_m_over_l_v_only_when_asked():
    energy, thesis = control_magnets(None, "energy"), control_magnets(None, "thesis")
    for name in ("opener", "closer"):
        for mags in (energy.plant, energy.ctrl):
            assert mags[name].lever == 1.0
        ratio = thesis.plant[name].force(0.5e-3, 10.0) / energy.plant[name].force(0.5e-3, 10.0)
        assert ratio == pytest.approx(LEVER_MAGNET_M[name] / LEVER_VALVE_M, rel=1e-12)
        assert ratio < 1.0  # the magnet's resultant radius is inside the valve's contact radius
        # the flux, and so the electrical side, does not depend on the convention
        assert thesis.plant[name].flux(0.5e-3, 10.0) == energy.plant[name].flux(0.5e-3, 10.0)
    with pytest.raises(ValueError, match="lever convention"):
        control_magnets(None, "valve")


@pytest.mark.parametrize("stiffness_N_per_m", [0.0, 2.0e5, -1.0e5])
def test_the_observers_error_poles_are_at_minus_w0_with_the_magnets_stiffness_in_the_loop(stiffness_N_per_m):
    """The Jacobian of the observer's continuous-time error dynamics (its rate at the true state, the
    measurement fixed) has the characteristic polynomial (s + w0)^3, for a magnet force of stiffness
    dF/dy at fixed current (the term the second gain compensates).  The gas shape is constant here: the
    design leaves the gas force's own gradient gamma f1'(y) out of the gains (0.2 % on the second coefficient
    at 100 N and the default shape)."""
    w0 = 3000.0
    f1 = (1.0, 0.0, 0.0)
    obs = Observer(TABLE_B2, TABLE_B2.F_v_N, w0, f1, gamma0=100.0, gas=True)
    y_true = -HALF_STROKE_M + 1.0e-3

    def Fm(y):
        return 150.0 + stiffness_N_per_m * (y - y_true)

    z_true = np.array([y_true, 1.2, 100.0])
    J = np.zeros((3, 3))
    for k in range(3):
        h = 1e-6 * max(abs(z_true[k]), 1e-3)
        zp, zm = z_true.copy(), z_true.copy()
        zp[k] += h
        zm[k] -= h
        J[:, k] = (np.array(obs.rate(list(zp), y_true, Fm, stiffness_N_per_m))
                   - np.array(obs.rate(list(zm), y_true, Fm, stiffness_N_per_m))) / (2 * h)
    coeffs = np.poly(J)
    np.testing.assert_allclose(coeffs, [1.0, 3 * w0, 3 * w0 ** 2, w0 ** 3], rtol=1e-5)


@pytest.mark.parametrize("delay_us", [0.0, 20.0, 60.0])
def test_the_sensor_delay_hands_the_controller_the_reading_of_whole_periods_ago(delay_us):
    """With ``sensor_delay_s`` = k control periods, ``measure`` returns what ``read`` gave k ticks before."""
    from clapper_control.config import SimConfig
    from clapper_control.plant import MagnetChannel, Plant
    from clapper_control.sensors import Sensors
    from clapper_control.view import MagnetView
    from lpm.gas import GasParams

    cfg = SimConfig.noise_free(sensor_delay_s=delay_us * 1e-6)
    k = cfg.sensors.delay_periods
    assert k == round(delay_us / 20.0)
    mags = {n: SaturableMagnet(TABLE_B1[n], 0.5) for n in ("opener", "closer")}
    o, c = MagnetChannel(mags["opener"], 1), MagnetChannel(mags["closer"], -1)
    plant = Plant(TABLE_B2, o, c, GasParams())
    clock = [0.0]
    sens = Sensors(cfg.sensors, plant, lambda: clock[0], {1: MagnetView(mags["opener"], 1),
                                                          -1: MagnetView(mags["closer"], -1)})
    now = []
    for n in range(8):
        o.lam = 0.01 * (n + 1)  # a flux that rises every period: each reading differs
        clock[0] = n * cfg.dt_control_s
        sens.tick(o, c)
        now.append(sens.read(o))
        assert sens.measure(o) == now[max(n - k, 0)]


def test_the_stiffness_estimate_averages_the_first_fits_then_forgets_at_its_weight():
    """moved_stiffness: fit n is weighted max(forgetting, 1/n) (the running mean of the first 1/forgetting fits,
    then exponential forgetting); a fit beyond +-30 % of the nominal is clipped there first."""
    from clapper_control.config import SimConfig
    from clapper_control.stiffness import moved_stiffness

    forgetting = SimConfig().stiffness.forgetting
    assert forgetting == SimConfig().stiffness_forgetting == 0.2
    k0 = 1.0e5
    fits = [1.05e5, 0.97e5, 1.10e5, 1.02e5, 0.99e5, 1.08e5, 1.01e5]
    k = k0
    for n, f in enumerate(fits, start=1):
        k = moved_stiffness(k, f, k0, n, forgetting)
        if n <= 5:  # 1/n >= forgetting: the mean so far
            assert k == pytest.approx(np.mean(fits[:n]), rel=1e-12)
    k5 = np.mean(fits[:5])
    k6 = 0.8 * k5 + 0.2 * fits[5]
    assert k == pytest.approx(0.8 * k6 + 0.2 * fits[6], rel=1e-12)
    assert moved_stiffness(k0, 5.0 * k0, k0, 1, forgetting) == pytest.approx(1.3 * k0)
    assert moved_stiffness(k0, 0.0, k0, 1, forgetting) == pytest.approx(0.7 * k0)
