"""Files at the edges of the identification stage.

* :func:`write_identification`: ``lpm_<magnet>.json``, ``lookup_<magnet>.nc``/``.csv``,
  ``fluxdat_<magnet>.h`` and the residual map of one magnet;
* :func:`read_lookup`: the lookup tables back from ``lookup_<magnet>.nc``;
* :func:`save_model` / :func:`load_model`: the :class:`~fit.model.IdentifiedModel` of a
  directory (``lookup_*.nc``, ``lpm_*.json``, optional ``fea_*.nc``, ``gas_f1.json`` and
  ``transient_summary.json``);
* :func:`load_identified`: the recommended LPM parameters of a directory, or Table B.1.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os

import numpy as np

from fem.io import TableError, read_tables
from lpm import strict_json
from lpm.atomic import atomic_path, save_figure, write_text_atomic
from lpm.forms import form_of, params_from
from lpm.published import MAGNETS
from lpm.saturable import TABLE_B1, SaturableParams
from lpm.textfiles import read_text

from .figures import fit_residuals
from .identify import FeaTable, Identification, fea_table
from .lookup import LookupTables, axis_units, c_header_text
from .model import IdentifiedModel, eddy_resistance_of, hysteresis_of, identified_magnet

__all__ = ["ModelError", "write_identification", "write_lookup", "read_lookup", "save_model", "load_model",
           "load_identified", "write_transient_summary", "read_eddy_resistance", "read_gas_shape", "MODEL_FILES",
           "GAS_SHAPE_KEYS", "PLUNGER_TRANSIENT_FILE", "transient_file", "PLUNGER_EDDY_GAP_M",
           "plunger_transient_document", "read_plunger_eddy_resistance"]

#: The files a model directory must have (``fea_*.nc``, ``gas_f1.json``, ``transient_summary.json`` are optional).
MODEL_FILES = ("lookup_opener.nc", "lookup_closer.nc", "lpm_opener.json", "lpm_closer.json")
#: The coefficients of ``gas_f1.json`` (:func:`lpm.gas.f1`), in order.
GAS_SHAPE_KEYS = ("c1", "c2_per_m", "c3_per_m2")


class ModelError(ValueError):
    """A model directory that cannot be used (one line)."""


def write_lookup(lt: LookupTables, out_dir: str, float32: bool = False) -> dict:
    """``lookup_<magnet>.nc`` (units attributes), the CSVs and ``fluxdat_<magnet>.h``, each atomically.

    ``float32``: the C header stores its tables as ``float`` (``fit.lookup.c_header_text``).
    """
    import xarray as xr

    ds = xr.Dataset()
    for name, (a0, x0, a1, x1, v, units) in lt.tables().items():
        d0, d1 = f"{name}_{a0}", f"{name}_{a1}"
        ds[name] = xr.DataArray(v, dims=(d0, d1), attrs={"units": units})
        ds.coords[d0] = (d0, x0, {"units": axis_units(a0)})
        ds.coords[d1] = (d1, x1, {"units": axis_units(a1)})
    for name, vals in (("position_lam_lo", lt.pos_lam_lo), ("position_lam_hi", lt.pos_lam_hi)):
        ds[name] = xr.DataArray(vals, dims=("position_gap_current_A",), attrs={
            "units": "Wb", "description": "sensed flux at the largest (lo) / smallest (hi) gap of the position table: "
                                          "relative_sense_flux = (lambda - lo) / (hi - lo), lo/hi linear in current"})
    ds.attrs.update({"magnet": lt.magnet, "source": lt.source, "interpolation":
                     "monotone PCHIP (current, then gap) of the source table, sampled on regular grids; "
                     "lookups bilinear, clamped at the grid edges; gap = valve gap to the poles",
                     "gap_spacing": "log", "gap_offset_m": lt.gap_offset_m,
                     "gap_axis": "uniform in ln(gap + gap_offset_m); gap_offset_m is the seat's residual gap"})
    stem = os.path.join(out_dir, f"lookup_{lt.magnet}")
    paths = {"netcdf": stem + ".nc", "c_header": os.path.join(out_dir, f"fluxdat_{lt.magnet}.h")}
    with atomic_path(paths["netcdf"]) as tmp:
        ds.to_netcdf(tmp, engine="h5netcdf")
    csvs = {}
    for name, (a0, x0, a1, x1, v, units) in lt.tables().items():
        csvs[name] = path = f"{stem}_{name}.csv"
        write_text_atomic(path, wide_csv_text(a0, x0, a1, x1, v, f"{name}_{units}"))
    csvs["position_bounds"] = path = f"{stem}_position_bounds.csv"
    write_text_atomic(path, "current_A,position_lam_lo_Wb,position_lam_hi_Wb\n" + "".join(
        f"{c:.10g},{lo:.10g},{hi:.10g}\n" for c, lo, hi in zip(lt.pos_cur, lt.pos_lam_lo, lt.pos_lam_hi, strict=True)))
    meta = {"what": f"lookup tables of the {lt.magnet}", "magnet": lt.magnet, "source": lt.source,
            "netcdf": os.path.basename(paths["netcdf"]), "gap_spacing": "log", "gap_offset_m": lt.gap_offset_m,
            "layout": "wide: the first column is the table's first axis (its name and unit in the header), every "
                      "other column one value of the second axis (named AXIS=VALUE); the cells are the table "
                      "(unit in the first header cell after the axis: TABLE_UNIT)",
            "tables": {name: {"file": os.path.basename(csvs[name]), "axis0": a0, "axis1": a1, "units": units}
                       for name, (a0, _, a1, _, _, units) in lt.tables().items()},
            "position_bounds": {"file": os.path.basename(csvs["position_bounds"]),
                                "meaning": "relative_sense_flux = (lambda - lo) / (hi - lo), lo/hi linear in current"}}
    paths["csv"] = csvs
    paths["csv_metadata"] = stem + ".csv.json"
    write_text_atomic(paths["csv_metadata"], strict_json.dumps(meta, indent=1) + "\n")
    write_text_atomic(paths["c_header"], c_header_text(lt, float32))
    return paths


def wide_csv_text(axis0: str, x0: np.ndarray, axis1: str, x1: np.ndarray, values: np.ndarray, cell: str) -> str:
    """One 2-D table as plain CSV: a header row, then one row per ``x0`` value (first column) across ``x1``.

    The header is ``axis0,axis1=v1,axis1=v2,...`` with ``cell`` (the table's name and unit) noted in the first
    cell as ``axis0|cell``, so the file reads with ``pandas.read_csv`` and ``numpy.genfromtxt(delimiter=",")``
    without further options, and the values of ``x1`` stay in the header.
    """
    head = [f"{axis0}|{cell}"] + [f"{axis1}={b:.10g}" for b in np.asarray(x1, float).tolist()]
    rows = [",".join(head)]
    for a, row in zip(np.asarray(x0, float).tolist(), np.asarray(values, float).tolist(), strict=True):
        rows.append(f"{a:.10g}," + ",".join(f"{b:.10g}" for b in row))
    return "\n".join(rows) + "\n"


def write_identification(ident: Identification, table: FeaTable, out_dir: str, float32: bool = False) -> dict:
    """All files of one magnet's identification; returns the document with its ``lookup.files``.

    ``float32``: the C header's tables as ``float``.
    """
    files = write_lookup(ident.lookup, out_dir, float32)
    png = os.path.join(out_dir, f"lpm_{ident.magnet}_residuals.png")
    save_figure(fit_residuals(table, ident.forms, ident.selected), png)
    files["residual_plot"] = png
    doc = json.loads(json.dumps(ident.document))
    doc["lookup"] = {"files": dict(files), **doc["lookup"]}
    path = os.path.join(out_dir, f"lpm_{ident.magnet}.json")
    write_text_atomic(path, strict_json.dumps(doc, indent=1))
    doc["lookup"]["files"]["lpm_json"] = path
    return doc


def read_lookup(path: str) -> LookupTables:
    """Read the :class:`~fit.lookup.LookupTables` of a ``lookup_<magnet>.nc`` (as :func:`write_lookup` wrote it)."""
    import xarray as xr

    with xr.open_dataset(path, engine="h5netcdf") as ds:
        if "position_lam_lo" not in ds:
            raise ValueError(f"{os.path.basename(path)} has the old position table; rerun pipeline.py fit")
        if ds.attrs.get("gap_spacing") != "log":
            raise ValueError(f"{os.path.basename(path)} has the old uniform gap axis; rerun pipeline.py fit")

        def v(name: str):
            return ds[name].values.copy()

        return LookupTables(
            magnet=str(ds.attrs["magnet"]), gap=v("flux_linkage_gap_m"), cur=v("flux_linkage_current_A"),
            lam_grid=v("current_flux_linkage_Wb"), pos_cur=v("position_gap_current_A"),
            pos_r=v("position_gap_relative_sense_flux"), lam=v("flux_linkage"), force=v("force_valve"),
            current=v("current"), position=v("position_gap"), source=str(ds.attrs.get("source", path)),
            pos_lam_lo=v("position_lam_lo"), pos_lam_hi=v("position_lam_hi"),
            gap_offset_m=float(ds.attrs.get("gap_offset_m", 0.0)))


def write_transient_summary(path: str, info: dict) -> None:
    """Write the run's transient-stage summary (its eddy-current branch is read back by :func:`load_model`)."""
    write_text_atomic(path, strict_json.dumps(info, indent=1, default=float))


def read_eddy_resistance(directory: str) -> dict | None:
    """Per magnet the plant's eddy branch R_e (``transient_summary.json``, :func:`fit.model.eddy_resistance_of`).

    :class:`ModelError` if the file is not a summary or a resistance is not a positive finite number.
    """
    return _read_summary(directory)[0]


def _read_summary(directory: str) -> tuple[dict | None, dict | None]:
    """Return the eddy branches and the hysteresis curves of ``transient_summary.json`` (None, None: no file)."""
    p = os.path.join(directory, "transient_summary.json")
    if not os.path.exists(p):
        return None, None
    try:
        doc = json.loads(read_text(p, "transient summary"))
        if not isinstance(doc, dict):
            raise TypeError("a JSON object was expected")
        eddy, hyst = eddy_resistance_of(doc), hysteresis_of(doc)
    except (OSError, ValueError, TypeError, KeyError, AttributeError) as exc:
        raise ModelError(f"{p}: not a transient summary ({exc})") from None
    for m, r in (eddy or {}).items():
        if not (math.isfinite(r) and r > 0.0):
            raise ModelError(f"{p}: the {m}'s eddy resistance is {r!r} ohm, not a positive finite number")
    return eddy, hyst


def transient_file(name: str) -> str:
    """Return the transient summary's file name of axisymmetric family ``name`` (``transient_<name>.json``)."""
    return f"transient_{name}.json"


#: The file the plunger's transient stage writes (``transient --actuator plunger``, ``run --actuator plunger``).
PLUNGER_TRANSIENT_FILE = transient_file("plunger")
#: The plunger's pull-in takes the eddy branch identified nearest this working gap [m] (the run identifies it there).
PLUNGER_EDDY_GAP_M = 1e-3


def plunger_transient_document(cases: list[dict], files: dict, name: str = "plunger") -> dict:
    """Return family ``name``'s transient summary: per fixed position its energy books and eddy branch R_e."""
    return {"actuator": name, "cases": cases,
            "note": "solid 9SMnPb28 steel; R_e dissipates the FEA's eddy loss for its flux trace", "files": files}


def read_plunger_eddy_resistance(path: str, name: str = "plunger") -> float:
    """Return the eddy branch R_e [ohm] of family ``name``'s summary: its case nearest :data:`PLUNGER_EDDY_GAP_M`.

    :class:`ModelError` naming the file if it is not that family's summary or R_e is not a positive finite number.
    """
    try:
        doc = json.loads(read_text(path, "transient summary"))
        if not isinstance(doc, dict) or doc.get("actuator") != name:
            raise TypeError(f"no 'actuator': '{name}'")
        cases = [(float(c["gap_m"]), c["R_e_ohm"]) for c in doc["cases"]]
        if not cases:
            raise ValueError("no case")
    except (OSError, ValueError, TypeError) as exc:
        raise ModelError(f"{path}: not the {name}'s transient summary ({exc})") from None
    except KeyError as exc:
        raise ModelError(f"{path}: not the {name}'s transient summary (no {exc.args[0]})") from None
    r = min(cases, key=lambda c: abs(c[0] - PLUNGER_EDDY_GAP_M))[1]
    if isinstance(r, bool) or not isinstance(r, (int, float)) or not (math.isfinite(r) and r > 0.0):
        raise ModelError(f"{path}: the eddy resistance is {r!r} ohm, not a positive finite number")
    return float(r)


def read_gas_shape(path: str) -> tuple[float, float, float]:
    """Return the gas shape (c1, c2 per m, c3 per m²) of a ``gas_f1.json``; :class:`ModelError` naming the file.

    The shape f1 = c1 + c2 x_L + c3 x_L² is the cylinder pressure's share on the valve, so f1(0) = c1 > 0.
    """
    try:
        doc = json.loads(read_text(path, "gas shape"))
        if not isinstance(doc, dict):
            raise TypeError("a JSON object was expected")
        values = [doc[k] for k in GAS_SHAPE_KEYS]
    except (OSError, ValueError, TypeError) as exc:
        raise ModelError(f"{path}: not a gas shape ({exc})") from None
    except KeyError as exc:
        raise ModelError(f"{path}: not a gas shape (no {exc.args[0]})") from None
    for k, v in zip(GAS_SHAPE_KEYS, values, strict=True):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ModelError(f"{path}: {k} is {v!r}, not a finite number")
    if values[0] <= 0.0:
        raise ModelError(f"{path}: c1 = {values[0]!r}, but the pressure's share at the seat must be positive")
    return tuple(float(v) for v in values)


def _read_fit_params(path: str, fit: str | None):
    """Return the controller's parameters of an ``lpm_<magnet>.json``.

    The selected form, a named saturable fit (``fit``), or the recommended saturable fit of a file without forms.
    """
    d = json.loads(read_text(path, "identification"))
    if not isinstance(d, dict):
        raise ValueError(f"{os.path.basename(path)} is not an identification document")
    if fit is None and "selected" in d:
        form, values = d["selected"], d["forms"][d["selected"]]["parameters"]
    else:
        form, values = None, d["fits"][fit or d["recommended"]]["parameters"]
    for k, v in values.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ValueError(f"{os.path.basename(path)}: parameter {k} is {v!r}, not a finite number")
    return (params_from(form, values) if form else SaturableParams(**values)), d


def _check_provenance(directory: str, magnet: str, table, lookup: LookupTables, fit_doc: dict, params) -> None:
    """Refuse a model whose files are of another magnet or geometry, or whose parameters are not physical."""
    if lookup.magnet != magnet:
        raise ModelError(f"{directory}: lookup_{magnet}.nc holds the tables of the {lookup.magnet}")
    if fit_doc.get("magnet", magnet) != magnet:
        raise ModelError(f"{directory}: lpm_{magnet}.json is the identification of the {fit_doc['magnet']}")
    hashes = {f"lpm_{magnet}.json": (fit_doc.get("source") or {}).get("geometry_hash"),
              f"lookup_{magnet}.nc": (lookup.source.split() + [None])[1] if lookup.source else None,
              f"fea_{magnet}.nc": table.geometry_hash if table is not None else None}
    known = {k: v for k, v in hashes.items() if v}
    if len(set(known.values())) > 1:
        raise ModelError(f"{directory}: files of different geometries: "
                         + ", ".join(f"{k} {v}" for k, v in known.items()))
    if table is not None:  # one geometry, but fitted to this very table? (another grid or mesh would pass above)
        digest = table.content_digest()
        fitted = {f"lpm_{magnet}.json": (fit_doc.get("source") or {}).get("table_digest"),
                  f"lookup_{magnet}.nc": (lookup.source.split() + [None, None])[2] if lookup.source else None}
        other = [k for k, v in fitted.items() if v and v != digest]
        if other:
            raise ModelError(f"{directory}: {' and '.join(other)} {'was' if len(other) == 1 else 'were'} fitted to "
                             f"another FEA table than fea_{magnet}.nc (same geometry, another grid or mesh): "
                             "fit again")
    values = dataclasses.asdict(params)
    bad = [k for k, v in values.items() if not (isinstance(v, (int, float)) and math.isfinite(v))]
    if bad:
        raise ModelError(f"{directory}: lpm_{magnet}.json: parameter {bad[0]} is not a finite number")


def load_model(directory: str, fit: str | None = None) -> IdentifiedModel:
    """Load the :class:`~fit.model.IdentifiedModel` of a ``fit`` output directory; :class:`ModelError` if unusable."""
    if not os.path.isdir(directory):
        raise ModelError(f"{directory}: not a directory")
    missing = [f for f in MODEL_FILES if not os.path.exists(os.path.join(directory, f))]
    if missing:
        raise ModelError(f"{directory}: missing {', '.join(missing)} (run pipeline.py fit first)")
    mags = {}
    for m in MAGNETS:
        try:
            fea = os.path.join(directory, f"fea_{m}.nc")
            table = fea_table(read_tables(fea, m)) if os.path.exists(fea) else None
            lookup = read_lookup(os.path.join(directory, f"lookup_{m}.nc"))
            params, fit_doc = _read_fit_params(os.path.join(directory, f"lpm_{m}.json"), fit)
        except TableError as exc:
            raise ModelError(str(exc)) from None
        except (OSError, KeyError, ValueError, TypeError) as exc:
            raise ModelError(f"{directory}: cannot read the {m} model ({exc})") from None
        _check_provenance(directory, m, table, lookup, fit_doc, params)
        mags[m] = identified_magnet(params, lookup, table)
    gp = os.path.join(directory, "gas_f1.json")
    f1 = read_gas_shape(gp) if os.path.exists(gp) else None
    eddy, hyst = _read_summary(directory)
    return IdentifiedModel(mags["opener"], mags["closer"], f1, eddy, directory, hyst)


def save_model(model: IdentifiedModel, directory: str) -> list[str]:
    """Write the files :func:`load_model` reads, except the FEA tables.

    The lookup tables, the controller's parameters (a minimal ``lpm_<magnet>.json``), the gas shape, the
    eddy branch and the hysteresis curves.  ``pipeline.py fit`` writes richer versions of the same files
    (:func:`write_identification`).
    """
    out = []
    for m in MAGNETS:
        mm = model.magnet(m)
        out += list(write_lookup(mm.lookup, directory).values())
        p = os.path.join(directory, f"lpm_{m}.json")
        form = form_of(mm.params)
        doc = {"magnet": m, "forms": {form: {"parameters": dataclasses.asdict(mm.params)}}, "selected": form}
        write_text_atomic(p, strict_json.dumps(doc, indent=1))
        out.append(p)
    if model.f1 is not None:
        p = os.path.join(directory, "gas_f1.json")
        c1, c2, c3 = model.f1
        write_text_atomic(p, strict_json.dumps({"c1": c1, "c2_per_m": c2, "c3_per_m2": c3}, indent=1))
        out.append(p)
    if model.eddy_R_ohm or model.hysteresis:
        p = os.path.join(directory, "transient_summary.json")
        write_transient_summary(p, {"cases": [{"magnet": m, "gap_mm": 0.0, "R_e_from_loss_ohm": r}
                                              for m, r in (model.eddy_R_ohm or {}).items()],
                                    "iron_loss": model.hysteresis or {}})
        out.append(p)
    return out


def load_identified(directory: str | None, magnet: str) -> tuple[object, str]:
    """Return the controller's LPM parameters from ``lpm_<magnet>.json`` (any form) or Table B.1, and their source."""
    if directory:
        p = os.path.join(directory, f"lpm_{magnet}.json")
        if os.path.exists(p):
            return _read_fit_params(p, None)[0], f"identified ({p})"
    return TABLE_B1[magnet], "published Table B.1"
