"""The identified model that ``fit`` hands the controller simulation: one frozen value.

Per magnet (:class:`MagnetModel`): the controller's LPM parameters, the coil data, the hybrid
plant's tables (the FEA table resampled on a logarithmic gap grid) and the exported lookup
tables (the observer's force table and the flux-based position table); for the actuator
(:class:`IdentifiedModel`): the observer's gas shape f1 and the eddy-current branch.  Files:
``fit.io.save_model`` / ``fit.io.load_model``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lpm.forms import LPMParams
from lpm.magnets import GapTables
from lpm.published import RESISTANCE_OHM

from .coenergy import CoenergyInterpolant
from .identify import FeaTable
from .lookup import LookupTables, TableInterpolant, invert_rows

__all__ = ["MagnetModel", "IdentifiedModel", "plant_tables", "lookup_gap_tables", "identified_magnet",
           "eddy_resistance_of", "hysteresis_of"]


@dataclass(frozen=True)
class MagnetModel:
    """What the controller simulation knows of one identified magnet.

    Attributes
    ----------
    params : SaturableParams, LeakageParams or TwoReluctanceParams
        The controller's LPM (the selected form, ``lpm.forms``).
    resistance_ohm, end_winding_H : float
        Coil resistance [Ω] and end-winding inductance [H].
    plant : GapTables
        The hybrid plant's tables (from the FEA table; the lookup tables when only those exist).
    plant_from_fea : bool
        Whether ``plant`` was sampled from the FEA table itself.
    lookup : LookupTables
        The exported tables: the observer's force model and the position table.
    """

    params: object
    resistance_ohm: float
    end_winding_H: float
    plant: GapTables
    plant_from_fea: bool
    lookup: LookupTables


@dataclass(frozen=True)
class IdentifiedModel:
    """The identified actuator: both magnets, the observer's gas shape, the eddy-current branch.

    Attributes
    ----------
    opener, closer : MagnetModel
    f1 : tuple or None
        (c1, c2 [1/m], c3 [1/m^2]) of the refitted gas shape, or None (the controller's default).
    eddy_R_ohm : dict or None
        Per magnet the eddy-current LPM's coil-referred resistance [Ω], or None.
    hysteresis : dict or None
        Per magnet the iron's hysteresis loss per pulse against the pulse's peak flux linkage
        (``{"lambda_Wb", "hysteresis_J"}``, ``fem.ironloss.hysteresis_curve``), or None.
    source : str
        Where it was identified (a directory, or "in memory").
    """

    opener: MagnetModel
    closer: MagnetModel
    f1: tuple | None = None
    eddy_R_ohm: dict | None = None
    source: str = "in memory"
    hysteresis: dict | None = None

    def magnet(self, name: str) -> MagnetModel:
        """Return the model of ``"opener"`` or ``"closer"``."""
        return {"opener": self.opener, "closer": self.closer}[name]


def plant_tables(table: FeaTable, n_gap: int = 321, n_cur: int = 401, n_lam: int = 1601,
                 i_max: float = 40.0) -> GapTables:
    """Sample the hybrid plant's tables from the FEA table on a **logarithmic gap grid**.

    lambda and F from the table's one coenergy (:class:`fit.coenergy.CoenergyInterpolant`: the force is the
    gap derivative of the coenergy whose current derivative is the flux linkage), i(lambda) its inverse, the
    sensed flux from the monotone interpolant; the grid is fine where the field changes fastest.

    The exported regular tables (uniform gap steps of 40 um) erred by up to ~15 % in the current below
    0.1 mm; this grid keeps the plant's own round trip i -> lambda -> i within ~0.1 %.
    """
    gap, cur, lam, F, sense = table.converged_block()
    off = table.seat_residual_gap_m
    one = CoenergyInterpolant(gap, cur, lam, F, table.converged_coenergy(), off)
    g0 = float(gap.min())
    lg0 = math.log(g0 + off)
    lg = np.linspace(lg0, math.log(min(float(gap.max()), 8e-3) + off), n_gap)
    g = np.clip(np.exp(lg) - off, float(gap.min()), float(gap.max()))
    di = i_max / (n_cur - 1)
    ci = np.linspace(0.0, i_max, n_cur)
    lam_t, F_t = one.grid(g, ci)
    S_t = TableInterpolant(gap, cur, sense).grid(g, ci)
    lam_max = float(np.nanmax(lam_t))
    cur_t = invert_rows(ci, lam_t, np.linspace(0, lam_max, n_lam), clamp=False)
    return GapTables(gap0_m=g0, log_gap0=lg0, log_gap_step=float(lg[1] - lg[0]), current_step_A=di,
                     flux_step_Wb=lam_max / (n_lam - 1), flux=lam_t, force=F_t, current=cur_t, sense=S_t,
                     gap_offset_m=off)


def lookup_gap_tables(lt: LookupTables) -> GapTables:
    """Return the exported lookup tables as :class:`~lpm.magnets.GapTables` (no sensing-coil table)."""
    if lt.cur[0] != 0.0 or lt.lam_grid[0] != 0.0:
        raise ValueError("lookup tables: the current and flux axes must start at 0")
    g0, off = float(lt.gap[0]), lt.gap_offset_m
    return GapTables(gap0_m=g0, log_gap0=math.log(g0 + off),
                     log_gap_step=math.log((float(lt.gap[-1]) + off) / (g0 + off)) / (len(lt.gap) - 1),
                     current_step_A=float(lt.cur[1] - lt.cur[0]), flux_step_Wb=float(lt.lam_grid[1] - lt.lam_grid[0]),
                     flux=lt.lam, force=lt.force, current=lt.current, gap_offset_m=off)


def identified_magnet(params: LPMParams, lookup: LookupTables, table: FeaTable | None) -> MagnetModel:
    """Build the controller simulation's view of one magnet: plant from the FEA table, else the lookup tables."""
    if table is not None:
        return MagnetModel(params, table.resistance_ohm, table.end_winding_H, plant_tables(table), True, lookup)
    return MagnetModel(params, RESISTANCE_OHM[lookup.magnet], 0.0, lookup_gap_tables(lookup), False, lookup)


