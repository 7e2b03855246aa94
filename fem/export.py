"""Files at the edge of the FEA stage: problem.json + mesh.msh, VTU, field plot.

Everything is written into a temporary directory first and moved into
place only when complete, so an interrupted export leaves nothing
half-written.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile

import numpy as np

from geometry import regions as R

from .post import element_B
from .static import StaticModel, StaticSolution

__all__ = ["problem_dict", "export_problem", "plot_field"]

INTERPOLATION = ("monotone cubic (PCHIP) interpolation of H(B) through the listed points; "
                 "beyond the last point dH/dB = 1/mu0")


def problem_dict(model: StaticModel, sol: StaticSolution, geom, result: dict) -> dict:
    """Self-contained description of the solved problem (SPEC §4, issue 2 contract)."""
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


def export_problem(directory: str, model: StaticModel, sol: StaticSolution, geom, result: dict,
                   plot: bool = True) -> list[str]:
    """Write mesh.msh, problem.json, solution.vtu (and field.png) into ``directory``."""
    import meshio

    os.makedirs(directory, exist_ok=True)
    tmp = tempfile.mkdtemp(prefix=".export-", dir=directory)
    try:
        with open(os.path.join(tmp, "mesh.msh"), "wb") as fh:
            fh.write(model.md.msh)
        with open(os.path.join(tmp, "problem.json"), "w") as fh:
            json.dump(problem_dict(model, sol, geom, result), fh, indent=1)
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
            plot_field(model, sol, os.path.join(tmp, "field.png"))
            names.append("field.png")
        for n in names:
            os.replace(os.path.join(tmp, n), os.path.join(directory, n))
        return [os.path.join(directory, n) for n in names]
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def plot_field(model: StaticModel, sol: StaticSolution, path: str, zoom: bool = True) -> None:
    """Flux lines (contours of A_z) over |B| (thesis Fig. 7.11/7.12) as PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.tri import Triangulation

    keep = np.ones(model.mesh.nelements, bool)
    if R.AIR_EXTERIOR in model.mesh.subdomains:
        keep[model.mesh.subdomains[R.AIR_EXTERIOR]] = False
    B = element_B(model, sol.a)
    if B.ndim == 3:
        B = B.mean(axis=2)
    babs = np.hypot(B[0], B[1])
    p = model.mesh.p * 1e3
    tri = Triangulation(p[0], p[1], model.mesh.t.T[keep])
    fig, ax = plt.subplots(figsize=(8, 5.5), dpi=120)
    tp = ax.tripcolor(tri, facecolors=babs[keep], cmap="viridis", shading="flat", vmin=0, vmax=max(2.2, babs.max()))
    a = sol.a[: model.mesh.p.shape[1]]
    ax.tricontour(tri, a, levels=25, colors="w", linewidths=0.5)
    for name in (R.ARMATURE, R.CORE_LEGS, R.CORE_ROOT, R.COIL_POS, R.COIL_NEG):
        els = model.mesh.subdomains[name]
        ax.triplot(Triangulation(p[0], p[1], model.mesh.t.T[els]), lw=0.05, color="k", alpha=0.3)
    fig.colorbar(tp, ax=ax, label="|B| [T]")
    if zoom:
        xs = p[0, np.unique(model.mesh.t[:, model.mesh.subdomains[R.ARMATURE]])]
        ax.set_xlim(-3, xs.max() + 5)
        ax.set_ylim(-45, 20)
    ax.set_aspect("equal")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_title(f"gap {model.md.gap_m*1e3:.2f} mm, {sol.mmf_At:g} A-turns: flux lines and |B|")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def plot_geometry_mesh(model: StaticModel, path: str) -> None:
    """The cross-section's regions and the mesh: the whole magnet, and the wedge gap band at the poles."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch
    from matplotlib.tri import Triangulation

    colours = {R.ARMATURE: "#8fa8c8", R.CORE_LEGS: "#9a9a9a", R.CORE_ROOT: "#6f6f6f", R.COIL_POS: "#d9853b",
               R.COIL_NEG: "#b8652a", R.SENSE_POS: "#d9c83b", R.SENSE_NEG: "#b8a82a", R.GAP: "#c8e6f5",
               R.AIR: "#f3f8fb"}
    m = model.mesh
    p = m.p * 1e3
    fig, axes = plt.subplots(1, 2, figsize=(12, 5.2), dpi=120)
    arm = p[:, np.unique(m.t[:, m.subdomains[R.ARMATURE]])]
    for ax, zoom in zip(axes, (False, True)):
        for name, col in colours.items():
            if name in m.subdomains:
                tri = Triangulation(p[0], p[1], m.t.T[m.subdomains[name]])
                ax.tripcolor(tri, facecolors=np.zeros(tri.triangles.shape[0]), cmap=matplotlib.colors.ListedColormap(
                    [col]), shading="flat")
                ax.triplot(tri, lw=0.15 if not zoom else 0.4, color="k", alpha=0.5)
        ax.set_aspect("equal")
        ax.set_xlabel("x [mm]")
        ax.set_ylabel("y [mm]")
        if zoom:  # the gap band at the outer edge of the outer pole, where the wedge is widest
            legs = p[:, np.unique(m.t[:, m.subdomains[R.CORE_LEGS]])]
            x1 = float(legs[0].max())
            ax.set_xlim(x1 - 4.0, x1 + 1.0)
            ax.set_ylim(-0.6, 1.4)
            ax.set_title("wedge gap band at the outer pole (structured layers)", fontsize=9)
        else:
            ax.set_xlim(-3, float(arm[0].max()) + 5)
            ax.set_ylim(-45, 20)
            ax.set_title(f"regions and mesh, gap {model.md.gap_m * 1e3:.2f} mm: {m.p.shape[1]} nodes, "
                         f"{m.t.shape[1]} triangles (air disc clipped)", fontsize=9)
    axes[0].legend(handles=[Patch(color=c, label=n.lower()) for n, c in colours.items() if n in m.subdomains],
                   fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
