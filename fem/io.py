"""Files at the edges of the FEA stage: grid files, table netCDF/CSV, waveform CSV, transient traces."""

from __future__ import annotations

import csv
import os

import numpy as np
import tomllib

from lpm.atomic import atomic_path
from lpm.circuit import Waveform

from .grids import Grid, GridError, make_grid
from .tables import VARIABLES

__all__ = ["read_toml", "load_grid_file", "write_tables", "read_tables", "read_waveform", "WaveformError",
           "write_trace"]


def read_toml(path: str, label: str, error=ValueError) -> dict:
    """Read the TOML file ``path``; a file that cannot be read or parsed raises ``error`` (one line, ``label``)."""
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except OSError as exc:
        raise error(f"{label} {path}: cannot read ({exc.strerror})") from None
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


def write_tables(ds, out_dir: str) -> dict:
    """Write ``fea_<magnet>.nc`` and ``fea_<magnet>.csv`` atomically; returns the paths."""
    magnet = ds.attrs["magnet"]
    nc = os.path.join(out_dir, f"fea_{magnet}.nc")
    csv_path = os.path.join(out_dir, f"fea_{magnet}.csv")
    with atomic_path(nc) as tmp:
        ds.to_netcdf(tmp, engine="h5netcdf")
    df = ds[list(VARIABLES)].to_dataframe().reset_index()
    df.insert(0, "magnet", magnet)
    with atomic_path(csv_path) as tmp, open(tmp, "w", encoding="utf-8") as fh:
        fh.write(f"# static FEA table of the {magnet}; geometry hash {ds.attrs['geometry_hash']}; "
                 "units in the column names (gap in mm, MMF in A-turns, SI otherwise)\n")
        df.to_csv(fh, index=False, float_format="%.10g")
    return {"netcdf": nc, "csv": csv_path}


def read_tables(path: str):
    """Open a table written by :func:`write_tables` (loaded into memory)."""
    import xarray as xr

    with xr.open_dataset(path, engine="h5netcdf") as ds:
        return ds.load()


class WaveformError(ValueError):
    """A waveform file that cannot be used (one line: file, row, problem)."""


def read_waveform(path) -> Waveform:
    """Piecewise-linear v(t) from a CSV with columns t_s, v_V (time strictly increasing)."""
    try:
        with open(path, newline="") as fh:
            rows = [r for r in csv.reader(fh) if r and not r[0].lstrip().startswith("#")]
    except OSError as exc:
        raise WaveformError(f"{path}: cannot read ({exc.strerror})") from None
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
    """Write time series ``columns`` (name -> (values, units); ``t_s`` the time axis) as netCDF, atomically."""
    import xarray as xr

    t, t_units = columns["t_s"]
    ds = xr.Dataset({k: ("t_s", np.asarray(v), {"units": u}) for k, (v, u) in columns.items() if k != "t_s"},
                    coords={"t_s": ("t_s", np.asarray(t), {"units": t_units})}, attrs=attrs)
    with atomic_path(path) as tmp:
        ds.to_netcdf(tmp, engine="h5netcdf")
