"""The per-point cache of the FEA sweep: keys, point files, resume data.

Every finished point is stored at once in a file of its own
(``<cache>/<key>/<mmf>.npz``, written atomically), together with its solution
vector.  A resumed sweep reloads those vectors as the predictors of the
missing points, so it repeats the uninterrupted run's arithmetic exactly.

Each entry carries its own key and MMF and a SHA-256 checksum of its content.  An entry that is
truncated, corrupted or foreign (another point's file) is reported (:class:`CorruptEntry`), removed
and recomputed like a missing point — so the tables still equal an uninterrupted run's bit for bit.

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
from collections.abc import Callable, Iterable, Sequence

import numpy as np

from geometry import MagnetGeometry, MeshSettings, as_dict
from lpm import atomic
from lpm.atomic import atomic_path

from .driver import SolverSettings

__all__ = ["CACHE_VERSION", "POST_ONLY_FIELDS", "NOT_SOLVE_INPUTS", "RAW_FIELDS", "MESH_FIELDS", "materials_digest",
           "solve_key", "point_file", "write_point", "read_point", "load_points", "remove_stale_temporaries",
           "CorruptEntry", "checked_point"]

#: Bump when the meaning of a cached point changes (invalidates every cache).
CACHE_VERSION = 2

#: Geometry values that only scale a solved field into table values.  (The
#: valve lever is not one: it sets the armature angle gap/l_v of a valve gap.)
POST_ONLY_FIELDS = ("turns", "sense_turns", "resistance_ohm", "lever_magnet_m", "end_winding_inductance_H")
#: Settings that do not enter the field solution at all, left out of the key: the magnet's label, the
#: pivot-clearance bound (a buildability check made before meshing) and the mesh's air size, which the
#: builder does not use (the air grades from the iron to ``far_size_m``).
NOT_SOLVE_INPUTS = {"geometry": ("name", "pivot_clearance_m"), "mesh": ("air_size_m",)}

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
    """Hash (20 hex digits) of everything the field solution at ``gap_mm`` depends on, and of nothing else.

    The B-H curves enter by their working tables (:func:`materials_digest`), not by name; the fields of
    :data:`POST_ONLY_FIELDS` and :data:`NOT_SOLVE_INPUTS` are left out (``tests/test_contracts.py`` checks
    both directions over every field).
    """
    g = {k: v for k, v in as_dict(geom).items()
         if k not in POST_ONLY_FIELDS and k not in NOT_SOLVE_INPUTS["geometry"] and not k.endswith("_material")}
    ms = {k: v for k, v in as_dict(mesh).items() if k not in NOT_SOLVE_INPUTS["mesh"]}
    blob = json.dumps({"v": CACHE_VERSION, "geometry": g, "mesh": ms,
                       "solver": dataclasses.asdict(settings), "materials": materials_digest(materials),
                       "gap_mm": repr(float(gap_mm))}, sort_keys=True, default=repr)
    return hashlib.sha256(blob.encode()).hexdigest()[:20]


def point_file(cache_root: str, key: str, mmf: float) -> str:
    """Path of the cached point ``mmf`` of the gap with ``key``."""
    return os.path.join(cache_root, key, f"{float(mmf)!r}.npz")


class CorruptEntry(ValueError):
    """A cache entry that cannot be trusted (truncated, corrupted, foreign); its message says which and why."""


def _checksum(arrays: dict) -> str:
    h = hashlib.sha256()
    for k in sorted(arrays):
        v = np.ascontiguousarray(arrays[k])
        h.update(k.encode() + str(v.dtype).encode() + str(v.shape).encode() + v.tobytes())
    return h.hexdigest()


def write_point(cache_root: str, key: str, mmf: float, raw: dict, mesh_stats: dict, a: np.ndarray, digest: str) -> None:
    """Store one finished point (atomically), with its key, MMF and a checksum of the content."""
    path = point_file(cache_root, key, mmf)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    arrays = {"a": np.zeros(0) if a is None else np.asarray(a), "mesh_digest": np.array(digest),
              "key": np.array(key), "mmf_At": np.array(float(mmf)),
              **{k: np.array(raw[k]) for k in RAW_FIELDS}, **{k: np.array(mesh_stats[k]) for k in MESH_FIELDS}}
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, checksum=np.array(_checksum(arrays)), **arrays)


def remove_stale_temporaries(cache_root: str, keys: Iterable[str], age_s: float = 60.0) -> None:
    """Delete temporary files a killed run (SIGKILL) may have left; never a finished point.

    Per point directory :func:`lpm.atomic.remove_stale_temporaries`: a temporary whose writer is gone, or
    one without a writer's pid older than ``age_s``.
    """
    for key in keys:
        d = os.path.join(cache_root, key)
        if os.path.isdir(d):
            atomic.remove_stale_temporaries(d, unnamed_age_s=age_s)


def checked_point(cache_root: str, key: str, mmf: float):
    """(raw, mesh_stats, a, digest) of a cached point; None if absent, :class:`CorruptEntry` if untrustworthy."""
    path = point_file(cache_root, key, mmf)
    if not os.path.exists(path):
        return None
    try:
        with open(path, "rb") as fh, np.load(fh, allow_pickle=False) as z:  # our handle: closed on any error
            arrays = {k: z[k] for k in z.files}
    except Exception as exc:  # a damaged zip raises BadZipFile, zlib.error, EOFError, OSError, ValueError...
        raise CorruptEntry(f"cache entry {path}: unreadable ({type(exc).__name__}: {exc})") from None
    stored = arrays.pop("checksum", None)
    if stored is None or str(stored) != _checksum(arrays):
        raise CorruptEntry(f"cache entry {path}: checksum mismatch (damaged or not written by this version)")
    if str(arrays.get("key")) != key or float(arrays.get("mmf_At", np.nan)) != float(mmf):
        raise CorruptEntry(f"cache entry {path}: belongs to another point (foreign entry)")
    try:
        raw = {k: arrays[k].item() for k in RAW_FIELDS}
        stats = {k: int(arrays[k]) for k in MESH_FIELDS}
    except (KeyError, ValueError, TypeError) as exc:
        raise CorruptEntry(f"cache entry {path}: incomplete ({exc})") from None
    raw["newton_iterations"] = int(raw["newton_iterations"])
    raw["converged"] = bool(raw["converged"])
    a = arrays["a"]
    return raw, stats, (a if a.size else None), str(arrays["mesh_digest"])


def read_point(cache_root: str, key: str, mmf: float, on_corrupt: Callable[[str, Exception], None] | None = None):
    """(raw, mesh_stats, a, digest) of a cached point, or None if absent or untrustworthy.

    An untrustworthy entry is removed (so that it is recomputed) and reported to ``on_corrupt(message)``.
    """
    try:
        return checked_point(cache_root, key, mmf)
    except CorruptEntry as exc:
        try:
            os.unlink(point_file(cache_root, key, mmf))
        except OSError:
            pass
        if on_corrupt is not None:
            on_corrupt(str(exc))
        return None


def load_points(cache_root: str, keys: dict, gaps_mm: Sequence[float], mmfs_At: Sequence[float]) -> dict:
    """{(gap, mmf): (raw, stats)} of every cached point of the grid (``keys``: gap -> key)."""
    out = {}
    for g in gaps_mm:
        for m in mmfs_At:
            r = read_point(cache_root, keys[g], m)
            if r is not None:
                out[(g, m)] = (r[0], r[1])
    return out
