"""The identification stage on FEA tables: what ``pipeline.py fit`` and ``validate`` run."""

from __future__ import annotations

import dataclasses
import json
import os

import numpy as np

from lpm.saturable import TABLE_B1, SaturableParams

from .lookup import TableInterpolant, build_lookup, write_lookup
from .saturable_fit import fit_saturable

__all__ = ["fit_magnet", "load_identified", "fea_force_interpolant", "plot_residuals", "CONTROL_REGION_M"]

CONTROL_REGION_M = 2.0e-3


def _table_arrays(ds):
    geom = json.loads(ds.attrs["geometry_json"])
    gap = ds.gap_mm.values * 1e-3
    cur = ds.mmf_At.values / geom["turns"]
    X, I = np.meshgrid(gap, cur, indexing="ij")
    ok = ds.converged.values.astype(bool)
    lam = np.where(ok, ds.flux_linkage_Wb.values, np.nan)
    F = np.where(ok, ds.force_valve_N.values, np.nan)
    sense = np.where(ok, ds.sense_flux_linkage_Wb.values, np.nan) * geom["turns"] / geom["sense_turns"]
    return geom, gap, cur, X, I, lam, F, sense


def fit_magnet(ds, out_dir: str) -> dict:
    """Fits (full grid, control region, control region jointly with force), lookup tables, plots."""
    from fem.sweep import write_text_atomic

    magnet = ds.attrs["magnet"]
    geom, gap, cur, X, I, lam, F, sense = _table_arrays(ds)
    fits = {
        "full": fit_saturable(X, I, lam, magnet=magnet),
        "control_region": fit_saturable(X, I, lam, magnet=magnet, max_gap_m=CONTROL_REGION_M),
        "control_region_joint_force": fit_saturable(X, I, lam, F, magnet=magnet, max_gap_m=CONTROL_REGION_M),
    }
    pub = TABLE_B1[magnet]
    out = {
        "magnet": magnet,
        "source": {"table": f"fea_{magnet}.nc", "geometry_hash": ds.attrs["geometry_hash"], "grid": ds.attrs["grid"]},
        "published_table_B1": dataclasses.asdict(pub),
        "fits": {k: v.summary() for k, v in fits.items()},
        "recommended": "control_region",
        "convention": "valve gap to the poles; F = dW'/dx (energy-consistent, SPEC 3)",
    }
    for k, v in fits.items():
        out["fits"][k]["relative_to_published"] = {n: getattr(v.params, n) / getattr(pub, n) - 1
                                                   for n in dataclasses.asdict(pub)}
    ok = np.isfinite(lam)
    ok_cur = cur[np.all(ok, axis=0)]
    lt = build_lookup(magnet, gap[np.all(ok, axis=1)], ok_cur, lam[np.ix_(np.all(ok, axis=1), np.all(ok, axis=0))],
                      F[np.ix_(np.all(ok, axis=1), np.all(ok, axis=0))],
                      sense[np.ix_(np.all(ok, axis=1), np.all(ok, axis=0))], source=f"fea_{magnet}.nc "
                      f"{ds.attrs['geometry_hash']}")
    files = write_lookup(lt, out_dir)
    out["lookup"] = {"files": files, "accuracy": lt.accuracy,
                     "grids": {k: [int(v[4].shape[0]), int(v[4].shape[1])] for k, v in lt.tables().items()}}
    png = os.path.join(out_dir, f"lpm_{magnet}_residuals.png")
    plot_residuals(ds, fits, png)
    files["residual_plot"] = png
    path = os.path.join(out_dir, f"lpm_{magnet}.json")
    write_text_atomic(path, json.dumps(out, indent=1))
    files["lpm_json"] = path
    return out


def plot_residuals(ds, fits, path):
    """Relative flux-linkage residual maps of the fits over (gap, current)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    geom = json.loads(ds.attrs["geometry_json"])
    g = ds.gap_mm.values
    i = ds.mmf_At.values / geom["turns"]
    lam = ds.flux_linkage_Wb.values
    fig, axes = plt.subplots(1, len(fits), figsize=(5 * len(fits), 4.2), dpi=110, sharey=True)
    for ax, (name, f) in zip(np.atleast_1d(axes), fits.items()):
        rel = 100 * f.residual_lambda_Wb / lam
        lim = max(1.0, float(np.nanpercentile(np.abs(rel), 98)))
        m = ax.pcolormesh(g, i, rel.T, cmap="coolwarm", vmin=-lim, vmax=lim, shading="nearest")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("valve gap [mm]")
        ax.set_title(f"{name}: (LPM - FEA)/FEA lambda [%]", fontsize=9)
        fig.colorbar(m, ax=ax)
    np.atleast_1d(axes)[0].set_ylabel("current [A]")
    fig.suptitle(f"{ds.attrs['magnet']}: saturable LPM fit residuals")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def load_identified(directory: str | None, magnet: str) -> tuple[SaturableParams, str]:
    """The recommended fitted parameters from ``lpm_<magnet>.json`` or Table B.1."""
    if directory:
        p = os.path.join(directory, f"lpm_{magnet}.json")
        if os.path.exists(p):
            with open(p) as fh:
                d = json.load(fh)
            return SaturableParams(**d["fits"][d["recommended"]]["parameters"]), f"identified ({p})"
    return TABLE_B1[magnet], "published Table B.1"


def fea_force_interpolant(ds) -> TableInterpolant:
    """Monotone interpolant of the FEA valve force over (gap [m], current [A])."""
    geom, gap, cur, X, I, lam, F, sense = _table_arrays(ds)
    good_g = np.all(np.isfinite(F), axis=1)
    good_c = np.all(np.isfinite(F), axis=0)
    return TableInterpolant(gap[good_g], cur[good_c], F[np.ix_(good_g, good_c)])
