"""Solve operating points of a magnet: mesh + model + Newton + post-processing."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from geometry import MagnetGeometry, MeshSettings, build_mesh
from geometry import regions as R

from .materials import BHCurve, load_bh_curve
from .post import PointResult, evaluate_point
from .static import StaticModel, build_model

__all__ = ["SolverSettings", "materials_for", "magnet_model", "solve_point", "continuation", "solve_currents",
           "solve_gap_sweep", "secant_predictor"]


@dataclass(frozen=True)
class SolverSettings:
    """Numerical settings of the static solves.

    Parameters
    ----------
    boundary : str
        ``"kelvin"`` (open boundary) or ``"dirichlet"`` (A = 0 on the air disc).
    element_order : int
        1 (P1, fast kernel) or 2 (P2, skfem forms).
    tol : float
        Newton tolerance on ||R||/||F||.
    virtual_work : bool
        Also compute the virtual-work torque (two extra solves per point).
    """

    boundary: str = "kelvin"
    element_order: int = 1
    tol: float = 1e-8
    virtual_work: bool = True


def materials_for(geom: MagnetGeometry, materials_dir: str | None = None) -> dict[str, BHCurve]:
    """Region name -> B-H curve for the three iron regions of ``geom``."""
    cache: dict[str, BHCurve] = {}

    def get(name: str):
        if name not in cache:
            cache[name] = load_bh_curve(name, materials_dir)
        return cache[name]

    return {R.CORE_LEGS: get(geom.legs_material), R.CORE_ROOT: get(geom.root_material),
            R.ARMATURE: get(geom.armature_material)}


def magnet_model(geom: MagnetGeometry, gap_m: float, mesh: MeshSettings, settings: SolverSettings,
                 materials: dict[str, BHCurve]) -> StaticModel:
    """Mesh and assemble one magnet at one valve gap."""
    md = build_mesh(geom, gap_m, mesh, kelvin=settings.boundary == "kelvin")
    return build_model(md, geom, materials, order=settings.element_order, boundary=settings.boundary)


def solve_point(geom: MagnetGeometry, gap_m: float, mmf_At: float, mesh: MeshSettings, settings: SolverSettings,
                materials: dict, model: StaticModel | None = None, a0: np.ndarray | None = None):
    """Solve and post-process one point; returns (PointResult, StaticSolution, model)."""
    model = model or magnet_model(geom, gap_m, mesh, settings, materials)
    sol = model.solve(mmf_At, a0, tol=settings.tol)
    res = evaluate_point(model, sol, geom, virtual_work=settings.virtual_work)
    return res, sol, model


def secant_predictor(hist: list, m: float):
    """Predict the start for MMF ``m`` from the last two converged (mmf, a) pairs.

    Linear extrapolation (one pair: scaling; none: ``None``, i.e. a start from zero).
    """
    if len(hist) >= 2:
        (m1, a1), (m2, a2) = hist[-2], hist[-1]
        return a2 + (a2 - a1) * (m - m2) / (m2 - m1)
    if len(hist) == 1:
        m2, a2 = hist[-1]
        return a2 * (m / m2)
    return None


def continuation(model: StaticModel, mmfs_At: Sequence[float], tol: float, todo: Iterable[float] | None = None,
                 seeds: dict | None = None):
    """Solve the MMFs of one mesh in ascending order by continuation; yield ``(mmf, solution or exception)``.

    The start of each solve is extrapolated from the two previous converged solutions
    (:func:`secant_predictor`), which typically halves the Newton iterations; if that start fails, the last
    converged solution is tried.  A failed point (``converged = False``, or an exception, which is yielded)
    does not seed its neighbours.  ``todo``: the MMFs to solve (default all); the others are skipped, and
    their ``seeds`` (MMF -> solution vector, e.g. from a cache) serve as predictors exactly as they did when
    they were computed.
    """
    hist: list = []
    for m in sorted(mmfs_At):
        if todo is not None and m not in todo:
            if seeds and m in seeds:
                hist.append((m, seeds[m]))
            continue
        try:
            a0 = secant_predictor(hist, m)
            sol = model.solve(m, a0, tol=tol)
            if not sol.converged and a0 is not None:
                sol = model.solve(m, hist[-1][1], tol=tol)
        except Exception as exc:  # noqa: BLE001 -- reported per point by the caller
            yield m, exc
            continue
        if sol.converged:
            hist.append((m, sol.a))
        yield m, sol


def solve_currents(model: StaticModel, geom: MagnetGeometry, currents_A: Sequence[float], tol: float = 1e-8):
    """Return ``[(current, solution)]`` of ``model`` at the coil currents by :func:`continuation` (ascending).

    RuntimeError naming the current where a solve fails.
    """
    out = []
    for m, sol in continuation(model, [float(c) * geom.turns for c in currents_A], tol):
        if isinstance(sol, Exception) or not sol.converged:
            raise RuntimeError(f"static solve at {m / geom.turns:g} A did not converge")
        out.append((m / geom.turns, sol))
    return out


def solve_gap_sweep(geom: MagnetGeometry, gap_m: float, mmfs_At: Sequence[float], mesh: MeshSettings,
                    settings: SolverSettings, materials: dict, on_point: Callable | None = None):
    """All MMFs at one gap on one mesh by :func:`continuation`; returns ({mmf: PointResult}, model)."""
    model = magnet_model(geom, gap_m, mesh, settings, materials)
    out: dict[float, PointResult] = {}
    for m, sol in continuation(model, [float(m) for m in mmfs_At], settings.tol):
        if isinstance(sol, Exception):
            raise sol
        out[m] = evaluate_point(model, sol, geom, virtual_work=settings.virtual_work)
        if on_point is not None:
            on_point(out[m])
    return out, model
