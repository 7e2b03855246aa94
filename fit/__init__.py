"""Fourth floor: model identification from the FEA tables.

LM fits of the LPM, lookup tables (netCDF/CSV/C header), the identified model for the controller, the
gas-shape refit, the eddy-current branch, mechanical grey-box identification, validation against force
data, the geometry calibration.
"""

from .calibration import CALIBRATION_POINTS, INFORMATIONAL_POINTS, CalibrationResult, calibrate, evaluate, report_rows
from .csvio import DataError, read_csv_columns, read_force_csv, read_release_csv
from .eddy import compare_case, eddy_resistance_from_loss, fit_eddy_resistance
from .gas_fit import fit_f1
from .identify import (
    CONTROL_REGION_M,
    FeaTable,
    Identification,
    fea_force_interpolant,
    fea_table,
    identify_magnet,
)
from .io import (
    MODEL_FILES,
    ModelError,
    load_identified,
    load_model,
    read_lookup,
    save_model,
    write_identification,
    write_lookup,
    write_transient_summary,
)
from .lookup import LookupTables, TableInterpolant, build_lookup, c_header_text, invert_rows
from .lsq import LsqResult, least_squares_fit
from .mechanics import IdentificationError, fit_percent, identify_mechanics
from .model import IdentifiedModel, MagnetModel, eddy_resistance_of, identified_magnet, lookup_gap_tables, plant_tables
from .saturable_fit import PARAM_NAMES, FitError, FitResult, fit_saturable
from .validate import EXAMPLE_NAME, compare, error_statistics, example_path

__all__ = [
    "CALIBRATION_POINTS", "INFORMATIONAL_POINTS", "CalibrationResult", "calibrate", "evaluate", "report_rows",
    "DataError", "read_csv_columns", "read_force_csv", "read_release_csv",
    "compare_case", "eddy_resistance_from_loss", "fit_eddy_resistance", "fit_f1",
    "CONTROL_REGION_M", "FeaTable", "Identification", "fea_force_interpolant", "fea_table", "identify_magnet",
    "MODEL_FILES", "ModelError", "load_identified", "load_model", "read_lookup", "save_model",
    "write_identification", "write_lookup", "write_transient_summary",
    "LookupTables", "TableInterpolant", "build_lookup", "c_header_text", "invert_rows",
    "LsqResult", "least_squares_fit", "IdentificationError", "fit_percent", "identify_mechanics",
    "IdentifiedModel", "MagnetModel", "eddy_resistance_of", "identified_magnet", "lookup_gap_tables", "plant_tables",
    "PARAM_NAMES", "FitError", "FitResult", "fit_saturable",
    "EXAMPLE_NAME", "compare", "error_statistics", "example_path",
]
