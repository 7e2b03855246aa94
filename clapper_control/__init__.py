"""Fifth floor: the controller simulation on the identified model.

Plant, H-bridge, sensors, observer, feedforward, landing laws, the Fig. 5.2 mode machine, statistics
and the Sec. 5.4.6 study.

Takes values (``fit.model.IdentifiedModel``); never opens a file.
"""

import lazy_loader

#: each submodule's names exported here; a submodule is imported on the first use of one of them
#: (PEP 562 through lazy_loader), so that importing one module of the package does not import them all
_EXPORTS = {
    "config": [
        "CLOSER_SETTINGS", "CONTROLLERS", "OPENER_SETTINGS", "SENSING", "MagnetSettings", "SimConfig",
        "LEVER_CONVENTIONS",
    ],
    "cycle": ["CycleSimulation"],
    "feedforward": ["current_for_force", "energy_excess", "feedforward_current"],
    "figures": ["impact_histograms", "phase_plane", "simulation_figures", "traces"],
    "flatness": [
        "Reference", "control_voltage", "flat_current", "flat_states", "force_derivatives", "gains",
        "optimise_reference", "quintic"
    ],
    "hbridge": ["clip_to_supply", "current_limit", "diode_block", "hold_voltage"],
    "landing": [
        "CorrectedReference", "FlatnessLanding", "LTILanding", "PILanding", "ProfileLanding", "landing_law",
        "nominal_references"
    ],
    "models": ["ControlMagnets", "control_magnets"],
    "observer": ["Observer"],
    "plant": ["STATE_NAMES", "MagnetChannel", "Plant", "PlantRecord", "plant_record", "rhs"],
    "sensors": ["PositionTable", "Sensors", "lpm_gap", "quantise"],
    "simulation": ["pressure_sequence", "run_simulation", "simulate_cycles"],
    "stats": ["summarise"],
    "study": ["THESIS_5_4_6", "land_from", "thesis_comparison"],
}
__getattr__, __dir__, _ = lazy_loader.attach(__name__, submodules=[], submod_attrs=_EXPORTS)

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
