"""Ground floor: the lumped-parameter models, every published constant, and the shared numerics.

Imports nothing else of the project; every other floor may import it.
"""

from . import published
from .atomic import atomic_path, publish, save_figure, write_bytes_atomic, write_text_atomic
from .circuit import CircuitCurve, Waveform, constant_waveform, lpm_curve, peaks, simulate_circuit, thesis_waveform
from .gas import GasParams, blowdown_opening, curtain_area, cylinder_volume, f1, mass_flow
from .magnets import GapTables, SaturableMagnet, TableMagnet, coenergy_rows
from .mechanics import TABLE_B2, MechParams, free_response
from .numerics import bilinear, bilinear_cell, bisect, linear, linear_cell, log_gap_index
from .saturable import TABLE_B1, SaturableParams, coenergy, dlambda_di, dlambda_dx, flux_linkage, force
from .textfiles import TextFileError, read_text

__all__ = [
    "published", "atomic_path", "publish", "save_figure", "write_bytes_atomic", "write_text_atomic",
    "CircuitCurve", "Waveform", "constant_waveform", "lpm_curve", "peaks", "simulate_circuit", "thesis_waveform",
    "GasParams", "blowdown_opening", "curtain_area", "cylinder_volume", "f1", "mass_flow",
    "GapTables", "SaturableMagnet", "TableMagnet", "coenergy_rows",
    "TABLE_B2", "MechParams", "free_response",
    "bilinear", "bilinear_cell", "bisect", "linear", "linear_cell", "log_gap_index",
    "TextFileError", "read_text",
    "TABLE_B1", "SaturableParams", "coenergy", "dlambda_di", "dlambda_dx", "flux_linkage", "force",
]
