"""Ground floor: the lumped-parameter models, every published constant, and the shared numerics.

Imports nothing else of the project; every other floor may import it.
"""

import lazy_loader

#: each submodule's names exported here; a submodule is imported on the first use of one of them
#: (PEP 562 through lazy_loader), so that importing one module of the package does not import them all
_EXPORTS = {
    "atomic": ["atomic_path", "publish", "save_figure", "write_bytes_atomic", "write_text_atomic"],
    "circuit": [
        "CircuitCurve", "Waveform", "constant_waveform", "lpm_curve", "peaks", "simulate_circuit", "thesis_waveform"
    ],
    "gas": ["GasParams", "blowdown_opening", "curtain_area", "cylinder_volume", "f1", "mass_flow"],
    "magnets": ["GapTables", "SaturableMagnet", "TableMagnet", "coenergy_rows"],
    "mechanics": ["TABLE_B2", "MechParams", "free_response"],
    "numerics": ["bilinear", "bilinear_cell", "bisect", "linear", "linear_cell", "log_gap_index"],
    "saturable": ["TABLE_B1", "SaturableParams", "coenergy", "dlambda_di", "dlambda_dx", "flux_linkage", "force"],
    "textfiles": ["TEXT_INPUT_MAX_BYTES", "TextFileError", "read_text"],
}
__getattr__, __dir__, _ = lazy_loader.attach(__name__, submodules=["published"], submod_attrs=_EXPORTS)

__all__ = [
    "published", "atomic_path", "publish", "save_figure", "write_bytes_atomic", "write_text_atomic",
    "CircuitCurve", "Waveform", "constant_waveform", "lpm_curve", "peaks", "simulate_circuit", "thesis_waveform",
    "GasParams", "blowdown_opening", "curtain_area", "cylinder_volume", "f1", "mass_flow",
    "GapTables", "SaturableMagnet", "TableMagnet", "coenergy_rows",
    "TABLE_B2", "MechParams", "free_response",
    "bilinear", "bilinear_cell", "bisect", "linear", "linear_cell", "log_gap_index",
    "TEXT_INPUT_MAX_BYTES", "TextFileError", "read_text",
    "TABLE_B1", "SaturableParams", "coenergy", "dlambda_di", "dlambda_dx", "flux_linkage", "force",
]
