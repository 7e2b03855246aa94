"""FEA tables over the air-gap x MMF grid: grids, a per-point cache, executors.

Work is organised as one task per gap: the worker meshes the gap once and
solves its MMFs in ascending order by continuation (secant predictor from
the two previous converged solutions).  Every finished point is stored at
once in a cache file of its own (``.npz``, written to a temporary name and
renamed, so no file is ever half-written), together with its solution
vector.  A resumed sweep reloads those vectors as the predictors of the
missing points, so it repeats the uninterrupted run's arithmetic exactly and
the tables are identical, not merely close.

The cache key of a point is a hash of everything its field solution depends
on: the geometry values that shape the mesh and the field, the mesh
settings, the solver settings, the B-H tables as interpolated, the gap and
the MMF.  Quantities that only scale the result (turns, sense turns, the magnet
lever, end-winding inductance, resistance) are applied when the table is assembled,
so changing them never triggers a re-solve; changing a dimension or a curve
invalidates exactly the points whose field it changes.  Adding grid values
reuses every existing point.

Executors: in-process (one worker), local processes
(:class:`concurrent.futures.ProcessPoolExecutor`) or a Dask distributed
cluster (:class:`dask.distributed.Client`).  The tables are always assembled
from the cache files, so they do not depend on which executor computed them.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import tempfile
import threading
import time
import tomllib
from dataclasses import dataclass, field

import numpy as np

from geometry import GAP_MAX_M, GAP_MIN_M, MagnetGeometry, MeshSettings, as_dict

from .driver import SolverSettings, magnet_model, secant_predictor
from .post import coenergy, flux_linkage, maxwell_torque, sense_flux_linkage, virtual_work_torque

__all__ = ["Grid", "GRIDS", "GridError", "load_grid_file", "solve_key", "GapTask", "GapResult", "run_gap",
           "SweepStats", "sweep", "process_pool", "stop_pool", "load_points", "publish", "write_text_atomic", "POST_ONLY_FIELDS", "CACHE_VERSION"]

#: Bump when the meaning of a cached point changes (invalidates every cache).
CACHE_VERSION = 1

#: Geometry values that only scale a solved field into table values.  (The
#: valve lever is not one: it sets the armature angle gap/l_v of a valve gap.)
POST_ONLY_FIELDS = ("turns", "sense_turns", "resistance_ohm", "lever_magnet_m", "end_winding_inductance_H")

_RAW = ("flux_per_turn_Wb", "sense_flux_per_turn_Wb", "coenergy_2d_J", "torque_Nm", "torque_virtual_work_Nm",
        "newton_iterations", "residual", "converged")
_MESH = ("nodes", "elements", "gap_layers")


class GridError(ValueError):
    """A grid that cannot be swept (one line, for the command line)."""


@dataclass(frozen=True)
class Grid:
    """An air-gap x MMF grid (valve gap in mm, MMF in ampere-turns), sorted ascending."""

    name: str
    gap_mm: tuple[float, ...]
    mmf_At: tuple[float, ...]

    @property
    def size(self) -> int:
        return len(self.gap_mm) * len(self.mmf_At)


def _grid(name, gaps, mmfs, where=None) -> Grid:
    where = where or f"grid {name!r}"
    for label, vals in (("gap_mm", gaps), ("mmf_At", mmfs)):
        if not isinstance(vals, (list, tuple)) or not vals:
            raise GridError(f"{where}: {label} must be a non-empty array of numbers")
        for v in vals:
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise GridError(f"{where}: {label} value {v!r} is not a finite number")
        dup = sorted({v for v in vals if list(vals).count(v) > 1})
        if dup:
            raise GridError(f"{where}: duplicate {label} value {dup[0]:g}")
    lo, hi = GAP_MIN_M * 1e3, GAP_MAX_M * 1e3
    for g in gaps:
        if not (lo - 1e-12 <= g <= hi + 1e-12):
            raise GridError(f"{where}: gap_mm value {g:g} outside [{lo:.2f}, {hi:.2f}] mm")
    for m in mmfs:
        if m <= 0:
            raise GridError(f"{where}: mmf_At value {m:g} must be positive")
    return Grid(name, tuple(sorted(float(g) for g in gaps)), tuple(sorted(float(m) for m in mmfs)))


GRIDS = {
    # Table 4.1 (SPEC §4): 20 x 20
    "thesis": _grid("thesis",
                    [0.02, 0.03, 0.05, 0.07, 0.10, 0.13, 0.20, 0.33, 0.49, 0.66, 0.99, 1.32, 1.98, 2.63, 3.29,
                     3.95, 4.61, 5.27, 6.58, 8.00],
                    [10, 25, 50, 100, 200, 300, 400, 500, 600, 800, 1000, 1250, 1500, 1750, 2000, 2250, 2500,
                     3000, 3750, 5000]),
    # Table 6.1 (SPEC §4): 45 x 19
    "measurement": _grid("measurement",
                         [0.02, 0.03, 0.04, 0.05, 0.08, 0.10, 0.12, 0.14, 0.16, 0.18, 0.20, 0.22, 0.24, 0.28, 0.30,
                          0.32, 0.34, 0.36, 0.38, 0.40, 0.42, 0.44, 0.46, 0.50, 0.55, 0.60, 0.65, 0.70, 0.75, 0.80,
                          0.85, 0.90, 0.95, 1.00, 1.25, 1.50, 1.75, 2.00, 2.50, 3.00, 3.50, 4.00, 4.50, 5.00, 6.00],
                         [50, 100, 150, 200, 250, 300, 350, 400, 450, 500, 600, 700, 800, 900, 1000, 1250, 1500,
                          1750, 2000]),
    # a few gaps x a few MMFs spanning the saturated small gaps to the open armature
    "quick": _grid("quick", [0.02, 0.10, 0.50, 2.00, 8.00], [50, 500, 2000, 5000]),
}


def load_grid_file(path: str) -> Grid:
    """Read a TOML grid file with the arrays ``gap_mm`` and ``mmf_At``."""
    try:
        with open(path, "rb") as fh:
            raw = tomllib.load(fh)
    except OSError as exc:
        raise GridError(f"grid file {path}: cannot read ({exc.strerror})") from None
    except tomllib.TOMLDecodeError as exc:
        raise GridError(f"grid file {path}: not valid TOML ({exc})") from None
    extra = sorted(set(raw) - {"gap_mm", "mmf_At", "name"})
    if extra:
        raise GridError(f"grid file {path}: unknown key {extra[0]!r} (expected gap_mm, mmf_At)")
    for k in ("gap_mm", "mmf_At"):
        if k not in raw:
            raise GridError(f"grid file {path}: missing array {k!r}")
    name = raw.get("name", os.path.splitext(os.path.basename(path))[0])
    return _grid(str(name), raw["gap_mm"], raw["mmf_At"], where=f"grid file {path}")


# -- cache keys -------------------------------------------------------------
def _materials_digest(materials: dict) -> dict:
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
                       "solver": dataclasses.asdict(settings), "materials": _materials_digest(materials),
                       "gap_mm": repr(float(gap_mm))}, sort_keys=True, default=repr)
    return hashlib.sha256(blob.encode()).hexdigest()[:20]


def _umask() -> int:
    m = os.umask(0)
    os.umask(m)
    return m


def publish(tmp: str, path: str) -> None:
    """Give ``tmp`` the usual file mode and rename it onto ``path`` (atomic on POSIX)."""
    os.chmod(tmp, 0o666 & ~_umask())
    os.replace(tmp, path)


def write_text_atomic(path: str, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file in the same directory (never half-written)."""
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", dir=os.path.dirname(os.path.abspath(path)))
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        publish(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _point_file(cache_root: str, key: str, mmf: float) -> str:
    return os.path.join(cache_root, key, f"{float(mmf)!r}.npz")


def _write_point(cache_root: str, key: str, mmf: float, raw: dict, mesh_stats: dict, a, digest: str):
    path = _point_file(cache_root, key, mmf)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=".npz", dir=os.path.dirname(path))
    try:
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, a=np.zeros(0) if a is None else a, mesh_digest=np.array(digest),
                     **{k: np.array(raw[k]) for k in _RAW}, **{k: np.array(mesh_stats[k]) for k in _MESH})
        publish(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _remove_stale_temporaries(cache_root: str, keys, age_s: float = 60.0) -> None:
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


def _read_point(cache_root: str, key: str, mmf: float):
    """(raw, mesh_stats, a, digest) of a cached point, or None if absent or unreadable."""
    path = _point_file(cache_root, key, mmf)
    try:
        with np.load(path) as z:
            raw = {k: z[k].item() for k in _RAW}
            stats = {k: int(z[k]) for k in _MESH}
            a = z["a"].copy()
            digest = str(z["mesh_digest"])
    except (OSError, KeyError, ValueError, EOFError):
        return None
    raw["newton_iterations"] = int(raw["newton_iterations"])
    raw["converged"] = bool(raw["converged"])
    return raw, stats, (a if a.size else None), digest


# -- the worker ---------------------------------------------------------------
@dataclass
class GapTask:
    """All MMFs of one gap; ``seeds`` are cached converged solutions (MMF -> vector)."""

    key: str
    geom: MagnetGeometry
    mesh: MeshSettings
    settings: SolverSettings
    materials: dict
    gap_mm: float
    mmfs: tuple[float, ...]
    todo: tuple[float, ...]
    seeds: dict = field(default_factory=dict)
    seed_digest: str = ""
    cache_root: str | None = None


@dataclass
class GapResult:
    key: str
    gap_mm: float
    mesh_stats: dict
    digest: str
    points: dict  # mmf -> (raw, a)
    errors: dict  # mmf -> message (points that raised; not cached)
    wall_time_s: float


_GMSH_LOCK = threading.Lock()  # gmsh is not thread-safe (Dask workers may run threads)


def _digest(md) -> str:
    return hashlib.sha256(md.p.tobytes() + md.t.tobytes()).hexdigest()[:16]


def run_gap(task: GapTask, on_point=None) -> GapResult:
    """Mesh one gap and solve the MMFs in ``task.todo`` by continuation over ``task.mmfs``.

    Points already solved (``task.seeds``) serve as predictors exactly as they
    did when they were computed.  A point whose Newton solve fails is kept
    with ``converged = False`` and does not seed its neighbours; a point that
    raises is reported in ``errors`` and not cached.
    """
    t0 = time.perf_counter()
    todo = set(task.todo)
    try:
        with _GMSH_LOCK:
            model = magnet_model(task.geom, task.gap_mm * 1e-3, task.mesh, task.settings, task.materials)
    except Exception as exc:  # a geometry gmsh cannot mesh at this gap: every point fails
        msg = f"meshing failed: {type(exc).__name__}: {exc}"
        return GapResult(task.key, task.gap_mm, {k: 0 for k in _MESH}, "", {}, {m: msg for m in todo},
                         time.perf_counter() - t0)
    md = model.md
    stats = {"nodes": int(md.nodes), "elements": int(md.elements), "gap_layers": int(md.n_layers)}
    digest = _digest(md)
    seeds = task.seeds if task.seed_digest == digest else {}
    turns = task.geom.turns
    hist: list = []
    points, errors = {}, {}
    for m in sorted(task.mmfs):
        if m not in todo:
            if m in seeds:
                hist.append((m, seeds[m]))
            continue
        try:
            a0 = secant_predictor(hist, m)
            sol = model.solve(m, a0, tol=task.settings.tol)
            if not sol.converged and a0 is not None:
                sol = model.solve(m, hist[-1][1], tol=task.settings.tol)
            vw = float("nan")
            if task.settings.virtual_work and sol.converged:
                vw, _ = virtual_work_torque(model, sol)
            raw = {"flux_per_turn_Wb": flux_linkage(model, sol) / turns,
                   "sense_flux_per_turn_Wb": sense_flux_linkage(model, sol) / task.geom.sense_turns,
                   "coenergy_2d_J": coenergy(model, sol.a), "torque_Nm": maxwell_torque(model, sol.a),
                   "torque_virtual_work_Nm": vw, "newton_iterations": int(sol.newton_iterations),
                   "residual": float(sol.residual), "converged": bool(sol.converged)}
            a = sol.a if sol.converged else None
        except Exception as exc:
            errors[m] = f"{type(exc).__name__}: {exc}"
            continue
        if a is not None:
            hist.append((m, a))
        points[m] = (raw, a)
        if task.cache_root is not None:
            _write_point(task.cache_root, task.key, m, raw, stats, a, digest)
        if on_point is not None:
            on_point(m)
    return GapResult(task.key, task.gap_mm, stats, digest, points, errors, time.perf_counter() - t0)


# -- the sweep ----------------------------------------------------------------
@dataclass
class SweepStats:
    points: int = 0
    reused: int = 0
    computed: int = 0
    failed: list = field(default_factory=list)       # (gap_mm, mmf_At, message): not cached, retried next run
    unconverged: list = field(default_factory=list)  # (gap_mm, mmf_At)
    wall_time_s: float = 0.0
    solve_time_s: float = 0.0


def load_points(cache_root: str, keys: dict, grid: Grid):
    """{(gap, mmf): (raw, stats)} of every cached point of ``grid`` (``keys``: gap -> key)."""
    out = {}
    for g in grid.gap_mm:
        for m in grid.mmf_At:
            r = _read_point(cache_root, keys[g], m)
            if r is not None:
                out[(g, m)] = (r[0], r[1])
    return out


def _executor(workers: int, client):
    if client is not None:
        return "dask"
    return "serial" if workers <= 1 else "processes"


def _worker_init():
    """Workers leave Ctrl-C to the parent (which stops them) and clean up on SIGTERM."""
    import signal

    def term(signum, frame):
        raise SystemExit(143)  # unwinds through _write_point's cleanup: no stray temporary file

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, term)


