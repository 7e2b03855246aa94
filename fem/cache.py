"""The per-point cache of the FEA sweep: keys, point files, resume data.

Every finished point is stored at once in a file of its own
(``<cache>/<key>/<mmf>.npz``, written atomically), together with its solution
vector.  A resumed sweep reloads those vectors as the predictors of the
missing points, so it repeats the uninterrupted run's arithmetic exactly.

The cache key of a point is a hash of everything its field solution depends
on: the geometry values that shape the mesh and the field, the mesh
settings, the solver settings, the B-H tables as interpolated, the gap and
the MMF.  Quantities that only scale the result (:data:`POST_ONLY_FIELDS`)
are applied when the table is assembled, so changing them never triggers a
re-solve.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import time

import numpy as np

from geometry import MagnetGeometry, MeshSettings, as_dict
from lpm.atomic import atomic_path

from .driver import SolverSettings

__all__ = ["CACHE_VERSION", "POST_ONLY_FIELDS", "RAW_FIELDS", "MESH_FIELDS", "materials_digest", "solve_key",
           "point_file", "write_point", "read_point", "load_points", "remove_stale_temporaries"]

#: Bump when the meaning of a cached point changes (invalidates every cache).
CACHE_VERSION = 1

#: Geometry values that only scale a solved field into table values.  (The
#: valve lever is not one: it sets the armature angle gap/l_v of a valve gap.)
POST_ONLY_FIELDS = ("turns", "sense_turns", "resistance_ohm", "lever_magnet_m", "end_winding_inductance_H")

#: What a cached point stores besides its solution vector.
RAW_FIELDS = ("flux_per_turn_Wb", "sense_flux_per_turn_Wb", "coenergy_2d_J", "torque_Nm", "torque_virtual_work_Nm",
              "newton_iterations", "residual", "converged")
MESH_FIELDS = ("nodes", "elements", "gap_layers")


def materials_digest(materials: dict) -> dict:
    """Region -> hash (16 hex digits) of its B-H working table as the solver interpolates it."""
    out = {}
    for region, curve in sorted(materials.items()):
        H, B = curve.working_table
        h = hashlib.sha256(np.ascontiguousarray(H, float).tobytes() + np.ascontiguousarray(B, float).tobytes())
        out[region] = h.hexdigest()[:16]
    return out


def solve_key(geom: MagnetGeometry, mesh: MeshSettings, settings: SolverSettings, materials: dict,
              gap_mm: float) -> str:
    """Hash (20 hex digits) of everything the field solution at ``gap_mm`` depends on."""
    g = {k: v for k, v in as_dict(geom).items() if k not in POST_ONLY_FIELDS and not k.endswith("_material")}
    blob = json.dumps({"v": CACHE_VERSION, "geometry": g, "mesh": as_dict(mesh),
                       "solver": dataclasses.asdict(settings), "materials": materials_digest(materials),
                       "gap_mm": repr(float(gap_mm))}, sort_keys=True, default=repr)
    return hashlib.sha256(blob.encode()).hexdigest()[:20]


def point_file(cache_root: str, key: str, mmf: float) -> str:
    """Path of the cached point ``mmf`` of the gap with ``key``."""
    return os.path.join(cache_root, key, f"{float(mmf)!r}.npz")


def write_point(cache_root: str, key: str, mmf: float, raw: dict, mesh_stats: dict, a, digest: str) -> None:
    """Store one finished point (atomically)."""
    path = point_file(cache_root, key, mmf)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, a=np.zeros(0) if a is None else a, mesh_digest=np.array(digest),
                 **{k: np.array(raw[k]) for k in RAW_FIELDS}, **{k: np.array(mesh_stats[k]) for k in MESH_FIELDS})


def remove_stale_temporaries(cache_root: str, keys, age_s: float = 60.0) -> None:
    """Delete temporary files a killed run (SIGKILL) may have left; never a finished point."""
    now = time.time()
    for key in keys:
        d = os.path.join(cache_root, key)
        if not os.path.isdir(d):
            continue
        for n in os.listdir(d):
            p = os.path.join(d, n)
            if n.startswith(".tmp-"):
                try:
                    if now - os.path.getmtime(p) > age_s:
                        os.unlink(p)
                except OSError:
                    pass


def read_point(cache_root: str, key: str, mmf: float):
    """(raw, mesh_stats, a, digest) of a cached point, or None if absent or unreadable."""
    path = point_file(cache_root, key, mmf)
    try:
        with np.load(path) as z:
            raw = {k: z[k].item() for k in RAW_FIELDS}
            stats = {k: int(z[k]) for k in MESH_FIELDS}
            a = z["a"].copy()
            digest = str(z["mesh_digest"])
    except (OSError, KeyError, ValueError, EOFError):
        return None
    raw["newton_iterations"] = int(raw["newton_iterations"])
    raw["converged"] = bool(raw["converged"])
    return raw, stats, (a if a.size else None), digest


def load_points(cache_root: str, keys: dict, gaps_mm, mmfs_At) -> dict:
    """{(gap, mmf): (raw, stats)} of every cached point of the grid (``keys``: gap -> key)."""
    out = {}
    for g in gaps_mm:
        for m in mmfs_At:
            r = read_point(cache_root, keys[g], m)
            if r is not None:
                out[(g, m)] = (r[0], r[1])
    return out
