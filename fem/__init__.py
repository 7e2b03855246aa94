"""Finite-element magnetostatics of the actuator cross-sections (scikit-fem)."""

from .constants import MU0, NU0
from .driver import SolverSettings, magnet_model, materials_for, solve_gap_sweep, solve_point
from .materials import BHCurve, LinearMaterial, MaterialError, load_bh_curve
from .post import (
    PointResult,
    coenergy,
    evaluate_point,
    flux_linkage,
    maxwell_torque,
    maxwell_torque_forms,
    virtual_work_torque,
)
from .static import Coil, StaticModel, StaticSolution, build_model

__all__ = [
    "MU0", "NU0", "SolverSettings", "magnet_model", "materials_for", "solve_gap_sweep", "solve_point",
    "BHCurve", "LinearMaterial", "MaterialError", "load_bh_curve", "PointResult", "coenergy",
    "evaluate_point", "flux_linkage", "maxwell_torque", "maxwell_torque_forms", "virtual_work_torque",
    "Coil", "StaticModel", "StaticSolution", "build_model",
]
