"""Sparse direct factorisation of the (symmetric positive definite) Newton tangents.

Two back-ends give the same solutions to rounding:

``superlu``
    scipy's SuperLU with a symmetric ordering (always available).  Every call orders, analyses and
    factorises afresh: scipy exposes no reuse of the symbolic analysis.
``pardiso``
    Intel MKL PARDISO through the shared library that the ``pypardiso`` wheel installs (``mkl``), for real SPD
    matrices (``mtype = 2``, upper triangle).  The ordering and symbolic analysis are done once per
    sparsity pattern and kept (a small cache of handles), so the factorisations of every Newton step,
    every MMF point of a gap and both virtual-work meshes cost only the numerical phase.  pypardiso's own
    ``solve`` re-checks and re-copies the matrix on every call and has no SPD path, so this module calls
    the library's ``pardiso`` routine directly (ctypes, zero-based indices, one thread: the sweeps
    already use one process per core).

``auto`` (the default) takes ``pardiso`` where it loads and ``superlu`` otherwise; the environment
variable ``CLAPPER_LINEAR_SOLVER`` (``auto``/``pardiso``/``superlu``) chooses, and worker processes
inherit it.  A matrix PARDISO rejects (e.g. not positive definite) is factorised by SuperLU instead.
``tests/test_linsolve.py`` checks that both back-ends give the same tables within 1e-10.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import glob
import os
import site
import sys
from collections import OrderedDict

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

__all__ = ["factorize", "backend", "BACKENDS", "ENV_VAR"]

ENV_VAR = "CLAPPER_LINEAR_SOLVER"
BACKENDS = ("auto", "pardiso", "superlu")
_MAX_HANDLES = 4  # sparsity patterns whose analysis is kept (a gap's mesh and its two virtual-work copies)
_lib = None
_handles: OrderedDict = OrderedDict()


def _library_candidates():
    """Where the ``mkl`` wheel (pypardiso's dependency) puts MKL's runtime library, then the system's."""
    for root in (sys.prefix, site.USER_BASE or ""):
        for lib in ("lib", "Library/bin"):
            yield from sorted(glob.glob(os.path.join(root, lib, "*mkl_rt*")), key=len)
    name = ctypes.util.find_library("mkl_rt")
    if name:
        yield name


def _load_library():
    """MKL's runtime library, single-threaded, or None where there is none.

    Looked up directly rather than through ``pypardiso.PyPardisoSolver()``, whose fallback search walks the
    whole environment recursively (about 0.2 s of every command's start-up here).
    """
    global _lib
    if _lib is None:
        _lib = False
        # conditional numerical reproducibility (read by MKL when it loads): otherwise its kernels
        # round differently in the last bit depending on what the process factorised before (seen: 3e-16 in
        # the tables), and resumed or re-run sweeps would not be bit-identical
        os.environ.setdefault("MKL_CBWR", "AUTO")
        for path in _library_candidates():
            try:
                lib = ctypes.CDLL(path)
                lib.pardiso.restype = None
                lib.MKL_Set_Num_Threads(1)
            except (OSError, AttributeError):
                continue
            _lib = lib
            break
    return _lib or None


def backend() -> str:
    """Return the back-end :func:`factorize` uses now: ``"pardiso"`` or ``"superlu"``.

    Raises ValueError for an unknown ``CLAPPER_LINEAR_SOLVER`` and RuntimeError when ``pardiso`` is asked
    for but cannot be loaded.
    """
    want = os.environ.get(ENV_VAR, "auto").strip().lower() or "auto"
    if want not in BACKENDS:
        raise ValueError(f"{ENV_VAR}={want!r}: choose one of {', '.join(BACKENDS)}")
    if want == "superlu":
        return "superlu"
    if _load_library() is None:
        if want == "pardiso":
            raise RuntimeError(f"{ENV_VAR}=pardiso: MKL PARDISO is not available (pip install pypardiso)")
        return "superlu"
    return "pardiso"


def factorize(K: sp.spmatrix):
    """Factorise the symmetric positive definite matrix ``K``; returns an object with ``solve(b)``."""
    K = sp.csc_matrix(K)
    if backend() == "pardiso":
        try:
            return _PardisoLU(K)
        except _PardisoError:
            pass  # not SPD or otherwise refused: the general path
    return _superlu(K)


def _superlu(K):
    """SuperLU's factor of ``K``; an allocation it could not make is a ``MemoryError`` whichever way it says so.

    SuperLU reports a refused allocation either as ``MemoryError`` or, from its own allocator, as
    ``RuntimeError("SUPERLU_MALLOC fails for buf in intCalloc() ...")`` (scipy/scipy#14984, seen here under an
    address-space limit); the command's out-of-memory line needs the first.
    """
    try:
        return splu(K, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options=dict(SymmetricMode=True))
    except RuntimeError as exc:
        if "SUPERLU_MALLOC" in str(exc):
            raise MemoryError(str(exc)) from exc
        raise


class _PardisoError(RuntimeError):
    pass


class _Handle:
    """One PARDISO instance: the symbolic analysis of one sparsity pattern and its latest numerical factor."""

    def __init__(self, lib, K: sp.csc_matrix):
        n = K.shape[0]
        # K's CSC arrays read as CSR are K^T = K; keep its upper triangle (row <= column): there the
        # CSC row index of an entry is >= its column index
        col = np.repeat(np.arange(n), np.diff(K.indptr))
        self.mask = K.indices >= col
        counts = np.bincount(col[self.mask], minlength=n)
        self.ia = np.r_[0, np.cumsum(counts)].astype(np.int32)
        self.ja = K.indices[self.mask].astype(np.int32)
        self.n, self.lib = n, lib
        self.pt = np.zeros(64, dtype=np.int64)
        self.iparm = np.zeros(64, dtype=np.int32)
        ip = self.iparm
        ip[0] = 1    # explicit parameters
        ip[1] = 2    # nested-dissection ordering (METIS)
        ip[7] = 0    # no iterative refinement: the Newton loop is the refinement
        ip[9] = 13   # pivot perturbation 1e-13 (not used for SPD)
        ip[23] = 1   # two-level factorisation: here 1.4 ms instead of 1.9, and solves 0.19 ms instead of 1.0
        ip[34] = 1   # zero-based indices
        self.indptr, self.indices = K.indptr.copy(), K.indices.copy()
        self.generation = 0
        self._call(11, np.ascontiguousarray(K.data[self.mask]))  # ordering and symbolic analysis

    def _call(self, phase, a, b=None):
        err = ctypes.c_int32(0)
        i32, f64 = ctypes.POINTER(ctypes.c_int32), ctypes.POINTER(ctypes.c_double)
        b = np.zeros(self.n) if b is None else np.ascontiguousarray(b, dtype=float)
        x = np.zeros_like(b)
        self.lib.pardiso(self.pt.ctypes.data_as(ctypes.POINTER(ctypes.c_int64)), ctypes.byref(ctypes.c_int32(1)),
                         ctypes.byref(ctypes.c_int32(1)), ctypes.byref(ctypes.c_int32(2)),
                         ctypes.byref(ctypes.c_int32(phase)), ctypes.byref(ctypes.c_int32(self.n)),
                         a.ctypes.data_as(f64), self.ia.ctypes.data_as(i32), self.ja.ctypes.data_as(i32),
                         None, ctypes.byref(ctypes.c_int32(1)), self.iparm.ctypes.data_as(i32),
                         ctypes.byref(ctypes.c_int32(0)), b.ctypes.data_as(f64), x.ctypes.data_as(f64),
                         ctypes.byref(err))
        if err.value != 0:
            raise _PardisoError(f"PARDISO phase {phase}: error {err.value}")
        return x

    def factor(self, data: np.ndarray) -> int:
        """Numerical factorisation of the values ``data`` (upper triangle); returns its generation.

        The generation moves on first: a refused factorisation leaves no earlier factor believing it is current.
        """
        self.generation += 1
        self._call(22, data)
        return self.generation

    def __del__(self):
        if getattr(self, "generation", None) is not None and self.lib is not None:
            try:
                self._call(-1, np.zeros(1))
            except Exception:  # noqa: BLE001 - releasing memory at exit must not raise
                pass


def _handle_for(K: sp.csc_matrix) -> _Handle:
    """Return the cached analysis of K's pattern, or a new one (the least recently used is dropped)."""
    K.sort_indices()
    key = (K.shape[0], K.nnz, hash(K.indptr.tobytes()), hash(K.indices.tobytes()))
    h = _handles.get(key)
    if h is not None and np.array_equal(h.indptr, K.indptr) and np.array_equal(h.indices, K.indices):
        _handles.move_to_end(key)
        return h
    h = _Handle(_load_library(), K)
    _handles[key] = h
    while len(_handles) > _MAX_HANDLES:
        _handles.popitem(last=False)  # freed when no factor refers to it any more
    return h


class _PardisoLU:
    """A numerical factor on a shared analysis; refactorises itself if the handle moved on to another matrix."""

    def __init__(self, K: sp.csc_matrix):
        self.h = _handle_for(K)
        self.data = np.ascontiguousarray(K.data[self.h.mask])
        self.gen = self.h.factor(self.data)

    def solve(self, b: np.ndarray) -> np.ndarray:
        """Solve ``K x = b`` for a vector ``b``."""
        if self.h.generation != self.gen:
            self.gen = self.h.factor(self.data)
        return self.h._call(33, self.data, b)
