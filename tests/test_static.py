"""Physics tests of the static A_z solver: rates, an analytic benchmark, consistency."""

import dataclasses
import math

import numpy as np
import pytest
from skfem import Functional, LinearForm, MeshTri
from skfem.helpers import grad

from fem import LinearMaterial, SolverSettings, build_model, materials_for, solve_point
from fem.post import coenergy, evaluate_point, flux_linkage, maxwell_torque, maxwell_torque_forms, virtual_work_torque
from fem.static import StaticModel, StrandedCoil
from geometry import MeshSettings, build_mesh, default_closer, default_opener
from geometry import regions as R
from geometry.builder import MeshData
from lpm.published import MU0


class QuadraticReluctivity:
    """nu(b2) = nu1 + nu2 b2 (a smooth nonlinearity for manufactured solutions)."""

    name = "quadratic"

    def __init__(self, nu1, nu2):
        self.nu1, self.nu2 = nu1, nu2

    def nu_d(self, b2, with_d=True):
        return self.nu1 + self.nu2 * b2, (np.full(np.shape(b2), 2 * self.nu2) if with_d else None)


def square_model(n, material, order):
    m = MeshTri.init_symmetric().refined(n)
    md = MeshData(p=m.p, t=m.t, subdomains={"IRON": np.arange(m.nelements), R.COIL_POS: np.array([0]),
                                            R.COIL_NEG: np.array([1])},
                  boundary_nodes={R.OUTER: m.boundary_nodes()}, infinity_node=None, kelvin_offset_m=0.0,
                  gap_layer_nodes={}, pivot_m=(0.0, 0.0), theta_rad=0.0, gap_m=0.0, n_layers=0, msh=b"")
    return StaticModel(md, {"IRON": material}, StrandedCoil(1, 1.0), order=order, boundary="dirichlet")


def manufactured_errors(order, levels, nonlinear):
    s = 0.5
    mat = QuadraticReluctivity(1.0, 1.0 if nonlinear else 0.0)

    def u(x, y):
        return s * np.sin(np.pi * x) * np.sin(np.pi * y)

    def gu(x, y):
        return (s * np.pi * np.cos(np.pi * x) * np.sin(np.pi * y), s * np.pi * np.sin(np.pi * x) * np.cos(np.pi * y))

    def q(x, y):
        gx, gy = gu(x, y)
        nu = mat.nu1 + mat.nu2 * (gx * gx + gy * gy)
        return nu * gx, nu * gy

    def f(x, y, h=1e-5):
        return -((q(x + h, y)[0] - q(x - h, y)[0]) + (q(x, y + h)[1] - q(x, y - h)[1])) / (2 * h)

    @LinearForm
    def load(v, w):
        return f(w.x[0], w.x[1]) * v

    @Functional
    def l2(w):
        return (w["uh"] - u(w.x[0], w.x[1])) ** 2

    @Functional
    def h1(w):
        gx, gy = gu(w.x[0], w.x[1])
        return (grad(w["uh"])[0] - gx) ** 2 + (grad(w["uh"])[1] - gy) ** 2

    hs, e0, e1 = [], [], []
    for n in levels:
        model = square_model(n, mat, order)
        sol = model.solve_load(load.assemble(model.basis), tol=1e-12)
        assert sol.converged
        uh = model.basis.interpolate(sol.a)
        hs.append(2.0 ** -n)
        e0.append(math.sqrt(l2.assemble(model.basis, uh=uh)))
        e1.append(math.sqrt(h1.assemble(model.basis, uh=uh)))
    return np.array(hs), np.array(e0), np.array(e1)


@pytest.mark.parametrize("nonlinear", [False, True])
@pytest.mark.parametrize("order,levels", [(1, (4, 5, 6)), (2, (3, 4, 5))])
def test_manufactured_solution_convergence_rates(order, levels, nonlinear):
    h, e0, e1 = manufactured_errors(order, levels, nonlinear)
    r0 = np.polyfit(np.log(h), np.log(e0), 1)[0]
    r1 = np.polyfit(np.log(h), np.log(e1), 1)[0]
    # optimal rates for Pk Lagrange: L2 k+1, H1 k (±0.1 as in scikit-fem's tests)
    assert abs(r0 - (order + 1)) < 0.1, f"L2 rate {r0:.3f}"
    assert abs(r1 - order) < 0.1, f"H1 rate {r1:.3f}"


