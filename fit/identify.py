"""The identification of one magnet from its FEA table: LPM fits and lookup tables, as values.

:func:`fea_table` decodes an FEA table (``fem.tables.build_dataset``) into arrays in SI units;
:func:`identify_magnet` fits the published saturable LPM three ways (beside Table B.1), fits the whole
LPM family of ``lpm.forms`` and selects one for the controller (``fit.forms_fit``), and builds the
regular lookup tables;
the files (``lpm_<magnet>.json``, ``lookup_<magnet>.*``, the C header, the residual map) are
written by :mod:`fit.io`.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass

import numpy as np
import xarray as xr

from geometry.params import SEAT_RESIDUAL_GAP_M
from lpm.published import RESISTANCE_OHM
from lpm.saturable import TABLE_B1

from .forms_fit import fit_forms
from .lookup import LookupResolution, LookupTables, TableInterpolant, build_lookup
from .saturable_fit import FitResult, fit_saturable

__all__ = ["FeaTable", "fea_table", "Identification", "identify_magnet", "fea_force_interpolant",
           "CONTROL_REGION_M", "RECOMMENDED_FIT"]

#: The control region: gaps up to this [m] (docs/theory.md §3, §7).
CONTROL_REGION_M = 2.0e-3
RECOMMENDED_FIT = "control_region"


@dataclass(frozen=True)
class FeaTable:
    """One magnet's static FEA table in SI arrays (NaN where a point did not converge).

    Attributes
    ----------
    magnet : str
        ``"opener"`` or ``"closer"``.
    gap_m, current_A : ndarray
        Valve gaps [m] and coil currents [A] of the grid.
    flux_linkage_Wb, force_N : ndarray, shape (gaps, currents)
        Coil flux linkage (end winding included) [Wb] and valve-equivalent force T/l_v [N].
    sense_Wb : ndarray, shape (gaps, currents)
        Flux linkage of the flux-sensing coil scaled to the excitation turns, N_ec/N_fc lambda_fc [Wb].
    turns, sense_turns : int
        Excitation and sensing turns.
    resistance_ohm, end_winding_H : float
        Coil resistance [Ω] and end-winding inductance [H] of the geometry.
    seat_residual_gap_m : float
        The geometry's residual magnetic gap at the seat, in valve travel [m].
    geometry_hash, grid : str
        Provenance.
    coenergy_J : ndarray or None, shape (gaps, currents)
        Magnetic coenergy (end winding included) [J]: with the flux linkage and the force, the plant's one
        coenergy (:class:`fit.coenergy.CoenergyInterpolant`).  Not part of :meth:`content_digest`.
    """

    magnet: str
    gap_m: np.ndarray
    current_A: np.ndarray
    flux_linkage_Wb: np.ndarray
    force_N: np.ndarray
    sense_Wb: np.ndarray
    turns: int
    sense_turns: int
    resistance_ohm: float
    end_winding_H: float
    seat_residual_gap_m: float
    geometry_hash: str
    grid: str
    coenergy_J: np.ndarray | None = None

    def converged_coenergy(self) -> np.ndarray:
        """Return the coenergy on the block of :meth:`converged_block`."""
        ok = np.isfinite(self.flux_linkage_Wb)
        return self.coenergy_J[np.ix_(np.all(ok, axis=1), np.all(ok, axis=0))]

    def converged_block(self):
        """(gap, current, lambda, F, sense) restricted to the gaps and currents where every point converged."""
        ok = np.isfinite(self.flux_linkage_Wb)
        g, c = np.all(ok, axis=1), np.all(ok, axis=0)
        sub = np.ix_(g, c)
        return (self.gap_m[g], self.current_A[c], self.flux_linkage_Wb[sub], self.force_N[sub],
                self.sense_Wb[sub])

    def content_digest(self) -> str:
        """Hash (16 hex digits) of the table's grid and values: which FEA table a fit or lookup came from.

        The geometry hash names the geometry; two tables of one geometry (another grid, mesh or solver) differ
        here.
        """
        h = hashlib.sha1()
        for a in (self.gap_m, self.current_A, self.flux_linkage_Wb, self.force_N, self.sense_Wb):
            h.update(np.ascontiguousarray(a, "<f8").tobytes())
        return h.hexdigest()[:16]


def fea_table(ds: xr.Dataset) -> FeaTable:
    """Decode the FEA Dataset of one magnet into a :class:`FeaTable`.

    A geometry without a resistance, an end-winding inductance or a seat residual (a synthetic table) gets
    Table B.1's R, no end winding and the published LPM's residual (kappa - S/2).
    """
    geom = json.loads(ds.attrs["geometry_json"])
    gap = ds.gap_mm.values * 1e-3
    cur = ds.mmf_At.values / geom["turns"]
    ok = ds.converged.values.astype(bool)
    lam = np.where(ok, ds.flux_linkage_Wb.values, np.nan)
    F = np.where(ok, ds.force_valve_N.values, np.nan)
    sense = np.where(ok, ds.sense_flux_linkage_Wb.values, np.nan) * geom["turns"] / geom["sense_turns"]
    W = np.where(ok, ds.coenergy_J.values, np.nan)
    return FeaTable(magnet=ds.attrs["magnet"], gap_m=gap, current_A=cur, flux_linkage_Wb=lam, force_N=F,
                    sense_Wb=sense, turns=int(geom["turns"]), sense_turns=int(geom["sense_turns"]),
                    resistance_ohm=float(geom.get("resistance_ohm", RESISTANCE_OHM[ds.attrs["magnet"]])),
                    end_winding_H=float(geom.get("end_winding_inductance_H", 0.0)),
                    seat_residual_gap_m=float(geom.get("seat_residual_gap_m", SEAT_RESIDUAL_GAP_M[ds.attrs["magnet"]])),
                    geometry_hash=str(ds.attrs["geometry_hash"]), grid=str(ds.attrs["grid"]), coenergy_J=W)


@dataclass(frozen=True)
class Identification:
    """The fits and lookup tables of one magnet, and their JSON document (``lpm_<magnet>.json``).

    ``fits``: the saturable fits beside Table B.1; ``forms``: every LPM form fitted to the control region,
    ``selected`` the one the controller uses.
    """

    magnet: str
    fits: dict
    forms: dict
    selected: str
    lookup: LookupTables
    document: dict

    @property
    def recommended(self) -> FitResult:
        """The recommended saturable fit (the one compared with Table B.1)."""
        return self.fits[self.document["recommended"]]

    @property
    def controller_params(self):
        """The selected form's parameters: the controller's model."""
        return self.forms[self.selected].params


def identify_magnet(table: FeaTable, resolution: LookupResolution | None = None) -> Identification:
    """Fit the full grid, the control region and the control region jointly with force; build the lookup tables.

    ``resolution``: the exported lookup tables' sizes (their accuracy against the FEA table is reported).
    """
    magnet = table.magnet
    resolution = resolution or LookupResolution()
    X, Ic = np.meshgrid(table.gap_m, table.current_A, indexing="ij")
    lam, F = table.flux_linkage_Wb, table.force_N
    fits = {
        "full": fit_saturable(X, Ic, lam, magnet=magnet),
        "control_region": fit_saturable(X, Ic, lam, magnet=magnet, max_gap_m=CONTROL_REGION_M),
        "control_region_joint_force": fit_saturable(X, Ic, lam, F, magnet=magnet, max_gap_m=CONTROL_REGION_M),
    }
    pub = TABLE_B1[magnet]
    doc = {
        "magnet": magnet,
        "source": {"table": f"fea_{magnet}.nc", "geometry_hash": table.geometry_hash, "grid": table.grid,
                   "table_digest": table.content_digest()},
        "published_table_B1": dataclasses.asdict(pub),
        "fits": {k: v.summary() for k, v in fits.items()},
        "recommended": RECOMMENDED_FIT,
        "convention": "valve gap to the poles; F = dW'/dx (energy-consistent, docs/theory.md §3)",
    }
    for k, v in fits.items():
        doc["fits"][k]["relative_to_published"] = {n: getattr(v.params, n) / getattr(pub, n) - 1
                                                   for n in dataclasses.asdict(pub)}
    forms, selected = fit_forms(magnet, X, Ic, lam, F, max_gap_m=CONTROL_REGION_M,
                                seat_residual_gap_m=table.seat_residual_gap_m)
    doc["forms"] = {k: v.summary() for k, v in forms.items()}
    doc["selected"] = selected
    doc["form_selection"] = ("lowest BIC of the joint relative residuals (flux linkage at every control-region "
                             "point, force where above 20 N), gap <= 2 mm, 0.5-40 A")
    gap, cur, lam_b, F_b, sense_b = table.converged_block()
    lt = build_lookup(magnet, gap, cur, lam_b, F_b, sense_b,
                      source=f"fea_{magnet}.nc {table.geometry_hash} {table.content_digest()}",
                      gap_offset_m=table.seat_residual_gap_m, resolution=resolution)
    doc["lookup"] = {"accuracy": lt.accuracy, "resolution": dataclasses.asdict(resolution),
                     "grids": {k: [int(v[4].shape[0]), int(v[4].shape[1])] for k, v in lt.tables().items()}}
    return Identification(magnet, fits, forms, selected, lt, doc)


def fea_force_interpolant(table: FeaTable) -> TableInterpolant:
    """Monotone interpolant of the FEA valve force over (gap [m], current [A])."""
    F = table.force_N
    good_g = np.all(np.isfinite(F), axis=1)
    good_c = np.all(np.isfinite(F), axis=0)
    return TableInterpolant(table.gap_m[good_g], table.current_A[good_c], F[np.ix_(good_g, good_c)])
