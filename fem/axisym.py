r"""Nonlinear axisymmetric magnetostatics in the flux function :math:`\psi = r A_\varphi` (docs/plunger.md).

In the r-z half plane, with :math:`B_r = -\partial_z\psi / r` and :math:`B_z = \partial_r\psi / r` (so
:math:`|B| = |\nabla\psi| / r`), the field's energy per radian is :math:`\int w(|B|)\,r\,dA - \int J\psi\,dA`.
Its stationarity is the weak form

.. math::
    R(\psi; v) = \int_\Omega \frac{\nu(B^2)}{r}\,\nabla\psi\cdot\nabla v\,dA - \int_\Omega J v\,dA = 0,

with :math:`\psi = 0` on the axis (where :math:`\psi \sim r^2`) and on the far boundary.  Newton's tangent
adds :math:`d\,(\nabla\psi\cdot\nabla u)(\nabla\psi\cdot\nabla v)/r^3` with :math:`d = 2\,d\nu/dB^2`
(:meth:`fem.materials.BHCurve.nu_d`).  The quadrature points are interior, so :math:`1/r` is never evaluated
on the axis.

Post-processing: the flux linkage of a uniformly distributed winding,
:math:`\lambda = (2\pi N / S)\int_{coil}\psi\,dA` (the flux through a circle of radius r is
:math:`2\pi\psi`); the coenergy :math:`W' = 2\pi\int w'(B)\,r\,dA`; the axial force on the armature two
ways: the Maxwell stress in the air elements next to it, :math:`F_z = -2\pi\int (\sigma\nabla\phi)_z\,r\,dA`
with :math:`\sigma = \nu_0(B\otimes B - \tfrac12 B^2 I)` and :math:`\phi` = 1 on the armature's nodes, and
the virtual work :math:`\partial W'/\partial z` at constant current, the armature's nodes moved by
:math:`\pm\delta` and the field solved again.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import spsolve
from skfem import Basis, BilinearForm, ElementTriP1, ElementTriP2, Functional, LinearForm, MeshTri, asm
from skfem.helpers import dot, grad

from geometry.plunger import (
    AIR,
    ARMATURE,
    AXIS,
    COIL,
    OUTER,
    STATOR,
    PlungerMesh,
)
from lpm.published import NU0

__all__ = ["AxisymModel", "AxisymSolution", "build_axisym_model", "solve_axisym", "load", "residual", "tangent",
           "stiffness", "flux_linkage",
           "coenergy", "maxwell_force_z", "virtual_work_force_z", "flux_through_disc", "armature_indicator",
           "armature_flux", "characteristic", "characteristic_tables", "stored_energy", "flux_linkage_of",
           "element_B", "PLUNGER_TABLE_CURRENTS_A", "plunger_table"]


@BilinearForm
def _tangent(u, v, w):
    r = w.x[0]
    gp = grad(w["psi"])
    return (w["nu"] * dot(grad(u), grad(v)) + w["d"] / r ** 2 * dot(gp, grad(u)) * dot(gp, grad(v))) / r


@LinearForm
def _internal(v, w):
    return w["nu"] * dot(grad(w["psi"]), grad(v)) / w.x[0]


@LinearForm
def _source(v, w):
    return w["j"] * v


@Functional
def _coenergy_density(w):
    return w["wc"] * w.x[0]


@Functional
def _maxwell_z(w):
    r = w.x[0]
    gp = grad(w["psi"])
    br, bz = -gp[1] / r, gp[0] / r
    gphi = grad(w["phi"])
    half = 0.5 * (br * br + bz * bz)
    return NU0 * (br * bz * gphi[0] + (bz * bz - half) * gphi[1]) * r


@dataclass
class AxisymModel:
    """The assembled pieces of one plunger mesh: basis, materials per element, coil, Dirichlet nodes."""

    mesh: PlungerMesh
    basis: Basis
    materials: dict            # region name -> material with nu_d(b2) and coenergy_density(b)
    region_of: np.ndarray      # element -> region name index
    names: tuple
    coil_density: np.ndarray   # per element: turns / coil area [1/m^2] in the coil, else 0
    dirichlet: np.ndarray      # DOFs with psi = 0
    turns: int

    @property
    def order(self) -> int:
        """Polynomial degree of the elements."""
        return 2 if isinstance(self.basis.elem, ElementTriP2) else 1


@dataclass
class AxisymSolution:
    """A converged solve: psi DOFs [Wb/rad], the current [A], Newton iterations and the final relative residual."""

    psi: np.ndarray
    current_A: float
    iterations: int
    residual: float


def build_axisym_model(mesh: PlungerMesh, materials: dict, order: int = 1) -> AxisymModel:
    """Return the model of ``mesh`` with ``materials`` (region -> material; air and coil default to vacuum)."""
    m = MeshTri(mesh.p, mesh.t)
    basis = Basis(m, ElementTriP2() if order == 2 else ElementTriP1())
    names = (AIR, STATOR, ARMATURE, COIL)
    region_of = np.zeros(mesh.t.shape[1], dtype=int)
    for k, n in enumerate(names):
        region_of[mesh.subdomains.get(n, [])] = k
    g = mesh.geometry
    coil = np.where(region_of == names.index(COIL), g.turns / g.coil_area_m2, 0.0)
    nodes = np.unique(np.concatenate([mesh.boundary_nodes[AXIS], mesh.boundary_nodes[OUTER]]))
    on = np.isin(m.facets, nodes).all(axis=0)
    dofs = basis.get_dofs(np.nonzero(on)[0]).all() if on.any() else np.array([], dtype=int)
    return AxisymModel(mesh, basis, materials, region_of, names, coil, np.unique(dofs), g.turns)


def _coefficients(model: AxisymModel, psi: np.ndarray, with_d: bool = True):
    """Return nu and d at the quadrature points (elements x points) for the iterate ``psi``."""
    b = model.basis
    gp = b.interpolate(psi).grad
    r = b.mapping.F(b.X)[0]
    b2 = (gp[0] ** 2 + gp[1] ** 2) / r ** 2
    nu = np.full(b2.shape, NU0)
    d = np.zeros(b2.shape)
    for k, name in enumerate(model.names):
        mat = model.materials.get(name)
        sel = model.region_of == k
        if mat is None or not sel.any():
            continue
        n_, d_ = mat.nu_d(b2[sel], with_d=with_d)
        nu[sel] = n_
        if with_d:
            d[sel] = d_
    return nu, d, b2, r


def load(model: AxisymModel, current_A: float) -> np.ndarray:
    """Return the source vector int J v dA of the coil current ``current_A`` [A]."""
    b = model.basis
    return asm(_source, b, j=np.repeat(model.coil_density[:, None], b.X.shape[1], axis=1) * current_A)


def residual(model: AxisymModel, psi: np.ndarray, F: np.ndarray) -> np.ndarray:
    """R(psi) = int nu(B^2)/r grad psi . grad v dA - F."""
    nu, _, _, _ = _coefficients(model, psi, with_d=False)
    return asm(_internal, model.basis, nu=nu, psi=model.basis.interpolate(psi)) - F


def tangent(model: AxisymModel, psi: np.ndarray):
    """Newton's tangent dR/dpsi at ``psi`` (sparse)."""
    nu, d, _, _ = _coefficients(model, psi)
    return asm(_tangent, model.basis, nu=nu, d=d, psi=model.basis.interpolate(psi))


