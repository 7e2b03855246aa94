"""Figures of the FEA stage, built without pyplot (save with :func:`lpm.atomic.save_figure`)."""

from __future__ import annotations

import json

import numpy as np
import xarray as xr

from geometry import regions as R
from lpm.figure import fixed_layout, new_figure
from lpm.mechanics import TABLE_B2
from lpm.published import HALF_STROKE_M

from .post import element_B
from .static import StaticModel, StaticSolution

__all__ = ["force_vs_gap", "force_against_spring", "flux_vs_current", "field", "geometry_mesh", "region_outline"]



def force_vs_gap(ds: xr.Dataset):
    """Valve-equivalent force vs gap for each coil current, log axes (thesis Fig. 7.1, 7.3: in amperes)."""
    import matplotlib

    fig = new_figure(figsize=(7, 5), dpi=120)
    ax = fig.subplots()
    cmap = matplotlib.colormaps["viridis"]
    mm = ds.mmf_At.values
    turns = json.loads(ds.attrs["geometry_json"])["turns"]
    for k, m in enumerate(mm):
        f = ds.force_valve_N.sel(mmf_At=m).values
        ax.loglog(ds.gap_mm.values, np.where(f > 0, f, np.nan), "o-", ms=2.5, lw=1,
                  color=cmap(k / max(len(mm) - 1, 1)), label=f"{m / turns:g} A")
    ax.set_xlabel("valve gap [mm]")
    ax.set_ylabel("valve-equivalent force T/l_v [N]")
    ax.set_title(f"{ds.attrs['magnet']}: static FEA force")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=6, ncol=2, title=f"coil current ({turns} turns)", title_fontsize=6)
    fixed_layout(fig)
    return fig


def force_against_spring(ds: xr.Dataset, currents_A: tuple = (1.0, 2.0, 4.0, 7.0, 10.0, 15.0, 20.0)):
    """Plot the magnet's pull at a few coil currents against the spring's push over the stroke (thesis Fig. 7.4).

    Both valve-equivalent, on a linear gap axis: at gap g the valve sits at y = S/2 - g from the centre and the
    spring pushes it off the magnet with k y - F_pre (Table B.2; F_pre = +F_v toward the opener, -F_v toward
    the closer), negative beyond mid-stroke where it helps.  Where a current's curve lies above the line the
    magnet can hold or pull in the armature at that gap.
    """
    import matplotlib

    turns = json.loads(ds.attrs["geometry_json"])["turns"]
    magnet = ds.attrs["magnet"]
    g = ds.gap_mm.values
    i_grid = ds.mmf_At.values / turns
    fig = new_figure(figsize=(7, 5), dpi=120)
    ax = fig.subplots()
    cmap = matplotlib.colormaps["viridis"]
    shown = [i for i in currents_A if i_grid.min() <= i <= i_grid.max()]
    for k, i in enumerate(shown):
        f = np.array([np.interp(i, i_grid, ds.force_valve_N.sel(gap_mm=gg).values) for gg in g])
        ax.plot(g, f, "-", lw=1.2, color=cmap(k / max(len(shown) - 1, 1)), label=f"{i:g} A")
    F_pre = TABLE_B2.F_v_N if magnet == "opener" else -TABLE_B2.F_v_N
    gs = np.linspace(0.0, g.max(), 200)
    ax.plot(gs, TABLE_B2.k_N_per_m * (HALF_STROKE_M - gs * 1e-3) - F_pre, "k--", lw=1.5,
            label="spring push k y - F_pre")
    ax.axhline(0.0, color="0.6", lw=0.6)
    ax.set_xlim(0.0, g.max())
    ax.set_ylim(-0.2 * TABLE_B2.k_N_per_m * HALF_STROKE_M, 2.5 * TABLE_B2.k_N_per_m * HALF_STROKE_M)
    ax.set_xlabel("valve gap [mm]")
    ax.set_ylabel("valve-equivalent force [N]")
    ax.set_title(f"{magnet}: magnet pull against the spring (Table B.2)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, ncol=2, title=f"coil current ({turns} turns)", title_fontsize=7)
    fixed_layout(fig)
    return fig


def flux_vs_current(ds: xr.Dataset):
    """Flux linkage vs current for each gap (magnetisation curves)."""
    import matplotlib

    fig = new_figure(figsize=(7, 5), dpi=120)
    ax = fig.subplots()
    cmap = matplotlib.colormaps["plasma"]
    gg = ds.gap_mm.values
    turns = json.loads(ds.attrs["geometry_json"])["turns"]
    i = ds.mmf_At.values / turns
    for k, g in enumerate(gg):
        ax.plot(i, ds.flux_linkage_Wb.sel(gap_mm=g).values, "o-", ms=2.5, lw=1,
                color=cmap(k / max(len(gg), 1)), label=f"{g:g} mm")
    ax.set_xlabel("current [A]")
    ax.secondary_xaxis("top", functions=(lambda a: a * turns, lambda m: m / turns)).set_xlabel(
        f"MMF [A-turns] ({turns} turns)", fontsize=8)
    ax.set_ylabel("flux linkage [Wb]")
    ax.set_title(f"{ds.attrs['magnet']}: static FEA flux linkage")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=6, ncol=2)
    fixed_layout(fig, top_in=0.85)
    return fig


