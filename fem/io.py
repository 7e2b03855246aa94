"""Files at the edges of the FEA stage: grid files, table netCDF/CSV, waveform CSV, transient traces."""

from __future__ import annotations

import csv
import io
import os
import tomllib

import numpy as np
import xarray as xr

from geometry.families import family, geometry_class
from lpm import strict_json
from lpm.atomic import atomic_path, write_text_atomic
from lpm.circuit import Waveform
from lpm.textfiles import TextFileError, read_text

from .grids import MAX_POINTS, Grid, GridError, make_grid
from .tables import VARIABLES

__all__ = ["read_toml", "load_grid_file", "write_tables", "read_tables", "read_plunger_table", "read_waveform",
           "WaveformError", "write_trace"]


def read_toml(path: str, label: str, error: type[Exception] = ValueError) -> dict:
    """Read the TOML file ``path`` (UTF-8, BOM stripped).

    A file that cannot be read, is not UTF-8 or does not parse raises ``error`` with one line naming
    ``label`` and the path.
    """
    try:
        return tomllib.loads(read_text(path, label))
    except TextFileError as exc:
        raise error(str(exc)) from None
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{label} {path}: not valid TOML ({exc})") from None


def load_grid_file(path: str) -> Grid:
    """Read a TOML grid file with the arrays ``gap_mm`` and ``mmf_At``."""
    raw = read_toml(path, "grid file", GridError)
    extra = sorted(set(raw) - {"gap_mm", "mmf_At", "name"})
    if extra:
        raise GridError(f"grid file {path}: unknown key {extra[0]!r} (expected gap_mm, mmf_At)")
    for k in ("gap_mm", "mmf_At"):
        if k not in raw:
            raise GridError(f"grid file {path}: missing array {k!r}")
    name = raw.get("name", os.path.splitext(os.path.basename(path))[0])
    return make_grid(str(name), raw["gap_mm"], raw["mmf_At"], where=f"grid file {path}")


def write_tables(ds: xr.Dataset, out_dir: str) -> dict:
    """Write ``fea_<magnet>.nc``, ``fea_<magnet>.csv`` and its metadata ``fea_<magnet>.csv.json``; returns the paths.

    The CSV is one plain header row (units in the column names: gap in mm, MMF in A-turns, SI otherwise) and one
    row per grid point, so that ``pandas.read_csv`` or MATLAB's ``readtable`` read it without options; what a
    CSV cannot carry (the geometry hash, the units, the grid) is in the sidecar JSON and in the netCDF.
    """
    magnet = ds.attrs["magnet"]
    nc = os.path.join(out_dir, f"fea_{magnet}.nc")
    csv_path = os.path.join(out_dir, f"fea_{magnet}.csv")
    meta_path = csv_path + ".json"
    with atomic_path(nc) as tmp:
        ds.to_netcdf(tmp, engine="h5netcdf")
    df = ds[list(VARIABLES)].to_dataframe().reset_index()
    df.insert(0, "magnet", magnet)
    with atomic_path(csv_path) as tmp, open(tmp, "w", encoding="utf-8") as fh:
        df.to_csv(fh, index=False, float_format="%.10g")
    meta = {"file": os.path.basename(csv_path), "what": f"static FEA table of the {magnet}", "magnet": magnet,
            "geometry_hash": ds.attrs["geometry_hash"], "netcdf": os.path.basename(nc),
            "units": {"gap_mm": "mm", "mmf_At": "A", **{k: u for k, (u, _) in VARIABLES.items()}},
            "layout": "one row per (gap_mm, mmf_At) point; converged = False where the Newton solve failed"}
    write_text_atomic(meta_path, strict_json.dumps(meta, indent=1) + "\n")
    return {"netcdf": nc, "csv": csv_path, "csv_metadata": meta_path}


#: The most points a table read back may have: 50 x the sweep's default limit (a 400 x 250 thesis-size grid is
#: 100 000).  A compressed netCDF of this size is a few MB on disk but gigabytes in memory; beyond it the file
#: is refused before its variables are read.
TABLE_MAX_POINTS = 50 * MAX_POINTS


class TableError(ValueError):
    """An FEA table file that is not one, or not of the magnet asked for (one line naming the file)."""


