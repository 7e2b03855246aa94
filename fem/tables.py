"""FEA tables as xarray Datasets: assembly from the sweep cache, netCDF/CSV files, plots.

The Dataset of one magnet has the dimensions ``gap_mm`` (valve gap [mm]) and
``mmf_At`` (ampere-turns [A]) and the variables listed in :data:`VARIABLES`,
each with a ``units`` attribute.  Scale-only quantities (turns, levers,
end-winding inductance) are applied here, from the solved field values in
the cache.
"""

from __future__ import annotations

import dataclasses
import json
import os
import platform
import tempfile
from datetime import datetime, timezone

import numpy as np

from geometry import MagnetGeometry, MeshSettings, as_dict, geometry_hash

from .driver import SolverSettings
from .sweep import Grid, SweepStats, _materials_digest, load_points, publish, solve_key

__all__ = ["VARIABLES", "build_dataset", "write_tables", "read_tables", "plot_force_vs_gap",
           "plot_flux_vs_current", "software_versions"]

#: variable -> (units, description)
VARIABLES = {
    "flux_linkage_Wb": ("Wb", "coil flux linkage N d (<A>+ - <A>-) + L_end i"),
    "sense_flux_linkage_Wb": ("Wb", "flux linkage of the flux-sensing coil"),
    "coenergy_J": ("J", "magnetic coenergy over the stack depth (+ end winding)"),
    "torque_Nm": ("N m", "torque about the pivot closing the gap, weighted Maxwell-stress band"),
    "torque_virtual_work_Nm": ("N m", "torque about the pivot closing the gap, virtual work -dW'/dtheta at constant i"),
    "force_valve_N": ("N", "valve-equivalent force T / l_v (SPEC 3)"),
    "force_magnet_N": ("N", "force at the poles' resultant radius T / l_m"),
    "current_A": ("A", "coil current N i / N"),
    "newton_iterations": ("1", "Newton iterations of the solve"),
    "residual": ("1", "final ||R|| / ||F||"),
    "converged": ("1", "Newton reached the tolerance"),
}


def software_versions() -> dict:
    import gmsh
    import scipy
    import skfem
    import xarray

    return {"python": platform.python_version(), "numpy": np.__version__, "scipy": scipy.__version__,
            "scikit-fem": skfem.__version__, "gmsh": gmsh.__version__, "xarray": xarray.__version__}


def build_dataset(magnet: str, geom: MagnetGeometry, mesh: MeshSettings, settings: SolverSettings,
                  materials: dict, grid: Grid, cache_root: str, stats: SweepStats | None = None):
    """Assemble the table of ``grid`` from the cache (missing points are NaN, converged False)."""
    import xarray as xr

    keys = {g: solve_key(geom, mesh, settings, materials, g) for g in grid.gap_mm}
    pts = load_points(cache_root, keys, grid)
    ng, nm = len(grid.gap_mm), len(grid.mmf_At)
    shape = (ng, nm)
    v = {k: np.full(shape, np.nan) for k in VARIABLES}
    v["newton_iterations"] = np.full(shape, -1, np.int32)
    v["converged"] = np.zeros(shape, bool)
    mesh_stats = {k: np.zeros(ng, np.int32) for k in ("nodes", "elements", "gap_layers")}
    N, L = geom.turns, geom.end_winding_inductance_H
    for ig, g in enumerate(grid.gap_mm):
        for im, m in enumerate(grid.mmf_At):
            if (g, m) not in pts:
                continue
            raw, st = pts[(g, m)]
            for k in mesh_stats:
                mesh_stats[k][ig] = st[k]
            i = m / N
            v["current_A"][ig, im] = i
            v["newton_iterations"][ig, im] = raw["newton_iterations"]
            v["residual"][ig, im] = raw["residual"]
            v["converged"][ig, im] = raw["converged"]
            if not raw["converged"]:
                continue
            v["flux_linkage_Wb"][ig, im] = N * raw["flux_per_turn_Wb"] + L * i
            v["sense_flux_linkage_Wb"][ig, im] = geom.sense_turns * raw["sense_flux_per_turn_Wb"]
            v["coenergy_J"][ig, im] = raw["coenergy_2d_J"] + 0.5 * L * i * i
            v["torque_Nm"][ig, im] = raw["torque_Nm"]
            v["torque_virtual_work_Nm"][ig, im] = raw["torque_virtual_work_Nm"]
            v["force_valve_N"][ig, im] = raw["torque_Nm"] / geom.lever_valve_m
            v["force_magnet_N"][ig, im] = raw["torque_Nm"] / geom.lever_magnet_m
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
        "materials_digest_json": json.dumps(_materials_digest(materials)),
        "geometry_hash": geometry_hash(geom, mesh, {"solver": dataclasses.asdict(settings),
                                                    "materials": _materials_digest(materials)}),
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


