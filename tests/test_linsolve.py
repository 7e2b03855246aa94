"""The two sparse back-ends of the Newton tangents (fem.linsolve) give the same answers."""

import dataclasses

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg  # noqa: F401 - sp.linalg.norm

from fem import SolverSettings, linsolve, materials_for
from fem.driver import magnet_model, solve_gap_sweep
from geometry import MeshSettings, default_opener

pardiso = pytest.mark.skipif(linsolve._load_library() is None, reason="MKL PARDISO not installed here")
pytestmark = pytest.mark.extras  # the backends' equivalence needs the [mkl] extra
COARSE = MeshSettings(scale=1.6)


@pytest.fixture
def use(monkeypatch):
    def choose(name):
        monkeypatch.setenv(linsolve.ENV_VAR, name)
        return linsolve.backend()
    return choose


def actuator_tangent():
    geom = default_opener()
    model = magnet_model(geom, 0.3e-3, COARSE, SolverSettings(), materials_for(geom))
    sol = model.solve(1500.0)  # saturated: the tangent carries the B-H curve's slope
    return sp.csc_matrix(model.tangent_reduced(sol.a))


def backward_error(K, x, b):
    """Normwise backward error ||K x - b|| / (||K|| ||x|| + ||b||): a few eps for a stable direct solve."""
    return np.linalg.norm(K @ x - b) / (sp.linalg.norm(K) * np.linalg.norm(x) + np.linalg.norm(b))


def test_unknown_backend_is_refused(use):
    with pytest.raises(ValueError, match="CLAPPER_LINEAR_SOLVER"):
        use("umfpack")


@pardiso
def test_both_backends_solve_the_actuator_tangent_to_rounding(use):
    K = actuator_tangent()
    b = np.random.default_rng(1).standard_normal(K.shape[0])
    x = {}
    for name in ("superlu", "pardiso"):
        assert use(name) == name
        x[name] = linsolve.factorize(K).solve(b)
        assert backward_error(K, x[name], b) <= 1e-14
    assert np.linalg.norm(x["pardiso"] - x["superlu"]) <= 1e-11 * np.linalg.norm(x["superlu"])


@pardiso
def test_a_factor_stays_valid_after_the_shared_analysis_moved_on(use):
    """Two matrices of one pattern share an analysis; the first factor must still solve its own matrix."""
    use("pardiso")
    K = actuator_tangent()
    K2 = K.copy()
    K2.data = K2.data * (1.0 + 0.5 * np.random.default_rng(2).random(K2.nnz))
    K2 = 0.5 * (K2 + K2.T).tocsc() + sp.identity(K.shape[0], format="csc") * K.diagonal().max()
    b = np.ones(K.shape[0])
    lu1 = linsolve.factorize(K)
    lu2 = linsolve.factorize(K2)
    assert lu1.h is lu2.h  # the same symbolic analysis
    for M, lu in ((K, lu1), (K2, lu2), (K, lu1)):
        assert backward_error(M, lu.solve(b), b) <= 1e-14


@pardiso
def test_a_matrix_pardiso_refuses_is_solved_by_superlu(use):
    use("pardiso")
    K = actuator_tangent()
    b = np.ones(K.shape[0])
    lu = linsolve.factorize(K)
    x = linsolve.factorize(-K).solve(b)  # negative definite: no Cholesky factor exists
    assert backward_error(-K, x, b) <= 1e-14
    # the refused attempt used the same analysis: the earlier factor must notice and refactorise
    assert backward_error(K, lu.solve(b), b) <= 1e-14


@pardiso
def test_both_backends_give_the_same_tables(use):
    """A gap sweep (continuation, chord steps, virtual work) with each back-end: equal within 1e-10."""
    geom = default_opener()
    mats = materials_for(geom)
    mmfs = np.array([50.0, 400.0, 1500.0, 4000.0])
    out = {}
    for name in ("superlu", "pardiso"):
        use(name)
        out[name], _ = solve_gap_sweep(geom, 0.15e-3, mmfs, COARSE, SolverSettings(virtual_work=True), mats)
    assert out["superlu"].keys() == out["pardiso"].keys()
    fields = [f.name for f in dataclasses.fields(next(iter(out["superlu"].values())))
              if f.name not in ("residual", "newton_iterations", "gap_mm", "mmf_At")]
    checked = 0
    for key, a in out["superlu"].items():
        b = out["pardiso"][key]
        assert a.converged and b.converged
        for f in fields:
            va, vb = getattr(a, f), getattr(b, f)
            if isinstance(va, float) and va != 0.0:
                assert abs(vb - va) <= 1e-10 * abs(va), (key, f, va, vb)
                checked += 1
    assert checked >= 4 * 8
