"""Figures of the identification stage, built without pyplot (save with :func:`lpm.atomic.save_figure`)."""

from __future__ import annotations

import numpy as np

from lpm.figure import fixed_layout, new_figure
from lpm.forms import form_flux

from .identify import CONTROL_REGION_M, FeaTable
from .reference import PLUNGER_QUANTITIES

__all__ = ["fit_residuals", "error_map", "transient_comparison", "plunger_validation"]



def fit_residuals(table: FeaTable, forms: dict, selected: str):
    """Draw the flux-linkage residual maps over (gap, current) of every LPM form, all on one colour scale.

    ``forms``: name -> fit with ``params``; the ``selected`` one is marked; the dashed line bounds the control
    region they were fitted on.
    """
    g = table.gap_m * 1e3
    i = table.current_A
    lam = table.flux_linkage_Wb
    G, Ic = np.meshgrid(table.gap_m, i, indexing="ij")
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = {name: 100 * (np.asarray(form_flux(f.params, G, Ic)) / lam - 1) for name, f in forms.items()}
    shown = np.concatenate([r[np.isfinite(r) & (G <= CONTROL_REGION_M)] for r in rel.values()])
    lim = max(1.0, float(np.percentile(np.abs(shown), 98))) if shown.size else 1.0
    fig = new_figure(figsize=(4.6 * len(forms) + 1.0, 4.2), dpi=110)
    axes = np.atleast_1d(fig.subplots(1, len(forms), sharey=True))
    for ax, name in zip(axes, forms, strict=True):
        m = ax.pcolormesh(g, i, rel[name].T, cmap="coolwarm", vmin=-lim, vmax=lim, shading="nearest")
        ax.axvline(CONTROL_REGION_M * 1e3, color="k", ls="--", lw=0.8)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("valve gap [mm]")
        ax.set_title(f"{name}{' (selected)' if name == selected else ''}", fontsize=9,
                     fontweight="bold" if name == selected else "normal")
    axes[0].set_ylabel("current [A]")
    fig.suptitle(f"{table.magnet}: (LPM - FEA) / FEA flux linkage [%], one colour scale; fitted left of the dashed "
                 "line", fontsize=10)
    fixed_layout(fig, top_in=0.6, right_in=1.1, wspace=0.15)
    w, _ = fig.get_size_inches()
    box = axes[-1].get_position()
    fig.colorbar(m, cax=fig.add_axes((1 - 0.8 / w, box.y0, 0.15 / w, box.height)), label="[%]")
    return fig


#: Above this many points the error map shows binned means instead of one marker per point.
ERROR_MAP_SCATTER_MAX = 20000


