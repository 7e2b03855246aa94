"""The magnet models of a simulation: plant, controller, position sensor and observer force, per magnet.

Without an identified model, plant and controller are the published saturable LPM (Table B.1) and
the position comes from its closed-form inverse.  With one (``fit.model.IdentifiedModel``), the
plant is the FEA tables (hybrid LPM-FEA plant), the controller the identified LPM, the position
the exported position table, the observer's force the identified lookup table — model-plant
mismatch as in the thesis.
"""

from __future__ import annotations

from dataclasses import dataclass

from fit.model import IdentifiedModel, lookup_gap_tables
from lpm.forms import magnet_for
from lpm.magnets import SaturableMagnet, TableMagnet
from lpm.published import LEVER_MAGNET_M, LEVER_VALVE_M, MAGNETS, RESISTANCE_OHM
from lpm.saturable import TABLE_B1

from .sensors import PositionTable

__all__ = ["ControlMagnets", "control_magnets", "LEVER_CONVENTIONS"]

LEVER_CONVENTIONS = ("energy", "thesis")


@dataclass(frozen=True)
class ControlMagnets:
    """Per magnet (dicts keyed by name) what the simulation's plant and controller use.

    Attributes
    ----------
    plant, ctrl : dict
        The plant's magnet models and the controller's LPMs.
    positions, observer_forces : dict
        The position tables and the observer's force tables (empty: the LPM's).
    f1 : tuple or None
        The observer's gas shape from the identification (None: the controller's default).
    eddy_R_ohm : dict or None
        The plant's identified eddy-current branch.
    description : str
        What plant and controller are (recorded in ``config.model``).
    ctrl_eddy_R_ohm : dict or None
        The eddy branch the controller believes in (its own identification's).
    """

    plant: dict
    ctrl: dict
    positions: dict
    observer_forces: dict
    f1: tuple | None
    eddy_R_ohm: dict | None
    description: str
    ctrl_eddy_R_ohm: dict | None = None


def _lever(name: str, convention: str) -> float:
    if convention not in LEVER_CONVENTIONS:
        raise ValueError(f"lever convention {convention!r}: choose 'energy' or 'thesis'")
    return LEVER_MAGNET_M[name] / LEVER_VALVE_M if convention == "thesis" else 1.0


def control_magnets(model: IdentifiedModel | None, lever_convention: str = "energy",
                    controller_model: IdentifiedModel | None = None) -> ControlMagnets:
    """Build the simulation's magnets for ``model`` (None: the published LPM).

    ``controller_model``: the controller (its LPM, position table, observer force table, gas shape and
    eddy branch) from a *different* identification than the plant (real model mismatch); default the
    plant's own.  ``lever_convention="thesis"`` multiplies every magnet force the mechanics sees by
    l_m/l_v as the thesis' (4.19)-(4.20) do; docs/theory.md §3/§12: energy-inconsistent by that factor, offered
    only to reproduce the thesis.
    """
    levers = {m: _lever(m, lever_convention) for m in MAGNETS}
    suffix = "; thesis lever convention (magnet forces x l_m/l_v)" if lever_convention == "thesis" else ""
    if model is None:
        mags = {m: SaturableMagnet(TABLE_B1[m], RESISTANCE_OHM[m], levers[m]) for m in MAGNETS}
        return ControlMagnets(mags, mags, {}, {}, None, None,
                              "published Table B.1 LPM as plant and controller model" + suffix)
    cm = controller_model or model
    plant, ctrl, pos, obs = {}, {}, {}, {}
    for m in MAGNETS:
        mm, cc = model.magnet(m), cm.magnet(m)
        plant[m] = TableMagnet(mm.plant, mm.resistance_ohm, mm.end_winding_H, levers[m])
        R = cc.resistance_ohm
        ctrl[m] = magnet_for(cc.params, R, levers[m])
        pos[m] = PositionTable(cc.lookup)
        obs[m] = TableMagnet(lookup_gap_tables(cc.lookup), R, 0.0, levers[m])
    ctrl_from = "" if controller_model is None else f" identified from {cm.source}"
    desc = f"FEA tables of {model.source} as plant, identified LPM{ctrl_from} as controller model" + suffix
    return ControlMagnets(plant, ctrl, pos, obs, cm.f1, model.eddy_R_ohm, desc, cm.eddy_R_ohm)