def read_tables(path: str, magnet: str | None = None) -> xr.Dataset:
    """Open a table written by :func:`write_tables` (loaded into memory) and check what it holds.

    Schema (every variable of ``fem.tables.VARIABLES`` on ``gap_mm`` x ``mmf_At``, the provenance attributes),
    the magnet named in it (``magnet``, when given), the grid's physical range, and finite flux linkage, force
    and coenergy wherever the table says a point converged. :class:`TableError` names the file and the problem.
    """
    try:
        with xr.open_dataset(path, engine="h5netcdf") as lazy:
            _check_table_schema(path, lazy, magnet)  # before the variables are read: a foreign or huge file stops here
            ds = lazy.load()
    except (OSError, ValueError) as exc:
        if isinstance(exc, TableError):
            raise
        raise TableError(f"{path}: not a readable netCDF file ({exc})") from None
    ok = ds.converged.values.astype(bool)
    for v in ("flux_linkage_Wb", "force_valve_N", "coenergy_J"):
        bad = ok & ~np.isfinite(ds[v].values)
        if bad.any():
            i, j = np.argwhere(bad)[0]
            raise TableError(f"{path}: {v} is not finite at gap {float(ds.gap_mm[i]):g} mm, "
                             f"{float(ds.mmf_At[j]):g} A-turns although the point is marked converged")
    return ds


def _check_table_schema(path: str, ds: xr.Dataset, magnet: str | None) -> None:
    """Check the variables, dims, magnet and grid of a table opened lazily (only its coordinates are read)."""
    missing = [v for v in VARIABLES if v not in ds] + [a for a in ("magnet", "geometry_hash", "geometry_json", "grid")
                                                      if a not in ds.attrs]
    if missing:
        raise TableError(f"{path}: not an FEA table of this tool (no {', '.join(missing)})")
    if any(ds[v].dims != ("gap_mm", "mmf_At") for v in VARIABLES):
        raise TableError(f"{path}: the variables are not on (gap_mm, mmf_At)")
    if magnet is not None and ds.attrs["magnet"] != magnet:
        raise TableError(f"{path}: holds the table of the {ds.attrs['magnet']}, not of the {magnet}")
    points = ds.sizes["gap_mm"] * ds.sizes["mmf_At"]
    if points > TABLE_MAX_POINTS:
        raise TableError(f"{path}: {ds.sizes['gap_mm']} x {ds.sizes['mmf_At']} points, more than the "
                         f"{TABLE_MAX_POINTS} a table of this tool can hold (sweeps stop at {MAX_POINTS} unless "
                         "lifted); not read")
    try:
        make_grid(str(ds.attrs["grid"]), [float(g) for g in ds.gap_mm.values], [float(m) for m in ds.mmf_At.values],
                  where=os.path.basename(path))
    except GridError as exc:
        raise TableError(f"{path}: {exc}") from None


def read_plunger_table(path: str, family_name: str = "plunger") -> xr.Dataset:
    """Open the table of an axisymmetric family (``fem.axisym.plunger_table``, ``fea_<name>.nc``) and check it.

    The two variables on (gap_m, current_A) with their units, the family ``family_name`` named in it, strictly
    increasing axes within the family's stoppers (the plunger's 0.25-5 mm, with a margin) and 0-100 A, finite
    values, a flux linkage that is not negative and a force that closes the gap.  :class:`TableError` names the
    file and the problem.
    """
    try:
        with xr.open_dataset(path, engine="h5netcdf") as lazy:
            want = {"flux_linkage_Wb": "Wb", "force_N": "N"}
            bad = [v for v, u in want.items() if v not in lazy or lazy[v].attrs.get("units") != u
                   or lazy[v].dims != ("gap_m", "current_A")]
            if bad or lazy.attrs.get("actuator") != family_name:
                raise TableError(f"{path}: not a {family_name} table of this tool (no {', '.join(bad) or 'actuator'} "
                                 f"as written by tables --actuator {family_name})")
            if lazy.sizes["gap_m"] * lazy.sizes["current_A"] > TABLE_MAX_POINTS:
                raise TableError(f"{path}: more than {TABLE_MAX_POINTS} points; not read")
            ds = lazy.load()
    except (OSError, ValueError) as exc:
        if isinstance(exc, TableError):
            raise
        raise TableError(f"{path}: not a readable netCDF file ({exc})") from None
    g, c = ds.gap_m.values, ds.current_A.values
    stops = geometry_class(family(family_name)).gap_range_m
    for name, a, lo, hi in (("gap_m", g, 0.8 * stops[0], 1.04 * stops[1]), ("current_A", c, 0.0, 100.0)):
        if a.size < 4 or not (np.all(np.isfinite(a)) and np.all(np.diff(a) > 0) and a[0] >= lo and a[-1] <= hi):
            raise TableError(f"{path}: the {name} axis must be at least 4 strictly increasing values in "
                             f"[{lo:g}, {hi:g}]")
    lam, F = ds.flux_linkage_Wb.values, ds.force_N.values
    if not (np.all(np.isfinite(lam)) and np.all(np.isfinite(F))):
        raise TableError(f"{path}: a flux linkage or force is not finite")
    if np.any(lam < 0) or np.any(F > 0):
        raise TableError(f"{path}: a negative flux linkage or a force that opens the gap (the force is negative)")
    return ds


