"""FEA tables as xarray Datasets, assembled from the swept points (files: :mod:`fem.io`).

The Dataset of one magnet has the dimensions ``gap_mm`` (valve gap [mm]) and
``mmf_At`` (ampere-turns [A]) and the variables listed in :data:`VARIABLES`,
each with a ``units`` attribute.  Scale-only quantities (turns, levers,
end-winding inductance) are applied here, from the solved field values in
the cache.
"""

from __future__ import annotations

import dataclasses
import json
import platform
from datetime import datetime, timezone

import numpy as np

from geometry import MagnetGeometry, MeshSettings, as_dict, geometry_hash

from .cache import materials_digest
from .driver import SolverSettings
from .grids import Grid
from .post import scale_point
from .sweep import SweepStats

__all__ = ["VARIABLES", "build_dataset", "software_versions"]

#: variable -> (units, description)
VARIABLES = {
    "flux_linkage_Wb": ("Wb", "coil flux linkage N d (<A>+ - <A>-) + L_end i"),
    "sense_flux_linkage_Wb": ("Wb", "flux linkage of the flux-sensing coil"),
    "coenergy_J": ("J", "magnetic coenergy over the stack depth (+ end winding)"),
    "torque_Nm": ("N m", "torque about the pivot closing the gap, weighted Maxwell-stress band"),
    "torque_virtual_work_Nm": ("N m", "torque about the pivot closing the gap, virtual work -dW'/dtheta at constant i"),
    "force_valve_N": ("N", "valve-equivalent force T / l_v (docs/theory.md §3)"),
    "force_magnet_N": ("N", "force at the poles' resultant radius T / l_m"),
    "current_A": ("A", "coil current N i / N"),
    "newton_iterations": ("1", "Newton iterations of the solve"),
    "residual": ("1", "final ||R|| / ||F||"),
    "converged": ("1", "Newton reached the tolerance"),
}


def software_versions() -> dict:
    """Versions of Python and of the numerical libraries (provenance attributes)."""
    import gmsh
    import scipy
    import skfem
    import xarray

    return {"python": platform.python_version(), "numpy": np.__version__, "scipy": scipy.__version__,
            "scikit-fem": skfem.__version__, "gmsh": gmsh.__version__, "xarray": xarray.__version__}


def build_dataset(magnet: str, geom: MagnetGeometry, mesh: MeshSettings, settings: SolverSettings,
                  materials: dict, grid: Grid, points: dict, stats: SweepStats | None = None):
    """Assemble the table of ``grid`` from the swept ``points`` (missing points are NaN, converged False).

    ``points``: ``{(gap_mm, mmf_At): (raw, mesh_stats)}`` as :func:`fem.sweep.sweep` returns them.
    """
    import xarray as xr

    pts = points
    ng, nm = len(grid.gap_mm), len(grid.mmf_At)
    shape = (ng, nm)
    v = {k: np.full(shape, np.nan) for k in VARIABLES}
    v["newton_iterations"] = np.full(shape, -1, np.int32)
    v["converged"] = np.zeros(shape, bool)
    mesh_stats = {k: np.zeros(ng, np.int32) for k in ("nodes", "elements", "gap_layers")}
    N = geom.turns
    for ig, g in enumerate(grid.gap_mm):
        for im, m in enumerate(grid.mmf_At):
            if (g, m) not in pts:
                continue
            raw, st = pts[(g, m)]
            for k in mesh_stats:
                mesh_stats[k][ig] = st[k]
            v["newton_iterations"][ig, im] = raw["newton_iterations"]
            v["residual"][ig, im] = raw["residual"]
            v["converged"][ig, im] = raw["converged"]
            if not raw["converged"]:
                continue
            for k, val in scale_point(raw, geom, m).items():
                v[k][ig, im] = val
    for k in range(nm):
        v["current_A"][:, k] = grid.mmf_At[k] / N
    data = {k: (("gap_mm", "mmf_At"), arr, {"units": VARIABLES[k][0], "long_name": VARIABLES[k][1]})
            for k, arr in v.items()}
    for k, arr in mesh_stats.items():
        data[f"mesh_{k}"] = (("gap_mm",), arr, {"units": "1", "long_name": f"{k} of the mesh at this gap"})
    ds = xr.Dataset(
        data,
        coords={"gap_mm": ("gap_mm", np.array(grid.gap_mm), {"units": "mm", "long_name": "valve gap"}),
                "mmf_At": ("mmf_At", np.array(grid.mmf_At), {"units": "A", "long_name": "ampere-turns N i"})},
    )
    ds.attrs.update({
        "title": f"static FEA table of the {magnet}",
        "magnet": magnet,
        "grid": grid.name,
        "geometry_json": json.dumps(as_dict(geom), sort_keys=True),
        "mesh_settings_json": json.dumps(as_dict(mesh), sort_keys=True),
        "solver_json": json.dumps(dataclasses.asdict(settings), sort_keys=True),
        "materials_json": json.dumps({r: c.name for r, c in sorted(materials.items())}),
        "materials_digest_json": json.dumps(materials_digest(materials)),
        "geometry_hash": geometry_hash(geom, mesh, {"solver": dataclasses.asdict(settings),
                                                    "materials": materials_digest(materials)}),
        "boundary": settings.boundary,
        "element_order": settings.element_order,
        "newton_tolerance": settings.tol,
        "mesh_nodes_min": int(mesh_stats["nodes"].min()), "mesh_nodes_max": int(mesh_stats["nodes"].max()),
        "software_json": json.dumps(software_versions()),
        "units_convention": "SI; gap in mm and MMF in A-turns as the coordinate names say",
        "created_utc": datetime.now(timezone.utc).isoformat(timespec="seconds"),
    })
    if stats is not None:
        ds.attrs.update({"wall_time_s": round(stats.wall_time_s, 3), "points_computed": stats.computed,
                         "points_reused": stats.reused, "points_failed": len(stats.failed)})
    return ds
