r"""Post-processing of a static solution: flux linkage, coenergy, torque, force, B.

* Flux linkage :math:`\lambda = N\,d\,(\langle A\rangle_+ - \langle A\rangle_-) + L_{end} i`,
  computed as :math:`N d\, f^T a` with :math:`f` the load vector per unit
  ampere-turn, so that :math:`\lambda = \partial W'/\partial i` holds exactly
  for the discrete coenergy.
* Coenergy :math:`W' = d \int_\Omega w'(|B|)\,d\Omega` (+ :math:`\tfrac12 L_{end} i^2`).
* Torque about the pivot, positive when it closes the gap, two ways:

  - **weighted Maxwell-stress band**: :math:`T = \int \mathbf{w}\cdot(\sigma\nabla\phi)\,d\Omega`,
    :math:`\mathbf{w} = e_z\times(\mathbf{x}-\mathbf{x}_p)`, with the weight
    :math:`\phi` equal to 1 on the armature, 0 away from it, and linear
    across the layers of the gap band (an Arkkio-type average over the gap);
  - **virtual work**: :math:`T = -\partial W'/\partial\theta|_i` by a central
    difference of the coenergy of two further nonlinear solves with the
    armature nodes rigidly rotated by :math:`\pm\delta\theta` about the pivot.

  The two are independent computations; they agree when the field is
  resolved in the air around the armature.
* Valve-equivalent force :math:`F_v = T/l_v` (docs/theory.md §3, conjugate to the valve
  position) and the force at the poles' resultant radius :math:`F_m = T/l_m`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from skfem import Basis, ElementTriP1, Functional

from geometry import regions as R
from geometry.params import MagnetGeometry
from lpm.published import NU0

from . import forms
from .static import StaticModel, StaticSolution, factorize

__all__ = ["flux_linkage", "coenergy", "maxwell_torque", "maxwell_torque_forms", "maxwell_band", "normal_force",
           "virtual_work_torque", "field_energy", "band_weight",
           "element_B", "PointResult", "raw_point", "scale_point", "evaluate_point"]


def flux_linkage(model: StaticModel, sol: StaticSolution, end_winding_H: float = 0.0) -> float:
    """Coil flux linkage [Wb] (2-D part plus ``end_winding_H`` times the current)."""
    c = model.coil
    i = sol.mmf_At / c.turns
    return float(c.turns * c.depth_m * (model.f_coil @ sol.a) + end_winding_H * i)


def sense_flux_linkage(model: StaticModel, sol: StaticSolution) -> float:
    """Flux linkage of the flux-sensing coil [Wb] (N_fc turns)."""
    c = model.sense
    return float(c.turns * c.depth_m * (model.f_sense @ sol.a))


def element_B(model: StaticModel, a: np.ndarray) -> np.ndarray:
    """Flux density (Bx, By) [T] per element (P1) or at quadrature points (P2)."""
    if model.kernel is not None:
        g = model.kernel.grad(a)
        return np.stack([g[:, 1], -g[:, 0]], axis=0)
    gA = model.basis.interpolate(a).grad
    return np.stack([gA[1], -gA[0]], axis=0)


def _coenergy_density(model: StaticModel, b2: np.ndarray) -> np.ndarray:
    out = 0.5 * NU0 * b2
    for k, c in enumerate(model.curves):
        sel = model.mat == k
        out[sel] = c.coenergy_density(np.sqrt(b2[sel]))
    return out


@Functional
def _density(w):
    return w["wp"]


def coenergy(model: StaticModel, a: np.ndarray, mmf_At: float = 0.0, end_winding_H: float = 0.0) -> float:
    """Magnetic coenergy [J] of the field ``a`` over the stack depth (+ end winding)."""
    i = mmf_At / model.coil.turns
    extra = 0.5 * end_winding_H * i * i
    if model.kernel is not None:
        g = model.kernel.grad(a)
        wp = _coenergy_density(model, (g * g).sum(axis=1))
        return float(model.coil.depth_m * np.sum(model.kernel.area * wp) + extra)
    gA = model.basis.interpolate(a).grad
    wp = _coenergy_density(model, (gA ** 2).sum(axis=0))
    return float(model.coil.depth_m * _density.assemble(model.basis, wp=wp) + extra)


def band_weight(model: StaticModel) -> np.ndarray:
    """Nodal weight phi: 1 on the armature, linear across the gap layers, 0 elsewhere."""
    md = model.md
    phi = np.zeros(md.p.shape[1])
    n = md.n_layers
    for k, nodes in md.gap_layer_nodes.items():
        phi[nodes] = k / n
    phi[np.unique(md.t[:, md.subdomains[R.ARMATURE]])] = 1.0
    return phi


def _band_elements(model: StaticModel):
    """(elements of the band, grad phi on them, their centroids and areas): fixed by the mesh (cached)."""
    band = model.post_cache.get("band")
    if band is None:
        k = model.kernel
        gphi = np.einsum("mkd,mk->md", k.G, band_weight(model)[k.t.T])
        sel = np.flatnonzero(np.any(gphi != 0, axis=1))
        band = model.post_cache["band"] = (sel, gphi[sel], k.centroid[sel], k.area[sel])
    return band


def _band_kernel(model: StaticModel, a: np.ndarray, pivot):
    """(T, Gx, Gy) of the weighted band with the P1 kernel (one value per element)."""
    sel, gp, c, w = _band_elements(model)
    g = model.kernel.grad_of(a, sel)
    bx, by = g[:, 1], -g[:, 0]
    half = 0.5 * (bx * bx + by * by)
    sx = NU0 * ((bx * bx - half) * gp[:, 0] + bx * by * gp[:, 1])
    sy = NU0 * (bx * by * gp[:, 0] + (by * by - half) * gp[:, 1])
    x = c[:, 0] - pivot[0]
    y = c[:, 1] - pivot[1]
    d = model.coil.depth_m
    return float(d * np.sum(w * (-y * sx + x * sy))), float(d * np.sum(w * sx)), float(d * np.sum(w * sy))


def maxwell_torque(model: StaticModel, a: np.ndarray, pivot: tuple[float, float] = (0.0, 0.0)) -> float:
    """Weighted-band Maxwell-stress torque about ``pivot`` [N m], positive closing the gap."""
    if model.kernel is not None:
        return _band_kernel(model, a, pivot)[0]
    return maxwell_torque_forms(model, a, pivot)


def _band_bases(model: StaticModel, a: np.ndarray):
    # the weight phi is P1; its basis must use the solution basis' quadrature (P2 integrates at order 4)
    basis = model.basis
    b1 = Basis(model.mesh, ElementTriP1(), quadrature=basis.quadrature)
    return basis, basis.interpolate(a), b1.interpolate(band_weight(model))


def maxwell_torque_forms(model: StaticModel, a: np.ndarray, pivot: tuple[float, float] = (0.0, 0.0)) -> float:
    """Assemble the same torque with the readable skfem form (any element order)."""
    basis, A, ph = _band_bases(model, a)
    val = forms.maxwell_torque_density.assemble(basis, A=A, phi=ph, nu0=NU0, xp=pivot[0], yp=pivot[1])
    return float(model.coil.depth_m * val)


def maxwell_band(model: StaticModel, a: np.ndarray,
                 pivot: tuple[float, float] = (0.0, 0.0)) -> tuple[float, float, float]:
    """Weighted-band torque [N m] and the band force vector (Gx, Gy) [N] on the armature.

    (Gx, Gy) carries the sign convention of the torque: a force G at radius r, normal to the armature,
    gives T = r G.n with n = (-sin theta, cos theta); :func:`normal_force` is that component.
    """
    if model.kernel is not None:
        return _band_kernel(model, a, pivot)
    basis, A, ph = _band_bases(model, a)
    kw = dict(A=A, phi=ph, nu0=NU0)
    T = forms.maxwell_torque_density.assemble(basis, xp=pivot[0], yp=pivot[1], **kw)
    gx = forms.maxwell_traction_x.assemble(basis, **kw)
    gy = forms.maxwell_traction_y.assemble(basis, **kw)
    d = model.coil.depth_m
    return float(d * T), float(d * gx), float(d * gy)


def normal_force(model: StaticModel, a: np.ndarray) -> float:
    """Total force on the armature normal to its plate [N], positive toward the poles (band Maxwell stress).

    The band gives the force (F_x, F_y) in the magnet's frame, whose pole faces lie on y = 0; the plate is
    rotated by the armature angle theta about the pivot, so its normal toward the poles is (-sin theta, cos theta).
    """
    _, gx, gy = maxwell_band(model, a)
    th = model.md.theta_rad
    return float(-np.sin(th) * gx + np.cos(th) * gy)


def _armature_support(model: StaticModel):
    """(armature nodes, elements with a node among them): what a rotation of the armature moves (cached)."""
    sup = model.post_cache.get("armature")
    if sup is None:
        nodes = np.unique(model.md.t[:, model.md.subdomains[R.ARMATURE]])
        elems = np.flatnonzero(np.isin(model.mesh.t, nodes).any(axis=0))
        sup = model.post_cache["armature"] = (nodes, elems)
    return sup


def _rotated_nodes(model: StaticModel, dtheta: float, pivot) -> np.ndarray:
    p = model.mesh.p.copy()
    nodes = _armature_support(model)[0]
    x, y = p[0, nodes] - pivot[0], p[1, nodes] - pivot[1]
    c, s = np.cos(dtheta), np.sin(dtheta)
    p[0, nodes] = pivot[0] + c * x - s * y
    p[1, nodes] = pivot[1] + s * x + c * y
    return p


def _element_energies(model: StaticModel, g: np.ndarray, area: np.ndarray, mat: np.ndarray) -> np.ndarray:
    """Return the field energy per unit depth [J/m] of elements with gradients ``g``, areas, material indices."""
    b = np.sqrt((g * g).sum(axis=1))
    w = 0.5 * NU0 * b * b
    for k, c in enumerate(model.curves):
        sel = mat == k
        w[sel] = c.energy_density(b[sel])
    return area * w


def field_energy(model: StaticModel, a: np.ndarray) -> float:
    """Return the stored field energy [J] of the 2-D field ``a`` over the stack depth (P1 kernel)."""
    E = _element_energies(model, model.kernel.grad(a), model.kernel.area, model.mat)
    return float(model.coil.depth_m * np.sum(E))


def virtual_work_torque(model: StaticModel, sol: StaticSolution, rel_step: float = 2e-3,
                        pivot: tuple[float, float] = (0.0, 0.0), tol: float = 1e-10,
                        method: str = "fixed_potential") -> tuple[float, int]:
    r"""Torque closing the gap [N m] as :math:`-dW'/d\theta` at constant current, and the extra iterations.

    ``method="fixed_potential"`` (default, P1): Coulomb's virtual work.  The
    coil does not move, so by the envelope theorem
    :math:`dW'/d\theta|_i = -\partial W(a,\theta)/\partial\theta|_a`: the
    field energy is differenced on the two meshes with the armature rotated by
    :math:`\pm\delta\theta` *at the same nodal potentials*.  No extra solve.

    ``method="resolve"``: two further nonlinear solves on the rotated meshes
    (Newton from ``sol`` with its factorised tangent) and a central difference
    of their coenergies.  The same derivative computed the long way; the test
    suite checks that the two agree.
    """
    theta = model.md.theta_rad
    dth = rel_step * theta
    if method == "fixed_potential" and model.kernel is not None:
        # the element energies of the rotated meshes: only the elements at the armature change (the sum over
        # all of them, in the same order, is the field energy of the moved model: the same bits)
        elems = _armature_support(model)[1]
        E = _element_energies(model, model.kernel.grad(sol.a), model.kernel.area, model.mat)
        W = []
        for s in (1.0, -1.0):
            area, g = model.kernel.moved_area_grad(_rotated_nodes(model, s * dth, pivot), elems, sol.a)
            Es = E.copy()
            Es[elems] = _element_energies(model, g, area, model.mat[elems])
            W.append(float(model.coil.depth_m * np.sum(Es)))
        return float((W[0] - W[1]) / (2 * dth)), 0
    if method not in ("fixed_potential", "resolve"):
        raise ValueError(f"virtual work method {method!r}: use 'fixed_potential' or 'resolve'")
    K = getattr(model, "last_lu", None)
    if K is None:
        K = factorize(model.tangent_reduced(sol.a))
    f = model.restrict(sol.mmf_At * model.f_coil)
    fn = np.linalg.norm(f)
    W, iters = [], 0
    for sgn in (1.0, -1.0):
        m2 = model.moved(_rotated_nodes(model, sgn * dth, pivot))
        x = sol.reduced.copy()
        for k in range(60):
            r = m2.restrict(m2.residual_full(m2.expand(x))) - f
            if np.linalg.norm(r) <= tol * fn:
                break
            if k == 30:  # the reused tangent is too far off: take a fresh one
                K = factorize(m2.tangent_reduced(m2.expand(x)))
            x = x - K.solve(r)
            iters += 1
        W.append(coenergy(m2, m2.expand(x)))
    return float(-(W[0] - W[1]) / (2 * dth)), iters


@dataclass(frozen=True)
class PointResult:
    """Everything one static operating point reports (SI units)."""

    gap_mm: float
    mmf_At: float
    current_A: float
    flux_linkage_Wb: float
    sense_flux_linkage_Wb: float
    coenergy_J: float
    torque_Nm: float
    torque_virtual_work_Nm: float
    force_valve_N: float
    force_magnet_N: float
    force_normal_N: float
    resultant_radius_m: float
    newton_iterations: int
    residual: float
    converged: bool


def raw_point(model: StaticModel, sol: StaticSolution, geom: MagnetGeometry, virtual_work: bool = True) -> dict:
    """Return the turn-independent record of one solved point: what the sweep caches (``fem.cache.RAW_FIELDS``).

    Flux linkages per turn (the 2-D field's, without end windings), the 2-D coenergy, the band torque and,
    if ``virtual_work`` and the solve converged, the virtual-work torque; Newton's figures.  Turns, the end-
    winding inductance and the levers only rescale it (:func:`scale_point`), so they never re-solve.
    """
    vw = float("nan")
    if virtual_work and sol.converged:
        vw, _ = virtual_work_torque(model, sol)
    return {"flux_per_turn_Wb": flux_linkage(model, sol) / geom.turns,
            "sense_flux_per_turn_Wb": sense_flux_linkage(model, sol) / geom.sense_turns,
            "coenergy_2d_J": coenergy(model, sol.a), "torque_Nm": maxwell_torque(model, sol.a),
            "torque_virtual_work_Nm": vw, "newton_iterations": int(sol.newton_iterations),
            "residual": float(sol.residual), "converged": bool(sol.converged)}


def scale_point(raw: dict, geom: MagnetGeometry, mmf_At: float) -> dict:
    """Return the coil's quantities of a :func:`raw_point` record at ``mmf_At`` (turns, end windings, levers).

    flux_linkage_Wb = N (flux per turn) + L_end i, sense_flux_linkage_Wb = N_fc (its flux per turn),
    coenergy_J = W'_2D + L_end i^2 / 2, force_valve_N = T / l_v, force_magnet_N = T / l_m.
    """
    N, L = geom.turns, geom.end_winding_inductance_H
    i = mmf_At / N
    return {"current_A": i, "flux_linkage_Wb": N * raw["flux_per_turn_Wb"] + L * i,
            "sense_flux_linkage_Wb": geom.sense_turns * raw["sense_flux_per_turn_Wb"],
            "coenergy_J": raw["coenergy_2d_J"] + 0.5 * L * i * i, "torque_Nm": raw["torque_Nm"],
            "torque_virtual_work_Nm": raw["torque_virtual_work_Nm"],
            "force_valve_N": raw["torque_Nm"] / geom.lever_valve_m,
            "force_magnet_N": raw["torque_Nm"] / geom.lever_magnet_m}


def evaluate_point(model: StaticModel, sol: StaticSolution, geom: MagnetGeometry,
                   virtual_work: bool = True) -> PointResult:
    """Post-process one solution into a :class:`PointResult` (:func:`raw_point` scaled by :func:`scale_point`).

    ``force_normal_N`` is the total normal force on the armature (:func:`normal_force`) and
    ``resultant_radius_m`` = T / F_n the radius at which it acts, from the same weighted Maxwell-stress band.
    """
    raw = raw_point(model, sol, geom, virtual_work)
    F_n = normal_force(model, sol.a)
    T = raw["torque_Nm"]
    return PointResult(gap_mm=model.md.gap_m * 1e3, mmf_At=sol.mmf_At, **scale_point(raw, geom, sol.mmf_At),
                       force_normal_N=F_n, resultant_radius_m=T / F_n if F_n > 0 else float("nan"),
                       newton_iterations=sol.newton_iterations, residual=sol.residual, converged=sol.converged)
