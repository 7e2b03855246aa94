"""Fifth floor: the controller simulation on the identified model.

Plant, H-bridge, sensors, observer, feedforward, landing laws, the Fig. 5.2 mode machine, statistics
and the Sec. 5.4.6 study.

Takes values (``fit.model.IdentifiedModel``); never opens a file.
"""

from .config import CLOSER_SETTINGS, CONTROLLERS, OPENER_SETTINGS, SENSING, MagnetSettings, SimConfig
from .cycle import CycleSimulation, simulate_cycles
from .feedforward import current_for_force, energy_excess, feedforward_current
from .figures import impact_histograms, phase_plane, simulation_figures, traces
from .flatness import (
    Reference,
    control_voltage,
    flat_current,
    flat_states,
    force_derivatives,
    gains,
    optimise_reference,
    quintic,
)
from .hbridge import clip_to_supply, current_limit, diode_block, hold_voltage
from .landing import (
    CorrectedReference,
    FlatnessLanding,
    LTILanding,
    PILanding,
    ProfileLanding,
    landing_law,
    nominal_references,
)
from .models import LEVER_CONVENTIONS, ControlMagnets, control_magnets
from .observer import Observer
from .plant import STATE_NAMES, MagnetChannel, Plant, PlantRecord, plant_record, rhs
from .sensors import PositionTable, Sensors, lpm_gap, quantise
from .simulation import pressure_sequence, run_simulation
from .stats import summarise
from .study import THESIS_5_4_6, land_from, thesis_comparison

__all__ = [
    "CLOSER_SETTINGS", "CONTROLLERS", "OPENER_SETTINGS", "SENSING", "MagnetSettings", "SimConfig",
    "CycleSimulation", "simulate_cycles", "current_for_force", "energy_excess", "feedforward_current",
    "impact_histograms", "phase_plane", "simulation_figures", "traces",
    "Reference", "control_voltage", "flat_current", "flat_states", "force_derivatives", "gains",
    "optimise_reference", "quintic", "clip_to_supply", "current_limit", "diode_block", "hold_voltage",
    "CorrectedReference", "FlatnessLanding", "ProfileLanding", "LTILanding", "PILanding", "landing_law",
    "nominal_references",
    "LEVER_CONVENTIONS", "ControlMagnets", "control_magnets", "Observer",
    "STATE_NAMES", "MagnetChannel", "Plant", "PlantRecord", "plant_record", "rhs",
    "PositionTable", "Sensors", "lpm_gap", "quantise", "pressure_sequence", "run_simulation", "summarise",
    "THESIS_5_4_6", "land_from", "thesis_comparison",
]
