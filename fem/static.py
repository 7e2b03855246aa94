"""Nonlinear magnetostatic A_z solver on a :class:`geometry.MeshData`.

Newton-Raphson with the full tangent, a backtracking line search on the
residual norm, continuation in the source from a previous solution and,
if a step still fails, automatic sub-stepping of the load.  Convergence is
declared on the residual relative to the load (thesis (3.67)),
``||R|| / ||F|| <= tol`` (default 1e-8).

Two assembly paths assemble the same matrices: skfem forms
(:mod:`fem.forms`, any element order) and, for P1, a vectorised numpy
kernel (:mod:`fem.kernel`) used in the sweeps because it is ~20x faster;
``tests/test_static.py`` checks that both give the same matrix.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree
from skfem import Basis, ElementTriP1, ElementTriP2, MeshTri

from geometry import regions as R
from geometry.builder import MeshData
from geometry.params import MagnetGeometry
from lpm.published import NU0

from . import forms
from .kernel import P1Kernel
from .linsolve import factorize
from .materials import BHCurve

__all__ = ["StaticModel", "StaticSolution", "StrandedCoil", "build_model", "element_areas"]


@dataclass(frozen=True)
class StrandedCoil:
    """Stranded coil: ``turns`` in series, sides by region name, stack ``depth_m`` [m]."""

    turns: int
    depth_m: float
    positive: tuple = (R.COIL_POS,)
    negative: tuple = (R.COIL_NEG,)


@dataclass
class StaticSolution:
    """Solution of one static solve.

    Attributes
    ----------
    a : ndarray
        Full DOF vector of A_z [Wb/m].
    mmf_At : float
        Ampere-turns N i [A].
    newton_iterations : int
        Newton iterations taken (all sub-steps).
    residual : float
        Final ||R|| / ||F||.
    converged : bool
    """

    a: np.ndarray
    mmf_At: float
    newton_iterations: int
    residual: float
    converged: bool
    reduced: np.ndarray = field(repr=False, default=None)


class StaticModel:
    """Assembled data of one mesh: basis, materials, DOF reduction, coil loads."""

    #: A reused (chord) tangent is kept while each step cuts the residual by this factor.
    chord_rate = 0.2

    def __init__(self, md: MeshData, materials: dict[str, BHCurve], coil: StrandedCoil,
                 sense: StrandedCoil | None = None, order: int = 1, boundary: str = "kelvin"):
        if order not in (1, 2):
            raise ValueError("element_order must be 1 or 2")
        if boundary not in ("kelvin", "dirichlet"):
            raise ValueError("boundary must be 'kelvin' or 'dirichlet'")
        if boundary == "kelvin" and md.infinity_node is None:
            raise ValueError("boundary 'kelvin' needs a mesh built with kelvin=True")
        self.md, self.coil, self.sense, self.order, self.boundary = md, coil, sense, order, boundary
        self.materials = materials
        self.mesh = MeshTri(md.p, md.t, _subdomains={k: np.asarray(v) for k, v in md.subdomains.items()},
                            _boundaries=_facets_of(md, md.boundary_nodes), sort_t=False)
        elem = ElementTriP1() if order == 1 else ElementTriP2()
        self.basis = Basis(self.mesh, elem, intorder=2 * order)
        # material of each element: index into self.curves, -1 for air/copper
        self.curves: list[BHCurve] = []
        mat = -np.ones(self.mesh.nelements, dtype=int)
        for region, curve in materials.items():
            if region not in self.mesh.subdomains:
                continue
            if curve not in self.curves:
                self.curves.append(curve)
            mat[self.mesh.subdomains[region]] = self.curves.index(curve)
        self.mat = mat
        #: what post-processing derives from this mesh alone (band elements, armature support), kept by
        #: :mod:`fem.post` across the operating points of a sweep
        self.post_cache: dict = {}
        self._reduction()
        self.f_coil = self._coil_load(coil)
        self.f_sense = self._coil_load(sense) if sense else None
        self.kernel = P1Kernel(self.mesh, self.red, self.nred) if order == 1 else None

    def moved(self, p_new: np.ndarray) -> "StaticModel":
        """Return the same model on displaced node coordinates (same topology, DOFs and loads).

        Used for virtual work: only elements whose nodes moved change.
        """
        import copy

        new = copy.copy(self)
        new.post_cache = {}  # the caches were of the old node positions
        new.mesh = MeshTri(p_new, self.mesh.t, _subdomains=self.mesh.subdomains,
                           _boundaries=self.mesh.boundaries, sort_t=False)
        if self.kernel is not None:
            new.kernel = self.kernel.moved(p_new)
        else:
            new.basis = Basis(new.mesh, self.basis.elem, intorder=2 * self.order)
        return new

    # -- DOF reduction -------------------------------------------------
    def _reduction(self):
        b = self.basis
        n = b.N
        red = np.arange(n)
        fixed = np.zeros(n, bool)
        outer = b.get_dofs(R.OUTER).all()
        if self.boundary == "dirichlet":
            fixed[outer] = True
        else:
            image = b.get_dofs(R.KELVIN_OUTER).all()
            loc = b.doflocs
            tree = cKDTree(loc[:, outer].T)
            shifted = loc[:, image].T - np.array([self.md.kelvin_offset_m, 0.0])
            dist, idx = tree.query(shifted)
            scale = np.ptp(loc[0])
            if np.max(dist) > 1e-6 * scale:  # gmsh periodic copies agree to ~1e-9 relative
                raise RuntimeError("Kelvin image boundary nodes do not match the air-disc boundary "
                                   f"({np.max(dist):.3e} m)")
            red[image] = outer[idx]
            inf_dof = self.md.infinity_node  # P1 node index == dof index for vertices
            fixed[inf_dof] = True
        free_masters = np.unique(red[~fixed])
        free_masters = free_masters[~fixed[free_masters]]
        newidx = -np.ones(n, dtype=np.int64)
        newidx[free_masters] = np.arange(len(free_masters))
        self.red = np.where(fixed, -1, newidx[red])
        self.nred = len(free_masters)
        cols = self.red >= 0
        self.P = sp.csr_matrix((np.ones(cols.sum()), (np.nonzero(cols)[0], self.red[cols])),
                               shape=(n, self.nred))

    def expand(self, a_red: np.ndarray) -> np.ndarray:
        """Full DOF vector from reduced unknowns (fixed DOFs are zero)."""
        out = np.zeros(self.basis.N)
        m = self.red >= 0
        out[m] = a_red[self.red[m]]
        return out

    def restrict(self, r_full: np.ndarray) -> np.ndarray:
        """P^T r: sum full residual entries onto the reduced unknowns."""
        m = self.red >= 0
        return np.bincount(self.red[m], weights=r_full[m], minlength=self.nred)

    def _coil_load(self, coil: StrandedCoil) -> np.ndarray:
        """Load vector per unit ampere-turn: int j v with j = +-1/A_side."""
        j = np.zeros(self.mesh.nelements)
        for sign, regs in ((1.0, coil.positive), (-1.0, coil.negative)):
            els = np.concatenate([self.mesh.subdomains[r] for r in regs])
            area = element_areas(self.mesh)[els].sum()
            j[els] = sign / area
        jq = np.repeat(j[:, None], self.basis.nqp if hasattr(self.basis, "nqp") else self.basis.X.shape[1], axis=1)
        return forms.coil_current_load.assemble(self.basis, j=jq)

    # -- material evaluation -------------------------------------------
    def nu_d_elements(self, b2: np.ndarray, with_d: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
        """Nu and d per element (P1) or per element and quadrature point (b2 of shape (m, q)).

        ``with_d=False``: d is None (a residual needs only nu).
        """
        nu = np.full(b2.shape, NU0)
        d = np.zeros(b2.shape) if with_d else None
        for k, c in enumerate(self.curves):
            sel = self.mat == k
            nu_k, d_k = c.nu_d(b2[sel], with_d)
            nu[sel] = nu_k
            if with_d:
                d[sel] = d_k
        return nu, d

    # -- assembly -------------------------------------------------------
    def residual_full(self, a: np.ndarray) -> np.ndarray:
        """Assemble the internal force vector int nu grad A . grad v (full DOFs)."""
        if self.kernel is not None:
            g, b2 = self.kernel.grad_b2(a)
            nu, _ = self.nu_d_elements(b2, with_d=False)
            return self.kernel.residual(g, nu)
        A = self.basis.interpolate(a)
        b2 = (A.grad ** 2).sum(axis=0)
        nu, _ = self.nu_d_elements(b2, with_d=False)
        return forms.reluctivity_residual.assemble(self.basis, A=A, nu=nu)

    def tangent_reduced(self, a: np.ndarray) -> sp.csr_matrix:
        """Reduced Newton tangent P^T K P."""
        if self.kernel is not None:
            g, b2 = self.kernel.grad_b2(a)
            nu, d = self.nu_d_elements(b2)
            return self.kernel.tangent(g, nu, d)
        A = self.basis.interpolate(a)
        b2 = (A.grad ** 2).sum(axis=0)
        nu, d = self.nu_d_elements(b2)
        K = forms.reluctivity_tangent.assemble(self.basis, A=A, nu=nu, d=d)
        return (self.P.T @ K @ self.P).tocsc()

    # -- solve ------------------------------------------------------------
    def solve_load(self, f_full: np.ndarray, a0: np.ndarray | None = None, tol: float = 1e-8,
                   maxiter: int = 40) -> StaticSolution:
        """Newton solve for an arbitrary full load vector (manufactured solutions)."""
        x0 = np.zeros(self.nred) if a0 is None else self._reduce_vector(a0)
        x, it, res, conv = self._newton(x0, f_full, tol, maxiter)
        return StaticSolution(self.expand(x), 0.0, it, res, conv, x)

    def solve(self, mmf_At: float, a0: np.ndarray | None = None, tol: float = 1e-8,
              maxiter: int = 40, max_substeps: int = 6) -> StaticSolution:
        """Solve for ampere-turns ``mmf_At`` [A] starting from full vector ``a0``.

        If Newton fails from ``a0`` the load is split into sub-steps (continuation
        from ``a0``'s load) up to ``max_substeps`` halvings.
        """
        f_full = mmf_At * self.f_coil
        x0 = np.zeros(self.nred) if a0 is None else self._reduce_vector(a0)
        self.last_lu = None  # no factorisation carries over between operating points
        total = 0
        sol = self._newton(x0, f_full, tol, maxiter)
        total += sol[1]
        if sol[3]:
            return StaticSolution(self.expand(sol[0]), mmf_At, total, sol[2], True, sol[0])
        # continuation in load from the starting point's own load
        m0 = self._load_of(x0)
        for level in range(1, max_substeps + 1):
            steps = 2 ** level
            x = x0.copy()
            ok = True
            for k in range(1, steps + 1):
                m = m0 + (mmf_At - m0) * k / steps
                x, it, res, conv = self._newton(x, m * self.f_coil, tol, maxiter)
                total += it
                if not conv:
                    ok = False
                    break
            if ok:
                return StaticSolution(self.expand(x), mmf_At, total, res, True, x)
        x, it, res, conv = sol
        return StaticSolution(self.expand(x), mmf_At, total, res, False, x)

    def _reduce_vector(self, a_full):
        x = np.zeros(self.nred)
        m = self.red >= 0
        x[self.red[m]] = a_full[m]
        return x

    def _load_of(self, x):
        """Ampere-turns whose load best matches the internal force of x (for continuation)."""
        r = self.restrict(self.residual_full(self.expand(x)))
        f = self.restrict(self.f_coil)
        return float(r @ f / (f @ f)) if np.any(x) else 0.0

    def _newton(self, x, f_full, tol, maxiter):
        """Solve by Newton with backtracking.

        The factorised tangent is reused (chord step) while it still contracts the residual by at least
        ``chord_rate``.
        """
        f = self.restrict(f_full)
        fn = np.linalg.norm(f)
        if fn == 0.0:
            return np.zeros_like(x), 0, 0.0, True
        r = self.restrict(self.residual_full(self.expand(x))) - f
        res = np.linalg.norm(r) / fn
        it, lu, fresh = 0, None, False
        self.factorizations = getattr(self, "factorizations", 0)
        while res > tol and it < maxiter:
            if lu is None:
                lu, fresh = factorize(self.tangent_reduced(self.expand(x))), True
                self.factorizations += 1
            self.last_lu = lu
            dx = lu.solve(-r)
            s, best = 1.0, None
            for _ in range(12):
                xt = x + s * dx
                rt = self.restrict(self.residual_full(self.expand(xt))) - f
                rest = np.linalg.norm(rt) / fn
                if best is None or rest < best[2]:
                    best = (xt, rt, rest)
                if rest <= (1 - 1e-4 * s) * res or not fresh:
                    break
                s *= 0.5
            it += 1
            if best[2] > self.chord_rate * res and not fresh:
                lu = None  # chord step too slow: refactorise and retry from x
                continue
            x, r, new = best
            if new >= res and new > tol:  # stagnation with a fresh tangent
                res = new
                break
            if new > self.chord_rate * res:
                lu = None
            fresh = False
            res = new
        return x, it, res, bool(res <= tol)


def element_areas(mesh: MeshTri) -> np.ndarray:
    """Return the area [m^2] of every triangle of ``mesh``."""
    p, t = mesh.p, mesh.t
    x, y = p[0, t], p[1, t]
    return 0.5 * np.abs((x[1] - x[0]) * (y[2] - y[0]) - (x[2] - x[0]) * (y[1] - y[0]))


def _facets_of(md: MeshData, bnd_nodes: dict) -> dict:
    """Facet indices of each named boundary from its node set."""
    m = MeshTri(md.p, md.t, sort_t=False)
    out = {}
    for name, nodes in bnd_nodes.items():
        mask = np.zeros(md.p.shape[1], bool)
        mask[nodes] = True
        f = m.facets
        cand = np.nonzero(mask[f[0]] & mask[f[1]])[0]
        cand = cand[np.isin(cand, m.boundary_facets())]
        out[name] = cand
    return out


def build_model(md: MeshData, geom: MagnetGeometry, materials: dict[str, BHCurve], order: int = 1,
                boundary: str = "kelvin") -> StaticModel:
    """Model of one magnet mesh with its coil and flux-sensing coil from ``geom``."""
    coil = StrandedCoil(turns=geom.turns, depth_m=geom.depth_m)
    sense = StrandedCoil(turns=geom.sense_turns, depth_m=geom.depth_m, positive=(R.SENSE_POS,), negative=(R.SENSE_NEG,))
    return StaticModel(md, materials, coil, sense, order=order, boundary=boundary)
