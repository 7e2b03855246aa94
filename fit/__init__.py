"""Fourth floor: model identification from the FEA tables.

LM fits of the LPM, lookup tables (netCDF/CSV/C header), the identified model for the controller, the
gas-shape refit, the eddy-current branch, mechanical grey-box identification, validation against force
data, the geometry calibration.
"""

import lazy_loader

#: each submodule's names exported here; a submodule is imported on the first use of one of them
#: (PEP 562 through lazy_loader), so that importing one module of the package does not import them all
_EXPORTS = {
    "calibration": [
        "CALIBRATION_POINTS", "INFORMATIONAL_POINTS", "CalibrationResult", "calibrate", "evaluate", "report_rows"
    ],
    "csvio": ["DataError", "read_csv_columns", "read_force_csv", "read_release_csv"],
    "eddy": ["compare_case", "eddy_resistance_from_loss", "fit_eddy_resistance"],
    "gas_fit": ["fit_f1"],
    "identify": [
        "CONTROL_REGION_M", "FeaTable", "Identification", "fea_force_interpolant", "fea_table", "identify_magnet"
    ],
    "io": [
        "GAS_SHAPE_KEYS", "MODEL_FILES", "ModelError", "load_identified", "load_model", "read_gas_shape",
        "read_lookup", "save_model", "write_identification", "write_lookup", "write_transient_summary"
    ],
    "lookup": ["LookupTables", "TableInterpolant", "build_lookup", "c_header_text", "invert_rows"],
    "lsq": ["LsqResult", "least_squares_fit"],
    "mechanics": ["IdentificationError", "fit_percent", "identify_mechanics"],
    "model": [
        "IdentifiedModel", "MagnetModel", "eddy_resistance_of", "identified_magnet", "lookup_gap_tables", "plant_tables"
    ],
    "saturable_fit": ["PARAM_NAMES", "FitError", "FitResult", "fit_saturable"],
    "validate": ["EXAMPLE_NAME", "compare", "error_statistics", "example_path"],
}
__getattr__, __dir__, _ = lazy_loader.attach(__name__, submodules=[], submod_attrs=_EXPORTS)

__all__ = [
    "CALIBRATION_POINTS", "INFORMATIONAL_POINTS", "CalibrationResult", "calibrate", "evaluate", "report_rows",
    "DataError", "read_csv_columns", "read_force_csv", "read_release_csv",
    "compare_case", "eddy_resistance_from_loss", "fit_eddy_resistance", "fit_f1",
    "CONTROL_REGION_M", "FeaTable", "Identification", "fea_force_interpolant", "fea_table", "identify_magnet",
    "GAS_SHAPE_KEYS", "MODEL_FILES", "ModelError", "load_identified", "load_model", "read_gas_shape",
    "read_lookup", "save_model", "write_identification", "write_lookup", "write_transient_summary",
    "LookupTables", "TableInterpolant", "build_lookup", "c_header_text", "invert_rows",
    "LsqResult", "least_squares_fit", "IdentificationError", "fit_percent", "identify_mechanics",
    "IdentifiedModel", "MagnetModel", "eddy_resistance_of", "identified_magnet", "lookup_gap_tables", "plant_tables",
    "PARAM_NAMES", "FitError", "FitResult", "fit_saturable",
    "EXAMPLE_NAME", "compare", "error_statistics", "example_path",
]
