"""The magnet models of a simulation: plant, controller, position sensor and observer force, per magnet.

Without an identified model, plant and controller are the published saturable LPM (Table B.1) and
the position comes from its closed-form inverse.  With one (``fit.model.IdentifiedModel``), the
plant is the FEA tables (hybrid LPM-FEA plant), the controller the identified LPM, the position
the exported position table, the observer's force the identified lookup table — model-plant
mismatch as in the thesis.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from fit.model import IdentifiedModel, lookup_gap_tables
from lpm.forms import magnet_for
from lpm.gas import TESTBENCH_F1, GasParams
from lpm.magnets import SaturableMagnet, TableMagnet
from lpm.mechanics import TABLE_B2, MechParams
from lpm.published import LEVER_MAGNET_M, LEVER_VALVE_M, MAGNETS, RESISTANCE_OHM
from lpm.saturable import TABLE_B1

from .config import LEVER_CONVENTIONS
from .sensors import PositionTable

__all__ = ["ControlMagnets", "control_magnets", "LEVER_CONVENTIONS", "PlantModel", "ControllerModel"]


@dataclass(frozen=True)
class PlantModel:
    """The simulated actuator: what the plant is, which the controller never reads (only its sensors do).

    Attributes
    ----------
    magnets : dict
        Per magnet the plant's model (``lpm.magnets``: FEA tables or an LPM).
    mech : MechParams
        The plant's mechanics.
    gas : GasParams
        Cylinder, valve and engine speed of the blowdown.
    eddy_R_ohm : dict or None
        Per magnet the eddy-current branch [Ω] (None or 0: none).
    supply_scale : float
        The bridge's actual supply over the one the controller assumes (a sag it does not know: < 1).
    restitution : float
        Coefficient of restitution of the stops (0: plastic).
    cycle_mechanics : callable or None
        ``cycle_mechanics(n)``: the plant's mechanics of cycle n (per-cycle spread), else ``mech`` throughout.
    flux_sensor_gain : float
        The flux integrators' actual gain over their nominal one (an RC tolerance the controller does not know).
    """

    magnets: dict
    mech: MechParams = TABLE_B2
    gas: GasParams = field(default_factory=GasParams)
    eddy_R_ohm: dict | None = None
    supply_scale: float = 1.0
    restitution: float = 0.0
    cycle_mechanics: Callable[[int], MechParams] | None = None
    flux_sensor_gain: float = 1.0


@dataclass(frozen=True)
class ControllerModel:
    """What the controller knows of the actuator: its own model, never the plant's (docs/theory.md §8).

    Attributes
    ----------
    magnets : dict
        Per magnet the controller's LPM (any form of ``lpm.forms``).
    mech : MechParams
        Its mechanics (the nominal; the closed-loop spring estimate moves the controller's copy).
    positions : dict
        Per magnet the flux-based position table (absent: the LPM's inverse).
    observer_forces : dict
        Per magnet the observer's and feedforward's force table (absent: the LPM).
    gas_shape : tuple
        The observer's gas-force shape f1 (c1, c2 [1/m], c3 [1/m^2]).
    eddy_R_ohm : dict or None
        Per magnet the eddy branch it removes from the Hall reading [Ω] (None: none).
    gas : GasParams or None
        Its (nominal) gas model, whose blowdown the opening's landing follows (None: the shape f1 alone).
    nominal : dict or None
        Per magnet the nominal SLSQP reference (None: optimised from the above when the simulation starts).
    """

    magnets: dict
    mech: MechParams = TABLE_B2
    positions: dict = field(default_factory=dict)
    observer_forces: dict = field(default_factory=dict)
    gas_shape: tuple = TESTBENCH_F1
    eddy_R_ohm: dict | None = None
    nominal: dict | None = None
    gas: GasParams | None = None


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
