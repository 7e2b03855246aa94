"""Every published number of the thesis the project uses, defined once (docs/theory.md §3, §4, §8–§11).

Section and table numbers refer to the thesis (see docs/theory.md).  SI units; a
non-SI quantity carries its unit in its name.  Physical constants (``MU0``, ``P_ATM``)
live here too, so that every floor of the project takes them from the ground.
"""

from __future__ import annotations

import math

__all__ = [
    "MU0", "NU0", "P_ATM", "MAGNETS", "STROKE_M", "HALF_STROKE_M", "LEVER_VALVE_M", "LEVER_MAGNET_M",
    "RESISTANCE_OHM", "EXCITATION_TURNS", "SENSE_TURNS", "RESISTIVITY_OHM_M", "TABLE_B1_VALUES", "TABLE_B2_VALUES",
    "VALVE_MASS_KG", "ARMATURE_INERTIA_KG_M2",
    "TABLE_B2_F1", "VALVE_AREA_M2", "DISCHARGE_COEFFICIENT", "GAS_FORCE_COEFFICIENT", "GAMMA_PER_BAR_N",
    "HEAD_VOLUME_M3", "BORE_M", "EXHAUST_VALVES_PER_CYLINDER", "TABLE_4_1_GAPS_MM", "TABLE_4_1_MMF_AT",
    "TABLE_6_1_GAPS_MM", "TABLE_6_1_MMF_AT", "SUPPLY_V", "CURRENT_LIMIT_A", "SEATING_VELOCITY_MAX_M_PER_S",
    "TRANSITION_MAX_S", "HOLD_CURRENT_A", "HOLD_BAND_A", "LANDING_GAP_M", "ENGAGE_CURRENT_A", "LANDING_TIME_S",
    "ENGAGE_VELOCITY_M_PER_S", "FLATNESS_POLES_RAD_S", "CONTROL_PERIOD_S", "POSITION_98_M", "THESIS_GAPS_MM",
    "THESIS_PULSE_V", "THESIS_PULSE_ON_S",
]

# -- physical constants ---------------------------------------------------------------------------------------
#: Vacuum permeability [H/m] (the pre-2019 exact value; the SI 2019 value differs by 5e-10 relative).
MU0 = 4e-7 * math.pi
NU0 = 1.0 / MU0
#: Standard atmosphere [Pa].
P_ATM = 101325.0

MAGNETS = ("opener", "closer")

# -- the device (docs/theory.md §3) -----------------------------------------------------------------------------------
STROKE_M = 8.00e-3
HALF_STROKE_M = STROKE_M / 2
#: Valve lever l_v: the valve stem meets the armature at this radius from the pivot [m].
LEVER_VALVE_M = 38.0e-3
#: Resultant radius l_m of the magnet force [m] (Table B.1).
LEVER_MAGNET_M = {"opener": 19.4e-3, "closer": 20.8e-3}
#: Coil resistance at 20 °C [Ω] (Table B.1).
RESISTANCE_OHM = {"opener": 0.51, "closer": 0.46}
#: Excitation (N_ec) and flux-sensing (N_fc) coil turns (Table B.1).
EXCITATION_TURNS = 50
SENSE_TURNS = 10
#: Effective resistivities of the laminated stacks and of copper [Ω m] (Table B.1; docs/theory.md §3).
RESISTIVITY_OHM_M = {"armature": 5.0e-3, "core": 2.0e-3, "copper": 3.0e-8}

#: Table B.1: saturable LPM parameters (psi [Wb], beta [m/A], kappa [m], alpha [1/A]) fitted to the thesis'
#: ANSYS data; ``lpm.saturable.TABLE_B1`` holds them as :class:`~lpm.saturable.SaturableParams`.
TABLE_B1_VALUES = {
    "opener": {"psi_Wb": 0.1354, "beta_m_per_A": 7.6801e-5, "kappa_m": 4.1042e-3, "alpha_per_A": 8.3263e-3},
    "closer": {"psi_Wb": 0.1184, "beta_m_per_A": 5.7479e-5, "kappa_m": 4.0700e-3, "alpha_per_A": 3.5562e-3},
}