def test_kernel_and_skfem_forms_assemble_the_same_tangent():
    g = default_opener()
    md = build_mesh(g, 0.3e-3, MeshSettings(scale=1.5))
    m = build_model(md, g, materials_for(g))
    sol = m.solve(1500.0)
    K_kernel = m.tangent_reduced(sol.a)
    kern, m.kernel = m.kernel, None
    K_forms = m.tangent_reduced(sol.a)
    r_forms = m.residual_full(sol.a)
    m.kernel = kern
    r_kernel = m.residual_full(sol.a)
    diff = abs(K_kernel - K_forms).max() / abs(K_forms).max()
    assert diff < 1e-12, diff
    np.testing.assert_allclose(r_kernel, r_forms, rtol=0, atol=1e-12 * np.abs(r_forms).max())
    # and the torque functional: fast path vs readable form
    np.testing.assert_allclose(maxwell_torque(m, sol.a), maxwell_torque_forms(m, sol.a), rtol=1e-10)


def test_high_mu_wedge_gap_inductance_and_torque_match_the_analytic_permeance():
    """High-permeability U-core and armature with a thin wedge gap: the gap permeance
    of a pole spanning radii a..b with gap r*theta is mu0 d ln(b/a)/theta; the two poles
    are in series.  W' = N^2 i^2 P/2 and T = -dW'/dtheta = W'/theta.
    """
    g = dataclasses.replace(default_opener(), end_winding_inductance_H=0.0, seat_residual_gap_m=0.0)  # a thin wedge
    gap = 0.05e-3
    iron = LinearMaterial("iron", 1e6)
    md = build_mesh(g, gap)
    m = build_model(md, g, {R.ARMATURE: iron, R.CORE_LEGS: iron, R.CORE_ROOT: iron})
    mmf = 100.0
    sol = m.solve(mmf)
    p1a, p1b, p2a, p2b = g.pole_edges_m
    th = md.theta_rad
    P1 = MU0 * g.depth_m * math.log(p1b / p1a) / th
    P2 = MU0 * g.depth_m * math.log(p2b / p2a) / th
    P = P1 * P2 / (P1 + P2)
    i = mmf / g.turns
    lam_analytic = g.turns ** 2 * P * i
    T_analytic = 0.5 * mmf ** 2 * P / th
    lam = flux_linkage(m, sol)
    T = maxwell_torque(m, sol.a)
    # fringing and slot leakage add a little permeance at this gap/width ratio (~1e-3): 3 %
    assert 0 < lam / lam_analytic - 1 < 0.03, lam / lam_analytic
    assert abs(T / T_analytic - 1) < 0.03, T / T_analytic


@pytest.mark.parametrize("gap_mm", [0.1, 1.0, 4.0])
def test_maxwell_stress_and_virtual_work_torque_agree(gap_mm):
    g = default_opener()
    res, _, _ = solve_point(g, gap_mm * 1e-3, 1000.0, MeshSettings(), SolverSettings(), materials_for(g))
    assert res.converged
    # observed 1e-7 (0.1 mm) to 1e-3 (4 mm): the two differ by how the band
    # weight and the virtual displacement spread over the air around the armature
    assert abs(res.torque_Nm / res.torque_virtual_work_Nm - 1) < 0.005


@pytest.mark.parametrize("gap_mm, mmf", [(0.0, 5000.0), (1.0, 100.0), (8.0, 1000.0)])
def test_virtual_work_at_fixed_potential_equals_the_resolved_coenergy_derivative(gap_mm, mmf):
    """Envelope theorem: dW'/dtheta at constant current equals -dW/dtheta at fixed nodal A_z
    (the coil does not move), so differencing the field energy on rotated meshes needs no
    re-solve.  Checked against two full nonlinear re-solves on the rotated meshes.
    """
    g = default_opener()
    _, sol, model = solve_point(g, gap_mm * 1e-3, mmf, MeshSettings(), SolverSettings(virtual_work=False),
                                materials_for(g))
    fixed, it_fixed = virtual_work_torque(model, sol, method="fixed_potential")
    resolved, it_resolved = virtual_work_torque(model, sol, method="resolve")
    assert it_fixed == 0 and it_resolved > 0
    assert abs(fixed / resolved - 1) < 1e-4, (fixed, resolved)