def solve_axisym(model: AxisymModel, current_A: float, psi0: np.ndarray | None = None, tol: float = 1e-9,
                 max_iter: int = 50) -> AxisymSolution:
    """Solve for the coil current ``current_A`` [A] by Newton with the full tangent and a backtracking line search.

    Converged when ``||R|| / ||F|| <= tol`` on the free DOFs.  ``psi0``: a start (a previous solution).
    """
    b = model.basis
    F = load(model, current_A)
    psi = b.zeros() if psi0 is None else np.array(psi0, float)
    psi[model.dirichlet] = 0.0
    free = np.setdiff1d(np.arange(b.N), model.dirichlet)
    scale = max(np.linalg.norm(F[free]), 1e-300)
    R = residual(model, psi, F)
    res = np.linalg.norm(R[free]) / scale
    it = 0
    while res > tol and it < max_iter:
        K = tangent(model, psi)
        du = np.zeros(b.N)
        du[free] = spsolve(sp.csr_matrix(K[free][:, free]), -R[free])
        step = 1.0
        for _ in range(20):
            trial = psi + step * du
            Rt = residual(model, trial, F)
            rt = np.linalg.norm(Rt[free]) / scale
            if rt < res or step < 1e-3:
                break
            step *= 0.5
        psi, R, res = trial, Rt, rt
        it += 1
    if res > tol:
        raise RuntimeError(f"axisymmetric Newton did not converge: residual {res:.2e} after {it} iterations")
    return AxisymSolution(psi, float(current_A), it, float(res))