def hysteresis_of(transient_info: dict) -> dict | None:
    """Return per magnet the hysteresis loss curve of the run's transient-stage summary (``iron_loss``), or None.

    ValueError if a curve is not finite, non-negative and increasing in flux linkage.
    """
    out = {}
    for magnet, c in (transient_info.get("iron_loss") or {}).items():
        lam = np.asarray(c["lambda_Wb"], float)
        W = np.asarray(c["hysteresis_J"], float)
        if lam.ndim != 1 or lam.shape != W.shape or lam.size < 2 or not (np.all(np.isfinite(lam))
                                                                          and np.all(np.isfinite(W))):
            raise ValueError(f"the {magnet}'s hysteresis curve is not two finite series of the same length")
        if np.any(np.diff(lam) <= 0) or np.any(W < 0):
            raise ValueError(f"the {magnet}'s hysteresis curve must increase in flux linkage with a loss >= 0")
        out[magnet] = {"lambda_Wb": lam.tolist(), "hysteresis_J": W.tolist()}
    return out or None


def eddy_resistance_of(transient_info: dict) -> dict | None:
    """Return per magnet the plant's eddy branch R_e from the run's transient-stage summary, or None.

    The small-signal map's log-mean (``eddy_map``, :func:`fit.eddy.eddy_map`) where the summary has one, else
    the R_e identified from the pulse's FEA eddy loss at its smallest gap (``transient_summary.json``).
    """
    out = {}
    for c in sorted(transient_info.get("cases", []), key=lambda c: c["gap_mm"], reverse=True):
        if c.get("R_e_from_loss_ohm"):
            out[c.get("magnet", transient_info.get("magnet", "opener"))] = float(c["R_e_from_loss_ohm"])
    for magnet, m in (transient_info.get("eddy_map") or {}).items():
        if m.get("R_e_plant_ohm"):
            out[magnet] = float(m["R_e_plant_ohm"])  # the small-signal map's branch before the pulse's
    return out or None