#: Table B.2: grey-box identified mechanics (effective mass; docs/theory.md §12 on m_v + I_o/l_v^2);
#: ``lpm.mechanics.TABLE_B2`` holds them as :class:`~lpm.mechanics.MechParams`.
TABLE_B2_VALUES = {"m_kg": 0.116, "b_N_s_per_m": 3.390, "k_N_per_m": 117.010e3, "F_v_N": 23.402}
#: Table B.2's split of the mass: the valve's own m_v [kg] and the armature's (and torsion bar's) inertia about the
#: pivot I_o [kg m^2] (m_v + I_o/l_v^2 = 0.080 kg, not the identified 0.116 kg: docs/theory.md §12).
VALVE_MASS_KG = 0.037
ARMATURE_INERTIA_KG_M2 = 6.190e-5
#: Table B.2's gas-shape coefficients c1 [1], c2 [1/m], c3 [1/m^2] as printed (docs/theory.md §12: inconsistent).
TABLE_B2_F1 = (0.997, 31.875, -11437.5)
#: Valve face area A_v [m^2], discharge coefficient C_d and gas-force coefficient C_gf (Table B.2).
VALVE_AREA_M2 = 5.309e-4
DISCHARGE_COEFFICIENT = 0.9
GAS_FORCE_COEFFICIENT = 0.8
#: The gas amplitude gamma = C_gf P_o A_v of 1 bar [N] (4.33): the unit of the observer's gas estimate.
GAMMA_PER_BAR_N = GAS_FORCE_COEFFICIENT * 1e5 * VALVE_AREA_M2

# -- cylinder head (Table 6.3, Sec. 6.5.5; Sec. 4.1) ------------------------------------------------------------------
HEAD_VOLUME_M3 = 60.2e-6
BORE_M = 97.00e-3
#: Sec. 4.1: a four-valve head, two exhaust valves per cylinder (one actuator unit drives two valves).
EXHAUST_VALVES_PER_CYLINDER = 2

# -- grids (docs/theory.md §4) ----------------------------------------------------------------------------------------
#: Table 4.1: the FEA grid, 20 gaps x 20 MMFs.
TABLE_4_1_GAPS_MM = (0.02, 0.03, 0.05, 0.07, 0.10, 0.13, 0.20, 0.33, 0.49, 0.66, 0.99, 1.32, 1.98, 2.63, 3.29,
                     3.95, 4.61, 5.27, 6.58, 8.00)
TABLE_4_1_MMF_AT = (10, 25, 50, 100, 200, 300, 400, 500, 600, 800, 1000, 1250, 1500, 1750, 2000, 2250, 2500,
                    3000, 3750, 5000)
#: Table 6.1: the force-measurement grid, 45 gaps x 19 MMFs.
TABLE_6_1_GAPS_MM = (0.02, 0.03, 0.04, 0.05, 0.08, 0.10, 0.12, 0.14, 0.16, 0.18, 0.20, 0.22, 0.24, 0.28, 0.30,
                     0.32, 0.34, 0.36, 0.38, 0.40, 0.42, 0.44, 0.46, 0.50, 0.55, 0.60, 0.65, 0.70, 0.75, 0.80,
                     0.85, 0.90, 0.95, 1.00, 1.25, 1.50, 1.75, 2.00, 2.50, 3.00, 3.50, 4.00, 4.50, 5.00, 6.00)
TABLE_6_1_MMF_AT = (50, 100, 150, 200, 250, 300, 350, 400, 450, 500, 600, 700, 800, 900, 1000, 1250, 1500, 1750,
                    2000)

# -- transient test (Sec. 4.3.2, 7.2.2; docs/theory.md §5) ------------------------------------------------------------
THESIS_GAPS_MM = (0.50, 0.75, 1.00, 1.50, 2.00)
THESIS_PULSE_V = 42.0
THESIS_PULSE_ON_S = 1.74e-3

# -- constraints and controller (Sec. 1.3, 5.2, Ch. 5; docs/theory.md §10) --------------------------------------------
SUPPLY_V = 42.0
CURRENT_LIMIT_A = 40.0
SEATING_VELOCITY_MAX_M_PER_S = 0.1
TRANSITION_MAX_S = 4.5e-3
HOLD_CURRENT_A = 4.0
HOLD_BAND_A = 0.1
#: x_lc: landing control engages at this gap [m].
LANDING_GAP_M = 1.5e-3
#: Landing-start currents [A], reference durations t_f [s] and initial velocities [m/s] (Sec. 5.5).
ENGAGE_CURRENT_A = {"opener": 5.5, "closer": 7.0}
LANDING_TIME_S = {"opener": 2.35e-3, "closer": 2.60e-3}
ENGAGE_VELOCITY_M_PER_S = {"opener": 2.58, "closer": 2.34}
FLATNESS_POLES_RAD_S = (-10000.0, -10000.0, -1500.0)
#: Controller sample period (50 kHz).
CONTROL_PERIOD_S = 20e-6
#: 98 % of the half stroke: the 98 %-98 % transition is timed from -3.84 to +3.84 mm.
POSITION_98_M = 3.84e-3
