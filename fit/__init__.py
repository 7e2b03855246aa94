"""Model identification: LM fits of the saturable LPM, lookup tables (netCDF/CSV/C header),
mechanical grey-box ID, validation against force data."""

from .lookup import LookupTables, TableInterpolant, build_lookup, write_lookup
from .mechanics import MechParams, TABLE_B2, identify_mechanics, read_release_csv
from .saturable_fit import FitError, FitResult, fit_saturable
from .validate import DataError, read_force_csv

__all__ = ["LookupTables", "TableInterpolant", "build_lookup", "write_lookup", "MechParams", "TABLE_B2",
           "identify_mechanics", "read_release_csv", "FitError", "FitResult", "fit_saturable", "DataError",
           "read_force_csv"]