def process_pool(workers: int):
    """The local executor: ``workers`` fresh (spawned) processes."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    return ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"), initializer=_worker_init)


def stop_pool(pool) -> None:
    """Stop a process pool now: cancel queued tasks and terminate the running ones.

    Finished points are already on disk; a point in progress is abandoned
    (its temporary file is removed by the worker's SIGTERM handler).
    ``ProcessPoolExecutor`` has no public way to stop running tasks before
    Python 3.14, hence the look at its process table.
    """
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        if p.is_alive():
            p.terminate()
    for p in procs:
        p.join(timeout=10)


def sweep(geom: MagnetGeometry, mesh: MeshSettings, settings: SolverSettings, materials: dict, grid: Grid,
          cache_root: str, workers: int = 1, client=None, progress=None, on_point=None, pool=None) -> SweepStats:
    """Bring the cache up to date for every point of ``grid``; returns what was done.

    ``workers`` local processes (1: in this process; ``pool`` reuses an open
    :func:`process_pool`) or, with ``client`` (a ``dask.distributed.Client``),
    the cluster's workers.  ``progress(n)`` is called with the number of newly
    finished points; ``on_point(mmf)`` (in-process executor only) after each
    point, e.g. to interrupt a test.
    """
    t0 = time.perf_counter()
    geom.validate()  # inconsistent dimensions are a user error, not 400 failed points
    mesh.validate()
    stats = SweepStats(points=grid.size)
    keys = {g: solve_key(geom, mesh, settings, materials, g) for g in grid.gap_mm}
    _remove_stale_temporaries(cache_root, keys.values())
    tasks = []
    for g in grid.gap_mm:
        seeds, todo, digest = {}, [], ""
        for m in grid.mmf_At:
            r = _read_point(cache_root, keys[g], m)
            if r is None:
                todo.append(m)
            else:
                stats.reused += 1
                if r[2] is not None:
                    seeds[m] = r[2]
                    digest = r[3]
        if todo:
            tasks.append(GapTask(keys[g], geom, mesh, settings, materials, g, grid.mmf_At, tuple(todo), seeds, digest))
    kind = _executor(workers, client)

    def collect(res: GapResult):
        for m, (raw, a) in res.points.items():
            if kind == "dask":  # remote workers may not share this filesystem: the client writes
                _write_point(cache_root, res.key, m, raw, res.mesh_stats, a, res.digest)
            stats.computed += 1
        for m, msg in res.errors.items():
            stats.failed.append((res.gap_mm, m, msg))
        stats.solve_time_s += res.wall_time_s
        if progress is not None:
            progress(len(res.points) + len(res.errors))

    if kind == "serial":
        for task in tasks:
            task.cache_root = cache_root
            collect(run_gap(task, on_point))
    elif kind == "processes":
        from concurrent.futures import as_completed

        for task in tasks:
            task.cache_root = cache_root  # same machine: each point is kept the moment it is solved
        ex = pool or process_pool(workers)
        try:
            futs = {ex.submit(run_gap, t): t for t in tasks}
            for fut in as_completed(futs):
                _collect_future(fut, futs[fut], collect, stats)
        except BaseException:
            stop_pool(ex)
            raise
        if pool is None:
            ex.shutdown(wait=True)
    else:
        from dask.distributed import as_completed as das_completed

        futs = {client.submit(run_gap, t, pure=False): t for t in tasks}
        try:
            for fut in das_completed(list(futs)):
                _collect_future(fut, futs[fut], collect, stats)
        except BaseException:
            client.cancel(list(futs))
            raise
    for (g, m), (raw, _) in load_points(cache_root, keys, grid).items():
        if not raw["converged"]:
            stats.unconverged.append((g, m))
    stats.wall_time_s = time.perf_counter() - t0
    return stats


def _collect_future(fut, task, collect, stats):
    try:
        res = fut.result()
    except Exception as exc:  # the worker died (not a solver failure): report, keep going
        for m in task.todo:
            stats.failed.append((task.gap_mm, m, f"worker failed: {type(exc).__name__}: {exc}"))
        return
    collect(res)