class WaveformError(ValueError):
    """A waveform file that cannot be used (one line: file, row, problem)."""


#: The physical range of a waveform file: the thesis drives at most 500 V (Sec. 5.4.6), a stroke lasts
#: milliseconds.
WAVEFORM_MAX_V = 500.0
WAVEFORM_MAX_S = 0.1


def read_waveform(path: str) -> Waveform:
    """Piecewise-linear v(t) from a CSV with columns t_s, v_V (time strictly increasing)."""
    try:
        text = read_text(path, "waveform")
    except TextFileError as exc:
        raise WaveformError(str(exc)) from None
    rows = [r for r in csv.reader(io.StringIO(text, newline="")) if r and not r[0].lstrip().startswith("#")]
    if not rows or [h.strip() for h in rows[0]] != ["t_s", "v_V"]:
        raise WaveformError(f"{path}: row 1: expected the header 't_s,v_V'")
    t, v = [], []
    for n, r in enumerate(rows[1:], start=2):
        try:
            a, b = float(r[0]), float(r[1])
        except (ValueError, IndexError):
            raise WaveformError(f"{path}: row {n}: expected two numbers") from None
        if not (np.isfinite(a) and np.isfinite(b)):
            raise WaveformError(f"{path}: row {n}: not a finite number")
        if not (0.0 <= a <= WAVEFORM_MAX_S):
            raise WaveformError(f"{path}: row {n}: time {a:g} s outside [0, {WAVEFORM_MAX_S:g}] s")
        if abs(b) > WAVEFORM_MAX_V:
            raise WaveformError(f"{path}: row {n}: voltage {b:g} V beyond +-{WAVEFORM_MAX_V:g} V")
        if t and a <= t[-1]:
            raise WaveformError(f"{path}: row {n}: time {a:g} s is not increasing")
        t.append(a)
        v.append(b)
    if len(t) < 2:
        raise WaveformError(f"{path}: need at least two points")
    if t[0] != 0.0:
        raise WaveformError(f"{path}: row 2: the waveform must start at t_s = 0")
    return Waveform(np.array(t), np.array(v), end_s=t[-1], label=path)


def write_trace(path: str, columns: dict, attrs: dict) -> None:
    """Write time series ``columns`` (name -> (values, units); ``t_s`` the time axis) as netCDF, atomically.

    Written with h5netcdf's netCDF4 API, the engine xarray writes with: for a few 1-D series, importing
    xarray and building a Dataset cost ~0.8 s of a ~6 s ``transient`` run.  ``xarray.open_dataset`` reads
    the file (``t_s`` a coordinate, every variable with its ``units``, ``attrs`` global).
    """
    import h5netcdf.legacyapi as nc

    t, t_units = columns["t_s"]
    with atomic_path(path) as tmp, nc.Dataset(tmp, "w") as f:
        f.createDimension("t_s", len(t))
        for name, (values, units) in [("t_s", (t, t_units))] + [(k, v) for k, v in columns.items() if k != "t_s"]:
            var = f.createVariable(name, "f8", ("t_s",))
            var[:] = np.asarray(values, float)
            var.setncattr("units", units)
        for k, v in attrs.items():
            f.setncattr(k, v)