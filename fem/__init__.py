"""Third floor: finite-element magnetostatics of the actuator cross-sections (scikit-fem).

The nonlinear static solver, the sweep over the air-gap x MMF grid with its cache and tables, and the
transient eddy-current solver.
"""

import lazy_loader

#: each submodule's names exported here; a submodule is imported on the first use of one of them
#: (PEP 562 through lazy_loader), so that importing one module of the package does not import them all
_EXPORTS = {
    "cache": ["materials_digest", "solve_key"],
    "driver": [
        "SolverSettings", "magnet_model", "materials_for", "secant_predictor", "solve_gap_sweep", "solve_point"
    ],
    "grids": ["GRIDS", "Grid", "GridError", "make_grid"],
    "materials": ["BHCurve", "LinearMaterial", "MaterialError", "load_bh_curve"],
    "post": [
        "PointResult", "coenergy", "evaluate_point", "flux_linkage", "maxwell_torque", "maxwell_torque_forms",
        "virtual_work_torque"
    ],
    "static": ["StaticModel", "StaticSolution", "StrandedCoil", "build_model"],
    "tables": ["VARIABLES", "build_dataset", "software_versions"],
    "transient": ["TransientResult", "run_transient", "static_curve"],
}
__getattr__, __dir__, _ = lazy_loader.attach(__name__, submodules=[], submod_attrs=_EXPORTS)

__all__ = [
    "materials_digest", "solve_key", "SolverSettings", "magnet_model", "materials_for", "secant_predictor",
    "solve_gap_sweep", "solve_point", "GRIDS", "Grid", "GridError", "make_grid", "BHCurve", "LinearMaterial",
    "MaterialError", "load_bh_curve", "PointResult", "coenergy", "evaluate_point", "flux_linkage", "maxwell_torque",
    "maxwell_torque_forms", "virtual_work_torque", "StaticModel", "StaticSolution", "StrandedCoil", "build_model",
    "VARIABLES", "build_dataset", "software_versions", "TransientResult", "run_transient",
    "static_curve",
]