def region_outline(t: np.ndarray, elements: np.ndarray) -> np.ndarray:
    """Return the outline of a region: the edges (pairs of node indices) of ``elements`` that only one of them has.

    ``t``: the mesh's triangles (3 x n); interior edges are shared by two of the region's triangles.
    """
    tri = t[:, elements]
    edges = np.sort(np.concatenate([tri[[0, 1]], tri[[1, 2]], tri[[2, 0]]], axis=1), axis=0).T
    uniq, count = np.unique(edges, axis=0, return_counts=True)
    return uniq[count == 1]


def field(model: StaticModel, sol: StaticSolution, zoom: bool = True):
    """Flux lines (contours of A_z) over |B| (thesis Fig. 7.11/7.12), the iron and coil regions outlined."""
    from matplotlib.collections import LineCollection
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
    fig = new_figure(figsize=(8, 5.5), dpi=120)
    ax = fig.subplots()
    tp = ax.tripcolor(tri, facecolors=babs[keep], cmap="viridis", shading="flat", vmin=0, vmax=max(2.2, babs.max()))
    a = sol.a[: model.mesh.p.shape[1]]
    ax.tricontour(tri, a, levels=25, colors="w", linewidths=0.5)
    for name in (R.ARMATURE, R.CORE_LEGS, R.CORE_ROOT, R.COIL_POS, R.COIL_NEG):  # the regions' outlines
        edges = region_outline(model.mesh.t, model.mesh.subdomains[name])
        ax.add_collection(LineCollection(p.T[edges], colors="#ff5a36", linewidths=0.7))
    fig.colorbar(tp, ax=ax, label="|B| [T]")
    if zoom:
        xs = p[0, np.unique(model.mesh.t[:, model.mesh.subdomains[R.ARMATURE]])]
        ax.set_xlim(-3, xs.max() + 5)
        ax.set_ylim(-45, 20)
    ax.set_aspect("equal")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_title(f"gap {model.md.gap_m*1e3:.2f} mm, {sol.mmf_At:g} A-turns: flux lines and |B|")
    fixed_layout(fig, right_in=0.3)
    return fig


def geometry_mesh(model: StaticModel):
    """Draw the cross-section's regions and the mesh: the whole magnet, and the wedge gap band at the poles."""
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch
    from matplotlib.tri import Triangulation

    colours = {R.ARMATURE: "#8fa8c8", R.CORE_LEGS: "#9a9a9a", R.CORE_ROOT: "#6f6f6f", R.COIL_POS: "#d9853b",
               R.COIL_NEG: "#b8652a", R.SENSE_POS: "#d9c83b", R.SENSE_NEG: "#b8a82a", R.GAP: "#c8e6f5",
               R.AIR: "#f3f8fb"}
    m = model.mesh
    p = m.p * 1e3
    fig = new_figure(figsize=(12, 5.2), dpi=120)
    axes = fig.subplots(1, 2)
    arm = p[:, np.unique(m.t[:, m.subdomains[R.ARMATURE]])]
    for ax, zoom in zip(axes, (False, True), strict=True):
        for name, col in colours.items():
            if name in m.subdomains:
                tri = Triangulation(p[0], p[1], m.t.T[m.subdomains[name]])
                ax.tripcolor(tri, facecolors=np.zeros(tri.triangles.shape[0]), cmap=ListedColormap([col]),
                             shading="flat")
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
    fixed_layout(fig, left_in=0.7, top_in=0.5, wspace=0.2)
    return fig