def stiffness(basis: Basis, nu: float = NU0):
    """Return the linear axisymmetric operator int nu/r grad u . grad v dA on any basis (manufactured checks)."""
    zero = basis.zeros()
    shape = basis.interpolate(zero).value.shape
    return asm(_tangent, basis, nu=np.full(shape, nu), d=np.zeros(shape), psi=basis.interpolate(zero))


def element_B(model: AxisymModel, sol: AxisymSolution) -> np.ndarray:
    """Flux density (B_r, B_z) [T] per element, the mean over its quadrature points: shape (2, elements)."""
    b = model.basis
    gp = b.interpolate(sol.psi).grad
    r = b.mapping.F(b.X)[0]
    return np.vstack([(-gp[1] / r).mean(axis=1), (gp[0] / r).mean(axis=1)])


def flux_linkage_of(model: AxisymModel, psi: np.ndarray) -> float:
    """Flux linkage [Wb] of the field ``psi``: 2 pi c(psi), c(v) = int_coil (N/S) v dA."""
    return 2.0 * np.pi * float(load(model, 1.0) @ psi)


def flux_linkage(model: AxisymModel, sol: AxisymSolution) -> float:
    """Flux linkage [Wb] of the uniformly distributed winding: (2 pi N / S) int_coil psi dA."""
    return flux_linkage_of(model, sol.psi)


def _field_integral(model: AxisymModel, psi: np.ndarray, density: str) -> float:
    """2 pi int w r dA of the materials' ``density`` ("coenergy_density" or "energy_density"; B^2/2mu0 in air)."""
    _, _, b2, _ = _coefficients(model, psi, with_d=False)
    wc = 0.5 * NU0 * b2
    for k, name in enumerate(model.names):
        mat = model.materials.get(name)
        sel = model.region_of == k
        if mat is not None and sel.any():
            wc[sel] = getattr(mat, density)(np.sqrt(b2[sel]))
    return 2.0 * np.pi * float(_coenergy_density.assemble(model.basis, wc=wc))


def coenergy(model: AxisymModel, sol: AxisymSolution) -> float:
    """Magnetic coenergy [J] of the whole field: 2 pi int w'(B) r dA."""
    return _field_integral(model, sol.psi, "coenergy_density")


def stored_energy(model: AxisymModel, psi: np.ndarray) -> float:
    """Magnetic energy [J] stored in the field ``psi``: 2 pi int w(B) r dA."""
    return _field_integral(model, psi, "energy_density")


def armature_indicator(model: AxisymModel):
    """Return the band weight at the quadrature points: the P1 hat functions of the armature's nodes summed.

    1 on the armature, 0 beyond the air elements that touch it, linear in between: the same field as the
    virtual displacement of :func:`virtual_work_force_z` (which moves the mesh's vertices), at any order.
    """
    b = model.basis
    p1 = Basis(b.mesh, ElementTriP1(), quadrature=(b.X, b.W))
    phi = p1.zeros()
    phi[np.unique(model.mesh.t[:, model.mesh.subdomains[ARMATURE]])] = 1.0
    return p1.interpolate(phi)