def test_flux_linkage_is_the_current_derivative_of_the_coenergy():
    g = default_opener()
    md = build_mesh(g, 0.5e-3)
    m = build_model(md, g, materials_for(g))
    mmf, d = 800.0, 2.0
    s0 = m.solve(mmf, tol=1e-12)
    sp_, sm = m.solve(mmf + d, s0.a, tol=1e-12), m.solve(mmf - d, s0.a, tol=1e-12)
    Wp = coenergy(m, sp_.a, mmf + d, g.end_winding_inductance_H)
    Wm = coenergy(m, sm.a, mmf - d, g.end_winding_inductance_H)
    dW_di = (Wp - Wm) / (2 * d / g.turns)
    lam = flux_linkage(m, s0, g.end_winding_inductance_H)
    assert abs(dW_di / lam - 1) < 1e-4, dW_di / lam


@pytest.mark.parametrize("geom", [default_opener(), default_closer()], ids=["opener", "closer"])
@pytest.mark.parametrize("gap_mm", [0.05, 1.0, 4.0])
def test_default_mesh_is_converged(geom, gap_mm):
    """Halving every mesh size changes lambda by < 0.5 % and the torque by < 1 % from the seat to 4 mm.

    At 8 mm (informational in docs/theory.md §3) the calibrated opener's lambda changes by 0.54 % (measured).
    """
    mats = materials_for(geom)
    s = SolverSettings(virtual_work=False)
    r1, _, _ = solve_point(geom, gap_mm * 1e-3, 1000.0, MeshSettings(), s, mats)
    r2, _, _ = solve_point(geom, gap_mm * 1e-3, 1000.0, MeshSettings(scale=0.5), s, mats)
    dl = abs(r1.flux_linkage_Wb / r2.flux_linkage_Wb - 1)
    dt = abs(r1.torque_Nm / r2.torque_Nm - 1)
    assert dl < 0.005, f"flux linkage changes by {100 * dl:.2f} % on refinement"
    assert dt < 0.01, f"torque changes by {100 * dt:.2f} % on refinement"


@pytest.mark.parametrize("geom", [default_opener(), default_closer()], ids=["opener", "closer"])
@pytest.mark.parametrize("gap_mm,mmf", [(0.0, 5000.0), (8.0, 10.0)])
def test_extreme_points_converge_from_zero(geom, gap_mm, mmf):
    res, sol, _ = solve_point(geom, gap_mm * 1e-3, mmf, MeshSettings(), SolverSettings(), materials_for(geom))
    assert res.converged and res.residual <= 1e-8
    assert res.flux_linkage_Wb > 0 and res.torque_Nm > 0


def test_kelvin_boundary_is_insensitive_to_the_air_radius_and_dirichlet_is_not():
    """The Kelvin image makes the truncation radius irrelevant; A = 0 on the same disc
    truncates the leakage field.  Measured at 8 mm, where the far field matters most.
    """
    g = default_opener()
    mats = materials_for(g)
    s = SolverSettings(virtual_work=False)
    lam = {}
    for fac in (1.6, 3.0):
        gg = dataclasses.replace(g, air_radius_factor=fac)
        for b in ("kelvin", "dirichlet"):
            r, _, _ = solve_point(gg, 8e-3, 1000.0, MeshSettings(), dataclasses.replace(s, boundary=b), mats)
            lam[(fac, b)] = r.flux_linkage_Wb
    kel = abs(lam[(1.6, "kelvin")] / lam[(3.0, "kelvin")] - 1)
    trunc = abs(lam[(1.6, "dirichlet")] / lam[(3.0, "kelvin")] - 1)
    assert kel < 0.002, kel  # mesh differences only
    assert trunc > 3 * kel, (trunc, kel)


