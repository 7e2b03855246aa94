"""Vectorised P1 assembly of the nonlinear A_z residual and tangent.

scikit-fem's form assembly is general (any element, quadrature) but spends
most of its time in Python-level bookkeeping; in a P1 sweep every Newton
iteration re-assembles the tangent, so this kernel precomputes the constant
element gradients and the CSR pattern once and then assembles by one
``np.bincount``.  It computes exactly the forms of :mod:`fem.forms`
(``tests/test_static.py`` compares the matrices).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from skfem import MeshTri

import numpy as np
import scipy.sparse as sp

__all__ = ["P1Kernel"]


def _triangle_geometry(p, t):
    """(areas, barycentric gradients (m, 3, 2), x, y) of the triangles ``t`` (3, m) on the nodes ``p``."""
    x, y = p[0, t], p[1, t]  # (3, m)
    det = (x[1] - x[0]) * (y[2] - y[0]) - (x[2] - x[0]) * (y[1] - y[0])
    if np.any(det == 0):
        raise ValueError("degenerate triangle in mesh")
    gx = np.stack([y[1] - y[2], y[2] - y[0], y[0] - y[1]], axis=1) / det[:, None]
    gy = np.stack([x[2] - x[1], x[0] - x[2], x[1] - x[0]], axis=1) / det[:, None]
    return 0.5 * np.abs(det), np.stack([gx, gy], axis=2), x, y


def _grad(Gt, at):
    """Element gradients (m, 2) from Gt (3, 2, m) and the vertex values at (3, m).

    The sum over the three vertices left to right, on contiguous rows: 5x faster than the
    ``np.einsum("mkd,mk->md", G, a[t.T])`` it replaced, and the same bits (every table compared equal).
    """
    return np.stack(_grad_xy(Gt, at), axis=1)


def _grad_xy(Gt, at):
    gx = Gt[0, 0] * at[0] + Gt[1, 0] * at[1] + Gt[2, 0] * at[2]
    gy = Gt[0, 1] * at[0] + Gt[1, 1] * at[1] + Gt[2, 1] * at[2]
    return gx, gy


class P1Kernel:
    """Element gradients, areas and the reduced CSR pattern of a P1 triangle mesh."""

    def __init__(self, mesh: MeshTri, red: np.ndarray, nred: int):
        p, t = mesh.p, mesh.t
        self.t = t
        self._geometry(p)
        self.n_full = p.shape[1]
        self.nred = nred
        rows = red[t].T  # (m, 3)
        row_dof = np.repeat(rows, 3, axis=1)
        col_dof = np.tile(rows, (1, 3))
        valid = (row_dof >= 0) & (col_dof >= 0)
        e, j = np.nonzero(valid)  # the entries kept, in element order, located in the (9, m) element rows
        self._valid_rows = j * t.shape[1] + e
        lin = row_dof[valid].astype(np.int64) * nred + col_dof[valid]
        uniq, inv = np.unique(lin, return_inverse=True)
        self.inv = inv
        self.nnz = len(uniq)
        r, c = np.divmod(uniq, nred)
        csr = sp.csr_matrix((np.arange(1, len(uniq) + 1, dtype=float), (r, c)), shape=(nred, nred))
        # order of csr.data relative to uniq
        self.order = (csr.data.astype(np.int64) - 1)
        self.indices, self.indptr = csr.indices.copy(), csr.indptr.copy()

    def _geometry(self, p):
        self.area, self.G, x, y = _triangle_geometry(p, self.t)
        self._GG = None  # G_i . G_j (9, m), the linear part of every tangent: computed on the first tangent
        self._Gt = np.ascontiguousarray(self.G.transpose(1, 2, 0))  # (3, 2, m): contiguous rows per (k, d)
        self.centroid = np.stack([x.mean(axis=0), y.mean(axis=0)], axis=1)

    def moved_area_grad(self, p_new: np.ndarray, elems: np.ndarray, a: np.ndarray):
        """(areas, field gradients (n, 2)) of the elements ``elems`` with the nodes at ``p_new``.

        The same arithmetic per element as :meth:`moved` then :meth:`grad` (the same bits): virtual work
        moves only the elements at the armature, and recomputing the rest of the mesh is waste.
        """
        t = self.t[:, elems]
        area, G, _, _ = _triangle_geometry(p_new, t)
        return area, _grad(np.ascontiguousarray(G.transpose(1, 2, 0)), a[t])

    def moved(self, p_new: np.ndarray) -> "P1Kernel":
        """Copy with new node coordinates and the same sparsity pattern."""
        import copy

        new = copy.copy(self)
        new._geometry(p_new)
        return new

    def grad(self, a: np.ndarray) -> np.ndarray:
        """Element gradient of the P1 field ``a`` (full DOFs), shape (m, 2)."""
        return _grad(self._Gt, a[self.t])

    def grad_of(self, a: np.ndarray, elems: np.ndarray) -> np.ndarray:
        """Return the rows ``elems`` of :meth:`grad` (the same bits), computed on those elements only."""
        return _grad(self._Gt[:, :, elems], a[self.t[:, elems]])

    def residual(self, g: np.ndarray, nu: np.ndarray) -> np.ndarray:
        """Full internal-force vector int nu grad A . grad v."""
        G, gx, gy = self._Gt, g[:, 0], g[:, 1]
        w = self.area * nu
        re = np.empty((self.t.shape[1], 3))
        for k in range(3):
            re[:, k] = w * (G[k, 0] * gx + G[k, 1] * gy)
        # weights in element order, as the einsum form accumulated them (the same bits)
        return np.bincount(self.t.T.ravel(), weights=re.ravel(), minlength=self.n_full)

    def grad_b2(self, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(:meth:`grad`, its squared magnitude |B|^2 per element): the same bits as ``(g * g).sum(axis=1)``."""
        gx, gy = _grad_xy(self._Gt, a[self.t])
        return np.stack((gx, gy), axis=1), gx * gx + gy * gy

    def element_rows(self, g: np.ndarray, nu: np.ndarray, d: np.ndarray | None) -> np.ndarray:
        """Element tangent matrices as 9 contiguous rows (9, m): row 3 i + j is entry (i, j) of every element.

        Entry (i, j) = area (nu G_i.G_j + (d (G_i.g)) (G_j.g)), in that order of operations.
        """
        G, gx, gy = self._Gt, g[:, 0], g[:, 1]
        if self._GG is None:
            GG = np.einsum("mid,mjd->mij", self.G, self.G)
            self._GG = np.ascontiguousarray(GG.reshape(-1, 9).T)
        Gg = [G[k, 0] * gx + G[k, 1] * gy for k in range(3)]
        dG = [d * Gg[k] for k in range(3)]
        out = np.empty((9, self.t.shape[1]))
        for i in range(3):
            for j in range(3):
                out[3 * i + j] = self.area * (nu * self._GG[3 * i + j] + dG[i] * Gg[j])
        return out

    def element_matrices(self, g: np.ndarray, nu: np.ndarray, d: np.ndarray | None):
        """Element tangent matrices, shape (m, 3, 3)."""
        return self.element_rows(g, nu, d).T.reshape(-1, 3, 3)

    def tangent(self, g: np.ndarray, nu: np.ndarray, d: np.ndarray | None) -> sp.csc_matrix:
        """Reduced tangent matrix P^T K P (CSR pattern fixed at construction)."""
        Ke = self.element_rows(g, nu, d).ravel()
        vals = np.bincount(self.inv, weights=Ke[self._valid_rows], minlength=self.nnz)
        data = vals[self.order]
        return sp.csr_matrix((data, self.indices, self.indptr), shape=(self.nred, self.nred))