def maxwell_force_z(model: AxisymModel, sol: AxisymSolution) -> float:
    """Axial force on the armature [N] from the Maxwell stress in the air next to it (+z: opening the gap)."""
    b = model.basis
    return -2.0 * np.pi * float(_maxwell_z.assemble(b, psi=b.interpolate(sol.psi), phi=armature_indicator(model)))


def _moved(model: AxisymModel, dz: float) -> AxisymModel:
    """Return the same model with the armature's nodes moved by ``dz`` along z (air elements next to it stretch)."""
    mesh = model.mesh
    arm_nodes = np.unique(mesh.t[:, mesh.subdomains[ARMATURE]])
    p = mesh.p.copy()
    p[1, arm_nodes] += dz
    moved = PlungerMesh(p, mesh.t, mesh.subdomains, mesh.boundary_nodes, mesh.gap_m + dz, mesh.geometry,
                        mesh.air_radius_m)
    return build_axisym_model(moved, model.materials, model.order)


def virtual_work_force_z(model: AxisymModel, sol: AxisymSolution, dz: float = 1e-6) -> float:
    """Axial force [N] as dW'/dz at constant current (central difference, armature moved by +-``dz``)."""
    w = []
    for s in (+1.0, -1.0):
        m = _moved(model, s * dz)
        w.append(coenergy(m, solve_axisym(m, sol.current_A, sol.psi)))
    return (w[0] - w[1]) / (2.0 * dz)


def armature_flux(model: AxisymModel, sol: AxisymSolution, samples: int = 200) -> float:
    """Flux through the armature [Wb]: the largest flux through its cross-section along its length.

    Flux enters the armature through its end face and its side near the pole and leaves it into the bore's
    bottom; the section that carries the most is where the armature is a flux tube of the magnetic circuit
    (the Modelica library's armature flux).
    """
    g, gap = model.mesh.geometry, model.mesh.gap_m
    z0 = g.pole_face_z_m + gap
    zs = np.linspace(z0 + 1e-6, z0 + g.l_armature_m - 1e-6, samples)
    pts = np.vstack([np.full(samples, g.r_armature_m * (1 - 1e-6)), zs])
    return 2.0 * np.pi * float(np.max(model.basis.interpolator(sol.psi)(pts)))


def characteristic(geom, gaps_m, current_A: float, materials: dict, order: int = 2, size_scale: float = 1.0,
                   progress=None) -> dict:
    """Compute the static characteristic over ``gaps_m`` at ``current_A``: inductance, armature flux, forces.

    Returns arrays ``inductance_H``, ``flux_linkage_Wb``, ``armature_flux_Wb``, ``force_N`` (Maxwell stress,
    negative: closing the gap), ``force_virtual_work_N``, ``newton_iterations``, ``nodes``.
    """
    keys = ("inductance_H", "flux_linkage_Wb", "armature_flux_Wb", "force_N", "force_virtual_work_N",
            "newton_iterations", "nodes")
    out = {k: [] for k in keys}
    for gap in gaps_m:
        mesh = geom.mesh(float(gap), size_scale=size_scale)
        model = build_axisym_model(mesh, materials, order)
        sol = solve_axisym(model, current_A)
        lam = flux_linkage(model, sol)
        vals = (lam / current_A, lam, armature_flux(model, sol), maxwell_force_z(model, sol),
                virtual_work_force_z(model, sol), sol.iterations, mesh.p.shape[1])
        for k, v in zip(keys, vals, strict=True):
            out[k].append(v)
        if progress is not None:
            progress(1)
    return {k: np.array(v) for k, v in out.items()}


def flux_through_disc(model: AxisymModel, sol: AxisymSolution, r_m: float, z_m: float) -> float:
    """Flux [Wb] through the disc of radius ``r_m`` at height ``z_m``: 2 pi psi(r, z)."""
    value = model.basis.interpolator(sol.psi)(np.array([[r_m], [z_m]]))
    return 2.0 * np.pi * float(np.ravel(value)[0])


