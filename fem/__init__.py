"""Third floor: finite-element magnetostatics of the actuator cross-sections (scikit-fem).

The nonlinear static solver, the sweep over the air-gap x MMF grid with its cache and tables, and the
transient eddy-current solver.
"""

from .cache import materials_digest, solve_key
from .driver import SolverSettings, magnet_model, materials_for, secant_predictor, solve_gap_sweep, solve_point
from .grids import GRIDS, Grid, GridError, make_grid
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
from .static import StaticModel, StaticSolution, StrandedCoil, build_model
from .tables import VARIABLES, build_dataset, software_versions
from .transient import TransientResult, run_transient, static_curve

__all__ = [
    "materials_digest", "solve_key", "SolverSettings", "magnet_model", "materials_for", "secant_predictor",
    "solve_gap_sweep", "solve_point", "GRIDS", "Grid", "GridError", "make_grid", "BHCurve", "LinearMaterial",
    "MaterialError", "load_bh_curve", "PointResult", "coenergy", "evaluate_point", "flux_linkage", "maxwell_torque",
    "maxwell_torque_forms", "virtual_work_torque", "StaticModel", "StaticSolution", "StrandedCoil", "build_model",
    "VARIABLES", "build_dataset", "software_versions", "TransientResult", "run_transient",
    "static_curve",
]