def _atomic(path: str, write):
    d = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=os.path.splitext(path)[1], dir=d)
    os.close(fd)
    try:
        write(tmp)
        publish(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_tables(ds, out_dir: str) -> dict:
    """Write ``fea_<magnet>.nc`` and ``fea_<magnet>.csv`` atomically; returns the paths."""
    magnet = ds.attrs["magnet"]
    nc = os.path.join(out_dir, f"fea_{magnet}.nc")
    csv = os.path.join(out_dir, f"fea_{magnet}.csv")
    _atomic(nc, lambda p: ds.to_netcdf(p, engine="h5netcdf"))

    def write_csv(p):
        df = ds[list(VARIABLES)].to_dataframe().reset_index()
        df.insert(0, "magnet", magnet)
        with open(p, "w") as fh:
            fh.write(f"# static FEA table of the {magnet}; geometry hash {ds.attrs['geometry_hash']}; "
                     "units in the column names (gap in mm, MMF in A-turns, SI otherwise)\n")
            df.to_csv(fh, index=False, float_format="%.10g")

    _atomic(csv, write_csv)
    return {"netcdf": nc, "csv": csv}


def read_tables(path: str):
    """Open a table written by :func:`write_tables` (loaded into memory)."""
    import xarray as xr

    with xr.open_dataset(path, engine="h5netcdf") as ds:
        return ds.load()


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_force_vs_gap(ds, path: str) -> None:
    """Valve-equivalent force vs gap for each MMF, log axes (thesis Fig. 7.1, 7.3)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 5), dpi=120)
    cmap = plt.get_cmap("viridis")
    mm = ds.mmf_At.values
    for k, m in enumerate(mm):
        f = ds.force_valve_N.sel(mmf_At=m).values
        ax.loglog(ds.gap_mm.values, np.where(f > 0, f, np.nan), "o-", ms=2.5, lw=1,
                  color=cmap(k / max(len(mm) - 1, 1)), label=f"{m:g} At")
    ax.set_xlabel("valve gap [mm]")
    ax.set_ylabel("valve-equivalent force T/l_v [N]")
    ax.set_title(f"{ds.attrs['magnet']}: static FEA force")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=6, ncol=2)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def plot_flux_vs_current(ds, path: str) -> None:
    """Flux linkage vs current for each gap (magnetisation curves)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 5), dpi=120)
    cmap = plt.get_cmap("plasma")
    gg = ds.gap_mm.values
    i = ds.mmf_At.values / json.loads(ds.attrs["geometry_json"])["turns"]
    for k, g in enumerate(gg):
        ax.plot(i, ds.flux_linkage_Wb.sel(gap_mm=g).values, "o-", ms=2.5, lw=1,
                color=cmap(k / max(len(gg), 1)), label=f"{g:g} mm")
    ax.set_xlabel("current [A]")
    ax.set_ylabel("flux linkage [Wb]")
    ax.set_title(f"{ds.attrs['magnet']}: static FEA flux linkage")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=6, ncol=2)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