@pytest.mark.slow
@pytest.mark.parametrize("gap_mm", [0.1, 1.0, 4.0])
def test_second_order_elements_agree_with_first_order_on_the_actuator(gap_mm):
    """P2 end to end on the real geometry (its band torque integrates with the P2 quadrature).

    On a mesh of scale 0.75 P1 and P2 agree within 0.5 % (issue 13).  On the default mesh the calibrated
    opener's P1 lambda is 0.27 / 0.46 / 0.71 % below P2 at 0.1 / 1 / 4 mm (measured): P1's error there.
    """
    g = default_opener()
    mats, s, mesh = materials_for(g), SolverSettings(virtual_work=False), MeshSettings(scale=0.75)
    r1, _, _ = solve_point(g, gap_mm * 1e-3, 1000.0, mesh, s, mats)
    r2, _, m2 = solve_point(g, gap_mm * 1e-3, 1000.0, mesh, dataclasses.replace(s, element_order=2), mats)
    assert m2.order == 2 and r2.converged and r2.residual <= 1e-8
    assert abs(r2.flux_linkage_Wb / r1.flux_linkage_Wb - 1) < 0.005
    assert abs(r2.torque_Nm / r1.torque_Nm - 1) < 0.005
    assert abs(r2.resultant_radius_m / r1.resultant_radius_m - 1) < 0.01


@pytest.mark.slow
def test_second_order_elements_are_converged_on_the_default_mesh():
    g = default_opener()
    mats, s = materials_for(g), SolverSettings(virtual_work=False, element_order=2)
    r1, _, _ = solve_point(g, 1.0e-3, 1000.0, MeshSettings(), s, mats)
    r2, _, _ = solve_point(g, 1.0e-3, 1000.0, MeshSettings(scale=0.7), s, mats)
    # issue 13: refining the P2 mesh changes lambda and torque by less than 0.2 %
    assert abs(r1.flux_linkage_Wb / r2.flux_linkage_Wb - 1) < 0.002
    assert abs(r1.torque_Nm / r2.torque_Nm - 1) < 0.002


def test_resultant_radius_of_a_uniform_field_lies_at_the_poles_centroid():
    """Linear high-mu iron: the band force acts between the pole faces, at the radius the wedge's
    field puts it: with equal flux through both poles (series), the force per unit radius of pole k
    goes as r^-2 and its torque as r^-1, so T/F_n = sum ln(b/a) F_k^2 / sum (1/a - 1/b) F_k^2 with
    F_k the MMF drop of pole k (inversely proportional to its permeance ln(b/a))."""
    g = dataclasses.replace(default_opener(), end_winding_inductance_H=0.0, seat_residual_gap_m=0.0)  # thin wedge
    iron = LinearMaterial("iron", 1e6)
    md = build_mesh(g, 0.05e-3)
    m = build_model(md, g, {R.ARMATURE: iron, R.CORE_LEGS: iron, R.CORE_ROOT: iron})
    sol = m.solve(100.0)
    r = evaluate_point(m, sol, g, virtual_work=False)
    p1a, p1b, p2a, p2b = g.pole_edges_m
    ln1, ln2 = math.log(p1b / p1a), math.log(p2b / p2a)
    f1, f2 = 1 / ln1, 1 / ln2  # MMF drops of the two poles in series
    r_ref = (ln1 * f1 ** 2 + ln2 * f2 ** 2) / ((1 / p1a - 1 / p1b) * f1 ** 2 + (1 / p2a - 1 / p2b) * f2 ** 2)
    # fringing at the face edges moves the force outward a little: 3 %
    assert abs(r.resultant_radius_m / r_ref - 1) < 0.03, (r.resultant_radius_m, r_ref)
    assert r.force_normal_N > 0 and p1a < r.resultant_radius_m < p2b



@pytest.mark.slow
def test_the_default_geometry_meets_the_calibration_targets_at_every_calibration_point():
    """docs/theory.md §3: lambda within 20 %, valve force within 35 % of the published LPM, and the resultant
    radius T/F_n within 15 % of l_m, at every calibration point of both default magnets."""
    from fit.calibration import CALIBRATION_POINTS, FORCE_TOLERANCE, RADIUS_TOLERANCE, evaluate

    rows = [r for g in (default_opener(), default_closer()) for r in evaluate(g, CALIBRATION_POINTS)]
    assert len(rows) == len(CALIBRATION_POINTS) and all(r["converged"] for r in rows)
    bad = [(r["magnet"], r["gap_mm"], r["current_A"], round(r["flux_error"], 3), round(r["force_error"], 3),
            round(r["radius_error"], 3)) for r in rows
           if abs(r["flux_error"]) > 0.20 or abs(r["force_error"]) > FORCE_TOLERANCE
           or abs(r["radius_error"]) > RADIUS_TOLERANCE]
    assert not bad, bad