def characteristic_tables(geom, gaps_m, currents_A, materials: dict, order: int = 2, size_scale: float = 1.0,
                          progress=None) -> dict:
    """Flux linkage and force over (gap x current): one mesh per gap, the currents in rising order from the last.

    Returns ``gap_m``, ``current_A``, ``flux_linkage_Wb`` (gap, current) and ``force_N`` (Maxwell stress,
    negative: closing the gap); ``newton_iterations`` in all.
    """
    gaps, cur = np.asarray(gaps_m, float), np.asarray(currents_A, float)
    lam, force = np.zeros((gaps.size, cur.size)), np.zeros((gaps.size, cur.size))
    iterations = 0
    for a, gap in enumerate(gaps):
        model = build_axisym_model(geom.mesh(float(gap), size_scale=size_scale), materials, order)
        psi = None
        for k, i in enumerate(cur):
            if i == 0.0:
                continue
            sol = solve_axisym(model, float(i), psi)
            psi, iterations = sol.psi, iterations + sol.iterations
            lam[a, k], force[a, k] = flux_linkage(model, sol), maxwell_force_z(model, sol)
        if progress is not None:
            progress(1)
    return {"gap_m": gaps, "current_A": cur, "flux_linkage_Wb": lam, "force_N": force,
            "newton_iterations": iterations}


#: The plunger table's current axis [A]: dense up to the 1.2 A of 12 V on 10 ohm (the pull-in), then to 3 A.
PLUNGER_TABLE_CURRENTS_A = np.array([0.0, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.3, 1.5,
                                     2.0, 2.5, 3.0])


def plunger_table(geom, n_gaps: int, order: int, materials: dict, progress=None, executor=None):
    """Return the characteristic table of an axisymmetric family's ``geom`` (``fea_<name>.nc``), with units.

    ``n_gaps`` gaps log-spaced from the stop at 0.25 mm to 5 mm (denser towards the stop) x
    :data:`PLUNGER_TABLE_CURRENTS_A`; flux linkage [Wb] and the Maxwell-stress force [N] (negative: closing).
    ``executor`` (a ``concurrent.futures`` executor) solves the gaps side by side; each gap is the same solve
    as in :func:`characteristic_tables` (its own mesh, the currents warm-started in rising order), so the
    table is the same bit for bit.
    """
    import json

    import xarray as xr

    gaps = np.geomspace(*geom.gap_range_m, n_gaps)  # between the family's stops
    if executor is None:
        t = characteristic_tables(geom, gaps, PLUNGER_TABLE_CURRENTS_A, materials, order, progress=progress)
    else:
        futures = [executor.submit(characteristic_tables, geom, [g], PLUNGER_TABLE_CURRENTS_A, materials, order)
                   for g in gaps]
        parts = []
        for f in futures:
            parts.append(f.result())
            if progress is not None:
                progress(1)
        t = {k: np.vstack([p[k] for p in parts]) for k in ("flux_linkage_Wb", "force_N")}
        t["newton_iterations"] = sum(p["newton_iterations"] for p in parts)
    names = sorted({m.name for m in materials.values()})
    return xr.Dataset({"flux_linkage_Wb": (("gap_m", "current_A"), t["flux_linkage_Wb"], {"units": "Wb"}),
                       "force_N": (("gap_m", "current_A"), t["force_N"], {"units": "N",
                                                                          "note": "negative: closing the gap"})},
                      coords={"gap_m": ("gap_m", gaps, {"units": "m"}),
                              "current_A": ("current_A", PLUNGER_TABLE_CURRENTS_A, {"units": "A"})},
                      attrs={"actuator": geom.name, "element_order": order, "material": ", ".join(names),
                             "geometry": json.dumps(dataclasses.asdict(geom), sort_keys=True),
                             "newton_iterations": int(t["newton_iterations"])})