def error_map(cols: dict):
    """Relative force error of the FEA and the LPM over (gap, current), thesis Fig. 7.5 style.

    ``cols``: the comparison columns of :func:`fit.validate.compare`.  One row of panels per magnet (FEA,
    LPM), all on one colour scale.  Up to :data:`ERROR_MAP_SCATTER_MAX` points of a magnet one marker each;
    beyond, the mean error in 60 x 40 bins (log gap x current), so that a 10^6-row file draws in a second.
    """
    from matplotlib.ticker import FuncFormatter, NullFormatter
    from scipy.stats import binned_statistic_2d

    magnets = sorted(set(np.asarray(cols["magnet"]).tolist())) or ["opener"]
    fig = new_figure(figsize=(11, 1.0 + 3.8 * len(magnets)), dpi=110)
    axes = np.atleast_2d(fig.subplots(len(magnets), 2, sharey="row", squeeze=False))
    g_all = np.maximum(np.asarray(cols["gap_mm"], float), 1e-3)  # the seat (gap 0) drawn at 1 um on the log axis
    i_all = np.asarray(cols["current_A"], float)
    errors = {w: np.asarray(cols[f"{w}_rel_error"], float) * 100 for w in ("fea", "lpm")}
    both = np.concatenate([e[np.isfinite(e)] for e in errors.values()])
    lim = max(5.0, float(np.percentile(np.abs(both), 98))) if both.size else 5.0
    for row, mag in zip(axes, magnets, strict=True):
        sel = np.asarray(cols["magnet"]) == mag
        g, i = g_all[sel], i_all[sel]
        for ax, w in zip(row, ("fea", "lpm"), strict=True):
            e = errors[w][sel]
            if e.size <= ERROR_MAP_SCATTER_MAX:
                sc = ax.scatter(g, i, c=e, cmap="coolwarm", vmin=-lim, vmax=lim, s=22, edgecolors="k",
                                linewidths=0.2)
                title = f"{e.size} points"
            else:
                ok = np.isfinite(e)
                st = binned_statistic_2d(np.log10(g[ok]), i[ok], e[ok], "mean", bins=(60, 40))
                sc = ax.pcolormesh(10 ** st.x_edge, st.y_edge, st.statistic.T, cmap="coolwarm", vmin=-lim, vmax=lim)
                title = f"{e.size} points, bin means"
            ax.set_xscale("log")
            ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))  # 0.01, 0.1, 1: no 10^-2 labels
            ax.xaxis.set_minor_formatter(NullFormatter())  # few points: the minor labels overlap
            ax.set_xlabel("valve gap [mm]")
            ax.set_title(f"{mag}, {w.upper()}: relative force error [%] ({title})", fontsize=9)
        row[0].set_ylabel("current [A]")
    fig.suptitle("validation: (model - data) / data, one colour scale for every panel")
    fixed_layout(fig, top_in=0.55, right_in=1.1, wspace=0.15, hspace=0.5)
    w, h = fig.get_size_inches()
    top, bottom = axes[0, -1].get_position().y1, axes[-1, -1].get_position().y0
    fig.colorbar(sc, cax=fig.add_axes((1 - 0.8 / w, bottom, 0.15 / w, top - bottom)), label="relative error [%]")
    return fig


def transient_comparison(traces: dict, title: str):
    """Plot current and valve force of the transient FEA beside the hybrid, LPM and hybrid+eddy models."""
    fea = traces["fea"]
    fig = new_figure(figsize=(11, 4), dpi=110)
    ax = fig.subplots(1, 2)
    ax[0].plot(fea.t_s * 1e3, fea.i_A, "k", label="transient FEA")
    for k, st in (("hybrid", "--"), ("lpm", ":"), ("hybrid_eddy", "-.")):
        ax[0].plot(traces[k]["t"] * 1e3, traces[k]["i"], st, label=k)
        ax[1].plot(traces[k]["t"] * 1e3, traces[k]["F"], st, label=k)
    ax[1].plot(fea.t_s * 1e3, fea.force_valve_N, "k", label="transient FEA")
    ax[0].set_ylabel("current [A]")
    ax[1].set_ylabel("valve force [N]")
    for a in ax:
        a.set_xlabel("t [ms]")
        a.grid(alpha=0.3)
        a.legend(fontsize=7)
    fig.suptitle(title)
    fixed_layout(fig, top_in=0.6, wspace=0.3)
    return fig


def plunger_validation(table: dict, reference_name: str):
    """Ours against the reference over the working gap: one panel per quantity, the error on a second axis."""
    fig = new_figure(figsize=(13, 4), dpi=110)
    axes = fig.subplots(1, len(PLUNGER_QUANTITIES))
    x = table["x_m"] * 1e3
    for ax, (key, _, label) in zip(axes, PLUNGER_QUANTITIES, strict=True):
        ax.plot(x, table[f"{key}_reference"], "ks", ms=4, label=reference_name)
        ax.plot(x, table[f"{key}_ours"], "C0o-", ms=3, label="this project (axisymmetric FEA)")
        ax.set_xlabel("working gap x [mm]")
        ax.set_title(label, fontsize=9)
        err = ax.twinx()
        err.plot(x, 100 * table[f"{key}_error"], "C3:", lw=1)
        err.set_ylabel("error [%]", color="C3", fontsize=8)
        err.tick_params(axis="y", colors="C3", labelsize=7)
        err.axhline(0.0, color="C3", lw=0.5)
    axes[0].legend(fontsize=7)
    fig.suptitle("plunger actuator at 1.2 A: this project's FEA against an independent FEA (not a measurement)")
    fixed_layout(fig, top_in=0.6, right_in=0.6, wspace=0.45)
    return fig
