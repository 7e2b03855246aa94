"""An exported problem (``static --export``): problem.json + mesh.msh, VTU, field plot.

Everything is written into a temporary directory first and moved into
place only when complete, so an interrupted export leaves nothing
half-written.
"""

from __future__ import annotations

import os
import shutil
import tempfile

import numpy as np

from geometry import regions as R
from geometry.params import MagnetGeometry
from lpm import strict_json
from lpm.atomic import save_figure

from .figures import field
from .post import element_B
from .static import StaticModel, StaticSolution

__all__ = ["problem_dict", "export_problem"]

INTERPOLATION = ("monotone cubic (PCHIP) interpolation of H(B) through the listed points; "
                 "beyond the last point dH/dB = 1/mu0")


def problem_dict(model: StaticModel, sol: StaticSolution, geom: MagnetGeometry, result: dict) -> dict:
    """Self-contained description of the solved problem: what an independent solver needs (docs/theory.md §4)."""
    region_kind = {}
    for name in model.mesh.subdomains:
        if name in model.materials:
            region_kind[name] = model.materials[name].name
        elif name in R.COPPER_REGIONS:
            region_kind[name] = "copper"
        else:
            region_kind[name] = "air"
    mats = {}
    for curve in model.materials.values():
        H, B = curve.working_table
        mats[curve.name] = {"H_A_per_m": H.tolist(), "B_T": B.tolist(), "interpolation": INTERPOLATION}
    d = {
        "regions": region_kind,
        "materials": mats,
        "coil": {"turns": geom.turns, "current_A": sol.mmf_At / geom.turns,
                 "positive": list(model.coil.positive), "negative": list(model.coil.negative)},
        "sense_coil": {"turns": geom.sense_turns, "positive": [R.SENSE_POS], "negative": [R.SENSE_NEG]},
        "depth_m": geom.depth_m,
        "pivot_m": list(model.md.pivot_m),
        "lever_valve_m": geom.lever_valve_m,
        "lever_magnet_m": geom.lever_magnet_m,
        "armature_regions": [R.ARMATURE],
        "outer_boundary": R.OUTER,
        "boundary": model.boundary,
        "element_order": model.order,
        "end_winding_inductance_H": geom.end_winding_inductance_H,
        "gap_m": model.md.gap_m,
        "theta_rad": model.md.theta_rad,
        "units": "SI; A_z in Wb/m, current density J_z = +-N i / A_side in A/m^2 (stranded coil)",
        "result": result,
    }
    if model.boundary == "kelvin":
        d["kelvin"] = {
            "image_region": R.AIR_EXTERIOR, "image_boundary": R.KELVIN_OUTER,
            "translation_m": [model.md.kelvin_offset_m, 0.0], "infinity_point": R.INFINITY,
            "note": ("2-D Kelvin transformation: the exterior of the air disc is mapped by inversion onto the "
                     "image disc (plain air, nu0); A on KELVIN_OUTER equals A on OUTER at the node translated by "
                     "-translation_m; A = 0 at the INFINITY point"),
        }
    else:
        d["dirichlet"] = {"boundary": R.OUTER, "value": 0.0}
    return d


def export_problem(directory: str, model: StaticModel, sol: StaticSolution, geom: MagnetGeometry, result: dict,
                   plot: bool = True) -> list[str]:
    """Write mesh.msh, problem.json, solution.vtu (and field.png) into ``directory``."""
    import meshio

    os.makedirs(directory, exist_ok=True)
    tmp = tempfile.mkdtemp(prefix=".export-", dir=directory)
    try:
        with open(os.path.join(tmp, "mesh.msh"), "wb") as fh:
            fh.write(model.md.msh)
        with open(os.path.join(tmp, "problem.json"), "w") as fh:
            fh.write(strict_json.dumps(problem_dict(model, sol, geom, result), indent=1))
        B = element_B(model, sol.a)
        if B.ndim == 3:
            B = B.mean(axis=2)
        p = np.vstack([model.mesh.p, np.zeros(model.mesh.p.shape[1])]).T
        region_id = np.zeros(model.mesh.nelements, dtype=int)
        for k, name in enumerate(sorted(model.mesh.subdomains)):
            region_id[model.mesh.subdomains[name]] = k
        meshio.Mesh(p, [("triangle", model.mesh.t.T)],
                    point_data={"A_z_Wb_per_m": sol.a[: model.mesh.p.shape[1]]},
                    cell_data={"B_T": [np.vstack([B, np.zeros(B.shape[1])]).T],
                               "B_abs_T": [np.hypot(B[0], B[1])], "region": [region_id]}
                    ).write(os.path.join(tmp, "solution.vtu"))
        names = ["mesh.msh", "problem.json", "solution.vtu"]
        if plot:
            save_figure(field(model, sol), os.path.join(tmp, "field.png"))
            names.append("field.png")
        for n in names:
            os.replace(os.path.join(tmp, n), os.path.join(directory, n))
        return [os.path.join(directory, n) for n in names]
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
