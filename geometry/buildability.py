"""Whether a hinged cross-section could be built with the published mechanics and winding (docs/calibration.md).

Closed-form figures of a :class:`~geometry.params.MagnetGeometry` pair, used as constraints by
``calibrate --fit --buildable`` and reported by ``calibrate``:

* **armature inertia** about the pivot of the plate (x from ``armature_start_m`` to ``armature_end_m``, y from
  the armature face to its thickness, the stack depth along z), laminated steel of
  :data:`STEEL_DENSITY_KG_M3` at :data:`STACKING_FACTOR`, against what Table B.2's identified moving mass
  allows: (m - m_v) l_v^2;
* **copper fill** of one coil side: the copper cross-section N^2 rho l_mean / R the published resistance needs
  for N turns of mean length l_mean (round the root, the coil's centre line 2 clearances + the sense coil + half
  the coil height off it), over the coil side's window (window width less two clearances, times the coil
  height), at :data:`COPPER_RESISTIVITY_OHM_M` (annealed copper at 20 C);
* **stem clearance**: the stem-side (opener) magnet's outer pole edge inside the valve contact radius l_v less
  :data:`STEM_ALLOWANCE_M` (half the stem, the lash adjuster and a clearance).
"""

from __future__ import annotations

import math

from lpm.published import (
    EXCITATION_TURNS,
    LEVER_VALVE_M,
    RESISTIVITY_OHM_M,
    TABLE_B1_VALUES,
    TABLE_B2_VALUES,
    VALVE_MASS_KG,
)

from .params import Actuator, MagnetGeometry

__all__ = ["STEEL_DENSITY_KG_M3", "STACKING_FACTOR", "COPPER_RESISTIVITY_OHM_M", "STEM_ALLOWANCE_M",
           "armature_inertia", "allowed_inertia", "copper_fill", "stem_clearance", "buildability",
           "least_plate_inertia"]

#: M400-50A's density [kg/m^3] (EN 10106 conventional value for its loss class) and the stack's filling.
STEEL_DENSITY_KG_M3 = 7700.0
STACKING_FACTOR = 0.95
#: Annealed copper at 20 C [Ω m]; Table B.1's 3.0e-8 would be copper at about 210 C.
COPPER_RESISTIVITY_OHM_M = 1.72e-8
#: From the valve contact point to the nearest pole edge of the stem-side magnet [m]: a 7 mm stem's radius,
#: the lash adjuster's collar and 1 mm clearance.
STEM_ALLOWANCE_M = 5.0e-3


def armature_inertia(geom: MagnetGeometry) -> float:
    """Return the armature plate's moment of inertia about the pivot [kg m^2]."""
    r0, r1, t, d = geom.armature_start_m, geom.armature_end_m, geom.armature_thickness_m, geom.depth_m
    rho = STEEL_DENSITY_KG_M3 * STACKING_FACTOR
    return rho * d * (t * (r1 ** 3 - r0 ** 3) / 3.0 + (r1 - r0) * t ** 3 / 3.0)


def allowed_inertia() -> float:
    """Return the armature inertia about the pivot that Table B.2's identified moving mass allows [kg m^2]."""
    return (TABLE_B2_VALUES["m_kg"] - VALVE_MASS_KG) * LEVER_VALVE_M ** 2


def copper_fill(geom: MagnetGeometry, rho_ohm_m: float = COPPER_RESISTIVITY_OHM_M) -> float:
    """Return the copper fill of a coil side that gives ``geom.turns`` turns the published resistance."""
    offset = 2 * geom.clearance_m + geom.sense_height_m + geom.coil_height_m / 2
    l_mean = 2 * (geom.depth_m + geom.root_thickness_m) + 2 * math.pi * offset
    copper = geom.turns ** 2 * rho_ohm_m * l_mean / geom.resistance_ohm
    window = (geom.window_width_m - 2 * geom.clearance_m) * geom.coil_height_m
    return copper / window if window > 0 else math.inf


def stem_clearance(geom: MagnetGeometry) -> float:
    """Return how far the outer pole edge stays inside l_v less the stem allowance [m] (negative: it collides)."""
    return LEVER_VALVE_M - STEM_ALLOWANCE_M - geom.pole_edges_m[3]


def least_plate_inertia(B_max_T: float, r_end_m: float = LEVER_VALVE_M + 2e-3) -> float:
    """Return the least inertia about the pivot [kg m^2] of a uniform plate that carries the published flux.

    The plate must carry the larger magnet's saturation flux psi/N (Table B.1) at no more than ``B_max_T``
    through its cross-section t d, and reach the valve contact (``r_end_m``, from the pivot): its inertia is at
    least rho t d r_end^3 / 3.
    """
    flux = max(v["psi_Wb"] for v in TABLE_B1_VALUES.values()) / EXCITATION_TURNS
    return STEEL_DENSITY_KG_M3 * STACKING_FACTOR * flux / B_max_T * r_end_m ** 3 / 3.0


def buildability(act: Actuator) -> dict:
    """Return the buildability figures of an actuator (one armature plate; the opener on the valve-stem side)."""
    inertia = armature_inertia(act.opener)
    return {"armature_inertia_kg_m2": inertia, "allowed_inertia_kg_m2": allowed_inertia(),
            "inertia_ratio": inertia / allowed_inertia(),
            "armature_mass_kg": STEEL_DENSITY_KG_M3 * STACKING_FACTOR * act.opener.depth_m
            * act.opener.armature_thickness_m * (act.opener.armature_end_m - act.opener.armature_start_m),
            "copper_fill": {m: copper_fill(act.magnet(m)) for m in ("opener", "closer")},
            "copper_fill_table_b1_resistivity": {m: copper_fill(act.magnet(m), RESISTIVITY_OHM_M["copper"])
                                                 for m in ("opener", "closer")},
            "stem_clearance_m": stem_clearance(act.opener),
            "least_uniform_plate_inertia_kg_m2": {f"{b:g} T": least_plate_inertia(b) for b in (1.6, 2.0)}}
